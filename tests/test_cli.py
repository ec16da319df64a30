"""The command line, tried as a new user would: bad input refused in one line (exit 2) before
anything runs, every option reaching the FMUs, outputs written whole."""

import json
import shutil
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest

from multiscale_fmu.harness.cli import main
from multiscale_fmu.harness.runtime.files import MARKER
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = pytest.mark.fmu
STEP = ["step", "--mode", "multiscale", "--amplitude", "1e-3", "--duration", "0.02"]


def run(capsys, argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.mark.parametrize("argv, says", [
    (STEP[:-1] + ["-1", "--out", "{tmp}/o"], "argument --duration: must be > 0, got -1"),
    (STEP[:-1] + ["nan", "--out", "{tmp}/o"], "argument --duration: expected a finite number"),
    (STEP[:-1] + ["inf", "--out", "{tmp}/o"], "argument --duration: expected a finite number"),
    (STEP[:-1] + ["0", "--out", "{tmp}/o"], "argument --duration: must be > 0"),
    (STEP[:-1] + ["1e9", "--out", "{tmp}/o"], "GiB, more than half of this machine"),
    (STEP + ["--load", "0.2@0", "--out", "{tmp}/o"], r"argument --load: the time must lie in \(0, 0.02\]"),
    (STEP + ["--load", "0.2@-1", "--out", "{tmp}/o"], "argument --load: .*the time must be >= 0"),
    (STEP + ["--load", "0.2@1", "--out", "{tmp}/o"], "argument --load: the time must lie in"),
    (STEP + ["--load", "inf@0.01", "--out", "{tmp}/o"], "argument --load: expected finite VALUE@TIME"),
    (STEP + ["--load", "0.2", "--out", "{tmp}/o"], "argument --load: expected VALUE@TIME"),
    (STEP + ["--setpoint", "1e-3@0", "--out", "{tmp}/o"], "argument --setpoint: the time must lie in"),
    (STEP + ["--step-at", "0.05", "--out", "{tmp}/o"], r"argument --step-at: must lie in \[0, 0.02\)"),
    (STEP + ["--random-load", "0.1@5000", "--out", "{tmp}/o"], "argument --random-load"),
    (STEP + ["--out", "{tmp}/afile"], "argument --out: .*is a file, not a folder"),
    (STEP + ["--out", "{tmp}/foreign"], "argument --out: .*not empty and was not written by this tool"),
    (STEP + ["--out", "/proc/multiscale-fmu-test/o"], "argument --out: cannot create /proc/multiscale"),
    (STEP + ["--out", "{tmp}/o", "--channel", "2"], r"argument --channel: must lie in 1..1"),
    (STEP + ["--out", "{tmp}/o", "--param", "controller.q_in=1"], "did you mean q_int"),
    (STEP + ["--out", "{tmp}/o", "--param", "controller.u=1"], "controller.u is an output"),
    (STEP + ["--out", "{tmp}/o", "--param", "stage.q_int=1"], "the instance must be controller or plant"),
    (STEP + ["--out", "{tmp}/o", "--param", "controller.mode=two"], "expected a Integer"),
    (STEP + ["--out", "{tmp}/o", "--plant", "{tmp}/truncated.fmu"], "argument --plant: .*not an FMU"),
    (STEP + ["--out", "{tmp}/o", "--controller", "{fmus}/MaglevPlant.fmu"], "do not make the loop"),
    (STEP + ["--out", "{tmp}/o", "--fmus", "{tmp}/nowhere"], "not found: run `python -m multiscale_fmu build` first"),
    (["step", "--mode", "fast", "--amplitude", "1", "--duration", "1", "--out", "{tmp}/o"], "argument --mode: invalid choice"),
    (["paper", "--only", "fig7", "--out", "{tmp}/o"], "argument --only: unknown experiment"),
    (["ssp", "{tmp}/truncated.ssp"], "argument file: .*not an SSP archive"),
    (["bench", "--repeat", "0"], "argument --repeat: must be >= 1"),
    (["claims", "--load", "0.2@0.5", "--out", "{tmp}/o"], r"argument --load: the time must lie in \(0, 0.3\)"),
    # one value, one source: an option and a --param, a --param twice, a driven input
    (STEP + ["--out", "{tmp}/o", "--q-int", "1e8", "--param", "controller.q_int=1e14"],
     "controller.q_int and --q-int both set"),
    (STEP + ["--out", "{tmp}/o", "--param", "controller.mode=0"], "controller.mode and --mode both set"),
    (STEP + ["--out", "{tmp}/o", "--param", "plant.b2=1", "--param", "plant.b2=2"],
     r"plant.b2 given twice \(plant.b2=1 and plant.b2=2\)"),
    (STEP + ["--out", "{tmp}/o", "--param", "plant.d=1"], "plant.d is an input the scenario drives"),
    (STEP + ["--out", "{tmp}/o", "--param", "controller.y_pos=1"], "controller.y_pos is an input the"),
    (["demo", "--out", "{tmp}/o", "--param", "controller.mode=0"], "the demo runs the multiscale"),
    (STEP + ["--random-load", "1@1e-9", "--out", "{tmp}/o"],
     "argument --random-load: a cutoff of 1e-09 Hz needs a filter response of 5e\\+13 samples"),
    # sweep: typed and distinct grid values, one source per parameter, a scheduler that answers
    (["sweep", "--vary", "controller.anti_windup=0,1.5", "--out", "{tmp}/o"],
     "--vary controller.anti_windup: an Integer: expected a whole number, got '1.5'"),
    (["sweep", "--vary", "plant.a21=x1,5477.53", "--out", "{tmp}/o"], "the value 5477.53 is given twice"),
    (["sweep", "--vary", "controller.mode=0,3", "--out", "{tmp}/o"], "the modes of a sweep are chosen by --mode"),
    (["sweep", "--vary", "plant.b2=1,2", "--param", "plant.b2=2", "--out", "{tmp}/o"],
     "plant.b2 is also set by --param"),
    (["sweep", "--vary", "plant.b2=1", "--vary", "plant.b2=2", "--out", "{tmp}/o"], "plant.b2 given twice"),
    (["sweep", "--vary", "controller.q_int=1,2", "--q-int", "1e8", "--out", "{tmp}/o"],
     "controller.q_int and --q-int both set"),
    (["sweep", "--monte-carlo", "3", "--spread", "controller.anti_windup=10%", "--out", "{tmp}/o"],
     "only Real parameters can be spread"),
    (["sweep", "--scheduler", "foo", "--out", "{tmp}/o"], "argument --scheduler: expected tcp://HOST:PORT"),
    (["sweep", "--scheduler", "tcp://127.0.0.1:9", "--out", "{tmp}/o"],
     "no Dask scheduler answers at tcp://127.0.0.1:9 within 5 s"),
])
def test_a_bad_argument_is_refused_in_one_line(capsys, fmu_dir, tmp_path, argv, says):
    import re
    (tmp_path / "afile").write_text("x")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "thesis.tex").write_text("mine")
    data = (fmu_dir / "MaglevPlant.fmu").read_bytes()
    (tmp_path / "truncated.fmu").write_bytes(data[:4000])
    (tmp_path / "truncated.ssp").write_bytes((fmu_dir / "MultiscaleLoop.ssp").read_bytes()[:4000])
    argv = [a.format(tmp=tmp_path, fmus=fmu_dir) for a in argv]
    if "--fmus" not in argv:
        argv = ["--fmus", str(fmu_dir)] + argv
    status, out, err = run(capsys, argv)
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert re.search(says, err), err
    assert not (tmp_path / "o").exists()
    assert (tmp_path / "foreign" / "thesis.tex").read_text() == "mine"


