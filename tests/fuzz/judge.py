"""The judge: the model of the FMI 2.0 co-simulation state table and of the FMUs' contract
that judges every call (:class:`Judge`), the parameter domains (:data:`VALID`, :data:`INVALID`,
:data:`LIMITS`, :func:`validity`), the mismatch categories, and :func:`judge_run`, which replays
the judge over what the runner reported (see the package's docstring)."""

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from .common import DISCARD, ERROR, FATAL, OK, WARNING, sname

S_START = "start"                      # no instance (before fmi2Instantiate, after fmi2FreeInstance)
S_INST, S_INIT, S_STEP = "instantiated", "initializationMode", "stepComplete"
S_TERM, S_ERR, S_FATAL = "terminated", "error", "fatal"
S_UNSYNCED = "unsynced"                # the judge lost track (after a mismatch with side effects)
ALIVE = (S_INST, S_INIT, S_STEP, S_TERM, S_ERR)

GET = {S_INIT, S_STEP, S_TERM, S_ERR}
SET = {S_INST, S_INIT, S_STEP}
EVERY = set(ALIVE)                     # every state except fatal
STATUS_FNS = {S_STEP, S_TERM}

#: The contract's table: in which states each function is legal (else: illegal -> fmi2Error,
#: a log message naming the function and the state, and the error state).
ALLOWED = {
    "SetDebugLogging": EVERY,
    "SetupExperiment": {S_INST},
    "EnterInitializationMode": {S_INST},
    "ExitInitializationMode": {S_INIT},
    "Terminate": {S_STEP},
    "Reset": EVERY,
    "GetReal": GET, "GetInteger": GET, "GetBoolean": GET, "GetString": GET,
    "SetReal": SET, "SetInteger": SET, "SetBoolean": SET, "SetString": SET,
    "GetFMUstate": EVERY, "SetFMUstate": EVERY, "FreeFMUstate": EVERY,
    "SerializedFMUstateSize": EVERY, "SerializeFMUstate": EVERY, "DeSerializeFMUstate": EVERY,
    "DoStep": {S_STEP},
    "CancelStep": set(),               # only in stepInProgress, which never happens
    "GetStatus": STATUS_FNS, "GetRealStatus": STATUS_FNS, "GetIntegerStatus": STATUS_FNS,
    "GetBooleanStatus": STATUS_FNS, "GetStringStatus": STATUS_FNS,
    # not provided (capability flags false): fmi2Error in every state, no state table
    "GetDirectionalDerivative": EVERY, "SetRealInputDerivatives": EVERY,
    "GetRealOutputDerivatives": EVERY,
}
UNSUPPORTED = {"GetDirectionalDerivative", "SetRealInputDerivatives", "GetRealOutputDerivatives"}
ALL_FUNCTIONS = sorted(set(ALLOWED) | {"Instantiate", "FreeInstance", "GetVersion", "GetTypesPlatform"})
#: Functions without side effects: when one is accepted although illegal, the judge assumes the
#: FMU stayed where it was and goes on checking.
PURE = {"GetReal", "GetInteger", "GetBoolean", "GetString", "GetStatus", "GetRealStatus",
        "GetIntegerStatus", "GetBooleanStatus", "GetStringStatus", "SerializedFMUstateSize",
        "SetDebugLogging", "CancelStep", "GetDirectionalDerivative", "GetRealOutputDerivatives",
        "GetFMUstate", "FreeFMUstate", "SerializeFMUstate", "DeSerializeFMUstate"}
STATE_WORDS = {S_INST: ("instantiated",), S_INIT: ("initializationmode", "initialization"),
               S_STEP: ("stepcomplete",), S_TERM: ("terminated",), S_ERR: ("error",)}
K_DOSTEP, K_PENDING, K_LAST_TIME, K_TERMINATED = 0, 1, 2, 3
TYPES = ("Real", "Integer", "Boolean", "String")

# mismatch categories, in the order printed
CRASHES, HANGS = "crashes", "hangs"
ILLEGAL_ACCEPTED, LEGAL_REFUSED = "illegal calls accepted", "legal calls refused"
NONFINITE, WRONG_STATUS = "NaN/inf returned with fmi2OK", "wrong statuses"
WRONG_VALUE, MISSING_LOG, RUNNER = "wrong values", "missing log messages", "runner errors"
CATEGORIES = (CRASHES, HANGS, ILLEGAL_ACCEPTED, LEGAL_REFUSED, NONFINITE, WRONG_STATUS,
              WRONG_VALUE, MISSING_LOG, RUNNER)


