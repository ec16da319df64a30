#!/usr/bin/env python3
"""Seeded fuzz test of FMI 2.0 co-simulation FMUs against the project's FMI contract.

    python tests/fmi_fuzz.py --fmus DIR [--sequences N] [--seed S] [--timeout SEC]
                             [--max-calls L] [--batch B] [--jobs J] [--only NAME:INDEX] [--show]

Four parts, usable as a library (``tests/test_fmi_fuzz.py``) and as this command:

* **runner** (the child, ``--child FILE``): dlopens ``binaries/linux64/<modelIdentifier>.so``
  of an extracted FMU with ctypes (RTLD_LOCAL), performs the calls of one or more
  sequences in order and prints one JSON line per call: status (Instantiate: whether
  the component is NULL), the values returned by getters, and the log messages
  logged during the call (formatted by fmpy's logger proxy, so a '%' in a message
  cannot hurt). The child imports only ctypes, json, os, sys, random and pathlib.
  Each batch of sequences runs in its own process; a crash (signal, non-zero exit,
  also at exit after the last fmi2FreeInstance) or a hang (no output for
  ``--timeout`` seconds) is attributed to the call in progress, and the sequences
  not yet run go on in a fresh process.
* **judge** (:class:`Judge`): a model of the contract (FMI 2.0, section 4.2.4, co-
  simulation state machine, with this project's refinements): for every call,
  whether it is legal in the current state, the expected status (or NULL/non-NULL),
  the next state, and what may be checked of the returned values.
* **generator** (:func:`generate`): seeded random sequences (numpy Generator seeded
  with ``(seed, index)``), a random walk that consults the judge for the state it
  believes the FMU is in: mostly legal paths, with detours into illegal calls, bad
  arguments, NULL components, invalid parameters and non-finite inputs.
* **CLI** (:func:`main`): per FMU, sequences run, calls checked and the count of each
  kind of mismatch; the first few mismatches in full; exit status 1 if any count is
  non-zero.

How the judge encodes the contract: :data:`ALLOWED` maps each function to the states in
which it is legal (outside them: fmi2Error, a log message naming the function and the
state, and the error state); the per-function ``Judge._x_<Function>`` methods then decide
argument errors (value references, causality, communication point, step size, NULL FMU
states, foreign or tampered serialized states), refusals by the model (invalid
parameters, h / Ts > 1e6, non-finite inputs, plant state overflow, predicted with the
exact ZOH of the plant), and the next state. Any fmi2Error puts the instance in the
error state (FMI 2.0, 2.1.3); a NULL component is always fmi2Error. Besides statuses the
judge keeps what is known of every value (set, start, or seen since the last change, per
"epoch"; FMU state snapshots share their epoch), so a value that changes without cause,
a restored state whose outputs differ, or a start value not restored by fmi2Reset is a
mismatch. Where the outcome depends on what cannot be predicted (inputs of 1e308, a
state near overflow) the judge accepts fmi2Error, or fmi2OK with finite outputs. After a
mismatch with side effects it stops judging that instance until fmi2Reset,
fmi2SetFMUstate of a known state, or fmi2FreeInstance.

Mismatch categories: crashes, hangs, illegal calls accepted (fmi2Error or NULL
expected, something else returned), legal calls refused (fmi2OK or non-NULL expected,
fmi2Error or NULL returned), NaN/inf returned with fmi2OK (except a non-finite value the
sequence itself set), wrong statuses (the rest, fmi2Fatal included), wrong values, missing
log messages, runner errors (bugs of this file). Counted at most once per call and
category.
"""

import ctypes
import json
import os
import sys

# ============================================================================================
# Child: the runner. Only the standard library's small modules are imported above this line's
# block; the parent's imports (numpy, scipy, fmpy) come after the child's entry point.
# ============================================================================================

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = {OK: "fmi2OK", WARNING: "fmi2Warning", DISCARD: "fmi2Discard", ERROR: "fmi2Error",
                FATAL: "fmi2Fatal", PENDING: "fmi2Pending"}
CHILD_ERROR_MARK = "FMI_FUZZ_CHILD_ERROR"

