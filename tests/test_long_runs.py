"""Long runs: --record-every K and --stream keep memory bounded and give the metrics of the whole
record; the kept rows are the full record's rows."""

import json
import subprocess
import sys

import numpy as np
import pytest

from multiscale_fmu.harness.runtime.scenario import Scenario, segment_metrics, simulate, window_metrics

pytestmark = pytest.mark.fmu
SCENARIO = dict(mode="multiscale", duration=1.2, loads=[(0.3, 0.2), (0.9, -0.1)],
                setpoints=[(0.5, 0.5e-3)], noise_pos=2e-9, band_load=(0.01, 20.0), seed=4)


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_decimated_and_streamed_runs_have_the_whole_records_metrics(fmu_dir, tmp_path, flavour):
    sc = Scenario(flavour=flavour, **SCENARIO)
    full = simulate(sc, fmu_dir)
    every = simulate(sc, fmu_dir, every=7)
    streamed = simulate(sc, fmu_dir, every=3, stream=tmp_path / "rows.csv")
    for other in (every, streamed):
        a, b = window_metrics(sc, full), window_metrics(sc, other)
        assert a.keys() == b.keys()
        for k in a:
            assert a[k] == b[k] or (np.isnan(a[k]) and np.isnan(b[k])), k
        for (la, ma), (lb, mb) in zip(segment_metrics(sc, full), segment_metrics(sc, other)):
            assert la == lb and all(ma[k] == mb[k] or (np.isnan(ma[k]) and np.isnan(mb[k])) for k in ma)
    assert len(every.table) == (len(full.table) - 1) // 7 + 1 + ((len(full.table) - 1) % 7 != 0)
    assert np.array_equal(every.table["plant.x_pos"][:-1], full.table["plant.x_pos"][::7][:len(every.table) - 1])
    rows = np.genfromtxt(tmp_path / "rows.csv", delimiter=",", names=True)
    assert np.array_equal(rows["plantx_pos"][:-1], full.table["plant.x_pos"][::3][:len(rows) - 1])
    assert rows["time"][-1] == full.table["time"][-1]


def test_an_hour_long_stream_stays_small(fmu_dir, tmp_path):
    """Ten simulated minutes at 5 kHz (3e6 steps) streamed: the process stays well under 200 MB."""
    # VmHWM, the peak RSS of this process's own memory map: ru_maxrss would also count the
    # parent's RSS at the spawn (Linux keeps the larger of the two across exec)
    code = ("import sys; from multiscale_fmu.harness.cli import main; s = main(sys.argv[1:]); "
            "print(next(int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM')));"
            " sys.exit(s)")
    proc = subprocess.run([sys.executable, "-c", code, "--fmus", str(fmu_dir), "--flavour", "native",
                           "step", "--mode", "multiscale", "--amplitude", "1e-3", "--duration", "600",
                           "--load", "0.2@300", "--noise-pos", "2.5e-9", "--record-every", "1000",
                           "--stream", "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rss_mib = int(proc.stdout.strip().splitlines()[-1]) / 1024
    assert rss_mib < 200, rss_mib
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["overshoot_pct"] == pytest.approx(1.903, abs=0.01)
    assert metrics["load1_peak_deviation_m"] == pytest.approx(10.8e-6, rel=0.01)
    lines = (tmp_path / "o" / "result.csv").read_text().splitlines()
    assert len(lines) == 3000000 // 1000 + 2        # header, every 1000th row, and the last
