"""The stepping loop in C (harness/fastloop.c), compiled on first use with the C compiler.

The FMI calls of a communication step cost about 0.1 us each in C; through
ctypes from a Python loop about 0.5 us, which dominates the native FMUs'
step. :func:`loop` returns the compiled function, or None where there is no
compiler (then :class:`~.master.Algorithm` steps in Python, the same
calls in the same order). ``MULTISCALE_FASTLOOP=0`` in the environment keeps
the Python loop.
"""

import ctypes
import os
from pathlib import Path

from .files import compile_c

__all__ = ["loop", "realtime_loop", "Port", "ports_of"]

SOURCE = Path(__file__).resolve().parent / "fastloop.c"
_P = ctypes.POINTER
_LOOP = []
_RT = []


class Port(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
                ("in_vrs", _P(ctypes.c_uint)), ("out_vrs", _P(ctypes.c_uint)),
                ("in_rows", _P(ctypes.c_double)), ("out_rows", _P(ctypes.c_double)),
                ("n_in", ctypes.c_int), ("n_out", ctypes.c_int),
                ("n_links", ctypes.c_int), ("link_col", _P(ctypes.c_int)),
                ("link_port", _P(ctypes.c_int)), ("link_scol", _P(ctypes.c_int)),
                ("link_same", _P(ctypes.c_int)),
                ("n_sources", ctypes.c_int), ("source_col", _P(ctypes.c_int)),
                ("source", _P(_P(ctypes.c_double))),
                ("get_boolean", ctypes.c_void_p), ("bout_vrs", _P(ctypes.c_uint)),
                ("bout_rows", _P(ctypes.c_int)), ("n_bout", ctypes.c_int), ("fmi", ctypes.c_int)]


def _build():
    if os.environ.get("MULTISCALE_FASTLOOP") == "0":
        return None
    try:
        library = compile_c(SOURCE, "fastloop", ["-shared", "-fPIC", "-O2"])
    except RuntimeError:
        return None                               # no compiler: the Python loop
    # PyDLL: called with the GIL held, as the Python loop's calls are. Released, every call
    # of a pythonfmu FMU would take it back, and any other Python thread (a Dask worker's
    # event loop) would get it in between: each call then waits for the switch interval.
    lib = ctypes.PyDLL(str(library))
    fn = lib.fastloop_steps
    fn.restype = ctypes.c_longlong
    fn.argtypes = [_P(Port), ctypes.c_int, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong,
                   ctypes.c_longlong, ctypes.c_double, ctypes.c_double, _P(ctypes.c_int),
                   _P(ctypes.c_int)]
    rt = getattr(lib, "fastloop_realtime", None)       # Linux only
    if rt is not None:
        rt.restype = ctypes.c_longlong
        rt.argtypes = fn.argtypes + [ctypes.c_void_p, _P(ctypes.c_longlong), _P(ctypes.c_longlong),
                                     _P(ctypes.c_longlong), _P(ctypes.c_ubyte), ctypes.c_void_p]
    _RT.append(rt)
    return fn


def loop():
    """The compiled ``fastloop_steps``, or None (no compiler, or switched off)."""
    if not _LOOP:
        try:
            _LOOP.append(_build())
        except OSError:
            _LOOP.append(None)
    return _LOOP[0]


def realtime_loop():
    """The compiled ``fastloop_realtime`` (multiscale-fmu realtime), or None."""
    loop()
    return _RT[0] if _RT else None


def ports_of(algorithm):
    """The C description of an :class:`~.master.Algorithm`'s FMUs (kept alive with it)."""
    seq = algorithm.sequence
    index = {id(p): i for i, p in enumerate(seq)}
    keep = []

    def ints(values):
        arr = (ctypes.c_int * max(1, len(values)))(*values)
        keep.append(arr)
        return arr

    ports = (Port * len(seq))()
    for port, p in zip(ports, seq):
        component, set_real, do_step, get_real, get_boolean = p.fmu.raw_addresses()
        port.component, port.set_real, port.do_step, port.get_real = component, set_real, do_step, get_real
        port.get_boolean, port.bout_vrs, port.n_bout = get_boolean, p.bout_vrs, p.n_bout
        port.bout_rows = ctypes.cast(p.bout_flat, _P(ctypes.c_int))
        port.fmi = getattr(p.fmu, "FMI", 2)
        port.in_vrs, port.out_vrs = p.in_vrs, p.out_vrs
        port.in_rows = ctypes.cast(p.in_flat, _P(ctypes.c_double))
        port.out_rows = ctypes.cast(p.out_flat, _P(ctypes.c_double))
        port.n_in, port.n_out = p.n_in, p.n_out
        port.n_links = len(p.links)
        port.link_col = ints([col for col, _, _, _ in p.links])
        port.link_port = ints([index[id(src)] for _, src, _, _ in p.links])
        port.link_scol = ints([scol for _, _, scol, _ in p.links])
        port.link_same = ints([int(same) for _, _, _, same in p.links])
        sources = [(col, buf) for col, q, _, buf in algorithm.sources if q is p]
        port.n_sources = len(sources)
        port.source_col = ints([col for col, _ in sources])
        arrays = (_P(ctypes.c_double) * max(1, len(sources)))(
            *[values.ctypes.data_as(_P(ctypes.c_double)) for _, values in sources])
        keep.append(arrays)
        port.source = ctypes.cast(arrays, _P(_P(ctypes.c_double)))
    return ports, keep
