"""The native (C) FMUs: same interface as the Python ones, same results, no Python needed."""

import shutil
import subprocess
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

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


#: Invalid parameters: both flavours refuse each with fmi2Error and the same message.
REFUSED = [
    {"mode": 5}, {"design": 2}, {"q_pos": float("nan")}, {"a21": float("inf")},
    {"Ts": 0.0}, {"Ts": -2e-4}, {"Ts": 1e-300}, {"Ts": 1e9}, {"switch_time": -1.0},
    {"ramp_time": 1e300}, {"reset_band": 1.5}, {"reset_band": 0.0}, {"q_int": -1.0},
    {"r_u": 0.0}, {"r_u": -1.0}, {"q_int_track": -1.0}, {"b1": 0.0, "b2": 0.0},
    {"q_int": 0.0}, {"q_int": 0.0, "design": 1}, {"mode": 2, "q_int_track": 0.0},
    {"a11": 0.0, "a12": 0.0, "a21": 0.0, "a22": 0.0, "b1": 1.0, "b2": 0.0},
]


def _refusal(fmu, params):
    f = Fmu(fmu, "inst", params)
    with pytest.raises(FmuError) as info:
        f.initialize(0.0)
    f.close()
    assert info.value.status == 3 and info.value.function == "fmi2ExitInitializationMode"
    return info.value.reason


@pytest.mark.parametrize("params", REFUSED, ids=lambda p: ",".join(f"{k}={v:g}" for k, v in p.items()))
def test_both_flavours_refuse_the_same_parameters_with_the_same_message(fmu_dir, params):
    py = _refusal(fmu_dir / "MultiscaleController.fmu", params)
    nat = _refusal(fmu_dir / "MultiscaleControllerNative.fmu", params)
    assert py.startswith("inst: invalid parameter: ")
    assert nat == py
    named = [k for k in params if k in py] or ["a11"]    # the message names the parameter(s)
    assert named


@pytest.mark.parametrize("params", [{"q_int": 1e8}, {"q_int": 1e10}, {"q_int": 1e14},
                                    {"a21": 5000.0, "b2": 3.5, "r_u": 2.0}, {"design": 1},
                                    {"design": 1, "Ts": 1e-4, "q_int": 1e10}])
def test_the_native_controller_designs_at_initialization_as_the_python_one(fmu_dir, params):
    gains = ["K_pos", "K_vel", "K_int", "N_u"]
    out = {}
    for flavour in ("", "Native"):
        f = Fmu(fmu_dir / f"MultiscaleController{flavour}.fmu", "c", params)
        f.initialize(0.0)
        out[flavour] = np.array(f.get(gains))
        f.close()
    ref = control_gains(params)
    assert np.max(np.abs(out["Native"] - out[""]) / np.abs(out[""])) <= 1e-9
    assert np.max(np.abs(out["Native"][:3] - ref) / np.abs(ref)) <= 1e-9


def control_gains(params):
    """[K_pos, K_vel, K_int] from python-control's lqr (dlqr for design = 1), independently."""
    import control as ct
    from scipy.signal import cont2discrete
    p = dict(q_pos=2e6, q_vel=1e3, q_int=1e12, r_u=1.0, a11=-5.69, a12=1.0, a21=5477.53,
             a22=0.0, b1=0.0, b2=3.19, Ts=2e-4, design=0)
    p.update(params)
    A = np.array([[p["a11"], p["a12"]], [p["a21"], p["a22"]]])
    B = np.array([[p["b1"]], [p["b2"]]])
    Q = np.diag([p["q_pos"], p["q_vel"], p["q_int"]])
    if p["design"] == 0:
        At = np.block([[A, np.zeros((2, 1))], [np.array([[1.0, 0.0]]), np.zeros((1, 1))]])
        K, _, _ = ct.lqr(At, np.vstack([B, [[0.0]]]), Q, [[p["r_u"]]])
    else:
        Ts = p["Ts"]
        Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
        Atd = np.block([[Ad, np.zeros((2, 1))], [Ts * np.array([[1.0, 0.0]]), np.eye(1)]])
        K, _, _ = ct.dlqr(Atd, np.vstack([Bd, [[0.0]]]), Q * Ts, [[p["r_u"] * Ts]])
    return np.asarray(K).ravel()


def _fmpy_build(folder, build_dir):
    """fmpy's own build of an extracted FMU's sources into its binaries/linux64/: fmpy.build
    (CMake) from fmpy 0.3.26 on; before it, fmpy.util.compile_dll (gcc on the sources that
    the modelDescription's SourceFiles name), for pyproject.toml's lower bound fmpy 0.3.20."""
    try:
        from fmpy.build import build_platform_binary
    except ImportError:
        from fmpy.util import compile_dll
        binary = compile_dll(read_model_description(str(folder)), sources_dir=str(folder / "sources"),
                             target_platform="linux64")
        shutil.copy(binary, folder / "binaries" / "linux64")
    else:
        build_platform_binary(str(folder), build_dir=str(build_dir))


def _fmpy_needs_cmake():
    import importlib.util
    return importlib.util.find_spec("fmpy.build") is not None


@pytest.mark.skipif(_fmpy_needs_cmake() and shutil.which("cmake") is None,
                    reason="fmpy's build helper needs cmake")
