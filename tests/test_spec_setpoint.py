"""A spec's SSP experiment has a setpoint of the plant's scale (issue 16): its ``setpoint``,
or by default SETPOINT_FRACTION of each tracked output's travel; an output without a finite
travel has no scale, and a spec without a setpoint for it is refused naming the key (it got
a 1-m step, 27,214 N on a two-mass plant, silently)."""

import json
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from multiscale_fmu.interface.spec import SETPOINT_FRACTION, SPEC_DIR, SpecError, load_spec

SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"


def maglev(**changes):
    """The shipped MaglevX spec without its setpoint, changed."""
    raw = json.loads((SPEC_DIR / "maglev_x.json").read_text())
    del raw["setpoint"]
    raw.update(changes)
    return {k: v for k, v in raw.items() if v is not None or k == "travel"}


def ssp_setpoints(path):
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    return {p.get("name"): float(p.find(f"{SSV}Real").get("value"))
            for p in root.iter(f"{SSV}Parameter") if p.get("name").startswith("r[")}


def test_the_default_setpoint_is_a_fraction_of_the_travel():
    assert SETPOINT_FRACTION == 0.4
    assert list(load_spec(maglev()).setpoint) == [1e-3]              # 0.4 x 2.5 mm
    assert list(load_spec(maglev(travel=[4e-4])).setpoint) == [SETPOINT_FRACTION * 4e-4]
    assert list(load_spec(maglev(setpoint=[2e-4])).setpoint) == [2e-4]


def test_an_output_without_travel_needs_a_setpoint():
    with pytest.raises(SpecError, match=r"setpoint: required, since tracked output 1 \(y'1\) has "
                                        r"no finite travel"):
        load_spec(maglev(state_units=["1", "1"], output_units=["1"], output_names=None))
    with pytest.raises(SpecError, match="setpoint: required"):
        load_spec(maglev(travel=[None]))
    assert list(load_spec(maglev(travel=[None], setpoint=[0.5])).setpoint) == [0.5]


@pytest.mark.fmu
def test_each_shipped_spec_ssp_holds_its_setpoint(spec_dir):
    for name, stem in (("maglev_x", "MaglevX"), ("six_axis", "SixAxis"), ("flexible_axis", "FlexibleAxis")):
        spec = load_spec(SPEC_DIR / f"{name}.json")
        for suffix in ("", "Native"):
            got = ssp_setpoints(spec_dir / f"{stem}Loop{suffix}.ssp")
            assert got == {f"r[{i + 1}]": float(v) for i, v in enumerate(spec.setpoint)}
            assert np.all(np.abs(list(got.values())) <= spec.travel)   # inside the stops
    assert ssp_setpoints(spec_dir / "MaglevXLoop.ssp") == {"r[1]": 1e-3}


@pytest.mark.fmu
def test_a_spec_without_a_setpoint_gets_the_travel_scaled_one_in_its_ssp(tmp_path):
    """Built from a spec file without ``setpoint``: the SSP experiment's r is 0.4 x travel
    (it was 1 m), in both flavours' archives."""
    from multiscale_fmu.build import build

    path = tmp_path / "noset.json"
    path.write_text(json.dumps(maglev(name="NoSet", travel=[1e-3])))
    build(tmp_path / "out", spec=path)
    for suffix in ("", "Native"):
        assert ssp_setpoints(tmp_path / "out" / f"NoSetLoop{suffix}.ssp") == {"r[1]": 4e-4}