_vp = ctypes.c_void_p
_LOGGER = ctypes.CFUNCTYPE(None, _vp, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
_ALLOC = ctypes.CFUNCTYPE(_vp, ctypes.c_size_t, ctypes.c_size_t)
_FREE = ctypes.CFUNCTYPE(None, _vp)
_STEPFIN = ctypes.CFUNCTYPE(None, _vp, ctypes.c_int)


class _Callbacks(ctypes.Structure):
    _fields_ = [("logger", _LOGGER), ("allocateMemory", _ALLOC), ("freeMemory", _FREE),
                ("stepFinished", _STEPFIN), ("componentEnvironment", _vp)]


def _proto(lib):
    """argtypes/restype of every fmi2 function (pointers as void*, so None passes NULL)."""
    i, d, sz, s = ctypes.c_int, ctypes.c_double, ctypes.c_size_t, ctypes.c_char_p
    P = ctypes.POINTER
    table = {
        "fmi2GetTypesPlatform": (s, []), "fmi2GetVersion": (s, []),
        "fmi2Instantiate": (_vp, [s, i, s, s, _vp, i, i]),
        "fmi2FreeInstance": (None, [_vp]),
        "fmi2SetDebugLogging": (i, [_vp, i, sz, _vp]),
        "fmi2SetupExperiment": (i, [_vp, i, d, d, i, d]),
        "fmi2EnterInitializationMode": (i, [_vp]), "fmi2ExitInitializationMode": (i, [_vp]),
        "fmi2Terminate": (i, [_vp]), "fmi2Reset": (i, [_vp]),
        "fmi2GetReal": (i, [_vp, _vp, sz, _vp]), "fmi2GetInteger": (i, [_vp, _vp, sz, _vp]),
        "fmi2GetBoolean": (i, [_vp, _vp, sz, _vp]), "fmi2GetString": (i, [_vp, _vp, sz, _vp]),
        "fmi2SetReal": (i, [_vp, _vp, sz, _vp]), "fmi2SetInteger": (i, [_vp, _vp, sz, _vp]),
        "fmi2SetBoolean": (i, [_vp, _vp, sz, _vp]), "fmi2SetString": (i, [_vp, _vp, sz, _vp]),
        "fmi2GetFMUstate": (i, [_vp, P(_vp)]), "fmi2SetFMUstate": (i, [_vp, _vp]),
        "fmi2FreeFMUstate": (i, [_vp, P(_vp)]),
        "fmi2SerializedFMUstateSize": (i, [_vp, _vp, P(sz)]),
        "fmi2SerializeFMUstate": (i, [_vp, _vp, _vp, sz]),
        "fmi2DeSerializeFMUstate": (i, [_vp, _vp, sz, P(_vp)]),
        "fmi2GetDirectionalDerivative": (i, [_vp, _vp, sz, _vp, sz, _vp, _vp]),
        "fmi2SetRealInputDerivatives": (i, [_vp, _vp, sz, _vp, _vp]),
        "fmi2GetRealOutputDerivatives": (i, [_vp, _vp, sz, _vp, _vp]),
        "fmi2DoStep": (i, [_vp, d, d, i]), "fmi2CancelStep": (i, [_vp]),
        "fmi2GetStatus": (i, [_vp, i, P(i)]), "fmi2GetRealStatus": (i, [_vp, i, P(d)]),
        "fmi2GetIntegerStatus": (i, [_vp, i, P(i)]), "fmi2GetBooleanStatus": (i, [_vp, i, P(i)]),
        "fmi2GetStringStatus": (i, [_vp, i, P(s)]),
    }
    funcs = {}
    for name, (res, args) in table.items():
        f = getattr(lib, name, None)
        if f is None:
            continue
        f.restype, f.argtypes = res, args
        funcs[name] = f
    return funcs


def _addr(buf):
    return None if buf is None else ctypes.cast(buf, _vp)


def _num(x):
    """A float for JSON (NaN and infinities stay, as Python's json writes them)."""
    return float(x)


class Child:
    """Performs calls on one FMU binary; one instance per process."""

    def __init__(self, setup):
        import pathlib
        self.setup = setup
        self.root = pathlib.Path(setup["dir"])
        so = self.root / "binaries" / "linux64" / (setup["model_identifier"] + ".so")
        self.lib = ctypes.CDLL(str(so), mode=os.RTLD_NOW | os.RTLD_LOCAL)
        self.f = _proto(self.lib)
        libc = ctypes.CDLL(None)
        self.calloc = _ALLOC(("calloc", libc))
        self.free = _FREE(("free", libc))
        self.logger = _LOGGER(self._log)
        self.proxy = None
        if setup.get("proxy"):
            try:
                self.proxy = ctypes.CDLL(setup["proxy"]).addLoggerProxy
                self.proxy.argtypes, self.proxy.restype = [_vp], None
            except OSError:
                self.proxy = None
        self.keep = []              # every buffer handed to the FMU, alive until the process ends
        self.logs = []
        self.comp = None
        self.slots = {}             # slot -> c_void_p (an fmi2FMUstate)
        self.sizes = {}             # slot -> last size from fmi2SerializedFMUstateSize
        self.blobs = {}             # blob -> bytes or None

    # ---- logging ------------------------------------------------------------------------------
    def _log(self, env, name, status, category, message):
        try:
            dec = lambda b: None if b is None else b.decode("utf-8", "replace")  # noqa: E731
            self.logs.append({"s": int(status), "cat": dec(category), "msg": dec(message),
                              "name": dec(name)})
        except Exception as exc:  # never let an exception escape into C
            self.logs.append({"s": -1, "msg": f"(logger could not decode: {exc!r})"})

    # ---- argument helpers -------------------------------------------------------------------
    def _keep(self, obj):
        self.keep.append(obj)
        return obj

    def _str(self, s):
        if s is None:
            return None
        return self._keep(ctypes.create_string_buffer(s.encode("utf-8")))

    def _array(self, ctype, values):
        return self._keep((ctype * len(values))(*values))

    def resources(self, token):
        res = self.root / "resources"
        tokens = {
            "@right": res.as_uri(),
            "@right_slash": res.as_uri() + "/",
            "@escaped": res.parent.as_uri() + "/" + "".join("%%%02X" % b for b in b"resources"),
            "@other": (self.root / "binaries").as_uri(),
            "@nonexistent": "file:///nonexistent/fmi_fuzz/resources",
            "@path": str(res),
            "@empty": "",
            "@null": None,
        }
        return tokens[token] if token in tokens else token

    def guid(self, token):
        return {"@right": self.setup["guid"], "@wrong": self.setup["wrong_guid"],
                "@null": None}.get(token, token)

    def comp_for(self, call):
        return None if call.get("null") else self.comp

    # ---- the calls ----------------------------------------------------------------------------
    def call(self, call):
        fn = getattr(self, "do_" + call["f"], None)
        if fn is None:
            raise ValueError(f"unknown function {call['f']}")
        return fn(call)

    def do_GetVersion(self, call):
        v = self.f["fmi2GetVersion"]()
        return {"value": None if v is None else v.decode("utf-8", "replace")}

    def do_GetTypesPlatform(self, call):
        v = self.f["fmi2GetTypesPlatform"]()
        return {"value": None if v is None else v.decode("utf-8", "replace")}

    def do_Instantiate(self, call):
        cb = call.get("callbacks", "full")
        if cb == "null":
            cbp = None
        else:
            s = self._keep(_Callbacks())
            if cb == "full":
                s.logger = self.logger
                if self.proxy is not None:
                    self.proxy(ctypes.addressof(s))
            s.allocateMemory, s.freeMemory = self.calloc, self.free
            cbp = ctypes.addressof(s)
        c = self.f["fmi2Instantiate"](self._str(call.get("name", "fuzz")), int(call.get("type", 1)),
                                      self._str(self.guid(call.get("guid", "@right"))),
                                      self._str(self.resources(call.get("resources", "@right"))),
                                      cbp, int(call.get("visible", 0)), int(call.get("loggingOn", 0)))
        self.comp = c
        self.slots, self.sizes = {}, {}
        return {"null": c is None}

    def do_FreeInstance(self, call):
        c = self.comp_for(call)
        self.f["fmi2FreeInstance"](c)
        if not call.get("null"):
            self.comp = None
            self.slots, self.sizes = {}, {}
        return {"st": None}

    def do_SetDebugLogging(self, call):
        cats = call.get("categories", [])
        arr = None if not cats and call.get("nullarrays", True) else \
            self._array(ctypes.c_char_p, [c.encode() for c in cats])
        return {"st": self.f["fmi2SetDebugLogging"](self.comp_for(call), int(call.get("on", 1)),
                                                      len(cats), _addr(arr))}

    def do_SetupExperiment(self, call):
        return {"st": self.f["fmi2SetupExperiment"](
            self.comp_for(call), int(call.get("tolDefined", 0)), float(call.get("tol", 0.0)),
            float(call.get("start", 0.0)), int(call.get("stopDefined", 0)),
            float(call.get("stop", 0.0)))}

    def _simple(self, name, call):
        return {"st": self.f[name](self.comp_for(call))}

    def do_EnterInitializationMode(self, call):
        return self._simple("fmi2EnterInitializationMode", call)

    def do_ExitInitializationMode(self, call):
        return self._simple("fmi2ExitInitializationMode", call)

    def do_Terminate(self, call):
        return self._simple("fmi2Terminate", call)

    def do_Reset(self, call):
        return self._simple("fmi2Reset", call)

    def do_CancelStep(self, call):
        return self._simple("fmi2CancelStep", call)

    def _vrs(self, call):
        vrs = call.get("vrs", [])
        if not vrs and call.get("nullarrays"):
            return None, 0
        return self._array(ctypes.c_uint, vrs), len(vrs)

    def _get(self, name, ctype, fill, call, convert):
        vr, n = self._vrs(call)
        out = None if vr is None else self._array(ctype, [fill] * n)
        st = self.f[name](self.comp_for(call), _addr(vr), n, _addr(out))
        return {"st": st, "values": [] if out is None else [convert(v) for v in out]}

    def do_GetReal(self, call):
        return self._get("fmi2GetReal", ctypes.c_double, float("nan"), call, _num)

    def do_GetInteger(self, call):
        return self._get("fmi2GetInteger", ctypes.c_int, -2147483648, call, int)

    def do_GetBoolean(self, call):
        return self._get("fmi2GetBoolean", ctypes.c_int, 2, call, int)

    def do_GetString(self, call):
        return self._get("fmi2GetString", ctypes.c_char_p, None, call,
                         lambda b: None if b is None else b.decode("utf-8", "replace"))

    def _set(self, name, ctype, call, convert):
        vr, n = self._vrs(call)
        vals = call.get("values", [])
        arr = None if vr is None else self._array(ctype, [convert(v) for v in vals])
        return {"st": self.f[name](self.comp_for(call), _addr(vr), n, _addr(arr))}

    def do_SetReal(self, call):
        return self._set("fmi2SetReal", ctypes.c_double, call, float)

    def do_SetInteger(self, call):
        return self._set("fmi2SetInteger", ctypes.c_int, call, int)

    def do_SetBoolean(self, call):
        return self._set("fmi2SetBoolean", ctypes.c_int, call, int)

    def do_SetString(self, call):
        return self._set("fmi2SetString", ctypes.c_char_p, call,
                         lambda s: None if s is None else self._keep(s.encode("utf-8")))

    # ---- FMU state ----------------------------------------------------------------------------
    def _slot(self, k):
        if k not in self.slots:
            self.slots[k] = self._keep(_vp(None))
        return self.slots[k]

    def do_GetFMUstate(self, call):
        p = self._slot(call["slot"])
        st = self.f["fmi2GetFMUstate"](self.comp_for(call), ctypes.byref(p))
        return {"st": st, "slot_null": p.value is None}

    def do_SetFMUstate(self, call):
        p = self.slots.get(call.get("slot"))
        return {"st": self.f["fmi2SetFMUstate"](self.comp_for(call), None if p is None else p.value)}

    def do_FreeFMUstate(self, call):
        p = self._slot(call["slot"])
        st = self.f["fmi2FreeFMUstate"](self.comp_for(call), ctypes.byref(p))
        nulled = p.value is None
        if st == OK:
            p.value = None                 # never pass a freed state again, whatever the FMU did
        return {"st": st, "slot_null": nulled}

    def do_SerializedFMUstateSize(self, call):
        p = self.slots.get(call["slot"])
        size = ctypes.c_size_t(0)
        st = self.f["fmi2SerializedFMUstateSize"](self.comp_for(call), None if p is None else p.value,
                                                   ctypes.byref(size))
        if st in (OK, WARNING):
            self.sizes[call["slot"]] = size.value
        else:
            self.sizes.pop(call["slot"], None)
        return {"st": st, "size": size.value}

    def do_SerializeFMUstate(self, call):
        p = self.slots.get(call["slot"])
        n = max(0, self.sizes.get(call["slot"], 0) - int(call.get("shrink", 0)))
        guard = 256                           # bytes behind the buffer, to see writes past its end
        buf = self._keep(ctypes.create_string_buffer(n + guard))
        ctypes.memset(buf, 0xA5, n + guard)
        st = self.f["fmi2SerializeFMUstate"](self.comp_for(call), None if p is None else p.value,
                                             _addr(buf), n)
        tail = buf.raw[n:n + guard]
        past = max((j + 1 for j, b in enumerate(tail) if b != 0xA5), default=0)
        data = buf.raw[:n] if st in (OK, WARNING) else None
        self.blobs[call["blob"]] = data
        out = {"st": st, "len": n}
        if past:
            out["overflow"] = past
        if data is not None:
            out["head"] = data[:48].hex()
            if call.get("emit"):
                out["hex"] = data.hex()
        return out

    def make_bytes(self, src):
        """The bytes to deserialize, and a note of what was done to them."""
        import random
        if "hex" in src:
            return bytes.fromhex(src["hex"]), "hex"
        if "literal" in src:
            return src["literal"].encode("latin-1"), "literal"
        if "random" in src:
            n = src["random"]
            if isinstance(n, str):          # "blob:<b>": as long as that blob
                n = len(self.blobs.get(int(n.split(":")[1])) or b"x" * 64)
            return random.Random(src.get("seed", 0)).randbytes(n), f"random({n})"
        data = self.blobs.get(src["blob"])
        if data is None:
            return b"", "missing blob (empty)"
        t = src.get("tamper")
        if not t:
            return data, "blob"
        op = t["op"]
        rnd = random.Random(t.get("seed", 0))
        if op == "truncate":
            keep = len(data) // 2 if t.get("keep") == "half" else max(0, len(data) - 1)
            return data[:keep], f"truncated to {keep} of {len(data)}"
        if op == "append":
            return data + b"\x00junk", "appended 5 bytes"
        if op == "json":
            edited = self._json_edit(data, t, rnd)
            if edited is not None:
                return edited
            op = "flip"                      # not JSON: flip bytes instead
        # flip: invert k bytes in the second half
        k = max(1, int(t.get("count", 4)))
        half = len(data) // 2
        if len(data) - half <= 0:
            return data + b"\xff", "flip (empty: appended)"
        pos = sorted(rnd.sample(range(half, len(data)), min(k, len(data) - half)))
        b = bytearray(data)
        for q in pos:
            b[q] ^= 0xFF
        return bytes(b), f"flipped bytes {pos} of {len(data)}"

    def _json_edit(self, data, t, rnd):
        try:
            obj = json.loads(data.decode("utf-8"))
        except Exception:
            return None
        if not isinstance(obj, dict):
            return None
        edit = t.get("edit", "number")
        note = None
        if edit == "t_next" and "t_next" in obj:
            obj["t_next"], note = -1e308, "t_next = -1e308"
        elif edit == "Ts0" and isinstance(obj.get("values"), list) and t.get("vr") is not None \
                and t["vr"] < len(obj["values"]):
            obj["values"][t["vr"]], note = 0.0, f"values[{t['vr']}] = 0"
        elif edit == "initialized" and "initialized" in obj:
            obj["initialized"], note = "maybe", 'initialized = "maybe"'
        elif edit == "values_short" and isinstance(obj.get("values"), list) and obj["values"]:
            obj["values"], note = obj["values"][:-1], "values one short"
        if note is None:                      # any numeric leaf -> -1e308
            leaves = []

            def walk(o, path):
                if isinstance(o, dict):
                    for key, v in o.items():
                        walk(v, path + [key])
                elif isinstance(o, list):
                    for j, v in enumerate(o):
                        walk(v, path + [j])
                elif isinstance(o, (int, float)) and not isinstance(o, bool):
                    leaves.append(path)
            walk(obj, [])
            if not leaves:
                return None
            path = leaves[rnd.randrange(len(leaves))]
            o = obj
            for key in path[:-1]:
                o = o[key]
            o[path[-1]] = -1e308 if o[path[-1]] != -1e308 else 1e308
            note = f"{'/'.join(map(str, path))} = -1e308"
        return json.dumps(obj).encode("utf-8"), "json: " + note

    def do_DeSerializeFMUstate(self, call):
        data, note = self.make_bytes(call["src"])
        p = self._keep(_vp(None))
        self.slots[call["slot"]] = p
        buf = self._keep(ctypes.create_string_buffer(data + b"\0"))
        st = self.f["fmi2DeSerializeFMUstate"](self.comp_for(call), _addr(buf), len(data), ctypes.byref(p))
        return {"st": st, "slot_null": p.value is None, "bytes": len(data), "note": note}

    # ---- stepping, status, derivatives --------------------------------------------------------
    def do_DoStep(self, call):
        return {"st": self.f["fmi2DoStep"](self.comp_for(call), float(call["t"]), float(call["h"]),
                                           int(call.get("noSetPrior", 0)))}

    def _status(self, name, ctype, call, convert):
        v = ctype()
        st = self.f[name](self.comp_for(call), int(call["kind"]), ctypes.byref(v))
        return {"st": st, "value": convert(v.value)}

    def do_GetStatus(self, call):
        return self._status("fmi2GetStatus", ctypes.c_int, call, int)

    def do_GetRealStatus(self, call):
        return self._status("fmi2GetRealStatus", ctypes.c_double, call, _num)

    def do_GetIntegerStatus(self, call):
        return self._status("fmi2GetIntegerStatus", ctypes.c_int, call, int)

    def do_GetBooleanStatus(self, call):
        return self._status("fmi2GetBooleanStatus", ctypes.c_int, call, int)

    def do_GetStringStatus(self, call):
        return self._status("fmi2GetStringStatus", ctypes.c_char_p, call,
                            lambda b: None if b is None else b.decode("utf-8", "replace"))

    def do_GetDirectionalDerivative(self, call):
        vu, vk = call.get("unknowns", []), call.get("knowns", [])
        dvk = self._array(ctypes.c_double, [float(v) for v in call.get("dv", [1.0] * len(vk))])
        dvu = self._array(ctypes.c_double, [float("nan")] * len(vu))
        st = self.f["fmi2GetDirectionalDerivative"](
            self.comp_for(call), _addr(self._array(ctypes.c_uint, vu)), len(vu),
            _addr(self._array(ctypes.c_uint, vk)), len(vk), _addr(dvk), _addr(dvu))
        return {"st": st, "values": [float(v) for v in dvu]}

    def do_SetRealInputDerivatives(self, call):
        vrs = call.get("vrs", [])
        st = self.f["fmi2SetRealInputDerivatives"](
            self.comp_for(call), _addr(self._array(ctypes.c_uint, vrs)), len(vrs),
            _addr(self._array(ctypes.c_int, call.get("orders", [1] * len(vrs)))),
            _addr(self._array(ctypes.c_double, [float(v) for v in call.get("values", [0.0] * len(vrs))])))
        return {"st": st}

    def do_GetRealOutputDerivatives(self, call):
        vrs = call.get("vrs", [])
        out = self._array(ctypes.c_double, [float("nan")] * len(vrs))
        st = self.f["fmi2GetRealOutputDerivatives"](
            self.comp_for(call), _addr(self._array(ctypes.c_uint, vrs)), len(vrs),
            _addr(self._array(ctypes.c_int, call.get("orders", [1] * len(vrs)))), _addr(out))
        return {"st": st, "values": [float(v) for v in out]}


def _emit(obj):
    sys.stdout.write(json.dumps(obj, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def child_main(path):
    """Run the sequences of the JSON file ``path``; one output line per call."""
    try:
        with open(path) as f:
            job = json.load(f)
        child = Child(job["setup"])
        _emit({"ready": True})
        for k, seq in enumerate(job["sequences"]):
            _emit({"seq": k})
            for i, call in enumerate(seq):
                child.logs = []
                try:
                    out = child.call(call)
                except Exception as exc:   # a bug of the runner, reported as such
                    out = {"child_error": f"{type(exc).__name__}: {exc}"}
                out.update({"k": k, "i": i, "logs": child.logs})
                _emit(out)
            if child.comp is not None:      # never leave an instance to the next sequence
                child.logs = []
                child.f["fmi2FreeInstance"](child.comp)
                child.comp = None
                _emit({"k": k, "cleanup": True})
            _emit({"end": k})
        _emit({"done": True})
    except Exception:
        import traceback
        sys.stderr.write(CHILD_ERROR_MARK + "\n" + traceback.format_exc())
        sys.stderr.flush()
        return 3
    return 0


if __name__ == "__main__" and len(sys.argv) == 3 and sys.argv[1] == "--child":
    sys.exit(child_main(sys.argv[2]))

# ============================================================================================
# Parent: FMU description, judge, generator, driver, CLI.
# ============================================================================================

import argparse  # noqa: E402
import copy  # noqa: E402
import math  # noqa: E402
import select  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import zipfile  # noqa: E402
from collections import Counter  # noqa: E402
from concurrent.futures import ThreadPoolExecutor  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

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


def sname(st):
    if st is None:
        return "(no status)"
    return STATUS_NAMES.get(st, str(st)) if isinstance(st, int) else str(st)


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
# The FMU under test, read from its modelDescription
# ---------------------------------------------------------------------------------------------

@dataclass
class Var:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    start: object


@dataclass
class FmuInfo:
    path: Path
    name: str
    model_identifier: str
    guid: str
    flavour: str                        # "python" (pythonfmu + shim) or "native"
    kind: str                           # "controller", "plant" or "generic"
    variables: list
    by_key: dict                        # (type, vr) -> Var
    by_name: dict
    output_deps: dict                   # (type, vr) of an output -> set of (type, vr) or None (all)
    categories: list
    dir: Path = None                    # extracted folder (set by extract())

    @classmethod
    def read(cls, path):
        from fmpy import read_model_description
        path = Path(path)
        md = read_model_description(str(path))
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
        flavour = "python" if "binaries/linux64/libpythonfmu-export.so" in names else "native"
        variables = []
        for v in md.modelVariables:
            start = v.start
            if start is not None:
                start = {"Real": float, "Integer": int, "Boolean": lambda s: int(s in (True, "true", "1", 1)),
                         "String": str}.get(v.type, lambda s: s)(start)
            variables.append(Var(v.name, int(v.valueReference), v.type, v.causality or "local",
                                 v.variability or "continuous", start))
        by_key = {(v.type, v.vr): v for v in variables}
        by_name = {v.name: v for v in variables}
        deps = {}
        for u in md.outputs:
            key = (u.variable.type, int(u.variable.valueReference))
            deps[key] = None if u.dependencies is None else \
                {(d.type, int(d.valueReference)) for d in u.dependencies}
        names_set = set(by_name)
        if {"r", "y_pos", "y_vel", "u", "Ts", "q_int", "mode"} <= names_set:
            kind = "controller"
        elif {"u", "d", "n_pos", "n_vel", "x_pos", "x_vel", "x0_pos", "x0_vel", "a21", "b2"} <= names_set:
            kind = "plant"
        else:
            kind = "generic"
        return cls(path, path.stem, md.coSimulation.modelIdentifier, md.guid, flavour, kind,
                   variables, by_key, by_name, deps, [c.name for c in (md.logCategories or [])])

    def of(self, causality, type_=None):
        return [v for v in self.variables if v.causality == causality and (type_ is None or v.type == type_)]

    def extract(self, into):
        d = Path(into) / self.name
        if d.exists():
            shutil.rmtree(d)
        with zipfile.ZipFile(self.path) as z:
            z.extractall(d)
        self.dir = d
        return d

    def wrong_guid(self):
        g = self.guid
        j = max(i for i, ch in enumerate(g) if ch.isalnum())
        return g[:j] + ("0" if g[j] != "0" else "1") + g[j + 1:]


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
        "u_max": ("set", [float("inf"), 5.0, 20.0]), "anti_windup": ("set", [0, 1]),
        "travel": ("set", [float("inf"), 2.5e-3, 1e-4]), "du_max": ("set", [float("inf"), 500.0, 5e4]),
    },
    "plant": {
        "a11": _rel(0.8, 1.2), "a21": _rel(0.8, 1.2), "b2": _rel(0.8, 1.2),
        "x0_pos": ("lin", -2e-3, 2e-3), "x0_vel": ("lin", -1e-2, 1e-2),
        "u_max": ("set", [float("inf"), 0.5]), "travel": ("set", [2.5e-3, 1e-4, float("inf")]),
    },
    "generic": {},
}
NAN, INF = float("nan"), float("inf")
#: Limits: +INF (no limit) is valid, their start value.
LIMITS = {"u_max", "travel", "du_max"}
#: Known-invalid values: fmi2ExitInitializationMode must return fmi2Error.
INVALID = {
    "controller": {
        "r_u": [-1.0, 0.0], "Ts": [0.0, -2e-4, NAN, 1e4], "mode": [7, -1, 4], "design": [2],
        "q_pos": [-1.0], "q_vel": [-1.0], "reset_band": [0.0, 1.5], "switch_time": [-1.0],
        "ramp_time": [-1.0], "q_int": [NAN, INF], "a21": [NAN, -INF], "xm0_pos": [NAN],
        "u_max": [0.0, -5.0, NAN, -INF], "anti_windup": [2, -1], "travel": [0.0, -1e-3, NAN, -INF],
        "du_max": [0.0, -1.0, NAN, -INF],
    },
    "plant": {"a21": [NAN, INF], "b2": [NAN], "x0_pos": [INF, NAN], "x0_vel": [-INF],
              "u_max": [0.0, -1.0, NAN], "travel": [0.0, -1e-3, NAN, -INF], "delay": [-1, 1001],
              "force_model": [2, -1], "res_pos": [-1e-9, INF], "gap": [0.0, INF], "F_bias": [-1.0]},
    "generic": {},
}
#: Input scales (the generator draws N(0, scale)).
INPUT_SCALE = {"r": 1e-3, "y_pos": 1e-3, "y_vel": 1e-2, "u": 1.0, "d": 1.0, "n_pos": 1e-9,
               "n_vel": 1e-9}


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
        u = inputs["u"] if u_max is None or not math.isfinite(inputs["u"]) else min(max(inputs["u"], -u_max), u_max)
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
        if travel is not None and math.isfinite(travel) and abs(xn[0]) >= travel:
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
# Driving children
# ---------------------------------------------------------------------------------------------

@dataclass
class SeqRun:
    """What the child reported for one sequence."""
    results: list                         # one dict per call performed
    fault: dict = None                    # {"kind": "crash"|"hang"|"exit crash"|"exit hang"|"runner", ...}


def _proxy_path():
    try:
        import fmpy
        p = Path(fmpy.__file__).parent / "logging" / "linux64" / "logging.so"
        return str(p) if p.exists() else None
    except Exception:
        return None


def _setup(fmu):
    return {"dir": str(fmu.dir), "model_identifier": fmu.model_identifier, "guid": fmu.guid,
            "wrong_guid": fmu.wrong_guid(), "proxy": _proxy_path()}


def _drive(fmu, calls_list, timeout, workdir):
    """One child process over ``calls_list``; returns (lines, rc, hang, stderr tail)."""
    fd, job = tempfile.mkstemp(suffix=".json", dir=workdir)
    with os.fdopen(fd, "w") as f:
        json.dump({"setup": _setup(fmu), "sequences": calls_list}, f)
    err = tempfile.TemporaryFile(dir=workdir)
    proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--child", job],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=err,
                            cwd=workdir)
    lines, buf, hang = [], b"", False
    out = proc.stdout.fileno()
    deadline = time.monotonic() + timeout
    try:
        while True:
            left = deadline - time.monotonic()
            ready = select.select([out], [], [], max(0.0, left))[0] if left > 0 else []
            if not ready:
                hang = True
                proc.kill()
                break
            chunk = os.read(out, 1 << 16)
            if not chunk:
                break
            buf += chunk
            *complete, buf = buf.split(b"\n")
            for line in complete:
                if line.strip():
                    lines.append(json.loads(line))
            deadline = time.monotonic() + timeout
        rc = proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        err.seek(0)
        tail = err.read()[-3000:].decode("utf-8", "replace")
        err.close()
        os.unlink(job)
    return lines, rc, hang, tail