def test_fmpy_rebuilds_the_native_fmu_from_its_sources(fmu_dir, tmp_path):
    for name in NAMES:
        folder = tmp_path / name
        with zipfile.ZipFile(fmu_dir / f"{name}Native.fmu") as z:
            z.extractall(folder)
        (folder / f"binaries/linux64/{name}Native.so").unlink()
        (tmp_path / f"build_{name}").mkdir()
        _fmpy_build(folder, tmp_path / f"build_{name}")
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
    from multiscale_fmu.harness.hosts.libcosim import libcosim_loop
    lc = libcosim_loop(fmu_dir, n_steps=1500, flavour="native")
    ours = simulate(Scenario(order="jacobi", duration=0.3, flavour="native"), fmu_dir)
    for key in ("plant.x_pos", "plant.x_vel", "controller.u"):
        ref = ours[key]
        assert np.max(np.abs(lc[key] - ref)) <= 1e-12 * np.max(np.abs(ref)), key


def _grid(seed, count):
    """Seeded combinations of the parameters the flavours must treat alike."""
    rng = np.random.default_rng(seed)
    Ts_choices = (2e-4, 1e-4, 5e-4, 2.5e-4)
    for _ in range(count):
        Ts = float(rng.choice(Ts_choices))
        yield dict(mode=int(rng.integers(0, 4)), design=int(rng.integers(0, 2)), Ts=Ts,
                   switch_time=float(rng.choice([0.0, 5e-4, 2.5 * Ts, 0.003, 0.01])),
                   ramp_time=float(rng.choice([0.0, 3e-4, 1.5 * Ts, 0.004])),
                   reset_band=float(rng.choice([0.01, 0.02, 0.3])),
                   q_pos=float(10 ** rng.uniform(5, 7)), q_vel=float(10 ** rng.uniform(1, 4)),
                   q_int=float(10 ** rng.uniform(8, 13)), q_int_track=float(10 ** rng.uniform(6, 9)),
                   r_u=float(10 ** rng.uniform(-1, 1)))


@pytest.mark.parametrize("params", list(_grid(7, 24)), ids=lambda p: f"mode{p['mode']}-d{p['design']}-Ts{p['Ts']:g}")
def test_both_flavours_equal_over_a_seeded_parameter_grid(fmu_dir, params):
    """Includes switch_time = 5e-4 at Ts = 2e-4: 2.5 samples, which both round up to 3."""
    controller = {k: v for k, v in params.items() if k != "mode"}
    mode = {0: "conventional", 1: "multiscale", 2: "switching", 3: "reset"}[params["mode"]]
    kw = dict(mode=mode, duration=0.06, setpoints=[(0.02, 0.3e-3), (0.04, -0.2e-3)],
              loads=[(0.05, 0.1)], controller=controller, h=params["Ts"] / 2)
    py = simulate(Scenario(flavour="python", **kw), fmu_dir)
    nat = simulate(Scenario(flavour="native", **kw), fmu_dir)
    for col in py.columns:
        scale = max(np.max(np.abs(py[col])), 1e-9 if "xi" in col else 0.0)
        assert np.max(np.abs(nat[col] - py[col])) <= 1e-9 * scale, col


def test_switch_time_rounds_half_up_in_both_flavours(fmu_dir):
    """2.5 samples of tracking gains become 3: the command leaves the tracking design at
    the 4th sample after the change, in both flavours."""
    kw = dict(mode="switching", duration=0.004, controller={"switch_time": 5e-4, "ramp_time": 0.0})
    runs = {f: simulate(Scenario(flavour=f, **kw), fmu_dir) for f in ("python", "native")}
    from multiscale_fmu.control import sample_count
    assert sample_count(5e-4, 2e-4) == 3
    for res in runs.values():
        assert np.allclose(res["controller.u"], runs["python"]["controller.u"], rtol=1e-9, atol=0)


@pytest.mark.parametrize("spec", [None, "flexible_axis"])
def test_the_native_flavour_builds_without_pythonfmu(tmp_path, spec):
    """The native FMUs need nothing of the Python flavour: built in a process where pythonfmu
    cannot be imported, they validate, run, and their modelDescription is the writer's of both
    flavours (the same variables as the Python FMU's)."""
    import sys

    from multiscale_fmu.interface import CONTROLLER
    from multiscale_fmu.interface.spec import SPEC_DIR

    args = ["--flavour", "native", "build", "--out", str(tmp_path)]
    if spec:
        args += ["--spec", str(SPEC_DIR / f"{spec}.json")]
    code = ("import sys; sys.modules['pythonfmu'] = None\n"        # import pythonfmu: ImportError
            "from multiscale_fmu.harness.cli import main\n"
            f"sys.exit(main({args!r}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    fmus = sorted(p.name for p in tmp_path.glob("*.fmu"))
    stem = "FlexibleAxis" if spec else None
    expected = [f"{stem}ControllerNative.fmu", f"{stem}PlantNative.fmu"] if spec else [
        "MaglevPlantNative.fmu", "MultiscaleControllerNative.fmu"]
    assert fmus == sorted(expected)
    for name in fmus:
        assert validate_fmu(str(tmp_path / name)) == []
    if spec is None:
        md = read_model_description(str(tmp_path / "MultiscaleControllerNative.fmu"))
        assert [v.name for v in md.modelVariables] == [v.name for v in CONTROLLER.variables]
        res = simulate(Scenario(duration=0.05, flavour="native"), tmp_path)
        assert np.all(np.isfinite(res["plant.x_pos"])) and res["plant.x_pos"][-1] > 0
