"""The FMI 2.0 wrapper: one co-simulation FMU instance driven through fmpy's FMU2Slave.

The harness knows an FMU only through its modelDescription, as FMPy and libcosim do, and
through the wrapper interface of :mod:`.fmu` (this class is the FMI 2.0 one; an FMI 3.0
wrapper would sit beside it with the same methods). Set-up and teardown use fmpy's
:class:`~fmpy.fmi2.FMU2Slave`; the per-step calls (``fmi2SetReal``, ``fmi2DoStep``,
``fmi2GetReal``, ``fmi2GetBoolean``) are bound once to plain ctypes prototypes that take raw
addresses, so the master can read and write its record arrays in place, and
:meth:`Fmu2.raw_addresses` hands them to the compiled loop.
"""

import ctypes
import itertools

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
from fmpy import calloc, free
from fmpy.logging import addLoggerProxy

from .errors import FmuError
from .instance import Instance

__all__ = ["Fmu2"]

# PYFUNCTYPE keeps the GIL during the call: a pythonfmu FMU takes it at once
# anyway (measured: no faster than CFUNCTYPE, which releases it first).
_SET = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                         ctypes.c_void_p)
_STEP = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                          ctypes.c_int)


#: fmpy FMU objects whose instance was freed, by extracted folder: reused by the next Fmu.
_IDLE = {}

# fmpy's logger proxy (which formats the variadic message in C) keeps the one
# Python callback it was last given in a global, so per-instance callbacks
# would all report to the newest instance. One callback for all, dispatching
# on the componentEnvironment, which the proxy passes through.
_INSTANCES = {}
_KEYS = itertools.count(1)


def _dispatch(env, instance, status, category, message):
    fmu = _INSTANCES.get(env)
    if fmu is not None:
        fmu._log(status, category, message)


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)