def run_sequences(fmu, sequences, timeout=10.0, batch=10, workdir=None):
    """Run ``sequences`` (lists of calls) in child processes, ``batch`` per process; a crash or
    hang ends the process and the sequences after it go on in a new one. Returns SeqRuns."""
    runs = [None] * len(sequences)
    todo = 0
    while todo < len(sequences):
        chunk = list(range(todo, min(len(sequences), todo + batch)))
        lines, rc, hang, tail = _drive(fmu, [sequences[j] for j in chunk], timeout, workdir)
        results = {k: [] for k in range(len(chunk))}
        ended, done, current = set(), False, None
        for obj in lines:
            if "seq" in obj:
                current = obj["seq"]
            elif "end" in obj:
                ended.add(obj["end"])
            elif "done" in obj:
                done = True
            elif "i" in obj:
                results[obj["k"]].append(obj)
        for k in range(len(chunk)):
            if k in ended:
                runs[chunk[k]] = SeqRun(results[k])
        signal = f"signal {-rc}" if rc is not None and rc < 0 else f"exit status {rc}"
        if current is not None and current not in ended:
            kind = "runner" if CHILD_ERROR_MARK in tail else ("hang" if hang else "crash")
            runs[chunk[current]] = SeqRun(results[current], {
                "kind": kind, "call": len(results[current]), "how": "no output" if hang else signal,
                "stderr": tail, "batch_position": current})
            todo = chunk[current] + 1
            continue
        if not done or hang or rc != 0:
            last = max(ended) if ended else None
            if last is None:                                   # died before the first sequence
                kind = "runner" if CHILD_ERROR_MARK in tail else ("hang" if hang else "crash")
                runs[chunk[0]] = SeqRun([], {"kind": kind, "call": 0, "how": signal, "stderr": tail,
                                             "batch_position": 0})
                todo = chunk[0] + 1
                continue
            kind = "runner" if CHILD_ERROR_MARK in tail else ("exit hang" if hang else "exit crash")
            runs[chunk[last]].fault = {"kind": kind, "call": len(runs[chunk[last]].results),
                                       "how": "no exit" if hang else signal, "stderr": tail,
                                       "batch_position": last, "batch": len(chunk)}
            missing = [j for j in chunk if runs[j] is None]
            if missing:
                todo = missing[0]
                continue
        todo = chunk[-1] + 1
    return runs


