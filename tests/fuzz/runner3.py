"""The FMI 3.0 child: performs fmi3 call sequences on an extracted FMI 3.0 FMU's binary through
ctypes (run as ``runner3.py --child FILE`` by :func:`runner.run_sequences`, which picks this
script for an FMU whose modelDescription says fmiVersion="3.0"). The same protocol as the FMI
2.0 child (runner.py): one JSON line per call with the status, the values returned and the
log messages logged during the call. Imports only the standard library's small modules.

A call is a dict ``{"f": "fmi3<Function>", ...}``; ``"null": true`` passes a NULL instance.
FMU states live in numbered slots (fmi3FMUState pointers), serialized states in numbered blobs
(bytes, kept across instances of one sequence); FreeInstance drops the slots.
"""

import ctypes
import json
import os
import sys

CHILD_ERROR_MARK = "FMI_FUZZ_CHILD_ERROR"

_vp = ctypes.c_void_p
_b = ctypes.c_bool
_d = ctypes.c_double
_u32 = ctypes.c_uint32
_sz = ctypes.c_size_t
_P = ctypes.POINTER
_LOG3 = ctypes.CFUNCTYPE(None, _vp, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)

_SIGS = {
    "fmi3InstantiateCoSimulation": (_vp, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, _b, _b, _b,
                                          _b, _vp, _sz, _vp, _LOG3, _vp]),
    "fmi3FreeInstance": (None, [_vp]),
    "fmi3SetDebugLogging": (ctypes.c_int, [_vp, _b, _sz, _vp]),
    "fmi3EnterInitializationMode": (ctypes.c_int, [_vp, _b, _d, _d, _b, _d]),
    "fmi3ExitInitializationMode": (ctypes.c_int, [_vp]),
    "fmi3EnterEventMode": (ctypes.c_int, [_vp]),
    "fmi3EnterStepMode": (ctypes.c_int, [_vp]),
    "fmi3Terminate": (ctypes.c_int, [_vp]),
    "fmi3Reset": (ctypes.c_int, [_vp]),
    "fmi3UpdateDiscreteStates": (ctypes.c_int, [_vp] + [_P(_b)] * 5 + [_P(_d)]),
    "fmi3GetFloat64": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(_d), _sz]),
    "fmi3SetFloat64": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(_d), _sz]),
    "fmi3GetInt32": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(ctypes.c_int32), _sz]),
    "fmi3SetInt32": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(ctypes.c_int32), _sz]),
    "fmi3GetBoolean": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(_b), _sz]),
    "fmi3SetBoolean": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(_b), _sz]),
    "fmi3GetClock": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(_b)]),
    "fmi3SetClock": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(_b)]),
    "fmi3GetIntervalDecimal": (ctypes.c_int, [_vp, _P(_u32), _sz, _P(_d), _P(ctypes.c_int)]),
    "fmi3DoStep": (ctypes.c_int, [_vp, _d, _d, _b, _P(_b), _P(_b), _P(_b), _P(_d)]),
    "fmi3GetFMUState": (ctypes.c_int, [_vp, _P(_vp)]),
    "fmi3SetFMUState": (ctypes.c_int, [_vp, _vp]),
    "fmi3FreeFMUState": (ctypes.c_int, [_vp, _P(_vp)]),
    "fmi3SerializedFMUStateSize": (ctypes.c_int, [_vp, _vp, _P(_sz)]),
    "fmi3SerializeFMUState": (ctypes.c_int, [_vp, _vp, _vp, _sz]),
    "fmi3DeserializeFMUState": (ctypes.c_int, [_vp, _vp, _sz, _P(_vp)]),
}
_GET = {"fmi3GetFloat64": (_d, float), "fmi3GetInt32": (ctypes.c_int32, int), "fmi3GetBoolean": (_b, bool)}
_SET = {"fmi3SetFloat64": (_d, float), "fmi3SetInt32": (ctypes.c_int32, int), "fmi3SetBoolean": (_b, bool)}