def test_no_traceback_for_a_bad_argument_in_a_fresh_process(fmu_dir, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "multiscale_fmu", "--fmus", str(fmu_dir), *STEP[:-1], "-5",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert proc.stderr.startswith("python -m multiscale_fmu: argument --duration")


def test_negative_numbers_and_options_in_any_position(capsys, fmu_dir, tmp_path):
    status, out, _ = run(capsys, ["step", "--mode", "multiscale", "--amplitude", "-1e-3",
                                  "--duration", "0.05", "--load", "-0.1@0.04", "--out", tmp_path / "o",
                                  "--fmus", fmu_dir, "--flavour", "native"])
    assert status == 0
    assert "setpoint 0 -> -0.001 at 0 s" in out and "load -0.1 at 0.04 s" in out
    res = np.genfromtxt(tmp_path / "o" / "result.csv", delimiter=",", names=True)
    ref = simulate(Scenario(amplitude=-1e-3, duration=0.05, loads=[(0.04, -0.1)], flavour="native"),
                   fmu_dir)
    assert np.allclose(res["plantx_pos"], ref["plant.x_pos"], rtol=1e-12, atol=0)


def test_param_reaches_the_fmus_and_step_at_moves_the_step(capsys, fmu_dir, tmp_path):
    status, out, _ = run(capsys, ["--fmus", fmu_dir, "step", "--mode", "conventional",
                                  "--amplitude", "1e-3", "--duration", "0.1", "--step-at", "0.02",
                                  "--param", "controller.q_int=1e10", "--param", "plant.a21=5600",
                                  "--param", "controller.Ts=1e-4", "--out", tmp_path / "o"])
    assert status == 0
    ref = simulate(Scenario(mode="conventional", duration=0.1, step_time=0.02,
                            controller={"q_int": 1e10, "Ts": 1e-4}, plant={"a21": 5600.0}), fmu_dir)
    res = np.genfromtxt(tmp_path / "o" / "result.csv", delimiter=",", names=True)
    assert np.array_equal(res["plantx_pos"], ref["plant.x_pos"])
    assert np.all(res["controllerr"][res["time"] < 0.02 - 1e-12] == 0)
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["segments"][0]["event"] == "setpoint 0 -> 0.001 at 0.02 s"


def test_your_own_fmus_with_a_compatible_interface(capsys, fmu_dir, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    shutil.copy(fmu_dir / "MultiscaleControllerNative.fmu", mine / "AcmeController.fmu")
    shutil.copy(fmu_dir / "MaglevPlant.fmu", mine / "Stage.fmu")
    status, out, _ = run(capsys, ["step", "--mode", "multiscale", "--amplitude", "1e-3", "--duration",
                                  "0.05", "--controller", mine / "AcmeController.fmu", "--plant",
                                  mine / "Stage.fmu", "--out", tmp_path / "o"])
    assert status == 0 and "setpoint 0 -> 0.001" in out


def test_a_metrics_row_per_setpoint_segment_and_per_load(capsys, fmu_dir, tmp_path):
    status, out, _ = run(capsys, ["--fmus", fmu_dir, "step", "--mode", "multiscale", "--amplitude", "1e-3",
                                  "--duration", "0.3", "--setpoint", "0.5e-3@0.1", "--load", "0.2@0.2",
                                  "--out", tmp_path / "o"])
    assert status == 0
    rows = [line for line in out.splitlines() if line.startswith(("setpoint", "load"))]
    assert [r.split("  ")[0] for r in rows] == ["setpoint 0 -> 0.001 at 0 s",
                                                 "setpoint 0.001 -> 0.0005 at 0.1 s", "load 0.2 at 0.2 s"]
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert len(metrics["segments"]) == 3 and metrics["load1_peak_deviation_m"] > 0


def test_a_run_replaces_its_folder_and_a_failed_run_is_marked_partial(capsys, fmu_dir, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / MARKER).write_text("")
    (out / "stale.png").write_text("an earlier run's figure")
    status, _, _ = run(capsys, ["--fmus", fmu_dir, *STEP, "--out", out])
    assert status == 0 and not (out / "stale.png").exists()
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "manifest.json", "metrics.json",
                                                           "response.png", "result.csv"])
    status, _, err = run(capsys, ["--fmus", fmu_dir, *STEP, "--out", out, "--param", "controller.r_u=-1"])
    assert status == 1 and "r_u: the LQ input weight must be > 0" in err and err.count("\n") == 1
    assert (out / "PARTIAL.txt").is_file() and (out / "result.csv").is_file()
    assert not (out / "response.png").exists()


