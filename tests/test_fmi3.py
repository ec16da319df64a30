"""The native FMUs as FMI 3.0 co-simulation FMUs (build(fmi_version="3.0"), native/fmi3/):
valid, the same interface as the FMI 2.0 ones, the same closed loop bit for bit (every
controller mode, a paper pair and a spec pair), refusals naming their reason, the state
machine, the plant's trivial Event Mode, and FMU states that round-trip and refuse damage. The
controller's FMI 3.0 additions (its Clock ``sample``, clocked u/x_m/xi, Event Mode and Scheduled
Execution) are tests/test_fmi3_clock.py's.

Everything runs through fmpy's FMU3Slave (and FMU2Slave for the FMI 2.0 twins) in a small
Gauss-Seidel loop of this file's own: set inputs, doStep, get outputs.
"""

import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

from multiscale_fmu.build import BuildError, build
from multiscale_fmu.build.native import MINGW
from multiscale_fmu.control.law import MODE_TABLE
from multiscale_fmu.interface import CONTROLLER, PLANT, Interface, load_spec
from multiscale_fmu.interface.spec import SPEC_DIR

pytestmark = pytest.mark.fmu

H = 2e-4                     # the communication step
STEPS = 500                  # 0.1 s
LOAD = (0.05, 0.2)           # a 0.2 N load step at 50 ms
SETPOINTS = ((0.0, 1e-3), (0.06, 0.4e-3))   # a 1-mm setpoint step, then down (modes 2 and 3)
NOISE = 2.5e-9               # position noise (m, standard deviation)

SPEC = load_spec(SPEC_DIR / "maglev_x.json")
PAIRS = {"paper": ("", (CONTROLLER, PLANT)),
         "maglev_x": ("maglev_x", (Interface.controller(SPEC), Interface.plant(SPEC)))}


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """(pair, FMI version) -> the folder of its native FMUs (FMI 2.0 ones without win64)."""
    out = {}
    for pair, (spec, _) in PAIRS.items():
        for version in ("2.0", "3.0"):
            folder = tmp_path_factory.mktemp(f"{pair}_{version[0]}")
            win64 = None if (pair, version) == ("paper", "3.0") else False
            build(folder, python=False, spec=(SPEC_DIR / f"{spec}.json") if spec else None,
                  win64=win64, fmi_version=version)
            out[pair, version] = folder
    return out


def fmu_file(folders, pair, version, kind):
    ifaces = PAIRS[pair][1]
    iface = ifaces[0] if kind == "controller" else ifaces[1]
    return folders[pair, version] / f"{iface.model_identifier}Native.fmu"


_EXTRACTED = {}


