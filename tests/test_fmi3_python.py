"""The Python flavour as FMI 3.0 FMUs (build(python=True, fmi_version="3.0"), slaves/fmi3_python.c
over the FMI 2.0 shim): valid, the native FMI 3.0 FMUs' interface, the FMI 2.0 Python pair's
closed loop bit for bit in each of the three ways of ticking the controller's Clock, in fmpy
and in the C host; the tentative sample of Event Mode, refusals that name the FMI 3.0 call, the
state machine, and FMU states that round-trip and refuse damage."""

import dataclasses
import os
import shutil
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from multiscale_fmu.harness.cli import main
from multiscale_fmu.harness.runtime import master
from multiscale_fmu.harness.runtime.scenario import MODES, Scenario, simulate
from multiscale_fmu.interface import CONTROLLER, PLANT

from test_fmi3 import Slave

pytestmark = pytest.mark.fmu

SCENARIO = dict(mode="multiscale", amplitude=1e-3, duration=0.1, noise_pos=2.5e-9, seed=3,
                loads=[(0.05, 0.2)], flavour="python")
TS = 2e-4
U = CONTROLLER.vrs("u")
Y = CONTROLLER.vrs("y")
R = CONTROLLER.vrs("r")
CLOCK = len(CONTROLLER.variables) + 1


def fmu(folder, kind, flavour="python"):
    iface = CONTROLLER if kind == "controller" else PLANT
    return folder / f"{iface.model_identifier}{'Native' if flavour == 'native' else ''}.fmu"


def started(folder, event_mode=False, params=None, name="controller"):
    s = Slave(fmu(folder, "controller"), name, event_mode=event_mode)
    s.initialize(params)
    return s


@pytest.mark.parametrize("kind", ["controller", "plant"])
def test_the_python_fmi3_fmus_validate_and_have_the_native_ones_interface(fmi3_dir, kind):
    python, native = fmu(fmi3_dir, kind), fmu(fmi3_dir, kind, "native")
    assert validate_fmu(str(python)) == []
    with zipfile.ZipFile(python) as z:
        names = set(z.namelist())
        md = ET.fromstring(z.read("modelDescription.xml"))
    with zipfile.ZipFile(native) as z:
        md_native = ET.fromstring(z.read("modelDescription.xml"))
    ident = (CONTROLLER if kind == "controller" else PLANT).model_identifier
    assert {f"binaries/x86_64-linux/{ident}.so", "binaries/x86_64-linux/fmi2-shim.so",
            "binaries/x86_64-linux/libpythonfmu-export.so", "resources/python_env.txt"} <= names
    assert md.get("fmiVersion") == "3.0"
    variables = [(v.tag, v.attrib) for v in md.find("ModelVariables")]
    assert variables == [(v.tag, v.attrib) for v in md_native.find("ModelVariables")]
    structure = [(e.tag, e.attrib) for e in md.find("ModelStructure")]
    assert structure == [(e.tag, e.attrib) for e in md_native.find("ModelStructure")]
    cs, cs_native = dict(md.find("CoSimulation").attrib), dict(md_native.find("CoSimulation").attrib)
    assert (cs.pop("modelIdentifier"), cs.pop("needsExecutionTool")) == (ident, "true")
    assert (cs_native.pop("modelIdentifier"), cs_native.pop("needsExecutionTool")) == (ident + "Native", "false")
    assert cs == cs_native
    assert (md.find("ScheduledExecution") is not None) == (kind == "controller")


@pytest.mark.parametrize("drive", ["cs", "event", "scheduled"])
@pytest.mark.parametrize("mode", sorted(MODES))
def test_a_run_of_the_python_fmi3_pair_equals_the_fmi2_python_pair_bit_for_bit(fmi3_dir, fmu_dir,
                                                                                 drive, mode):
    sc = Scenario(**dict(SCENARIO, mode=mode))
    three = simulate(dataclasses.replace(sc, drive=drive), fmi3_dir)
    two = simulate(sc, fmu_dir)
    assert three.columns == two.columns
    for name in two.columns:
        assert np.array_equal(three[name], two[name]), name
    assert three.parameters == two.parameters