# ---------------------------------------------------------------------------------------------
# Judging runs
# ---------------------------------------------------------------------------------------------

@dataclass
class Mismatch:
    fmu: str
    seq: tuple
    call: int
    category: str
    text: str
    calls: list
    result: dict = None
    phase: str = None

    def describe(self, fmus_dir=None, max_context=6):
        lines = [f"[{self.fmu} sequence {self.seq[0]}:{self.seq[1]} call {self.call}] {self.category}: {self.text}"]
        if self.call < len(self.calls):
            lines.append(f"    call: {fmt_call(self.calls[self.call])}   (judge's state: {self.phase})")
        if self.result:
            logs = self.result.get("logs") or []
            extra = {k: v for k, v in self.result.items() if k not in ("k", "i", "logs", "st", "null")}
            if extra:
                lines.append(f"    returned: {json.dumps(extra)[:300]}")
            for rec in logs[:4]:
                lines.append(f"    log [{sname(rec.get('s'))}] {str(rec.get('msg'))[:300]}")
            if not logs:
                lines.append("    log: (no message)")
        lo = max(0, self.call - max_context)
        if lo < self.call:
            lines.append("    before: " + "; ".join(fmt_call(c) for c in self.calls[lo:self.call]))
        if isinstance(self.seq[0], int):
            where = f"--fmus {fmus_dir}" if fmus_dir else "--fmus DIR"
            lines.append(f"    reproduce: python tests/fmi_fuzz.py {where} --seed {self.seq[0]} "
                         f"--only {self.fmu}:{self.seq[1]} --show")
        return "\n".join(lines)


