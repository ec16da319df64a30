"""The closed loop in a plain C importer (``fmi2_host.c``): a process with no Python in it.

The host loads both FMU binaries with dlopen and runs the standard call sequence with
Gauss-Seidel at a fixed communication step (see the comment at the top of ``fmi2_host.c``).
It is how the FMUs behave in a toolchain that is not Python (the Python flavour's shim then
loads the libpython recorded at build time), and it gives the bench its C-host figures.
"""

import io
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from ..runtime.files import compile_c
from ..runtime.fmu import model_description
from ..runtime.scenario import H, fmu_paths

__all__ = ["SOURCE", "build_host", "host_arguments", "run_host", "run"]

SOURCE = Path(__file__).with_name("fmi2_host.c")
#: The variables the host exchanges, by the paper's scalar names.
CONTROLLER_VARS = ("r", "y_pos", "y_vel", "u", "xi")
PLANT_VARS = ("u", "y_pos", "y_vel", "x_pos", "x_vel")


def build_host(compiler=None):
    """Compile the host once per source text (cached in the temporary folder); its path.
    Raises RuntimeError with the compiler's message if it cannot be built."""
    import fmpy

    try:
        return compile_c(SOURCE, "fmi2_host", ["-O2", "-Wall", "-Werror",
                                                f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-ldl"],
                         compiler)
    except RuntimeError as exc:
        raise RuntimeError(f"the C host cannot be built: {exc}") from None


def host_arguments(fmu_dir, workdir, flavour="python", n=1500, h=H, r=1e-3, every=1, steps="fixed"):
    """The host's command-line arguments for the paper's pair of ``flavour`` (extracted into
    ``workdir``)."""
    args, vrs = [], []
    paths = fmu_paths(fmu_dir, flavour)
    for role, names in (("controller", CONTROLLER_VARS), ("plant", PLANT_VARS)):
        md = model_description(paths[role])
        folder = Path(workdir) / md.coSimulation.modelIdentifier
        with zipfile.ZipFile(paths[role]) as z:
            z.extractall(folder)
        by_name = {v.name: v.valueReference for v in md.modelVariables}
        args += [str(folder), md.coSimulation.modelIdentifier, md.guid]
        vrs += [str(by_name[v]) for v in names]
    return args + vrs + [str(n), repr(h), repr(r), str(every), steps]


def run_host(fmu_dir, flavour="python", n=1500, h=H, r=1e-3, every=1, steps="fixed", env=None,
             timeout=600):
    """Run the host; returns ``(proc, rows, stepping_s)``: the finished process, its rows
    (time, x_pos, x_vel, u, xi: after initialization, then after each step) as an array, and
    the stepping loop's wall time it printed.
    ``proc.wall_s`` is the whole process's wall time (start, load, initialize, step, free)."""
    exe = build_host()
    with tempfile.TemporaryDirectory() as work:
        args = host_arguments(fmu_dir, work, flavour, n, h, r, every, steps)
        t0 = time.perf_counter()
        proc = subprocess.run([str(exe)] + args, capture_output=True, text=True, timeout=timeout,
                              env={"PATH": "/usr/bin:/bin"} if env is None else env)
        proc.wall_s = time.perf_counter() - t0
    rows = np.loadtxt(io.StringIO(proc.stdout), delimiter=",", skiprows=1, ndmin=2) \
        if proc.returncode == 0 else None
    stepping = None
    for line in proc.stderr.splitlines():
        if line.startswith("host: ") and " steps in " in line:
            stepping = float(line.split(" steps in ")[1].split()[0])
    return proc, rows, stepping


#: The host's columns in the harness's names.
COLUMNS = ("time", "plant.x_pos", "plant.x_vel", "controller.u", "controller.xi")


def run(sc, fmu_dir):
    """The scenario in the C host (:mod:`..hosts` interface): a Result of rows 0..n.

    The host runs the paper's scalar pair, Gauss-Seidel, with the FMUs' own parameters: a
    setpoint step of ``sc.amplitude`` at t = 0 in the default mode (multiscale, q_int =
    1e12), no loads, noise or further setpoints; any other scenario is refused."""
    from ..runtime.master import Result
    from . import on_grid

    default = type(sc)()
    plain = dict(mode=default.mode, q_int=default.q_int, order="gauss-seidel", step_time=0.0,
                 noise_pos=0.0, noise_vel=0.0, noise={}, loads=[], setpoints=[], band_load=None,
                 controller={}, plant={}, pair=None, controller_fmu=None, plant_fmu=None)
    other = [k for k, v in plain.items() if getattr(sc, k) != v]
    if other:
        raise ValueError(f"the C host runs the paper's pair with a plain step: it cannot take "
                         f"the scenario's {', '.join(other)}")
    n = sc.n_steps - 1
    proc, rows, stepping = run_host(fmu_dir, sc.flavour, n=n, h=sc.h, r=sc.amplitude)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"the C host failed: {tail}")
    table = np.zeros(len(rows), dtype=[(c, float) for c in COLUMNS])
    for i, c in enumerate(COLUMNS):
        table[c] = rows[:, i]
    return Result(table=on_grid(table, sc.h, host="the C host"), order="gauss-seidel", h=sc.h,
                  step_wall_s=stepping or float("nan"))
