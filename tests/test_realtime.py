"""``realtime``: the closed loop against the wall clock (runtime/realtime.py, fastloop.c's
fastloop_realtime). Without an overrun the record is the offline run's bit for bit (the same
calls with the same values), with the plant in the controller's process or in its own; an
overrun hands the plant the held command and is counted; the deadlines never move; the
command writes what it measured and ends cleanly on Ctrl-C.

Timing on a shared machine is not under the test's control: where a run may overrun, the test
asserts what holds either way (the rows before the first overrun equal the offline run's)."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from multiscale_fmu.harness.cli import main
from multiscale_fmu.harness.runtime.realtime import Config, empty_loop
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = [pytest.mark.fmu, pytest.mark.skipif(not sys.platform.startswith("linux"),
                                                  reason="the realtime loop is Linux's")]

SCENARIO = dict(amplitude=1e-3, duration=0.02, loads=[(0.01, 0.2)], noise_pos=2.5e-9, seed=3)


def assert_equal_until_overrun(rt, offline):
    """Rows before the first overrun equal the offline run's; all of them without one."""
    held = np.flatnonzero(rt.timing.held)
    first = held[0] if held.size else len(offline.table)
    for name in offline.columns:
        assert np.array_equal(rt[name][:first], offline[name][:first]), name
    if rt.timing.overruns == 0:
        for name in offline.columns:
            assert np.array_equal(rt[name], offline[name]), name
    return first


@pytest.mark.parametrize("flavour", ["native", "python"])
@pytest.mark.parametrize("plant_process", [True, False])
def test_a_run_without_overruns_is_the_offline_run_bit_for_bit(fmu_dir, flavour, plant_process):
    sc = Scenario(flavour=flavour, **SCENARIO)
    offline = simulate(sc, fmu_dir)
    # a 1-ms period leaves the loop 5x the communication step: an overrun is then rare
    rt = simulate(sc, fmu_dir, realtime=Config(period_s=1e-3, plant_process=plant_process))
    assert rt.timing.cycles == sc.n_steps and rt.timing.held.sum() == rt.timing.overruns
    assert_equal_until_overrun(rt, offline)
    assert np.all(rt.timing.latency_ns[:rt.timing.cycles] >= 0)   # never woken before a deadline
    assert np.all(rt.timing.end_ns >= rt.timing.latency_ns)


@pytest.mark.parametrize("plant_process", [True, False])
def test_late_commands_are_held_counted_and_the_deadlines_do_not_move(fmu_dir, plant_process):
    sc = Scenario(flavour="native", **dict(SCENARIO, duration=0.1))
    offline = simulate(sc, fmu_dir)
    # a 0.1-us period: no cycle can keep it, every command is late
    rt = simulate(sc, fmu_dir, realtime=Config(period_s=1e-7, plant_process=plant_process))
    t = rt.timing
    assert t.overruns == t.cycles == sc.n_steps and np.all(t.held == 1)
    n = t.cycles
    # the plant got, every period, the command of the period before (held): controller.u's
    # row k is the command computed at t_(k-1), plant.u's row k what the plant applied at t_k
    assert np.array_equal(rt["plant.u"][:n], rt["controller.u"][:n])
    assert not np.array_equal(rt["plant.x_pos"], offline["plant.x_pos"])
    # the deadlines stay t0 + k period: the lateness grows by what a cycle takes beyond 0.1 us
    assert t.latency_ns[n - 1] > t.latency_ns[0] + (n - 1) * 200
    assert np.all(np.diff(t.latency_ns[:n]) >= -100)


def test_the_empty_loop_measures_the_floor():
    t = empty_loop(Config(period_s=2e-4), 200)
    s = t.summary()
    assert t.cycles == 200 and s["cycles"] == 200 and np.all(t.latency_ns[:200] >= 0)
    assert s["latency_us"]["p50"] <= s["latency_us"]["p99"] <= s["latency_us"]["max"]
    assert s["overruns"] == int(np.sum(t.end_ns[:200] > t.period_ns)) == int(t.held.sum())


def test_a_busy_wait_tail_wakes_no_earlier_than_the_deadline():
    t = empty_loop(Config(period_s=2e-4, busy_s=5e-5), 100)
    assert t.cycles == 100 and np.all(t.latency_ns[:100] >= 0)


def test_the_command_writes_what_it_measured(fmu_dir, tmp_path, capsys):
    out = tmp_path / "rt"
    assert main(["--fmus", str(fmu_dir), "--flavour", "native", "realtime", "--duration", "0.02",
                 "--period-us", "1000", "--floor-seconds", "0.02", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    report = json.loads((out / "realtime.json").read_text())
    assert report["loop"]["cycles"] == 101 and report["floor"]["cycles"] == 20
    assert report["equals_offline_run"] == (report["loop"]["overruns"] == 0)
    assert set(report["loop"]["latency_us"]) == {"p50", "p99", "p99.9", "p99.99", "max"}
    assert report["plant"] == "own process" and report["period_us"] == 1000
    rows = (out / "timing.csv").read_text().splitlines()
    assert rows[0] == "cycle,latency_us,controller_us,end_us,overrun" and len(rows) == 102
    for f in ("latency.png", "result.csv", "metrics.json", "response.png", "manifest.json"):
        assert (out / f).is_file(), f
    assert "FMU loop: wake-up latency" in text and "empty loop: wake-up latency" in text
    assert f"cycles 101, overruns {report['loop']['overruns']}" in text


@pytest.mark.parametrize("argv, message", [
    (["--busy-us", "300"], "argument --busy-us: must be shorter than the period (200 us)"),
    (["--cpu", "999"], "argument --cpu: this machine has CPUs"),
    (["--period-us", "-1"], "argument --period-us"),
])
def test_bad_options_are_one_line_before_anything_runs(fmu_dir, tmp_path, capsys, argv, message):
    assert main(["--fmus", str(fmu_dir), "realtime", "--duration", "0.01", *argv, "--out",
                 str(tmp_path / "x")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x" / "realtime.json").exists()


def test_ctrl_c_ends_the_run_cleanly_keeping_what_it_recorded(fmu_dir, tmp_path):
    out = tmp_path / "rt"
    proc = subprocess.Popen([sys.executable, "-m", "multiscale_fmu", "--fmus", str(fmu_dir),
                             "--flavour", "native", "realtime", "--duration", "20",
                             "--floor-seconds", "0", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "PARTIAL.txt").exists():
        time.sleep(0.2)
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    last = stderr.strip().splitlines()[-1]
    assert "interrupted by SIGINT" in last and "Traceback" not in stderr
    rows = (out / "result.csv").read_text().splitlines()
    assert 100 < len(rows) < 100001                     # the steps done, not the 20 s