def test_paper_only_updates_its_part_of_the_report(capsys, fmu_dir, tmp_path):
    """``paper --only`` reruns its experiments and keeps the others of the folder's report (a
    report made by the same flavour); a run of another flavour replaces the folder whole."""
    out = tmp_path / "paper"
    assert run(capsys, ["--fmus", fmu_dir, "paper", "--only", "fig5", "fig6", "--out", out])[0] == 0
    fig6 = (out / "fig6.png").stat().st_mtime_ns
    status, said, _ = run(capsys, ["--fmus", fmu_dir, "paper", "--only", "fig5", "--out", out])
    assert status == 0 and "the other experiments of its report are kept" in said
    report = (out / "report.md").read_text()
    assert "fig5.png" in report and "fig6.png" in report and (out / "fig6.png").stat().st_mtime_ns == fig6
    summary = json.loads((out / "summary.json").read_text())
    assert {"fig5", "fig6"} <= set(summary)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["experiments"] == ["fig5"] and manifest["kept"]["experiments"] == ["fig6"]
    assert manifest["status"] == "ok" and manifest["flavour"] == "python"
    assert run(capsys, ["--fmus", fmu_dir, "--flavour", "native", "paper", "--only", "fig5",
                        "--out", out])[0] == 0
    assert not (out / "fig6.png").exists() and "fig6" not in json.loads((out / "summary.json").read_text())


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"multiscale-fmu {metadata.version('multiscale-fmu')}"


