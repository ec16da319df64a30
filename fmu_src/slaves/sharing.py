"""One Python interpreter, one copy of each module: when an FMU may use a copy already loaded.

A Python FMU carries the parts of ``multiscale_fmu`` its slave needs, and pythonfmu puts the
FMU's resources folder on ``sys.path``. But a process imports a module once: if it has
imported ``multiscale_fmu`` before (the host is this package's harness, a test, a user's
script, or another of our FMUs came first), every later import of ``multiscale_fmu.*`` is
served from that copy, whatever the FMU ships. That is harmless only if the two copies are
the same code. :func:`check_shared_copy` makes sure of it, file by file, byte for byte, and
refuses an FMU whose copy differs (a stale FMU in a newer checkout, or an FMU of another
release), naming the file: an FMU must never run code it does not carry.
"""

import hashlib
from pathlib import Path

__all__ = ["check_shared_copy"]

#: The loaded copy: its folder, and the digest of each file, read when it was imported (an FMU
#: that fmpy extracted to a temporary folder may be removed while its modules stay loaded).
_ROOT = Path(__file__).resolve().parent.parent


def _digests(root):
    return {f.relative_to(root).as_posix(): hashlib.sha256(f.read_bytes()).digest()
            for f in sorted(root.rglob("*"))
            if f.suffix in (".py", ".json") and "__pycache__" not in f.parts and f.is_file()}


_LOADED = _digests(_ROOT)
#: Copies found equal to the loaded one (a sweep instantiates the same FMU thousands of times).
_VERIFIED = set()


def check_shared_copy(own):
    """Raise ImportError unless the FMU's copy ``own`` (its ``multiscale_fmu`` folder) equals the
    loaded package on every ``*.py`` and ``*.json`` file it carries.

    The slave script calls it when it is imported, and every slave instance with its own
    resources folder (pythonfmu re-executes a script already imported under the same name,
    so an import-time check alone would miss a second FMU of that name)."""
    own = Path(own).resolve()
    if own == _ROOT or own in _VERIFIED:
        return
    for part, digest in _digests(own).items():
        if _LOADED.get(part) != digest:
            raise ImportError(
                f"this process already runs multiscale_fmu loaded from {_ROOT} (the host's, or "
                f"another FMU's), and this FMU's multiscale_fmu/{part} differs from it: one "
                "Python interpreter holds one copy of a module, so an FMU whose copy differs "
                "cannot share the process; rebuild the FMUs from that copy, or run this one in "
                "a process of its own")
    _VERIFIED.add(own)
