"""The parameter rules: every check a parameter value passes before the design, in one table.

A :class:`Rule` names a key of the design problem (a scalar, or a vector or matrix whose entries
the FMU's variables set), what its values may be and the text of its refusal. The two tables,
:data:`CONTROLLER_RULES` and :data:`PLANT_RULES`, are the one definition of what the FMUs accept:

* the Python flavour checks them with :func:`check` (:mod:`.parameters`);
* the native flavour walks the same table, generated into its ``model.h``
  (:func:`multiscale_fmu.build.native.model_header`) by ``native/rules.c``;
* the variable tables' docs (``<Model>.variables.md``) and the fuzz test's domains read them.

Both flavours check in the same order, with the same messages
``<variable>: <text>, got <value>``:

1. the choices of the Integer parameters (``mode``, ``design`` ...), in table order;
2. every Real parameter finite, by value reference ("must be a finite number"; a key whose
   rule allows +INF, a limit: "must be a number >= 0 (0 or INF: no limit)");
3. the ranges of the Real keys, in table order, entry by entry (by the variable that sets it);
4. the LQ weights: each diagonal entry in its range, each off-diagonal one within the bound,
   each matrix exactly symmetric;
5. the rules across parameters (``kind`` ``"within"``): the plant's initial state within its
   travel stops, ``|P[i,:] x0| <= travel[i]`` for every stop (a start exactly on a stop is
   allowed: the stage starts at the stop, ``at_stop`` true; a travel of 0 or INF is no stop).

The limits (``u_max``, ``du_max``, ``travel``: rules with ``infinite``) take 0 or +INF for "no
limit": 0 is what every start value and every archive says (a finite number every importer
reads; docs/design.md, "No limit"), INF is accepted as the same (``--param u_max=inf``, older
archives). Any value > 0 is a limit; a negative one, -INF and NaN are refused.

The design's own checks (stabilizable, detectable, a stable closed loop with a margin) follow;
they are the mathematics (:mod:`multiscale_fmu.control.design` and ``native/design.c``).
"""

import math
from dataclasses import dataclass

from ..control.errors import DesignError
from ..control.plant import as_limit, no_limit  # noqa: F401 (the one definition, re-exported)

__all__ = ["Rule", "RuleError", "CONTROLLER_RULES", "PLANT_RULES", "rules_of", "domain_of", "num", "check",
           "TS_MIN", "TS_MAX", "MAX_TIME", "MAX_DELAY", "WEIGHT_MAX", "INFINITE_OK", "NO_LIMIT",
           "no_limit", "as_limit"]

#: Valid range of the sample period (s): below it a step of 1 s would need more than
#: 1e9 samples; above it nothing is sampled in any realistic run.
TS_MIN, TS_MAX = 1e-9, 1e3
#: Upper bound of switch_time and ramp_time (s), so sample counts stay below 2^53.
MAX_TIME = 1e6
#: Most communication steps of measurement delay a plant keeps.
MAX_DELAY = 1000
#: Largest magnitude of an LQ weight: physical weights of this field stay far below (the
#: paper's span 2e6 .. 1e14; a nanometre in metres squared is 1e18), and beyond it the
#: Riccati equation's products leave the range of doubles (q_int = 1e300 gave K_I = 1e150).
WEIGHT_MAX = 1e30


def num(x):
    """A number in messages: C's ``%.17g``, so both flavours print the same text."""
    return f"{x:.17g}" if isinstance(x, float) else str(x)


@dataclass(frozen=True)
class Rule:
    """What the values of one key may be.

    ``kind``: ``"choice"`` (an Integer: one of ``choices``), ``"range"`` (each entry in
    ``[low, high]``, an end excluded where ``open_low`` / ``open_high``; with ``infinite``
    +INF is allowed too: a limit, whose 0 and INF mean no limit, see :func:`no_limit`), ``"weight"`` (an LQ weight matrix: diagonal entries in
    the range, off-diagonal ones within ``+-high``, exactly symmetric) or ``"within"`` (the
    plant's ``x0`` within its stops: ``|P[i,:] x0| <= travel[i]``). ``text``: the refusal,
    ``"<variable>: <text>, got <value>"`` (``"within"``: ``"<variables>: <text> (|<stopped
    output>| <= <travel variable> = <travel>), got <its value>"``).
    """

    key: str
    kind: str
    text: str
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False
    open_high: bool = False
    infinite: bool = False
    choices: tuple = ()

    def accepts(self, value):
        """Whether one entry's value passes (a diagonal entry, for a weight)."""
        if self.kind == "choice":
            return value in self.choices
        if self.infinite and value == math.inf:
            return True
        above = value > self.low if self.open_low else value >= self.low
        below = value < self.high if self.open_high else value <= self.high
        return bool(above and below)

    def refusal(self, name, value):
        return f"{name}: {self.text}, got {num(value)}"

    def domain(self, diagonal=True):
        """The values it takes, in interval notation (``[1e-09, 1000]``, ``(0, INF]``, ``0..1000``);
        an off-diagonal weight entry: ``[-high, high]``."""
        if self.kind == "within":
            return "finite, within the stops: |P[i,:] x0| <= travel[i] (travel[i] > 0)"
        if self.kind == "choice":
            values = sorted(self.choices)
            if values == list(range(values[0], values[-1] + 1)) and len(values) > 4:
                return f"{values[0]}..{values[-1]}"
            return ", ".join(map(str, values))
        if self.kind == "weight" and not diagonal:
            return f"[{-self.high:g}, {self.high:g}], symmetric"
        low = "(" if self.open_low or self.low == -math.inf else "["
        high = "INF]" if self.infinite else (f"{self.high:g})" if self.open_high else f"{self.high:g}]")
        if not self.infinite and self.high == math.inf:
            high = "inf)"
        text = f"{low}{self.low:g}, {high}".replace("-inf", "-inf")
        return text + (", symmetric" if self.kind == "weight" else "")


