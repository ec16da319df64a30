"""The sweep on Dask: a run equals a ``step`` run bit for bit, reruns skip what is done, a failing
run is recorded, 1 or 2 workers give the same rows, and a worker's session (instances reset and
reused) gives the rows of fresh instances."""

import json

import numpy as np
import pytest

from multiscale_fmu.harness.cli import main
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate, window_metrics
from multiscale_fmu.harness.runtime.session import Session
from multiscale_fmu.harness.studies.sweep import METRICS, RunSpec, local_cluster, read_runs, run_one

pytestmark = pytest.mark.fmu
GRID = ["--mode", "multiscale", "--mode", "conventional", "--duration", "0.1",
        "--vary", "controller.q_int=1e10,x1", "--vary", "plant.a21=x0.9,x1.1"]


def sweep(capsys, fmu_dir, out, *extra, flavour="native", expect=0):
    status = main(["--fmus", str(fmu_dir), "--flavour", flavour, "sweep", *extra, "--out", str(out)])
    captured = capsys.readouterr()
    assert status == expect, captured.err
    sweep.err = captured.err
    return read_runs(out / "runs.csv")


def test_a_sweep_run_equals_a_step_run_bit_for_bit(capsys, fmu_dir, tmp_path):
    rows = sweep(capsys, fmu_dir, tmp_path / "s", *GRID, "--workers", "2", "--load", "0.1@0.06")
    assert len(rows) == 8
    # a run is ok, or its step never settled before the load came (a settling time of inf,
    # kept in the table): nothing else happens on this grid
    for r in rows:
        assert r["status"] == ("ok" if np.isfinite(r["settling_time_s"]) else "not settled"), r
    for row in rows[:3]:
        sc = Scenario(mode=row["mode"], duration=0.1, loads=[(0.06, 0.1)], flavour="native",
                      controller={"q_int": row["controller.q_int"]}, plant={"a21": row["plant.a21"]})
        ref = window_metrics(sc, simulate(sc, fmu_dir))
        for key in METRICS + ("load1_peak_deviation_m",):
            assert row[key] == ref[key] or (np.isnan(row[key]) and np.isnan(ref[key])), key
    # and the CLI's step of the same parameters writes the same metrics
    first = rows[0]
    assert main(["--fmus", str(fmu_dir), "--flavour", "native", "step", "--mode", first["mode"],
                 "--amplitude", "1e-3", "--duration", "0.1", "--load", "0.1@0.06",
                 "--param", f"controller.q_int={first['controller.q_int']!r}",
                 "--param", f"plant.a21={first['plant.a21']!r}", "--out", str(tmp_path / "step")]) == 0
    step = json.loads((tmp_path / "step" / "metrics.json").read_text())
    for key in METRICS:
        assert first[key] == float(step[key]) or (np.isnan(first[key]) and step[key] == "nan"), key
    assert step["status"] == first["status"]
    for png in ("hist_overshoot_pct.png", "overshoot_pct_vs_plant.a21.png", "grid_map.png"):
        assert (tmp_path / "s" / png).stat().st_size > 5000


def test_a_rerun_skips_the_runs_done_and_completes_the_rest(capsys, fmu_dir, tmp_path):
    out = tmp_path / "s"
    rows = sweep(capsys, fmu_dir, out, *GRID, "--workers", "1")
    lines = (out / "runs.csv").read_text().splitlines()
    (out / "runs.csv").write_text("\n".join(lines[:4]) + "\n")          # 3 of 8 kept
    again = sweep(capsys, fmu_dir, out, *GRID, "--workers", "1")
    assert len(again) == 8 and len({r["key"] for r in again}) == 8
    assert [r["wall_s"] for r in again[:3]] == [r["wall_s"] for r in rows[:3]]   # not rerun
    sweep(capsys, fmu_dir, out, *GRID, "--workers", "1")
    assert len(read_runs(out / "runs.csv")) == 8


def test_a_failing_run_is_recorded_not_fatal(capsys, fmu_dir, tmp_path):
    rows = sweep(capsys, fmu_dir, tmp_path / "s", "--mode", "multiscale", "--duration", "0.05",
                 "--vary", "controller.r_u=-1,1", "--vary", "plant.a21=x1,x8", "--workers", "2",
                 expect=1)
    # every run is written, then the sweep exits 1 with one line naming the count and a reason
    assert len(rows) == 4 and sweep.err.count("\n") == 1
    assert "2 of 4 runs failed (the first: failed: " in sweep.err and "r_u" in sweep.err
    status = {(r["controller.r_u"], round(r["plant.a21"])): r["status"] for r in rows}
    assert status[(-1.0, 5478)].startswith("failed: ") and "r_u: the LQ input weight" in status[(-1.0, 5478)]
    assert status[(1.0, 5478)] == "ok"
    assert status[(1.0, 43820)] == "unstable, not settled"