def fmt_call(c):
    f = c["f"]
    args = {k: v for k, v in c.items() if k != "f"}
    if args.pop("null", False):
        args = {"c": "NULL", **args}
    inner = ", ".join(f"{k}={v!r}" for k, v in args.items())
    if len(inner) > 240:
        inner = inner[:200] + f"... ({len(inner)} characters)"
    return f"fmi2{f}({inner})"


@dataclass
class Report:
    fmu: str
    sequences: int = 0
    calls: int = 0
    checked: int = 0
    counts: Counter = field(default_factory=Counter)
    which: dict = field(default_factory=lambda: {c: Counter() for c in CATEGORIES})
    mismatches: list = field(default_factory=list)
    coverage: Counter = field(default_factory=Counter)
    kinds: Counter = field(default_factory=Counter)      # expectations by kind (legal, illegal, ...)
    compared: int = 0                                     # values compared with a known value

    def add(self, m):
        self.counts[m.category] += 1
        self.mismatches.append(m)
        f = f"fmi2{m.calls[m.call]['f']}" if m.call < len(m.calls) else "process exit"
        self.which[m.category][f"{f} in {m.phase}" if m.category == ILLEGAL_ACCEPTED else f] += 1

    @property
    def failed(self):
        return any(self.counts[c] for c in CATEGORIES)

    def merge(self, other):
        self.sequences += other.sequences
        self.calls += other.calls
        self.checked += other.checked
        self.counts.update(other.counts)
        for c in CATEGORIES:
            self.which[c].update(other.which[c])
        self.mismatches += other.mismatches
        self.coverage.update(other.coverage)
        self.kinds.update(other.kinds)
        self.compared += other.compared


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