def domain_of(kind, var):
    """The valid values of a parameter variable (a row of an Interface), from its rule; a Real
    parameter without one: any finite number."""
    if var.causality != "parameter":
        return ""
    target = var.targets[0]
    for rule in rules_of(kind):
        if rule.key == target[0]:
            return rule.domain(diagonal=len(target) < 3 or target[1] == target[2])
    return "finite" if var.type == "Real" else ""


def _choice(key, choices, text):
    return Rule(key, "choice", text, choices=tuple(choices))


CONTROLLER_RULES = (
    _choice("mode", (0, 1, 2, 3), "must be one of [0, 1, 2, 3]"),
    _choice("design", (0, 1), "must be 0 (continuous LQ) or 1 (discrete LQ at Ts)"),
    _choice("anti_windup", (0, 1), "must be 0 (off) or 1 (conditional integration)"),
    Rule("Ts", "range", f"the sample period must be > 0 and lie in [{TS_MIN:g}, {TS_MAX:g}] s",
         low=TS_MIN, high=TS_MAX),
    Rule("switch_time", "range", f"must lie in [0, {MAX_TIME:g}] s", low=0.0, high=MAX_TIME),
    Rule("ramp_time", "range", f"must lie in [0, {MAX_TIME:g}] s", low=0.0, high=MAX_TIME),
    Rule("reset_band", "range", "must lie in (0, 1)", low=0.0, high=1.0, open_low=True,
         open_high=True),
    Rule("u_max", "range", "the command limit must be >= 0 (0 or INF: no limit)", low=0.0,
         infinite=True),
    Rule("du_max", "range", "the command's slew-rate limit must be >= 0 (0 or INF: no limit)",
         low=0.0, infinite=True),
    Rule("travel", "range", "the reference model's travel must be >= 0 (0 or INF: none)",
         low=0.0, infinite=True),
    Rule("Q", "weight", f"an LQ state weight must be >= 0 (and at most {WEIGHT_MAX:g})", low=0.0,
         high=WEIGHT_MAX),
    Rule("R", "weight", f"the LQ input weight must be > 0 (and at most {WEIGHT_MAX:g})", low=0.0,
         high=WEIGHT_MAX, open_low=True),
    Rule("Q_track", "weight", f"an LQ state weight must be >= 0 (and at most {WEIGHT_MAX:g})",
         low=0.0, high=WEIGHT_MAX),
)

PLANT_RULES = (
    _choice("delay", range(MAX_DELAY + 1), f"must be a whole number of steps in 0..{MAX_DELAY}"),
    _choice("force_model", (0, 1), "must be 0 (linear) or 1 (electromagnetic)"),
    Rule("u_max", "range", "the actuator limit must be >= 0 (0 or INF: no limit)", low=0.0,
         infinite=True),
    Rule("travel", "range", "the travel must be >= 0 (0 or INF: no stops)", low=0.0,
         infinite=True),
    Rule("res", "range", "the sensor resolution must be >= 0 (0: off)", low=0.0),
    Rule("gap", "range", "the air gap must be > 0", low=0.0, open_low=True),
    Rule("F_bias", "range", "the bias force must be > 0", low=0.0, open_low=True),
    Rule("x0", "within", "the initial state must lie within the travel stops"),
)

#: Keys whose Real parameters are limits: 0 or +INF is no limit (and +INF is allowed, unlike
#: for every other Real parameter, which must be finite).
INFINITE_OK = frozenset(r.key for r in CONTROLLER_RULES + PLANT_RULES if r.infinite)