def test_one_and_two_workers_reused_or_fresh_instances_give_the_same_rows(capsys, fmu_dir, tmp_path):
    spread = ["--mode", "multiscale", "--duration", "0.05", "--monte-carlo", "6", "--spread",
              "plant.a21=10%", "--spread", "plant.b2=normal:5%", "--seed", "3", "--noise-pos", "1e-9"]
    one = sweep(capsys, fmu_dir, tmp_path / "one", *spread, "--workers", "1")
    two = sweep(capsys, fmu_dir, tmp_path / "two", *spread, "--workers", "2", "--fresh")
    key = lambda rows: {r["key"]: {k: v for k, v in r.items() if k != "wall_s"} for r in rows}  # noqa: E731
    assert key(one) == key(two) and len(one) == 6
    a21 = [r["plant.a21"] for r in one]
    assert all(0.9 * 5477.53 <= a <= 1.1 * 5477.53 for a in a21) and len(set(a21)) == 6


@pytest.mark.parametrize("argv, says", [
    (["--vary", "controller.q_in=1,2"], "did you mean q_int"),
    (["--vary", "controller.q_int=1,fast"], "expected a number or xFACTOR"),
    # a limit that is off starts at 0: xF of it would be the same run, no limit, for every F
    (["--vary", "controller.u_max=x2"], "scales the start value, which is 0 (a limit's 0: no limit)"),
    (["--monte-carlo", "5", "--spread", "plant.a21=150%"], "must lie in"),
    (["--spread", "plant.a21=10%"], "needs --monte-carlo"),
    (["--monte-carlo", "5"], "give --spread"),
])
def test_bad_sweep_arguments_are_refused_in_one_line(capsys, fmu_dir, tmp_path, argv, says):
    status = main(["--fmus", str(fmu_dir), "sweep", *argv, "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert status == 2 and says in err and err.count("\n") == 1


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_runs_in_a_session_equal_fresh_runs_bit_for_bit(fmu_dir, flavour):
    """A worker's Session resets and reuses the FMUs' instances and the exchange buffers: its
    rows equal those of runs that each instantiate their own, float for float (repr), also
    after a run refused at initialization, an unstable one and one of another shape in
    between; a refused run's instances are freed, never reused."""
    base = dict(duration=0.05, noise_pos=2.5e-9, flavour=flavour)
    specs = [RunSpec(dict(base, mode="multiscale", plant={"a21": 5000.0}, seed=1)),
             RunSpec(dict(base, mode="conventional", plant={"b2": 2.9}, seed=2)),
             RunSpec(dict(base, mode="multiscale", controller={"r_u": -1.0})),      # refused
             RunSpec(dict(base, mode="reset", plant={"a21": 8 * 5477.53})),           # unstable
             RunSpec(dict(base, mode="switching", duration=0.03, loads=[[0.01, 0.1]])),
             RunSpec(dict(base, mode="multiscale", plant={"a21": 5000.0}, seed=1))]   # the first
    session = Session()
    try:
        kept = [run_one(spec, fmu_dir, session) for spec in specs]
    finally:
        session.close()
    fresh = [run_one(spec, fmu_dir) for spec in specs]
    exact = lambda row: {k: repr(v) for k, v in row.items() if k != "wall_s"}  # noqa: E731
    assert [exact(r) for r in kept] == [exact(r) for r in fresh]
    # conventional has not settled by 0.05 s, nor switching by its load at 0.01 s
    assert [r["status"].split(":")[0] for r in kept] == ["ok", "not settled", "failed",
                                                         "unstable, not settled", "not settled", "ok"]
    assert "r_u" in kept[2]["status"]
    assert exact(kept[5]) == exact(kept[0])
    # two instances opened for the first run and two after the refused one; the rest reused
    assert (session.opened, session.reused) == (4, 8)


def test_the_workers_keep_glibcs_dynamic_mmap_threshold():
    """Dask sets MALLOC_TRIM_THRESHOLD_ in its workers, which fixes glibc's mmap threshold at
    128 kB: every run's record then costs a fresh mmap and some 60 page faults. The sweep's
    cluster starts its workers without it."""
    import os

    from dask.distributed import Client

    env = lambda: (os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("OMP_NUM_THREADS"))  # noqa: E731
    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        pytest.skip("this environment sets MALLOC_TRIM_THRESHOLD_ itself (kept)")
    with local_cluster(1) as cluster, Client(cluster) as client:
        assert list(client.run(env).values()) == [(None, "1")]
