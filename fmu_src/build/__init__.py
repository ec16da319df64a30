"""Building the FMUs: :func:`build` (the command line's ``multiscale-fmu build``, ``python build_fmu.py``).

One module per concern: :mod:`.python_fmu` (pythonfmu and the binary shim),
:mod:`.model_description` (completing pythonfmu's XML), :mod:`.native` (the C
flavour, linux64 and win64), :mod:`.ssp` (the closed loop as an SSP archive),
:mod:`.smoke` (a run in a fresh process), :mod:`.archive` (zip members with
normal permissions). Every FMU is validated with ``fmpy.validation`` and
smoke-run; any problem ends the build with a :class:`BuildError`.

Without ``--spec`` the build makes the paper's x-axis with the first
version's scalar names: ``MultiscaleController.fmu``, ``MaglevPlant.fmu``
(and with ``--native`` their ``...Native.fmu``), ``MultiscaleLoop.ssp``. With
``--spec FILE`` it makes, for the plant in the file, ``<name>Controller.fmu``,
``<name>Plant.fmu``, ``<name>ControllerNative.fmu``, ``<name>PlantNative.fmu``
(FMI 2.0 structured names) and ``<name>Loop.ssp``, ``<name>LoopNative.ssp``.

With ``fmi_version="3.0"`` (``--fmi 3``) the native FMUs are FMI 3.0 co-simulation FMUs in the
same file names (:mod:`.native3`, :mod:`.model_description3`): the same model code, variables
and behaviour; no Python flavour and no SSP archive yet. One folder holds one FMI version: a
build refuses a folder that holds FMUs of the other one.
"""

import json
import shutil
import tempfile
from pathlib import Path

from .errors import BuildError

__all__ = ["BuildError", "build", "FMI_VERSIONS"]

#: The paper's default experiment of the scalar FMUs' SSP archive: a 1-mm
#: setpoint, multiscale, q_int = 1e12, 0.3 s at 5 kHz.
PAPER_EXPERIMENT = {"controller": {"r": ("Real", 1e-3), "mode": ("Integer", 1),
                                   "q_int": ("Real", 1e12)}}


def _interfaces(spec_file):
    """The (controller, plant) interfaces and the spec as read (None: the paper's scalar FMUs)."""
    from ..interface import CONTROLLER, PLANT, Interface, load_spec

    if spec_file is None:
        return (CONTROLLER, PLANT), None
    spec = load_spec(spec_file)
    return (Interface.controller(spec), Interface.plant(spec)), json.loads(Path(spec_file).read_text())


def _validate(fmu):
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    if problems:
        raise BuildError(f"{fmu.name} fails fmpy.validation: " + "; ".join(problems))
    return fmu


#: The FMI versions :func:`build` makes.
FMI_VERSIONS = ("2.0", "3.0")


def _fmi_version_of(fmu):
    """The fmiVersion of an FMU file (None if it cannot be read)."""
    import xml.etree.ElementTree as ET
    import zipfile

    try:
        with zipfile.ZipFile(fmu) as z:
            return ET.fromstring(z.read("modelDescription.xml")).get("fmiVersion")
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None


def _check_one_version(final, fmi_version):
    """Refuse an output folder that holds FMUs of another FMI version."""
    if not final.is_dir():
        return
    others = sorted(f.name for f in final.glob("*.fmu")
                    if _fmi_version_of(f) not in (None, fmi_version))
    if others:
        raise BuildError(f"{final} holds FMUs of another FMI version than {fmi_version} "
                         f"({', '.join(others)}): one folder holds one FMI version")


