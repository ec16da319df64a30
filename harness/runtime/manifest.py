"""``manifest.json``: what a command really ran, written into its output folder.

One JSON per output folder: the command line, the working folder, start and end, the
machine and the package versions, and per run its scenario, its FMUs (file, SHA-256,
GUID, model name, FMI version, the tool and version that generated them, the flavour), every
parameter value the FMUs had after initialization (read back from the instances, so the
start values the FMUs came with are there too, not only the ones the command set), the
seeds, and the run's status; then the command's status (``ok``, ``failed: <reason>``,
``interrupted by SIGINT ...``, or ``running`` while it runs). Figures and summaries take
their labels from the same values (:func:`run_label`).
"""

import datetime
import hashlib
import os
import platform
import sys
from dataclasses import asdict
from importlib import metadata
from pathlib import Path

from ...control.law import MODE_TABLE

from .files import write_json
from .fmu import model_description

__all__ = ["Manifest", "fmu_record", "run_label", "start_values", "PACKAGES"]

#: The packages whose versions a manifest records.
PACKAGES = ("multiscale-fmu", "numpy", "scipy", "control", "fmpy", "pythonfmu", "matplotlib",
            "dask", "distributed")


def _version(name):
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


_FMUS = {}


def fmu_record(path):
    """What identifies an FMU file: path, SHA-256, GUID, names, FMI version, generator."""
    path = Path(path).resolve()
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _FMUS:
        md = model_description(path)
        _FMUS[key] = {"file": str(path), "sha256": _sha256(path), "guid": md.guid,
                      "modelName": md.modelName, "fmiVersion": md.fmiVersion,
                      "generationTool": md.generationTool,
                      "generationDateAndTime": md.generationDateAndTime,
                      "flavour": "native" if "native" in (md.generationTool or "").lower()
                      or path.stem.endswith("Native") else "python"}
    return dict(_FMUS[key])


def start_values(path):
    """``{name: start value}`` of an FMU's parameters, from its modelDescription (typed)."""
    out = {}
    for v in model_description(path).modelVariables:
        if v.causality == "parameter" and v.start is not None:
            text = str(v.start)
            if v.type == "Real":
                out[v.name] = float(text)
            elif v.type in ("Integer", "Enumeration"):
                out[v.name] = int(text)
            elif v.type == "Boolean":
                out[v.name] = text.lower() in ("true", "1")
            else:
                out[v.name] = text
    return out


def run_label(parameters, pair=False):
    """The label of a run from the values it ran with: the controller's mode by its label (the
    control core's table), and for the scalar controller its integral weight
    (``multiscale (q_int = 1e+12)``)."""
    controller = parameters.get("controller", {})
    mode = controller.get("mode")
    name = MODE_TABLE[mode][1] if mode in MODE_TABLE else f"mode {mode}"
    if pair or "q_int" not in controller:
        return name
    return f"{name} (q_int = {controller['q_int']:g})"


class Manifest:
    """The manifest of one command; :meth:`add_run` per run, :meth:`write` whenever it changes.

    ``argv``: the command line as given (default ``sys.argv``).
    """

    def __init__(self, command, argv=None):
        self.data = {
            "tool": "multiscale-fmu", "version": _version("multiscale-fmu"), "command": command,
            "argv": list(sys.argv if argv is None else [sys.argv[0], *map(str, argv)]),
            "cwd": os.getcwd(),
            "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "ended": None, "status": "running",
            "machine": {"system": platform.platform(), "python": platform.python_version(),
                        "cpus": os.cpu_count()},
            "packages": {name: _version(name) for name in PACKAGES},
            "runs": [],
        }
        self.path = None

    def add_run(self, label, scenario, fmus, parameters, status, **extra):
        """One run: its label, scenario (a dataclass or dict), FMU paths by instance, the
        parameter values read back by instance, its status (and any further keys)."""
        sc = asdict(scenario) if hasattr(scenario, "__dataclass_fields__") else dict(scenario)
        run = {"label": label, "scenario": sc,
               "fmus": {inst: fmu_record(p) for inst, p in fmus.items()},
               "parameters": parameters, "status": status}
        run.update(extra)
        self.data["runs"].append(run)
        self.write()

    def update(self, **keys):
        self.data.update(keys)
        self.write()

    def finish(self, status):
        self.data["status"] = status
        self.data["ended"] = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
        self.write()

    def write(self, path=None):
        self.path = Path(path) if path is not None else self.path
        if self.path is not None:
            write_json(self.path, self.data)
