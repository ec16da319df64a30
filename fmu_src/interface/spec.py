"""A plant spec (an LTI plant and its design weights, as data) and the FMU variable tables made from it.

A spec file is JSON with the keys

========================  =====================================================
``name``                  identifier: the FMUs are ``<name>Controller``, ``<name>Plant``
``A``, ``B``              the plant ``x' = A x + B (u + d)``, shapes (n, n), (n, r)
``Cp``                    (p, n): the outputs ``C' x`` that track the setpoint and
                          are integrated (p <= r)
``Q``                     (n+p, n+p), or a list: its diagonal; state order [x; xi]
``R``                     (r, r), or a list: its diagonal
``Ts``                    sample period of the controller in s
``x0``                    optional, the plant's initial state (default 0)
``Q_track``               optional, mode 2's tracking weights (default ``Q`` with
                          its integral rows and columns scaled by 1e-2, i.e. the
                          integral weights divided by 1e4: the paper's 1e12 -> 1e8)
``setpoint``              the default experiment's setpoint of each tracked output
                          (written into the SSP archive's experiment); optional
                          where the output's ``travel`` is finite: default
                          :data:`SETPOINT_FRACTION` of it (1 mm for the 2.5-mm
                          stage, the paper's step); required otherwise
``u_max``                 optional, the actuators' limit of each input (+-u_max;
                          null or 0: no limit, the default), for controller and plant
``travel``                optional, the travel of each tracked output: hard stops
                          at +-travel (default 2.5e-3 for an output in m, the
                          paper's 5 x 5 mm stage, else none; null or 0: none)
``stops``                 optional, more travel stops of the plant beyond the
                          tracked outputs' (an untracked mass, a gap): a list of
                          ``{"state": j, "travel": t}`` (a stop on state j,
                          1-based: the unit row e_j) or ``{"row": [n numbers],
                          "travel": t}`` (on the output ``row . x``); ``t`` > 0,
                          or null or 0: none. They follow the tracked ones: the
                          plant's ``travel[p+k]`` and ``P[p+k,j]``
``gap``, ``F_bias``       optional, per input, the electromagnet pair of the plant's
                          ``force_model`` 1: nominal air gap (default 5e-3 m) and bias
                          force (default: the one whose negative stiffness
                          ``F_bias / gap`` fits the plant's A, see :func:`_bias_default`)
``G``                     optional (r, n): the gap change of each actuator ``G x``
                          (default the rows of ``Cp``; a zero row, a linear
                          actuator, for k > p)
``switch_time``,          optional, modes 2 and 3 (defaults 0.03 s, 0.02 s, 0.02)
``ramp_time``,
``reset_band``
``state_names``,          optional names and units used in the descriptions
``input_names``,          and units of the variables (units from
``output_names``,         :data:`NAMED_UNITS`, or defined in ``units`` as SI
``state_units``,          exponents, e.g. ``{"mm": ...}`` is not allowed: only
``input_units``,          exponents of the SI base units, no scale)
``output_units``,
``units``, ``description``
========================  =====================================================

An :class:`Interface` is one FMU's variable table (value-reference order) with
the *role* of each variable: which entry of which matrix of the design problem
it sets. Two naming styles exist:

* structured (every spec): FMI 2.0's structured names, ``A[j,l]``, ``r[i]``, ...;
* the paper's x-axis with the scalar names of the first version (``a11`` ...,
  ``q_pos``, ``y_pos``), which ``MultiscaleController.fmu`` and
  ``MaglevPlant.fmu`` keep.

Both flavours of the FMUs (Python and C) and the modelDescription are made
from the same table; nothing here knows FMI calls.
"""

import json
import math
import re
from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.errors import DesignError
from ..control.law import MODE_TABLE
from .rules import MAX_DELAY, NO_LIMIT, no_limit

__all__ = ["SpecError", "Spec", "load_spec", "builtin_spec", "Var", "Interface", "NAMED_UNITS",
           "SPEC_DIR", "CONTROLLER_KEYS", "PLANT_KEYS", "loop_connections", "SETPOINT_FRACTION"]

SPEC_DIR = Path(__file__).resolve().parent / "specs"

#: Exponents of the SI base units (FMI 2.0 BaseUnit attributes) of the unit names a spec may use.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
NAMED_UNITS = {
    "1": {}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/s": {"kg": 1, "m": 1, "s": -3}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1}, "A": {"A": 1}, "s": {"s": 1}, "kg": {"kg": 1},
}

#: Units of the first version's scalar interface (the paper's x-axis), by name.
LEGACY_UNITS = {
    "1": {}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m.s": {"m": 1, "s": 1}, "s": {"s": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "N/s": {"kg": 1, "m": 1, "s": -3}, "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "m/(N.s)": {"kg": -1, "s": 1}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N/(m.s)": {"kg": 1, "s": -3}, "m/(N.s2)": {"kg": -1}, "1/m2": {"m": -2},
    "s2/m2": {"m": -2, "s": 2}, "1/(m2.s2)": {"m": -2, "s": -2}, "1/N2": {"kg": -2, "m": -2, "s": 4},
}

#: Keys of the design problem a controller variable may set: matrices (2 indices),
#: vectors (1 index) and scalars (none).
CONTROLLER_KEYS = {"A": 2, "B": 2, "Cp": 2, "Q": 2, "R": 2, "Q_track": 2, "xm0": 1,
                   "Ts": 0, "mode": 0, "design": 0, "switch_time": 0, "ramp_time": 0,
                   "reset_band": 0, "r": 1, "y": 1, "u": 1, "xm": 1, "xi": 1,
                   "K_C": 2, "K_I": 2, "N_x": 2, "N_u": 2, "u_max": 1, "anti_windup": 0,
                   "travel": 1, "du_max": 1}
PLANT_KEYS = {"A": 2, "B": 2, "x0": 1, "u": 1, "d": 1, "n": 1, "y": 1, "x": 1,
              "u_max": 1, "travel": 1, "P": 2, "res": 1, "delay": 0, "at_stop": 0,
              "force_model": 0, "gap": 1, "F_bias": 1, "G": 2}
#: Default travel (hard stops at +-2.5 mm: the paper's 5 x 5 mm stage) of an output in m.
TRAVEL_M = 2.5e-3
#: Default setpoint of a spec's experiment (its SSP archive): this fraction of each tracked
#: output's travel (the paper's 1-mm step on its 2.5-mm stage), well inside the stops and
#: large enough to show the transient above the sensor noise.
SETPOINT_FRACTION = 0.4

