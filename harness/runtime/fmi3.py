"""The FMI 3.0 wrapper: one co-simulation FMU instance driven through fmpy's FMU3Slave, with the
methods of :class:`~.fmi2.Fmu2` (the wrapper interface of :mod:`.fmu`), so that the master,
the scenario and the studies run FMI 3.0 FMUs as they run FMI 2.0 ones.

The harness names variable types as FMI 2.0 does (``Real``, ``Integer``, ``Boolean``):
:mod:`.fmu` reads an FMI 3.0 description with ``Float64`` as ``Real``, ``Int32`` as
``Integer`` (a variable's ``fmi3_type`` keeps the FMI 3.0 name), and this wrapper calls
``fmi3GetFloat64``, ``fmi3GetInt32``, ``fmi3GetBoolean`` for them. The per-step calls are
plain ctypes prototypes on raw addresses, adapted to the master's FMI 2.0-shaped calls
(``set_real(instance, vrs, n, address)``): FMI 3.0's ``nValues`` is ``n`` (scalar variables),
its Booleans are C ``bool`` bytes, and ``fmi3DoStep``'s four results are checked
(``terminateSimulation`` or an early return is an error of the step). The compiled loop
(fastloop.c) calls the same functions with FMI 3.0's prototypes.
"""

import ctypes
import os

from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3ScheduledExecution, FMU3Slave

from .errors import FmuError
from .instance import Instance

__all__ = ["Fmu3", "FMI3_TYPES", "fmi3_types", "DRIVES", "log_categories"]

#: How an FMU with an input Clock is driven: ``cs`` plain co-simulation (it samples inside
#: fmi3DoStep), ``event`` co-simulation with Event Mode (at each communication point, the
#: importer's tick: fmi3EnterEventMode, fmi3SetClock, fmi3UpdateDiscreteStates,
#: fmi3EnterStepMode, then fmi3DoStep), ``scheduled`` Scheduled Execution
#: (fmi3ActivateModelPartition of the clock at each communication point).
DRIVES = ("cs", "event", "scheduled")

#: FMI 3.0 variable types the harness runs, by the FMI 2.0 name it uses for them.
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "Enumeration": "Enumeration",
              "String": "String"}

#: {id(model description): {variable name: FMI 3.0 type}} (fmpy's objects take no new attributes)
_TYPES = {}


def fmi3_types(md):
    """The FMI 3.0 type names of an FMI 3.0 description's variables, by name (filled by
    :mod:`.fmu` when it renames them)."""
    return _TYPES.setdefault(id(md), {})


def log_categories(md, unzipdir):
    """The names of the FMU's log categories: fmpy's, or (fmpy 0.3.20 reads none for FMI 3.0)
    from modelDescription.xml."""
    found = getattr(md, "logCategories", None)
    if found:
        return [c.name if hasattr(c, "name") else str(c) for c in found]
    import xml.etree.ElementTree as ET

    root = ET.parse(os.path.join(unzipdir, "modelDescription.xml")).getroot()
    return [c.get("name") for c in root.iter("Category")]


_SET = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                         ctypes.c_void_p, ctypes.c_size_t)
_B = ctypes.POINTER(ctypes.c_bool)
_ENTER = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p)
_SET_CLOCK = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, _B)
_UPDATE = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, _B, _B, _B, _B, _B,
                            ctypes.POINTER(ctypes.c_double))
_ACTIVATE = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_double)
_STEP = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                          ctypes.c_bool, ctypes.POINTER(ctypes.c_bool), ctypes.POINTER(ctypes.c_bool),
                          ctypes.POINTER(ctypes.c_bool), ctypes.POINTER(ctypes.c_double))