class Slave:
    """One instance of a native FMU, FMI 2.0 or 3.0, through fmpy; messages kept."""

    def __init__(self, path, name="inst", event_mode=False, logging=True):
        path = str(path)
        if path not in _EXTRACTED:
            _EXTRACTED[path] = extract(path)
        self.dir = _EXTRACTED[path]
        self.md = read_model_description(self.dir)
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        kw = dict(guid=self.md.guid, unzipDirectory=self.dir,
                  modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.fmi3:
            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate(loggingOn=logging, eventModeUsed=event_mode, logMessage=self._log)
        else:
            self.fmu = FMU2Slave(**kw)
            self.fmu.instantiate()
        self.t = 0.0

    def _log(self, env, status, category, message):
        self.messages.append(message.decode())

    def set(self, values):
        for name, value in values.items():
            v = self.vars[name]
            if v.type in ("Real", "Float64"):
                (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)([v.valueReference], [value])
            elif v.type in ("Integer", "Int32"):
                (self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger)([v.valueReference], [int(value)])
            else:
                self.fmu.setBoolean([v.valueReference], [bool(value)])

    def get_reals(self, vrs):
        return (self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal)(list(vrs))

    def initialize(self, params=None):
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.set(params or {})
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        if self.fmi3:
            event, terminate, early, last = self.fmu.doStep(t, h)
            assert (event, terminate, early) == (False, False, False) and last == t + h
        else:
            self.fmu.doStep(t, h)

    def close(self):
        self.fmu.freeInstance()


def inputs_at(k, rng_values):
    """The loop's inputs at step k: setpoint, load, position noise."""
    t = k * H
    r = [v for t0, v in SETPOINTS if t >= t0 - 1e-12][-1]
    d = LOAD[1] if t >= LOAD[0] - 1e-12 else 0.0
    return t, r, d, rng_values[k]


class Loop:
    """Controller and plant, Gauss-Seidel: the plant's y to the controller, the controller
    steps, its u to the plant, the plant steps."""

    def __init__(self, controller, plant, ifaces, params=None, event_mode=False, initialize=True):
        self.c, self.p = controller, plant
        ci, pi = ifaces
        self.vr = dict(r=ci.vrs("r"), cy=ci.vrs("y"), u=ci.vrs("u"), pu=pi.vrs("u"),
                       d=pi.vrs("d"), n=pi.vrs("n"), py=pi.vrs("y"))
        self.c_out = [vr for vr, v in enumerate(ci.variables) if v.causality == "output"]
        self.p_out = [vr for vr, v in enumerate(pi.variables)
                      if v.causality == "output" and v.type == "Real"]
        self.noise = np.random.default_rng(7).normal(0.0, NOISE, STEPS)
        self.event_mode = event_mode
        self.rows = []
        if not initialize:             # instances that are to get a state instead
            return
        self.c.initialize(params)
        self.p.initialize()
        if event_mode:                 # the plant: Initialization Mode -> Event Mode, nothing to update
            assert self.p.fmu.updateDiscreteStates() == (False, False, False, False, False, 0.0)
            self.p.fmu.enterStepMode()

    def setf(self, slave, vrs, values):
        (slave.fmu.setFloat64 if slave.fmi3 else slave.fmu.setReal)(list(vrs), list(values))

    def run(self, start, stop):
        for k in range(start, stop):
            t, r, d, n = inputs_at(k, self.noise)
            self.setf(self.p, self.vr["d"], [d] * len(self.vr["d"]))
            self.setf(self.p, self.vr["n"][:1], [n])
            y = self.p.get_reals(self.vr["py"])
            self.setf(self.c, self.vr["r"], [r] * len(self.vr["r"]))
            self.setf(self.c, self.vr["cy"], y)
            self.c.step(t, H)
            u = self.c.get_reals(self.vr["u"])
            self.setf(self.p, self.vr["pu"], u)
            self.p.step(t, H)
            if self.event_mode:        # the plant: an event at every communication point, trivial
                self.p.fmu.enterEventMode()
                assert self.p.fmu.updateDiscreteStates() == (False, False, False, False, False, 0.0)
                self.p.fmu.enterStepMode()
            self.rows.append(list(self.c.get_reals(self.c_out)) + list(self.p.get_reals(self.p_out)))
        return np.array(self.rows)

    def close(self):
        self.c.close()
        self.p.close()


def run_loop(folders, pair, version, params=None, event_mode=False):
    """event_mode: False, or "plant" (the plant with eventModeUsed = true)."""
    loop = Loop(Slave(fmu_file(folders, pair, version, "controller"), "controller"),
                Slave(fmu_file(folders, pair, version, "plant"), "plant", bool(event_mode)),
                PAIRS[pair][1], params, event_mode)
    try:
        return loop.run(0, STEPS)
    finally:
        loop.close()


def assert_equal_runs(a, b):
    assert a.shape == b.shape and np.all(np.isfinite(a))
    scale = np.maximum(np.max(np.abs(a), axis=0), 1e-300)
    assert np.all(np.abs(a - b) <= 1e-12 * scale), np.max(np.abs(a - b) / scale)


# ---- the FMUs ---------------------------------------------------------------------------

@pytest.mark.parametrize("pair", sorted(PAIRS))
@pytest.mark.parametrize("kind", ["controller", "plant"])
def test_fmi3_fmu_is_valid_and_has_the_fmi2_interface(folders, pair, kind):
    f3, f2 = (fmu_file(folders, pair, v, kind) for v in ("3.0", "2.0"))
    assert validate_fmu(str(f3)) == []
    md3, md2 = read_model_description(str(f3)), read_model_description(str(f2))
    assert md3.fmiVersion == "3.0" and getattr(md3, "instantiationToken", md3.guid) == md3.guid
    types = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}
    key = lambda v: (v.name, v.valueReference, types.get(v.type, v.type), v.causality,  # noqa: E731
                     v.variability, v.initial, v.unit, v.start, v.description)
    time_vars = [v for v in md3.modelVariables if v.causality == "independent"]
    assert [(v.name, v.type, v.valueReference) for v in time_vars] == [
        ("time", "Float64", len(md2.modelVariables))]
    clocks = [(v.name, v.valueReference) for v in md3.modelVariables if v.type == "Clock"]
    assert clocks == ([("sample", len(md2.modelVariables) + 1)] if kind == "controller" else [])
    assert [key(v) for v in md3.modelVariables if v.causality != "independent" and v.type != "Clock"] \
        == [key(v) for v in md2.modelVariables]
    assert [u.variable.name for u in md3.outputs] == [u.variable.name for u in md2.outputs]
    clocked = {v.name for v in md3.modelVariables if v.clocks}    # not initial unknowns
    assert bool(clocked) == (kind == "controller")
    assert [(u.variable.name, sorted(d.name for d in u.dependencies)) for u in md3.initialUnknowns] == \
        [(u.variable.name, sorted(d.name for d in u.dependencies)) for u in md2.initialUnknowns
         if u.variable.name not in clocked]
    for attr in ("startTime", "stopTime", "stepSize"):
        assert getattr(md3.defaultExperiment, attr) == getattr(md2.defaultExperiment, attr)
    ident = md3.coSimulation.modelIdentifier
    with zipfile.ZipFile(f3) as z:
        names = set(z.namelist())
        build_xml = ET.fromstring(z.read("sources/buildDescription.xml"))
        cs = ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation").attrib
    assert {k: cs[k] for k in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUState",
                               "canSerializeFMUState", "providesIntermediateUpdate", "hasEventMode")} \
        == dict(canHandleVariableCommunicationStepSize="true", canGetAndSetFMUState="true",
                canSerializeFMUState="true", providesIntermediateUpdate="false", hasEventMode="true")
    assert f"binaries/x86_64-linux/{ident}.so" in names
    if pair == "paper" and shutil.which(MINGW):
        assert f"binaries/x86_64-windows/{ident}.dll" in names
    sources = [f.get("name") for f in build_xml.iter("SourceFile")]
    assert "fmi3_native.c" in sources and all(f"sources/{f}" in names for f in sources)
    assert not any("fmi2_native" in n for n in names)