#: Defaults of modes 2 and 3 (Sec. III of the paper).
SWITCHING_DEFAULTS = {"switch_time": 0.03, "ramp_time": 0.02, "reset_band": 0.02}
#: Mode 2's tracking design by default: the integral weights divided by this.
TRACK_INTEGRAL_DIVISOR = 1e4


class SpecError(DesignError):
    """A spec file or dictionary is not a valid plant spec; the message names the key."""


@dataclass(frozen=True)
class Spec:
    """An LTI plant with its design weights and names; see the module docstring."""

    name: str
    A: np.ndarray
    B: np.ndarray
    Cp: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    Ts: float
    x0: np.ndarray
    Q_track: np.ndarray
    switch_time: float
    ramp_time: float
    reset_band: float
    setpoint: np.ndarray
    state_names: tuple
    input_names: tuple
    output_names: tuple
    state_units: tuple
    input_units: tuple
    output_units: tuple
    units: dict
    description: str
    u_max: np.ndarray = None
    travel: np.ndarray = None
    gap: np.ndarray = None
    F_bias: np.ndarray = None
    G: np.ndarray = None
    #: the plant's stops beyond the tracked outputs': rows (m, n) and travels (m,)
    stop_rows: np.ndarray = None
    stop_travel: np.ndarray = None

    @property
    def n(self):
        return self.A.shape[0]

    @property
    def r(self):
        return self.B.shape[1]

    @property
    def p(self):
        return self.Cp.shape[0]