def fuzz_fmu(fmu, sequences, timeout=10.0, batch=10, workdir=None):
    runs = run_sequences(fmu, [s.calls for s in sequences], timeout, batch, workdir)
    report = Report(fmu.name)
    for seq, run in zip(sequences, runs):
        judge_run(fmu, seq, run, report)
    return report


def prepare(fmu_paths, workdir):
    infos = []
    for p in fmu_paths:
        info = FmuInfo.read(p)
        info.extract(workdir)
        infos.append(info)
    return infos


def fuzz(fmus, n, seed=0, timeout=10.0, batch=10, jobs=2, max_calls=40, workdir=None, only=None):
    """Generate and run ``n`` sequences per FMU (or only the indices in ``only[name]``); one
    Report per FMU. Batches of all FMUs run ``jobs`` at a time."""
    tasks = []
    for fmu in fmus:
        indices = only.get(fmu.name, []) if only is not None else range(n)
        seqs = [generate(fmu, seed, j, max_calls) for j in indices]
        for a in range(0, len(seqs), batch):
            tasks.append((fmu, seqs[a:a + batch]))

    def work(task):
        fmu, seqs = task
        return fmu.name, fuzz_fmu(fmu, seqs, timeout, batch, workdir)

    reports = {fmu.name: Report(fmu.name) for fmu in fmus}
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        for name, rep in pool.map(work, tasks):
            reports[name].merge(rep)
    for rep in reports.values():
        rep.mismatches.sort(key=lambda m: (m.seq[1], m.call))
    return [reports[f.name] for f in fmus]