class Fmu3(Instance):
    """An instantiated FMI 3.0 co-simulation FMU (see :func:`.fmu.Fmu`): the methods of
    :class:`~.fmi2.Fmu2`, FMI 3.0's calls behind them."""

    #: The per-step calls, as raw_calls() gives them (after the instance).
    CALLS = ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64", "fmi3GetBoolean")
    #: The compiled loop (fastloop.c) calls FMI 3.0's prototypes for a port of an FMI 3.0 FMU.
    COMPILED_LOOP = True
    #: The FMI major version (fastloop's port field).
    FMI = 3

    def __init__(self, path, instance_name, parameters=None, logging=False, extracted=None,
                 drive="cs"):
        self.path = str(path)
        self.name = instance_name
        self.unzipdir, self.md = extracted
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.types = fmi3_types(self.md)
        self.configure(parameters)
        if drive not in DRIVES:
            raise ValueError(f"drive must be one of {', '.join(DRIVES)}, got {drive!r}")
        self.drive = drive
        clocks = [v for v in self.md.modelVariables if v.type == "Clock" and v.causality == "input"]
        if drive != "cs":
            base = os.path.basename(self.path)
            if len(clocks) != 1:
                raise FmuError(instance_name, "fmi3Instantiate", 3, f"{base} has {len(clocks)} input "
                               f"clocks: the {drive} drive ticks one")
            if drive == "scheduled" and self.md.scheduledExecution is None:
                raise FmuError(instance_name, "fmi3InstantiateScheduledExecution", 3,
                               f"{base} does not provide Scheduled Execution")
        self.clock = clocks[0].valueReference if clocks else None
        if drive != "cs":
            self.COMPILED_LOOP = False          # the event sequence steps in the Python loop
        if drive == "scheduled":
            self.CALLS = ("fmi3SetFloat64", "fmi3ActivateModelPartition", "fmi3GetFloat64",
                          "fmi3GetBoolean")
            self._slave = FMU3ScheduledExecution(
                guid=self.md.guid, unzipDirectory=self.unzipdir,
                modelIdentifier=self.md.scheduledExecution.modelIdentifier, instanceName=instance_name)
        else:
            self._slave = FMU3Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                    modelIdentifier=self.md.coSimulation.modelIdentifier,
                                    instanceName=instance_name)
        self.logging = bool(logging)
        self._instantiated = self._initialized = False
        dll = self._slave.dll
        self._set_float64 = _SET(("fmi3SetFloat64", dll))
        self._get_float64 = _SET(("fmi3GetFloat64", dll))
        self._get_bool = _SET(("fmi3GetBoolean", dll))
        self._step = _STEP(("fmi3DoStep", dll)) if drive != "scheduled" else None
        if drive != "cs":
            self._enter_event = _ENTER(("fmi3EnterEventMode", dll))
            self._enter_step = _ENTER(("fmi3EnterStepMode", dll))
            self._set_clock = _SET_CLOCK(("fmi3SetClock", dll))
            self._update = _UPDATE(("fmi3UpdateDiscreteStates", dll))
            self._activate = _ACTIVATE(("fmi3ActivateModelPartition", dll))
            self._clock_vr = (ctypes.c_uint32 * 1)(self.clock)
            self._ticked = (ctypes.c_bool * 1)(True)
            self._update_flags = [ctypes.c_bool() for _ in range(5)]
            self._next_time = ctypes.c_double()
        self._in_event_mode = False
        declared = log_categories(self.md, self.unzipdir)       # read once, set at each start
        self._quiet = [c for c in ("logStatusWarning", "logStatusDiscard", "logStatusError",
                                   "logStatusFatal") if c in declared]
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last = ctypes.c_double()
        self._bools = (ctypes.c_bool * 1)()
        self.component = None

    # -- errors --------------------------------------------------------------

    def _call(self, function, *args):
        try:
            return getattr(self._slave, function)(*args)
        except FMICallException as exc:
            raise FmuError(self.name, f"fmi3{function[0].upper()}{function[1:]}", exc.status,
                           self.last_reason()) from None

    # -- lifecycle -----------------------------------------------------------

    def initialize(self, start_time, start_values=None):
        """Instantiate (co-simulation, no event mode; unless instantiated: a reset instance),
        set start values, enter and exit initialization mode, enter step mode."""
        if not self._instantiated:
            self._instantiate()
        # FMI 3.0 calls no logger while loggingOn is false, so a refusal would come without
        # its reason: logging is on, and, unless asked for all, only the warning and error
        # categories of the FMU (the status categories of FMI 3.0's conventions),
        # set again after a reset (which returns the instance to its state as instantiated)
        if not self.logging and self._quiet:
            self._call("setDebugLogging", True, self._quiet)
        self.reinitialize(start_time, start_values)

    def _instantiate(self):
        function = ("fmi3InstantiateScheduledExecution" if self.drive == "scheduled" else
                    "fmi3InstantiateCoSimulation")
        try:
            if self.drive == "scheduled":
                self._slave.instantiate(loggingOn=True, logMessage=self._logger())
            else:
                self._slave.instantiate(loggingOn=True, eventModeUsed=self.drive == "event",
                                        logMessage=self._logger())
        except Exception:
            raise FmuError(self.name, function, 4, self.last_reason()) from None
        self.component = self._slave.component
        self._instantiated = True

    def _logger(self):
        # fmpy passes no instanceEnvironment of ours: the callback is a closure of the instance
        # (fmpy keeps the ctypes callback object alive as long as the slave)
        def log(env, status, category, message):
            self._log(status, category, message)
        return log

    def reinitialize(self, start_time, start_values=None):
        self._call("enterInitializationMode", None, start_time)
        for name, value in dict(self.parameters, **(start_values or {})).items():
            self.set(name, value)
        self._call("exitInitializationMode")
        self._initialized = True
        # with Event Mode used, initialization ends in Event Mode: the first tick is taken there
        self._in_event_mode = self.drive == "event"

    def set(self, name, value):
        var = self.variables[name]
        kind = self.types.get(name, var.type)
        setter = {"Float64": "setFloat64", "Int32": "setInt32", "Boolean": "setBoolean",
                  "Enumeration": "setInt64", "String": "setString"}[kind]
        cast = {"Float64": float, "Int32": int, "Boolean": bool, "Enumeration": int, "String": str}[kind]
        self._call(setter, [var.valueReference], [cast(value)])

    def get(self, names):
        out = []
        for name in names:
            var = self.variables[name]
            kind = self.types.get(name, var.type)
            getter = {"Float64": "getFloat64", "Int32": "getInt32", "Boolean": "getBoolean",
                      "Enumeration": "getInt64"}[kind]
            value = self._call(getter, [var.valueReference])[0]
            out.append(bool(value) if kind == "Boolean" else value)
        return out

    def parameter_values(self):
        """``{name: value}`` of every parameter (and calculated parameter), read back."""
        names = [v.name for v in self.md.modelVariables
                 if v.causality in ("parameter", "calculatedParameter") and
                 self.types.get(v.name, v.type) in ("Float64", "Int32", "Boolean", "Enumeration")]
        values = self.get(names)
        return {n: (float(v) if isinstance(v, float) else v) for n, v in zip(names, values)}

    # -- FMU state and reset -------------------------------------------------

    def get_state(self):
        return self._call("getFMUState")

    def set_state(self, state):
        self._call("setFMUState", state)

    def free_state(self, state):
        self._call("freeFMUState", state)

    def serialize_state(self, state):
        return bytes(self._call("serializeFMUState", state))

    def deserialize_state(self, data):
        return self._call("deserializeFMUState", bytes(data))

    def reset(self):
        self._call("reset")
        self._initialized = False

    def close(self):
        """Terminate (if initialized) and free the instance; never raises."""
        try:
            if self._initialized:
                try:
                    self._slave.terminate()
                except FMICallException:
                    pass
            if self._instantiated:
                self._slave.fmi3FreeInstance(self._slave.component)
        finally:
            self._instantiated = self._initialized = False

    # -- per-step calls on raw addresses ---------------------------------------

    def _set_real(self, component, vrs, n, address):
        return self._set_float64(component, vrs, n, address, n)

    def _get_real(self, component, vrs, n, address):
        return self._get_float64(component, vrs, n, address, n)

    def _get_boolean(self, component, vrs, n, address):
        """fmi3GetBoolean into C bools, widened into the master's int buffer at ``address``."""
        if len(self._bools) < n:
            self._bools = (ctypes.c_bool * n)()
        status = self._get_bool(component, vrs, n, ctypes.addressof(self._bools), n)
        if status <= 1 and n:
            ints = (ctypes.c_int * n).from_address(address)
            for k in range(n):
                ints[k] = int(self._bools[k])
        return status

    def _tick(self, component, t):
        """The clock's tick at ``t``: in Event Mode (entered unless initialization ended there),
        fmi3SetClock and fmi3UpdateDiscreteStates until done, then back to Step Mode; or, in
        Scheduled Execution, fmi3ActivateModelPartition. The status, and the call that gave it
        in ``self._tick_call``."""
        if self.drive == "scheduled":
            self._tick_call = "fmi3ActivateModelPartition"
            return self._activate(component, self.clock, t)
        if not self._in_event_mode:
            self._tick_call = "fmi3EnterEventMode"
            status = self._enter_event(component)
            if status > 1:
                return status
        self._in_event_mode = True
        self._tick_call = "fmi3SetClock"
        status = self._set_clock(component, self._clock_vr, 1, self._ticked)
        if status > 1:
            return status
        need, terminate, nominals, values, defined = self._update_flags
        self._tick_call = "fmi3UpdateDiscreteStates"
        for _ in range(100):
            status = self._update(component, ctypes.byref(need), ctypes.byref(terminate),
                                  ctypes.byref(nominals), ctypes.byref(values), ctypes.byref(defined),
                                  ctypes.byref(self._next_time))
            if status > 1 or terminate.value:
                return status if status > 1 else 3
            if not need.value:
                break
        else:
            self.messages.append((3, "logStatusError", "fmi3UpdateDiscreteStates: the discrete "
                                  "states did not settle in 100 iterations"))
            return 3
        self._tick_call = "fmi3EnterStepMode"
        status = self._enter_step(component)
        self._in_event_mode = False
        return status

    def _do_step(self, component, t, h, no_prior):
        if self.drive != "cs":
            status = self._tick(component, t)
            if status > 1 or self.drive == "scheduled":
                if status > 1:
                    self.messages.append((status, "logStatusError",
                                          f"{self._tick_call} failed at the tick at t = {t!r}"
                                          + (f": {self.last_reason()}" if self.last_reason() else "")))
                return status
        event, terminate, early = self._flags
        status = self._step(component, t, h, bool(no_prior), ctypes.byref(event),
                            ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(self._last))
        if status <= 1 and (terminate.value or early.value):
            self.messages.append((3, "logStatusError", "fmi3DoStep asked to terminate the "
                                  "simulation" if terminate.value else "fmi3DoStep returned early "
                                  f"at {self._last.value!r}"))
            return 3
        return status

    def get_real_at(self, vrs, address, n):
        self.check("fmi3GetFloat64", self._get_real(self.component, vrs, n, address))

    def get_boolean_at(self, vrs, address, n):
        self.check("fmi3GetBoolean", self._get_boolean(self.component, vrs, n, address))

    def do_step(self, t, h):
        self.check("fmi3DoStep", self._do_step(self.component, t, h, 1))

    def raw_addresses(self):
        """``(instance, fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64, fmi3GetBoolean)`` as raw
        addresses, for the C loop (which calls them with FMI 3.0's prototypes; the drive
        ``cs`` only: ``COMPILED_LOOP`` is False for the others)."""
        dll = self._slave.dll
        return (self.component, *(ctypes.cast(getattr(dll, f), ctypes.c_void_p).value
                                  for f in self.CALLS))

    def raw_calls(self):
        """``(instance, set_real, do_step, get_real, get_boolean)`` in the master's FMI 2.0
        shapes (see the module's docstring)."""
        return self.component, self._set_real, self._do_step, self._get_real, self._get_boolean

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
