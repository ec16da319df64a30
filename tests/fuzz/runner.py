"""The runner: child processes that perform FMI call sequences on an extracted FMU's binary
through ctypes, with timeouts (see the package's docstring).

The parent reads and extracts the FMUs (:func:`prepare`, :class:`FmuInfo`) and drives children
(:func:`run_sequences`); the child is this file run as a script, ``runner.py --child FILE``
(:func:`child_main`). This module imports neither the judge nor the report.
"""

import ctypes
import json
import os
import sys

if __package__:
    from .common import OK, WARNING
else:                                   # the child: this file run as a script, its folder on sys.path
    from common import OK, WARNING

# ============================================================================================
# Child: the runner. Only the standard library's small modules (and common.py, which imports
# nothing) are imported above this line's block; the parent's imports come after the child's
# entry point (and fmpy only inside FmuInfo.read).
# ============================================================================================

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
# Parent: FMU description, preparing FMUs, driving children.
# ============================================================================================

import select  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import zipfile  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from xml.etree import ElementTree  # noqa: E402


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
    fmi_version: str = "2.0"            # the modelDescription's fmiVersion ("3.0": runner3.py's child)

    @classmethod
    def read(cls, path):
        from fmpy import read_model_description
        path = Path(path)
        md = read_model_description(str(path))
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            # The log categories from the XML itself: fmpy's ModelDescription has them only
            # from fmpy 0.3.28 on, and pyproject.toml allows fmpy 0.3.20.
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
        categories = [c.get("name") for c in root.iterfind("LogCategories/Category")]
        flavour = "python" if any(n.endswith("/libpythonfmu-export.so") for n in names) else "native"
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
                   variables, by_key, by_name, deps, categories,
                   fmi_version=root.get("fmiVersion", "2.0"))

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


def prepare(fmu_paths, workdir):
    infos = []
    for p in fmu_paths:
        info = FmuInfo.read(p)
        info.extract(workdir)
        infos.append(info)
    return infos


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
    script = os.path.abspath(__file__)
    if str(getattr(fmu, "fmi_version", "2.0")).startswith("3"):
        script = os.path.join(os.path.dirname(script), "runner3.py")
    proc = subprocess.Popen([sys.executable, script, "--child", job],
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
