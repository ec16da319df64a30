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

__all__ = ["SOURCE", "build_host", "host_arguments", "run_host"]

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
    (time, x_pos, x_vel, u, xi) as an array, and the stepping loop's wall time it printed.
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