@pytest.fixture(scope="module")
def spec_pairs(tmp_path_factory):
    """MaglevX's Python pair, FMI 2.0 and FMI 3.0 (structured names, a 2-state plant)."""
    from multiscale_fmu.build import build
    from multiscale_fmu.interface.spec import SPEC_DIR

    out = {}
    for version in ("2.0", "3.0"):
        out[version] = tmp_path_factory.mktemp(f"maglev_x_python_{version[0]}")
        build(out[version], spec=SPEC_DIR / "maglev_x.json", native=False, win64=False,
              fmi_version=version)
    return out


@pytest.mark.parametrize("drive", ["cs", "event", "scheduled"])
def test_a_spec_pair_run_of_the_python_fmi3_fmus_equals_fmi2_bit_for_bit(spec_pairs, drive):
    sc = Scenario(**dict(SCENARIO, pair="MaglevX", drive=drive))
    three = simulate(sc, spec_pairs["3.0"])
    two = simulate(dataclasses.replace(sc, drive="cs"), spec_pairs["2.0"])
    assert three.columns == two.columns and len(two.columns) > 10
    for name in two.columns:
        assert np.array_equal(three[name], two[name]), name


def test_the_python_loop_drives_the_python_fmi3_pair_as_the_compiled_one(fmi3_dir, monkeypatch):
    sc = Scenario(**dict(SCENARIO, drive="event", duration=0.03))
    compiled = simulate(sc, fmi3_dir)
    monkeypatch.setattr(master, "loop", lambda: None)
    python = simulate(sc, fmi3_dir)
    for name in compiled.columns:
        assert np.array_equal(compiled[name], python[name]), name


def test_a_refused_parameter_reads_as_the_fmi2_python_fmus_and_the_native_fmi3_ones(
        fmi3_dir, fmu_dir, tmp_path, capsys):
    argv = ["step", "--mode", "multiscale", "--amplitude", "1e-3", "--duration", "0.05",
            "--param", "controller.q_int=-1"]
    lines = {}
    for name, folder, flavour in (("py3", fmi3_dir, "python"), ("py2", fmu_dir, "python"),
                                  ("c3", fmi3_dir, "native")):
        assert main(["--fmus", str(folder), "--flavour", flavour, *argv, "--out",
                     str(tmp_path / name)]) == 1
        lines[name] = capsys.readouterr().err.strip().splitlines()[-1]
    assert lines["py3"].endswith("controller: fmi3ExitInitializationMode returned fmi3Error: "
                                 "controller: invalid parameter: q_int: an LQ state weight must be "
                                 ">= 0 (and at most 1e+30), got -1")
    assert lines["py3"] == lines["c3"]
    assert lines["py3"].replace("fmi3", "fmi2") == lines["py2"]


def test_a_tentative_sample_is_computed_again_when_an_input_is_set_again(fmi3_dir):
    a = started(fmi3_dir, event_mode=True)
    a.set({"r": 1e-3})
    a.fmu.setFloat64(Y, [1e-4, 0.0])
    a.fmu.setClock([CLOCK], [True])
    first = a.fmu.getFloat64(U)                        # computed from y = 1e-4
    a.fmu.setFloat64(Y, [2e-4, 0.0])
    again = a.fmu.getFloat64(U)                        # from y = 2e-4
    a.fmu.updateDiscreteStates()
    committed = a.fmu.getFloat64(U + CONTROLLER.vrs("xi"))
    b = started(fmi3_dir, event_mode=True)              # y = 2e-4 from the start
    b.set({"r": 1e-3})
    b.fmu.setFloat64(Y, [2e-4, 0.0])
    b.fmu.setClock([CLOCK], [True])
    b.fmu.updateDiscreteStates()
    assert first != again and again == b.fmu.getFloat64(U)
    assert committed == b.fmu.getFloat64(U + CONTROLLER.vrs("xi"))
    # the next tick is then 2e-4 later, and a step across it without activating it is refused
    a.fmu.enterStepMode()
    a.fmu.doStep(0.0, TS)
    a.fmu.enterEventMode()
    a.fmu.enterStepMode()
    with pytest.raises(FMICallException):
        a.fmu.doStep(TS, TS)
    assert a.messages[-1] == ("controller: fmi3DoStep: the step from 0.00020000000000000001 by "
                              "0.00020000000000000001 passes the tick of sample at "
                              "0.00020000000000000001, which was not activated (eventModeUsed = "
                              "true: the importer activates the input Clock sample with fmi3SetClock "
                              "in Event Mode at each tick t0 + k Ts)")
    for s in (a, b):
        s.close()


