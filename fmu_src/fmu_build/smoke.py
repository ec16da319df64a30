"""Run a built FMU for 50 steps with fmpy in a fresh process that cannot import the source tree."""

import json
import subprocess
import sys
import tempfile
import textwrap

from .errors import BuildError

__all__ = ["smoke_run"]

SMOKE = textwrap.dedent("""
    import json, math, sys
    from fmpy import simulate_fmu
    try:
        import maglev_core
        sys.exit("the source tree is importable: the smoke run would prove nothing")
    except ImportError:
        pass
    path, start = sys.argv[1], json.loads(sys.argv[2])
    res = simulate_fmu(path, stop_time=0.01, step_size=2e-4, output_interval=2e-4,
                       start_values=start)
    for name in res.dtype.names:
        if not all(math.isfinite(v) for v in res[name]):
            sys.exit(f"{path}: output {name} is not finite")
    print(len(res), "rows")
""")


def smoke_run(fmu, start_values):
    """Run ``fmu`` with ``start_values`` (by name); raise BuildError with the last line on failure."""
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run([sys.executable, "-I", "-c", SMOKE, str(fmu), json.dumps(start_values)],
                              cwd=tmp, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise BuildError(f"smoke run of {fmu.name} failed: {tail[0]}")