def test_fmi3_binary_needs_only_libc_and_exports_only_fmi3(folders, tmp_path):
    f = fmu_file(folders, "paper", "3.0", "controller")
    with zipfile.ZipFile(f) as z:
        z.extract("binaries/x86_64-linux/MultiscaleControllerNative.so", tmp_path)
    lib = str(tmp_path / "binaries/x86_64-linux/MultiscaleControllerNative.so")
    needed = subprocess.run(["readelf", "-d", lib], capture_output=True, text=True).stdout
    libs = {line.split("[")[1].split("]")[0] for line in needed.splitlines() if "(NEEDED)" in line}
    assert libs <= {"libc.so.6", "libm.so.6"}, libs
    symbols = subprocess.run(["nm", "-D", "--defined-only", lib], capture_output=True, text=True).stdout
    names = {line.split()[-1] for line in symbols.splitlines() if line.strip()}
    assert all(n.startswith("fmi3") for n in names) and len(names) == 75, sorted(names)


def test_build_refuses_mixed_folders(folders):
    with pytest.raises(BuildError, match="one folder holds one FMI version"):
        build(folders["paper", "3.0"], python=False, fmi_version="2.0")
    with pytest.raises(BuildError, match="fmi_version"):
        build(folders["paper", "3.0"], python=False, fmi_version="1.0")


def test_build_command_takes_fmi():
    from multiscale_fmu.harness.cli import UsageError, parser

    p = parser("multiscale-fmu")
    assert p.parse_args(["build", "--fmi", "3"]).fmi == "3"
    assert p.parse_args(["build"]).fmi == "2"
    with pytest.raises(UsageError, match="--fmi"):
        p.parse_args(["build", "--fmi", "4"])


