"""Advice from physics before a run: a limit the plant has and the controller is not told."""

import math

from ..runtime.fmu import model_description

__all__ = ["limit_notes"]


def limit_notes(paths, params):
    """Where the plant limits a force below what the controller is told (its ``u_max``, or
    the electromagnet pair's ``F_bias`` with ``force_model`` 1): the integral then winds up
    against a limit the controller does not know, and the multiscale governor plans with the
    wrong one. One line per input, from the modelDescriptions' start values and ``params``."""
    def values(inst):
        md = model_description(paths[inst])
        out = {v.name: v.start for v in md.modelVariables}
        out.update({k: str(v) for k, v in params[inst].items()})
        return out

    def number(text):
        try:
            return float(str(text).replace("INF", "inf"))     # an older FMU's INF start
        except (TypeError, ValueError):
            return None

    def limit_of(text):
        """A u_max as a limit: its value, or INF for none (0 or INF, the FMUs' rule: a
        limit's 0 is off); None if it is not a number."""
        value = number(text)
        return None if value is None else (value if 0 < value < math.inf else math.inf)

    c, p = values("controller"), values("plant")
    nonlinear = number(p.get("force_model")) == 1
    notes = []
    for name in sorted(k for k in p if k == "u_max" or k.startswith("u_max[")):
        limit = limit_of(p[name])
        index = name[len("u_max"):]
        bias = number(p.get(f"F_bias{index}")) if nonlinear else None
        if bias is not None and (limit is None or bias < limit):
            limit, why = bias, f"plant.F_bias{index} (force_model 1: the pair's range)"
        else:
            why = f"plant.{name}"
        told = limit_of(c.get(name))
        if limit is not None and math.isfinite(limit) and told is not None and told > limit * (1 + 1e-12):
            said = f"{told:g}" if math.isfinite(told) else f"{number(c.get(name)):g} (no limit)"
            notes.append(f"{why} limits the force to +-{limit:g} but controller.{name} is {said}: "
                         f"the controller does not know the limit (set --param controller.{name}={limit:g})")
    return notes
