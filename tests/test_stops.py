"""The travel stops tell the truth for every finite force, in both flavours (issue 16).

* A stage pushed by any force from 1e3 N to 1e308 N, of either sign, ends on the stop it is
  pushed into: the stopped output exactly at +-travel while ``at_stop``, strictly inside
  while not, never beyond, never on the other side; a force whose free step overflows is
  refused (fmi2Error, "not finite"), never turned into a finite state. For the rows that are
  not unit vectors (the flexible axis's position + deflection) the contact holds to the
  bound of its rounding, stated in ``control/plant.py``'s ``contact``.
* A start beyond a stop is refused when initialization ends, naming the parameter; a start
  on the stop is taken (``at_stop`` from t = 0).
* force_model 1: the stops act inside the RK4 substeps, so with the travel inside the gap
  the stage meets the stop and the gap cannot close, whatever the load.

The oracle of the contact is its definition: the stopped output at the target and its rate
``(P A) x`` zero (for the maglev ``x2 = -a11 x1 / a12``), and, for the bound, the free step
``Bd u`` from scipy's matrix exponential.
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError
from multiscale_fmu.interface.spec import builtin_spec

pytestmark = pytest.mark.fmu
EPS = np.finfo(float).eps
H = 2e-4
TRAVEL = 2.5e-3
A11, A12 = -5.69, 1.0
NAMES = {"python": "MaglevPlant", "native": "MaglevPlantNative"}
#: Every force magnitude 10^(k/4), k = 12 .. 1232: 1e3 N .. 1e308 N, and the largest double.
FORCES = [10.0 ** (k / 4) for k in range(12, 1233)] + [np.finfo(float).max]


def _run(f, initial, u_name, u, steps, names, load_name=None):
    """From the saved state ``initial``, ``steps`` steps at the force ``u``: the outputs after
    each step (names, then at_stop), or the reason of the first refusal."""
    f.set_state(initial)
    f.set(load_name or u_name, u)
    rows = []
    try:
        for k in range(steps):
            f.do_step(k * H, H)
            rows.append(f.get(names + ["at_stop"]))
    except FmuError as exc:
        return exc.reason
    return rows


def _sweep(fmu, params=None, load=False, steps=3):
    """{signed force: rows or reason} over FORCES, both signs, on the paper's plant."""
    f = Fmu(fmu, "p")
    try:
        f.initialize(0.0, params or {})
        initial = f.get_state()
        out = {}
        for mag in FORCES:
            for sign in (1.0, -1.0):
                u = sign * mag
                out[u] = _run(f, initial, "u", u, steps, ["x_pos", "x_vel"], "d" if load else None)
        f.free_state(initial)
        return out
    finally:
        f.close()


def _check_maglev(results):
    """The contact's exact properties on every row; returns how many rows were at the stop."""
    at = 0
    for u, rows in results.items():
        if isinstance(rows, str):
            # only a free step that overflows may be refused, and it says so
            assert "is not finite after the step" in rows, (u, rows)
            assert abs(u) > 1e300, (u, rows)
            continue
        for x, v, at_stop in rows:
            assert abs(x) <= TRAVEL, (u, x)
            if at_stop:
                at += 1
                assert x == math.copysign(TRAVEL, u), (u, x)          # on the stop it is pushed into
                assert v == pytest.approx(-A11 * x / A12, rel=2 * EPS, abs=0.0), (u, v)
            else:
                assert abs(x) < TRAVEL and math.copysign(1.0, x) == math.copysign(1.0, u), (u, x)
    return at


@pytest.fixture(scope="module")
def sweeps(fmu_dir):
    return {fl: _sweep(fmu_dir / f"{name}.fmu") for fl, name in NAMES.items()}


@pytest.mark.parametrize("flavour", list(NAMES))
def test_the_stop_holds_for_every_finite_force(sweeps, flavour):
    results = sweeps[flavour]
    at = _check_maglev(results)
    # at the last step the stage is on the stop iff the free trajectory from rest reached it
    # by then (it rises monotonically, and the force holds it on the stop): the oracle from
    # scipy's expm of the paper's plant
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = np.array([[A11, A12], [5477.53, 0.0]]) * H, np.array([0.0, 3.19]) * H
    E = expm(M)
    Ad, Bd = E[:2, :2], E[:2, 2]
    reach = (np.eye(2) + Ad + Ad @ Ad) @ Bd                      # x(3h) per newton, from rest
    for u, rows in results.items():
        if isinstance(rows, str):
            continue
        assert rows[-1][2] == (abs(u) * reach[0] >= TRAVEL), (u, rows[-1])
    assert at > 2 * 1000
    # the linear free step of 200 us stays finite up to the largest force (Bd u <= 1.2e305)
    assert not any(isinstance(rows, str) for rows in results.values())


