"""The bench command runs every host it can and prints its figures (no timing is asserted:
these machines are shared; the figures are read by people, as ratios)."""

import re

import pytest

from multiscale_fmu.harness.cli import main

pytestmark = pytest.mark.fmu


def test_bench_prints_every_host_and_agrees_with_the_baseline(fmu_dir, capsys):
    assert main(["--fmus", str(fmu_dir), "bench", "--duration", "0.05", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    diff = float(re.search(r"FMUs vs baseline: \|difference\| (\S+)", out).group(1))
    assert diff < 1e-15                      # the FMUs ran the baseline's equations
    rows = {m.group(1).strip(): float(m.group(2)) for m in
            re.finditer(r"^  ((?:plain|python|native)[^\n]*?)\s+(\d+\.\d+)\s+\d", out, re.M)}
    for label in ("plain Python loop (baseline)", "python FMUs, fmpy harness", "native FMUs, fmpy harness",
                  "python FMUs, C host, h fixed, 0.05 s", "python FMUs, C host, h = t(k+1) - t(k), 0.5 s",
                  "native FMUs, C host, h fixed, 0.05 s"):
        assert rows[label] > 0, label
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        pass
    else:
        assert rows["python FMUs, libcosim (Jacobi)"] > 0
    from multiscale_fmu.harness.hosts import ecos

    if ecos.missing() is None:
        for label in ("python FMUs, Ecos API (parallel)", "native FMUs, Ecos API (parallel)",
                      "python FMUs, Ecos CLI (parallel), 0.5 s",
                      "native FMUs, Ecos CLI (--noParallel), 0.5 s"):
            assert rows[label] > 0, label
