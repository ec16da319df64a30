"""The generator: seeded random call sequences (:func:`generate`, a random walk that consults
the judge), and the targeted probes (fixed sequences; see the package's docstring)."""

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from .judge import (ALL_FUNCTIONS, ALLOWED, INF, INVALID, K_DOSTEP, K_LAST_TIME, K_PENDING,
                    K_TERMINATED, NAN, S_ERR, S_INIT, S_INST, S_START, S_STEP, S_TERM, TYPES,
                    UNSUPPORTED, Judge, Model, _domain)

#: Input scales (the generator draws N(0, scale)).
INPUT_SCALE = {"r": 1e-3, "y_pos": 1e-3, "y_vel": 1e-2, "u": 1.0, "d": 1.0, "n_pos": 1e-9,
               "n_vel": 1e-9}


# ---------------------------------------------------------------------------------------------
# The generator
# ---------------------------------------------------------------------------------------------

@dataclass
class Sequence:
    id: tuple                            # (seed, index) or (probe name, index)
    calls: list
    expected_coverage: Counter = None


class Generator:
    """A random walk through the contract's state machine, seeded with (seed, index)."""

    H_LEGAL = [(2e-4, 30), (1e-4, 8), (5e-5, 5), (1e-3, 15), (3.7e-4, 10), (1e-2, 10), (0.1, 6),
               (1.0, 3), (1e-12, 2), (1e-300, 1)]
    H_BAD = [0.0, -1.0, -2e-4, NAN, INF, -INF, 1e3, 1e9, 1e300]

    def __init__(self, fmu, seed, index, max_calls=40):
        self.fmu = fmu
        self.rng = np.random.default_rng([int(seed), int(index)])
        self.judge = Judge(fmu)
        self.calls = []
        self.coverage = Counter()
        self.max_calls = max_calls
        self.next_slot = 0
        self.next_blob = 0
        self.reals = [v.vr for v in fmu.variables if v.type == "Real"]
        self.ints = [v.vr for v in fmu.variables if v.type == "Integer"]
        self.inputs = fmu.of("input")
        self.params = fmu.of("parameter")
        self.outputs = fmu.of("output") + fmu.of("calculatedParameter")
        self.null_instance = False

    # ---- helpers --------------------------------------------------------------------------
    def p(self, prob):
        return self.rng.random() < prob

    def pick(self, seq):
        return seq[int(self.rng.integers(len(seq)))]

    def weighted(self, options):
        names = [o[0] for o in options]
        w = np.array([o[1] for o in options], dtype=float)
        return names[int(self.rng.choice(len(names), p=w / w.sum()))]

    @property
    def phase(self):
        return self.judge.m.phase

    def emit(self, call):
        exp = self.judge.expect(call)
        phase = self.phase if not call.get("null") else "NULL"
        self.coverage[(call["f"], phase)] += 1
        self.judge.advance(call, exp, self.judge.synthesize(call, exp))
        self.calls.append(call)
        return exp

    # ---- values ------------------------------------------------------------------------------
    def valid_value(self, var):
        dom = _domain(self.fmu, var)
        if dom[0] == "set":
            return self.pick(dom[1])
        lo, hi = dom[1], dom[2]
        if dom[0] == "log":
            return float(10 ** self.rng.uniform(math.log10(lo), math.log10(hi)))
        return float(self.rng.uniform(lo, hi))

    def input_value(self, var, wild_ok=True):
        if wild_ok and self.p(0.015):
            return self.pick([NAN, INF, -INF])
        if wild_ok and self.p(0.015):
            return self.pick([1e308, -1e308])
        scale = INPUT_SCALE.get(var.name, 1e-3)
        return float(self.rng.normal(0.0, scale)) if self.p(0.9) else 0.0

    def set_call(self, vars_, values):
        by_type = {}
        for v, x in zip(vars_, values):
            by_type.setdefault(v.type, ([], []))
            by_type[v.type][0].append(v.vr)
            by_type[v.type][1].append(x)
        for type_, (vrs, vals) in by_type.items():
            self.emit({"f": "Set" + type_, "vrs": vrs, "values": vals})

    def set_params(self):
        chosen = [self.pick(self.params) for _ in range(int(self.rng.integers(1, 4)))]
        chosen = list({v.name: v for v in chosen}.values())
        self.set_call(chosen, [self.valid_value(v) for v in chosen])

    def set_invalid_param(self):
        table = INVALID[self.fmu.kind]
        if not table:
            reals = [v for v in self.params if v.type == "Real"]
            if not reals:
                return
            v = self.pick(reals)
            self.set_call([v], [NAN])
            return
        name = self.pick(sorted(table))
        v = self.fmu.by_name[name]
        self.set_call([v], [self.pick(table[name])])

    def set_inputs(self, wild_ok=True):
        if not self.inputs:
            return
        k = int(self.rng.integers(1, len(self.inputs) + 1))
        chosen = list(self.rng.permutation(len(self.inputs))[:k])
        vars_ = [self.inputs[j] for j in chosen]
        self.set_call(vars_, [self.input_value(v, wild_ok) for v in vars_])

    def get_values(self, only_outputs=False):
        if only_outputs or self.p(0.3):
            vars_ = self.outputs
        else:
            k = int(self.rng.integers(1, len(self.fmu.variables) + 1))
            vars_ = [self.fmu.variables[j] for j in self.rng.permutation(len(self.fmu.variables))[:k]]
        for type_ in TYPES:
            vrs = [v.vr for v in vars_ if v.type == type_]
            if vrs:
                self.emit({"f": "Get" + type_, "vrs": vrs})

    # ---- instantiation --------------------------------------------------------------------
    def instantiate(self):
        call = {"f": "Instantiate", "name": self.pick(["fuzz", "inst_1", "a%sb%d%n", "ünïcode"]),
                "type": 1, "guid": "@right", "resources": "@right", "callbacks": "full",
                "visible": int(self.p(0.2)), "loggingOn": int(self.p(0.5))}
        if self.p(0.1):
            call["resources"] = self.pick(["@right_slash", "@escaped"])
        if self.p(0.12):
            bad = self.pick(["guid", "guid_null", "type", "type", "callbacks", "logger", "res_null",
                             "res_empty", "res_nonexistent", "res_other", "res_path"])
            if bad == "guid":
                call["guid"] = "@wrong"
            elif bad == "guid_null":
                call["guid"] = "@null"
            elif bad == "type":
                call["type"] = self.pick([0, 2])
            elif bad == "callbacks":
                call["callbacks"] = "null"
            elif bad == "logger":
                call["callbacks"] = "nologger"
            else:
                call["resources"] = "@" + bad[4:]
        exp = self.emit(call)
        self.null_instance = exp.statuses == ("null",)
        self.next_slot = 0

    # ---- detours ------------------------------------------------------------------------------
    def illegal_call(self):
        phase = self.phase
        names = [f for f, states in ALLOWED.items() if phase not in states and f not in UNSUPPORTED]
        if not names:
            return
        self.any_call(self.pick(names))

    def any_call(self, f, null=False):
        """A call of ``f`` with plausible arguments (for detours)."""
        call = {"f": f}
        m = self.judge.m
        if f in ("GetReal", "GetInteger", "GetBoolean", "GetString"):
            vrs = [v.vr for v in self.fmu.variables if v.type == f[3:]]
            call["vrs"] = vrs[:int(self.rng.integers(0, len(vrs) + 1))] if vrs else []
        elif f in ("SetReal", "SetInteger", "SetBoolean", "SetString"):
            type_ = f[3:]
            vars_ = [v for v in self.inputs if v.type == type_] or \
                    [v for v in self.params if v.type == type_]
            vars_ = vars_[:1]
            call["vrs"] = [v.vr for v in vars_]
            call["values"] = [self.input_value(v, False) if v.causality == "input" else v.start
                              for v in vars_]
        elif f == "SetupExperiment":
            call.update(start=0.0)
        elif f == "DoStep":
            call.update(t=m.t_next, h=2e-4)
        elif f in ("GetStatus", "GetIntegerStatus", "GetStringStatus", "GetRealStatus",
                   "GetBooleanStatus"):
            call["kind"] = {"GetRealStatus": K_LAST_TIME, "GetBooleanStatus": K_TERMINATED}.get(
                f, int(self.rng.integers(0, 4)))
        elif f in ("GetFMUstate", "FreeFMUstate", "SerializedFMUstateSize", "SetFMUstate"):
            call["slot"] = self.new_slot() if f == "GetFMUstate" else self.pick_slot(any_=True)
        elif f == "SerializeFMUstate":
            call.update(slot=self.pick_slot(any_=True), blob=self.new_blob())
        elif f == "DeSerializeFMUstate":
            call.update(slot=self.new_slot(), src={"literal": "{}"})
        elif f == "SetDebugLogging":
            call.update(on=1, categories=[])
        elif f == "GetDirectionalDerivative":
            outs, ins = [v.vr for v in self.outputs if v.type == "Real"], \
                [v.vr for v in self.inputs if v.type == "Real"]
            call.update(unknowns=outs[:1], knowns=ins[:1], dv=[1.0] * len(ins[:1]))
        elif f == "SetRealInputDerivatives":
            ins = [v.vr for v in self.inputs if v.type == "Real"][:1]
            call.update(vrs=ins, orders=[1] * len(ins), values=[0.0] * len(ins))
        elif f == "GetRealOutputDerivatives":
            outs = [v.vr for v in self.outputs if v.type == "Real"][:1]
            call.update(vrs=outs, orders=[1] * len(outs))
        if null:
            call["null"] = True
        self.emit(call)

    def null_call(self):
        f = self.pick([f for f in ALL_FUNCTIONS if f not in ("Instantiate", "GetVersion",
                                                                "GetTypesPlatform")])
        self.any_call(f, null=True)

    def bad_vr_call(self):
        max_vr = max(v.vr for v in self.fmu.variables)
        kind = self.pick(["real_missing", "int_as_real", "real_as_int", "bool", "string", "set_output",
                          "set_calc", "set_int_as_real", "n0"])
        if kind == "real_missing":
            vr = max_vr + 1 + int(self.rng.integers(0, 1000))
            self.emit({"f": self.pick(["GetReal", "SetReal"]), "vrs": [vr], "values": [0.0]})
        elif kind == "int_as_real" and self.ints:
            self.emit({"f": "GetReal", "vrs": [self.pick(self.ints)]})
        elif kind == "real_as_int":
            self.emit({"f": "GetInteger", "vrs": [self.pick(self.reals)]})
        elif kind == "set_int_as_real" and self.ints:
            self.emit({"f": "SetReal", "vrs": [self.pick(self.ints)], "values": [1.0]})
        elif kind in ("bool", "string"):
            type_ = "Boolean" if kind == "bool" else "String"
            missing = [vr for vr in range(max_vr + 2) if (type_, vr) not in self.fmu.by_key]
            vr = self.pick(missing)
            f = self.pick(["Get", "Set"]) + type_
            call = {"f": f, "vrs": [vr]}
            if f.startswith("Set"):
                call["values"] = [1] if type_ == "Boolean" else ["x%sy"]
            self.emit(call)
        elif kind == "set_output":
            outs = [v for v in self.fmu.of("output")]
            if outs:
                v = self.pick(outs)
                self.emit({"f": "Set" + v.type, "vrs": [v.vr], "values": [0 if v.type != "Real" else 1.0]})
        elif kind == "set_calc":
            calcs = self.fmu.of("calculatedParameter")
            if calcs:
                v = self.pick(calcs)
                self.emit({"f": "Set" + v.type, "vrs": [v.vr], "values": [1.0 if v.type == "Real" else 1]})
        elif kind == "n0":
            f = self.pick(["GetReal", "SetReal", "GetInteger", "SetInteger", "GetBoolean", "SetBoolean",
                           "GetString", "SetString"])
            self.emit({"f": f, "vrs": [], "values": [], "nullarrays": self.p(0.5)})

    # ---- FMU state -----------------------------------------------------------------------
    def new_slot(self):
        s = self.next_slot
        self.next_slot += 1
        return s

    def new_blob(self):
        b = self.next_blob
        self.next_blob += 1
        return b

    def live_slots(self, good_phase=None):
        out = []
        for s, snap in self.judge.slots.items():
            if isinstance(snap, Model) and (good_phase is None or snap.phase == good_phase):
                out.append(s)
        return out

    def pick_slot(self, any_=False):
        live = self.live_slots()
        if live and not (any_ and self.p(0.15)):
            return self.pick(live)
        empty = [s for s, snap in self.judge.slots.items() if snap is None]
        return self.pick(empty) if empty else self.new_slot()

    def state_op(self):
        op = self.weighted([("get", 4), ("set", 3), ("free", 1.5), ("serialize", 3), ("deserialize", 3),
                            ("tamper", 1.5), ("garbage", 0.7), ("set_null", 0.2), ("shrink", 0.2)])
        live = self.live_slots()
        blobs = [b for b, snap in self.judge.blobs.items() if isinstance(snap, Model)]
        if op == "get" or (not live and op in ("set", "free", "serialize")):
            if self.phase == S_STEP and self.p(0.6):
                self.get_values(only_outputs=True)
            reuse = live and self.p(0.3)
            self.emit({"f": "GetFMUstate", "slot": self.pick(live) if reuse else self.new_slot()})
        elif op == "set":
            self.emit({"f": "SetFMUstate", "slot": self.pick(live)})
            if self.phase in (S_INIT, S_STEP, S_TERM) and self.p(0.7):
                self.get_values(only_outputs=True)
        elif op == "free":
            self.emit({"f": "FreeFMUstate", "slot": self.pick(live)})
        elif op == "serialize":
            s = self.pick(live)
            self.emit({"f": "SerializedFMUstateSize", "slot": s})
            self.emit({"f": "SerializeFMUstate", "slot": s, "blob": self.new_blob()})
        elif op in ("deserialize", "tamper") and blobs:
            src = {"blob": self.pick(blobs)}
            if op == "tamper":
                src["tamper"] = self.tamper()
            slot = self.new_slot()
            self.emit({"f": "DeSerializeFMUstate", "slot": slot, "src": src})
            if op == "deserialize" and self.p(0.6):
                self.emit({"f": "SetFMUstate", "slot": slot})
        elif op == "garbage":
            src = self.pick([{"literal": ""}, {"literal": "{}"},
                             {"random": int(self.rng.integers(1, 2000)), "seed": int(self.rng.integers(1 << 30))}])
            self.emit({"f": "DeSerializeFMUstate", "slot": self.new_slot(), "src": src})
        elif op == "set_null":
            self.emit({"f": "SetFMUstate", "slot": self.new_slot()})
        elif op == "shrink" and live:
            s = self.pick(live)
            self.emit({"f": "SerializedFMUstateSize", "slot": s})
            self.emit({"f": "SerializeFMUstate", "slot": s, "blob": self.new_blob(),
                       "shrink": int(self.rng.integers(1, 9))})
        else:
            self.emit({"f": "GetFMUstate", "slot": self.new_slot()})

    def tamper(self):
        op = self.pick(["truncate_half", "truncate_1", "append", "flip", "json"])
        seed = int(self.rng.integers(1 << 30))
        if op.startswith("truncate"):
            return {"op": "truncate", "keep": "half" if op.endswith("half") else "minus1"}
        if op == "json":
            ts = self.fmu.by_name.get("Ts")
            return {"op": "json", "edit": self.pick(["t_next", "Ts0", "initialized", "values_short",
                                                     "number"]),
                    "vr": None if ts is None else ts.vr, "seed": seed}
        return {"op": op, "seed": seed, "count": int(self.rng.integers(1, 9))}

    # ---- stepping --------------------------------------------------------------------------
    def step_block(self):
        m = self.judge.m
        if self.p(0.6):
            self.set_inputs()
        h = self.weighted(self.H_LEGAL)
        t = m.t_next
        if self.p(0.05):
            t = t + 1e-11 * (h + abs(t))        # within the contract's tolerance
        self.emit({"f": "DoStep", "t": t, "h": h, "noSetPrior": int(self.p(0.3))})
        if self.p(0.7) and self.phase in (S_STEP, S_ERR):
            self.get_values(only_outputs=True)

    def bad_step(self):
        m = self.judge.m
        t, h = m.t_next, 2e-4
        which = self.pick(["t", "t", "h", "h", "h", "input"])
        if which == "t":
            t = self.pick([t + max(1e-3, 1e-3 * abs(t)), t - 2e-4, NAN, INF, -INF, t + 0.5])
        elif which == "h":
            h = self.pick(self.H_BAD)
        else:
            if self.inputs:
                v = self.pick(self.inputs)
                self.set_call([v], [self.pick([NAN, INF, -INF, 1e308])])
        self.emit({"f": "DoStep", "t": t, "h": h, "noSetPrior": 0})
        if self.p(0.5):
            self.get_values(only_outputs=True)

    def status_call(self):
        f = self.pick(["GetStatus", "GetRealStatus", "GetRealStatus", "GetIntegerStatus",
                       "GetBooleanStatus", "GetBooleanStatus", "GetStringStatus"])
        kinds = [0, 1, 2, 3] + ([99] if self.p(0.1) else [])
        kind = self.pick(kinds)
        if f == "GetRealStatus" and self.p(0.6):
            kind = K_LAST_TIME
        if f == "GetBooleanStatus" and self.p(0.6):
            kind = K_TERMINATED
        self.emit({"f": f, "kind": kind})

    def unsupported_call(self):
        self.any_call(self.pick(sorted(UNSUPPORTED)))

    def debug_logging(self):
        cats = [c for c in self.fmu.categories]
        chosen = cats[:int(self.rng.integers(0, len(cats) + 1))] if cats and self.p(0.5) else []
        self.emit({"f": "SetDebugLogging", "on": int(self.p(0.5)), "categories": chosen})

    def setup_experiment(self):
        call = {"f": "SetupExperiment", "tolDefined": int(self.p(0.3)), "tol": 1e-6,
                "start": self.pick([0.0, 0.0, 0.0, 0.25, -1.0, 100.0, 1e-3]),
                "stopDefined": int(self.p(0.2)), "stop": 1e9}
        self.emit(call)

    def restore_good(self):
        good = self.live_slots(S_STEP) or self.live_slots(S_INIT) or self.live_slots(S_INST)
        if good:
            self.emit({"f": "SetFMUstate", "slot": self.pick(good)})
            if self.phase in (S_INIT, S_STEP) and self.p(0.6):
                self.get_values(only_outputs=True)
            return
        blobs = [b for b, snap in self.judge.blobs.items() if isinstance(snap, Model) and snap.phase == S_STEP]
        if blobs:
            slot = self.new_slot()
            self.emit({"f": "DeSerializeFMUstate", "slot": slot, "src": {"blob": self.pick(blobs)}})
            self.emit({"f": "SetFMUstate", "slot": slot})
        else:
            self.emit({"f": "Reset"})

    def free_and_reinstantiate(self):
        if self.p(0.5):
            for s in self.live_slots():
                self.emit({"f": "FreeFMUstate", "slot": s})
        self.emit({"f": "FreeInstance"})
        if len(self.calls) < self.max_calls - 3:
            self.instantiate()

    # ---- the walk ----------------------------------------------------------------------------
    def step(self):
        phase = self.phase
        if phase == S_START:
            if self.p(0.3):
                self.null_call()
            else:
                self.emit({"f": "FreeInstance"})
                self.instantiate()
            return
        actions = {
            S_INST: [("setup", 12 if self.judge.m.t_start is None else 3), ("params", 16), ("invalid", 2),
                     ("inputs", 6), ("enter", 28), ("state", 3), ("debug", 1.5), ("illegal", 4.5),
                     ("badvr", 2), ("null", 1), ("reset", 1), ("unsupported", 1), ("free", 0.7)],
            S_INIT: [("params", 16), ("invalid", 2), ("inputs", 8), ("get", 12), ("exit", 34),
                     ("state", 4), ("debug", 1), ("illegal", 4.5), ("badvr", 2), ("null", 1),
                     ("reset", 1), ("unsupported", 1), ("free", 0.7)],
            S_STEP: [("stepblock", 48), ("get", 6), ("state", 10), ("status", 5), ("terminate", 7),
                     ("reset", 3), ("illegal", 5), ("badstep", 4), ("badvr", 2), ("null", 1.5),
                     ("unsupported", 1), ("debug", 1), ("free", 1), ("inputs", 3)],
            S_TERM: [("get", 12), ("status", 14), ("reset", 22), ("state", 10), ("illegal", 28),
                     ("free", 8), ("null", 2), ("debug", 2)],
            S_ERR: [("reset", 36), ("restore", 22), ("get", 9), ("illegal", 13), ("state", 6),
                    ("free", 7), ("null", 1.5), ("debug", 2), ("unsupported", 1)],
        }[phase]
        a = self.weighted(actions)
        {"setup": self.setup_experiment, "params": self.set_params, "invalid": self.set_invalid_param,
         "inputs": lambda: self.set_inputs(wild_ok=phase != S_STEP or self.p(0.5)),
         "enter": lambda: self.emit({"f": "EnterInitializationMode"}),
         "exit": lambda: self.emit({"f": "ExitInitializationMode"}),
         "terminate": lambda: self.emit({"f": "Terminate"}),
         "reset": lambda: self.emit({"f": "Reset"}),
         "state": self.state_op, "debug": self.debug_logging, "illegal": self.illegal_call,
         "badvr": self.bad_vr_call, "null": self.null_call, "unsupported": self.unsupported_call,
         "free": self.free_and_reinstantiate, "get": self.get_values, "stepblock": self.step_block,
         "badstep": self.bad_step, "status": self.status_call, "restore": self.restore_good}[a]()

    def run(self):
        n = int(self.rng.integers(8, self.max_calls + 1))
        if self.p(0.1):
            self.emit({"f": self.pick(["GetVersion", "GetTypesPlatform"])})
        self.instantiate()
        while len(self.calls) < n:
            self.step()
        if self.phase != S_START and self.p(0.4):
            for s in self.live_slots():
                self.emit({"f": "FreeFMUstate", "slot": s})
        self.emit({"f": "FreeInstance"})
        return self.calls


