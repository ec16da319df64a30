"""Reference results in the FMI cross-check layout: ``multiscale-fmu crosscheck``.

For each FMU, ``<out>/fmus/2.0/cs/linux64/multiscale-fmu/<version>/<Model>/`` gets
the FMU, ``<Model>_in.csv`` (time and every input), ``<Model>_ref.csv`` (time and
every output), ``<Model>_ref.opt`` and a ``ReadMe.txt``. The inputs are those the
FMU saw in the closed loop of the default experiment (1-mm multiscale step,
Gauss-Seidel at 5 kHz, 18 nm p-p position noise, a 0.2-N load step at 0.15 s).
The references come from driving the FMU alone from its ``_in.csv``, as a
cross-check importer does: the inputs at t_k are set before the step from t_k,
and those at t0 also before initialization ends.
"""

import shutil
from pathlib import Path

from ... import __version__
from ..runtime.files import write_columns
from ..runtime.fmu import Fmu
from ..runtime.master import run
from ..runtime.scenario import FLAVOURS, Scenario, fmu_paths, simulate

__all__ = ["write_cross_check", "TOOL", "model_folder"]

TOOL = "multiscale-fmu"
SCENARIO = dict(mode="multiscale", amplitude=1e-3, duration=0.3, noise_pos=2.5e-9,
                loads=[(0.15, 0.2)], seed=5)
INSTANCES = {"controller": "MultiscaleController", "plant": "MaglevPlant"}


def model_folder(out, model):
    return Path(out) / "fmus" / "2.0" / "cs" / "linux64" / TOOL / __version__ / model


def write_cross_check(fmu_dir, out):
    """Regenerate the cross-check folders of every FMU present; returns {model: folder}."""
    written = {}
    for flavour, suffix in FLAVOURS.items():
        try:
            paths = fmu_paths(fmu_dir, flavour)
        except FileNotFoundError:
            if flavour == "python":
                raise
            continue                     # the native FMUs were not built
        written.update(_write_flavour(fmu_dir, out, flavour, suffix, paths))
    return written


def _write_flavour(fmu_dir, out, flavour, suffix, paths):
    sc = Scenario(flavour=flavour, **SCENARIO)
    loop = simulate(sc, fmu_dir)
    t = loop["time"]
    n = len(t)
    written = {}
    for inst, base in INSTANCES.items():
        model = base + suffix
        fmu = Fmu(paths[inst], inst)
        names = [v.name for v in fmu.md.modelVariables if v.type == "Real"]
        # the master records Reals (a Boolean output, the plant's at_stop, is left out)
        kinds = {v.name: v.causality for v in fmu.md.modelVariables if v.type == "Real"}
        inputs = {v: loop[f"{inst}.{v}"] for v in names
                  if kinds[v] == "input" and f"{inst}.{v}" in loop.columns}
        alone = run([fmu], [], {(inst, k): v for k, v in inputs.items()}, sc.h, n,
                    start_values={inst: {k: v[0] for k, v in inputs.items()}})
        outputs = {v: alone[f"{inst}.{v}"] for v in names if kinds[v] == "output"}
        folder = model_folder(out, model)
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        shutil.copy2(paths[inst], folder / f"{model}.fmu")
        write_columns(folder / f"{model}_in.csv", {"time": t, **inputs})
        write_columns(folder / f"{model}_ref.csv", {"time": t, **outputs})
        (folder / f"{model}_ref.opt").write_text(
            f"StartTime, 0.0\nStopTime, {float(t[-1])!r}\nStepSize, {float(sc.h)!r}\nRelTol, 1e-06\n")
        (folder / "ReadMe.txt").write_text(
            f"{model}: {fmu.md.description}\n\n"
            f"Inputs ({model}_in.csv) are those the FMU saw in the closed loop of the default "
            "experiment: a 1-mm setpoint step for the multiscale controller, Gauss-Seidel at "
            "a 200-us communication step, white position noise of sigma 2.5 nm (seed 5) and a "
            "0.2-N load step at 0.15 s. The reference outputs were computed by driving the FMU "
            "alone from that file with fmpy (inputs at t_k set before the step from t_k; those "
            "at t0 also before initialization ends).\n\n"
            "Regenerate with: multiscale-fmu crosscheck\n")
        written[model] = folder
    return written
