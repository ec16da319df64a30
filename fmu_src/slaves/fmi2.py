"""The Python flavour's FMI 2.0 binding: pythonfmu slaves in front of the models of :mod:`.model`.

:func:`slave_class` makes the slave class of an FMU: the paper's x-axis with the first
version's scalar names (``MultiscaleController``, ``MaglevPlant``) or any spec with FMI 2.0
structured names; the build writes the script that calls it into each FMU. This module is
the protocol (the variables registered with pythonfmu, typed get and set by value reference,
the FMU state, the error state and its log messages); the model (:class:`~.model.ControllerModel`,
:class:`~.model.PlantModel`) knows no FMI version. Variable values live in one block of
doubles indexed by value reference, as in the native flavour.

Error handling: pythonfmu turns any Python exception into fmi2Fatal and drops
its text unless logging is on. The slaves therefore never let an exception
escape. They log the reason with status fmi2Error and return normally (or
False from ``do_step``); the FMU's binary shim (``slaves/fmi2_shim.c``) sees the
error-status message and returns fmi2Error from that call. Once failed, an
instance stays failed: every later ``do_step`` repeats the reason.
"""

import ctypes
import json
import math
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu import Boolean, Integer, Real, String

from .model import ControllerModel, InvalidInput, PlantModel
from .sharing import check_shared_copy


__all__ = ["slave_class", "controller_class", "plant_class", "hold_module_globals", "TableSlave",
           "AUTHOR"]


AUTHOR = "multiscale-fmu project"
NAN = float("nan")
INF = float("inf")

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}

_HELD = []

#: The shims' count of host threads in a slave's do_step, one for every Python FMU of the
#: process (this module is imported once per process): a thread that finds it nonzero waits
#: for the GIL spinning instead of asleep (``slaves/fmi2_shim.c``, enter_python).
_IN_DO_STEP = ctypes.c_int(0)


def hold_module_globals(namespace):
    """Keep one more reference to a slave script's globals; the script calls it at its top level.

    pythonfmu 0.7's findClass, at every fmi2Instantiate, executes the script's
    code once more in its module's globals and then releases a reference to
    that dict which it does not own (a Py_DECREF of the borrowed
    PyModule_GetDict). A script whose own functions keep no reference to its
    globals (ours only configure a class) has its module dict freed at the
    first instantiation ("module has no attribute ..."). Called from the
    script's code, this runs at the import and at every re-execution, so it
    balances each of those releases.
    """
    _HELD.append(namespace)



def _initial(var):
    if var.causality == "parameter":
        return Fmi2Initial.exact
    if var.causality in ("output", "calculatedParameter"):
        return Fmi2Initial.calculated
    return None