def test_build_command_fmi3_builds_the_flavours_fmi2_builds(monkeypatch, tmp_path, capsys):
    import multiscale_fmu.build as build_module
    from multiscale_fmu.harness.cli import main

    calls = []
    monkeypatch.setattr(build_module, "build", lambda out, **kw: calls.append(kw) or [])
    assert main(["build", "--fmi", "3", "--out", str(tmp_path)], prog="build_fmu.py") in (0, None)
    assert main(["build", "--out", str(tmp_path)], prog="build_fmu.py") in (0, None)
    assert main(["--flavour", "native", "build", "--fmi", "3", "--out", str(tmp_path)],
                prog="build_fmu.py") in (0, None)
    assert [(c["fmi_version"], c["python"], c["native"]) for c in calls] == [
        ("3.0", True, False), ("2.0", True, False), ("3.0", False, False)]


def test_debug_logging_categories(folders):
    s = Slave(fmu_file(folders, "paper", "3.0", "controller"))
    s.fmu.setDebugLogging(True, ["logAll"])       # errors not among them: not logged
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, H)
    assert s.messages == []
    s.fmu.reset()
    s.fmu.setDebugLogging(True, ["logStatusError"])
    with pytest.raises(FMICallException):
        s.fmu.setDebugLogging(True, ["noSuchCategory"])
    assert "noSuchCategory is not a log category of this FMU" in s.messages[-1]
    s.fmu.reset()
    s.fmu.setDebugLogging(False, [])
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, H)
    assert len(s.messages) == 1
    s.close()


# ---- the closed loop --------------------------------------------------------------------

@pytest.mark.parametrize("mode", sorted(MODE_TABLE))
def test_fmi3_loop_equals_fmi2_loop_in_every_mode(folders, mode):
    params = {"mode": mode}
    a = run_loop(folders, "paper", "3.0", params)
    b = run_loop(folders, "paper", "2.0", params)
    assert_equal_runs(a, b)
    assert np.max(a[:, 0]) > 0.0           # the controller acted (its u)


def test_fmi3_spec_pair_loop_equals_fmi2(folders):
    assert_equal_runs(run_loop(folders, "maglev_x", "3.0"), run_loop(folders, "maglev_x", "2.0"))


def test_plant_event_mode_is_trivial_and_changes_nothing(folders):
    """The plant with eventModeUsed = true (an Event Mode at every communication point), the
    controller without (its Event Mode samples: tests/test_fmi3_clock.py)."""
    assert_equal_runs(run_loop(folders, "paper", "3.0", event_mode="plant"),
                      run_loop(folders, "paper", "3.0"))


def test_fmpy_simulates_the_fmi3_fmus(folders):
    """Both without Event Mode, the plant with it too (fmpy activates no input Clock: with
    Event Mode the controller refuses the first doStep, tests/test_fmi3_clock.py)."""
    for kind, start in (("controller", {"r": 1e-3}), ("plant", {"u": 1.0})):
        f = str(fmu_file(folders, "paper", "3.0", kind))
        for event_mode in (False, True) if kind == "plant" else (False,):
            res = simulate_fmu(f, stop_time=0.01, step_size=H, output_interval=H, start_values=start,
                               use_event_mode=event_mode)
            assert len(res) == 51 and all(np.all(np.isfinite(res[n])) for n in res.dtype.names)


# ---- refusals ---------------------------------------------------------------------------

@pytest.mark.parametrize("params, name", [({"q_int": -1.0}, "q_int"), ({"mode": 5}, "mode"),
                                          ({"Ts": 0.0}, "Ts")])
def test_an_invalid_parameter_is_refused_at_exit_initialization_naming_it(folders, params, name):
    s = Slave(fmu_file(folders, "paper", "3.0", "controller"))
    s.fmu.enterInitializationMode()
    s.set(params)
    with pytest.raises(FMICallException) as info:
        s.fmu.exitInitializationMode()
    assert info.value.status == 3
    assert len(s.messages) == 1 and s.messages[0].startswith("inst: invalid parameter: ")
    assert name in s.messages[0]
    s.close()


def _call(fmu, function):
    """An FMI 3.0 function of one instance argument through its C prototype (fmpy 0.3.20 has
    no wrapper for some)."""
    import ctypes

    status = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p)((function, fmu.dll))(fmu.component)
    if status > 1:
        raise FMICallException(function, status)


