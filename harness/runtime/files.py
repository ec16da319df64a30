"""Writing results: CSV columns with a header line, strict JSON, output folders that say whether their
run ended."""

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = ["compile_c", "write_columns", "write_table", "write_json", "json_safe", "read_json", "check_output_folder",
           "output_folder", "naming", "MARKER", "PARTIAL"]


@contextmanager
def naming(path):
    """An OSError in the block names ``path`` (a full disk's "[Errno 28]" alone names nothing)."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None:
            raise
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None


def write_columns(path, columns):
    """CSV of ``{name: 1-D array}``: a header of names, then one row per sample, exact floats
    (infinities and NaN as ``inf``, ``-inf``, ``nan``)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    with naming(path):
        np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def write_table(path, table):
    """CSV of a structured array (a :class:`~multiscale_fmu.harness.runtime.master.Result` table), columns in order."""
    write_columns(path, {n: table[n] for n in table.dtype.names})


def json_safe(value):
    """The value with NaN and infinities as the strings "nan", "inf", "-inf" and numpy scalars
    as Python ones."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else repr(float(value))
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def write_json(path, data):
    """JSON, indented, strict (no NaN or Infinity tokens, which JSON does not have): a
    non-finite number is written as the string ``"inf"``, ``"-inf"`` or ``"nan"`` (a
    settling time that never came is ``"inf"``, a rise that never happened ``"nan"``)."""
    with naming(path):
        Path(path).write_text(json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def read_json(path):
    """JSON as :func:`write_json` writes it: the strings "inf", "-inf" and "nan" as floats."""
    def back(value):
        if isinstance(value, dict):
            return {k: back(v) for k, v in value.items()}
        if isinstance(value, list):
            return [back(v) for v in value]
        if value in ("inf", "-inf", "nan"):
            return float(value)
        return value
    return back(json.loads(Path(path).read_text()))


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
    if not path.exists():                # a folder the system refuses (/proc, /sys, read-only)
        made = []
        try:
            for folder in reversed([path, *path.parents]):
                if not folder.exists():
                    folder.mkdir()
                    made.append(folder)
        except OSError as exc:
            raise ValueError(f"{option}: cannot create {path}: {exc.strerror or exc}") from None
        finally:
            for folder in reversed(made):
                folder.rmdir()


PARTIAL = "PARTIAL.txt"


@contextmanager
def output_folder(path, keep=False, manifest=None):
    """The run's output folder ``path``, written in place: what it holds tells what happened.

    The folder (new, empty, or one this tool wrote: :func:`check_output_folder`) is emptied
    (``keep``: its files are kept, for a run that updates a part of them), marked as this
    tool's, and given ``PARTIAL.txt`` saying that the run has not ended. When the run ends
    that file goes; when it fails or is interrupted the file says why and the files written
    so far stay; when the process is killed the file stays as it was: no hidden temporary
    folder is left anywhere. ``manifest``: a :class:`~.manifest.Manifest`, written as
    ``manifest.json`` from the start and given the command's status at the end (``ok`` unless
    the command set one).
    """
    import datetime
    import sys

    path = Path(path)
    if path.is_dir() and any(path.iterdir()) and not (path / MARKER).is_file():
        raise ValueError(f"{path} is not empty and was not written by this tool: give a new or "
                         "empty folder")
    if path.is_dir() and not keep:
        for child in path.iterdir():
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    path.mkdir(parents=True, exist_ok=True)
    (path / MARKER).write_text("written by multiscale-fmu; replaced as a whole by its next run\n")
    started = datetime.datetime.now().isoformat(timespec="seconds")
    (path / PARTIAL).write_text(
        f"This run has not ended: it started at {started} (process {os.getpid()}: "
        f"{' '.join(sys.argv)}).\nIf that process is no longer running it was killed; the files "
        "here are what it wrote until then.\n")
    if manifest is not None:
        manifest.write(path / "manifest.json")
    try:
        yield path
    except BaseException as exc:
        reason = str(exc) or type(exc).__name__
        (path / PARTIAL).write_text(f"This run stopped before it ended: {reason}\n"
                                    "The files here are what it computed until then.\n")
        if manifest is not None:
            manifest.finish(reason if reason.startswith("interrupted") else f"failed: {reason}")
        raise
    if manifest is not None:
        manifest.finish(manifest.data["status"] if manifest.data["status"] != "running" else "ok")
    (path / PARTIAL).unlink()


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