def same(a, b):
    """Bit-for-bit equality of returned values (NaN equals NaN)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    return a == b


def finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


# ---------------------------------------------------------------------------------------------
# Parameter domains: what the generator sets and what the judge takes as valid or invalid
# ---------------------------------------------------------------------------------------------

def _rel(lo, hi):
    return ("rel", lo, hi)              # start * [lo, hi]


#: Valid values (documented; each combination designs and runs): name -> ("set", values) |
#: ("log", lo, hi) | ("lin", lo, hi) | ("rel", lo, hi). Parameters not listed: start value only.
VALID = {
    "controller": {
        "mode": ("set", [0, 1, 2, 3]), "design": ("set", [0, 1]),
        "q_int": ("log", 1e8, 1e14), "q_pos": ("log", 1e5, 1e7), "q_vel": ("log", 1e2, 1e4),
        "r_u": ("log", 0.1, 10.0), "Ts": ("set", [1e-4, 2e-4]),
        "a11": _rel(0.8, 1.2), "a21": _rel(0.8, 1.2), "b2": _rel(0.8, 1.2),
        "xm0_pos": ("lin", -2e-3, 2e-3), "xm0_vel": ("lin", -1e-2, 1e-2),
        "q_int_track": ("log", 1e6, 1e10), "switch_time": ("lin", 0.0, 0.1),
        "ramp_time": ("lin", 0.0, 0.1), "reset_band": ("lin", 0.005, 0.5),
        "u_max": ("set", [0.0, float("inf"), 5.0, 20.0]), "anti_windup": ("set", [0, 1]),
        "travel": ("set", [0.0, float("inf"), 2.5e-3, 1e-4]),
        "du_max": ("set", [0.0, float("inf"), 500.0, 5e4]),
    },
    "plant": {
        "a11": _rel(0.8, 1.2), "a21": _rel(0.8, 1.2), "b2": _rel(0.8, 1.2),
        "x0_pos": ("lin", -2e-3, 2e-3), "x0_vel": ("lin", -1e-2, 1e-2),
        "u_max": ("set", [0.0, float("inf"), 0.5]),
        "travel": ("set", [2.5e-3, 1e-4, 0.0, float("inf")]),
    },
    "generic": {},
}
NAN, INF = float("nan"), float("inf")
#: Limits: 0 (their start value when off) and +INF both mean no limit, and are valid; a
#: negative value, -INF and NaN are not.
LIMITS = {"u_max", "travel", "du_max"}


def limit_off(value):
    """Whether a limit's value means no limit (0 or +INF), the documented rule."""
    return value == 0.0 or value == INF
#: Known-invalid values: fmi2ExitInitializationMode must return fmi2Error.
INVALID = {
    "controller": {
        "r_u": [-1.0, 0.0], "Ts": [0.0, -2e-4, NAN, 1e4], "mode": [7, -1, 4], "design": [2],
        "q_pos": [-1.0], "q_vel": [-1.0], "reset_band": [0.0, 1.5], "switch_time": [-1.0],
        "ramp_time": [-1.0], "q_int": [NAN, INF], "a21": [NAN, -INF], "xm0_pos": [NAN],
        "u_max": [-5.0, NAN, -INF], "anti_windup": [2, -1], "travel": [-1e-3, NAN, -INF],
        "du_max": [-1.0, NAN, -INF],
    },
    "plant": {"a21": [NAN, INF], "b2": [NAN], "x0_pos": [INF, NAN], "x0_vel": [-INF],
              "u_max": [-1.0, NAN], "travel": [-1e-3, NAN, -INF], "delay": [-1, 1001],
              "force_model": [2, -1], "res_pos": [-1e-9, INF], "gap": [0.0, INF], "F_bias": [-1.0]},
    "generic": {},
}


def _domain(fmu, var):
    dom = VALID[fmu.kind].get(var.name)
    if dom is None:
        return ("set", [var.start])
    if dom[0] == "rel":
        a, b = var.start * dom[1], var.start * dom[2]
        return ("lin", min(a, b), max(a, b))
    return dom


def validity(fmu, var, value):
    """True (valid), False (known invalid) or None (unknown) for a parameter value."""
    if value is None:
        return None
    if var.type == "Real" and not finite(value) and not (var.name in LIMITS and value == INF):
        return False
    if any(same(value, bad) for bad in INVALID[fmu.kind].get(var.name, [])):
        return False
    dom = _domain(fmu, var)
    if dom[0] == "set":
        return True if any(same(value, v) for v in dom[1]) else None
    lo, hi = dom[1], dom[2]
    return True if lo <= value <= hi else None


# ---------------------------------------------------------------------------------------------
# The judge
# ---------------------------------------------------------------------------------------------

@dataclass
class Expect:
    """What the judge expects of one call."""
    statuses: tuple = None               # allowed results (status ints, "null"/"nonnull", None); None: unchecked
    kind: str = "legal"                  # legal | illegal | badarg | refusal | unsupported | nullcomp | either
    reason: str = ""
    log: str = None                      # "illegal": a message naming function and state; "any"
    on: dict = field(default_factory=dict)   # result -> transition(res)
    value: object = None                 # expected returned value (status getters, version)

    @property
    def checked(self):
        return self.statuses is not None