def format_report(rep, fmu=None, show=5, fmus_dir=None):
    head = f"{rep.fmu}" + (f" ({fmu.flavour} flavour, {fmu.kind})" if fmu else "")
    kinds = ", ".join(f"{k} {v}" for k, v in rep.kinds.most_common())
    lines = [f"{head}: {rep.sequences} sequences, {rep.calls} calls, {rep.checked} checked "
             f"({kinds}), {rep.compared} returned values compared with known ones"]
    for c in CATEGORIES:
        which = ", ".join(f"{k}: {v}" for k, v in rep.which[c].most_common(6))
        lines.append(f"  {c:<30} {rep.counts[c]:>6}" + (f"   ({which})" if which else ""))
    firsts, seen = [], Counter()
    for m in rep.mismatches:                 # the first few, at most two per category
        if seen[m.category] < 2:
            seen[m.category] += 1
            firsts.append(m)
        if len(firsts) >= show:
            break
    if firsts:
        lines.append("  first mismatches:")
        for m in firsts:
            lines.append("  " + m.describe(fmus_dir).replace("\n", "\n  "))
    return "\n".join(lines)


def show_trace(fmu, seq, run, out=sys.stdout):
    """Every call of a sequence with the judge's expectation and the FMU's answer."""
    judge = Judge(fmu)
    for i, call in enumerate(seq.calls):
        phase = judge.m.phase
        exp = judge.expect(call)
        if i >= len(run.results):
            what = f" ({run.fault['kind']}: {run.fault['how']})" if run.fault and i == run.fault['call'] else ""
            print(f"{i:3d} [{phase}] {fmt_call(call)}  -> not performed{what}", file=out)
            if len(seq.calls) > i + 1:
                print(f"    ... and {len(seq.calls) - i - 1} more call(s) not performed", file=out)
            break
        res = run.results[i]
        probs = judge.advance(call, exp, res)
        expected = "unchecked" if not exp.checked else "/".join(sname(s) for s in exp.statuses)
        got = sname(Judge._actual(call["f"], res))
        extra = ""
        if "values" in res:
            extra = f" values={res['values']}"
        elif "value" in res:
            extra = f" value={res['value']!r}"
        print(f"{i:3d} [{phase}] {fmt_call(call)}  expected {expected}, got {got}{extra}", file=out)
        for rec in res.get("logs", []):
            print(f"      log [{sname(rec.get('s'))}] {rec.get('msg')}", file=out)
        for cat, text in probs:
            print(f"      MISMATCH {cat}: {text}", file=out)
    if run.fault:
        print(f"fault: {run.fault['kind']} ({run.fault['how']}) at call {run.fault['call']}", file=out)
        if run.fault.get("stderr"):
            print(run.fault["stderr"][-1500:], file=out)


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


