"""FMI 3.0 co-simulation: the judge (:class:`Judge3`, :func:`judge_run3`) and the generator
(:func:`generate3`) of the fuzz test, beside FMI 2.0's judge.py and generator.py (the runner's
child is runner3.py; report.fuzz picks these for an FMU with fmiVersion="3.0").

The judge models fmi3_states.h: :data:`MASKS` (the states each function may be called in; the
states reachable by a co-simulation instance: Instantiated, Initialization Mode, Event Mode,
Step Mode, Terminated, error). A call outside its mask: fmi3Error, a log line
"<function>: not allowed in state <state>" naming the judge's state (so the FMU's view of its
state is checked against the model), and the error state. Inside the mask the judge decides
argument errors (value references and types, nValues, causality, fixed parameters after
initialization, time, the Clock `sample` of the controller: not a tick, deactivation, step
past a tick not activated, fmi3EnterStepMode with the Clock active; communication point, step
size, stopTime, startTime; NULL and corrupted/truncated serialized states, foreign-mode states)
and values that are known (time, lastSuccessfulTime, parameters at start, inputs set,
nextEventTime = the next tick t0 + j Ts, the interval Ts and its qualifier, the Clock's
activation). Every non-OK status must come with a log message when logging is on, none at all
when it is off; with an unperturbed model (no parameter set, inputs finite and moderate) every
Float64 read is finite and the model's own refusals are mismatches; perturbed, fmi3Error (with a
log) or fmi3OK are both accepted. After an unexpected outcome the judge follows the FMU's
status (error state after fmi3Error) and stops judging values until fmi3Reset/FreeInstance.
"""

import copy
import math
from collections import Counter

import numpy as np

from .judge import (CRASHES, HANGS, ILLEGAL_ACCEPTED, LEGAL_REFUSED, MISSING_LOG, NONFINITE,
                    RUNNER, WRONG_STATUS, WRONG_VALUE, Mismatch)
from .generator import Sequence

OK, ERROR = 0, 3
START, INST, INIT, EVENT, STEP, TERM, ERR, LOST = ("start", "Instantiated", "Initialization Mode",
                                                   "Event Mode", "Step Mode", "Terminated", "error",
                                                   "unsynced")
ALIVE = (INST, INIT, EVENT, STEP, TERM, ERR)
ALL = set(ALIVE)
GET = {INST, INIT, EVENT, STEP, TERM, ERR}
SET = {INST, INIT, EVENT, STEP}
MASKS = {
    "fmi3SetDebugLogging": ALL, "fmi3Reset": ALL,
    "fmi3EnterInitializationMode": {INST}, "fmi3ExitInitializationMode": {INIT},
    "fmi3EnterEventMode": {STEP}, "fmi3Terminate": {EVENT, STEP},
    "fmi3GetFloat64": GET, "fmi3GetInt32": GET, "fmi3GetBoolean": GET,
    "fmi3SetFloat64": SET, "fmi3SetInt32": SET, "fmi3SetBoolean": SET,
    "fmi3GetFMUState": ALL, "fmi3SetFMUState": ALL, "fmi3FreeFMUState": ALL,
    "fmi3SerializedFMUStateSize": ALL, "fmi3SerializeFMUState": ALL, "fmi3DeserializeFMUState": ALL,
    "fmi3GetClock": {EVENT}, "fmi3SetClock": {EVENT}, "fmi3GetIntervalDecimal": {INIT, EVENT},
    "fmi3UpdateDiscreteStates": {EVENT}, "fmi3EnterStepMode": {EVENT}, "fmi3DoStep": {STEP},
}
ALL_FUNCTIONS3 = sorted(set(MASKS) | {"fmi3InstantiateCoSimulation", "fmi3FreeInstance"})
SCALE = {"r": 1e-3, "y_pos": 1e-3, "y_vel": 1e-2, "u": 1.0, "d": 1.0, "n_pos": 1e-9, "n_vel": 1e-9}


def start_of(var):
    """A variable's start value as a number (FmuInfo converts FMI 2.0's types only)."""
    s = var.start
    if s is None or not isinstance(s, str):
        return s
    if var.type == "Boolean":
        return s in ("true", "1")
    return int(s) if var.type in ("Int32", "Integer") else float(s)


