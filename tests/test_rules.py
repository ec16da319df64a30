"""One definition of what the FMUs accept: the parameter rules (interface/rules.py) give the same
verdict and the same message in both flavours, at every edge of every rule.

Each parameter of the paper's pair and of a spec pair (structured names, off-diagonal
weights) is set alone to the edge values of its rule (each end of its range, the next double
beyond it, 0, +-inf, nan, +-1e300) in the Python and the native FMU; fmi2ExitInitializationMode
must then succeed in both or fail in both, with the same message. The oracle of the verdict is
the rule itself (an independent evaluation of its range on the value; a limit's documented
rule, 0 and INF no limit, negative and NaN refused, written out in :func:`limit_verdict`), and
for a value the rule takes, that the design runs in both.
"""

import math

import numpy as np
import pytest

from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError, model_description
from multiscale_fmu.interface.rules import INFINITE_OK, WEIGHT_MAX, rules_of
from multiscale_fmu.interface.spec import SPEC_DIR

# scipy's expm overflows on the edge values of the model's entries, as it should
pytestmark = [pytest.mark.fmu, pytest.mark.filterwarnings("ignore::RuntimeWarning")]
SPECIAL = (0.0, math.inf, -math.inf, math.nan, 1e300, -1e300)
#: A parameter's design-problem key, read from its name (scalar and structured names).
SCALAR_KEYS = {"a11": "A", "a12": "A", "a21": "A", "a22": "A", "b1": "B", "b2": "B",
               "q_pos": "Q", "q_vel": "Q", "q_int": "Q", "q_int_track": "Q_track", "r_u": "R",
               "xm0_pos": "xm0", "xm0_vel": "xm0", "x0_pos": "x0", "x0_vel": "x0",
               "res_pos": "res", "res_vel": "res"}


def key_of(name):
    return SCALAR_KEYS.get(name, name.split("[")[0])


#: The stopped start positions (the paper's plant and MaglevX: the stop on x1, at +-2.5 mm by
#: default) of the rule across parameters, |P x0| <= travel (rules.py's "within").
STOPPED, TRAVEL = {"x0_pos", "x0[1]"}, 2.5e-3


def edge_values(rule, diagonal=True):
    """The values where a rule's verdict changes, and the special ones."""
    if rule is None:
        return SPECIAL
    if rule.kind == "within":
        return SPECIAL + (TRAVEL, math.nextafter(TRAVEL, math.inf), -TRAVEL,
                          math.nextafter(-TRAVEL, -math.inf))
    if rule.kind == "choice":
        lo, hi = min(rule.choices), max(rule.choices)
        return (lo - 1, lo, hi, hi + 1)
    low, high = (rule.low, rule.high) if diagonal else (-rule.high, rule.high)
    out = list(SPECIAL)
    for end, outward in ((low, -math.inf), (high, math.inf)):
        if math.isfinite(end):
            out += [end, math.nextafter(end, outward), math.nextafter(end, -outward)]
    return tuple(dict.fromkeys(out))


def limit_verdict(value):
    """The documented rule of a limit (u_max, du_max, travel), written out here, not read from
    the table: 0 and +INF both mean no limit, any number > 0 is a limit; a negative number,
    -INF and NaN are refused."""
    if math.isnan(value) or value == -math.inf:
        return False
    return value == 0.0 or value == math.inf or value > 0.0


def rule_verdict(rule, name, value, diagonal=True):
    """What the rule alone says of one value: True (passes), False (refused)."""
    if rule is not None and rule.kind == "choice":
        return value in rule.choices
    if rule is not None and rule.key in ("u_max", "du_max", "travel"):
        assert rule.infinite, rule                 # the table marks every limit as one
        return limit_verdict(value)
    if isinstance(value, float) and not math.isfinite(value):
        if not (value == math.inf and rule is not None and rule.infinite):
            return False
    if rule is None:
        return True
    if rule.kind == "within":                  # the other parameters at their start values
        return name not in STOPPED or abs(value) <= TRAVEL
    if rule.kind == "weight" and not diagonal:
        return abs(value) <= rule.high
    return rule.accepts(value)


def outcome(path, name, value, params):
    f = Fmu(path, "inst", dict(params, **{name: value}))
    try:
        f.initialize(0.0)
        return "ok"
    except FmuError as exc:
        return exc.reason
    finally:
        f.close()


