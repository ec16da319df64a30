"""The FMUs in importers we did not write: libcosim (libcosimpy), Ecos (ecospy), SSP archives,
fmpy.ssp."""

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from multiscale_fmu.harness.runtime.scenario import Scenario, simulate
from multiscale_fmu.harness.hosts.ssp import NS, read_ssp, run_ssp

pytestmark = pytest.mark.fmu
SIGNALS = ("plant.x_pos", "plant.x_vel", "controller.u", "controller.xi")


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b))


def signal_err(theirs, ours, key):
    """max |theirs - ours| of a signal over its scale: its own largest value, except for the
    integral xi of the multiscale law, which stays at zero (eq. 18) but for rounding (~1e-20
    m s here), and rounding is no scale. Each sample adds Ts (y - y_m) to xi, and y - y_m is
    the position's rounding, at most c eps max|x_pos| (c the operations of one sample, a few
    tens); over the run's t_end / Ts samples that sums to c eps t_end max|x_pos|, so xi's scale
    is t_end max|x_pos| (or max|xi| where larger). A tolerance of 1e-12 on it leaves c < 4500
    for two runs that round differently (another process, another BLAS kernel)."""
    scale = np.max(np.abs(ours[key]))
    if key == "controller.xi":
        scale = max(scale, ours["time"][-1] * np.max(np.abs(ours["plant.x_pos"])))
    return np.max(np.abs(np.asarray(theirs[key]) - np.asarray(ours[key]))) / scale


@pytest.fixture(scope="module")
def libcosim_api(fmu_dir):
    pytest.importorskip("libcosimpy")
    from multiscale_fmu.harness.hosts.libcosim import libcosim_loop
    return libcosim_loop(fmu_dir, n_steps=1500)


def test_libcosim_equals_the_harness_in_jacobi_order(fmu_dir, libcosim_api):
    ours = simulate(Scenario(order="jacobi", duration=0.3), fmu_dir)
    lc = libcosim_api
    assert len(lc["time"]) == 1501
    assert lc["time"][1] == pytest.approx(2e-4, abs=1e-15)          # integer nanoseconds
    for key in SIGNALS:
        # libcosim's sample of step s (t_s) is our row s
        assert signal_err(lc, ours, key) < 1e-9, key
    assert lc["plant.x_pos"][-1] == pytest.approx(1e-3, rel=1e-6)


def test_libcosim_differs_from_gauss_seidel_by_the_sample_of_delay(fmu_dir, libcosim_api):
    gs = simulate(Scenario(order="gauss-seidel", duration=0.3), fmu_dir)
    assert rel_err(libcosim_api["plant.x_pos"], gs["plant.x_pos"]) > 1e-3


def test_ssp_archive_structure(fmu_dir):
    with zipfile.ZipFile(fmu_dir / "MultiscaleLoop.ssp") as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    assert {"SystemStructure.ssd", "resources/MultiscaleController.fmu",
            "resources/MaglevPlant.fmu"} <= names
    assert root.get("version") == "1.0"
    comps = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in comps] == ["controller", "plant"]
    assert len(root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)) == 3
    exp = root.find("ssd:DefaultExperiment", NS)
    assert float(exp.get("stopTime")) == pytest.approx(0.3)
    # each flavour's archive names its own system
    for name in ("MultiscaleLoop", "MultiscaleLoopNative"):
        with zipfile.ZipFile(fmu_dir / f"{name}.ssp") as z:
            ssd = ET.fromstring(z.read("SystemStructure.ssd"))
        assert ssd.get("name") == name and ssd.find("ssd:System", NS).get("name") == name
    system = read_ssp(fmu_dir / "MultiscaleLoop.ssp")
    assert system.parameters["controller"] == {"r": 1e-3, "mode": 1, "q_int": 1e12}
    assert system.step_size == pytest.approx(2e-4)