def _output_derivative(fmu, vr):
    """fmi3GetOutputDerivatives of one value, order 1, through FMI 3.0's prototype (fmpy
    0.3.20's wrapper passes one argument too few)."""
    import ctypes

    f = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint32), ctypes.c_size_t,
                         ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double),
                         ctypes.c_size_t)(("fmi3GetOutputDerivatives", fmu.dll))
    value = (ctypes.c_double * 1)()
    status = f(fmu.component, (ctypes.c_uint32 * 1)(vr), 1, (ctypes.c_int32 * 1)(1), value, 1)
    if status > 1:
        raise FMICallException("fmi3GetOutputDerivatives", status)


def test_calls_in_the_wrong_state_are_refused_naming_function_and_state(folders):
    f = fmu_file(folders, "paper", "3.0", "controller")
    s = Slave(f)
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, H)
    assert s.messages[-1] == "inst: fmi3DoStep: not allowed in state Instantiated"
    with pytest.raises(FMICallException):          # now in the error state
        s.fmu.enterInitializationMode()
    assert s.messages[-1].startswith("inst: fmi3EnterInitializationMode: not allowed in state error "
                                     "(the instance failed before: fmi3DoStep: not allowed")
    s.fmu.reset()                                  # out of the error state
    s.initialize()
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    assert s.messages[-1] == "inst: fmi3ExitInitializationMode: not allowed in state Step Mode"
    s.fmu.reset()
    s.initialize()
    with pytest.raises(FMICallException):          # eventModeUsed was false
        s.fmu.enterEventMode()
    assert "eventModeUsed = false" in s.messages[-1]
    s.fmu.reset()
    s.initialize()
    for call, why in [(lambda: s.fmu.setFloat64([s.vars["q_pos"].valueReference], [1.0]),
                       "q_pos is a fixed parameter"),
                      (lambda: s.fmu.setFloat64([s.vars["u"].valueReference], [1.0]),
                       "u is computed by the FMU"),
                      (lambda: s.fmu.setFloat64([s.vars["time"].valueReference], [1.0]),
                       "time is the independent variable"),
                      (lambda: s.fmu.doStep(1.0, H), "expected currentCommunicationPoint = 0"),
                      (lambda: s.fmu.doStep(0.0, -H), "expected communicationStepSize > 0"),
                      (lambda: s.fmu.getFloat32([0]), "not the value reference of a Float32"),
                      (lambda: _call(s.fmu, "fmi3EnterConfigurationMode"), "no structural parameters"),
                      (lambda: _output_derivative(s.fmu, 3), "maxOutputDerivativeOrder"),
                      (lambda: s.fmu.fmi3SetTime(s.fmu.component, 0.0), "a Model Exchange function")]:
        with pytest.raises(FMICallException):
            call()
        assert why in s.messages[-1], (why, s.messages[-1])
        s.fmu.reset()
        s.initialize()
    assert s.fmu.getFloat64([s.vars["time"].valueReference]) == [0.0]
    s.step(0.0, H)
    assert s.fmu.getFloat64([s.vars["time"].valueReference]) == [H]
    s.fmu.terminate()
    with pytest.raises(FMICallException):
        s.fmu.doStep(H, H)
    assert s.messages[-1] == "inst: fmi3DoStep: not allowed in state Terminated"
    s.close()


def test_stop_time_is_kept(folders):
    s = Slave(fmu_file(folders, "paper", "3.0", "plant"))
    s.fmu.enterInitializationMode(startTime=0.0, stopTime=2 * H)
    s.fmu.exitInitializationMode()
    s.step(0.0, H)
    s.step(H, H)
    with pytest.raises(FMICallException):
        s.fmu.doStep(2 * H, H)
    assert "ends after stopTime" in s.messages[-1]
    s.close()


