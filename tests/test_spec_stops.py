"""A spec marks stops beyond its tracked outputs (issue 16): the ``stops`` key, here on the
untracked second mass of a two-mass plant, which passed the travel unstopped. The stop holds it in both
flavours, exactly (a unit row: its position set on the stop, its rate, x4, zero); a start
beyond it is refused naming the state; a bad entry of the key is refused naming it."""

import json
import math

import numpy as np
import pytest

from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError
from multiscale_fmu.interface.spec import SpecError, load_spec

H, TRAVEL = 2e-4, 2.5e-3
TWO_MASS = {
    "name": "TwoMass",
    # two 1-kg masses, a 1e4-N/m spring and a 10-N s/m damper between them; a force on each
    "A": [[0, 1, 0, 0], [-1e4, -10, 1e4, 10], [0, 0, 0, 1], [1e4, 10, -1e4, -10]],
    "B": [[0, 0], [1, 0], [0, 0], [0, 1]], "Cp": [[1, 0, 0, 0]],
    "Q": [1e6, 1e2, 1e6, 1e2, 1e10], "R": [1, 1], "Ts": 2e-4,
    "state_units": ["m", "m/s", "m", "m/s"], "input_units": ["N", "N"],
    "stops": [{"state": 3, "travel": TRAVEL}],
}


@pytest.fixture(scope="module")
def two_mass(tmp_path_factory):
    from multiscale_fmu.build import build

    out = tmp_path_factory.mktemp("two_mass")
    path = out / "two_mass.json"
    path.write_text(json.dumps(TWO_MASS))
    build(out, spec=path)                  # validated (fmpy.validation) and smoke-run
    return out


def _push(fmu, load, params=None, steps=1500):
    """Open loop, the load on the second mass: x per step and at_stop."""
    f = Fmu(fmu, "p")
    try:
        f.initialize(0.0, params or {})
        f.set("d[2]", load)
        rows = []
        for k in range(steps):
            f.do_step(k * H, H)
            rows.append(f.get([f"x[{j}]" for j in range(1, 5)] + ["at_stop"]))
        return rows
    finally:
        f.close()


@pytest.mark.fmu
@pytest.mark.parametrize("load", [10.0, -10.0, 1e12, -1e300])
def test_the_marked_stop_holds_the_untracked_mass_in_both_flavours(two_mass, load):
    runs = [_push(two_mass / f"TwoMassPlant{s}.fmu", load) for s in ("", "Native")]
    # the same contacts; the free steps differ by the two ZOHs' rounding (scipy's expm, the
    # C one): the flavours' agreement of every other test, 1e-9 of the state's scale
    assert [r[-1] for r in runs[0]] == [r[-1] for r in runs[1]]
    a, b = (np.array([r[:-1] for r in run]) for run in runs)
    assert np.max(np.abs(a - b), axis=0).max() <= 1e-9 * np.abs(a).max()
    at = 0
    for *x, at_stop in runs[0]:
        assert abs(x[0]) <= TRAVEL and abs(x[2]) <= TRAVEL, x
        assert at_stop == (abs(x[0]) == TRAVEL or abs(x[2]) == TRAVEL)
        if abs(x[2]) == TRAVEL:
            at += 1
            assert x[2] == math.copysign(TRAVEL, load) and x[3] == 0.0   # on it, at rest
    assert at > 100


@pytest.mark.fmu
def test_without_the_stop_the_second_mass_passes_the_travel(two_mass):
    """Only the first mass stopped: the spring lets the pushed second mass swing to 4.8 mm."""
    rows = _push(two_mass / "TwoMassPlantNative.fmu", 10.0, {"travel[2]": math.inf})
    assert max(abs(r[2]) for r in rows) > 1.5 * TRAVEL


@pytest.mark.fmu
@pytest.mark.parametrize("suffix", ["", "Native"])
def test_a_start_beyond_the_marked_stop_is_refused_naming_the_state(two_mass, suffix):
    f = Fmu(two_mass / f"TwoMassPlant{suffix}.fmu", "p")
    try:
        with pytest.raises(FmuError) as exc:
            f.initialize(0.0, {"x0[3]": -0.01})
        assert exc.value.reason == ("p: invalid parameter: x0[3]: the initial state must lie within "
                                    "the travel stops (|x0[3]| <= travel[2] = 0.0025000000000000001), "
                                    "got -0.01")
    finally:
        f.close()


def test_the_stops_key_takes_states_and_rows():
    spec = load_spec(dict(TWO_MASS, stops=[{"state": 3, "travel": 1e-3},
                                           {"row": [1, 0, -1, 0], "travel": None}]))
    assert np.array_equal(spec.stop_rows, [[0, 0, 1, 0], [1, 0, -1, 0]])
    assert list(spec.stop_travel) == [1e-3, math.inf]
    # 0 is no stop too (as null), and the plant's variable of a stop that is none starts at 0
    spec = load_spec(dict(TWO_MASS, stops=[{"state": 3, "travel": 0}]))
    assert list(spec.stop_travel) == [math.inf]
    from multiscale_fmu.interface import Interface
    starts = {v.name: v.start for v in Interface.plant(spec).variables}
    assert starts["travel[2]"] == 0.0 and starts["travel[1]"] == 2.5e-3
    assert load_spec({k: v for k, v in TWO_MASS.items() if k != "stops"}).stop_rows.shape == (0, 4)


@pytest.mark.parametrize("stops, match", [
    ({"state": 3}, r"stops: expected a list"),
    ([{"state": 5, "travel": 1e-3}], r"stops\[0\]: state: expected a state number in 1..4, got 5"),
    ([{"state": 1, "travel": 1e-3}, {"travel": 1e-3}], r"stops\[1\]: expected \"travel\" and one of"),
    ([{"state": 1, "row": [1, 0, 0, 0], "travel": 1e-3}], r"stops\[0\]: expected \"travel\" and one of"),
    ([{"row": [1, 0, 0], "travel": 1e-3}], r"stops\[0\]: row: expected shape \(1, 4\)"),
    ([{"row": [0, 0, 0, 0], "travel": 1e-3}], r"stops\[0\]: row: must not be all zero"),
    ([{"state": 2, "travel": -1e-3}], r"stops\[0\]: travel: expected a number >= 0 \(null or 0: no stop\), got -0.001"),
    ([{"state": 2, "travel": float("nan")}], r"stops\[0\]: travel: expected a number >= 0"),
])
def test_a_bad_stop_is_refused_naming_it(stops, match):
    with pytest.raises(SpecError, match=match):
        load_spec(dict(TWO_MASS, stops=stops))
