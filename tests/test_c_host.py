"""Both pythonfmu FMUs in a C importer (tests/fmi2_host.c) in a process with no Python in it."""

import io
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from harness.scenario import Scenario, simulate

pytestmark = [pytest.mark.fmu,
              pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """Compile the host with gcc against fmpy's FMI 2.0 headers."""
    out = tmp_path_factory.mktemp("host") / "fmi2_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-O2", "-Wall", "-Werror", f"-I{headers}", str(HERE / "fmi2_host.c"),
                    "-o", str(out), "-ldl"], check=True)
    return out


def run_host(host, fmu_dir, tmp_path, n=1500, r=1e-3, env=None, suffix=""):
    args = []
    vrs = {}
    for name in ("MultiscaleController", "MaglevPlant"):
        folder = tmp_path / name
        with zipfile.ZipFile(fmu_dir / f"{name}{suffix}.fmu") as z:
            z.extractall(folder)
        md = read_model_description(str(fmu_dir / f"{name}{suffix}.fmu"))
        vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
        args += [str(folder), name + suffix, md.guid]
    c, p = vrs["MultiscaleController"], vrs["MaglevPlant"]
    args += [str(c[v]) for v in ("r", "y_pos", "y_vel", "u", "xi")]
    args += [str(p[v]) for v in ("u", "y_pos", "y_vel", "x_pos", "x_vel")]
    args += [str(n), "0.0002", repr(r)]
    return subprocess.run([str(host)] + args, capture_output=True, text=True, timeout=300,
                          env={"PATH": "/usr/bin:/bin"} if env is None else env)


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_c_host_without_python_matches_fmpy(host, fmu_dir, tmp_path, flavour):
    proc = run_host(host, fmu_dir, tmp_path, suffix="Native" if flavour == "native" else "")
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = np.loadtxt(io.StringIO(proc.stdout), delimiter=",", skiprows=1)
    assert data.shape == (1500, 5)
    ours = simulate(Scenario(order="gauss-seidel", duration=0.3, flavour=flavour), fmu_dir)
    # the host prints after step k, at t_(k+1): our row k + 1
    assert np.allclose(data[:, 0], ours["time"][1:1501], rtol=0, atol=1e-15)
    for col, key in ((1, "plant.x_pos"), (2, "plant.x_vel"), (3, "controller.u"),
                     (4, "controller.xi")):
        ref = ours[key][1:1501]
        scale = np.max(np.abs(ref)) if key != "controller.xi" else 1.0
        assert np.max(np.abs(data[:, col] - ref)) <= 1e-12 * scale, key


def test_the_fmu_binary_needs_no_python_library_at_link_time(fmu_dir, tmp_path):
    with zipfile.ZipFile(fmu_dir / "MaglevPlant.fmu") as z:
        z.extract("binaries/linux64/MaglevPlant.so", tmp_path)
    out = subprocess.run(["ldd", str(tmp_path / "binaries/linux64/MaglevPlant.so")],
                         capture_output=True, text=True).stdout
    assert "libpython" not in out and "libc.so" in out


def test_c_host_reports_a_missing_python_clearly(host, fmu_dir, tmp_path):
    proc = run_host(host, fmu_dir, tmp_path, n=10,
                    env={"PATH": "/usr/bin:/bin", "FMU_PYTHON_LIBRARY": "/nonexistent/libpython.so"})
    assert proc.returncode == 1
    assert "cannot be loaded" in proc.stderr and "FMU_PYTHON_LIBRARY" in proc.stderr