def generate(fmu, seed, index, max_calls=40):
    """The sequence (seed, index) for ``fmu``: reproducible from these three alone."""
    g = Generator(fmu, seed, index, max_calls)
    calls = g.run()
    return Sequence((seed, index), calls, g.coverage)


# ---------------------------------------------------------------------------------------------
# Targeted probes (used by tests/test_fmi_fuzz.py; each a list of Sequences for one FMU)
# ---------------------------------------------------------------------------------------------

def _inst(**kw):
    call = {"f": "Instantiate", "name": "probe", "type": 1, "guid": "@right", "resources": "@right",
            "callbacks": "full", "visible": 0, "loggingOn": 0}
    call.update(kw)
    return call


def _start(fmu, steps=3, h=2e-4, t0=0.0, inputs=None):
    calls = [_inst(), {"f": "SetupExperiment", "start": t0}, {"f": "EnterInitializationMode"}]
    if inputs:
        calls += _sets(fmu, inputs)
    calls += [{"f": "ExitInitializationMode"}]
    t = t0
    for _ in range(steps):
        calls.append({"f": "DoStep", "t": t, "h": h})
        t = t + h
    return calls, t


def _sets(fmu, values):
    out = []
    for name, value in values.items():
        v = fmu.by_name[name]
        out.append({"f": "Set" + v.type, "vrs": [v.vr], "values": [value]})
    return out