def test_instantiation_refusals_are_logged(folders):
    f = fmu_file(folders, "paper", "3.0", "controller")
    d = extract(str(f))
    md = read_model_description(d)
    said = []
    logger = lambda env, status, category, message: said.append(message.decode())  # noqa: E731
    me = FMU3Model(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                   instanceName="me")
    with pytest.raises(Exception, match="Failed to instantiate"):
        me.instantiate(loggingOn=True, logMessage=logger)
    assert "fmi3InstantiateModelExchange: this FMU is for co-simulation only" in said[-1]
    wrong = FMU3Slave(guid="{not-the-token}", unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    with pytest.raises(Exception, match="Failed to instantiate"):
        wrong.instantiate(loggingOn=True, logMessage=logger)
    assert "instantiationToken is not this FMU's" in said[-1]
    quiet = FMU3Slave(guid="{not-the-token}", unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    n = len(said)
    with pytest.raises(Exception, match="Failed to instantiate"):
        quiet.instantiate(loggingOn=False, logMessage=logger)
    assert len(said) == n                         # loggingOn = false: the logger is never called


# ---- FMU state --------------------------------------------------------------------------

def test_fmu_state_round_trips_bit_for_bit(folders):
    ifaces = PAIRS["paper"][1]
    files = [fmu_file(folders, "paper", "3.0", k) for k in ("controller", "plant")]
    reference = Loop(Slave(files[0], "c"), Slave(files[1], "p"), ifaces)
    full = reference.run(0, STEPS)
    reference.close()

    loop = Loop(Slave(files[0], "c"), Slave(files[1], "p"), ifaces)
    loop.run(0, STEPS // 2)
    states = [s.fmu.getFMUState() for s in (loop.c, loop.p)]
    blobs = [s.fmu.serializeFMUState(st) for s, st in zip((loop.c, loop.p), states)]
    loop.run(STEPS // 2, STEPS)                   # go on, then back to the saved states
    assert_equal_runs(np.array(loop.rows), full)
    for s, st in zip((loop.c, loop.p), states):
        s.fmu.setFMUState(st)
    loop.rows = loop.rows[:STEPS // 2]
    again = loop.run(STEPS // 2, STEPS)
    assert np.array_equal(again, full)
    for s, st in zip((loop.c, loop.p), states):
        s.fmu.freeFMUState(st)
    loop.close()

    # deserialized into fresh instances (instantiated only): the same continuation
    fresh = [Slave(files[0], "c2"), Slave(files[1], "p2")]
    for s, blob in zip(fresh, blobs):
        st = s.fmu.deserializeFMUState(blob)
        s.fmu.setFMUState(st)
        s.fmu.freeFMUState(st)
    cont = Loop(fresh[0], fresh[1], ifaces, initialize=False)
    cont.rows = list(full[:STEPS // 2])
    assert np.array_equal(cont.run(STEPS // 2, STEPS), full)
    cont.close()


def test_a_damaged_or_foreign_serialized_state_is_refused(folders):
    f3 = fmu_file(folders, "paper", "3.0", "plant")
    s = Slave(f3)
    s.initialize()
    s.step(0.0, H)
    st = s.fmu.getFMUState()
    blob = s.fmu.serializeFMUState(st)
    s.fmu.freeFMUState(st)
    cases = [(blob[:-1], "not a serialized state of this FMU"),
             (blob[:200] + bytes([blob[200] ^ 1]) + blob[201:], "damaged"),
             (b"MSFMU" + blob[5:], "not a serialized state of this FMU")]
    other = Slave(f3, "other")
    other.initialize()
    token_at = len(b"MSFM3\0") + 4                # a state of another build of the FMU
    foreign = bytearray(blob)
    foreign[token_at + 1] ^= 1
    cases.append((bytes(foreign), "a state of another FMU or version"))
    for bad, why in cases:
        with pytest.raises(FMICallException):
            other.fmu.deserializeFMUState(bad)
        assert why in other.messages[-1], other.messages[-1]
        other.fmu.reset()
    st = other.fmu.deserializeFMUState(blob)      # the intact one still restores
    other.fmu.setFMUState(st)
    other.fmu.freeFMUState(st)
    assert other.fmu.getFloat64([other.vars["time"].valueReference]) == [H]
    s.close()
    other.close()


def test_fmi2_serialized_state_is_not_an_fmi3_one(folders):
    s2 = Slave(fmu_file(folders, "paper", "2.0", "plant"))
    s2.initialize()
    st = s2.fmu.getFMUstate()
    blob = s2.fmu.serializeFMUstate(st)
    s2.fmu.freeFMUstate(st)
    s3 = Slave(fmu_file(folders, "paper", "3.0", "plant"))
    with pytest.raises(FMICallException):
        s3.fmu.deserializeFMUState(blob)
    assert "not a serialized state of this FMU" in s3.messages[-1]
    s2.close()
    s3.close()
