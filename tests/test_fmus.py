"""The built FMUs through fmpy: validation, the closed loop against the oracle, errors."""

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.validation import validate_fmu

import oracle
from multiscale_fmu.harness.runtime import signals as sig
from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError
from multiscale_fmu.harness.runtime.master import Connection, RunError, run
from multiscale_fmu.harness.runtime.loop import loop_signals
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = pytest.mark.fmu
NAMES = ("MultiscaleController", "MaglevPlant")


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b))


@pytest.mark.parametrize("name", NAMES)
def test_fmu_passes_fmpy_validation(fmu_dir, name):
    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_complete(fmu_dir, name):
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert float(root.find("DefaultExperiment").get("stepSize")) == 2e-4
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    svs = root.find("ModelVariables").findall("ScalarVariable")
    for sv in svs:
        assert sv.get("description"), sv.get("name")
        assert sv.get("variability") is not None, sv.get("name")
        real = sv.find("Real")
        if real is not None and real.get("unit"):
            assert real.get("unit") in units
    by_name = {sv.get("name"): sv for sv in svs}
    assert by_name["y_pos"].find("Real").get("unit") == "m"
    assert by_name["u"].find("Real").get("unit") == "N"
    index = {sv.get("name"): str(i + 1) for i, sv in enumerate(svs)}
    initial = {u.get("index") for u in root.find("ModelStructure/InitialUnknowns")}
    outputs = [n for n, sv in by_name.items() if sv.get("causality") == "output"]
    assert {index[n] for n in outputs} <= initial
    if name == "MultiscaleController":
        assert by_name["mode"].get("variability") == "fixed"
        assert by_name["mode"].find("Integer").get("start") == "1"
        assert {index["K_pos"], index["K_vel"], index["K_int"]} <= initial


SUBPROCESS = textwrap.dedent("""
    import json, sys
    from multiscale_fmu.harness.runtime.scenario import Scenario, simulate
    out = {}
    for mode in ("multiscale", "conventional"):
        for order in ("gauss-seidel", "jacobi"):
            res = simulate(Scenario(mode=mode, order=order, duration=0.3), sys.argv[1])
            out[f"{mode}/{order}"] = {c: res[c].tolist() for c in
                                     ("plant.x_pos", "plant.x_vel", "controller.xi", "controller.xm_pos")}
    json.dump(out, sys.stdout)
""")


