"""Every output tells the truth about its run: the manifest holds what ran, labels and statuses
come from it, failures and interruptions say their reason in one line and keep what was done.
"""

import hashlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from multiscale_fmu.harness.cli import main
from multiscale_fmu.harness.runtime.files import MARKER, PARTIAL, read_json, write_json
from multiscale_fmu.harness.runtime.fmu import model_description
from multiscale_fmu.harness.runtime.progress import Progress
from multiscale_fmu.harness.runtime.status import run_status, status_text

pytestmark = pytest.mark.fmu
CLI = [sys.executable, "-m", "multiscale_fmu"]


def step(capsys, fmu_dir, out, *extra, flavour="native", duration="0.3", amplitude="1e-3"):
    status = main(["--fmus", str(fmu_dir), "--flavour", flavour, "step", "--mode", "multiscale",
                   "--amplitude", amplitude, "--duration", duration, *extra, "--out", str(out)])
    said, err = capsys.readouterr()
    return status, said, err


# -- the manifest and the labels ------------------------------------------------------------

def test_the_manifest_holds_what_ran_and_the_label_follows_it(capsys, fmu_dir, tmp_path):
    """The README's example (--param controller.q_int=1e10): the figure, the manifest and the
    metrics say 1e10, the manifest has every parameter read back from the instances (those not
    set too), the FMU files' digests and GUIDs, the package versions and the status."""
    out = tmp_path / "o"
    status, said, _ = step(capsys, fmu_dir, out, "--param", "controller.q_int=1e10")
    assert status == 0 and "status: ok" in said
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "step" and manifest["status"] == "ok"
    assert "controller.q_int=1e10" in manifest["argv"] and manifest["packages"]["fmpy"]
    (run,) = manifest["runs"]
    assert run["label"] == "multiscale (q_int = 1e+10)" and run["status"] == "ok"
    assert run["scenario"]["q_int"] == 1e10 and run["scenario"]["flavour"] == "native"
    plant_md = model_description(fmu_dir / "MaglevPlantNative.fmu")
    starts = {v.name: float(v.start) for v in plant_md.modelVariables
              if v.causality == "parameter" and v.type == "Real"}
    assert run["parameters"]["controller"]["q_int"] == 1e10
    assert run["parameters"]["controller"]["mode"] == 1
    for name in ("a21", "b2", "travel"):                  # not set by the command: the FMU's own
        assert run["parameters"]["plant"][name] == starts[name]
    for inst, name in (("controller", "MultiscaleControllerNative.fmu"), ("plant", "MaglevPlantNative.fmu")):
        record = run["fmus"][inst]
        assert record["sha256"] == hashlib.sha256((fmu_dir / name).read_bytes()).hexdigest()
        assert record["guid"] == model_description(fmu_dir / name).guid
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok"
    assert not (out / PARTIAL).exists()


# -- statuses -------------------------------------------------------------------------------

def _result(y, r, u, at_stop=None, parameters=None, h=1e-3):
    n = len(y)
    names = ["time", "loop.y", "loop.r", "loop.u"] + (["plant.at_stop"] if at_stop is not None else [])
    table = np.zeros(n, dtype=[(k, "f8") for k in names])
    table["time"], table["loop.y"], table["loop.r"], table["loop.u"] = np.arange(n) * h, y, r, u
    if at_stop is not None:
        table["plant.at_stop"] = at_stop
    return SimpleNamespace(table=table, parameters=parameters or {}, names={"u": "u"})


def test_the_status_says_what_the_record_shows():
    """run_status on records made by hand, one finding each (and their combinations)."""
    sc = SimpleNamespace(amplitude=1.0)
    n, t = 1000, np.arange(1000) * 1e-3
    settled = {"settling_time_s": 0.1}
    good = 1 - np.exp(-t / 0.02)
    r = np.ones(n)
    assert run_status(sc, _result(good, r, good), settled) == []
    grows = np.exp(t) - 1                      # away from the setpoint, without end
    assert run_status(sc, _result(grows, r, grows), settled) == ["unstable"]
    nan = good.copy()
    nan[-1] = np.nan
    assert run_status(sc, _result(nan, r, good), settled) == ["unstable"]
    stop = np.minimum(good * 3, 2.5)           # on the stop at the end, far from the setpoint
    on = (stop >= 2.5).astype(float)
    assert run_status(sc, _result(stop, r, good, on), settled) == ["at stop"]
    touched = on.copy()
    touched[-100:] = 0
    assert run_status(sc, _result(good, r, good, touched), settled) == ["hit stop"]
    limited = {"plant": {"u_max": 6.0}, "controller": {"u_max": float("inf")}}
    at_limit = np.full(n, -6.0)
    assert run_status(sc, _result(good, r, at_limit, parameters=limited), settled) == ["saturated"]
    assert run_status(sc, _result(good, r, good * 5.9, parameters=limited), settled) == []
    never = {"settling_time_s": float("inf")}
    assert run_status(sc, _result(good, r, good), never) == ["not settled"]
    assert status_text(run_status(sc, _result(stop, r, at_limit, on, limited), never)) == \
        "at stop, saturated, not settled"