def build(out_dir, native=False, spec=None, win64=None, python=True, report=None, fmi_version="2.0"):
    """Build, complete, validate and smoke-run the FMUs into ``out_dir``; return the files written.

    ``python``: the Python flavour (pythonfmu); ``native``: the native C flavour too (with a
    ``spec`` both flavours are built unless ``python`` is False); ``python=False`` builds the
    native flavour alone, which needs neither pythonfmu nor anything of the Python flavour.
    ``spec``: a spec file (JSON, :mod:`multiscale_fmu.interface.spec`). ``win64``: also a win64
    binary of the native FMUs (default: when mingw-w64 is installed). ``report``: a callable
    given one line per finished stage (``[3/10] smoke-ran MaglevPlant.fmu``), the build's
    progress. ``fmi_version``: "2.0" (the default) or "3.0": one folder holds one FMI version, in
    the same file names; FMI 3.0 without SSP archives (both flavours: the Python flavour's FMI 3.0
    binding is its own C layer over its FMI 2.0 shim).
    """
    fmi_version = {"2": "2.0", "3": "3.0"}.get(str(fmi_version), str(fmi_version))
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"fmi_version must be one of {', '.join(FMI_VERSIONS)}, got {fmi_version!r}")
    (controller, plant), raw = _interfaces(spec)
    native = native or spec is not None or not python
    final = Path(out_dir).resolve()
    _check_one_version(final, fmi_version)
    # Everything is made, validated and smoke-run in a private folder and moved into out_dir
    # only when all of it is good: a failed build leaves nothing there that looks finished.
    with tempfile.TemporaryDirectory(prefix="build_fmu_") as tmp:
        built = _build_into(Path(tmp) / "out", Path(tmp), controller, plant, raw, spec, native,
                            python, win64, report or (lambda line: None), fmi_version)
        final.mkdir(parents=True, exist_ok=True)
        moved = []
        for path in built:
            target = final / path.name
            shutil.move(str(path), str(target))
            moved.append(target)
    return moved


def _build_into(out_dir, tmp, controller, plant, raw, spec, native, python, win64, report,
                fmi_version="2.0"):
    """The files of :func:`build`, made in ``out_dir`` (``tmp``: scratch space)."""
    from ..interface.spec import loop_connections

    from .docs import variable_table
    from .native import build_native
    from .native3 import build_native3
    from .smoke import smoke_run
    from .ssp import write_ssp

    fmi3 = fmi_version == "3.0"
    out_dir.mkdir(parents=True)
    built, pairs = [], {}
    flavours = int(python) + int(native)
    # per flavour: 2 FMUs built, 2 smoke runs, 1 SSP (none for FMI 3.0)
    stages = [0, (4 if fmi3 else 5) * flavours]

    def done(what, path):
        stages[0] += 1
        report(f"[{stages[0]}/{stages[1]}] {what} {path.name}")

    for iface in (controller, plant):
        table = out_dir / f"{iface.model_identifier}.variables.md"
        table.write_text(variable_table(iface))
        built.append(table)
    if python:
        from .python_fmu import build_python_fmu, build_python_fmu3, compile_shim

        shim = compile_shim(tmp)
        make = build_python_fmu3 if fmi3 else build_python_fmu
        for iface in (controller, plant):
            fmu = _validate(make(iface, raw, out_dir, Path(tmp) / iface.kind, shim))
            done("built and validated", fmu)
            built.append(fmu)
            pairs.setdefault("", {})[iface.kind] = fmu
    if native:
        for iface in (controller, plant):
            make = build_native3 if fmi3 else build_native
            fmu = _validate(make(iface, out_dir, tmp, win64=win64))
            done("built and validated", fmu)
            built.append(fmu)
            pairs.setdefault("Native", {})[iface.kind] = fmu

    # Smoke runs: a setpoint for the controller, a force for the plant
    first = lambda iface, key: iface.variables[iface.vrs(key)[0]].name  # noqa: E731
    for suffix, fmus in pairs.items():
        smoke_run(fmus["controller"], {first(controller, "r"): 1e-3})
        done("smoke-ran", fmus["controller"])
        smoke_run(fmus["plant"], {first(plant, "u"): 1.0})
        done("smoke-ran", fmus["plant"])

    if fmi3:                            # no SSP archives of FMI 3.0 FMUs (yet)
        return built

    # The closed loop as SSP archives
    links = loop_connections(controller.variables, plant.variables)
    name = "MultiscaleLoop" if spec is None else f"{controller.spec.name}Loop"
    parameters = PAPER_EXPERIMENT if spec is None else {"controller": {
        controller.variables[vr].name: ("Real", float(v))
        for vr, v in zip(controller.vrs("r"), controller.spec.setpoint)}}
    for suffix, fmus in pairs.items():
        built.append(write_ssp(out_dir / f"{name}{suffix}.ssp", f"{name}{suffix}", dict(fmus), links,
                               parameters))
        done("wrote", built[-1])
    return built