@pytest.mark.parametrize("flavour", list(NAMES))
@pytest.mark.parametrize("params, load, h", [({}, 1e300, 1.0), ({"force_model": 1}, 1e308, H)])
def test_an_overflowing_step_is_refused_not_put_on_the_stop(fmu_dir, flavour, params, load, h):
    """A free step (or an RK4 stage) that overflows is an error naming the state, and the
    state stays the one before it: the stop must not turn an overflow into a finite state."""
    f = Fmu(fmu_dir / f"{NAMES[flavour]}.fmu", "p")
    try:
        f.initialize(0.0, params)
        f.set("d", load)
        with pytest.raises(FmuError, match=r"the state x_(pos|vel) is not finite after the step"):
            f.do_step(0.0, h)
        assert f.get(["x_pos", "x_vel", "at_stop"]) == [0.0, 0.0, False]
    finally:
        f.close()


def test_the_flavours_agree_on_every_force(sweeps):
    py, nat = sweeps["python"], sweeps["native"]
    assert py.keys() == nat.keys()
    for u in py:
        a, b = py[u], nat[u]
        if isinstance(a, str) or isinstance(b, str):
            assert a.split("fmi2DoStep")[-1] == b.split("fmi2DoStep")[-1], (u, a, b)
            continue
        for (xa, va, sa), (xb, vb, sb) in zip(a, b):
            assert sa == sb, u
            if sa:                                  # the contact: computed alike, bit for bit
                assert (xa, va) == (xb, vb), u
            else:                                   # free steps: the two ZOHs' rounding
                assert abs(xa - xb) <= 1e-13 * abs(xa) and abs(va - vb) <= 1e-13 * abs(va), u


@pytest.mark.parametrize("flavour", ["", "Native"])
def test_the_six_axis_stops_hold_exactly_on_every_output(spec_dir, flavour):
    """Unit rows (every axis's position): each stopped output exactly at +-travel while at_stop,
    none beyond, for a huge force on each actuator in turn (one couples several axes)."""
    spec = builtin_spec("six_axis")
    n, r = spec.n, spec.r
    P = spec.Cp
    f = Fmu(spec_dir / f"SixAxisPlant{flavour}.fmu", "p")
    try:
        f.initialize(0.0)
        initial = f.get_state()
        xs = [f"x[{j + 1}]" for j in range(n)]
        for k in range(r):
            for mag in (1e4, 1e10, 1e20, 1e100, 1e200, 1e300):
                for sign in (1.0, -1.0):
                    rows = _run(f, initial, f"u[{k + 1}]", sign * mag, 2, xs)
                    assert not isinstance(rows, str), rows
                    for row in rows:
                        x, at_stop = np.array(row[:-1]), row[-1]
                        pos = P @ x                 # unit rows: pos_i is x_j itself
                        assert np.all(np.abs(pos) <= spec.travel)
                        on = np.abs(pos) == spec.travel
                        assert at_stop == bool(on.any())
        f.free_state(initial)
    finally:
        f.close()


