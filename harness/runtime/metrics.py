"""Step-response and disturbance metrics on plain arrays."""

import numpy as np

__all__ = ["step_metrics", "load_metrics"]


def _first_crossing(t, y, level):
    """First time ``y`` reaches ``level`` (y rising), linearly interpolated; NaN if never."""
    reached = y >= level
    if not reached.any():
        return float("nan")
    i = int(reached.argmax())
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - y[i - 1]) * (t[i] - t[i - 1]) / (y[i] - y[i - 1]))


def step_metrics(t, y, u, y0, target, t_step=0.0, band=0.02, tail=0.1):
    """Metrics of a step from ``y0`` to ``target`` applied at ``t_step``.

    Parameters
    ----------
    t, y, u : 1-D arrays
        Time, output and command over the window to evaluate (from ``t_step``
        to the end of the window, say the instant of a later load step).
    band : float
        Settling band as a fraction of the step amplitude.
    tail : float
        Fraction of the window at its end over which the steady-state error is averaged.

    Returns
    -------
    dict with ``overshoot_pct`` (peak beyond the target, % of the amplitude),
    ``rise_time_s`` (10 % to 90 %), ``settling_time_s`` (the last exit from the
    band, from ``t_step``; ``inf`` if it never settled in the window: longer than the
    window, never left out), ``steady_state_error_m`` (mean of target - y over
    the tail), ``u_peak`` (max |u|).
    """
    t, y, u = (np.asarray(a, dtype=float) for a in (t, y, u))
    amp = target - y0
    if amp == 0:
        raise ValueError("step amplitude is zero")
    keep = t >= t_step - 1e-12
    if keep.all():                                      # the whole window (no copies)
        t = t - t_step
    else:
        t, y, u = t[keep] - t_step, y[keep], u[keep]
    z = (y - y0) / amp                                  # normalized: 0 -> 1
    overshoot = max(0.0, float(z.max()) - 1.0) * 100.0
    rise = _first_crossing(t, z, 0.9) - _first_crossing(t, z, 0.1)
    outside = np.abs(z - 1.0) > band
    last = outside.size - 1 - int(outside[::-1].argmax())    # the last row outside the band
    if not outside[last]:
        settling = 0.0
    elif last == len(z) - 1:
        settling = float("inf")                          # not settled in the window
    else:
        settling = float(t[last + 1])
    n_tail = max(1, int(round(tail * len(t))))
    return {
        "overshoot_pct": overshoot,
        "rise_time_s": float(rise),
        "settling_time_s": settling,
        "steady_state_error_m": float((target - y[-n_tail:]).mean()),
        "u_peak": float(np.abs(u).max()),
    }


def load_metrics(t, y, target, t_load, band=0.05):
    """Response to a load step at ``t_load`` while holding ``target``.

    Returns ``peak_deviation_m`` (max |y - target|), ``iae_m_s`` (integral of
    |y - target|, rectangle rule), ``recovery_time_s`` (the last exit from
    ``target +- band * peak_deviation``, from ``t_load``; ``inf`` if not recovered
    in the window).
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    keep = t >= t_load - 1e-12
    t, e = t[keep] - t_load, np.abs(y[keep] - target)
    dt = np.diff(t).mean() if len(t) > 1 else 0.0
    band = band * e.max()
    outside = np.flatnonzero(e > band)
    if outside.size == 0:
        recovery = 0.0
    elif outside[-1] == len(e) - 1:
        recovery = float("inf")                          # not recovered in the window
    else:
        recovery = float(t[outside[-1] + 1])
    return {"peak_deviation_m": float(e.max()), "iae_m_s": float(e.sum() * dt),
            "recovery_time_s": recovery}