def _outputs(fmu):
    vrs = [v.vr for v in fmu.of("output") + fmu.of("calculatedParameter") if v.type == "Real"]
    return {"f": "GetReal", "vrs": vrs}


def _end():
    return [{"f": "FreeInstance"}]


def _default_input(fmu):
    return {"controller": {"r": 1e-3}, "plant": {"u": 0.5}}.get(fmu.kind, {})


def probe_dostep_arguments(fmu):
    seqs = []
    bad = [(INF, 2e-4), (NAN, 2e-4), (-INF, 2e-4), (None, 1e9), (None, 1e300), (None, NAN),
           (None, -1.0), (None, 0.0), (None, INF)]
    for j, (t, h) in enumerate(bad):
        calls, t_next = _start(fmu, inputs=_default_input(fmu))
        calls += [{"f": "DoStep", "t": t_next if t is None else t, "h": h}, _outputs(fmu),
                  {"f": "DoStep", "t": t_next, "h": 2e-4},        # in the error state: illegal
                  {"f": "Reset"}, {"f": "EnterInitializationMode"}, {"f": "ExitInitializationMode"},
                  {"f": "DoStep", "t": 0.0, "h": 2e-4}, _outputs(fmu)] + _end()
        seqs.append(Sequence(("dostep-arguments", j), calls))
    return seqs


