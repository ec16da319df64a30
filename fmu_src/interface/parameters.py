"""From an FMU's variable values to the core's objects, every check naming the variable.

:func:`build_controller` and :func:`build_plant` take an
:class:`~multiscale_fmu.interface.spec.Interface` (the variable table) and the variables'
values by value reference. The checks run in a fixed order, and the native C
flavour (``native/design.c``) runs the same ones in the same order with the
same messages:

1. ``mode`` in 0..3, ``design`` in {0, 1};
2. every Real parameter finite (by its name);
3. ranges: ``Ts`` in [TS_MIN, TS_MAX], ``switch_time`` and ``ramp_time`` in
   [0, MAX_TIME], ``reset_band`` in (0, 1);
4. each diagonal entry of ``Q`` and ``Q_track`` >= 0, of ``R`` > 0 (by the
   variable that sets it), and each of the three exactly symmetric;
5. the design (:func:`design.lqr_pi` or :func:`design.dlqr_pi`), its message
   prefixed with the variables of the model and the weights; mode 2 also the
   tracking design from ``Q_track``.
"""

import math

from ..control.design import dlqr_pi, lqr_pi
from ..control.errors import DesignError
from ..control.law import GAIN_SWITCHING, INTEGRAL_RESET, MODES, GainSwitchingLaw, IntegralResetLaw, SampledLaw
from ..control.plant import PlantStepper
from .spec import INFINITE_OK, MAX_DELAY, Interface, builtin_spec

__all__ = ["MAGLEV", "MAGLEV_SPEC", "CONTROLLER", "PLANT", "CONTROLLER_DEFAULTS", "PLANT_DEFAULTS",
           "TS_MIN", "TS_MAX", "MAX_TIME", "build_controller", "build_plant", "num"]

#: Valid range of the sample period (s): below it a step of 1 s would need more than
#: 1e9 samples; above it nothing is sampled in any realistic run.
TS_MIN, TS_MAX = 1e-9, 1e3
#: Upper bound of switch_time and ramp_time (s), so sample counts stay below 2^53.
MAX_TIME = 1e6

#: The paper's x-axis (eq. 22) and its FMUs with the first version's scalar names.
MAGLEV_SPEC = builtin_spec("maglev_x")
CONTROLLER = Interface.controller(MAGLEV_SPEC, structured=False)
PLANT = Interface.plant(MAGLEV_SPEC, structured=False)
MAGLEV = {name: CONTROLLER.variables[CONTROLLER.index[name]].start
          for name in ("a11", "a12", "a21", "a22", "b1", "b2")}
CONTROLLER_DEFAULTS = {v.name: v.start for v in CONTROLLER.variables if v.causality == "parameter"}
PLANT_DEFAULTS = {v.name: v.start for v in PLANT.variables if v.causality == "parameter"}

#: ``design``: 0 the paper's continuous LQ design (default), 1 the discrete LQ
#: design of the system sampled at Ts (:func:`design.dlqr_pi`), only when asked.
CONTINUOUS, DISCRETE = 0, 1


def num(x):
    """A number in messages: C's ``%.17g``, so both flavours print the same text."""
    return f"{x:.17g}" if isinstance(x, float) else str(x)


def _values(iface, params):
    """Values by value reference from ``params`` (by name; the others at their start)."""
    if isinstance(params, dict):
        unknown = set(params) - set(iface.index)
        if unknown:
            raise DesignError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
        values = iface.start_values()
        for name, value in params.items():
            values[iface.index[name]] = value
        return values
    # values by value reference (an FMU's block of doubles): Integers back to int
    return [int(v) if var.type == "Integer" and float(v).is_integer() else v
            for v, var in zip(params, iface.variables)]


def _check_finite(iface, values):
    """Every Real parameter a finite number; a limit (u_max, travel) may also be +infinity."""
    for vr, var in enumerate(iface.variables):
        if var.causality == "parameter" and var.type == "Real":
            value = values[vr]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise DesignError(f"{var.name}: must be a finite number, got {num(value)}")
            if var.targets[0][0] in INFINITE_OK:
                if math.isnan(value) or value == -math.inf:
                    raise DesignError(f"{var.name}: must be a number > 0 or INF (no limit), "
                                      f"got {num(value)}")
            elif not math.isfinite(value):
                raise DesignError(f"{var.name}: must be a finite number, got {num(value)}")


def _check_vector(iface, P, key, ok, what):
    """Each entry of the vector ``key`` (by the variable that sets it) satisfies ``ok``."""
    for i, value in enumerate(P[key]):
        name = iface.element_name(key, i)
        if name is not None and not ok(value):
            raise DesignError(f"{name}: {what}, got {num(float(value))}")


def _check_choice(P, key, choices, what):
    if P[key] not in choices:
        raise DesignError(f"{key}: must be {what}, got {num(P[key])}")


def _check_diagonals(iface, P):
    """Diagonal weights, by the variable that sets each (a fixed entry is the spec's, checked there)."""
    for key, strict in (("Q", False), ("R", True), ("Q_track", False)):
        M = P[key]
        for a in range(M.shape[0]):
            name = iface.element_name(key, a, a)
            if name is None:
                continue
            if strict and not M[a, a] > 0:
                raise DesignError(f"{name}: the LQ input weight must be > 0, got {num(float(M[a, a]))}")
            if not strict and not M[a, a] >= 0:
                raise DesignError(f"{name}: an LQ state weight must be >= 0, got {num(float(M[a, a]))}")
        for a in range(M.shape[0]):
            for b in range(a + 1, M.shape[0]):
                if M[a, b] != M[b, a]:
                    upper = iface.element_name(key, a, b) or f"{key}[{a + 1},{b + 1}]"
                    lower = iface.element_name(key, b, a) or f"{key}[{b + 1},{a + 1}]"
                    raise DesignError(f"{upper}: {key} must be symmetric, but {upper} = "
                                      f"{num(float(M[a, b]))} and {lower} = {num(float(M[b, a]))}")


