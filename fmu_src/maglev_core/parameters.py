"""The maglev x-axis (paper eq. 22) as named scalar parameters.

The FMUs expose the 2x2 model entry by entry (``a11`` ... ``b2``) and the
diagonal LQ weights; this module turns such a dictionary into the core's
objects and checks every scalar by its own name, so an error message names
the parameter a user typed.
"""

import math

import numpy as np

from .design import dlqr_pi, lqr_pi
from .errors import DesignError
from .law import GAIN_SWITCHING, INTEGRAL_RESET, MODES, GainSwitchingLaw, IntegralResetLaw, SampledLaw
from .plant import PlantStepper

__all__ = ["MAGLEV", "CONTROLLER_DEFAULTS", "PLANT_DEFAULTS", "model_matrices",
           "build_controller", "build_plant"]

#: Identified x-axis model, eq. 22: x = [position (m), second state (m/s)], u in N.
MAGLEV = {"a11": -5.69, "a12": 1.0, "a21": 5477.53, "a22": 0.0, "b1": 0.0, "b2": 3.19}

#: Integral action on the position only (C' = [1 0]).
C_INT = np.array([[1.0, 0.0]])

#: Modes 2 and 3 (Sec. III): the tracking design's integral weight, the time at the
#: tracking gains after a setpoint change and the ramp to the main gains (mode 2),
#: and the band around the new setpoint that re-enables the integral (mode 3).
SWITCHING_DEFAULTS = dict(q_int_track=1e8, switch_time=0.03, ramp_time=0.02, reset_band=0.02)

#: ``design``: 0 the paper's continuous LQ design (default), 1 the discrete LQ
#: design of the system sampled at Ts (:func:`design.dlqr_pi`), only when asked.
CONTINUOUS, DISCRETE = 0, 1

CONTROLLER_DEFAULTS = dict(MAGLEV, mode=1, q_pos=2e6, q_vel=1e3, q_int=1e12, r_u=1.0,
                           Ts=2e-4, xm0_pos=0.0, xm0_vel=0.0, design=CONTINUOUS,
                           **SWITCHING_DEFAULTS)
PLANT_DEFAULTS = dict(MAGLEV, x0_pos=0.0, x0_vel=0.0)


def _finite(params, names):
    for name in names:
        value = params[name]
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise DesignError(f"{name}: must be a finite number, got {value!r}")


def model_matrices(params):
    """``(A, B)`` from the entries ``a11, a12, a21, a22, b1, b2``."""
    _finite(params, ("a11", "a12", "a21", "a22", "b1", "b2"))
    A = np.array([[params["a11"], params["a12"]], [params["a21"], params["a22"]]], dtype=float)
    B = np.array([[params["b1"]], [params["b2"]]], dtype=float)
    return A, B


def build_controller(params):
    """Design and return ``(SampledLaw, PIDesign)`` from the controller parameters.

    ``params`` holds the keys of :data:`CONTROLLER_DEFAULTS`.

    Raises
    ------
    DesignError
        Naming the parameter: r_u <= 0, a negative weight or time, Ts <= 0,
        reset_band outside (0, 1), a non-finite entry, an unknown mode, or a
        model (a11..b2) that cannot be stabilized with integral action.
    """
    # Check the scalars, each by its name
    unknown = set(params) - set(CONTROLLER_DEFAULTS)
    if unknown:
        raise DesignError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
    params = dict(CONTROLLER_DEFAULTS, **params)
    if params["mode"] not in MODES:
        raise DesignError(f"mode: must be one of {sorted(MODES)}, got {params['mode']!r}")
    if params["design"] not in (CONTINUOUS, DISCRETE):
        raise DesignError(f"design: must be 0 (continuous LQ) or 1 (discrete LQ at Ts), "
                          f"got {params['design']!r}")
    _finite(params, ("q_pos", "q_vel", "q_int", "r_u", "Ts", "xm0_pos", "xm0_vel")
            + tuple(SWITCHING_DEFAULTS))
    for name in ("q_pos", "q_vel", "q_int", "q_int_track"):
        if params[name] < 0:
            raise DesignError(f"{name}: an LQ state weight must be >= 0, got {params[name]!r}")
    for name in ("switch_time", "ramp_time"):
        if params[name] < 0:
            raise DesignError(f"{name}: must be >= 0 s, got {params[name]!r}")
    if not 0.0 < params["reset_band"] < 1.0:
        raise DesignError(f"reset_band: must lie in (0, 1), got {params['reset_band']!r}")
    if params["r_u"] <= 0:
        raise DesignError(f"r_u: the LQ input weight must be > 0, got {params['r_u']!r}")
    if params["Ts"] <= 0:
        raise DesignError(f"Ts: the sample period must be > 0, got {params['Ts']!r}")
    A, B = model_matrices(params)

    # Design, naming the model parameters if it fails
    mode, Ts, xm0 = params["mode"], params["Ts"], [params["xm0_pos"], params["xm0_vel"]]
    weights = "q_int_track" if mode == GAIN_SWITCHING else "q_int"
    if params["design"] == DISCRETE:
        lq = lambda q_int: dlqr_pi(A, B, C_INT, [params["q_pos"], params["q_vel"], q_int],  # noqa: E731
                                   [[params["r_u"]]], Ts)
    else:
        lq = lambda q_int: lqr_pi(A, B, C_INT, [params["q_pos"], params["q_vel"], q_int],  # noqa: E731
                                  [[params["r_u"]]])
    try:
        design = lq(params["q_int"])
        if mode == GAIN_SWITCHING:
            track = lq(params["q_int_track"])
            law = GainSwitchingLaw(A, B, C_INT, design, track, Ts, xm0,
                                   params["switch_time"], params["ramp_time"])
        elif mode == INTEGRAL_RESET:
            law = IntegralResetLaw(A, B, C_INT, design, Ts, xm0, params["reset_band"])
        else:
            law = SampledLaw(A, B, C_INT, design, Ts, mode, xm0)
    except DesignError as exc:
        raise DesignError(f"model (a11, a12, a21, a22, b1, b2) and weights (q_pos, q_vel, "
                          f"{weights}, r_u): {exc}") from None
    return law, design


def build_plant(params):
    """Return a :class:`PlantStepper` from the plant parameters (:data:`PLANT_DEFAULTS`)."""
    unknown = set(params) - set(PLANT_DEFAULTS)
    if unknown:
        raise DesignError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
    params = dict(PLANT_DEFAULTS, **params)
    _finite(params, ("x0_pos", "x0_vel"))
    A, B = model_matrices(params)
    return PlantStepper(A, B, [params["x0_pos"], params["x0_vel"]])