class TableSlave(Fmi2Slave):
    """Base class of the slaves: registers ``INTERFACE``'s variables and checks the protocol."""

    INTERFACE = None
    MODEL = None

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        iface = self.INTERFACE
        if self.resources:          # an FMU's instance: it must run the code it carries
            check_shared_copy(Path(self.resources) / "multiscale_fmu")
        self.failure = None
        self.initialized = False
        self.in_initialization = False
        if any(v.type == "String" for v in iface.variables):
            raise TypeError("the slaves keep their values as doubles: no String variables")
        # every value as a double, in one block the binary shim reads and writes directly
        # for fmi2GetReal/fmi2SetReal (announce_values), without a call into Python
        self.values = (ctypes.c_double * len(iface.variables))(
            *[NAN if v.start is None else float(v.start) for v in iface.variables])
        for vr, var in enumerate(iface.variables):
            cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[var.type]
            self.register_variable(cls(var.name, causality=_CAUSALITY[var.causality],
                                       variability=_VARIABILITY[var.variability],
                                       initial=_initial(var), description=var.description,
                                       getter=lambda vr=vr: self.values[vr],
                                       setter=lambda value, vr=vr: self.values.__setitem__(vr, value)))
        variables = iface.variables
        self._reals = {vr for vr, v in enumerate(variables) if v.type == "Real"}
        self._integers = {vr for vr, v in enumerate(variables) if v.type == "Integer"}
        self._booleans = {vr for vr, v in enumerate(variables) if v.type == "Boolean"}
        self._strings = {vr for vr, v in enumerate(variables) if v.type == "String"}
        self._fixed = {vr for vr, v in enumerate(variables) if v.causality == "parameter"}
        self._computed = {vr for vr, v in enumerate(variables)
                          if v.causality in ("output", "calculatedParameter")}
        self._inputs_real = {vr for vr, v in enumerate(variables)
                             if v.causality == "input" and v.type == "Real"}
        self.model = self.MODEL(iface, self.values)
        self.announce_values()

    #: What the shim may do with each value: a Real input (set any time), parameter (set
    #: before initialization ends), output or calculated parameter (read only); n: not a Real.
    _KINDS = {"input": "i", "parameter": "p", "output": "o", "calculatedParameter": "c"}

    def announce_values(self):
        """Tell the binary shim where the values are: one log line it keeps to itself.

        ``\x02shim-values <address> <count> <slave> <busy> <kinds>``, a kind letter per value
        reference, ``slave`` this object's address, ``busy`` that of :data:`_IN_DO_STEP`. The shim then serves fmi2GetReal of any
        Real, fmi2GetBoolean of a Boolean output (``b``, stored as 0.0 or 1.0) and
        fmi2SetReal of inputs (and of parameters before initialization ends) from this block,
        calls :meth:`do_step` itself (it keeps a reference to the bound method until the
        instance is freed or reset), and hands everything else to pythonfmu as before.
        """
        kinds = "".join(self._KINDS[v.causality] if v.type == "Real" else
                        "b" if v.type == "Boolean" and v.causality == "output" else "n"
                        for v in self.INTERFACE.variables)
        self.log(f"\x02shim-values {ctypes.addressof(self.values)} {len(self.values)} {id(self)} "
                 f"{ctypes.addressof(_IN_DO_STEP)} {kinds}",
                 Fmi2Status.ok)

    # pythonfmu's get_real/set_real check the type of every variable and call a
    # lambda per value; these index the value list.
    def get_real(self, vrs):
        if not self._reals.issuperset(vrs):
            bad = next(vr for vr in vrs if vr not in self._reals)
            self.refuse(f"fmi2GetReal: {bad} is not the value reference of a Real")
            return [0.0] * len(vrs)
        # in Initialization Mode, and before it (FMI 3.0's Instantiated: the FMI 3.0 binding reads
        # there; the FMI 2.0 shim has no getters in that state), from the current parameters
        previewing = self.in_initialization or (not self.initialized and self.failure is None)
        if previewing and not self._computed.isdisjoint(vrs):
            try:
                self.model.initialize(commit=False)   # the initial unknowns from the parameters
            except Exception as exc:  # an escaping exception would be fmi2Fatal
                self.refuse(f"fmi2GetReal: the initial outputs and calculated parameters cannot be "
                            f"computed from the current parameters and inputs: {exc}")
                return [0.0] * len(vrs)
        values = self.values
        return [values[vr] for vr in vrs]

    def get_integer(self, vrs):
        if not self._integers.issuperset(vrs):
            bad = next(vr for vr in vrs if vr not in self._integers)
            self.refuse(f"fmi2GetInteger: {bad} is not the value reference of an Integer")
            return [0] * len(vrs)
        return [int(self.values[vr]) for vr in vrs]

    def get_boolean(self, vrs):
        return self._get(vrs, self._booleans, "fmi2GetBoolean", "a Boolean", bool, False)

    def get_string(self, vrs):
        return self._get(vrs, self._strings, "fmi2GetString", "a String", str, "")

    def _get(self, vrs, kind_vrs, function, kind, convert, blank):
        if not kind_vrs.issuperset(vrs):
            bad = next(vr for vr in vrs if vr not in kind_vrs)
            self.refuse(f"{function}: {bad} is not the value reference of {kind}")
            return [blank] * len(vrs)
        return [convert(self.values[vr]) for vr in vrs]

    def set_boolean(self, vrs, values):
        self._set(vrs, values, self._booleans, "fmi2SetBoolean", "a Boolean", bool)

    def set_string(self, vrs, values):
        self._set(vrs, values, self._strings, "fmi2SetString", "a String", str)

    def set_real(self, vrs, values):
        if self._inputs_real.issuperset(vrs):        # the per-step path: inputs only
            mine = self.values
            for vr, value in zip(vrs, values):
                mine[vr] = value
            return
        self._set(vrs, values, self._reals, "fmi2SetReal", "a Real", float)

    def set_integer(self, vrs, values):
        self._set(vrs, values, self._integers, "fmi2SetInteger", "an Integer", int)

    def _set(self, vrs, values, kind_vrs, function, kind, convert):
        """Set by value reference; refuse (an error, not a crash) a wrong type, a computed
        variable, or a fixed parameter after initialization."""
        names = self.INTERFACE.variables
        for vr, value in zip(vrs, values):
            if vr not in kind_vrs:
                return self.refuse(f"{function}: {vr} is not the value reference of {kind}")
            if vr in self._computed:
                return self.refuse(f"{function}: {names[vr].name} is computed by the FMU "
                                   f"({names[vr].causality}): it cannot be set")
            if self.initialized and vr in self._fixed:
                return self.refuse(f"{function}: {names[vr].name} is a fixed parameter, set only "
                                   "before initialization ends")
            self.values[vr] = convert(value)

    def refuse(self, reason):
        """Log ``reason`` as an error (the call returns fmi2Error); the instance stays usable."""
        self.log(f"{self.instance_name}: {reason}", Fmi2Status.error)

    # FMU state: pythonfmu saves only the registered variables; an FMU's state
    # is all of it (the stepper, the protocol position, the failure), as JSON.
    def _get_fmu_state(self):
        values = [int(v) if var.type in ("Integer", "Boolean") else v
                  for v, var in zip(self.values, self.INTERFACE.variables)]
        return {"values": values, "failure": self.failure, "t_next": self.model.t_next,
                "initialized": self.initialized, "in_initialization": self.in_initialization,
                "internal": self.model.internal_state()}

    def _set_fmu_state(self, state):
        try:
            restored = self._checked_state(state)
        except Exception as exc:  # an escaping exception would be fmi2Fatal
            self.refuse(f"fmi2SetFMUstate: not a valid state of this FMU: {exc}")
            return
        for key, value in restored.items():
            if key == "values":
                self.values[:] = [float(v) for v in value]     # in place: the shim reads this block
            elif key in ("failure", "initialized", "in_initialization"):
                setattr(self, key, value)
            else:                                              # t_next and the model's own
                setattr(self.model, key, value)

    def _checked_state(self, state):
        """The attributes a state sets, each checked (nothing is set before all are valid)."""
        keys = {"values", "failure", "t_next", "initialized", "in_initialization", "internal"}
        if not isinstance(state, dict) or set(state) != keys:
            raise ValueError(f"expected the keys {sorted(keys)}")
        values, variables = state["values"], self.INTERFACE.variables
        if not isinstance(values, list) or len(values) != len(variables):
            raise ValueError(f"expected {len(variables)} values")
        for value, var in zip(values, variables):
            kinds = (int, float) if var.type == "Real" else (int,)
            if isinstance(value, bool) or not isinstance(value, kinds):
                raise ValueError(f"{var.name}: not a {var.type}")
        t_next, failure, initialized = state["t_next"], state["failure"], state["initialized"]
        if not (isinstance(t_next, (int, float)) and not isinstance(t_next, bool) and math.isfinite(t_next)):
            raise ValueError("t_next: not a finite time")
        if not (failure is None or isinstance(failure, str)) or not isinstance(initialized, bool) \
                or not isinstance(state["in_initialization"], bool):
            raise ValueError("failure or initialized: of the wrong type")
        if initialized == (state["internal"] is None):
            raise ValueError("internal: does not match initialized")
        return dict(values=list(values), failure=failure, t_next=t_next, initialized=initialized,
                    in_initialization=state["in_initialization"],
                    **self.model.checked_internal(list(values), state["internal"]))

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        """pythonfmu's deserialization, never raising (an exception would be fmi2Fatal): bytes
        that are not JSON give {}, which fmi2SetFMUstate then refuses. The shim has already
        checked the checksum of the bytes."""
        try:
            return json.loads(bytes(data).decode("utf-8"))
        except Exception:  # noqa: BLE001
            return {}

    def fail(self, reason):
        """Log ``reason`` with status fmi2Error and keep the instance failed."""
        self.failure = str(reason)
        self.log(f"{self.instance_name}: {self.failure}", Fmi2Status.error)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.model.t_next = float(start_time)

    def do_step(self, current_time, step_size):
        try:
            if self.failure is not None:
                raise RuntimeError(f"instance is in the error state: {self.failure}")
            self.model.step(current_time, step_size)
            return True
        except Exception as exc:  # an escaping exception would be fmi2Fatal
            self.fail(f"fmi2DoStep: {exc}")
            return False

    def enter_initialization_mode(self):
        self.in_initialization = True

    def exit_initialization_mode(self):
        self.in_initialization = False
        try:
            self.model.initialize()
            self.initialized = True
        except InvalidInput as exc:
            self.fail(f"invalid input: {exc}")
            self.initialized = False
        except (ValueError, ArithmeticError) as exc:   # the checks' refusals (DesignError ...)
            self.fail(f"invalid parameter: {exc}")
            self.initialized = False
        except Exception as exc:  # a bug, not the user's parameter; escaping it would be fmi2Fatal
            self.fail(f"initialization failed ({type(exc).__name__}): {exc}")
            self.initialized = False