class Model:
    """What the judge knows of one instance (the FMU-state part is copied into snapshots)."""

    def __init__(self, fmu):
        self.state = START
        self.event = False
        self.logging = True
        self.stop = None
        self.interval = None               # the interval last reported (instance field)
        self.reset(fmu)

    def reset(self, fmu):
        self.t = 0.0
        self.t0 = 0.0
        self.j = 0
        self.active = False
        self.wild = False
        self.initialized = False
        self.values = {}                   # vr -> value set (inputs, parameters)
        self.ts = start_of(fmu.by_name["Ts"]) if "Ts" in fmu.by_name else None

    def snap(self):
        return {k: copy.copy(getattr(self, k)) for k in
                ("state", "t", "t0", "j", "active", "wild", "initialized", "values", "ts")}

    def restore(self, s):
        for k, v in s.items():
            setattr(self, k, copy.copy(v))

    @property
    def tick(self):
        return self.t0 + self.j * self.ts


class Judge3:
    def __init__(self, fmu):
        self.fmu = fmu
        self.m = Model(fmu)
        self.clock = fmu.by_name["sample"].vr if "sample" in fmu.by_name else None
        self.time_vr = fmu.by_name["time"].vr
        self.slots, self.blobs = {}, {}
        self.size = None
        self.compared = 0                  # values checked against the model

    # ---- expectations: ("ok" | "err" | "any", reason) ------------------------------------------
    def expect(self, c):
        f, m = c["f"], self.m
        if f == "fmi3InstantiateCoSimulation":
            return ("ok" if c["token"] == "@right" else "null", "token")
        if f == "fmi3FreeInstance":
            return ("ok", "")
        if c.get("null"):
            return ("err", "NULL instance")
        if m.state == LOST:
            return ("any", "unsynced")
        if m.state not in MASKS[f]:
            return ("err", "state")
        x = getattr(self, "_x_" + f[4:], None)
        return x(c) if x else ("ok", "")

    def _var(self, vr):
        for v in self.fmu.variables:
            if v.vr == vr and v.type != "Clock":
                return v
        return None

    def _x_EnterInitializationMode(self, c):
        start, stop = c["start"], c.get("stop")
        if not math.isfinite(start) or (stop is not None and not stop >= start):
            return ("err", "startTime/stopTime")
        return ("ok", "")

    def _x_ExitInitializationMode(self, c):
        return ("any", "perturbed") if self.m.wild else ("ok", "")

    def _x_EnterEventMode(self, c):
        return ("ok", "") if self.m.event else ("err", "eventModeUsed = false")

    def _x_EnterStepMode(self, c):
        return ("err", "Clock active") if self.m.active else ("ok", "")

    def _x_UpdateDiscreteStates(self, c):
        return ("any", "perturbed") if self.m.active and self.m.wild else ("ok", "")

    def _vr_problem(self, c, type_, setter):
        vrs = c["vrs"]
        if c.get("nv", len(vrs)) != len(vrs):
            return "nValues"
        for vr in vrs:
            if vr == self.time_vr:
                if setter:
                    return "time"
                if type_ == "Float64":
                    continue
            v = self._var(vr)
            if v is None or v.type != type_:
                return "value reference"
            if setter and v.causality not in ("input", "parameter"):
                return "computed"
            if setter and v.causality == "parameter" and self.m.state not in (INST, INIT):
                return "fixed parameter"
        return None

    def _get(self, c, type_):
        bad = self._vr_problem(c, type_, False)
        if bad:
            return ("err", bad)
        if self.m.wild and type_ == "Float64" and (
                self.m.state in (INST, INIT) or (self.m.state == EVENT and self.m.active)):
            return ("any", "perturbed")
        return ("ok", "")

    def _x_GetFloat64(self, c):
        return self._get(c, "Float64")

    def _x_GetInt32(self, c):
        return self._get(c, "Int32")

    def _x_GetBoolean(self, c):
        return self._get(c, "Boolean")

    def _set(self, c, type_):
        bad = self._vr_problem(c, type_, True)
        return ("err", bad) if bad else ("ok", "")

    def _x_SetFloat64(self, c):
        return self._set(c, "Float64")

    def _x_SetInt32(self, c):
        return self._set(c, "Int32")

    def _x_SetBoolean(self, c):
        return self._set(c, "Boolean")

    def _clock_vrs_bad(self, c):
        return self.clock is None or any(vr != self.clock for vr in c["vrs"])

    def _x_GetClock(self, c):
        return ("err", "not a Clock") if self._clock_vrs_bad(c) else ("ok", "")

    def _x_SetClock(self, c):
        m = self.m
        if self._clock_vrs_bad(c):
            return ("err", "not a Clock")
        for v in c["values"]:
            if not v:
                return ("err", "deactivation")
            if m.active:
                continue
            if m.wild:
                return ("any", "perturbed")
            off = abs(m.t - m.tick) / m.ts
            if off > 1e-5:
                return ("err", "not a tick")
            if off > 1e-7:
                return ("any", "near a tick")
        return ("ok", "")

    def _x_GetIntervalDecimal(self, c):
        if self._clock_vrs_bad(c):
            return ("err", "not a Clock")
        return ("any", "perturbed") if self.m.wild else ("ok", "")

    def _x_DoStep(self, c):
        m, t, h = self.m, c["t"], c["h"]
        if not math.isfinite(t) or not (h > 0) or not math.isfinite(h):
            return ("err", "t/h")
        if abs(t - m.t) > 1e-9 * (h + abs(t)):
            return ("err", "communication point")
        if m.stop is not None and t + h > m.stop + 1e-9 * (h + abs(m.stop)):
            return ("err", "stopTime")
        if m.wild:
            return ("any", "perturbed")
        if self.clock is not None:
            if m.event:
                d = (m.tick - (t + h)) / m.ts
                if d < -1e-5:
                    return ("err", "tick not activated")
                if d < 1e-5:
                    return ("any", "near a tick")
            elif h > 20 * m.ts:
                return ("any", "many samples")
        elif h > 1e-2:
            return ("any", "long step")
        return ("ok", "")

    def _x_SetFMUState(self, c):
        s = self.slots.get(c["slot"])
        if s is None:
            return ("err", "NULL state")
        if s["state"] == EVENT and not self.m.event:
            return ("err", "Event Mode state, eventModeUsed = false")
        return ("ok", "")

    def _x_SerializedFMUStateSize(self, c):
        return ("ok", "") if self.slots.get(c["slot"]) is not None else ("err", "NULL state")

    def _x_SerializeFMUState(self, c):
        if self.slots.get(c["slot"]) is None:
            return ("err", "NULL state")
        return ("err", "buffer too short") if c.get("short") else ("ok", "")

    def _x_DeserializeFMUState(self, c):
        b = self.blobs.get(c["blob"])
        if b is None or c.get("corrupt"):
            return ("err", "corrupted")
        return ("any", "perturbed") if b["wild"] else ("ok", "")

    # ---- the next state, after the actual status ---------------------------------------------
    def advance(self, c, exp, res):
        """Compare res with exp; update the model. Returns [(category, text)]."""
        out, f, m = [], c["f"], self.m
        kind, why = exp
        if "child_error" in res:
            return [(RUNNER, res["child_error"])]
        logs = res.get("logs") or []
        if f == "fmi3InstantiateCoSimulation":
            null = res.get("null_inst")
            if kind == "ok" and null:
                out.append((LEGAL_REFUSED, "fmi3InstantiateCoSimulation returned NULL"))
            if kind == "null" and not null:
                out.append((ILLEGAL_ACCEPTED, f"instance made with a {c['token']} token"))
            if null and c["logging"] and not logs:
                out.append((MISSING_LOG, "NULL instance without a log message"))
            if not c["logging"] and logs:
                out.append((WRONG_STATUS, "logMessage called with loggingOn = false"))
            if not null:
                m.__init__(self.fmu)
                m.state, m.event, m.logging = INST, bool(c["event"]), bool(c["logging"])
                self.slots = {}
            return out
        if f == "fmi3FreeInstance":
            if not c.get("null"):
                m.__init__(self.fmu)
                self.slots = {}
            return out
        st = res.get("st")
        null = c.get("null")
        logging = m.logging and not null
        if st != OK and logging and not logs:
            out.append((MISSING_LOG, f"{f} returned {st} without a log message"))
        if not m.logging and logs and not null and m.state != LOST:
            out.append((WRONG_STATUS, "logMessage called with logging off"))
        if kind == "err" and why == "state" and st == ERROR and logging:
            want = f"{f}: not allowed in state {m.state}"
            if not any(want in (r.get("msg") or "") for r in logs):
                out.append((MISSING_LOG, f"expected a log line '{want}', got "
                            f"{[r.get('msg') for r in logs][:2]}"))
        if st not in (OK, ERROR):
            out.append((WRONG_STATUS, f"{f} returned status {st}"))
        if null:
            if st != ERROR:
                out.append((ILLEGAL_ACCEPTED, f"{f} with a NULL instance returned {st}"))
            return out
        if f == "fmi3SetDebugLogging" and st == OK:
            m.logging = bool(c["on"])
        if m.state == LOST:
            if f == "fmi3Reset" and st == OK:
                self._reset()
            return out
        if kind == "err" and st == OK:
            out.append((ILLEGAL_ACCEPTED, f"{f} in {m.state} ({why}) returned fmi3OK"))
            m.state = LOST
            return out
        if kind == "ok" and st != OK:
            out.append((LEGAL_REFUSED, f"{f} in {m.state} refused: "
                        f"{[r.get('msg') for r in logs][:1]}"))
        if st != OK:
            self._after_error(c)
            return out
        out += self._apply(c, res, kind == "ok")
        return out

    def _after_error(self, c):
        m = self.m
        m.state = ERR
        if c["f"].startswith("fmi3Set") and "vrs" in c:     # set partly: what is unknown
            for vr in c["vrs"]:
                m.values.pop(vr, None)
            m.wild = True

    def _reset(self):
        m = self.m
        m.reset(self.fmu)
        m.state, m.stop, m.interval = INST, None, None

    def _apply(self, c, res, strict):
        out, f, m = [], c["f"], self.m
        if f == "fmi3Reset":
            self._reset()
        elif f == "fmi3EnterInitializationMode":
            m.state, m.t, m.t0, m.stop = INIT, c["start"], c["start"], c.get("stop")
        elif f == "fmi3ExitInitializationMode":
            m.state = EVENT if m.event else STEP
            m.initialized, m.active, m.j = True, False, 0
        elif f == "fmi3EnterEventMode":
            m.state = EVENT
        elif f == "fmi3EnterStepMode":
            m.state = STEP
        elif f == "fmi3Terminate":
            m.state = TERM
        elif f == "fmi3UpdateDiscreteStates":
            if m.active:
                m.j += 1
                m.active = False
            flags, nxt = res["flags"], res["next"]
            if any(flags[:4]):
                out.append((WRONG_VALUE, f"flags {flags}"))
            if self.clock is not None:
                if not flags[4] or (strict and not m.wild and not _close(nxt, m.tick)):
                    out.append((WRONG_VALUE, f"nextEventTime {flags[4]} {nxt!r}, expected {m.tick!r}"))
            elif flags[4]:
                out.append((WRONG_VALUE, "nextEventTimeDefined true for an FMU without Clocks"))
        elif f == "fmi3SetClock":
            if c["vrs"]:
                m.active = True
        elif f == "fmi3GetClock":
            if res["values"] != [m.active] * len(c["vrs"]):
                out.append((WRONG_VALUE, f"Clock {res['values']}, expected active = {m.active}"))
        elif f == "fmi3GetIntervalDecimal":
            if c["vrs"] and not m.wild:
                q = 1 if m.interval == m.ts else 2
                if res["values"][0] != m.ts or res["qualifiers"][0] != q:
                    out.append((WRONG_VALUE, f"interval {res['values']} {res['qualifiers']}, "
                                f"expected {m.ts} qualifier {q}"))
            if c["vrs"]:
                m.interval = res["values"][0]
        elif f == "fmi3DoStep":
            t, h = c["t"], c["h"]
            if res["last"] != t + h or any(res["flags"]):
                out.append((WRONG_VALUE, f"lastSuccessfulTime {res['last']!r} flags {res['flags']}"))
            m.t = t + h
            if self.clock is not None and not m.event and m.ts:
                while m.tick < t + h - 1e-6 * m.ts:
                    m.j += 1
        elif f in ("fmi3SetFloat64", "fmi3SetInt32", "fmi3SetBoolean"):
            for vr, v in zip(c["vrs"], c["values"]):
                var = self._var(vr)
                m.values[vr] = v
                if (var.causality == "parameter" and v != start_of(var)) or \
                        not _tame(v, SCALE.get(var.name, 1.0)):
                    m.wild = True
        elif f in ("fmi3GetFloat64", "fmi3GetInt32", "fmi3GetBoolean"):
            out += self._check_get(c, res)
        elif f == "fmi3GetFMUState":
            self.slots[c["slot"]] = m.snap()
        elif f == "fmi3SetFMUState":
            m.restore(self.slots[c["slot"]])
        elif f == "fmi3FreeFMUState":
            self.slots[c["slot"]] = None
        elif f == "fmi3SerializedFMUStateSize":
            # the native flavour's state is a struct: one size; the Python flavour's holds the
            # slave's JSON, whose length follows the values: any size beyond the headers
            if self.fmu.flavour == "native" and self.size is not None and res["size"] != self.size:
                out.append((WRONG_VALUE, f"size {res['size']} after {self.size}"))
            elif self.fmu.flavour != "native" and not res["size"] > 100:
                out.append((WRONG_VALUE, f"size {res['size']}: no room for the state"))
            self.size = res["size"]
        elif f == "fmi3SerializeFMUState":
            self.blobs[c["blob"]] = copy.deepcopy(self.slots[c["slot"]])
        elif f == "fmi3DeserializeFMUState":
            self.slots[c["slot"]] = copy.deepcopy(self.blobs[c["blob"]])
        return out

    def _check_get(self, c, res):
        out, m = [], self.m
        for vr, v in zip(c["vrs"], res["values"]):
            var = self._var(vr)
            if vr == self.time_vr:
                self.compared += 1
                if v != m.t:
                    out.append((WRONG_VALUE, f"time = {v!r}, expected {m.t!r}"))
                continue
            if vr in m.values:
                want = m.values[vr]
                if var.type == "Boolean":
                    want = bool(want)
                if not (v == want or (isinstance(v, float) and math.isnan(v) and math.isnan(want))):
                    out.append((WRONG_VALUE, f"{var.name} = {v!r}, set to {want!r}"))
            elif var.causality == "parameter" and var.start is not None and not m.wild:
                if v != start_of(var):
                    out.append((WRONG_VALUE, f"{var.name} = {v!r}, start {var.start!r}"))
            self.compared += 1
            if var.type == "Float64" and not m.wild and m.state != ERR and not math.isfinite(v):
                out.append((NONFINITE, f"{var.name} = {v!r} with fmi3OK"))
        return out