class Fmu2(Instance):
    """An instantiated FMI 2.0 co-simulation FMU (see :func:`.fmu.Fmu`).

    ``CALLS`` names the per-step calls of :meth:`raw_calls` and :meth:`raw_addresses` in
    their order (the compiled loop's prototypes are FMI 2.0's, ``COMPILED_LOOP``).

    The parameters are :func:`.fmu.Fmu`'s, and ``extracted``: the FMU's ``(folder, model
    description)``, extracted once per process by :mod:`.fmu`.
    """

    #: The per-step calls, as raw_calls() and raw_addresses() give them (after the component).
    CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "fmi2GetBoolean")
    #: The compiled loop (fastloop.c) calls these functions with FMI 2.0's prototypes.
    COMPILED_LOOP = True

    def __init__(self, path, instance_name, parameters=None, logging=False, extracted=None):
        self.path = str(path)
        self.name = instance_name
        self.unzipdir, self.md = extracted
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.configure(parameters)
        idle = _IDLE.setdefault(self.unzipdir, [])
        if idle:                          # fmpy's loading of the functions costs ~5 ms per object
            self._slave = idle.pop()
            self._slave.instanceName = instance_name
        else:
            self._slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                    modelIdentifier=self.md.coSimulation.modelIdentifier,
                                    instanceName=instance_name)
        self._pooled = False
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._key = next(_KEYS)
        self._callbacks.componentEnvironment = self._key
        _INSTANCES[self._key] = self
        addLoggerProxy(ctypes.byref(self._callbacks))   # formats the variadic message in C
        self.logging = bool(logging)
        self._instantiated = False
        self._initialized = False
        dll = self._slave.dll
        self._set_real = _SET(("fmi2SetReal", dll))
        self._get_real = _SET(("fmi2GetReal", dll))
        self._get_boolean = _SET(("fmi2GetBoolean", dll))
        self._do_step = _STEP(("fmi2DoStep", dll))
        self._parameter_reads = self._parameter_order = None
        self.component = None

    # -- errors --------------------------------------------------------------

    def _call(self, function, *args):
        try:
            getattr(self._slave, function)(*args)
        except FMICallException as exc:
            raise FmuError(self.name, f"fmi2{function[0].upper()}{function[1:]}", exc.status,
                           self.last_reason()) from None

    # -- lifecycle -----------------------------------------------------------

    def initialize(self, start_time, start_values=None):
        """Instantiate (unless instantiated: a reset instance), set start values, enter and
        exit initialization mode.

        Raises :class:`FmuError` with the FMU's reason if a call fails (for
        example an invalid parameter refused when initialization ends).
        """
        if self._instantiated:
            return self.reinitialize(start_time, start_values)
        try:
            self._slave.instantiate(callbacks=self._callbacks, loggingOn=self.logging)
        except Exception:
            raise FmuError(self.name, "fmi2Instantiate", 4, self.last_reason()) from None
        self.component = self._slave.component
        self._instantiated = True
        self.reinitialize(start_time, start_values)

    # -- FMU state and reset (fmpy's calls, with the FMU's reason on failure) -----

    def get_state(self):
        """``fmi2GetFMUstate``: an opaque handle of the whole state."""
        return self._state_call("getFMUstate")

    def set_state(self, state):
        self._state_call("setFMUstate", state)

    def free_state(self, state):
        self._state_call("freeFMUstate", state)

    def serialize_state(self, state):
        """``fmi2SerializeFMUstate``: the state as bytes."""
        return bytes(self._state_call("serializeFMUstate", state))

    def deserialize_state(self, data):
        return self._state_call("deSerializeFMUstate", bytes(data))

    def reset(self):
        """``fmi2Reset``; the instance is then as freshly instantiated (call initialize again)."""
        self._state_call("reset")
        self._initialized = False

    def reinitialize(self, start_time, start_values=None):
        """Set up, set start values and end initialization of an instantiated (or reset) FMU."""
        self._call("setupExperiment", None, start_time)
        self._call("enterInitializationMode")
        for name, value in dict(self.parameters, **(start_values or {})).items():
            self.set(name, value)
        self._call("exitInitializationMode")
        self._initialized = True

    def set(self, name, value):
        """Set one variable by name, with the call that fits its type."""
        var = self.variables[name]
        if var.type == "Real":             # the per-step prototype: no arrays made by fmpy
            one = ctypes.c_double(float(value))
            self.check("fmi2SetReal", self._set_real(self.component, ctypes.byref(
                ctypes.c_uint(var.valueReference)), 1, ctypes.addressof(one)))
        elif var.type in ("Integer", "Enumeration"):
            self._call("setInteger", [var.valueReference], [int(value)])
        elif var.type == "Boolean":
            self._call("setBoolean", [var.valueReference], [bool(value)])
        else:
            self._call("setString", [var.valueReference], [str(value)])

    def _state_call(self, function, *args):
        try:
            return getattr(self._slave, function)(*args)
        except FMICallException as exc:
            raise FmuError(self.name, f"fmi2{function[0].upper()}{function[1:]}", exc.status,
                           self.last_reason()) from None

    def get(self, names):
        """Values of Real, Integer or Boolean variables, by name, as a list."""
        out = []
        for name in names:
            var = self.variables[name]
            if var.type == "Real":
                out.append(self._slave.getReal([var.valueReference])[0])
            elif var.type == "Boolean":
                out.append(bool(self._slave.getBoolean([var.valueReference])[0]))
            else:
                out.append(self._slave.getInteger([var.valueReference])[0])
        return out

    def parameter_values(self):
        """``{name: value}`` of every parameter (and calculated parameter), read from the
        instance: after initialization, the values the run really has (one fmi2GetReal,
        fmi2GetInteger and fmi2GetBoolean each, on buffers made once per instance)."""
        if self._parameter_reads is None:              # made at the first read
            params = [v for v in self.md.modelVariables
                      if v.causality in ("parameter", "calculatedParameter")]
            self._parameter_reads = []
            for function, ctype, cast, kinds in (("Real", ctypes.c_double, float, ("Real",)),
                                                 ("Integer", ctypes.c_int, int, ("Integer", "Enumeration")),
                                                 ("Boolean", ctypes.c_int, bool, ("Boolean",))):
                mine = [v for v in params if v.type in kinds]
                if mine:
                    self._parameter_reads.append(
                        (f"fmi2Get{function}", _SET((f"fmi2Get{function}", self._slave.dll)), cast,
                         [v.name for v in mine],
                         (ctypes.c_uint * len(mine))(*[v.valueReference for v in mine]),
                         (ctype * len(mine))()))
            self._parameter_order = [v.name for v in params if v.type in
                                     ("Real", "Integer", "Enumeration", "Boolean")]
        out = {}
        for function, read, cast, names, vrs, buffer in self._parameter_reads:
            self.check(function, read(self.component, vrs, len(names), ctypes.addressof(buffer)))
            out.update({n: cast(v) for n, v in zip(names, buffer)})
        return {name: out[name] for name in self._parameter_order}

    def close(self):
        """Terminate (if initialized) and free the instance.

        Never raises: teardown after a failure must not hide the failure.
        """
        try:
            if self._initialized:
                try:
                    self._slave.terminate()
                except FMICallException:
                    pass
            if self._instantiated:
                # fmi2FreeInstance without fmpy's freeLibrary: the loaded object is kept for
                # the next instance of this FMU in the process
                self._slave.fmi2FreeInstance(self._slave.component)
        finally:
            freed = self._instantiated
            self._instantiated = self._initialized = False
            _INSTANCES.pop(self._key, None)
            if freed and not self._pooled:    # the freed object serves the next instance
                self._pooled = True
                _IDLE.setdefault(self.unzipdir, []).append(self._slave)

    # -- per-step calls on raw addresses ----------------------------------------

    def get_real_at(self, vrs, address, n):
        """``fmi2GetReal`` of ``n`` values written to the float64 buffer at ``address``."""
        self.check("fmi2GetReal", self._get_real(self.component, vrs, n, address))

    def get_boolean_at(self, vrs, address, n):
        """``fmi2GetBoolean`` of ``n`` values written to the fmi2Boolean (int) buffer at ``address``."""
        self.check("fmi2GetBoolean", self._get_boolean(self.component, vrs, n, address))

    def do_step(self, t, h):
        self.check("fmi2DoStep", self._do_step(self.component, t, h, 1))

    def raw_addresses(self):
        """``(component, fmi2SetReal, fmi2DoStep, fmi2GetReal, fmi2GetBoolean)`` as raw
        addresses, for the C loop."""
        dll = self._slave.dll
        return (self.component, *(ctypes.cast(getattr(dll, f), ctypes.c_void_p).value
                                  for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal",
                                            "fmi2GetBoolean")))

    def raw_calls(self):
        """The per-step fast path: ``(component, set_real, do_step, get_real, get_boolean)``,
        plain ctypes functions taking raw addresses and returning the status (check it with
        :meth:`check`)."""
        return self.component, self._set_real, self._do_step, self._get_real, self._get_boolean

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