def cases(path):
    md = model_description(path)
    kind = "controller" if any(v.name == "mode" for v in md.modelVariables) else "plant"
    rules = {r.key: r for r in rules_of(kind)}
    for v in md.modelVariables:
        if v.causality != "parameter":
            continue
        key = key_of(v.name)
        rule = rules.get(key)
        if rule is None and key in INFINITE_OK:
            raise AssertionError(f"{v.name}: a limit without a rule")
        diagonal = True
        if rule is not None and rule.kind == "weight" and "[" in v.name:
            a, b = v.name.split("[")[1].rstrip("]").split(",")
            diagonal = a == b
        for value in edge_values(rule, diagonal):
            if v.type == "Integer" and not float(value).is_integer():
                continue
            yield v.name, (int(value) if v.type == "Integer" else float(value)), rule, diagonal


@pytest.fixture(scope="module")
def spec_pair(tmp_path_factory):
    from multiscale_fmu.build import build

    out = tmp_path_factory.mktemp("maglevx")
    build(out, spec=SPEC_DIR / "maglev_x.json")
    return out


@pytest.mark.parametrize("pair,kind", [("paper", "Controller"), ("paper", "Plant"),
                                       ("MaglevX", "Controller"), ("MaglevX", "Plant")])
def test_both_flavours_give_the_same_verdict_and_message_at_every_edge(fmu_dir, spec_pair, pair,
                                                                         kind):
    folder, stem = (fmu_dir, {"Controller": "MultiscaleController", "Plant": "MaglevPlant"}[kind]) \
        if pair == "paper" else (spec_pair, f"MaglevX{kind}")
    python, native = folder / f"{stem}.fmu", folder / f"{stem}Native.fmu"
    params = {"mode": 2} if kind == "Controller" else {}      # mode 2: Q_track's design runs too
    checked, refused, designs, differ = 0, 0, 0, []
    for name, value, rule, diagonal in cases(python):
        base = params if name != "mode" else {}
        py, nat = outcome(python, name, value, base), outcome(native, name, value, base)
        checked += 1
        if not rule_verdict(rule, name, value, diagonal):
            # refused by the rule: the same message, word for word, naming the variable
            refused += 1
            assert py.startswith(f"inst: invalid parameter: {name}: "), (name, value, py)
            if nat != py:
                differ.append(f"{name} = {value!r}: python {py!r}, native {nat!r}")
        elif (py == "ok") != (nat == "ok"):
            differ.append(f"{name} = {value!r}: python {py!r}, native {nat!r}")
        elif py != "ok":
            # the rule takes it and the design refuses it, in both: the mathematics (two
            # implementations of the Riccati solution) may word its reason differently, but
            # both name the model's and the weights' variables, or the same parameter
            designs += 1
            context = py.split(": ")[:3]
            if nat.split(": ")[:3] != context:
                differ.append(f"{name} = {value!r}: python {py!r}, native {nat!r}")
    assert not differ, "\n".join(differ[:20])
    assert checked > 50 and refused > 20


def test_the_rules_are_what_the_variables_declare():
    """Every limit variable (0 or INF: no limit) has a rule that allows both; every rule's key
    is a key of its kind's design problem; a limit starts finite: 0 (off) or its value."""
    from multiscale_fmu.interface import CONTROLLER, PLANT

    for iface in (CONTROLLER, PLANT):
        for rule in rules_of(iface.kind):
            assert rule.key in iface.base, (iface.kind, rule.key)
        assert {r.key for r in rules_of(iface.kind) if r.infinite} <= set(iface.base)
        assert {r.key for r in rules_of(iface.kind) if r.infinite} == \
            {"u_max", "du_max", "travel"} & set(iface.base)
        for rule in rules_of(iface.kind):
            if rule.infinite:
                assert rule.accepts(0.0) and rule.accepts(math.inf) and rule.accepts(1e-3)
                assert not rule.accepts(-1e-3) and not rule.accepts(math.nan)
                assert rule.domain() == "[0, INF]", rule.domain()
        for v in iface.variables:
            if v.causality == "parameter" and v.targets[0][0] in INFINITE_OK:
                assert v.start == 0.0 or 0 < v.start < math.inf, (v.name, v.start)
    assert WEIGHT_MAX == 1e30 and np.isfinite(WEIGHT_MAX ** 2 * 1e-300)