def _close(a, b):
    return abs(a - b) <= 1e-9 * max(1.0, abs(b))


def _tame(v, scale):
    return isinstance(v, bool) or (math.isfinite(v) and abs(v) <= 1e3 * scale)


def judge_run3(fmu, seq, run, report):
    judge = Judge3(fmu)
    report.sequences += 1
    calls = seq.calls
    for i, res in enumerate(run.results):
        call = calls[i]
        phase = judge.m.state if not call.get("null") else "NULL instance"
        exp = judge.expect(call)
        report.calls += 1
        report.coverage[(call["f"], phase)] += 1
        if judge.m.state != LOST:
            report.checked += 1
            report.kinds[exp[0]] += 1
        found = {}
        for cat, text in judge.advance(call, exp, res):
            found.setdefault(cat, []).append(text)
        for cat, texts in found.items():
            report.add(Mismatch(fmu.name, seq.id, i, cat, "; ".join(texts[:4]), calls, res, phase))
    report.compared += judge.compared
    if run.fault:
        fault = run.fault
        cat = {"crash": CRASHES, "exit crash": CRASHES, "hang": HANGS, "exit hang": HANGS}.get(
            fault["kind"], RUNNER)
        i = fault["call"]
        text = f"{fault['kind']} ({fault['how']})"
        tail = fault.get("stderr", "").strip().splitlines()[-3:]
        if tail:
            text += "; stderr: " + " | ".join(tail)[:400]
        report.calls += 1 if i < len(calls) and not fault["kind"].startswith("exit") else 0
        report.add(Mismatch(fmu.name, seq.id, i, cat, text, calls, None, judge.m.state))