def probe_protocol(fmu):
    """SetupExperiment after initialization, a second ExitInitializationMode mid-run, DoStep and
    SetReal after Terminate, fmi2CancelStep, status functions."""
    seqs = []
    inp = fmu.of("input")[0]
    calls, t = _start(fmu)
    calls += [{"f": "SetupExperiment", "start": 0.0}, {"f": "DoStep", "t": t, "h": 2e-4}] + _end()
    seqs.append(Sequence(("setup-after-init", 0), calls))
    calls = [_inst(), {"f": "EnterInitializationMode"}, {"f": "SetupExperiment", "start": 0.0}] + _end()
    seqs.append(Sequence(("setup-in-initialization-mode", 0), calls))
    calls, t = _start(fmu, steps=5)
    calls += [{"f": "ExitInitializationMode"}, {"f": "DoStep", "t": t, "h": 2e-4},
              {"f": "Reset"}] + _end()
    seqs.append(Sequence(("second-exit-initialization", 0), calls))
    calls, t = _start(fmu, steps=2)
    calls += [{"f": "GetRealStatus", "kind": K_LAST_TIME}, {"f": "GetBooleanStatus", "kind": K_TERMINATED},
              {"f": "GetStatus", "kind": K_DOSTEP}, {"f": "GetIntegerStatus", "kind": K_DOSTEP},
              {"f": "GetStringStatus", "kind": K_PENDING}, {"f": "Terminate"},
              {"f": "GetRealStatus", "kind": K_LAST_TIME}, _outputs(fmu),
              {"f": "DoStep", "t": t, "h": 2e-4}] + _end()
    seqs.append(Sequence(("dostep-after-terminate", 0), calls))
    calls, t = _start(fmu, steps=2)
    calls += [{"f": "Terminate"}, {"f": "SetReal", "vrs": [inp.vr], "values": [0.0]},
              {"f": "Reset"}, {"f": "SetReal", "vrs": [inp.vr], "values": [0.0]}] + _end()
    seqs.append(Sequence(("setreal-after-terminate", 0), calls))
    calls, t = _start(fmu, steps=1)
    calls += [{"f": "CancelStep"}, {"f": "DoStep", "t": t, "h": 2e-4}] + _end()
    seqs.append(Sequence(("cancel-step", 0), calls))
    calls = [_inst(), {"f": "ExitInitializationMode"}, {"f": "Reset"}, {"f": "Terminate"},
             {"f": "Reset"}, {"f": "GetReal", "vrs": [inp.vr]}] + _end()
    seqs.append(Sequence(("illegal-in-instantiated", 0), calls))
    calls = [_inst(), {"f": "EnterInitializationMode"}, {"f": "ExitInitializationMode"},
             {"f": "DoStep", "t": 0.5, "h": 2e-4}] + _end()      # no SetupExperiment: t must be 0
    seqs.append(Sequence(("first-step-without-setup", 0), calls))
    return seqs