def test_step_notes_a_plant_limit_the_controller_is_not_told(fmu_dir, tmp_path, capsys):
    """A plant that limits the force (u_max, or force_model 1's F_bias) below the controller's
    u_max gets one note line naming both and the --param that fixes it; none when they agree."""
    base = ["--fmus", fmu_dir, "--flavour", "native", "step", "--mode", "multiscale",
            "--amplitude", "1e-3", "--duration", "0.02"]
    status, _, err = run(capsys, base + ["--param", "plant.u_max=6", "--out", tmp_path / "a"])
    assert status == 0
    assert ("note: plant.u_max limits the force to +-6 but controller.u_max is 0 (no limit): the "
            "controller does not know the limit (set --param controller.u_max=6)") in err
    status, _, err = run(capsys, base + ["--param", "plant.u_max=6", "--param", "controller.u_max=inf",
                                         "--out", tmp_path / "d"])
    assert status == 0 and "but controller.u_max is inf (no limit)" in err
    # a limit of 0 is none (the FMUs' start values): no bogus "limits the force to +-0"
    status, _, err = run(capsys, base + ["--param", "plant.u_max=0", "--param", "controller.u_max=6",
                                         "--out", tmp_path / "e"])
    assert status == 0 and "note:" not in err
    status, _, err = run(capsys, base + ["--param", "plant.force_model=1", "--out", tmp_path / "b"])
    assert status == 0 and "plant.F_bias (force_model 1: the pair's range) limits the force to +-8.58547" in err
    status, _, err = run(capsys, base + ["--param", "plant.u_max=6", "--param", "controller.u_max=6",
                                         "--out", tmp_path / "c"])
    assert status == 0 and "note:" not in err


def test_output_folders_get_the_users_umask(fmu_dir, tmp_path):
    """A run's folder is made private (mkdtemp's 0700) while it is written, then given the mode
    the user's umask asks for, as any folder the user makes."""
    import os

    old = os.umask(0o022)
    try:
        assert main(["--fmus", str(fmu_dir), "step", "--mode", "multiscale", "--amplitude", "1e-3",
                     "--duration", "0.01", "--out", str(tmp_path / "o")]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "o").stat().st_mode & 0o777 == 0o755