def _matrix(where, key, value, shape, diagonal_ok=False):
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{where}: {key}: not a matrix of numbers") from None
    if diagonal_ok and arr.ndim == 1 and shape[0] == shape[1] and arr.shape == (shape[0],):
        arr = np.diag(arr)
    if arr.ndim != 2 or (shape is not None and arr.shape != tuple(shape)):
        want = f"shape {tuple(shape)}" + (f" or a diagonal of {shape[0]}" if diagonal_ok else "")
        raise SpecError(f"{where}: {key}: expected {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SpecError(f"{where}: {key}: contains a non-finite number")
    return arr


def _names(where, raw, key, count, default):
    value = raw.get(key)
    if value is None:
        return tuple(default(i) for i in range(count))
    if not isinstance(value, list) or len(value) != count or not all(isinstance(v, str) for v in value):
        raise SpecError(f"{where}: {key}: expected a list of {count} strings")
    return tuple(value)


def load_spec(source):
    """Read and check a spec: a path to a JSON file, or a dictionary.

    Raises
    ------
    SpecError
        Naming the file and the key: unknown keys, wrong shapes, non-finite
        numbers, a bad name, p > r, unknown units.
    """
    # Read the file
    if isinstance(source, dict):
        raw, where = dict(source), f"spec {source.get('name', '?')}"
    else:
        where = f"spec {source}"
        try:
            raw = json.loads(Path(source).read_text())
        except OSError as exc:
            raise SpecError(f"{where}: cannot read it ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise SpecError(f"{where}: not valid JSON ({exc})") from None
        if not isinstance(raw, dict):
            raise SpecError(f"{where}: expected a JSON object")
    known = {"name", "description", "A", "B", "Cp", "Q", "R", "Ts", "x0", "Q_track", "setpoint",
             "state_names", "input_names", "output_names", "state_units", "input_units",
             "output_units", "units", "u_max", "travel", "gap", "F_bias", "G",
             "stops"} | set(SWITCHING_DEFAULTS)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {', '.join(unknown)}")
    for key in ("name", "A", "B", "Cp", "Q", "R", "Ts"):
        if key not in raw:
            raise SpecError(f"{where}: missing key {key!r}")

    # The name, the matrices and their shapes
    name = raw["name"]
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,63}", name):
        raise SpecError(f"{where}: name: must be an identifier (a letter, then letters, digits "
                        f"or _, at most 64), got {name!r}")
    A = _matrix(where, "A", raw["A"], None)
    n = A.shape[0]
    if A.shape != (n, n) or n == 0:
        raise SpecError(f"{where}: A: must be square, got shape {A.shape}")
    B = _matrix(where, "B", raw["B"], None)
    if B.shape[0] != n:
        raise SpecError(f"{where}: B: must have {n} rows (the order of A), got shape {B.shape}")
    r = B.shape[1]
    Cp = _matrix(where, "Cp", raw["Cp"], None)
    if Cp.shape[1] != n:
        raise SpecError(f"{where}: Cp: must have {n} columns (the order of A), got shape {Cp.shape}")
    p = Cp.shape[0]
    if not 1 <= p <= r:
        raise SpecError(f"{where}: Cp: {p} tracked outputs need 1 to {r} (the inputs) rows")
    Q = _matrix(where, "Q", raw["Q"], (n + p, n + p), diagonal_ok=True)
    R = _matrix(where, "R", raw["R"], (r, r), diagonal_ok=True)
    if "Q_track" in raw:
        Q_track = _matrix(where, "Q_track", raw["Q_track"], (n + p, n + p), diagonal_ok=True)
    else:
        scale = np.r_[np.ones(n), np.full(p, 1.0 / math.sqrt(TRACK_INTEGRAL_DIVISOR))]
        Q_track = Q * np.outer(scale, scale)
    x0 = _matrix(where, "x0", [raw.get("x0", [0.0] * n)], (1, n))[0]
    scalars = {}
    for key in ("Ts",) + tuple(SWITCHING_DEFAULTS):
        value = raw.get(key, SWITCHING_DEFAULTS.get(key))
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpecError(f"{where}: {key}: must be a finite number, got {value!r}")
        scalars[key] = float(value)
    if scalars["Ts"] <= 0:
        raise SpecError(f"{where}: Ts: must be > 0, got {scalars['Ts']!r}")

    # Names and units
    units = dict(NAMED_UNITS)
    for uname, exps in (raw.get("units") or {}).items():
        if not isinstance(exps, dict) or not set(exps) <= set(BASE_UNITS) or not all(
                isinstance(e, int) for e in exps.values()):
            raise SpecError(f"{where}: units: {uname}: expected exponents of {', '.join(BASE_UNITS)}")
        units[uname] = dict(exps)
    state_names = _names(where, raw, "state_names", n, lambda i: f"x{i + 1}")
    input_names = _names(where, raw, "input_names", r, lambda i: f"u{i + 1}")
    output_names = _names(where, raw, "output_names", p, lambda i: f"y'{i + 1}")
    state_units = _names(where, raw, "state_units", n, lambda i: "1")
    input_units = _names(where, raw, "input_units", r, lambda i: "1")
    # a tracked output's unit: that of its state with the largest |Cp| entry, unless given
    output_units = _names(where, raw, "output_units", p,
                          lambda i: state_units[int(np.argmax(np.abs(Cp[i])))])
    for key, values in (("state_units", state_units), ("input_units", input_units),
                        ("output_units", output_units)):
        for u in values:
            if u not in units:
                raise SpecError(f"{where}: {key}: unknown unit {u!r} (known: "
                                f"{', '.join(sorted(units))}; define others in 'units')")
    def limits(key, count, default, off=False):
        """``count`` numbers > 0 (null: INF); ``off``: a limit, whose null and 0 are no limit
        (INF here: the Spec keeps a missing limit as INF, its variables start at 0)."""
        value = raw.get(key, default)
        try:
            arr = np.array([float("inf") if v is None or (off and v == 0) else v for v in value],
                           dtype=float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (count,) or np.any(np.isnan(arr)) or np.any(arr <= 0):
            if off:
                raise SpecError(f"{where}: {key}: expected {count} numbers >= 0 (null or 0: no limit)")
            raise SpecError(f"{where}: {key}: expected {count} numbers > 0")
        return arr

    u_max = limits("u_max", r, [None] * r, off=True)
    travel = limits("travel", p, [TRAVEL_M if u == "m" else None for u in output_units], off=True)
    if "setpoint" not in raw:
        free = [i for i in range(p) if not math.isfinite(travel[i])]
        if free:
            raise SpecError(f"{where}: setpoint: required, since tracked output {free[0] + 1} "
                            f"({output_names[free[0]]}) has no finite travel to scale a default "
                            f"from (the default: {SETPOINT_FRACTION:g} of each output's travel)")
    setpoint = _matrix(where, "setpoint", [raw.get("setpoint", list(SETPOINT_FRACTION * travel))],
                       (1, p))[0]
    stop_rows, stop_travel = _stops(where, raw.get("stops", []), n)
    # the electromagnetic force law (force_model = 1): per actuator the nominal gap, the bias
    # force and the row of the state that is its gap change; by default the tracked output of
    # the same index, and the bias that makes the law's stiffness the one in A (see plant.py)
    G = _matrix(where, "G", raw["G"], (r, n)) if "G" in raw else np.vstack(
        [Cp[k] if k < p else np.zeros(n) for k in range(r)])
    gap = limits("gap", r, [5e-3] * r)
    if not np.all(np.isfinite(gap)):
        raise SpecError(f"{where}: gap: must be finite")
    if "F_bias" in raw:
        F_bias = limits("F_bias", r, None)
    else:
        F_bias = _bias_default(A, B, G, gap)
    return Spec(name=name, A=A, B=B, Cp=Cp, Q=Q, R=R, Ts=scalars["Ts"], x0=x0, Q_track=Q_track,
                switch_time=scalars["switch_time"], ramp_time=scalars["ramp_time"],
                reset_band=scalars["reset_band"], setpoint=setpoint, state_names=state_names,
                input_names=input_names, output_names=output_names, state_units=state_units,
                input_units=input_units, output_units=output_units, units=units,
                description=str(raw.get("description", f"LTI plant {name}")), u_max=u_max,
                travel=travel, gap=gap, F_bias=F_bias, G=G, stop_rows=stop_rows,
                stop_travel=stop_travel)


def _stops(where, value, n):
    """The ``stops`` key: rows (m, n) and travels (m,) of the plant's further stops."""
    if not isinstance(value, list):
        raise SpecError(f"{where}: stops: expected a list of {{\"state\": j, \"travel\": t}} or "
                        f"{{\"row\": [...], \"travel\": t}}")
    rows, travels = [], []
    for k, stop in enumerate(value):
        at = f"{where}: stops[{k}]"
        if not isinstance(stop, dict) or "travel" not in stop or len(set(stop) & {"state", "row"}) != 1 \
                or set(stop) - {"state", "row", "travel"}:
            raise SpecError(f"{at}: expected \"travel\" and one of \"state\" (1..{n}) or \"row\" "
                            f"({n} numbers)")
        if "state" in stop:
            j = stop["state"]
            if isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= n:
                raise SpecError(f"{at}: state: expected a state number in 1..{n}, got {j!r}")
            row = np.zeros(n)
            row[j - 1] = 1.0
        else:
            row = _matrix(at, "row", [stop["row"]], (1, n))[0]
            if not np.any(row):
                raise SpecError(f"{at}: row: must not be all zero")
        t = stop["travel"]
        t = math.inf if t is None or (not isinstance(t, bool) and t == 0) else t
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not t > 0:
            raise SpecError(f"{at}: travel: expected a number >= 0 (null or 0: no stop), got {t!r}")
        rows.append(row)
        travels.append(float(t))
    return np.array(rows).reshape(len(rows), n), np.array(travels, dtype=float)


def _bias_default(A, B, G, gap):
    """The bias forces whose negative stiffnesses are the plant's: the law's linear
    stiffness is ``F_bias / gap`` per actuator (plant.py), so actuators of stiffness ``s``
    add ``B diag(s) G`` to A; ``s`` is the least-squares fit of that to A (over all of A's
    entries; for the maglev axis exact: ``A[2,1] = b2 s``, s = a21 / b2), times the gap.
    An actuator whose fitted stiffness is not positive (or has no gap change) gets 1 N.
    Only the nonlinearity's strength depends on it: the law minus its own linear part is
    added, so the linearization is (A, B) whatever F_bias is."""
    r = B.shape[1]
    basis = np.column_stack([np.outer(B[:, k], G[k]).ravel() for k in range(r)])
    s = np.linalg.lstsq(basis, A.ravel(), rcond=None)[0] if basis.any() else np.zeros(r)
    return np.array([float(s[k] * gap[k]) if s[k] > 0 and G[k].any() else 1.0 for k in range(r)])


def builtin_spec(name):
    """A spec shipped with the package (``interface/specs/<name>.json``)."""
    return load_spec(SPEC_DIR / f"{name}.json")


# -- units ------------------------------------------------------------------------

def _exps(spec, unit):
    return dict(spec.units[unit])


def _combine(*parts):
    """Exponents of a product: ``parts`` are (exponents, power) pairs."""
    out = {}
    for exps, power in parts:
        for base, e in exps.items():
            out[base] = out.get(base, 0) + power * e
    return {b: e for b, e in out.items() if e}


def unit_name(exps):
    """A unit's name from its SI exponents: a named unit if one matches, else e.g. ``kg/(m2.s)``."""
    for name, known in NAMED_UNITS.items():
        if known == exps:
            return name
    def part(sign):
        items = [(b, abs(exps[b])) for b in BASE_UNITS if exps.get(b, 0) * sign > 0]
        return ".".join(f"{b}{e if e > 1 else ''}" for b, e in items), len(items)
    num, _ = part(1)
    den, count = part(-1)
    if not den:
        return num
    return f"{num or '1'}/{den if count == 1 else '(' + den + ')'}"


# -- variable tables ---------------------------------------------------------------

#: One FMU variable: ``targets`` is a tuple of the design-problem entries it sets,
#: each ``(key, i, j)``, ``(key, i)`` or ``(key,)`` with 0-based indices.
Var = namedtuple("Var", "name type causality variability unit description start targets")


class Interface:
    """One FMU's variables, in value-reference order, and how they map to the design problem.

    Parameters
    ----------
    kind : {"controller", "plant"}
    spec : Spec
    variables : tuple of Var
    base : dict
        The design problem's values where no variable sets them (e.g. the
        fixed C' of the scalar interface), by key.
    labels : dict
        How messages name a key's matrix: the variables that set it.
    units : dict
        Unit name -> SI exponents, for every unit the variables use.
    structured : bool
        FMI 2.0 structured names (``A[1,2]``) or the scalar names of the first version.
    model_identifier : str, optional
        Default ``<spec name>Controller`` or ``<spec name>Plant``.
    description : str, optional
        The FMU's description (modelDescription); a default made from the spec's.
    """

    def __init__(self, kind, spec, variables, base, labels, units, structured, model_identifier=None,
                 description=None):
        self.kind, self.spec, self.variables = kind, spec, tuple(variables)
        self.base, self.labels, self.units, self.structured = base, labels, units, structured
        self.model_identifier = model_identifier or spec.name + (
            "Controller" if kind == "controller" else "Plant")
        self.description = description or (
            f"Reduced-order model-following optimal PI controller (Shakir & Kim) for "
            f"{spec.description}, sampled at Ts" if kind == "controller" else
            f"{spec.description}: x' = A x + B (u + d), y = x + n, exact ZOH per communication step")
        self.index = {v.name: vr for vr, v in enumerate(self.variables)}
        keys = CONTROLLER_KEYS if kind == "controller" else PLANT_KEYS
        self._slots = {}                      # (key, i[, j]) -> value reference
        for vr, var in enumerate(self.variables):
            for target in var.targets:
                if target[0] not in keys or len(target) - 1 != keys[target[0]]:
                    raise ValueError(f"{var.name}: bad target {target!r}")
                self._slots.setdefault(target, vr)

    @classmethod
    def controller(cls, spec, structured=True):
        return (_structured_controller if structured else _scalar_controller)(spec)

    @classmethod
    def plant(cls, spec, structured=True):
        return (_structured_plant if structured else _scalar_plant)(spec)

    def start_values(self):
        """Start value of every variable, by value reference."""
        return [v.start for v in self.variables]

    def vrs(self, key):
        """Value references of the entries of a vector key (``"y"``, ``"u"`` ...), in index order."""
        size = len(self.base[key])
        return [self._slots[(key, i)] for i in range(size)]

    def span(self, *keys):
        """The value references of ``keys``' entries, one after another, as a slice of the value
        block (``values[span]`` reads them in one call); ValueError if they are not consecutive."""
        vrs = [vr for key in keys for vr in self.vrs(key)]
        if not vrs or vrs != list(range(vrs[0], vrs[0] + len(vrs))):
            raise ValueError(f"the value references of {', '.join(keys)} are not consecutive: {vrs}")
        return slice(vrs[0], vrs[0] + len(vrs))

    def slot(self, target):
        """The value reference that sets ``target`` (``(key, i, j)``...), or None."""
        return self._slots.get(target)

    def assemble(self, values):
        """The design problem from variable values (by value reference): key -> array or scalar."""
        out = {}
        for key, base in self.base.items():
            if isinstance(base, np.ndarray):
                arr = base.copy()
                for idx in np.ndindex(arr.shape):
                    vr = self._slots.get((key,) + idx)
                    if vr is not None:
                        arr[idx] = values[vr]
                out[key] = arr
            else:
                vr = self._slots.get((key,))
                out[key] = values[vr] if vr is not None else base
        return out

    def element_name(self, key, *idx):
        """Name of the variable that sets an entry, or None (a fixed entry)."""
        vr = self._slots.get((key,) + tuple(idx))
        return None if vr is None else self.variables[vr].name


def _extra(spec):
    """The spec's further stops (rows, travels); none for a Spec made without them."""
    if spec.stop_rows is None:
        return np.zeros((0, spec.n)), np.zeros(0)
    return spec.stop_rows, spec.stop_travel


def _off(values):
    """A limit's values as the variables hold them: a missing one (INF in the Spec) as
    :data:`.rules.NO_LIMIT`, 0, the finite start value every importer reads."""
    return np.array([NO_LIMIT if no_limit(v) else float(v) for v in np.atleast_1d(values)])


def _start(value):
    """One limit's start value (:func:`_off`)."""
    return float(_off([value])[0])


def _problem_base(spec, kind):
    n, r, p = spec.n, spec.r, spec.p
    if kind == "plant":
        return {"A": spec.A.copy(), "B": spec.B.copy(), "x0": spec.x0.copy(),
                "u": np.zeros(r), "d": np.zeros(r), "n": np.zeros(n), "y": np.zeros(n),
                "x": np.zeros(n), "u_max": _off(spec.u_max),
                "travel": _off(np.r_[spec.travel, _extra(spec)[1]]),
                "P": np.vstack([spec.Cp, _extra(spec)[0]]), "res": np.zeros(n), "delay": 0, "at_stop": 0,
                "force_model": 0, "gap": spec.gap.copy(), "F_bias": spec.F_bias.copy(),
                "G": spec.G.copy()}
    return {"A": spec.A.copy(), "B": spec.B.copy(), "Cp": spec.Cp.copy(), "Q": spec.Q.copy(),
            "R": spec.R.copy(), "Q_track": spec.Q_track.copy(), "xm0": np.zeros(n),
            "Ts": spec.Ts, "mode": 1, "design": 0, "switch_time": spec.switch_time,
            "ramp_time": spec.ramp_time, "reset_band": spec.reset_band,
            "r": np.zeros(p), "y": np.zeros(n), "u": np.zeros(r), "xm": np.zeros(n),
            "xi": np.zeros(p), "K_C": np.zeros((r, n)), "K_I": np.zeros((r, p)),
            "N_x": np.zeros((n, p)), "N_u": np.zeros((r, p)), "u_max": _off(spec.u_max),
            "anti_windup": 1, "travel": np.full(p, NO_LIMIT), "du_max": np.full(r, NO_LIMIT)}


_MODE_TEXT = "Control law: " + ", ".join(f"{value} {text}" for value, (_, _, text) in MODE_TABLE.items())
_DESIGN_TEXT = ("Gain design: 0 continuous LQ as in the paper (default), 1 discrete LQ of the "
                "model sampled at Ts")
_SWITCHING_VARS = (
    ("switch_time", "s", "Mode 2: time at the tracking gains after a setpoint change, >= 0"),
    ("ramp_time", "s", "Mode 2: duration of the linear blend into the main gains, >= 0"),
)


_ANTI_WINDUP_TEXT = ("Anti-windup of the integral when a command saturates at u_max: 0 off, "
                     "1 conditional integration (default): the integral holds while integrating "
                     "would drive a saturated command further into its limit")
_U_MAX_TEXT = ("limit of the command: |u| <= u_max, > 0; 0: no limit (the default; INF "
               "means the same). With a "
               "limit the reference model's setpoint is governed so that the model's own "
               "command stays within it (a reference governor), and in mode 1 the command "
               "follows that setpoint")

_DU_MAX_TEXT = ("slew-rate limit: the command changes by at most du_max * Ts from one sample to "
                "the next (from 0 before the first), > 0; 0: no limit (the default; INF "
                "means the same). The "
                "reference governor keeps the reference model's own command to it too, and a "
                "slew-limited command counts as limited for the anti-windup")
_GOV_TRAVEL_TEXT = ("that the reference model respects (mode 1): with a value > 0 the "
                    "reference governor also keeps the model's output within +-travel, so a "
                    "setpoint at or beyond the plant's stops is approached without passing "
                    "them; > 0; 0: not constrained (the default; INF means the same). Set it to "
                    "the plant's travel")


def _par(name, unit, description, start, *targets, type_="Real"):
    return Var(name, type_, "parameter", "fixed", unit, description, start, tuple(targets))


def _model_rows(spec, unit, su, iu, whose):
    """The parameters ``A[j,l]``, ``B[j,k]`` of the model, described as ``whose`` entries."""
    n, r, sec = spec.n, spec.r, {"s": 1}
    rows = [_par(f"A[{j + 1},{l + 1}]", unit(_combine((su[j], 1), (su[l], -1), (sec, -1))),
                 f"{whose} A[{j + 1},{l + 1}]: d({spec.state_names[j]})/dt per "
                 f"{spec.state_names[l]}", float(spec.A[j, l]), ("A", j, l))
            for j in range(n) for l in range(n)]
    rows += [_par(f"B[{j + 1},{k + 1}]", unit(_combine((su[j], 1), (iu[k], -1), (sec, -1))),
                  f"{whose} B[{j + 1},{k + 1}]: d({spec.state_names[j]})/dt per "
                  f"{spec.input_names[k]}", float(spec.B[j, k]), ("B", j, k))
             for j in range(n) for k in range(r)]
    return rows


def _structured_controller(spec):
    n, r, p = spec.n, spec.r, spec.p
    su = [_exps(spec, u) for u in spec.state_units]
    iu = [_exps(spec, u) for u in spec.input_units]
    ou = [_exps(spec, u) for u in spec.output_units]
    sec = {"s": 1}
    zu = su + [_combine((o, 1), (sec, 1)) for o in ou]          # units of [x; xi]
    zn = list(spec.state_names) + [f"integral of {o}" for o in spec.output_names]
    used = {}

    def unit(exps):
        name = unit_name(exps)
        used[name] = exps
        return name

    sampled = "sampled at t0 + j*Ts"
    rows = []
    rows += [Var(f"r[{i + 1}]", "Real", "input", "continuous", unit(ou[i]),
                 f"Setpoint of tracked output {i + 1} ({spec.output_names[i]}), {sampled}",
                 0.0, (("r", i),)) for i in range(p)]
    rows += [Var(f"y[{j + 1}]", "Real", "input", "continuous", unit(su[j]),
                 f"Measured state {j + 1} ({spec.state_names[j]}), {sampled}", 0.0,
                 (("y", j),)) for j in range(n)]
    rows += [Var(f"u[{k + 1}]", "Real", "output", "discrete", unit(iu[k]),
                 f"Command {k + 1} ({spec.input_names[k]}) from the latest sample, held until "
                 "the next one", 0.0, (("u", k),)) for k in range(r)]
    rows += [Var(f"xm[{j + 1}]", "Real", "output", "discrete", unit(su[j]),
                 f"Reference-model state {j + 1} ({spec.state_names[j]}) after the latest sample",
                 0.0, (("xm", j),)) for j in range(n)]
    rows += [Var(f"xi[{i + 1}]", "Real", "output", "discrete", unit(zu[n + i]),
                 f"Integral of the error of tracked output {i + 1} after the latest sample "
                 "(forward Euler)", 0.0, (("xi", i),)) for i in range(p)]
    rows += [_par("mode", None, _MODE_TEXT, 1, ("mode",), type_="Integer"),
             _par("design", None, _DESIGN_TEXT, 0, ("design",), type_="Integer")]
    rows += _model_rows(spec, unit, su, iu, "Controller's plant model")
    rows += [_par(f"Cp[{i + 1},{j + 1}]", unit(_combine((ou[i], 1), (su[j], -1))),
                  f"Tracked output {i + 1} ({spec.output_names[i]}) = sum of Cp[{i + 1},j] x[j]",
                  float(spec.Cp[i, j]), ("Cp", i, j)) for i in range(p) for j in range(n)]
    for key, what in (("Q", "LQ state weight"), ("Q_track", "Mode 2: tracking design's LQ state weight")):
        M = getattr(spec, key)
        rows += [_par(f"{key}[{a + 1},{b + 1}]", unit(_combine((zu[a], -1), (zu[b], -1))),
                      f"{what} [{a + 1},{b + 1}] of [x - x_R; xi] ({zn[a]} x {zn[b]}); "
                      "symmetric positive semi-definite", float(M[a, b]), (key, a, b))
                 for a in range(n + p) for b in range(n + p)]
    rows += [_par(f"R[{k + 1},{l + 1}]", unit(_combine((iu[k], -1), (iu[l], -1))),
                  f"LQ input weight [{k + 1},{l + 1}] ({spec.input_names[k]} x "
                  f"{spec.input_names[l]}); symmetric positive definite", float(spec.R[k, l]),
                  ("R", k, l)) for k in range(r) for l in range(r)]
    rows += [_par("Ts", unit(sec), "Sample period of the control law, > 0", spec.Ts, ("Ts",))]
    rows += [_par(f"xm0[{j + 1}]", unit(su[j]), f"Initial reference-model state {j + 1} "
                  f"({spec.state_names[j]})", 0.0, ("xm0", j)) for j in range(n)]
    rows += [_par(name, unit(sec), text, getattr(spec, name), (name,))
             for name, _, text in _SWITCHING_VARS]
    rows += [_par("reset_band", unit({}), "Mode 3: the integral restarts once every |C' y - r| <= "
                  "reset_band * |setpoint change|, in (0, 1)", spec.reset_band, ("reset_band",))]
    calc = lambda name, u, text, target: Var(name, "Real", "calculatedParameter", "fixed",  # noqa: E731
                                            unit(u), text, None, (target,))
    rows += [calc(f"K_C[{k + 1},{j + 1}]", _combine((iu[k], 1), (su[j], -1)),
                  f"Resulting state-feedback gain K_C[{k + 1},{j + 1}]", ("K_C", k, j))
             for k in range(r) for j in range(n)]
    rows += [calc(f"K_I[{k + 1},{i + 1}]", _combine((iu[k], 1), (zu[n + i], -1)),
                  f"Resulting integral gain K_I[{k + 1},{i + 1}]", ("K_I", k, i))
             for k in range(r) for i in range(p)]
    rows += [calc(f"N_x[{j + 1},{i + 1}]", _combine((su[j], 1), (ou[i], -1)),
                  f"Setpoint feedforward x_R = N_x r, entry [{j + 1},{i + 1}]", ("N_x", j, i))
             for j in range(n) for i in range(p)]
    rows += [calc(f"N_u[{k + 1},{i + 1}]", _combine((iu[k], 1), (ou[i], -1)),
                  f"Setpoint feedforward u_R = N_u r, entry [{k + 1},{i + 1}]", ("N_u", k, i))
             for k in range(r) for i in range(p)]
    rows += [_par(f"u_max[{k + 1}]", unit(iu[k]), f"Command {k + 1} ({spec.input_names[k]}) "
                  f"{_U_MAX_TEXT}", _start(spec.u_max[k]), ("u_max", k)) for k in range(r)]
    rows += [_par("anti_windup", None, _ANTI_WINDUP_TEXT, 1, ("anti_windup",), type_="Integer")]
    rows += [_par(f"travel[{i + 1}]", unit(ou[i]), f"Travel of tracked output {i + 1} "
                  f"({spec.output_names[i]}) {_GOV_TRAVEL_TEXT}", NO_LIMIT, ("travel", i))
             for i in range(p)]
    rows += [_par(f"du_max[{k + 1}]", unit(_combine((iu[k], 1), (sec, -1))), f"Command {k + 1} "
                  f"({spec.input_names[k]}) {_DU_MAX_TEXT}", NO_LIMIT, ("du_max", k)) for k in range(r)]
    labels = {key: key for key in CONTROLLER_KEYS}
    return Interface("controller", spec, rows, _problem_base(spec, "controller"), labels, used, True)


def _structured_plant(spec):
    n, r = spec.n, spec.r
    su = [_exps(spec, u) for u in spec.state_units]
    iu = [_exps(spec, u) for u in spec.input_units]
    used = {}

    def unit(exps):
        name = unit_name(exps)
        used[name] = exps
        return name

    rows = []
    rows += [Var(f"u[{k + 1}]", "Real", "input", "continuous", unit(iu[k]),
                 f"Command {k + 1} ({spec.input_names[k]}), held over the communication step",
                 0.0, (("u", k),)) for k in range(r)]
    rows += [Var(f"d[{k + 1}]", "Real", "input", "continuous", unit(iu[k]),
                 f"Disturbance added to command {k + 1}, held over the step", 0.0, (("d", k),))
             for k in range(r)]
    rows += [Var(f"n[{j + 1}]", "Real", "input", "continuous", unit(su[j]),
                 f"Measurement noise of state {j + 1} at the end of the next step", 0.0,
                 (("n", j),)) for j in range(n)]
    rows += [Var(f"y[{j + 1}]", "Real", "output", "continuous", unit(su[j]),
                 f"Measured state {j + 1} ({spec.state_names[j]}): x[{j + 1}] + n[{j + 1}]",
                 float(spec.x0[j]), (("y", j),)) for j in range(n)]
    rows += [Var(f"x[{j + 1}]", "Real", "output", "continuous", unit(su[j]),
                 f"True state {j + 1} ({spec.state_names[j]})", float(spec.x0[j]), (("x", j),))
             for j in range(n)]
    rows += _model_rows(spec, unit, su, iu, "Plant matrix")
    rows += [_par(f"x0[{j + 1}]", unit(su[j]), f"Initial state {j + 1} ({spec.state_names[j]})",
                  float(spec.x0[j]), ("x0", j)) for j in range(n)]
    rows += _realism(spec, unit, su, iu, structured=True)
    labels = {key: key for key in PLANT_KEYS}
    return Interface("plant", spec, rows, _problem_base(spec, "plant"), labels, used, True)


# -- the first version's scalar interface (the paper's x-axis) -------------------------

def _check_scalar_spec(spec):
    if (spec.n, spec.r, spec.p) != (2, 1, 1):
        raise SpecError(f"spec {spec.name}: the scalar interface needs 2 states, 1 input and "
                        f"1 tracked output, got {spec.n}, {spec.r}, {spec.p}")
    if len(_extra(spec)[0]):
        raise SpecError(f"spec {spec.name}: the scalar interface has no further stops (stops)")


def _model_parameters(spec, whose):
    rows = (("a11", "1/s", "A[1,1]", (0, 0)), ("a12", "1", "A[1,2] (m/s per m/s)", (0, 1)),
            ("a21", "1/s2", "A[2,1]", (1, 0)), ("a22", "1/s", "A[2,2]", (1, 1)))
    out = [_par(name, unit, f"{whose} {entry}", float(spec.A[ij]), ("A",) + ij)
           for name, unit, entry, ij in rows]
    out += [_par("b1", "m/(N.s)", f"{whose} B[1]", float(spec.B[0, 0]), ("B", 0, 0)),
            _par("b2", "m/(N.s2)", f"{whose} B[2]", float(spec.B[1, 0]), ("B", 1, 0))]
    return out


def _scalar_controller(spec):
    _check_scalar_spec(spec)
    Q, Qt = spec.Q, spec.Q_track
    rows = [
        Var("r", "Real", "input", "continuous", "m", "Position setpoint y'_R, sampled at t0 + j*Ts", 0.0, (("r", 0),)),
        Var("y_pos", "Real", "input", "continuous", "m", "Measured position, sampled at t0 + j*Ts", 0.0, (("y", 0),)),
        Var("y_vel", "Real", "input", "continuous", "m/s", "Measured second state x2 = dx/dt + 5.69 x (m/s; the suffix _vel is historical: x2 is not the velocity, which is x2 - 5.69 x_pos), sampled at t0 + j*Ts", 0.0, (("y", 1),)),
        Var("u", "Real", "output", "discrete", "N", "Force command from the latest sample, held until the next one", 0.0, (("u", 0),)),
        Var("xm_pos", "Real", "output", "discrete", "m", "Reference-model position after the latest sample (its value for the next sample)", 0.0, (("xm", 0),)),
        Var("xm_vel", "Real", "output", "discrete", "m/s", "Reference-model second state x2 (dx/dt + 5.69 x, as y_vel) after the latest sample", 0.0, (("xm", 1),)),
        Var("xi", "Real", "output", "discrete", "m.s", "Integral state after the latest sample (forward Euler)", 0.0, (("xi", 0),)),
        _par("mode", None, _MODE_TEXT, 1, ("mode",), type_="Integer"),
        _par("design", None, _DESIGN_TEXT, 0, ("design",), type_="Integer"),
        _par("q_pos", "1/m2", "LQ weight on the position error", float(Q[0, 0]), ("Q", 0, 0), ("Q_track", 0, 0)),
        _par("q_vel", "s2/m2", "LQ weight on the second-state error", float(Q[1, 1]), ("Q", 1, 1), ("Q_track", 1, 1)),
        _par("q_int", "1/(m2.s2)", "LQ weight on the position integral", float(Q[2, 2]), ("Q", 2, 2)),
        _par("r_u", "1/N2", "LQ weight on the force, > 0", float(spec.R[0, 0]), ("R", 0, 0)),
        *_model_parameters(spec, "Controller's plant model"),
        _par("Ts", "s", "Sample period of the control law, > 0", spec.Ts, ("Ts",)),
        _par("xm0_pos", "m", "Initial reference-model position", 0.0, ("xm0", 0)),
        _par("xm0_vel", "m/s", "Initial reference-model second state x2 (5.69 xm0_pos for a model at rest)", 0.0, ("xm0", 1)),
        _par("q_int_track", "1/(m2.s2)", "Mode 2: integral weight of the tracking design used right after a setpoint change", float(Qt[2, 2]), ("Q_track", 2, 2)),
        *[_par(name, unit, text, getattr(spec, name), (name,)) for name, unit, text in _SWITCHING_VARS],
        _par("reset_band", "1", "Mode 3: the integral restarts once |y_pos - r| <= reset_band * |setpoint change|, in (0, 1)", spec.reset_band, ("reset_band",)),
        Var("K_pos", "Real", "calculatedParameter", "fixed", "N/m", "Resulting LQ gain on the position, K_C[1]", None, (("K_C", 0, 0),)),
        Var("K_vel", "Real", "calculatedParameter", "fixed", "N.s/m", "Resulting LQ gain on the second state, K_C[2]", None, (("K_C", 0, 1),)),
        Var("K_int", "Real", "calculatedParameter", "fixed", "N/(m.s)", "Resulting LQ gain on the integral, K_I", None, (("K_I", 0, 0),)),
        Var("N_u", "Real", "calculatedParameter", "fixed", "N/m", "Setpoint feedforward u_R = N_u r", None, (("N_u", 0, 0),)),
        _par("u_max", "N", f"Force {_U_MAX_TEXT}", _start(spec.u_max[0]), ("u_max", 0)),
        _par("anti_windup", None, _ANTI_WINDUP_TEXT, 1, ("anti_windup",), type_="Integer"),
        _par("travel", "m", f"Travel of the position {_GOV_TRAVEL_TEXT}", NO_LIMIT, ("travel", 0)),
        _par("du_max", "N/s", f"Force {_DU_MAX_TEXT}", NO_LIMIT, ("du_max", 0)),
    ]
    # the scalar interface has a diagonal Q and mode 2's Q_track shares q_pos and q_vel
    base = _problem_base(spec, "controller")
    base["Q"], base["Q_track"] = np.diag(np.diag(Q)), np.diag(np.diag(Qt))
    labels = dict({key: key for key in CONTROLLER_KEYS}, A="a11, a12, a21, a22", B="b1, b2",
                  Q="q_pos, q_vel, q_int", R="r_u", Q_track="q_pos, q_vel, q_int_track",
                  xm0="xm0_pos, xm0_vel")
    return Interface("controller", spec, rows, base, labels, LEGACY_UNITS, False,
                     "MultiscaleController", "Reduced-order model-following optimal PI controller "
                     "for a maglev nanopositioner (Shakir & Kim), sampled at Ts")


def _scalar_plant(spec):
    _check_scalar_spec(spec)
    x0 = spec.x0
    rows = [
        Var("u", "Real", "input", "continuous", "N", "Force command, held over the communication step", 0.0, (("u", 0),)),
        Var("d", "Real", "input", "continuous", "N", "Input (load) disturbance added to u, held over the step", 0.0, (("d", 0),)),
        Var("n_pos", "Real", "input", "continuous", "m", "Position measurement noise at the end of the next step", 0.0, (("n", 0),)),
        Var("n_vel", "Real", "input", "continuous", "m/s", "Measurement noise of the second state x2 at the end of the next step", 0.0, (("n", 1),)),
        Var("y_pos", "Real", "output", "continuous", "m", "Measured position x_pos + n_pos", float(x0[0]), (("y", 0),)),
        Var("y_vel", "Real", "output", "continuous", "m/s", "Measured second state x_vel + n_vel (x2 = dx/dt + 5.69 x, not the velocity)", float(x0[1]), (("y", 1),)),
        Var("x_pos", "Real", "output", "continuous", "m", "True position", float(x0[0]), (("x", 0),)),
        Var("x_vel", "Real", "output", "continuous", "m/s", "True second state x2 = dx/dt + 5.69 x (m/s; 5.69 x_pos at rest; the suffix _vel is historical: x2 is not the velocity)", float(x0[1]), (("x", 1),)),
        *_model_parameters(spec, "Plant matrix"),
        _par("x0_pos", "m", "Initial position", float(x0[0]), ("x0", 0)),
        _par("x0_vel", "m/s", "Initial second state x2 (5.69 x0_pos for a stage at rest at x0_pos)", float(x0[1]), ("x0", 1)),
        *_realism(spec, lambda exps: unit_name(exps), [{"m": 1}, {"m": 1, "s": -1}], [{"kg": 1, "m": 1, "s": -2}],
                  structured=False),
    ]
    labels = dict({key: key for key in PLANT_KEYS}, A="a11, a12, a21, a22", B="b1, b2",
                  x0="x0_pos, x0_vel")
    return Interface("plant", spec, rows, _problem_base(spec, "plant"), labels, LEGACY_UNITS, False,
                     "MaglevPlant", "Linear maglev nanopositioner x-axis (Shakir & Kim, eq. 22) with "
                     "input disturbance and measurement noise; exact ZOH per communication step")


def _realism(spec, unit, su, iu, structured):
    """The plant's variables beyond the linear model: actuator limits, travel stops, sensor
    resolution, measurement delay and the electromagnetic force law (appended after the
    first version's variables, so their value references stay)."""
    n, r, p = spec.n, spec.r, spec.p
    if structured:
        name = lambda base, *i: f"{base}[{','.join(str(k + 1) for k in i)}]"  # noqa: E731
    else:
        names = {("u_max", 0): "u_max", ("travel", 0): "travel", ("res", 0): "res_pos",
                 ("res", 1): "res_vel", ("gap", 0): "gap", ("F_bias", 0): "F_bias"}
        name = lambda base, *i: names[(base,) + i]  # noqa: E731
    ou = [_exps(spec, u) for u in spec.output_units]
    rows = [_par(name("u_max", k), unit(iu[k]), f"Actuator limit: the force applied is u[{k + 1}] "
                 f"clipped to +-u_max, > 0; 0: no limit (the default; INF means the same)",
                 _start(spec.u_max[k]),
                 ("u_max", k)) for k in range(r)]
    rows += [_par(name("travel", i), unit(ou[i]), f"Travel of tracked output {i + 1} "
                  f"({spec.output_names[i]}): hard stops at +-travel, where the stage stops "
                  "dead (an inelastic contact, its velocity set to zero) and stays while pushed "
                  "into the stop; > 0; 0: no stops (INF means the same)", _start(spec.travel[i]),
                  ("travel", i))
             for i in range(p)]
    extra, extra_travel = _extra(spec)
    # a further stop's unit: its state's, for a row on one state; else that of the state with
    # the largest coefficient (a row's output is in the unit of its terms)
    eu = [su[int(np.argmax(np.abs(row)))] for row in extra]
    rows += [_par(name("travel", p + k), unit(eu[k]), f"Travel of stopped output {p + k + 1} "
                  f"(the spec's stops[{k}]: sum of P[{p + k + 1},j] x[j]): hard stops at +-travel, as "
                  "for the tracked outputs; > 0; 0: no stops (INF means the same)",
                  _start(extra_travel[k]),
                  ("travel", p + k)) for k in range(len(extra))]
    if structured:
        rows += [_par(name("P", i, j), unit(_combine((ou[i], 1), (su[j], -1))),
                      f"Stopped output {i + 1} = sum of P[{i + 1},j] x[j] (the tracked output)",
                      float(spec.Cp[i, j]), ("P", i, j)) for i in range(p) for j in range(n)]
        rows += [_par(name("P", p + k, j), unit(_combine((eu[k], 1), (su[j], -1))),
                      f"Stopped output {p + k + 1} = sum of P[{p + k + 1},j] x[j] (the spec's "
                      f"stops[{k}])", float(extra[k, j]), ("P", p + k, j))
                 for k in range(len(extra)) for j in range(n)]
    rows += [_par(name("res", j), unit(su[j]), f"Sensor resolution of measured state {j + 1}: "
                  "y is rounded to a multiple of it, >= 0; 0: off (default)", 0.0, ("res", j))
             for j in range(n)]
    rows += [_par("delay", None, f"Measurement delay in communication steps: y(t_k) is the "
                  f"measurement of x(t_(k-delay)); 0..{MAX_DELAY}, default 0", 0, ("delay",),
                  type_="Integer")]
    rows += [_par("force_model", None, "Actuator force law: 0 linear (x' = A x + B (u + d), exact "
                  "ZOH; default), 1 electromagnetic pair: actuator k applies F_bias/4 [(1 + "
                  "u/F_bias)^2/(1 - g/gap)^2 - (1 - u/F_bias)^2/(1 + g/gap)^2] - (F_bias/gap) g "
                  "in place of u, with g its gap change and u within +-F_bias (the coil currents "
                  "i0 (1 +- u/F_bias) cannot reverse; linearization at g = u = 0: exactly A, B), "
                  "integrated by RK4", 0, ("force_model",), type_="Integer")]
    rows += [_par(name("gap", k), unit({"m": 1}), f"force_model 1: nominal air gap of actuator "
                  f"{k + 1}, > the travel, finite", float(spec.gap[k]), ("gap", k)) for k in range(r)]
    rows += [_par(name("F_bias", k), unit(iu[k]), f"force_model 1: bias force of actuator "
                  f"{k + 1}, also the largest command it takes (default: the bias whose negative "
                  "stiffness F_bias/gap fits the plant's A; the linearization is A, B whatever it is)",
                  float(spec.F_bias[k]), ("F_bias", k)) for k in range(r)]
    if structured:
        rows += [_par(name("G", k, j), unit(_combine((su[j], -1), ({"m": 1}, 1))),
                      f"force_model 1: gap change of actuator {k + 1} = sum of G[{k + 1},j] x[j]",
                      float(spec.G[k, j]), ("G", k, j)) for k in range(r) for j in range(n)]
    rows += [Var("at_stop", "Boolean", "output", "discrete", None, "True while the stage is at a "
                 "travel stop (a stopped output at +-travel after the step)", False, (("at_stop",),))]
    return rows


def loop_connections(controller, plant):
    """The closed loop of the paper's Fig. 1, connected by name.

    ``controller`` and ``plant`` are sequences of variables with ``name`` and
    ``causality`` (:class:`Var` rows, or fmpy's model variables). Every plant
    output feeds the controller input of the same name (``y[j]``, ``y_pos``),
    every controller output the plant input of the same name (``u[k]``, ``u``).
    Returns ``(src, src_var, dst, dst_var)`` tuples with the instances
    ``"controller"`` and ``"plant"``, in the order of the destination's variables.
    """
    def pairs(src, src_vars, dst, dst_vars):
        outs = {v.name for v in src_vars if v.causality == "output"}
        return [(src, v.name, dst, v.name) for v in dst_vars
                if v.causality == "input" and v.name in outs]
    return pairs("plant", plant, "controller", controller) + pairs("controller", controller, "plant", plant)
