"""The native (C) FMUs: same interface as the Python ones, same results, no Python needed."""

import shutil
import subprocess
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from harness.fmu import Fmu, FmuError
from harness.scenario import Scenario, simulate

pytestmark = pytest.mark.fmu
NAMES = ("MultiscaleController", "MaglevPlant")
HOLD = dict(plant={"x0_pos": 1e-3, "x0_vel": 5.69e-3},
            controller={"xm0_pos": 1e-3, "xm0_vel": 5.69e-3})

#: The paper's experiments (and more): every one equal across flavours to 1e-9.
SCENARIOS = {
    "fig2_lq_1e12": dict(mode="conventional", duration=0.5),
    "fig2_multiscale": dict(mode="multiscale", duration=0.5),
    "mode2": dict(mode="switching", duration=0.5, setpoints=[(0.25, 0.4e-3)]),
    "mode3": dict(mode="reset", duration=0.5, setpoints=[(0.25, 0.4e-3)]),
    "fig3_100nm": dict(amplitude=-100e-9, duration=0.2),
    "fig4_mismatch": dict(duration=0.2, plant={"x0_pos": 0.5e-3, "x0_vel": 5.69 * 0.5e-3},
                          controller={"xm0_pos": 0.6e-3, "xm0_vel": 1.2 * 5.69 * 0.5e-3}),
    "load": dict(duration=0.5, loads=[(0.05, 0.2)], **HOLD),
    "noise": dict(duration=0.3, noise_pos=2.5e-9, noise_vel=1e-6, band_load=(0.01, 20.0), seed=4),
    "robustness": dict(duration=0.3, plant={"a21": 5477.53 * 1.1, "b2": 3.19 * 0.9}),
    "jacobi": dict(duration=0.3, order="jacobi"),
    "fine_step": dict(duration=0.1, h=5e-5),
    "other_Ts": dict(duration=0.2, controller={"Ts": 1e-4}, h=1e-4),
}


@pytest.mark.parametrize("name", NAMES)
def test_native_fmu_is_valid_and_has_the_same_interface(fmu_dir, name):
    native = fmu_dir / f"{name}Native.fmu"
    assert validate_fmu(str(native)) == []
    py, nat = (read_model_description(str(f)) for f in (fmu_dir / f"{name}.fmu", native))
    key = lambda v: (v.name, v.valueReference, v.type, v.causality, v.variability,  # noqa: E731
                     v.unit, v.start, v.description)
    assert [key(v) for v in nat.modelVariables] == [key(v) for v in py.modelVariables]
    with zipfile.ZipFile(native) as z:
        names = set(z.namelist())
        cs = ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false"
    sources = [f.get("name") for f in cs.find("SourceFiles")]
    assert all(f"sources/{f}" in names for f in sources) and "sources/design.h" in names


@pytest.mark.parametrize("name", NAMES)
def test_native_binary_needs_only_libc(fmu_dir, tmp_path, name):
    with zipfile.ZipFile(fmu_dir / f"{name}Native.fmu") as z:
        z.extract(f"binaries/linux64/{name}Native.so", tmp_path)
    lib = tmp_path / f"binaries/linux64/{name}Native.so"
    needed = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True).stdout
    libs = {line.split("[")[1].split("]")[0] for line in needed.splitlines() if "(NEEDED)" in line}
    assert libs <= {"libc.so.6", "libm.so.6"}, libs


@pytest.mark.parametrize("case", sorted(SCENARIOS))
def test_native_equals_python_flavour(fmu_dir, case):
    kw = SCENARIOS[case]
    py = simulate(Scenario(flavour="python", **kw), fmu_dir)
    nat = simulate(Scenario(flavour="native", **kw), fmu_dir)
    assert py.columns == nat.columns
    for col in py.columns:
        scale = np.max(np.abs(py[col]))
        if col == "controller.xi" and kw.get("mode", "multiscale") == "multiscale":
            scale = max(scale, 1e-9)        # in the nominal loop xi is rounding noise (1e-19)
        assert np.max(np.abs(nat[col] - py[col])) <= 1e-9 * scale, col


@pytest.mark.parametrize("params, match", [
    ({"q_int": 1e8}, "q_int: this native FMU was designed at build time for q_int = "
                     "1000000000000 and cannot re-design at run time \\(got 100000000\\)"),
    ({"a21": 5000.0}, "a21: this native FMU was designed at build time"),
    ({"r_u": -1.0}, "r_u: this native FMU was designed at build time"),
    ({"q_pos": float("nan")}, "q_pos: must be a finite number"),
    ({"Ts": 0.0}, "Ts: the sample period must be > 0"),
    ({"mode": 5}, r"mode: must be one of \[0, 1, 2, 3\], got 5"),
    ({"reset_band": 1.5}, "reset_band: must lie in"),
    ({"design": 1}, "design: this native FMU was designed at build time with the continuous"),
])
def test_native_refuses_what_it_cannot_do_with_fmi2error(fmu_dir, params, match):
    f = Fmu(fmu_dir / "MultiscaleControllerNative.fmu", "cn", params)
    with pytest.raises(FmuError, match=match) as info:
        f.initialize(0.0)
    assert info.value.status == 3
    f.close()
    ok = Fmu(fmu_dir / "MultiscaleControllerNative.fmu", "ok")
    ok.initialize(0.0)
    assert ok.get(["K_int"])[0] == pytest.approx(1e6, rel=1e-12)
    ok.close()


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy's build helper needs cmake")
def test_fmpy_rebuilds_the_native_fmu_from_its_sources(fmu_dir, tmp_path):
    from fmpy.build import build_platform_binary
    for name in NAMES:
        folder = tmp_path / name
        with zipfile.ZipFile(fmu_dir / f"{name}Native.fmu") as z:
            z.extractall(folder)
        (folder / f"binaries/linux64/{name}Native.so").unlink()
        (tmp_path / f"build_{name}").mkdir()
        build_platform_binary(str(folder), build_dir=str(tmp_path / f"build_{name}"))
        assert (folder / f"binaries/linux64/{name}Native.so").is_file()
        start = {"r": 1e-3} if name == "MultiscaleController" else {"u": 1.0}
        rebuilt = simulate_fmu(str(folder), stop_time=0.01, step_size=2e-4, output_interval=2e-4,
                               start_values=start)
        shipped = simulate_fmu(str(fmu_dir / f"{name}Native.fmu"), stop_time=0.01, step_size=2e-4,
                               output_interval=2e-4, start_values=start)
        for col in shipped.dtype.names:
            assert np.allclose(rebuilt[col], shipped[col], rtol=1e-12, atol=0), col


def test_native_fmus_in_libcosim_equal_the_harness(fmu_dir):
    pytest.importorskip("libcosimpy")
    from harness.cosim import libcosim_loop
    lc = libcosim_loop(fmu_dir, n_steps=1500, flavour="native")
    ours = simulate(Scenario(order="jacobi", duration=0.3, flavour="native"), fmu_dir)
    for key in ("plant.x_pos", "plant.x_vel", "controller.u"):
        ref = ours[key][1:1501]
        assert np.max(np.abs(lc[key] - ref)) <= 1e-12 * np.max(np.abs(ref)), key
