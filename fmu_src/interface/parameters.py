"""From an FMU's variable values to the core's objects, every check naming the variable.

:func:`build_controller` and :func:`build_plant` take an
:class:`~multiscale_fmu.interface.spec.Interface` (the variable table) and the variables'
values by value reference (or by name). They check the values against the parameter rules
(:mod:`.rules`: the one table both flavours check, in the same order, with the same
messages), then build the design and the steppers; a design that fails is refused with its
reason prefixed by the variables of the model and the weights (the native flavour's
``native/controller.c`` does the same).
"""

import collections

import numpy as np

from ..control.design import dlqr_pi, lqr_pi
from ..control.errors import DesignError
from ..control.law import (GAIN_SWITCHING, INTEGRAL_RESET, LIMIT_KEYS, GainSwitchingLaw, IntegralResetLaw,
                           SampledLaw)
from ..control.plant import PlantStepper
from .rules import check, num
from .spec import Interface, builtin_spec

__all__ = ["MAGLEV", "MAGLEV_SPEC", "CONTROLLER", "PLANT", "CONTROLLER_DEFAULTS", "PLANT_DEFAULTS",
           "build_controller", "build_plant", "num"]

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


def controller_problem(iface, params):
    """Check the controller's parameters (:mod:`.rules`); return the design problem (key -> value).

    ``params``: values by value reference (a list) or by name (a dict; the
    others keep their start values).
    """
    values = _values(iface, params)
    P = iface.assemble(values)
    check(iface, values, P)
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


#: The problems and designs of the latest parameter sets, by interface and values: a sweep's
#: runs, a reset instance and a restored state design again from values that give the same
#: design, so it is made once (its arrays read-only: shared by the laws built from it).
_DESIGNS = collections.OrderedDict()
_KEEP = 16


def _designed(iface, values):
    """``(P, design, track design or None)`` of an interface's values, made once."""
    key = (id(iface), repr(values))          # repr: -0.0 and 0.0 are two parameter sets
    hit = _DESIGNS.get(key)
    if hit is not None and hit[0] is iface:
        _DESIGNS.move_to_end(key)
        return hit[1:]
    P = controller_problem(iface, values)
    design = design_of(iface, P)
    track = design_of(iface, P, "Q_track") if P["mode"] == GAIN_SWITCHING else None
    for value in [*P.values(), *vars(design).values(), *(vars(track).values() if track else ())]:
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    _DESIGNS[key] = (iface, P, design, track)
    if len(_DESIGNS) > _KEEP:
        _DESIGNS.popitem(last=False)
    return P, design, track


def build_controller(iface, params):
    """Check, design and return ``(law, design)`` for a controller interface (the check and
    design of values seen lately in this process are not made again: :data:`_DESIGNS`).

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
    P, design, track = _designed(iface, _values(iface, params))
    mode, args = P["mode"], (P["A"], P["B"], P["Cp"], design)
    limits = {key: P[key] for key in LIMIT_KEYS}
    if mode == GAIN_SWITCHING:
        law = GainSwitchingLaw(*args, track, P["Ts"], P["xm0"], P["switch_time"], P["ramp_time"],
                               **limits)
    elif mode == INTEGRAL_RESET:
        law = IntegralResetLaw(*args, P["Ts"], P["xm0"], P["reset_band"], **limits)
    else:
        law = SampledLaw(*args, P["Ts"], mode, P["xm0"], **limits)
    return law, design


def plant_problem(iface, params):
    """Check the plant's parameters (:mod:`.rules`); return its problem (key -> value)."""
    values = _values(iface, params)
    P = iface.assemble(values)
    check(iface, values, P)
    return P


def build_plant(iface, params):
    """Return a :class:`PlantStepper` for a plant interface (values by reference or by name)."""
    P = plant_problem(iface, params)
    return PlantStepper(P["A"], P["B"], P["x0"], u_max=P["u_max"], travel=P["travel"],
                        P=P["P"], res=P["res"], delay=int(P["delay"]),
                        force_model=int(P["force_model"]), gap=P["gap"], F_bias=P["F_bias"],
                        G=P["G"])