@pytest.mark.parametrize("event_mode", [False, True])
def test_a_failed_sample_names_the_fmi3_call_and_the_reason(fmi3_dir, event_mode):
    s = started(fmi3_dir, event_mode=event_mode)
    s.fmu.setFloat64(Y, [float("inf"), 0.0])
    with pytest.raises(FMICallException):
        if event_mode:
            s.fmu.setClock([CLOCK], [True])
            s.fmu.updateDiscreteStates()
        else:
            s.fmu.doStep(0.0, TS)
    where = "fmi3UpdateDiscreteStates: the sample at t = 0: " if event_mode else "fmi3DoStep: "
    assert s.messages[-1] == f"controller: {where}inputs must be finite, got r = 0, y_pos = inf, y_vel = 0"
    assert not any("fmi2" in m for m in s.messages)
    s.fmu.getFloat64(U)                            # the error state: getters only
    with pytest.raises(FMICallException):
        s.fmu.terminate()
    s.close()


def test_calls_in_the_wrong_state_and_wrong_types_are_refused_as_the_native_fmus_refuse(fmi3_dir):
    said = {}
    for flavour in ("python", "native"):
        messages = []
        for call in (lambda s: s.fmu.doStep(0.0, TS),
                     lambda s: s.fmu.setFloat64([CONTROLLER.slot(("mode",))], [1.0]),
                     lambda s: s.fmu.getInt32([U[0]]),
                     lambda s: s.fmu.setClock([CLOCK], [True])):
            s = Slave(fmu(fmi3_dir, "controller", flavour), "c")
            with pytest.raises(FMICallException):
                call(s)
            messages.append(s.messages[-1])
            s.close()
        said[flavour] = messages
    assert said["python"] == said["native"]
    assert said["python"][0] == "c: fmi3DoStep: not allowed in state Instantiated"


def test_before_initialization_the_gains_read_as_initialization_would_make_them(fmi3_dir, fmu_dir):
    gains = [vr for vr, v in enumerate(CONTROLLER.variables) if v.causality == "calculatedParameter"]
    read = {}
    for flavour in ("python", "native"):
        s = Slave(fmu(fmi3_dir, "controller", flavour), "c")
        s.set({"q_int": 1e13})
        read[flavour] = np.array(s.fmu.getFloat64(gains))      # in Instantiated
        s.initialize()
        assert np.array_equal(read[flavour], s.fmu.getFloat64(gains))
        s.close()
    assert np.allclose(read["python"], read["native"], rtol=1e-9, atol=0)
    assert np.all(np.isfinite(read["python"]))


