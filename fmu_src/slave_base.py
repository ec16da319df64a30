"""FMI plumbing shared by the two slaves: variable table, protocol checks, errors.

A slave declares its interface as a table of :class:`Var` rows; this module
registers them with pythonfmu and keeps the units and descriptions that
``build_fmu.py`` writes into the modelDescription (pythonfmu writes no units).

Error handling: pythonfmu turns any Python exception into fmi2Fatal and drops
its text unless logging is on. The slaves therefore never let an exception
escape. They log the reason with status fmi2Error and return normally (or
False from ``do_step``); the FMU's binary shim (``shim/fmi2_shim.c``) sees the
error-status message and returns fmi2Error from that call. Once failed, an
instance stays failed: every later ``do_step`` repeats the reason.
"""

import math
from collections import namedtuple

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu import Integer, Real
from pythonfmu.default_experiment import DefaultExperiment

Var = namedtuple("Var", "name type causality variability unit description")

#: Units declared by the FMUs: name -> exponents of the SI base units.
UNIT_DEFINITIONS = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m.s": {"m": 1, "s": 1},
    "s": {"s": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "m/(N.s)": {"kg": -1, "s": 1},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N/(m.s)": {"kg": 1, "s": -3},
    "m/(N.s2)": {"kg": -1},
    "1/m2": {"m": -2},
    "s2/m2": {"m": -2, "s": 2},
    "1/(m2.s2)": {"m": -2, "s": -2},
    "1/N2": {"kg": -2, "m": -2, "s": 4},
}

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}

#: Communication step size and stop time of the DefaultExperiment (5 kHz).
DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=2e-4)


def model_parameters(whose):
    """The six Var rows of the 2x2 model (eq. 22), ``whose`` names the model in the text."""
    rows = (("a11", "1/s", "A[1,1]"), ("a12", None, "A[1,2] (m/s per m/s)"),
            ("a21", "1/s2", "A[2,1]"), ("a22", "1/s", "A[2,2]"),
            ("b1", "m/(N.s)", "B[1]"), ("b2", "m/(N.s2)", "B[2]"))
    return tuple(Var(name, "Real", "parameter", "fixed", unit, f"{whose} {entry}")
                 for name, unit, entry in rows)


def _initial(var):
    if var.causality == "parameter":
        return Fmi2Initial.exact
    if var.causality in ("output", "calculatedParameter"):
        return Fmi2Initial.calculated
    return None


class TableSlave(Fmi2Slave):
    """Base class of the slaves: registers ``VARIABLES`` and checks the protocol."""

    VARIABLES = ()
    default_experiment = DEFAULT_EXPERIMENT

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.failure = None
        self.t_next = None
        self.initialized = False
        for var in self.VARIABLES:
            cls = Real if var.type == "Real" else Integer
            self.register_variable(cls(var.name, causality=_CAUSALITY[var.causality],
                                       variability=_VARIABILITY[var.variability],
                                       initial=_initial(var), description=var.description))

        self._reals = {vr: var.name for vr, var in self.vars.items() if isinstance(var, Real)}
        self._integers = {vr: var.name for vr, var in self.vars.items() if isinstance(var, Integer)}
        self._fixed = {vr for vr, var in self.vars.items()
                       if var.causality == Fmi2Causality.parameter}
        self.check_shared_modules()

    # pythonfmu's get_real/set_real check the type of every variable and call a
    # lambda per value; these do the same by a look-up in a dict of names.
    def get_real(self, vrs):
        try:
            return [getattr(self, self._reals[vr]) for vr in vrs]
        except KeyError as exc:
            self.refuse(f"fmi2GetReal: {exc.args[0]} is not the value reference of a Real")
            return [0.0] * len(vrs)

    def get_integer(self, vrs):
        try:
            return [int(getattr(self, self._integers[vr])) for vr in vrs]
        except KeyError as exc:
            self.refuse(f"fmi2GetInteger: {exc.args[0]} is not the value reference of an Integer")
            return [0] * len(vrs)

    def set_real(self, vrs, values):
        self._set(vrs, values, self._reals, "fmi2SetReal", "a Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, self._integers, "fmi2SetInteger", "an Integer")

    def _set(self, vrs, values, names, function, kind):
        """Set by value reference; refuse (an error, not a crash) a wrong type or a fixed parameter."""
        for vr, value in zip(vrs, values):
            if vr not in names:
                return self.refuse(f"{function}: {vr} is not the value reference of {kind}")
            if self.initialized and vr in self._fixed:
                return self.refuse(f"{function}: {names[vr]} is a fixed parameter, set only "
                                   "before initialization ends")
            setattr(self, names[vr], value)

    def refuse(self, reason):
        """Log ``reason`` as an error (the call returns fmi2Error); the instance stays usable."""
        self.log(f"{self.instance_name}: {reason}", Fmi2Status.error)

    # FMU state: pythonfmu saves only the registered variables; an FMU's state
    # is all of it (the stepper, the protocol position, the failure), as JSON.
    def _get_fmu_state(self):
        return {"variables": {v.name: getattr(self, v.name) for v in self.VARIABLES},
                "failure": self.failure, "t_next": self.t_next, "initialized": self.initialized,
                "internal": self.internal_state()}

    def _set_fmu_state(self, state):
        try:
            for name, value in state["variables"].items():
                setattr(self, name, value)
            self.failure, self.t_next = state["failure"], state["t_next"]
            self.initialized = state["initialized"]
            self.restore_internal(state["internal"])
        except Exception as exc:  # an escaping exception would be fmi2Fatal
            self.fail(f"fmi2SetFMUstate: not a state of this FMU ({exc!r})")

    def internal_state(self):
        """JSON-serializable state beyond the variables (None before initialization)."""
        raise NotImplementedError

    def restore_internal(self, state):
        raise NotImplementedError

    def check_shared_modules(self):
        """Warn if this process's maglev_core is another FMU's copy of a different version.

        One interpreter per process: the first FMU to import ``maglev_core``
        and ``slave_base`` serves every FMU loaded after it. Same version, no
        harm; a different one is worth a warning.
        """
        import re
        from pathlib import Path

        import maglev_core

        if not self.resources:
            return
        mine = Path(self.resources) / "maglev_core" / "__init__.py"
        if Path(maglev_core.__file__).resolve() == mine.resolve() or not mine.is_file():
            return
        found = re.search(r'__version__ = "([^"]+)"', mine.read_text())
        if found and found.group(1) != maglev_core.__version__:
            self.log(f"{self.instance_name}: this process already runs maglev_core "
                     f"{maglev_core.__version__} from {Path(maglev_core.__file__).parent} "
                     f"(another FMU); this FMU ships {found.group(1)} and uses the loaded one",
                     Fmi2Status.warning)

    def parameters(self):
        """The current values of the parameters, by name."""
        return {v.name: getattr(self, v.name) for v in self.VARIABLES if v.causality == "parameter"}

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
        if not 0.0 < h < math.inf:
            raise ValueError(f"expected communicationStepSize > 0, got {h!r}")
        if self.t_next is None:
            self.t_next = t
        elif abs(t - self.t_next) > 1e-9 * (h + abs(t)):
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

    def guarded(self, what, action):
        """Run ``action()``; on any exception log '<what>: <reason>' as an error."""
        try:
            action()
            return True
        except Exception as exc:  # an escaping exception would be fmi2Fatal
            self.fail(f"{what}: {exc}")
            return False