def show_trace3(fmu, seq, run, out):
    """Every call with the judge's state and expectation and the FMU's answer (--show)."""
    judge = Judge3(fmu)
    for i, call in enumerate(seq.calls):
        state, exp = judge.m.state, judge.expect(call)
        args = ", ".join(f"{k}={v!r}" for k, v in call.items() if k != "f")
        if i >= len(run.results):
            print(f"{i:3d} [{state}] {call['f']}({args})  -> not performed", file=out)
            break
        res = run.results[i]
        probs = judge.advance(call, exp, res)
        got = {k: v for k, v in res.items() if k not in ("k", "i", "logs")}
        print(f"{i:3d} [{state}] {call['f']}({args})  expected {exp[0]} ({exp[1]}), got {got}", file=out)
        for rec in res.get("logs", []):
            print(f"      log [{rec.get('s')}] {rec.get('msg')}", file=out)
        for cat, text in probs:
            print(f"      MISMATCH {cat}: {text}", file=out)
    if run.fault:
        print(f"fault: {run.fault['kind']} ({run.fault['how']}) at call {run.fault['call']}", file=out)
        if run.fault.get("stderr"):
            print(run.fault["stderr"][-1500:], file=out)


# ---------------------------------------------------------------------------------------------
# The generator
# ---------------------------------------------------------------------------------------------