def probe_set_computed(fmu):
    seqs = []
    targets = fmu.of("output")[:1] + fmu.of("calculatedParameter")[:1]
    for j, v in enumerate(targets):
        val = 1.0 if v.type == "Real" else 1
        for where in ("instantiated", "stepComplete"):
            calls = [_inst()] if where == "instantiated" else _start(fmu)[0]
            calls += [{"f": "Set" + v.type, "vrs": [v.vr], "values": [val]}] + _end()
            seqs.append(Sequence((f"set-{v.causality}-{v.name}-in-{where}", j), calls))
    par = next(v for v in fmu.of("parameter"))
    calls, t = _start(fmu)
    calls += [{"f": "Set" + par.type, "vrs": [par.vr], "values": [par.start]}] + _end()
    seqs.append(Sequence((f"set-parameter-{par.name}-after-init", 0), calls))
    return seqs


def probe_instantiate(fmu):
    seqs = []
    variants = [dict(guid="@wrong"), dict(guid="@null"), dict(type=0), dict(callbacks="null"),
                dict(callbacks="nologger"), dict(resources="@null"), dict(resources="@empty"),
                dict(resources="@nonexistent"), dict(resources="@other"), dict(resources="@path"),
                dict(resources="@escaped"), dict(resources="@right_slash"), dict(resources="@right"),
                dict(name="%s%s%n%s")]
    for j, kw in enumerate(variants):
        calls = [_inst(**kw), {"f": "SetupExperiment", "start": 0.0}, {"f": "EnterInitializationMode"},
                 {"f": "ExitInitializationMode"}, {"f": "DoStep", "t": 0.0, "h": 2e-4}, _outputs(fmu)] + _end()
        seqs.append(Sequence(("instantiate " + ",".join(f"{k}={v}" for k, v in kw.items()), j), calls))
    return seqs