@pytest.mark.parametrize("flavour", ["", "Native"])
def test_a_general_stop_row_holds_to_its_rounding_bound(spec_dir, flavour):
    """The flexible axis stops its sensed output x1 + x3 (not a unit row): after one step from
    rest at the force u the contact holds to the bound of contact()'s rounding,
    |P x' - target| <= 4 eps (|P| |Bd u| + |P| |x'|) + eps travel (the free step Bd u from
    scipy's expm); the sign is the force's for every force whose free step is far beyond
    that bound."""
    spec = builtin_spec("flexible_axis")
    n = spec.n
    P = spec.Cp[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = spec.A * H, spec.B * H
    Bd = expm(M)[:n, n]
    f = Fmu(spec_dir / f"FlexibleAxisPlant{flavour}.fmu", "p")
    try:
        f.initialize(0.0)
        initial = f.get_state()
        xs = [f"x[{j + 1}]" for j in range(n)]
        worst = 0.0
        for mag in FORCES[::4]:
            for sign in (1.0, -1.0):
                rows = _run(f, initial, "u[1]", sign * mag, 1, xs)
                if isinstance(rows, str):
                    assert "is not finite after the step" in rows and mag > 1e300
                    continue
                x, at_stop = np.array(rows[0][:-1]), rows[0][-1]
                pos = float(P @ x)
                free = Bd * sign * mag
                bound = 4 * EPS * (np.abs(P) @ np.abs(free) + np.abs(P) @ np.abs(x)) + EPS * TRAVEL
                if at_stop:
                    err = abs(pos - math.copysign(TRAVEL, float(P @ free)))
                    assert err <= bound, (mag, sign, pos, bound)
                    worst = max(worst, err / bound)
                else:
                    assert abs(pos) < TRAVEL
        assert worst > 0.0
        f.free_state(initial)
    finally:
        f.close()


@pytest.mark.parametrize("flavour", list(NAMES))
@pytest.mark.parametrize("params, value, shown", [
    ({"x0_pos": 0.01}, "0.01", "0.0025000000000000001"),
    ({"x0_pos": 1e300}, "1.0000000000000001e+300", "0.0025000000000000001"),
    ({"x0_pos": -1e-3, "travel": 5e-4}, "-0.001", "0.00050000000000000001"),
    ({"x0_pos": math.nextafter(TRAVEL, 1.0)}, "0.0025000000000000005", "0.0025000000000000001"),
])
def test_a_start_beyond_a_stop_is_refused_naming_the_parameter(fmu_dir, flavour, params, value, shown):
    f = Fmu(fmu_dir / f"{NAMES[flavour]}.fmu", "p")
    try:
        with pytest.raises(FmuError) as exc:
            f.initialize(0.0, params)
        assert "fmi2ExitInitializationMode returned fmi2Error" in str(exc.value)
        assert exc.value.reason == (f"p: invalid parameter: x0_pos: the initial state must lie within "
                                    f"the travel stops (|x0_pos| <= travel = {shown}), got {value}")
    finally:
        f.close()


@pytest.mark.parametrize("flavour", list(NAMES))
@pytest.mark.parametrize("x0", [TRAVEL, -TRAVEL, 0.0, 1e-3])
def test_a_start_on_or_inside_the_stops_is_taken(fmu_dir, flavour, x0):
    f = Fmu(fmu_dir / f"{NAMES[flavour]}.fmu", "p")
    try:
        f.initialize(0.0, {"x0_pos": x0, "x0_vel": -A11 * x0})
        assert f.get(["x_pos", "at_stop"]) == [x0, abs(x0) == TRAVEL]
        f.set("u", math.copysign(100.0, x0) if x0 else 0.0)        # pushed into the stop: stays
        f.do_step(0.0, H)
        x, at = f.get(["x_pos", "at_stop"])
        assert abs(x) <= TRAVEL and at == (abs(x) == TRAVEL)
        if abs(x0) == TRAVEL:
            assert x == x0 and at
    finally:
        f.close()


@pytest.mark.parametrize("flavour", ["", "Native"])
def test_a_spec_start_beyond_a_general_stop_names_its_states(spec_dir, flavour):
    f = Fmu(spec_dir / f"FlexibleAxisPlant{flavour}.fmu", "p")
    try:
        with pytest.raises(FmuError) as exc:
            f.initialize(0.0, {"x0[1]": 2e-3, "x0[3]": 1e-3})
        assert exc.value.reason == ("p: invalid parameter: x0[1], x0[3]: the initial state must lie "
                                    "within the travel stops (|P[1,:] x0| <= travel[1] = "
                                    "0.0025000000000000001), got 0.0030000000000000001")
    finally:
        f.close()


@pytest.mark.parametrize("flavour", list(NAMES))
@pytest.mark.parametrize("gap", [5e-3, 2.6e-3])
def test_force_model_1_meets_the_stop_before_the_gap_closes(fmu_dir, flavour, gap):
    """Loads from 1e3 N to the largest double on the electromagnetic plant, travel 2.5 mm
    inside the gap: never "air gap closed"; the stage on the stop exactly when at_stop; a
    load whose RK4 stage overflows is refused as not finite."""
    f = Fmu(fmu_dir / f"{NAMES[flavour]}.fmu", "p")
    try:
        f.initialize(0.0, {"force_model": 1, "gap": gap})
        initial = f.get_state()
        out = {}
        for mag in FORCES[::3]:
            for sign in (1.0, -1.0):
                out[sign * mag] = _run(f, initial, "u", sign * mag, 3, ["x_pos", "x_vel"], "d")
        f.free_state(initial)
    finally:
        f.close()
    at = _check_maglev(out)
    assert at > 500
    assert not any(isinstance(v, str) and "air gap" in v for v in out.values())


def test_force_model_1_flavours_agree_at_the_stop(fmu_dir):
    rows = {}
    for flavour, name in NAMES.items():
        f = Fmu(fmu_dir / f"{name}.fmu", "p")
        try:
            f.initialize(0.0, {"force_model": 1})
            initial = f.get_state()
            rows[flavour] = [_run(f, initial, "u", d, 4, ["x_pos", "x_vel"], "d")
                             for d in (50.0, -80.0, 1e6, -1e12, 1e200)]
            f.free_state(initial)
        finally:
            f.close()
    assert rows["python"] == rows["native"]
