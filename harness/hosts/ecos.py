"""The closed loop in Ecos (the Ecos co-simulation engine): its Python API and its CLI, timed.

Ecos steps every model from the values exchanged at the start of the step (Jacobi) and, by
default, the models of one step in parallel, in TBB's threads: two Python FMUs then step in
two threads of one process, which take turns at one interpreter (the shim's spinning wait for
the GIL, ``slaves/fmi2_shim.c``, is for this). ``ecospy`` (pip) carries the engine and the
``ecos`` program; its library needs TBB (Debian's ``libtbb12``). Here for ``bench``: the
stepping time of the paper's pair, in the API (parallel, the only way it steps) and in the CLI
on the pair's SSP archive, parallel and ``--noParallel``.
"""

import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from ..runtime.fmu import model_description
from ..runtime.loop import loop_signals
from ..runtime.scenario import H, MODES, fmu_paths

__all__ = ["missing", "api_stepping", "cli_stepping"]


def missing():
    """Why Ecos cannot run here (a sentence), or None."""
    try:
        import ecospy  # noqa: F401  (its import loads the engine's library)
    except ImportError as exc:
        return f"ecospy is not installed (pip install ecospy): {exc}"
    except OSError as exc:
        return f"ecospy's engine does not load (Debian: apt install libtbb12): {exc}"
    return None


def api_stepping(fmu_dir, flavour, n, h=H, r=1e-3, mode="multiscale", q_int=1e12):
    """The pair (``flavour``'s FMUs of ``fmu_dir``) in Ecos's API: ``n`` steps of ``h`` with the
    setpoint ``r`` from t = 0 (the controller's ``mode`` and ``q_int`` as the harness's
    :class:`~..runtime.scenario.Scenario` has them). Returns (stepping seconds, whole seconds:
    load, initialize, step, terminate; the plant's y_pos after the n steps)."""
    from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure

    paths = fmu_paths(fmu_dir, flavour)
    t0 = time.perf_counter()
    structure = EcosSimulationStructure()
    for name in ("controller", "plant"):
        structure.add_model(name, str(paths[name]))          # raises if it fails
    loop = loop_signals(model_description(paths["controller"]), model_description(paths["plant"]))
    for c in loop.connections:
        structure.make_real_connection(f"{c.src}::{c.src_var}", f"{c.dst}::{c.dst_var}")
    structure.add_parameter_set("experiment", {"controller::r": float(r), "controller::mode":
                                               MODES[mode], "controller::q_int": float(q_int)})
    sim = EcosSimulation(structure=structure, step_size=h)
    del structure
    if not sim.init(parameter_set="experiment"):
        raise RuntimeError(f"Ecos: init: {EcosLib.get_last_error()}")
    t1 = time.perf_counter()
    sim.step(n)
    t2 = time.perf_counter()
    y = sim.get_real("plant::y_pos")
    sim.terminate()
    del sim
    return t2 - t1, time.perf_counter() - t0, y


def _program():
    """The ``ecos`` program of ecospy, executable (a copy made so if the wheel left it not)."""
    import ecospy

    program = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not program.is_file():
        raise RuntimeError(f"Ecos: no program {program}")
    if os.access(program, os.X_OK):
        return program
    copy = Path(tempfile.gettempdir()) / f"multiscale-fmu-ecos-{os.getuid()}" / "ecos"
    if not copy.exists() or copy.stat().st_size != program.stat().st_size:   # (another ecospy)
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(program, copy)
        copy.chmod(0o755)
    return copy


_PROGRESS = re.compile(r"simulated ([0-9.eE+-]+)s in ([0-9.eE+-]+)s")


def cli_stepping(ssp, duration, h=H, parallel=True):
    """``ecos simulate`` of the SSP archive ``ssp`` for ``duration`` s at ``h``, no CSV: returns
    (stepping seconds per step, whole seconds of the process). The stepping time is the engine's
    own progress report (the latest "simulated T s in W s" line, in ms: use a duration of
    several seconds)."""
    cmd = [str(_program()), "simulate", "--path", str(ssp), "--stepSize", repr(h),
           "--stopTime", repr(float(duration)), "--noCsv", "-l", "info"]
    if not parallel:
        cmd.append("--noParallel")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    whole = time.perf_counter() - t0
    found = _PROGRESS.findall(proc.stdout + proc.stderr)
    if proc.returncode != 0 or not found:
        tail = (proc.stderr or proc.stdout).strip()[-300:]
        raise RuntimeError(f"Ecos CLI: exit {proc.returncode}: {tail}")
    simulated, wall = (float(v) for v in found[-1])
    return wall / round(simulated / h), whole