def probe_deserialize(fmu, foreign_hex=None):
    """Garbage, truncated, tampered and foreign bytes into fmi2DeSerializeFMUstate; then the
    valid state brings the instance back from error to stepComplete."""
    ts = fmu.by_name.get("Ts")
    sources = [("empty", {"literal": ""}), ("b'{}'", {"literal": "{}"}),
               ("random bytes, as long as a state", {"random": "blob:0", "seed": 1}),
               ("7 random bytes", {"random": 7, "seed": 2}),
               ("first half", {"blob": 0, "tamper": {"op": "truncate", "keep": "half"}}),
               ("one byte short", {"blob": 0, "tamper": {"op": "truncate", "keep": "minus1"}}),
               ("5 bytes appended", {"blob": 0, "tamper": {"op": "append"}}),
               ("1 byte flipped in the second half", {"blob": 0, "tamper": {"op": "flip", "seed": 3, "count": 1}}),
               ("8 bytes flipped in the second half", {"blob": 0, "tamper": {"op": "flip", "seed": 4, "count": 8}}),
               ("JSON t_next = -1e308 (else flipped)", {"blob": 0, "tamper": {"op": "json", "edit": "t_next", "seed": 5}}),
               ("JSON Ts = 0 in values (else flipped)", {"blob": 0, "tamper": {"op": "json", "edit": "Ts0",
                                                        "vr": None if ts is None else ts.vr, "seed": 6}}),
               ('JSON initialized = "maybe" (else flipped)', {"blob": 0, "tamper": {"op": "json", "edit": "initialized",
                                                              "seed": 7}}),
               ("JSON values one short (else flipped)", {"blob": 0, "tamper": {"op": "json", "edit": "values_short",
                                                         "seed": 8}})]
    if foreign_hex:
        sources.append(("another FMU's state", {"hex": foreign_hex}))
    seqs = []
    for j, (label, src) in enumerate(sources):
        calls, t = _start(fmu, steps=4, inputs=_default_input(fmu))
        calls += [_outputs(fmu), {"f": "GetFMUstate", "slot": 0},
                  {"f": "SerializedFMUstateSize", "slot": 0}, {"f": "SerializeFMUstate", "slot": 0, "blob": 0},
                  {"f": "DoStep", "t": t, "h": 2e-4},
                  {"f": "DeSerializeFMUstate", "slot": 1, "src": src},
                  {"f": "SetFMUstate", "slot": 1},                      # NULL (or what was accepted)
                  {"f": "DoStep", "t": t + 2e-4, "h": 2e-4},            # error state: illegal
                  {"f": "DeSerializeFMUstate", "slot": 2, "src": {"blob": 0}},
                  {"f": "SetFMUstate", "slot": 2}, _outputs(fmu),
                  {"f": "DoStep", "t": t, "h": 2e-4}, _outputs(fmu),
                  {"f": "FreeFMUstate", "slot": 0}, {"f": "FreeFMUstate", "slot": 2}] + _end()
        seqs.append(Sequence((f"deserialize {label}", j), calls))
    return seqs


