"""A finished run's status: what happened, in words a user can act on.

:func:`run_status` looks at the record of a run that ended (not at the FMUs' internals) and
gives its findings, worst first; none means ``ok``:

* ``unstable``: the tracked output is not finite, or it is farther than half the step from
  its setpoint over the last 10 % of the run while not resting on a stop (diverging, or
  oscillating without end; a run without a step: not finite only);
* ``at stop``: the run ends with the stage resting on a travel stop (``plant.at_stop``);
* ``saturated``: the command sits at its limit (the plant's or the controller's ``u_max``,
  and with ``force_model`` 1 the plant's ``F_bias``) over the whole last 10 % of the run;
* ``not settled``: a setpoint segment never settled in its window (settling time ``inf``)
  or a load was not recovered from;
* ``hit stop``: the stage met a stop during the run but left it again.

A run that failed is ``failed: <reason>`` (the caller's: it has no record to look at).
"""

import math

import numpy as np

__all__ = ["run_status", "FINDINGS", "status_text"]

#: The findings, worst first.
FINDINGS = ("unstable", "at stop", "saturated", "not settled", "hit stop")


def _limit(parameters, command):
    """The tightest force limit of the command ``command`` (``u`` or ``u[k]``) in the run."""
    index = command[command.index("["):] if "[" in command else ""
    limits = []
    for inst in ("controller", "plant"):
        value = parameters.get(inst, {}).get(f"u_max{index}")
        if value is not None and value > 0 and math.isfinite(value):
            limits.append(value)
    plant = parameters.get("plant", {})
    if plant.get("force_model") == 1:
        bias = plant.get(f"F_bias{index}")
        if bias is not None and bias > 0:
            limits.append(bias)
    return min(limits) if limits else None


def run_status(sc, result, metrics, segments=()):
    """The findings of a finished run, worst first (a list of :data:`FINDINGS`; [] is ok).

    ``sc``: its :class:`~.scenario.Scenario`; ``result``: its
    :class:`~.master.Result` (with the loop columns); ``metrics``: its window
    metrics; ``segments``: its ``[(label, metrics)]`` per setpoint change and load.
    """
    table = result.table
    found = []
    y, r = table["loop.y"], table["loop.r"]
    tail = max(1, len(y) // 10)
    at_stop = "plant.at_stop" in table.dtype.names
    resting = at_stop and len(table) and bool(table["plant.at_stop"][-1])
    error = np.abs(y[-tail:] - r[-tail:])
    # a run without a step (regulation against noise or loads) has no scale: finite is all
    far = sc.amplitude != 0 and np.max(error) > 0.5 * abs(sc.amplitude)
    if not np.all(np.isfinite(y)) or (not resting and far):
        found.append("unstable")
    if resting:
        found.append("at stop")
    limit = _limit(getattr(result, "parameters", {}) or {}, getattr(result, "names", {}).get("u", "u"))
    if limit is not None:
        u = np.abs(table["loop.u"][-tail:])
        if np.all(u >= limit * (1 - 1e-9)):
            found.append("saturated")
    times = [m.get("settling_time_s") for _, m in segments if "settling_time_s" in m]
    times += [m.get("recovery_time_s") for _, m in segments if "recovery_time_s" in m]
    if not segments:
        times.append(metrics.get("settling_time_s"))
    if any(t is not None and not (isinstance(t, float) and math.isfinite(t)) for t in times):
        found.append("not settled")
    if at_stop and not resting and np.any(table["plant.at_stop"][1:]):
        found.append("hit stop")
    return [f for f in FINDINGS if f in found]


def status_text(findings):
    """``ok``, or the findings joined: ``at stop, not settled``."""
    return ", ".join(findings) if findings else "ok"