@dataclass
class Model:
    phase: str = S_START
    epoch: int = 0
    t_start: float = None                # startTime of fmi2SetupExperiment (None: not called)
    t_next: float = 0.0                  # expected next communication point
    x: list = None                       # plant state (None: unknown)
    wild: bool = False                   # model outputs no longer predictable (finite or refused)


class Judge:
    """The contract as a state machine; fed the actual results it follows the FMU."""

    def __init__(self, fmu):
        self.fmu = fmu
        self.m = Model()
        self.know = {0: {}}              # epoch -> {(type, vr): value}; shared by snapshots of an epoch
        self.next_epoch = 1
        self.slots = {}                  # slot -> Model snapshot | "unknown" | None (NULL)
        self.blobs = {}                  # blob -> Model snapshot | "unknown" | None (missing)
        self.sized = {}                  # slot -> fmi2SerializedFMUstateSize succeeded
        self.compared = 0                # returned values compared with a known value

    # ---- knowledge of values ----------------------------------------------------------------
    @property
    def values(self):
        return self.know[self.m.epoch]

    def _new_epoch(self, values):
        e = self.next_epoch
        self.next_epoch += 1
        self.know[e] = values
        self.m.epoch = e

    def _start_values(self):
        return {(v.type, v.vr): v.start for v in self.fmu.variables
                if v.start is not None and v.causality not in ("output", "calculatedParameter")}

    def _invalidate(self, drop):
        """New epoch without the keys for which drop(key) is true."""
        self._new_epoch({k: v for k, v in self.values.items() if not drop(k)})

    def value_of(self, name):
        v = self.fmu.by_name.get(name)
        return None if v is None else self.values.get((v.type, v.vr))

    # ---- transitions --------------------------------------------------------------------------
    def _to(self, phase):
        def go(res=None):
            self.m.phase = phase
        return go

    def _to_error(self, res=None):
        if self.m.phase in ALIVE:
            self.m.phase = S_ERR
            self._new_epoch({})

    def _unsync(self):
        self.m.phase = S_UNSYNCED
        self._new_epoch({})

    def _fresh(self):
        self.m = Model(phase=S_INST)
        self._new_epoch(self._start_values())

    def _restore(self, snap):
        self.m = copy.deepcopy(snap)

    def snapshot(self):
        if self.m.phase in (S_UNSYNCED, S_FATAL):
            return "unknown"
        return copy.deepcopy(self.m)

    # ---- expectations -------------------------------------------------------------------------
    def expect(self, call):
        f = call["f"]
        m = self.m
        if f == "GetVersion":
            return Expect((None,), value="2.0")
        if f == "GetTypesPlatform":
            return Expect((None,), value="default")
        if f == "Instantiate":
            bad = self.instantiate_problem(call)
            if bad:
                return Expect(("null",), "badarg", bad,
                              log="any" if call.get("callbacks", "full") == "full" else None)
            return Expect(("nonnull",), on={"nonnull": lambda res: self._fresh()})
        if f == "FreeInstance":
            if call.get("null") or m.phase == S_START:
                return Expect((None,), reason="FreeInstance(NULL) is a no-op")
            return Expect((None,), on={None: self._freed})
        if call.get("null") or m.phase == S_START:
            return Expect((ERROR,), "nullcomp", "NULL component", on={ERROR: lambda res: None})
        if m.phase in (S_UNSYNCED, S_FATAL):
            return Expect(None, reason=f"judge not in sync ({m.phase})")
        if m.phase not in ALLOWED[f]:
            return Expect((ERROR,), "illegal", f"fmi2{f} is illegal in {m.phase}", log="illegal",
                          on={ERROR: self._to_error})
        if f in UNSUPPORTED:
            return Expect((ERROR,), "unsupported", f"fmi2{f} is not provided", on={ERROR: self._to_error})
        return getattr(self, "_x_" + f)(call)

    def _freed(self, res=None):
        self.m = Model(phase=S_START, epoch=self.m.epoch)
        self.slots, self.sized = {}, {}

    def instantiate_problem(self, call):
        if int(call.get("type", 1)) != 1:
            return "fmuType is not fmi2CoSimulation"
        if call.get("guid", "@right") != "@right":
            return f"GUID {call.get('guid')}"
        if call.get("callbacks", "full") == "null":
            return "callbacks NULL"
        if call.get("callbacks", "full") == "nologger":
            return "logger NULL"
        res = call.get("resources", "@right")
        if self.fmu.flavour == "python" and res not in ("@right", "@right_slash", "@escaped"):
            return f"resource location {res} is not the FMU's resources folder"
        return None

    def _ok(self, on_ok=None, **kw):
        on = {OK: on_ok or (lambda res: None), ERROR: self._to_error}
        return Expect((OK,), on=on, **kw)

    def _err(self, kind, reason, log=None):
        return Expect((ERROR,), kind, reason, log=log, on={ERROR: self._to_error})

    def _x_SetDebugLogging(self, call):
        return self._ok()

    def _x_SetupExperiment(self, call):
        def go(res):
            self.m.t_start = float(call.get("start", 0.0))
        return self._ok(go)

    def _x_EnterInitializationMode(self, call):
        def go(res):
            self.m.phase = S_INIT
            self._invalidate(self._computed)
        return self._ok(go)

    def _computed(self, key):
        v = self.fmu.by_key.get(key)
        return v is not None and v.causality in ("output", "calculatedParameter")

    def _bad_noise(self):
        """A plant's measurement-noise inputs that are not finite: y = x + n cannot be formed,
        so initialization (and the initial outputs) are refused."""
        if self.fmu.kind != "plant":
            return []
        bad = []
        for v in self.fmu.variables:
            if v.causality == "input" and (v.name in ("n_pos", "n_vel") or v.name.startswith("n[")):
                value = self.values.get((v.type, v.vr))
                if value is not None and not finite(value):
                    bad.append(v.name)
        return bad

    def _x_ExitInitializationMode(self, call):
        verdicts = []
        for v in self.fmu.variables:
            if v.causality == "parameter":
                ok = validity(self.fmu, v, self.values.get((v.type, v.vr)))
                verdicts.append((ok, v))
        bad = [v.name for ok, v in verdicts if ok is False] + self._bad_noise()
        if self.fmu.kind == "plant":
            # across parameters (rules.py's "within"): the start within the stops
            x0, travel = self.value_of("x0_pos"), self.value_of("travel")
            if (isinstance(x0, float) and isinstance(travel, float) and math.isfinite(x0)
                    and not math.isnan(travel) and not limit_off(travel) and abs(x0) > travel):
                bad.append("x0_pos")

        def go(res):
            m = self.m
            m.phase = S_STEP
            m.t_next = m.t_start if m.t_start is not None else 0.0
            m.wild = False
            m.x = None
            if self.fmu.kind == "plant":
                m.x = [self.value_of("x0_pos"), self.value_of("x0_vel")]
            self._invalidate(self._computed)
        if bad:
            return self._err("refusal", f"invalid parameter(s) or input(s) {', '.join(bad)}")
        unknown = [v.name for ok, v in verdicts if ok is None]
        if unknown:
            return Expect((OK, ERROR), "either", f"validity unknown: {', '.join(unknown)}",
                          on={OK: go, ERROR: self._to_error})
        return self._ok(go)

    def _x_Terminate(self, call):
        return self._ok(self._to(S_TERM))

    def _x_Reset(self, call):
        return self._ok(lambda res: self._fresh())

    def _bad_vrs(self, call, type_):
        for vr in call.get("vrs", []):
            if (type_, vr) not in self.fmu.by_key:
                return vr
        return None

    def _get(self, call, type_):
        bad = self._bad_vrs(call, type_)
        if bad is not None:
            return self._err("badarg", f"{bad} is not the value reference of a {type_}")
        return self._ok(lambda res: None)

    def _x_GetReal(self, call):
        bad = self._bad_vrs(call, "Real")
        computed = [vr for vr in call.get("vrs", []) if bad is None and
                    self.fmu.by_key[("Real", vr)].causality in ("output", "calculatedParameter")]
        if bad is None and computed and self.m.phase == S_INIT:
            # initial unknowns: computed from the current parameters, refused if one is invalid
            verdicts = [(validity(self.fmu, v, self.values.get((v.type, v.vr))), v)
                        for v in self.fmu.variables if v.causality == "parameter"]
            wrong = [v.name for ok, v in verdicts if ok is False] + self._bad_noise()
            if wrong:
                return self._err("refusal", f"invalid parameter(s) or input(s) {', '.join(wrong)}")
            if any(ok is None for ok, _ in verdicts):
                return Expect((OK, ERROR), "either", "validity unknown",
                              on={OK: lambda res: None, ERROR: self._to_error})
        return self._get(call, "Real")

    def _x_GetInteger(self, call):
        return self._get(call, "Integer")

    def _x_GetBoolean(self, call):
        return self._get(call, "Boolean")

    def _x_GetString(self, call):
        return self._get(call, "String")

    def _set(self, call, type_):
        bad = self._bad_vrs(call, type_)
        if bad is not None:
            return self._err("badarg", f"{bad} is not the value reference of a {type_}")
        phase = self.m.phase
        for vr in call.get("vrs", []):
            v = self.fmu.by_key[(type_, vr)]
            if v.causality in ("output", "calculatedParameter", "independent", "local"):
                return self._err("badarg", f"{v.name} is {v.causality}: it cannot be set")
            if v.causality == "parameter" and v.variability != "tunable" and phase == S_STEP:
                return self._err("badarg", f"{v.name} is a fixed parameter: set only before "
                                 "initialization ends")
        keys = [(type_, vr) for vr in call.get("vrs", [])]
        vals = call.get("values", [])

        def go(res):
            if not keys:
                return
            new = dict(self.values)
            for key, value in zip(keys, vals):
                new[key] = value
            if self.m.phase == S_STEP:        # outputs that depend on these inputs
                for out, deps in self.fmu.output_deps.items():
                    if deps is None or deps & set(keys):
                        new.pop(out, None)
            else:
                for key in list(new):
                    if self._computed(key):
                        del new[key]
            self._new_epoch(new)
        return self._ok(go)

    def _x_SetReal(self, call):
        return self._set(call, "Real")

    def _x_SetInteger(self, call):
        return self._set(call, "Integer")

    def _x_SetBoolean(self, call):
        return self._set(call, "Boolean")

    def _x_SetString(self, call):
        return self._set(call, "String")

    # ---- FMU state --------------------------------------------------------------------------
    def _x_GetFMUstate(self, call):
        slot = call["slot"]

        def go(res):
            self.slots[slot] = self.snapshot()
            self.sized.pop(slot, None)
        return self._ok(go)

    def _x_SetFMUstate(self, call):
        snap = self.slots.get(call.get("slot"))
        if snap is None:
            return self._err("badarg", "fmi2SetFMUstate of a NULL state")
        if snap == "unknown":
            return Expect((OK, ERROR), "either", "state of unknown content",
                          on={OK: lambda res: self._unsync(), ERROR: self._to_error})
        return self._ok(lambda res: self._restore(snap))

    def _x_FreeFMUstate(self, call):
        slot = call["slot"]

        def go(res):
            self.slots[slot] = None
            self.sized.pop(slot, None)
        return self._ok(go)

    def _x_SerializedFMUstateSize(self, call):
        slot = call["slot"]
        if self.slots.get(slot) is None:
            return self._err("badarg", "size of a NULL state")

        def go(res):
            self.sized[slot] = True
        return self._ok(go)

    def _x_SerializeFMUstate(self, call):
        slot, blob = call["slot"], call["blob"]
        snap = self.slots.get(slot)
        if snap is None:
            return self._err("badarg", "serialize a NULL state")
        if not self.sized.get(slot):
            return self._err("badarg", "buffer of size 0 (no fmi2SerializedFMUstateSize before)")
        if call.get("shrink", 0) > 0:
            return self._err("badarg", f"buffer {call['shrink']} bytes short")

        def go(res):
            self.blobs[blob] = snap
        return self._ok(go)

    def _x_DeSerializeFMUstate(self, call):
        src, slot = call["src"], call["slot"]
        content = None
        if "blob" in src and not src.get("tamper"):
            content = self.blobs.get(src["blob"])
        if content is None:
            what = "tampered" if src.get("tamper") else (
                "missing" if "blob" in src else "foreign or garbage")
            return self._err("badarg", f"bytes that are not a state of this FMU ({what})", log="any")

        def go(res):
            self.slots[slot] = content
            self.sized.pop(slot, None)
        if content == "unknown":
            return Expect((OK, ERROR), "either", "bytes of unknown content",
                          on={OK: go, ERROR: self._to_error})
        return self._ok(go)

    # ---- stepping -----------------------------------------------------------------------------
    def _inputs(self):
        return {v.name: self.values.get((v.type, v.vr)) for v in self.fmu.of("input")}

    def _x_DoStep(self, call):
        m = self.m
        t, h = float(call["t"]), float(call["h"])
        if not math.isfinite(t):
            return self._err("badarg", f"currentCommunicationPoint {t!r} is not finite")
        if not (math.isfinite(h) and h > 0):
            return self._err("badarg", f"communicationStepSize {h!r} is not finite and > 0")
        if abs(t - m.t_next) > 1e-9 * (h + abs(t)):
            return self._err("badarg", f"currentCommunicationPoint {t!r}, expected {m.t_next!r}")
        ts = self.value_of("Ts")
        if ts is not None and isinstance(ts, float) and h / ts > 1e6:
            return self._err("refusal", f"h / Ts = {h / ts:g} > 1e6 samples")
        inputs = self._inputs()
        if any(v is None for v in inputs.values()):
            return Expect((OK, ERROR), "either", "inputs unknown",
                          on={OK: self._stepped(t, h, None, wild=True), ERROR: self._to_error})
        bad = [k for k, v in inputs.items() if isinstance(v, float) and not math.isfinite(v)]
        if bad:
            return self._err("refusal", f"non-finite input(s) {', '.join(bad)}")
        if self.fmu.kind == "plant":
            return self._plant_step(t, h, inputs)
        big = max((abs(v) for v in inputs.values() if isinstance(v, float)), default=0.0)
        if m.wild or big > 1e200 or self.fmu.kind == "generic":
            why = "outputs not predictable" if m.wild else (
                f"input of magnitude {big:g}" if big > 1e200 else "generic FMU")
            return Expect((OK, ERROR), "either", f"{why}: fmi2OK with finite outputs, or fmi2Error",
                          on={OK: self._stepped(t, h, None, wild=m.wild or big > 1e200 or
                                                 self.fmu.kind == "generic"),
                              ERROR: self._to_error})
        return self._ok(self._stepped(t, h, None))

    def _stepped(self, t, h, x, wild=False):
        def go(res):
            m = self.m
            m.t_next = t + h
            m.x = x
            m.wild = wild
            self._invalidate(lambda key: key in self.fmu.output_deps)
        return go

    def _plant_step(self, t, h, inputs):
        m = self.m
        A = np.array([[self.value_of("a11"), self.value_of("a12")],
                      [self.value_of("a21"), self.value_of("a22")]], dtype=float)
        B = np.array([self.value_of("b1"), self.value_of("b2")], dtype=float)
        u_max = self.value_of("u_max")
        u = inputs["u"] if u_max is None or limit_off(u_max) or not math.isfinite(inputs["u"]) \
            else min(max(inputs["u"], -u_max), u_max)
        w = u + inputs["d"]
        noise = np.array([inputs["n_pos"], inputs["n_vel"]])
        either = lambda why, x=None: Expect(  # noqa: E731
            (OK, ERROR), "either", why,
            on={OK: self._stepped(t, h, x, wild=x is None), ERROR: self._to_error})
        if m.x is None or m.wild:
            return either("plant state unknown")
        x = np.array(m.x, dtype=float)
        lam = float(np.max(np.linalg.eigvals(A).real))
        if not math.isfinite(w):
            return self._err("refusal", f"u + d = {w!r} is not finite")
        if lam * h > 600:
            if not np.any(x) and w == 0.0:
                return either("exp(A h) overflows but state and input are exactly 0")
            scale = float(np.max(np.abs(x))) + abs(w) * float(np.max(np.abs(B))) / max(lam, 1e-300)
            if lam * h + math.log(scale) > 712:
                return self._err("refusal", f"state overflows: |x| ~ exp({lam * h + math.log(scale):.0f})")
            return either("state near overflow")
        from scipy.linalg import expm
        M = np.zeros((3, 3))
        M[:2, :2], M[:2, 2] = A * h, B * h
        with np.errstate(all="ignore"):
            E = expm(M)
            xn = E[:2, :2] @ x + E[:2, 2] * w
            y = xn + noise
        if not np.all(np.isfinite(xn)):
            return self._err("refusal", "state not finite after the step")
        travel = self.value_of("travel")
        if travel is not None and not limit_off(travel) and math.isfinite(travel) and abs(xn[0]) >= travel:
            # a hard stop: at +-travel and at rest there (x_vel = dx/dt - a11 x = -a11 x)
            pos = math.copysign(travel, xn[0])
            xn = np.array([pos, -A[0, 0] * pos / A[0, 1]]) if A[0, 1] != 0 else np.array([pos, xn[1]])
            y = xn + noise
        if np.max(np.abs(xn)) > 1e300 or not np.all(np.isfinite(y)) or np.max(np.abs(y)) > 1e300:
            return either("state near overflow", [float(v) for v in xn])
        return self._ok(self._stepped(t, h, [float(v) for v in xn]))

    def _status(self, call, supported):
        kind = int(call["kind"])
        if kind == supported[0]:
            return Expect((OK,), value=supported[1], on={OK: lambda res: None, ERROR: self._to_error})
        return Expect((DISCARD,), reason=f"status kind {kind} not supported", on={DISCARD: lambda res: None})

    def _x_GetStatus(self, call):
        return self._status(call, (None, None))

    def _x_GetRealStatus(self, call):
        return self._status(call, (K_LAST_TIME, ("time", self.m.t_next)))

    def _x_GetIntegerStatus(self, call):
        return self._status(call, (None, None))

    def _x_GetBooleanStatus(self, call):
        return self._status(call, (K_TERMINATED, 0))

    def _x_GetStringStatus(self, call):
        return self._status(call, (None, None))

    # ---- following the FMU --------------------------------------------------------------------
    def advance(self, call, exp, res):
        """Check the result ``res`` of ``call`` against ``exp``; update the model; return mismatches
        as (category, text) pairs."""
        f = call["f"]
        out = []
        phase = self.m.phase
        if "child_error" in res:
            self._unsync_if_alive()
            return [(RUNNER, res["child_error"])]
        actual = self._actual(f, res)
        if f == "Instantiate":              # the child forgets its FMU states (and, after an
            self.slots, self.sized = {}, {}  # unexpected non-NULL instance, leaks that one)
            if self.m.phase != S_START:
                self.m = Model(phase=S_START, epoch=self.m.epoch)
        matched = exp.checked and actual in exp.statuses
        if matched:
            tr = exp.on.get(actual)
            if tr is not None:
                tr(res)
            out += self._check_values(call, exp, res, phase)
            out += self._check_logs(call, exp, res, phase)
        elif exp.checked:
            out.append(self._classify(exp, actual))
            self._resync(call, exp, res, actual)
        else:
            self._follow_unchecked(call, res, actual)
        out += self._slot_bookkeeping(call, exp, res, actual, matched)
        if res.get("overflow"):
            out.append((WRONG_VALUE, f"fmi2SerializeFMUstate wrote at least {res['overflow']} byte(s) "
                        f"past the end of the {res.get('len')}-byte buffer it was given"))
        return out

    def _slot_bookkeeping(self, call, exp, res, actual, matched):
        """FMU states and blobs follow what the child reports, in sync or not."""
        f = call["f"]
        out = []
        if call.get("null") and f != "DeSerializeFMUstate" and f != "GetFMUstate":
            return out
        if f in ("GetFMUstate", "DeSerializeFMUstate"):
            slot = call["slot"]
            if res.get("slot_null"):
                if actual == OK and matched and not call.get("null"):
                    out.append((WRONG_VALUE, f"fmi2{f} returned fmi2OK and a NULL FMU state"))
                self.slots[slot] = None
            elif not ((matched or not exp.checked) and actual == OK):
                self.slots[slot] = "unknown"
        elif f == "FreeFMUstate" and actual == OK:
            if matched and res.get("slot_null") is False and self.slots.get(call["slot"]) is not None:
                out.append((WRONG_VALUE, "fmi2FreeFMUstate returned fmi2OK without setting the "
                            "state to NULL"))
            self.slots[call["slot"]] = None
            self.sized.pop(call["slot"], None)
        elif f == "SerializeFMUstate" and actual != OK:
            self.blobs[call["blob"]] = None
        return out

    def _unsync_if_alive(self):
        if self.m.phase not in (S_START,):
            self._unsync()

    @staticmethod
    def _actual(f, res):
        if f == "Instantiate":
            return "null" if res.get("null") else "nonnull"
        return res.get("st")

    def _classify(self, exp, actual):
        expected = " or ".join(sname(s) if s not in ("null", "nonnull") else s for s in exp.statuses)
        text = f"expected {expected} ({exp.kind}: {exp.reason or 'legal'}), got {sname(actual)}"
        if exp.statuses == ("null",) and actual == "nonnull":
            return ILLEGAL_ACCEPTED, text
        if exp.statuses == ("nonnull",) and actual == "null":
            return LEGAL_REFUSED, text
        if exp.statuses == (ERROR,) and actual in (OK, WARNING, DISCARD):
            return ILLEGAL_ACCEPTED, text
        if OK in exp.statuses and actual == ERROR:
            return LEGAL_REFUSED, text
        return WRONG_STATUS, text

    def _resync(self, call, exp, res, actual):
        f = call["f"]
        m = self.m
        if f == "Instantiate":
            if actual == "nonnull":
                self._fresh()
            return
        if call.get("null") or m.phase == S_START:
            return                             # a NULL-component call did nothing to the instance
        if actual == FATAL:
            m.phase = S_FATAL
            self._new_epoch({})
            return
        if actual == ERROR:
            self._to_error()
            return
        if actual in (OK, WARNING) and OK in exp.statuses:
            tr = exp.on.get(OK)                 # a warning instead of OK: take it as OK
            if tr:
                tr(res)
            return
        if f in PURE:
            if f == "SerializeFMUstate":
                self.blobs[call["blob"]] = "unknown"
            return                              # assume it changed nothing
        if f == "DoStep" and actual in (OK, WARNING) and finite(call["t"]) and finite(call["h"]) \
                and call["h"] > 0:
            self._stepped(float(call["t"]), float(call["h"]), None, wild=True)(res)
            return
        self._unsync()

    def _follow_unchecked(self, call, res, actual):
        f = call["f"]
        if f == "FreeInstance" and not call.get("null"):
            self._freed()
        elif f == "Reset" and actual == OK and self.m.phase == S_UNSYNCED:
            self._fresh()
        elif f == "SetFMUstate" and actual == OK and self.m.phase == S_UNSYNCED:
            snap = self.slots.get(call.get("slot"))
            if isinstance(snap, Model):
                self._restore(snap)
        elif f == "GetFMUstate" and actual == OK:
            self.slots[call["slot"]] = "unknown"
        elif f == "SerializeFMUstate" and actual == OK:
            snap = self.slots.get(call["slot"])
            self.blobs[call["blob"]] = snap if snap is not None else "unknown"
        elif f == "DeSerializeFMUstate" and actual == OK:
            src = call["src"]
            good = self.blobs.get(src["blob"]) if "blob" in src and not src.get("tamper") else None
            self.slots[call["slot"]] = good if good is not None else "unknown"

    # ---- checks of returned values and log messages -----------------------------------------
    def _check_values(self, call, exp, res, phase):
        f = call["f"]
        out = []
        if f in ("GetVersion", "GetTypesPlatform"):
            if res.get("value") != exp.value:
                out.append((WRONG_VALUE, f"fmi2{f} returned {res.get('value')!r}, expected {exp.value!r}"))
            return out
        if res.get("st") not in (OK, WARNING) or phase not in (S_INIT, S_STEP, S_TERM):
            return out
        if f in ("GetReal", "GetInteger", "GetBoolean", "GetString"):
            type_ = f[3:]
            for vr, value in zip(call.get("vrs", []), res.get("values", [])):
                key = (type_, vr)
                var = self.fmu.by_key[key]
                known = self.values.get(key)
                if type_ == "Real" and not finite(value) and not (known is not None and same(known, value)):
                    out.append((NONFINITE, f"{var.name} ({var.causality}) = {value!r} in {phase}"))
                    continue
                if type_ == "Boolean" and value not in (0, 1):
                    out.append((WRONG_VALUE, f"{var.name} = {value} is not fmi2True/fmi2False"))
                    continue
                if known is not None:
                    self.compared += 1
                if known is not None and not same(known, value):
                    out.append((WRONG_VALUE, f"{var.name} ({var.causality}) = {value!r}, "
                                f"expected {known!r} (set, start or seen before, unchanged since)"))
                elif known is None:
                    self.values[key] = value
        elif f in ("GetRealStatus", "GetBooleanStatus") and exp.value is not None:
            value = res.get("value")
            if isinstance(exp.value, tuple):            # ("time", t)
                t = exp.value[1]
                if not finite(value):
                    out.append((NONFINITE, f"fmi2LastSuccessfulTime = {value!r}"))
                elif abs(value - t) > 1e-9 * (abs(t) + 1e-300) and abs(value - t) > 1e-15:
                    out.append((WRONG_VALUE, f"fmi2LastSuccessfulTime = {value!r}, expected {t!r}"))
            elif value != exp.value:
                out.append((WRONG_VALUE, f"fmi2Terminated = {value!r}, expected fmi2False"))
        return out

    def _check_logs(self, call, exp, res, phase):
        if exp.log is None:
            return []
        logs = res.get("logs", [])
        if exp.log == "any":
            return [] if logs else [(MISSING_LOG, f"no log message ({exp.reason})")]
        fn = "fmi2" + call["f"].lower()
        words = STATE_WORDS.get(phase, ())
        for rec in logs:
            text = "".join(ch for ch in (rec.get("msg") or "").lower() if ch.isalnum())
            if fn in text and any(w in text for w in words):
                return []
        return [(MISSING_LOG, f"no log message naming fmi2{call['f']} and the state {phase}")]

    # ---- for the generator: the result the judge expects ------------------------------------
    def synthesize(self, call, exp):
        f = call["f"]
        st = exp.statuses[0] if exp.checked else OK
        if f == "Instantiate":
            return {"null": st == "null", "logs": []}
        res = {"st": st, "logs": []}
        if f in ("GetReal", "GetInteger", "GetBoolean", "GetString"):
            res["values"] = [self.values.get((f[3:], vr), 0) for vr in call.get("vrs", [])]
        if f in ("GetFMUstate", "DeSerializeFMUstate"):
            res["slot_null"] = st != OK
        if f == "FreeFMUstate":
            res["slot_null"] = True
        return res