def controller_problem(iface, params):
    """Check the controller's parameters (steps 1-4 above); return the design problem (key -> value).

    ``params``: values by value reference (a list) or by name (a dict; the
    others keep their start values).
    """
    values = _values(iface, params)
    P = iface.assemble(values)
    if P["mode"] not in MODES:
        raise DesignError(f"mode: must be one of {sorted(MODES)}, got {num(P['mode'])}")
    if P["design"] not in (CONTINUOUS, DISCRETE):
        raise DesignError(f"design: must be 0 (continuous LQ) or 1 (discrete LQ at Ts), "
                          f"got {num(P['design'])}")
    _check_choice(P, "anti_windup", (0, 1), "0 (off) or 1 (conditional integration)")
    _check_finite(iface, values)
    Ts = P["Ts"]
    if not Ts > 0:
        raise DesignError(f"Ts: the sample period must be > 0, got {num(float(Ts))}")
    if not TS_MIN <= Ts <= TS_MAX:
        raise DesignError(f"Ts: must lie in [{TS_MIN:g}, {TS_MAX:g}] s, got {num(float(Ts))}")
    for name in ("switch_time", "ramp_time"):
        if not 0 <= P[name] <= MAX_TIME:
            raise DesignError(f"{name}: must lie in [0, {MAX_TIME:g}] s, got {num(float(P[name]))}")
    if not 0.0 < P["reset_band"] < 1.0:
        raise DesignError(f"reset_band: must lie in (0, 1), got {num(float(P['reset_band']))}")
    _check_vector(iface, P, "u_max", lambda v: v > 0, "the command limit must be > 0 (INF: no limit)")
    _check_vector(iface, P, "travel", lambda v: v > 0, "the reference model's travel must be > 0 "
                  "(INF: none)")
    _check_diagonals(iface, P)
    return P


def _context(iface, weights):
    model = ", ".join(label for label in (iface.labels["A"], iface.labels["B"],
                                          iface.labels["Cp"] if iface.structured else "") if label)
    return f"model ({model}) and weights ({iface.labels[weights]}, {iface.labels['R']})"


def design_of(iface, P, weights="Q"):
    """The LQ-PI design of the problem ``P`` with the weights ``P[weights]``; errors name the variables."""
    try:
        if P["design"] == DISCRETE:
            return dlqr_pi(P["A"], P["B"], P["Cp"], P[weights], P["R"], P["Ts"])
        return lqr_pi(P["A"], P["B"], P["Cp"], P[weights], P["R"])
    except DesignError as exc:
        raise DesignError(f"{_context(iface, weights)}: {exc}") from None


def build_controller(iface, params):
    """Check, design and return ``(law, design)`` for a controller interface.

    Returns
    -------
    law : SampledLaw, GainSwitchingLaw or IntegralResetLaw
    design : PIDesign
        The main design (from ``Q``).

    Raises
    ------
    DesignError
        Naming the variable, or the variables of the model and weights for a
        design that fails.
    """
    P = controller_problem(iface, params)
    design = design_of(iface, P)
    mode, args = P["mode"], (P["A"], P["B"], P["Cp"], design)
    limits = dict(u_max=P["u_max"], anti_windup=int(P["anti_windup"]), travel=P["travel"])
    if mode == GAIN_SWITCHING:
        track = design_of(iface, P, "Q_track")
        law = GainSwitchingLaw(*args, track, P["Ts"], P["xm0"], P["switch_time"], P["ramp_time"],
                               **limits)
    elif mode == INTEGRAL_RESET:
        law = IntegralResetLaw(*args, P["Ts"], P["xm0"], P["reset_band"], **limits)
    else:
        law = SampledLaw(*args, P["Ts"], mode, P["xm0"], **limits)
    return law, design


def plant_problem(iface, params):
    """Check the plant's parameters; return its problem (key -> value). In this order:
    ``delay`` in 0..MAX_DELAY, ``force_model`` in {0, 1}; every Real parameter finite (the
    limits u_max and travel may be INF); u_max, travel > 0; res >= 0; gap, F_bias > 0."""
    values = _values(iface, params)
    P = iface.assemble(values)
    _check_choice(P, "delay", range(MAX_DELAY + 1), f"a whole number of steps in 0..{MAX_DELAY}")
    _check_choice(P, "force_model", (0, 1), "0 (linear) or 1 (electromagnetic)")
    _check_finite(iface, values)
    _check_vector(iface, P, "u_max", lambda v: v > 0, "the actuator limit must be > 0 (INF: no limit)")
    _check_vector(iface, P, "travel", lambda v: v > 0, "the travel must be > 0 (INF: no stops)")
    _check_vector(iface, P, "res", lambda v: v >= 0, "the sensor resolution must be >= 0 (0: off)")
    _check_vector(iface, P, "gap", lambda v: v > 0, "the air gap must be > 0")
    _check_vector(iface, P, "F_bias", lambda v: v > 0, "the bias force must be > 0")
    return P


def build_plant(iface, params):
    """Return a :class:`PlantStepper` for a plant interface (values by reference or by name)."""
    P = plant_problem(iface, params)
    return PlantStepper(P["A"], P["B"], P["x0"], u_max=P["u_max"], travel=P["travel"],
                        P=P["P"], res=P["res"], delay=int(P["delay"]),
                        force_model=int(P["force_model"]), gap=P["gap"], F_bias=P["F_bias"],
                        G=P["G"])