@pytest.mark.parametrize("event_mode", [False, True])
def test_fmu_state_round_trips_bit_for_bit_and_refuses_damage(fmi3_dir, event_mode):
    def steps(s, k0, k1):
        """Steps k0..k1-1; with Event Mode each begins in Event Mode at its tick."""
        out = []
        for k in range(k0, k1):
            s.fmu.setFloat64(Y, [1e-3 * np.sin(k / 7.0), 0.0])
            if event_mode:
                s.fmu.setClock([CLOCK], [True])
                s.fmu.updateDiscreteStates()
                s.fmu.enterStepMode()
            s.fmu.doStep(k * TS, TS)
            if event_mode:
                s.fmu.enterEventMode()
            out.append(s.fmu.getFloat64(U + CONTROLLER.vrs("xi")))
        return np.array(out)

    a = started(fmi3_dir, event_mode=event_mode, params={"r": 1e-3})
    steps(a, 0, 40)
    state = a.fmu.getFMUState()
    data = bytes(a.fmu.serializeFMUState(state))
    later = steps(a, 40, 80)
    a.fmu.setFMUState(state)
    assert np.array_equal(steps(a, 40, 80), later)
    b = Slave(fmu(fmi3_dir, "controller"), "b", event_mode=event_mode)
    b.fmu.setFMUState(b.fmu.deserializeFMUState(data))
    assert np.array_equal(steps(b, 40, 80), later)
    damaged = bytearray(data)
    damaged[len(damaged) // 2] ^= 1
    with pytest.raises(FMICallException):
        b.fmu.deserializeFMUState(bytes(damaged))
    assert b.messages[-1] == ("b: fmi3DeserializeFMUState: the state is damaged (truncated or "
                              "altered: its checksum does not match)")
    for s in (a, b):
        s.close()


def test_scheduled_execution_refuses_a_skipped_tick(fmi3_dir):
    from fmpy.fmi3 import FMU3ScheduledExecution

    s = Slave(fmu(fmi3_dir, "controller"), "c")
    s.close()
    se = FMU3ScheduledExecution(guid=s.md.guid, unzipDirectory=s.dir,
                                modelIdentifier=s.md.coSimulation.modelIdentifier, instanceName="se")
    messages = []
    se.instantiate(loggingOn=True, logMessage=lambda env, st, cat, msg: messages.append(msg.decode()))
    se.enterInitializationMode(startTime=0.0)
    se.exitInitializationMode()
    import ctypes

    activate = getattr(se.dll, "fmi3ActivateModelPartition")
    activate.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_double]
    activate.restype = ctypes.c_int
    assert activate(se.component, CLOCK, 0.0) == 0
    assert activate(se.component, CLOCK, 2 * TS) == 3
    assert messages[-1] == ("se: fmi3ActivateModelPartition: the tick of sample at "
                            "0.00020000000000000001 was not activated (activationTime = "
                            "0.00040000000000000002): the importer activates every tick t0 + k Ts, "
                            "t0 = 0, Ts = 0.00020000000000000001")
    se.freeInstance()


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("drive", ["cs", "event", "scheduled"])
def test_the_c_host_runs_the_python_fmi3_pair_as_the_harness_does(fmi3_dir, drive):
    from multiscale_fmu.harness.hosts.fmi3_host import run_host
    from multiscale_fmu.harness.runtime import signals as sig

    sc = Scenario(flavour="python", amplitude=1e-3, duration=0.05, loads=[(0.02, 0.5)],
                  noise_pos=2e-8, noise_vel=1e-5, seed=11, drive=drive)
    result = simulate(sc, fmi3_dir)
    n = sc.n_steps
    inputs = {tuple(c.split(".")): result[c] for c in ("controller.r", "plant.d", "plant.n_pos",
                                                        "plant.n_vel")}
    noise = {name: sig.WhiteSource(sigma, sc.seed, channel=j).take(n + 1)
             for j, (name, sigma) in enumerate((("n_pos", sc.noise_pos), ("n_vel", sc.noise_vel)))}
    start = {("controller", "mode"): MODES[sc.mode], ("controller", "q_int"): sc.q_int,
             ("plant", "n_pos"): noise["n_pos"][0], ("plant", "n_vel"): noise["n_vel"][0]}
    run = run_host(fmu(fmi3_dir, "controller"), fmu(fmi3_dir, "plant"), inputs, n, sc.h, start,
                   platform="x86_64-linux", drive=drive)
    # the host's embedded Python runs with a bare environment: where the harness's numpy is
    # told to use other BLAS kernels (CI's lower-bound run sets OPENBLAS_CORETYPE) the host's
    # design of the gains rounds differently in the last bits, so the bound is 1e-12 of each
    # column's scale (test_c_host.py's); with the same kernels the runs are equal bit for bit
    compared = 0
    exact = "OPENBLAS_CORETYPE" not in os.environ
    for column, values in run.columns.items():
        if column in result.columns:
            ours, theirs = values[:n], result[column]
            scale = max(np.max(np.abs(theirs)), 1e-300)
            assert np.max(np.abs(ours - theirs)) <= 1e-12 * scale, column
            assert np.array_equal(ours, theirs) or not exact, column
            compared += 1
    assert compared == 10