#: The start value of a limit that is off: finite, so every importer reads it (xs:double's
#: "INF" is refused or mangled by some; see docs/design.md, "No limit").
NO_LIMIT = 0.0



def rules_of(kind):
    """The rules of a ``"controller"`` or a ``"plant"``."""
    return CONTROLLER_RULES if kind == "controller" else PLANT_RULES


class RuleError(DesignError):
    """A parameter value a rule refuses; the message names the variable."""


def _finite(iface, values, infinite):
    for vr, var in enumerate(iface.variables):
        if var.causality == "parameter" and var.type == "Real":
            value = values[vr]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise RuleError(f"{var.name}: must be a finite number, got {num(value)}")
            if var.targets[0][0] in infinite:
                if math.isnan(value) or value == -math.inf:
                    raise RuleError(f"{var.name}: must be a number >= 0 (0 or INF: no limit), "
                                    f"got {num(value)}")
            elif not math.isfinite(value):
                raise RuleError(f"{var.name}: must be a finite number, got {num(value)}")


def _weight(iface, rule, M):
    n = M.shape[0]
    for a in range(n):
        name = iface.element_name(rule.key, a, a)
        if name is not None and not rule.accepts(float(M[a, a])):
            raise RuleError(rule.refusal(name, float(M[a, a])))
    for a in range(n):
        for b in range(n):
            name = iface.element_name(rule.key, a, b)
            if a != b and name is not None and not abs(M[a, b]) <= rule.high:
                raise RuleError(f"{name}: an LQ weight must lie in [-{rule.high:g}, "
                                f"{rule.high:g}], got {num(float(M[a, b]))}")
    for a in range(n):
        for b in range(a + 1, n):
            if M[a, b] != M[b, a]:
                upper = iface.element_name(rule.key, a, b) or f"{rule.key}[{a + 1},{b + 1}]"
                lower = iface.element_name(rule.key, b, a) or f"{rule.key}[{b + 1},{a + 1}]"
                raise RuleError(f"{upper}: {rule.key} must be symmetric, but {upper} = "
                                f"{num(float(M[a, b]))} and {lower} = {num(float(M[b, a]))}")


def check(iface, values, problem):
    """Check the parameter values (by value reference) of ``iface`` against its rules, in the
    order of the module docstring; ``problem`` is ``iface.assemble(values)``.

    Raises
    ------
    RuleError
        ``<variable>: <what is allowed>, got <value>`` for the first value refused.
    """
    rules = rules_of(iface.kind)
    for rule in rules:                                     # 1. the Integers' choices
        if rule.kind == "choice" and rule.key in problem:
            value = problem[rule.key]
            if iface.slot((rule.key,)) is not None and not rule.accepts(value):
                raise RuleError(rule.refusal(rule.key, value))
    _finite(iface, values, {r.key for r in rules if r.infinite})      # 2. finite
    for rule in rules:                                     # 3. the Reals' ranges
        if rule.kind != "range" or rule.key not in problem:
            continue
        value = problem[rule.key]
        if not hasattr(value, "shape"):
            if iface.slot((rule.key,)) is not None and not rule.accepts(float(value)):
                raise RuleError(rule.refusal(rule.key, float(value)))
            continue
        for i, entry in enumerate(value):
            name = iface.element_name(rule.key, i)
            if name is not None and not rule.accepts(float(entry)):
                raise RuleError(rule.refusal(name, float(entry)))
    for rule in rules:                                     # 4. the LQ weights
        if rule.kind == "weight" and rule.key in problem:
            _weight(iface, rule, problem[rule.key])
    for rule in rules:                                     # 5. across parameters
        if rule.kind == "within" and rule.key in problem:
            _within(iface, rule, problem)


def _within(iface, rule, problem):
    """The plant's initial state within its stops (native/rules.c's within(), the same sums:
    left to right over the nonzero entries of the row)."""
    x0, P, travel = problem["x0"], problem["P"], problem["travel"]
    for i, t in enumerate(travel):
        row = [float(c) for c in P[i]]
        pos = 0.0
        for c, v in zip(row, x0):
            if c != 0.0:
                pos += c * float(v)
        if t == 0.0 or abs(pos) <= t:                # a travel of 0 (or INF): no stop
            continue
        support = [j for j, c in enumerate(row) if c != 0.0]
        names = [iface.element_name("x0", j) or f"x0[{j + 1}]" for j in support]
        unit = len(support) == 1 and abs(row[support[0]]) == 1.0
        output = names[0] if unit else f"P[{i + 1},:] x0"
        limit = iface.element_name("travel", i) or f"travel[{i + 1}]"
        raise RuleError(f"{', '.join(names)}: {rule.text} (|{output}| <= {limit} = {num(float(t))}), "
                        f"got {num(pos)}")
