"""The installable tool: the wheel, installed into a fresh venv outside the checkout, builds the
FMUs and runs a step with the user's own parameters, writing only into the user's folder."""

import json
import subprocess
import sys
import venv
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv with the wheel (and its dependencies from the package index) installed."""
    root = tmp_path_factory.mktemp("wheel")
    wheels = root / "dist"
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels),
                           str(ROOT)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = wheels.glob("multiscale_fmu-*.whl")
    # every source file of the checkout is in the wheel, under the one import name
    import zipfile

    names = set(zipfile.ZipFile(wheel).namelist())
    for base, prefix in ((ROOT / "fmu_src", "multiscale_fmu"), (ROOT / "harness", "multiscale_fmu/harness")):
        for f in base.rglob("*"):
            if f.suffix in (".py", ".c", ".h", ".json") and "__pycache__" not in f.parts:
                assert f"{prefix}/{f.relative_to(base).as_posix()}" in names, f
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=True)
    proc = subprocess.run([str(env_dir / "bin" / "pip"), "install", "-q", str(wheel)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot install the wheel's dependencies here: {proc.stderr[-500:]}")
    return env_dir


def test_the_wheel_builds_the_fmus_and_runs_a_step_outside_the_checkout(installed, tmp_path):
    tool = installed / "bin" / "multiscale-fmu"
    env = {"PATH": f"{installed / 'bin'}:/usr/bin:/bin", "HOME": str(tmp_path)}
    work = tmp_path / "user"
    work.mkdir()
    missing = subprocess.run([str(tool), "demo"], cwd=work, capture_output=True, text=True, env=env)
    assert missing.returncode == 2 and "run `multiscale-fmu build` first" in missing.stderr
    built = subprocess.run([str(tool), "build", "--native"], cwd=work, capture_output=True, text=True,
                           env=env)
    assert built.returncode == 0, built.stderr[-2000:]
    assert {p.name for p in (work / "artifacts").glob("*.fmu")} == {
        "MultiscaleController.fmu", "MaglevPlant.fmu", "MultiscaleControllerNative.fmu",
        "MaglevPlantNative.fmu"}
    step = subprocess.run([str(tool), "step", "--mode", "conventional", "--amplitude", "5e-4",
                           "--duration", "0.1", "--param", "controller.q_int=1e10",
                           "--param", "controller.switch_time=0.01", "--flavour", "native",
                           "--out", "run"], cwd=work, capture_output=True, text=True, env=env)
    assert step.returncode == 0, step.stderr[-2000:]
    metrics = json.loads((work / "run" / "metrics.json").read_text())
    assert 0 < metrics["overshoot_pct"] < 30 and metrics["segments"][0]["event"].startswith("setpoint 0 -> 0.0005")
    site = next((installed / "lib").glob("python3*/site-packages"))
    assert not (site / "artifacts").exists() and not (site / "run").exists()
    # one import name of its own: no generic top-level names (harness, fmu_src) in site-packages
    (dist,) = site.glob("multiscale_fmu-*.dist-info")
    assert (dist / "top_level.txt").read_text().split() == ["multiscale_fmu"]
    assert not (site / "harness").exists() and not (site / "fmu_src").exists()
    version = subprocess.run([str(tool), "--version"], capture_output=True, text=True, env=env)
    assert version.stdout.strip() == f"multiscale-fmu {metadata.version('multiscale-fmu')}"