# ---------------------------------------------------------------------------------------------
# Judging runs
# ---------------------------------------------------------------------------------------------

@dataclass
class Mismatch:
    """One mismatch found by the judge (written out by report.describe)."""
    fmu: str
    seq: tuple
    call: int
    category: str
    text: str
    calls: list
    result: dict = None
    phase: str = None


def judge_run(fmu, seq, run, report):
    """Replay the judge over one sequence's actual results, adding mismatches to ``report`` (at
    most one per call and category)."""
    judge = Judge(fmu)
    report.sequences += 1
    calls = seq.calls
    for i, res in enumerate(run.results):
        call = calls[i]
        phase = judge.m.phase if not call.get("null") else "NULL component"
        exp = judge.expect(call)
        report.calls += 1
        report.coverage[(call["f"], phase)] += 1
        if exp.checked:
            report.checked += 1
            report.kinds[exp.kind] += 1
        found = {}
        for cat, text in judge.advance(call, exp, res):
            found.setdefault(cat, []).append(text)
        for cat, texts in found.items():
            text = "; ".join(texts[:4]) + (f"; and {len(texts) - 4} more" if len(texts) > 4 else "")
            report.add(Mismatch(fmu.name, seq.id, i, cat, text, calls, res, phase))
    report.compared += judge.compared
    if run.fault:
        fault = run.fault
        cat = {"crash": CRASHES, "exit crash": CRASHES, "hang": HANGS, "exit hang": HANGS}.get(
            fault["kind"], RUNNER)
        i = fault["call"]
        where = "at exit, after the last call" if fault["kind"].startswith("exit") else "during this call"
        text = f"{fault['kind']} ({fault['how']}) {where}"
        if fault.get("batch_position"):
            text += f" (after {fault['batch_position']} other sequence(s) in the same process)"
        tail = fault.get("stderr", "").strip().splitlines()[-3:]
        if tail:
            text += "; stderr: " + " | ".join(tail)[:400]
        report.calls += 1 if i < len(calls) and not fault["kind"].startswith("exit") else 0
        report.add(Mismatch(fmu.name, seq.id, i, cat, text, calls, None,
                            judge.m.phase if i < len(calls) else "exit"))