class Child3:
    def __init__(self, setup):
        import pathlib
        self.setup = setup
        self.root = pathlib.Path(setup["dir"])
        so = self.root / "binaries" / "x86_64-linux" / (setup["model_identifier"] + ".so")
        if not so.exists():
            so = self.root / "binaries" / "linux64" / (setup["model_identifier"] + ".so")
        self.lib = ctypes.CDLL(str(so), mode=os.RTLD_NOW | os.RTLD_LOCAL)
        self.f = {}
        for name, (res, args) in _SIGS.items():
            fn = getattr(self.lib, name)
            fn.restype, fn.argtypes = res, args
            self.f[name] = fn
        self.logger = _LOG3(self._log)
        self.logs, self.keep = [], []
        self.comp = None
        self.slots, self.blobs = {}, {}

    def _log(self, env, status, category, message):
        try:
            dec = lambda b: None if b is None else b.decode("utf-8", "replace")  # noqa: E731
            self.logs.append({"s": int(status), "cat": dec(category), "msg": dec(message)})
        except Exception as exc:
            self.logs.append({"s": -1, "msg": f"(logger could not decode: {exc!r})"})

    def inst(self, call):
        return None if call.get("null") else self.comp

    def call(self, call):
        f = call["f"]
        if f == "fmi3InstantiateCoSimulation":
            tok = {"@right": self.setup["guid"], "@wrong": self.setup["wrong_guid"], "@null": None}[call["token"]]
            tok = None if tok is None else tok.encode()
            res = str(self.root / "resources").encode() + b"/"   # FMI 3.0: a path, not a URI
            c = self.f[f](call.get("name", "fuzz").encode(), tok, res, False, bool(call["logging"]),
                          bool(call["event"]), False, None, 0, None, self.logger, None)
            self.comp = c
            return {"null_inst": not c}
        if f == "fmi3FreeInstance":
            if not call.get("null"):
                self.f[f](self.comp)
                self.comp, self.slots = None, {}
            else:
                self.f[f](None)
            return {}
        c = self.inst(call)
        if f == "fmi3SetDebugLogging":
            return {"st": self.f[f](c, bool(call["on"]), 0, None)}
        if f == "fmi3EnterInitializationMode":
            stop = call.get("stop")
            return {"st": self.f[f](c, False, 0.0, float(call["start"]), stop is not None,
                                    float(stop) if stop is not None else 0.0)}
        if f in ("fmi3ExitInitializationMode", "fmi3EnterEventMode", "fmi3EnterStepMode",
                 "fmi3Terminate", "fmi3Reset"):
            return {"st": self.f[f](c)}
        if f == "fmi3UpdateDiscreteStates":
            bs = [_b(True) for _ in range(5)]
            nt = _d(-1.0)
            st = self.f[f](c, *[ctypes.byref(x) for x in bs], ctypes.byref(nt))
            return {"st": st, "flags": [bool(x.value) for x in bs], "next": nt.value}
        vrs = call.get("vrs", [])
        vra = (_u32 * max(1, len(vrs)))(*vrs)
        if f in _GET:
            ct, conv = _GET[f]
            nv = call.get("nv", len(vrs))
            out = (ct * max(1, nv, len(vrs)))()
            st = self.f[f](c, vra, len(vrs), out, nv)
            return {"st": st, "values": [conv(out[k]) for k in range(len(vrs))] if st == 0 else None}
        if f in _SET:
            ct, conv = _SET[f]
            vals = [conv(v) for v in call["values"]]
            arr = (ct * max(1, len(vals)))(*vals)
            return {"st": self.f[f](c, vra, len(vrs), arr, call.get("nv", len(vals)))}
        if f == "fmi3SetClock":
            arr = (_b * max(1, len(vrs)))(*call["values"])
            return {"st": self.f[f](c, vra, len(vrs), arr)}
        if f == "fmi3GetClock":
            arr = (_b * max(1, len(vrs)))()
            st = self.f[f](c, vra, len(vrs), arr)
            return {"st": st, "values": [bool(arr[k]) for k in range(len(vrs))] if st == 0 else None}
        if f == "fmi3GetIntervalDecimal":
            iv = (_d * max(1, len(vrs)))()
            q = (ctypes.c_int * max(1, len(vrs)))()
            st = self.f[f](c, vra, len(vrs), iv, q)
            return {"st": st, "values": [iv[k] for k in range(len(vrs))] if st == 0 else None,
                    "qualifiers": [q[k] for k in range(len(vrs))] if st == 0 else None}
        if f == "fmi3DoStep":
            bs = [_b(True) for _ in range(3)]
            last = _d(-1.0)
            st = self.f[f](c, float(call["t"]), float(call["h"]), True, *[ctypes.byref(x) for x in bs],
                           ctypes.byref(last))
            return {"st": st, "flags": [bool(x.value) for x in bs], "last": last.value}
        if f == "fmi3GetFMUState":
            slot = self.slots.setdefault(call["slot"], _vp(None))
            return {"st": self.f[f](c, ctypes.byref(slot))}
        if f == "fmi3SetFMUState":
            slot = self.slots.get(call["slot"], _vp(None))
            return {"st": self.f[f](c, slot)}
        if f == "fmi3FreeFMUState":
            slot = self.slots.setdefault(call["slot"], _vp(None))
            return {"st": self.f[f](c, ctypes.byref(slot))}
        if f == "fmi3SerializedFMUStateSize":
            size = _sz(0)
            st = self.f[f](c, self.slots.get(call["slot"], _vp(None)), ctypes.byref(size))
            return {"st": st, "size": size.value if st == 0 else None}
        if f == "fmi3SerializeFMUState":
            size = _sz(0)
            self.f["fmi3SerializedFMUStateSize"](c, self.slots.get(call["slot"], _vp(None)), ctypes.byref(size))
            n = max(0, size.value - (1 if call.get("short") else 0))
            buf = (ctypes.c_uint8 * max(1, n))()
            self.logs = []                    # only the logs of the call itself
            st = self.f[f](c, self.slots.get(call["slot"], _vp(None)), buf, n)
            if st == 0:
                self.blobs[call["blob"]] = bytes(buf[:n])
            return {"st": st, "size": n}
        if f == "fmi3DeserializeFMUState":
            data = self.blobs.get(call["blob"], b"")
            cor = call.get("corrupt")
            if cor == "truncate":
                data = data[:len(data) // 2]
            elif cor:
                at = int(cor[0] * len(data)) % max(1, len(data))
                data = data[:at] + bytes([data[at] ^ cor[1]]) + data[at + 1:] if data else data
            buf = (ctypes.c_uint8 * max(1, len(data)))(*data)
            slot = self.slots.setdefault(call["slot"], _vp(None))
            return {"st": self.f[f](c, buf, len(data), ctypes.byref(slot))}
        raise ValueError(f"unknown function {f}")


def _emit(obj):
    sys.stdout.write(json.dumps(obj, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def child_main(path):
    try:
        with open(path) as f:
            job = json.load(f)
        child = Child3(job["setup"])
        _emit({"ready": True})
        for k, seq in enumerate(job["sequences"]):
            _emit({"seq": k})
            child.blobs = {}
            for i, call in enumerate(seq):
                child.logs = []
                try:
                    out = child.call(call)
                except Exception as exc:
                    out = {"child_error": f"{type(exc).__name__}: {exc}"}
                out.update({"k": k, "i": i, "logs": child.logs})
                _emit(out)
            if child.comp:
                child.f["fmi3FreeInstance"](child.comp)
                child.comp, child.slots = None, {}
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