def test_step_prints_the_status_of_a_run_that_went_wrong(capsys, fmu_dir, tmp_path):
    """A plant made unstable by its gain, and a force limit (the controller not told) that
    cannot hold the stage against its negative stiffness: the run says so in its status (printed, in metrics.json, in the figure's title)."""
    status, said, _ = step(capsys, fmu_dir, tmp_path / "a", "--param", "plant.b2=0.5")
    assert status == 0 and "status: unstable" in said
    status, said, _ = step(capsys, fmu_dir, tmp_path / "b", "--param", "plant.u_max=1")
    assert status == 0
    line = next(s for s in said.splitlines() if s.startswith("status:"))
    assert "at stop" in line and "saturated" in line, line
    assert json.loads((tmp_path / "b" / "metrics.json").read_text())["status"] == line[len("status: "):]


def test_non_finite_numbers_are_written_as_inf_and_nan(tmp_path):
    """Strict JSON has no NaN or Infinity tokens: they are the strings "inf", "-inf", "nan",
    and read_json gives the floats back."""
    write_json(tmp_path / "m.json", {"settling_time_s": float("inf"), "x": [float("-inf"), float("nan"), 1.5]})
    text = (tmp_path / "m.json").read_text()
    assert '"inf"' in text and '"-inf"' in text and '"nan"' in text and "Infinity" not in text
    back = read_json(tmp_path / "m.json")
    assert back["settling_time_s"] == float("inf") and back["x"][0] == float("-inf")
    assert np.isnan(back["x"][1]) and back["x"][2] == 1.5


# -- failures with their reason ---------------------------------------------------------------