@pytest.fixture(scope="module")
def fresh_process_runs(fmu_dir, tmp_path_factory):
    """The closed loop run by the harness in a fresh process, from a folder that is not the
    checkout, with no environment but PATH (that each FMU is complete, the build's smoke run
    proves: a process with fmpy alone, the FMU's own copy of multiscale_fmu)."""
    cwd = tmp_path_factory.mktemp("fresh")
    proc = subprocess.run([sys.executable, "-c", SUBPROCESS, str(fmu_dir)], cwd=cwd,
                          capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize("mode", ["multiscale", "conventional"])
@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_fmus_match_the_oracle_in_a_fresh_process(fresh_process_runs, mode, order):
    res = fresh_process_runs[f"{mode}/{order}"]
    n = len(res["plant.x_pos"])
    assert n == 1501
    ref = oracle.simulate(mode, 1e-3, n, order)
    assert rel_err(res["plant.x_pos"], ref[:, 0]) < 1e-9
    assert rel_err(res["plant.x_vel"], ref[:, 1]) < 1e-9
    # controller.xi at row k is the integral after the sample at t_(k-1): xi[k]
    if mode == "conventional":
        assert rel_err(res["controller.xi"], ref[:, 4]) < 1e-9
    assert res["plant.x_pos"][-1] == pytest.approx(1e-3, rel=1e-6)


def test_nominal_multiscale_fmus_keep_integral_at_zero(fresh_process_runs):
    ms = fresh_process_runs["multiscale/gauss-seidel"]
    conv = fresh_process_runs["conventional/gauss-seidel"]
    assert np.max(np.abs(ms["controller.xi"])) < 1e-12 * np.max(np.abs(conv["controller.xi"]))
    # the reference model is the plant, one sample ahead in the record (x_m after the sample)
    assert rel_err(ms["controller.xm_pos"][1:], ms["plant.x_pos"][1:]) < 1e-9


def test_100nm_and_1mm_normalized_responses_agree(fmu_dir):
    big = simulate(Scenario(amplitude=1e-3, duration=0.1), fmu_dir)
    small = simulate(Scenario(amplitude=100e-9, duration=0.1), fmu_dir)
    assert rel_err(small["plant.x_pos"] / 100e-9, big["plant.x_pos"] / 1e-3) < 1e-9
    neg = simulate(Scenario(amplitude=-100e-9, duration=0.1), fmu_dir)
    assert rel_err(neg["plant.x_pos"] / -100e-9, big["plant.x_pos"] / 1e-3) < 1e-9


@pytest.mark.parametrize("params, match", [
    ({"r_u": -1.0}, "r_u: the LQ input weight must be > 0"),
    ({"r_u": 0.0}, "r_u: the LQ input weight must be > 0"),
    ({"Ts": 0.0}, "Ts: the sample period must be > 0"),
    ({"q_pos": float("nan")}, "q_pos: must be a finite number"),
    ({"b1": 0.0, "b2": 0.0}, "not stabilizable"),
    ({"mode": 5}, "mode: must be one of"),
])
def test_bad_parameter_gives_fmi2error_and_the_process_lives_on(fmu_dir, params, match):
    bad = Fmu(fmu_dir / "MultiscaleController.fmu", "bad", params)
    with pytest.raises(FmuError, match=match) as info:
        bad.initialize(0.0)
    assert info.value.status == 3                     # fmi2Error, not fmi2Fatal
    assert info.value.function == "fmi2ExitInitializationMode"
    bad.close()
    good = Fmu(fmu_dir / "MultiscaleController.fmu", "good", {"q_int": 1e12})
    good.initialize(0.0)
    k_int = good.get(["K_int"])[0]
    good.close()
    assert k_int == pytest.approx(1e6, rel=1e-9)


def test_a_percent_sign_in_names_and_messages_is_harmless(fmu_dir):
    """pythonfmu passes messages as printf formats; the shim passes them as "%s" arguments."""
    bad = Fmu(fmu_dir / "MultiscaleController.fmu", "pct%s%n%n", {"r_u": -1.0})
    with pytest.raises(FmuError, match="r_u"):
        bad.initialize(0.0)
    bad.close()
    assert any("pct%s%n%n: invalid parameter: r_u" in text for _, _, text in bad.messages)


def test_a_percent_sign_in_the_resource_folder_is_refused_not_a_crash(fmu_dir, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = fmu_dir / "MaglevPlant.fmu"
    where = extract(str(path), str(tmp_path / "odd%n%s name"))
    slave = FMU2Slave(guid=read_model_description(str(path)).guid, unzipDirectory=where,
                      modelIdentifier="MaglevPlant", instanceName="plant")
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate()
    # a folder with a space and non-ASCII characters (escaped in the URI) works
    where = extract(str(path), str(tmp_path / "dossier été"))
    slave = FMU2Slave(guid=read_model_description(str(path)).guid, unzipDirectory=where,
                      modelIdentifier="MaglevPlant", instanceName="plant")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, 2e-4)
    slave.terminate()
    slave.freeInstance()


def test_plant_parameter_error_is_named(fmu_dir):
    bad = Fmu(fmu_dir / "MaglevPlant.fmu", "plant", {"x0_pos": float("nan")})
    with pytest.raises(FmuError, match="x0_pos: must be a finite number"):
        bad.initialize(0.0)
    bad.close()


def test_failure_mid_run_keeps_the_rows_before_it(fmu_dir):
    sc = Scenario(duration=0.05)
    n = sc.n_steps
    d = np.zeros(n)
    d[100] = np.nan
    fmus = [Fmu(fmu_dir / "MultiscaleController.fmu", "controller"),
            Fmu(fmu_dir / "MaglevPlant.fmu", "plant")]
    signals = {("controller", "r"): np.full(n, 1e-3), ("plant", "d"): d}
    with pytest.raises(RunError, match=r"step 100\): plant: fmi2DoStep returned fmi2Error: "
                                       r".*inputs must be finite") as info:
        run(fmus, list(loop_signals(fmus[0].md, fmus[1].md).connections), signals, 2e-4, n)
    assert len(info.value.partial.table) == 100
    ref = oracle.simulate("multiscale", 1e-3, 100)
    assert rel_err(info.value.partial["plant.x_pos"], ref[:, 0]) < 1e-9


@pytest.mark.parametrize("t, h, match", [
    (0.0, 0.0, r"expected communicationStepSize > 0, got 0(\.0)?$"),
    (0.0, -2e-4, "expected communicationStepSize > 0"),
    (1e-3, 2e-4, r"expected currentCommunicationPoint = 0(\.0)?, got 0.001"),
])
@pytest.mark.parametrize("model", ["MaglevPlant", "MultiscaleController", "MaglevPlantNative",
                                   "MultiscaleControllerNative"])
def test_do_step_rejects_a_wrong_communication_point(fmu_dir, t, h, match, model):
    f = Fmu(fmu_dir / f"{model}.fmu", "fmu")
    f.initialize(0.0)
    try:
        with pytest.raises(FmuError, match=match) as info:
            f.do_step(t, h)
        assert info.value.status == 3
    finally:
        f.close()


def test_two_controller_instances_in_one_process_stay_independent(fmu_dir):
    """One loop per mode, stepped interleaved in one master, each equal to its oracle."""
    fmus = [Fmu(fmu_dir / "MultiscaleController.fmu", "c_ms", {"mode": 1}),
            Fmu(fmu_dir / "MaglevPlant.fmu", "p_ms"),
            Fmu(fmu_dir / "MultiscaleController.fmu", "c_lq", {"mode": 0}),
            Fmu(fmu_dir / "MaglevPlant.fmu", "p_lq")]
    conns = []
    for c, p in (("c_ms", "p_ms"), ("c_lq", "p_lq")):
        conns += [Connection(p, "y_pos", c, "y_pos"), Connection(p, "y_vel", c, "y_vel"),
                  Connection(c, "u", p, "u")]
    n = 1000
    r = np.full(n, 1e-3)
    res = run(fmus, conns, {("c_ms", "r"): r, ("c_lq", "r"): r}, 2e-4, n)
    for inst, mode in (("p_ms", "multiscale"), ("p_lq", "conventional")):
        assert rel_err(res[f"{inst}.x_pos"], oracle.simulate(mode, 1e-3, n)[:, 0]) < 1e-9


def test_noise_and_load_enter_where_the_design_says(fmu_dir):
    """y = x + n at every step, and a load step moves the plant by the oracle's amount."""
    sc = Scenario(duration=0.05, noise_pos=3e-9, noise_vel=1e-6, loads=[(0.02, 0.2)], seed=7)
    res = simulate(sc, fmu_dir)
    n_pos = sig.white_noise(sc.n_steps + 1, 3e-9, 7, channel=0)
    assert np.array_equal(res["plant.y_pos"] - res["plant.x_pos"],
                          (res["plant.x_pos"] + n_pos[:-1]) - res["plant.x_pos"])
    assert np.array_equal(res["controller.y_pos"], res["plant.y_pos"])
    assert np.all(res["plant.d"][res["time"] >= 0.02 - 1e-12] == 0.2)
    assert np.all(res["plant.d"][res["time"] < 0.02 - 1e-12] == 0.0)


def test_cli_step_writes_results_and_metrics(fmu_dir, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "multiscale_fmu", "--fmus", str(fmu_dir), "step",
                           "--mode", "multiscale", "--amplitude", "1e-3", "--duration", "0.1",
                           "--order", "jacobi", "--noise-pos", "3e-9", "--load", "0.2@0.06",
                           "--setpoint", "2e-3@0.08", "--random-load", "0.01@50",
                           "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_m", "u_peak"):
        assert np.isfinite(metrics[key]), key
    assert metrics["overshoot_pct"] < 5.0
    assert (out / "response.png").stat().st_size > 10000
    header = (out / "result.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "plant.n_pos" in header and "controller.u" in header
    data = np.loadtxt(out / "result.csv", delimiter=",", skiprows=1)
    r = data[:, header.index("controller.r")]
    t = data[:, 0]
    assert np.all(r[t >= 0.08 - 1e-12] == 2e-3) and np.all(r[t < 0.08 - 1e-12] == 1e-3)
    assert len(t) == 501 and t[-1] == pytest.approx(0.1, abs=1e-12)


def test_cli_missing_fmus_is_one_line_naming_the_build_command(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "multiscale_fmu", "--fmus", str(tmp_path), "step",
                           "--mode", "multiscale", "--amplitude", "1e-3", "--duration", "0.1",
                           "--out", str(tmp_path / "x")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert proc.stderr.startswith("python -m multiscale_fmu: ")
    assert "run `python -m multiscale_fmu build` first" in proc.stderr


EXIT_CLEANLY = textwrap.dedent("""
    import sys
    from fmpy import simulate_fmu
    res = simulate_fmu(sys.argv[1], stop_time=0.01, step_size=2e-4, output_interval=2e-4,
                       start_values={"u": 1.0})
    print(len(res))
""")


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_no_memory_error_in_the_fmu_binaries_up_to_process_exit(fmu_dir, tmp_path):
    """pythonfmu's library double-frees at process exit unless the shim resets it first.

    The corruption shows only for some heap layouts (an abort "corrupted
    double-linked list" in about one build of three under pytest), so the
    check is memcheck's: no error whose stack passes through the FMU binaries.
    """
    log = tmp_path / "memcheck.txt"
    proc = subprocess.run(["valgrind", "--error-limit=no", f"--log-file={log}", sys.executable,
                           "-I", "-c", EXIT_CLEANLY, str(fmu_dir / "MaglevPlant.fmu")],
                          cwd=tmp_path, env=dict(os.environ, PYTHONMALLOC="malloc"),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip() == "51", proc.stderr[-300:]
    blocks = re.split(r"\n==\d+== \n", log.read_text())
    ours = [b for b in blocks if re.search(r"== (Invalid|Mismatched|Conditional)", b)
            and re.search(r"pythonfmu-export|MaglevPlant\.so", b)]
    assert not ours, ours[0]


def test_each_instance_gets_its_own_messages(fmu_dir):
    """fmpy's logger proxy keeps one global callback; the harness dispatches per instance."""
    c1 = Fmu(fmu_dir / "MultiscaleController.fmu", "c1")
    c2 = Fmu(fmu_dir / "MultiscaleController.fmu", "c2")
    p = Fmu(fmu_dir / "MaglevPlant.fmu", "p")
    try:
        for f in (c1, c2, p):
            f.initialize(0.0)
        with pytest.raises(FmuError, match="c1: fmi2DoStep: expected currentCommunicationPoint"):
            c1.do_step(1.0, 2e-4)
        assert len(c1.messages) == 1 and not c2.messages and not p.messages
    finally:
        for f in (c1, c2, p):
            f.close()


def test_discrete_design_option_through_the_fmu(fmu_dir):
    """design = 1: the FMU's gains are python-control's dlqr gains, and its loop the oracle's."""
    res = simulate(Scenario(mode="conventional", duration=0.2, controller={"design": 1}), fmu_dir)
    ref = oracle.simulate("conventional", 1e-3, len(res.table), discrete=True)
    assert rel_err(res["plant.x_pos"], ref[:, 0]) < 1e-9
    f = Fmu(fmu_dir / "MultiscaleController.fmu", "d", {"design": 1})
    f.initialize(0.0)
    k = f.get(["K_pos", "K_vel", "K_int"])
    f.close()
    KC, KI, _, _ = oracle.gains(1e12, discrete_Ts=2e-4)
    assert rel_err(k, np.hstack([KC, KI])[0]) < 1e-9


def test_fmus_whose_copies_differ_do_not_share_a_process(fmu_dir, tmp_path):
    """One interpreter per process: the plant FMU would get the controller FMU's copy of
    multiscale_fmu; one that ships another is refused at fmi2Instantiate, naming the file. The
    host here has fmpy alone (no multiscale_fmu of its own): the first FMU runs its own copy."""
    odd = tmp_path / "MaglevPlant.fmu"
    with zipfile.ZipFile(fmu_dir / "MaglevPlant.fmu") as zin, zipfile.ZipFile(odd, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "resources/multiscale_fmu/control/law.py":
                data += b"\n# another release\n"
            zout.writestr(item, data)
    script = textwrap.dedent("""
        import sys
        from fmpy import simulate_fmu
        simulate_fmu(sys.argv[1], stop_time=0.001, step_size=2e-4, output_interval=2e-4)
        first = sys.modules["multiscale_fmu"].__file__
        try:
            simulate_fmu(sys.argv[2], stop_time=0.001, step_size=2e-4, output_interval=2e-4)
            print("ACCEPTED")
        except Exception as exc:
            print("REFUSED", type(exc).__name__)
        print("FIRST", first)
    """)
    proc = subprocess.run([sys.executable, "-I", "-c", script, str(fmu_dir / "MultiscaleController.fmu"),
                           str(odd)], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-1000:]
    assert "REFUSED" in proc.stdout and "ACCEPTED" not in proc.stdout, proc.stdout
    assert "/resources/multiscale_fmu/__init__.py" in proc.stdout       # the FMU's own copy ran
    assert "this FMU's multiscale_fmu/control/law.py differs from it" in proc.stdout + proc.stderr
