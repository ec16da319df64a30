"""Both FMUs in a C importer (harness/hosts/fmi2_host.c) in a process with no Python in it."""

import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from multiscale_fmu.harness.hosts.chost import run_host
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = [pytest.mark.fmu,
              pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]


def check_against_fmpy(rows, fmu_dir, flavour, n=1500):
    assert rows.shape == (n + 1, 5)
    ours = simulate(Scenario(order="gauss-seidel", duration=n * 2e-4, flavour=flavour), fmu_dir)
    # the host prints after initialization, then after step k, at t_(k+1): our rows 0..n
    assert np.allclose(rows[:, 0], ours["time"][:n + 1], rtol=0, atol=1e-15)
    for col, key in ((1, "plant.x_pos"), (2, "plant.x_vel"), (3, "controller.u"),
                     (4, "controller.xi")):
        ref = ours[key][:n + 1]
        scale = np.max(np.abs(ref)) if key != "controller.xi" else 1.0
        assert np.max(np.abs(rows[:, col] - ref)) <= 1e-12 * scale, key


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_c_host_without_python_matches_fmpy(fmu_dir, flavour):
    proc, rows, stepping = run_host(fmu_dir, flavour)
    assert proc.returncode == 0, proc.stderr[-2000:]
    check_against_fmpy(rows, fmu_dir, flavour)
    assert stepping > 0


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_c_host_with_step_sizes_that_differ_in_their_last_bits(fmu_dir, flavour):
    """h = t(k+1) - t(k), as fmusim and Ecos pass it: the plant stays exact for the step it
    is given, so the result equals the fixed-step run to rounding; every 100th row printed."""
    proc, rows, _ = run_host(fmu_dir, flavour, every=100, steps="diff")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert rows.shape == (16, 5)                      # t = 0, then every 100th step
    _, full, _ = run_host(fmu_dir, flavour)
    assert np.allclose(rows[:, 1:], full[::100, 1:], rtol=1e-10, atol=1e-18)
    assert len(set(np.diff((np.arange(1501) * 2e-4)))) > 1      # the steps do differ


def test_the_fmu_binary_needs_no_python_library_at_link_time(fmu_dir, tmp_path):
    with zipfile.ZipFile(fmu_dir / "MaglevPlant.fmu") as z:
        z.extract("binaries/linux64/MaglevPlant.so", tmp_path)
    out = subprocess.run(["ldd", str(tmp_path / "binaries/linux64/MaglevPlant.so")],
                         capture_output=True, text=True).stdout
    assert "libpython" not in out and "libc.so" in out


def test_c_host_reports_a_missing_python_clearly(fmu_dir):
    proc, _, _ = run_host(fmu_dir, n=10, env={"PATH": "/usr/bin:/bin",
                                               "FMU_PYTHON_LIBRARY": "/nonexistent/libpython.so"})
    assert proc.returncode == 1
    assert "cannot be loaded" in proc.stderr and "FMU_PYTHON_LIBRARY" in proc.stderr
