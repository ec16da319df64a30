"""Writing results: CSV columns with a header line, JSON without NaN, output folders replaced whole."""

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = ["compile_c", "write_columns", "write_table", "write_json", "json_safe", "check_output_folder",
           "output_folder", "MARKER"]


def write_columns(path, columns):
    """CSV of ``{name: 1-D array}``: a header of names, then one row per sample, exact floats."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def write_table(path, table):
    """CSV of a structured array (a :class:`~multiscale_fmu.harness.runtime.master.Result` table), columns in order."""
    write_columns(path, {n: table[n] for n in table.dtype.names})


def json_safe(value):
    """The value with NaN and infinities as null and numpy scalars as Python ones."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_json(path, data):
    """JSON, indented; NaN ('never settled') is written as null, never as NaN."""
    Path(path).write_text(json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


MARKER = ".multiscale-fmu-output"


def check_output_folder(path, option="--out"):
    """Refuse (ValueError naming ``option``) a folder the run may not write or replace.

    The run replaces the folder as a whole (:func:`output_folder`), so it
    must be new, empty, or one this tool wrote (it has the marker file).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option}: {path} is a file, not a folder")
    if path.is_dir() and any(path.iterdir()) and not (path / MARKER).is_file():
        raise ValueError(f"{option}: {path} is not empty and was not written by this tool "
                         "(it would be replaced): give a new or empty folder")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option}: cannot write into {parent}")


@contextmanager
def output_folder(path):
    """A fresh folder for a run's files that replaces ``path`` when the run ends.

    On success ``path`` holds exactly this run's files (nothing of an earlier
    run survives beside them); if the run fails, the files written so far and
    ``PARTIAL.txt`` (the reason), and the exception goes on.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    umask = os.umask(0)                  # mkdtemp makes it 0700: give it the user's umask
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)
    (tmp / MARKER).write_text("written by multiscale-fmu; replaced as a whole by its next run\n")
    try:
        yield tmp
    except BaseException as exc:
        (tmp / "PARTIAL.txt").write_text(f"This run stopped before it ended: {exc}\n"
                                         "The files here are what it computed until then.\n")
        _replace(tmp, path)
        raise
    _replace(tmp, path)


def _replace(tmp, path):
    if path.is_dir():
        if any(path.iterdir()) and not (path / MARKER).is_file():
            raise ValueError(f"{path} is not empty and was not written by this tool: "
                             f"the results are in {tmp}")
        shutil.rmtree(path)
    tmp.rename(path)


def compile_c(source, stem, flags, compiler=None):
    """Compile the C file ``source`` once per source text into the temporary folder
    (``<stem>-<sha1 of the text>``, written under a private name and renamed, so concurrent
    processes never see half a file); its path. ``flags``: the compiler's arguments besides
    the source and ``-o``. Raises RuntimeError if no compiler is found (``$CC``, ``cc``,
    ``gcc``) or with the compiler's message if it fails."""
    compiler = compiler or shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("no C compiler (cc or gcc)")
    text = Path(source).read_bytes()
    folder = Path(tempfile.gettempdir()) / f"multiscale-fmu-{os.getuid() if hasattr(os, 'getuid') else 0}"
    out = folder / f"{stem}-{hashlib.sha1(text).hexdigest()[:12]}"
    if not out.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        partial = folder / f".{out.name}.{os.getpid()}"
        proc = subprocess.run([compiler, *flags, str(source), "-o", str(partial)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{Path(source).name} does not compile: {proc.stderr.strip()[-500:]}")
        os.replace(partial, out)
    return out