WILD = [float("nan"), float("inf"), -float("inf"), 1e308, -1e300]


class Gen3:
    def __init__(self, fmu, seed, index, max_calls):
        self.fmu, self.max = fmu, max_calls
        self.rng = np.random.default_rng([seed & 0xFFFFFFFF, index, 3])
        self.judge = Judge3(fmu)
        self.calls, self.cov = [], Counter()
        self.nslot = self.nblob = 0
        self.f64 = [v for v in fmu.variables if v.type == "Float64"]
        self.inputs = [v for v in fmu.variables if v.causality == "input" and v.type != "Clock"]
        self.params = [v for v in fmu.variables if v.causality == "parameter"]
        self.outs = [v for v in fmu.variables if v.causality == "output"]
        self.clock = self.judge.clock

    def p(self, x):
        return self.rng.random() < x

    def pick(self, seq):
        return seq[int(self.rng.integers(len(seq)))]

    def emit(self, c):
        """Append c and advance the generator's judge as if the expected outcome happened."""
        j = self.judge
        exp = j.expect(c)
        self.cov[(c["f"], j.m.state if not c.get("null") else "NULL")] += 1
        self.calls.append(c)
        kind = exp[0]
        if c["f"] == "fmi3InstantiateCoSimulation":
            res = {"null_inst": kind != "ok", "logs": []}
        else:
            res = {"st": ERROR if kind == "err" else OK, "logs": [{"msg": f"{c['f']}: not allowed in state {j.m.state}"}]}
            res.update(self._fake(c))
        j.advance(c, exp, res)

    def _fake(self, c):
        m, f = self.judge.m, c["f"]
        if f == "fmi3DoStep":
            return {"last": c["t"] + c["h"], "flags": [False] * 3}
        if f == "fmi3UpdateDiscreteStates":
            return {"flags": [False] * 4 + [self.clock is not None], "next": 0.0}
        if f == "fmi3GetClock":
            return {"values": [m.active] * len(c["vrs"])}
        if f == "fmi3GetIntervalDecimal":
            return {"values": [m.ts] * len(c["vrs"]), "qualifiers": [1] * len(c["vrs"])}
        if f.startswith("fmi3Get") and "vrs" in c:
            return {"values": [0.0] * len(c["vrs"])}
        if f == "fmi3SerializedFMUStateSize":
            return {"size": self.judge.size or 1}
        return {}

    # ---- pieces ------------------------------------------------------------------------------
    def value(self, var, wild=False):
        if var.type == "Boolean":
            return bool(self.p(0.5))
        if var.type == "Int32":
            return int(self.pick([0, 1, 2, 3, -1, 7, 2 ** 31 - 1])) if wild else int(start_of(var) or 0)
        if wild:
            return float(self.pick(WILD))
        if var.causality == "parameter":
            return float(start_of(var))
        return float(self.rng.normal() * SCALE.get(var.name, 1.0))

    def vrs(self, type_, n=None, bad=False):
        pool = [v.vr for v in self.fmu.variables if v.type == type_]
        if type_ == "Float64" and self.p(0.3):
            pool = [v.vr for v in self.outs if v.type == "Float64"] + [self.judge.time_vr]
        out = [self.pick(pool) for _ in range(n or int(self.rng.integers(1, 4)))] if pool else []
        if bad or not out:
            out.append(self.pick([999, 2 ** 31, self.clock if self.clock is not None else 998,
                                  self.pick([v.vr for v in self.fmu.variables if v.type != type_])]))
        return out

    def get(self, bad=False):
        type_ = self.pick(["Float64", "Float64", "Float64", "Int32", "Boolean"])
        c = {"f": f"fmi3Get{type_}", "vrs": self.vrs(type_, bad=bad)}
        if bad and self.p(0.3):
            c["nv"] = len(c["vrs"]) + 1
        self.emit(c)

    def set_inputs(self, wild=False):
        vs = [self.pick(self.inputs) for _ in range(int(self.rng.integers(1, 3)))]
        self.emit({"f": "fmi3SetFloat64", "vrs": [v.vr for v in vs],
                   "values": [self.value(v, wild and self.p(0.7)) for v in vs]})

    def set_bad(self):
        k = int(self.rng.integers(5))
        if k == 0:      # a parameter (fixed: refused after initialization), maybe a wild value
            v = self.pick(self.params)
            self.emit({"f": f"fmi3Set{v.type}", "vrs": [v.vr], "values": [self.value(v, self.p(0.5))]})
        elif k == 1:    # an output, time, a Clock or an unknown vr
            vr = self.pick([v.vr for v in self.outs] + [self.judge.time_vr, 999] +
                           ([self.clock] if self.clock is not None else []))
            t = "Float64" if self.p(0.8) else "Boolean"
            self.emit({"f": f"fmi3Set{t}", "vrs": [vr], "values": [0.0 if t == "Float64" else True]})
        elif k == 2:
            v = self.pick(self.inputs)
            self.emit({"f": "fmi3SetFloat64", "vrs": [v.vr], "values": [0.0], "nv": 0})
        elif k == 3:
            v = self.pick(self.inputs)
            self.emit({"f": "fmi3SetInt32", "vrs": [v.vr], "values": [1]})
        else:
            self.set_inputs(wild=True)

    def instantiate(self):
        tok = "@right" if self.p(0.9) else self.pick(["@wrong", "@null"])
        self.emit({"f": "fmi3InstantiateCoSimulation", "token": tok, "event": bool(self.p(0.5)),
                   "logging": bool(self.p(0.85))})

    def good_h(self):
        m = self.judge.m
        ts = m.ts or 2e-4
        if self.clock is not None and m.event:
            gap = m.tick - m.t
            if gap <= 0:
                return ts                               # refused: a tick not activated
            return gap if self.p(0.6) else gap / 2
        return ts * float(self.pick([0.5, 1.0, 1.0, 2.0, 3.0, 0.3]))

    def do_step(self, bad=False):
        m = self.judge.m
        t, h = m.t, self.good_h()
        if bad:
            k = int(self.rng.integers(5))
            if k == 0:
                h = float(self.pick([0.0, -1e-4, float("nan"), float("inf")]))
            elif k == 1:
                t = t + float(self.pick([0.5, -1.0, 3.0])) * (m.ts or 2e-4)
            elif k == 2:
                t = float(self.pick([float("nan"), float("inf")]))
            elif k == 3:
                h = 3.7 * (m.ts or 2e-4)
            else:
                h = float(self.pick([1.0, 1e3]))
        self.emit({"f": "fmi3DoStep", "t": t, "h": h})

    def enter_init(self, bad=False):
        start = float(self.pick([0.0, 0.0, 0.5, -1.0]))
        stop = self.pick([None, None, start + 0.1, start + 6e-4])
        if bad:
            if self.p(0.5):
                start = float(self.pick([float("nan"), float("inf")]))
            else:
                stop = float(self.pick([start - 1.0, float("nan")]))
        self.emit({"f": "fmi3EnterInitializationMode", "start": start, "stop": stop})

    def clock_call(self, bad=False):
        vr = self.clock if self.clock is not None and not bad else self.pick([999, 0, self.judge.time_vr])
        f = self.pick(["fmi3SetClock", "fmi3GetClock", "fmi3GetIntervalDecimal"])
        c = {"f": f, "vrs": [vr]}
        if f == "fmi3SetClock":
            c["values"] = [bool(not bad or self.p(0.5))]
        self.emit(c)

    def state_op(self):
        j = self.judge
        live = [k for k, v in j.slots.items() if v is not None]
        k = int(self.rng.integers(7))
        if k == 0 or not live:
            slot = self.pick(live) if live and self.p(0.2) else self.nslot
            self.nslot += slot == self.nslot
            self.emit({"f": "fmi3GetFMUState", "slot": slot})
        elif k == 1:
            self.emit({"f": "fmi3SetFMUState", "slot": self.pick(live) if self.p(0.9) else 77})
        elif k == 2:
            self.emit({"f": "fmi3FreeFMUState", "slot": self.pick(live)})
        elif k == 3:
            self.emit({"f": "fmi3SerializedFMUStateSize", "slot": self.pick(live) if self.p(0.9) else 77})
        elif k in (4, 5):
            self.emit({"f": "fmi3SerializeFMUState", "slot": self.pick(live), "blob": self.nblob,
                       "short": bool(self.p(0.1))})
            self.nblob += 1
        if k in (5, 6) and j.blobs:
            corrupt = None
            if self.p(0.35):
                corrupt = "truncate" if self.p(0.3) else [float(self.rng.random()),
                                                          int(self.rng.integers(1, 256))]
            self.emit({"f": "fmi3DeserializeFMUState", "blob": self.pick(sorted(j.blobs)),
                       "slot": self.nslot, "corrupt": corrupt})
            self.nslot += 1
            if self.p(0.6):                 # restore it: time and the values set come back
                self.emit({"f": "fmi3SetFMUState", "slot": self.nslot - 1})
                self.emit({"f": "fmi3GetFloat64", "vrs": [j.time_vr] + [v.vr for v in self.f64
                                                                        if v.causality != "independent"]})

    def illegal(self):
        st = self.judge.m.state
        fs = [f for f, mask in MASKS.items() if st not in mask]
        if not fs:
            return
        f = self.pick(fs)
        c = {"f": f}
        if f == "fmi3DoStep":
            c.update(t=self.judge.m.t, h=2e-4)
        elif f == "fmi3EnterInitializationMode":
            c.update(start=0.0, stop=None)
        elif f.startswith("fmi3Get") or f.startswith("fmi3Set"):
            t = "Float64" if "Float64" in f else None
            c["vrs"] = [(999 if self.clock is None else self.clock) if "Clock" in f or "Interval" in f else
                        (self.inputs[0].vr if t else self.params[0].vr)]
            if f.startswith("fmi3Set"):
                c["values"] = [True] if "Clock" in f else [0.0 if t else 1]
        self.emit(c)

    def progress(self):
        m = self.judge.m
        if m.state == INST:
            if self.p(0.3):
                self.set_inputs()
            self.enter_init()
        elif m.state == INIT:
            if self.clock is not None and self.p(0.4):
                self.emit({"f": "fmi3GetIntervalDecimal", "vrs": [self.clock]})
            self.emit({"f": "fmi3ExitInitializationMode"})
        elif m.state == EVENT:
            if self.clock is not None and not m.active and abs(m.t - m.tick) <= 1e-7 * m.ts:
                self.emit({"f": "fmi3SetClock", "vrs": [self.clock], "values": [True]})
                if self.p(0.5):
                    self.set_inputs()
                self.emit({"f": "fmi3GetFloat64", "vrs": [v.vr for v in self.outs]})
            self.emit({"f": "fmi3UpdateDiscreteStates"})
            self.emit({"f": "fmi3EnterStepMode"})
        elif m.state == STEP:
            if self.p(0.4):
                self.set_inputs()
            self.do_step()
            if m.event and self.p(0.8) and m.state == STEP:
                self.emit({"f": "fmi3EnterEventMode"})
        elif m.state in (TERM, ERR):
            self.emit({"f": self.pick(["fmi3Reset", "fmi3FreeInstance"])})

    def run(self):
        while len(self.calls) < self.max:
            st = self.judge.m.state
            if st == START:
                if self.p(0.05):
                    self.emit({"f": self.pick(list(MASKS)), "null": True, "vrs": [0], "values": [0.0],
                               "t": 0.0, "h": 1e-4, "on": True, "start": 0.0, "slot": 0, "blob": 0})
                self.instantiate()
                continue
            r = self.rng.random()
            if r < 0.40:
                self.progress()
            elif r < 0.52:
                self.get(bad=self.p(0.3))
            elif r < 0.58:
                self.set_bad()
            elif r < 0.66:
                self.illegal()
            elif r < 0.76:
                self.state_op()
            elif r < 0.80:
                self.clock_call(bad=self.p(0.4))
            elif r < 0.83 and st == STEP:
                self.do_step(bad=True)
            elif r < 0.85 and st == INST:
                self.enter_init(bad=True)
            elif r < 0.87:
                self.emit({"f": "fmi3SetDebugLogging", "on": bool(self.p(0.7))})
            elif r < 0.90:
                self.emit({"f": self.pick(["fmi3Terminate", "fmi3Reset", "fmi3EnterEventMode",
                                           "fmi3EnterStepMode", "fmi3UpdateDiscreteStates"])})
            elif r < 0.91:
                self.emit({"f": "fmi3FreeInstance"})
            elif r < 0.93:
                self.emit({"f": "fmi3GetFloat64", "vrs": [0], "null": True})
            else:
                self.progress()
        if self.judge.m.state in ALIVE:
            self.emit({"f": "fmi3GetFloat64", "vrs": [v.vr for v in self.f64]})
            self.emit({"f": "fmi3FreeInstance"})
        return self.calls


def generate3(fmu, seed, index, max_calls=40):
    g = Gen3(fmu, seed, index, max_calls)
    calls = g.run()
    return Sequence((seed, index), calls, g.cov)