class ControllerSlave(TableSlave):
    """The controller's slave: :class:`~.model.ControllerModel` behind FMI 2.0."""

    MODEL = ControllerModel


class PlantSlave(TableSlave):
    """The plant's slave: :class:`~.model.PlantModel` behind FMI 2.0."""

    MODEL = PlantModel


def _slave_class(base, iface, description, version):
    return type(iface.model_identifier, (base,), {
        "INTERFACE": iface, "author": AUTHOR, "version": version, "description": description,
        "__module__": base.__module__, "__doc__": description})


def controller_class(iface, description=None, version="0"):
    """The pythonfmu slave class of a controller interface (its name: the model identifier)."""
    return _slave_class(ControllerSlave, iface, description or iface.description, version)


def plant_class(iface, description=None, version="0"):
    """The pythonfmu slave class of a plant interface."""
    return _slave_class(PlantSlave, iface, description or iface.description, version)


def slave_class(kind, spec=None, version="0"):
    """The slave class of an FMU: ``kind`` "controller" or "plant", ``spec`` a spec (a dict as
    read from its file; structured names), or None for the paper's x-axis with the first
    version's scalar names; ``version``: the build's, for the modelDescription."""
    from ..interface import CONTROLLER, PLANT, Interface, load_spec

    if kind not in ("controller", "plant"):
        raise ValueError(f"kind must be controller or plant, got {kind!r}")
    if spec is None:
        iface = CONTROLLER if kind == "controller" else PLANT
    else:
        iface = getattr(Interface, kind)(load_spec(spec))
    return (controller_class if kind == "controller" else plant_class)(iface, version=version)