def test_a_failed_build_leaves_nothing_and_names_the_reason(tmp_path, capsys):
    """A spec whose design fails (an uncontrollable mode): one line with the FMU's own reason,
    and nothing in --out that looks finished."""
    spec = tmp_path / "bad.json"
    spec.write_text(json.dumps({"name": "Bad", "A": [[0, 1], [0, 0]], "B": [[0], [0]],
                                "Cp": [[1, 0]], "Q": [1, 1, 1], "R": [1], "Ts": 2e-4,
                                "output_units": ["m"]}))
    out = tmp_path / "fmus"
    status = main(["--flavour", "native", "build", "--spec", str(spec), "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 1 and "not stabilizable" in err and "uncontrollable" in err, err
    assert [line for line in err.splitlines() if not line.startswith("build: [")] == [err.splitlines()[-1]]
    assert not out.exists() or not any(out.iterdir())


def test_a_step_refused_mid_run_says_the_fmus_reason_and_keeps_the_rows(capsys, fmu_dir, tmp_path):
    """A plant made unstable, without stops, diverges until the controller refuses a step (its
    command is not finite): one line with the FMU's reason, exit 1; the rows before it, the
    metrics with the failure as status, PARTIAL.txt with the same reason. Values too large
    for any axis leave the figure out and say so, instead of a plotting traceback."""
    out = tmp_path / "o"
    status, _, err = step(capsys, fmu_dir, out, "--param", "plant.travel=0", "--param", "plant.b2=0.5",
                          duration="60")
    assert status == 1 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "fmi2DoStep returned fmi2Error" in err and "is not finite" in err
    reason = err.split(": ", 1)[1].strip()
    assert reason in (out / PARTIAL).read_text()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == f"failed: {reason}"
    assert len((out / "result.csv").read_text().splitlines()) > 1000
    assert (out / "response.png").exists() or metrics["figure"].startswith("response.png not drawn")


# -- interruptions ----------------------------------------------------------------------------

def _interrupt(argv, sig, cwd, after=4.0, group=False):
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=group)
    time.sleep(after)
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


@pytest.mark.parametrize("flavour, sig, code", [("python", signal.SIGINT, 130),
                                                ("native", signal.SIGINT, 130),
                                                ("native", signal.SIGTERM, 143)])
def test_a_signal_ends_a_run_in_one_line_and_keeps_what_it_computed(fmu_dir, tmp_path, flavour, sig, code):
    """Ctrl-C (also inside a Python-flavour FMU's step) or SIGTERM: exit 130 / 143, one line
    naming the signal and the time reached, no traceback; the folder keeps the steps done,
    PARTIAL.txt and the manifest name the signal. Off a terminal the run printed progress."""
    out = tmp_path / "o"
    # the native flavour is fast: its run streams the record (slower) to be still stepping
    rc, _, err = _interrupt(CLI + ["--fmus", str(fmu_dir), "--flavour", flavour, "step", "--mode",
                                   "multiscale", "--amplitude", "1e-3", "--duration", "400",
                                   "--out", str(out)] + (["--stream"] if flavour == "native" else []),
                            sig, tmp_path, after=7.0)
    name = signal.Signals(sig).name
    assert rc == code, err
    lines = [line for line in err.splitlines() if not line.startswith("co-simulation:")]
    assert len(lines) == 1 and f"interrupted by {name} at t = " in lines[0], err
    assert "Traceback" not in err and "co-simulation: " in err          # the progress, off a tty
    assert f"interrupted by {name}" in (out / PARTIAL).read_text()
    assert json.loads((out / "manifest.json").read_text())["status"].startswith(f"interrupted by {name}")
    rows = (out / "result.csv").read_text().splitlines()
    assert len(rows) > 1000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no hidden folder


def test_a_killed_run_leaves_its_folder_saying_it_never_ended(fmu_dir, tmp_path):
    out = tmp_path / "o"
    rc, _, _ = _interrupt(CLI + ["--fmus", str(fmu_dir), "--flavour", "native", "step", "--mode",
                                 "multiscale", "--amplitude", "1e-3", "--duration", "400",
                                 "--out", str(out)], signal.SIGKILL, tmp_path, after=3.0)
    assert rc == -signal.SIGKILL
    assert "has not ended" in (out / PARTIAL).read_text() and (out / MARKER).is_file()
    assert json.loads((out / "manifest.json").read_text())["status"] == "running"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_ctrl_c_ends_a_sweep_quietly_and_a_rerun_resumes(fmu_dir, tmp_path):
    """Ctrl-C reaches the whole process group, the Dask workers too: one line, no traceback,
    no worker's log; the runs done are in runs.csv."""
    out = tmp_path / "s"
    rc, _, err = _interrupt(CLI + ["--fmus", str(fmu_dir), "--flavour", "native", "sweep", "--mode",
                                   "multiscale", "--duration", "0.3", "--monte-carlo", "100000",
                                   "--spread", "plant.a21=10%", "--workers", "2", "--out", str(out)],
                            signal.SIGINT, tmp_path, after=20.0, group=True)
    assert rc == 130, err
    lines = [line for line in err.splitlines() if not line.startswith("sweep:")]
    assert len(lines) == 1 and "interrupted by SIGINT after" in lines[0] and "resumes" in lines[0], err
    assert "Traceback" not in err and "WARNING" not in err
    assert len((out / "runs.csv").read_text().splitlines()) > 1
    assert json.loads((out / "manifest.json").read_text())["status"].startswith("interrupted by SIGINT")


# -- progress ---------------------------------------------------------------------------------

def test_progress_off_a_terminal_is_a_line_every_few_seconds(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr("multiscale_fmu.harness.runtime.progress.time.monotonic", lambda: clock[0])
    stream = io.StringIO()
    bar = Progress("sweep", 100, "runs", stream=stream, every=5.0)
    for done in range(1, 101):
        clock[0] += 0.5                      # 50 s in all: a line at 5 s, 10 s, ... and the end
        bar(done)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert 9 <= len(lines) <= 11 and lines[0].startswith("sweep: 10/100 runs (10 %), 0:05 elapsed")
    assert "about 0:45 left" in lines[0] and lines[-1].startswith("sweep: 100/100 runs (100 %)")
    quiet = io.StringIO()
    short = Progress("build", 3, stream=quiet, every=5.0)
    for done in (1, 2, 3):
        short(done)                          # no time passes: nothing written
    assert quiet.getvalue() == ""
