"""The installable tool: the wheel, installed into a fresh venv outside the checkout, builds the
FMUs and runs a step with the user's own parameters, writing only into the user's folder."""

import json
import os
import subprocess
import sys
import venv
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = [pytest.mark.fmu, pytest.mark.toolchain, pytest.mark.skipif(
    os.environ.get("MULTISCALE_FMU_AT_LOWER_BOUNDS") == "1",
    reason="the wheel's venv installs the newest dependencies, not the lower bounds: CI's first "
           "run covers it")]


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


def test_the_example_ci_job_passes_and_fails_readably_on_a_changed_gain(installed, tmp_path):
    """docs/ci/cosim-check.sh as a user's CI runs it, in a folder outside the checkout with only
    the wheel installed: it passes on the default FMUs; when the controller's integral weight
    is raised (q_int 1e12 -> 1e14: overshoot 1.9 % -> 3.6 %, over the 3 % limit) it fails, and
    its lines and JUnit reports name the requirement, the limit, the value and the scenario."""
    import shutil
    import xml.etree.ElementTree as ET

    job = tmp_path / "cosim"
    shutil.copytree(ROOT / "docs" / "ci", job)
    (wheel,) = (installed.parent / "dist").glob("multiscale_fmu-*.whl")
    base = Path(getattr(sys, "_base_executable", sys.executable)).parent
    env = {"PATH": f"{base}:/usr/bin:/bin", "HOME": str(tmp_path), "MULTISCALE_FMU": str(wheel),
           "VENV": str(installed)}       # the venv of the wheel, to spare a second install
    passed = subprocess.run(["bash", str(job / "cosim-check.sh")], cwd=tmp_path, capture_output=True,
                            text=True, env=env)
    assert passed.returncode == 0, passed.stdout[-3000:] + passed.stderr[-3000:]
    assert "check: all 3 scenarios passed" in passed.stdout and "2 passed" in passed.stdout
    suites = ET.parse(job / "reports" / "check.xml").getroot()     # 3 runs, 10 requirements
    assert suites.get("tests") == "13" and suites.get("failures") == "0" and suites.get("errors") == "0"
    assert "3 of 3 scenarios passed" in (job / "reports" / "summary.md").read_text()
    assert (job / "reports" / "check" / "load" / "response.png").is_file()

    # the user's change: a stiffer integral action, in the test and in the criteria file
    test = job / "test_cosim.py"
    test.write_text(test.read_text().replace("Q_INT = 1e12", "Q_INT = 1e14"))
    crit = job / "criteria.toml"
    crit.write_text(crit.read_text().replace("[scenario.step]\n",
                                             '[scenario.step]\nparam = {"controller.q_int" = 1e14}\n'))
    failed = subprocess.run(["bash", str(job / "cosim-check.sh")], cwd=tmp_path, capture_output=True,
                            text=True, env=env)
    assert failed.returncode == 1, failed.stdout[-3000:] + failed.stderr[-3000:]
    line = "[step] overshoot_pct <= 3: violated, the value is 3.6468 (limit <= 3)"
    assert f"multiscale-fmu: check: {line}" in failed.stderr
    assert "multiscale-fmu: check: 1 of 3 scenarios failed" in failed.stderr
    report = ET.parse(job / "reports" / "check.xml").getroot()
    messages = [f.get("message") for f in report.iter("failure")]
    assert line in messages and report.get("failures") == str(len(messages))
    pytest_report = ET.parse(job / "reports" / "pytest.xml").getroot()
    failures = {c.get("name"): c.find("failure").get("message") for c in pytest_report.iter("testcase")
                if c.find("failure") is not None}
    assert sorted(failures) == ["test_every_scenario_of_the_criteria_file",
                                "test_the_step_meets_its_specification"]
    assert line in failures["test_every_scenario_of_the_criteria_file"]
    assert ("[multiscale (q_int = 1e+14)] overshoot_pct <= 3: violated, the value is 3.6468 "
            "(limit <= 3)") in failures["test_the_step_meets_its_specification"]
    assert "❌" in (job / "reports" / "summary.md").read_text()