def test_ssp_runs_the_same_in_libcosim_and_in_the_harness(fmu_dir, libcosim_api):
    from multiscale_fmu.harness.hosts.libcosim import libcosim_ssp
    lc_ssp = libcosim_ssp(fmu_dir / "MultiscaleLoop.ssp", n_steps=1500)
    ours = run_ssp(fmu_dir / "MultiscaleLoop.ssp", order="jacobi")
    assert len(ours.table) == 1501
    for key in SIGNALS:
        assert signal_err(lc_ssp, libcosim_api, key) < 1e-12, key
        assert signal_err(lc_ssp, ours, key) < 1e-9, key


def test_fmpy_ssp_loads_our_archive(fmu_dir):
    """fmpy.ssp runs the archive (it does not apply parameter bindings: see docs/design.md)."""
    from fmpy.ssp.simulation import simulate_ssp
    res = simulate_ssp(str(fmu_dir / "MultiscaleLoop.ssp"), stop_time=0.01, step_size=2e-4)
    assert "plant.x_pos" in res.dtype.names and "controller.u" in res.dtype.names
    assert np.all(np.isfinite(res["plant.x_pos"]))


def test_cli_runs_an_ssp(fmu_dir, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "multiscale_fmu", "ssp", str(fmu_dir / "MultiscaleLoop.ssp"),
                           "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    data = np.loadtxt(tmp_path / "result.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == 1501
    header = (tmp_path / "result.csv").read_text().splitlines()[0].split(",")
    assert data[-1, header.index("plant.x_pos")] == pytest.approx(1e-3, rel=1e-6)


def test_native_ssp_runs_in_libcosim_like_the_native_loop(fmu_dir):
    pytest.importorskip("libcosimpy")
    from multiscale_fmu.harness.hosts.libcosim import libcosim_ssp
    lc = libcosim_ssp(fmu_dir / "MultiscaleLoopNative.ssp", n_steps=1500)
    ours = simulate(Scenario(order="jacobi", duration=0.3, flavour="native"), fmu_dir)
    for key in SIGNALS[:3]:
        assert rel_err(lc[key], ours[key]) < 1e-9, key


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_every_host_returns_the_same_rows_for_the_same_scenario(fmu_dir, flavour):
    """The hosts' one interface: a scenario in, a Result of rows 0..n at t_k = k h out, in the
    harness's convention; each host equal to the harness's master in its own order."""
    pytest.importorskip("libcosimpy")
    from multiscale_fmu.harness.hosts import run as run_in

    for host, order in (("c", "gauss-seidel"), ("libcosim", "jacobi")):
        sc = Scenario(order=order, duration=0.1, amplitude=5e-4, flavour=flavour)
        ours, theirs = run_in("fmpy", sc, fmu_dir), run_in(host, sc, fmu_dir)
        assert len(theirs.table) == len(ours.table) == 501 and theirs.order == order
        assert np.array_equal(theirs["time"], ours["time"])
        for key in SIGNALS:
            assert signal_err(theirs, ours, key) < 1e-12, (host, key)
    with pytest.raises(ValueError, match="cannot take the scenario's loads"):
        run_in("c", Scenario(loads=[(0.05, 0.1)]), fmu_dir)
    with pytest.raises(ValueError, match="cannot take the scenario's order"):
        run_in("libcosim", Scenario(), fmu_dir)


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_ecos_steps_the_pair_as_the_harness_does_in_jacobi_order(fmu_dir, flavour):
    """Ecos (its API: parallel stepping, both Python FMUs in two threads of one interpreter)
    ends where the harness's Jacobi loop ends. Its step sizes may differ from h in the last
    bits (t(n+1) - t(n)); the plant's step composed for such an h is exact to rounding, so 500
    steps agree to ~500 eps of the position."""
    from multiscale_fmu.harness.hosts import ecos

    why = ecos.missing()
    if why:
        pytest.skip(why)
    _, _, y = ecos.api_stepping(fmu_dir, flavour, 500, r=1e-3)
    ours = simulate(Scenario(order="jacobi", duration=0.1, flavour=flavour), fmu_dir)
    assert y == pytest.approx(ours["plant.y_pos"][500], rel=1e-12, abs=0.0)