def foreign_state_hex(other, timeout=20.0, workdir=None):
    """A serialized state of another FMU (to be refused by this one)."""
    calls, t = _start(other, steps=2)
    calls += [{"f": "GetFMUstate", "slot": 0}, {"f": "SerializedFMUstateSize", "slot": 0},
              {"f": "SerializeFMUstate", "slot": 0, "blob": 0, "emit": True}] + _end()
    runs = run_sequences(other, [calls], timeout, 1, workdir)
    for res in runs[0].results:
        if "hex" in res:
            return res["hex"]
    return None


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


def run_probe(fmu, sequences, timeout=20.0, workdir=None):
    """Run probe sequences in one child (a crash restarts it for the rest); one Report."""
    runs = run_sequences(fmu, [s.calls for s in sequences], timeout, len(sequences), workdir)
    report = Report(fmu.name)
    for seq, run in zip(sequences, runs):
        judge_run(fmu, seq, run, report)
    return report


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmus", required=True, help="folder with the *.fmu to test")
    ap.add_argument("--sequences", type=int, default=100, help="sequences per FMU (default 100)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=10.0,
                    help="seconds without progress (one call, or the exit) before a hang is declared")
    ap.add_argument("--max-calls", type=int, default=40, help="calls per sequence, at most (about)")
    ap.add_argument("--batch", type=int, default=10, help="sequences per child process")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="child processes at a time")
    ap.add_argument("--show-mismatches", type=int, default=6, help="mismatches printed in full per FMU")
    ap.add_argument("--only", action="append", default=None, metavar="NAME:INDEX",
                    help="run only this sequence (repeatable); NAME is the FMU file's stem")
    ap.add_argument("--show", action="store_true", help="print every call of the --only sequences")
    ap.add_argument("--dump", metavar="FILE", help="write the --only sequences' calls as JSON")
    ap.add_argument("--coverage", action="store_true", help="print (function, state) pairs reached")
    args = ap.parse_args(argv)

    paths = sorted(Path(args.fmus).glob("*.fmu"))
    if not paths:
        print(f"fmi_fuzz: no *.fmu in {args.fmus}", file=sys.stderr)
        return 2
    only = None
    if args.only:
        only = {}
        for item in args.only:
            name, _, idx = item.rpartition(":")
            only.setdefault(name, []).append(int(idx))
        paths = [p for p in paths if p.stem in only]
    workdir = tempfile.mkdtemp(prefix="fmi_fuzz_")
    try:
        fmus = prepare(paths, workdir)
        if args.dump and only:
            seqs = {f"{f.name}:{j}": generate(f, args.seed, j, args.max_calls).calls
                    for f in fmus for j in only.get(f.name, [])}
            Path(args.dump).write_text(json.dumps(seqs, indent=1))
        t0 = time.monotonic()
        if args.show and only:
            failed = False
            for f in fmus:
                for j in only.get(f.name, []):
                    seq = generate(f, args.seed, j, args.max_calls)
                    run = run_sequences(f, [seq.calls], args.timeout, 1, workdir)[0]
                    print(f"== {f.name} sequence {args.seed}:{j} ({f.flavour} flavour)")
                    show_trace(f, seq, run)
                    rep = Report(f.name)
                    judge_run(f, seq, run, rep)
                    failed |= rep.failed
            return 1 if failed else 0
        reports = fuzz(fmus, args.sequences, args.seed, args.timeout, args.batch, args.jobs,
                       args.max_calls, workdir, only)
        elapsed = time.monotonic() - t0
        failed = False
        for f, rep in zip(fmus, reports):
            print(format_report(rep, f, args.show_mismatches, args.fmus))
            if args.coverage:
                reached = sorted(rep.coverage.items())
                print("  coverage: " + ", ".join(f"{k[0]}@{k[1]}={v}" for k, v in reached))
                missing = [fn for fn in ALL_FUNCTIONS if not any(k[0] == fn for k in rep.coverage)]
                if missing:
                    print("  functions never called: " + ", ".join(missing))
            print()
            failed |= rep.failed
        total = sum(r.calls for r in reports)
        print(f"{len(fmus)} FMUs, {sum(r.sequences for r in reports)} sequences, {total} calls in "
              f"{elapsed:.1f} s; " + ("MISMATCHES FOUND" if failed else "no mismatch"))
        return 1 if failed else 0
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