def probe_large_inputs(fmu):
    """Controller: r (and y_pos) = +-1e308; plant: u = 1e308. Then fmi2DoStep must return fmi2Error
    or fmi2OK with finite outputs."""
    seqs = []
    if fmu.kind == "controller":
        cases = [{"r": 1e308}, {"r": -1e308}, {"y_pos": 1e308}, {"r": 1e308, "y_pos": -1e308, "y_vel": 1e308}]
    elif fmu.kind == "plant":
        cases = [{"u": 1e308}, {"u": 1e308, "d": 1e308}, {"n_pos": 1e308}]
    else:
        cases = []
    for j, values in enumerate(cases):
        calls, t = _start(fmu, steps=2)
        calls += _sets(fmu, values) + [{"f": "DoStep", "t": t, "h": 2e-4}, _outputs(fmu),
                                       {"f": "DoStep", "t": t + 2e-4, "h": 2e-4}, _outputs(fmu)] + _end()
        seqs.append(Sequence((f"large inputs {values}", j), calls))
    return seqs


def probe_plant_overflow(fmu):
    """The open-loop unstable plant with h = 1e3 (and 10, 1e9) from a non-zero state: fmi2Error."""
    seqs = []
    for j, h in enumerate([1e3, 10.0, 1e9]):
        calls, t = _start(fmu, steps=3, inputs={"u": 0.5})
        calls += [{"f": "DoStep", "t": t, "h": h}, _outputs(fmu)] + _end()
        seqs.append(Sequence((f"plant h={h:g}", j), calls))
    calls, t = _start(fmu, steps=0, inputs={"x0_pos": 1e-3})
    calls += [{"f": "DoStep", "t": t, "h": 1e3}, _outputs(fmu)] + _end()
    seqs.append(Sequence(("plant x0=1e-3 h=1e3", 0), calls))
    return seqs


def probe_null_component(fmu):
    """Every function with a NULL component: fmi2Error (FreeInstance: a no-op), no crash."""
    g = Generator(fmu, 0, 0)
    g.judge.m.phase = S_START
    seqs = []
    for j, f in enumerate(f for f in ALL_FUNCTIONS if f not in ("Instantiate", "GetVersion", "GetTypesPlatform")):
        g.calls = []
        g.any_call(f, null=True)
        seqs.append(Sequence((f"NULL component: fmi2{f}", j), [g.calls[0]]))
    return seqs
