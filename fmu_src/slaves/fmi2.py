"""The pythonfmu slaves, generic over a variable table (:class:`multiscale_fmu.interface.spec.Interface`).

:func:`slave_class` makes the slave class of an FMU: the paper's x-axis with the first
version's scalar names (``MultiscaleController``, ``MaglevPlant``) or any spec with FMI 2.0
structured names; the build writes the script that calls it into each FMU. Variable values
live in one list indexed by value reference, as in the native flavour.

Error handling: pythonfmu turns any Python exception into fmi2Fatal and drops
its text unless logging is on. The slaves therefore never let an exception
escape. They log the reason with status fmi2Error and return normally (or
False from ``do_step``); the FMU's binary shim (``shim/fmi2_shim.c``) sees the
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

from ..control.law import SampleClock
from ..control.plant import GapClosed, NonFiniteState
from ..interface.parameters import build_controller, build_plant, num
from .sharing import check_shared_copy


__all__ = ["slave_class", "controller_class", "plant_class", "hold_module_globals", "TableSlave",
           "AUTHOR"]


class InvalidInput(ValueError):
    """An input that initialization cannot take (a non-finite measurement noise)."""


AUTHOR = "multiscale-fmu project"
NAN = float("nan")
INF = float("inf")

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}

_HELD = []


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

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        iface = self.INTERFACE
        if self.resources:          # an FMU's instance: it must run the code it carries
            check_shared_copy(Path(self.resources) / "multiscale_fmu")
        self.failure = None
        self.t_next = 0.0             # the start time: fmi2SetupExperiment's, or 0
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
        self.announce_values()

    #: What the shim may do with each value: a Real input (set any time), parameter (set
    #: before initialization ends), output or calculated parameter (read only); n: not a Real.
    _KINDS = {"input": "i", "parameter": "p", "output": "o", "calculatedParameter": "c"}

    def announce_values(self):
        """Tell the binary shim where the values are: one log line it keeps to itself.

        ``\x02shim-values <address> <count> <kinds>``, a kind letter per value
        reference. The shim then serves fmi2GetReal of any Real, fmi2GetBoolean of a
        Boolean output (``b``, stored as 0.0 or 1.0) and fmi2SetReal of inputs (and of
        parameters before initialization ends) from this block, and hands everything
        else to the slave as before.
        """
        kinds = "".join(self._KINDS[v.causality] if v.type == "Real" else
                        "b" if v.type == "Boolean" and v.causality == "output" else "n"
                        for v in self.INTERFACE.variables)
        self.log(f"\x02shim-values {ctypes.addressof(self.values)} {len(self.values)} {kinds}",
                 Fmi2Status.ok)

    # pythonfmu's get_real/set_real check the type of every variable and call a
    # lambda per value; these index the value list.
    def get_real(self, vrs):
        if not self._reals.issuperset(vrs):
            bad = next(vr for vr in vrs if vr not in self._reals)
            self.refuse(f"fmi2GetReal: {bad} is not the value reference of a Real")
            return [0.0] * len(vrs)
        if self.in_initialization and not self._computed.isdisjoint(vrs):
            try:
                self._initialize(commit=False)   # the initial unknowns from the current parameters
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
        return {"values": values, "failure": self.failure, "t_next": self.t_next,
                "initialized": self.initialized, "in_initialization": self.in_initialization,
                "internal": self.internal_state()}

    def _set_fmu_state(self, state):
        try:
            restored = self._checked_state(state)
        except Exception as exc:  # an escaping exception would be fmi2Fatal
            self.refuse(f"fmi2SetFMUstate: not a valid state of this FMU: {exc}")
            return
        for key, value in restored.items():
            if key == "values":
                self.values[:] = [float(v) for v in value]     # in place: the shim reads this block
            else:
                setattr(self, key, value)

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
                    **self.checked_internal(list(values), state["internal"]))

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        """pythonfmu's deserialization, never raising (an exception would be fmi2Fatal): bytes
        that are not JSON give {}, which fmi2SetFMUstate then refuses. The shim has already
        checked the checksum of the bytes."""
        try:
            return json.loads(bytes(data).decode("utf-8"))
        except Exception:  # noqa: BLE001
            return {}

    def internal_state(self):
        """JSON-serializable state beyond the variables (None before initialization)."""
        raise NotImplementedError

    def checked_internal(self, values, internal):
        """The model's attributes from ``internal_state``'s output, rebuilt and checked."""
        raise NotImplementedError

    def fail(self, reason):
        """Log ``reason`` with status fmi2Error and keep the instance failed."""
        self.failure = str(reason)
        self.log(f"{self.instance_name}: {self.failure}", Fmi2Status.error)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.t_next = float(start_time)

    def check_step(self, t, h):
        """Reject a step after a failure, at a wrong communication point or with h <= 0."""
        if self.failure is not None:
            raise RuntimeError(f"instance is in the error state: {self.failure}")
        if not -math.inf < t < math.inf:
            raise ValueError(f"expected a finite currentCommunicationPoint, got {t!r}")
        if not 0.0 < h < math.inf:
            raise ValueError(f"expected communicationStepSize > 0, got {h!r}")
        if abs(t - self.t_next) > 1e-9 * (h + abs(t)):
            raise ValueError(f"expected currentCommunicationPoint = {self.t_next!r}, "
                             f"got {t!r}")

    def do_step(self, current_time, step_size):
        try:
            self._step(current_time, step_size)
            return True
        except Exception as exc:  # an escaping exception would be fmi2Fatal
            self.fail(f"fmi2DoStep: {exc}")
            return False

    def _step(self, t, h):
        raise NotImplementedError

    def enter_initialization_mode(self):
        self.in_initialization = True

    def exit_initialization_mode(self):
        self.in_initialization = False
        try:
            self._initialize()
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

    def _initialize(self, commit=True):
        """Design (or build) from the parameters, set the outputs and calculated parameters;
        ``commit`` False: only those values (a preview in initialization mode)."""
        raise NotImplementedError

    def _inputs(self, vrs, names):
        """Input values, refused unless every one is finite."""
        values = self.values
        out = [values[vr] for vr in vrs]
        if not all(map(math.isfinite, out)):
            bad = ", ".join(f"{names[vr].name} = {num(values[vr])}" for vr in vrs)
            raise ValueError(f"inputs must be finite, got {bad}")
        return out


class ControllerSlave(TableSlave):
    """The sampled control law of :mod:`multiscale_fmu.control.law`: designs when initialization ends,
    samples at its own instants ``t0 + j Ts`` inside ``do_step``."""

    def __init__(self, **kwargs):
        self.law = self.clock = None
        super().__init__(**kwargs)
        iface = self.INTERFACE
        self._in = iface.vrs("r") + iface.vrs("y")       # w = [r; y]
        self._out = iface.vrs("u") + iface.vrs("xm") + iface.vrs("xi")
        self._calculated = [(vr, v.targets[0]) for vr, v in enumerate(iface.variables)
                            if v.causality == "calculatedParameter"]

    def _initialize(self, commit=True):
        law, design = build_controller(self.INTERFACE, self.values)
        gains = {"K_C": design.K_C, "K_I": design.K_I, "N_x": design.N_x, "N_u": design.N_u}
        for vr, (key, i, j) in self._calculated:
            self.values[vr] = float(gains[key][i, j])
        self._outputs(law)
        if commit:
            self.law, self.clock = law, SampleClock(self.t_next, law.Ts)

    def internal_state(self):
        if self.law is None:
            return None
        return {"law": self.law.get_state(), "clock": [self.clock.t0, self.clock.j]}

    def checked_internal(self, values, internal):
        if internal is None:
            return {"law": None, "clock": None}
        law, _ = build_controller(self.INTERFACE, values)     # same parameters, same design
        if not isinstance(internal, dict) or set(internal) != {"law", "clock"}:
            raise ValueError("internal: expected law and clock")
        law.set_state(internal["law"])
        t0, j = internal["clock"]
        if not (isinstance(t0, (int, float)) and math.isfinite(t0) and isinstance(j, int)
                and not isinstance(j, bool) and 0 <= j <= 2 ** 53):
            raise ValueError("clock: t0 must be finite and j a count of samples")
        clock = SampleClock(t0, law.Ts)
        clock.j, clock.t_next = j, t0 + j * law.Ts
        return {"law": law, "clock": clock}

    def _outputs(self, law=None):
        values, law = self.values, law or self.law
        for vr, value in zip(self._out, law.u + law.s):
            values[vr] = value

    def _step(self, t, h):
        self.check_step(t, h)
        law = self.law
        if law is None:
            raise RuntimeError("fmi2DoStep before initialization ended")
        w = self._inputs(self._in, self.INTERFACE.variables)
        clock = (self.clock.j, self.clock.t_next)
        samples = self.clock.due(t, h)
        if samples:
            snap = law.snapshot()
            for _ in range(samples):
                law.sample(w)
            for vr, value in zip(self._out, law.u):
                if not math.isfinite(value):
                    # refused, and nothing of the step kept: the state is the one before it
                    law.restore(snap)
                    self.clock.j, self.clock.t_next = clock
                    raise ValueError(f"the command {self.INTERFACE.variables[vr].name} is not "
                                     f"finite ({num(value)}): the inputs are too large for this design")
            self._outputs()
        self.t_next = t + h


class PlantSlave(TableSlave):
    """``x' = A x + B (u + d)``, ``y = x + n``, advanced by the exact ZOH of each communication
    step (u + d held over the step): any step size gives the exact sampled trajectory."""

    def __init__(self, **kwargs):
        self.plant = None
        super().__init__(**kwargs)
        iface = self.INTERFACE
        self._u, self._d, self._n = iface.vrs("u"), iface.vrs("d"), iface.vrs("n")
        self._y, self._x = iface.vrs("y"), iface.vrs("x")
        self._at_stop = iface.slot(("at_stop",))

    def _initialize(self, commit=True):
        plant = build_plant(self.INTERFACE, self.values)
        names = self.INTERFACE.variables
        for vr in self._n:                # y = x + n from the first output on
            if not math.isfinite(self.values[vr]):
                raise InvalidInput(f"{names[vr].name}: the measurement noise must be finite, got "
                                   f"{num(self.values[vr])}")
        self._outputs(plant)
        if commit:
            self.plant = plant

    def internal_state(self):
        if self.plant is None:
            return None
        return {"x": list(self.plant.x), "history": [list(x) for x in self.plant.history],
                "at_stop": self.plant.at_stop}

    def checked_internal(self, values, internal):
        if internal is None:
            return {"plant": None}
        plant = build_plant(self.INTERFACE, values)
        if not isinstance(internal, dict) or set(internal) != {"x", "history", "at_stop"}:
            raise ValueError("internal: expected x, history and at_stop")
        finite = lambda x: (isinstance(x, list) and len(x) == plant.n and all(  # noqa: E731
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x))
        x, history = internal["x"], internal["history"]
        if not finite(x):
            raise ValueError(f"x: expected {plant.n} finite numbers")
        if not (isinstance(history, list) and len(history) == plant.delay and all(map(finite, history))):
            raise ValueError(f"history: expected {plant.delay} states of {plant.n} finite numbers "
                             "(the delay line)")
        if not isinstance(internal["at_stop"], bool):
            raise ValueError("at_stop: expected true or false")
        plant.x = [float(v) for v in x]
        plant.history = [[float(v) for v in h] for h in history]
        plant.at_stop = internal["at_stop"]
        return {"plant": plant}

    def _outputs(self, plant):
        values = self.values
        y = plant.measured([values[vr] for vr in self._n])
        for vr_x, vr_y, xj, yj in zip(self._x, self._y, plant.x, y):
            values[vr_x] = xj
            values[vr_y] = yj
        values[self._at_stop] = 1.0 if plant.at_stop else 0.0

    def _step(self, t, h):
        self.check_step(t, h)
        if self.plant is None:
            raise RuntimeError("fmi2DoStep before initialization ended")
        names = self.INTERFACE.variables
        values = self.values
        u = [values[a] for a in self._u]
        d = [values[b] for b in self._d]
        f = [a + b for a, b in zip(u, d)]
        if not all(map(math.isfinite, f)) or not all(map(math.isfinite, (values[vr] for vr in self._n))):
            for vrs in (self._u, self._d, self._n):
                self._inputs(vrs, names)             # raises naming the inputs
            raise ValueError(f"the force u + d is not finite ({f})")
        try:
            self.plant.step(u, h, d)
        except NonFiniteState as exc:
            raise ValueError(f"the state {names[self._x[exc.index]].name} is not finite after the "
                             f"step ({num(exc.value)}): the step of {h:g} s is too long for this "
                             "plant, or its input too large") from None
        except GapClosed as exc:
            raise ValueError(f"force_model 1: the air gap of actuator {exc.index + 1} closed in "
                             f"the step (g/gap = {num(exc.ratio)}): the stage hit the magnet "
                             "(travel beyond the gap)") from None
        self._outputs(self.plant)
        self.t_next = t + h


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
