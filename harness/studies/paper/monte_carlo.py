"""Sec. I, IV: Monte-Carlo, plants with a11, a21 and b2 each within +-20 %."""

from pathlib import Path

import numpy as np

from ..common import REMEDIES, RUNS
from ..experiment import Claim, Experiment
from ..plots import plt

#: Plants per mode of the paper's Monte-Carlo row (``paper --monte-carlo N``); the full 10^4 study
#: is ``sweep --preset robustness``, whose runs.csv ``paper --robustness-runs FILE`` reports.
MONTE_CARLO_PLANTS = 100


def _monte_carlo(ctx):
    from ..sweep import completed, percentiles, read_runs, robustness_runs, run_batch

    if ctx.options.get("robustness_runs"):
        source = Path(ctx.options["robustness_runs"])
        rows = read_runs(source)
        if not rows:
            raise ValueError(f"{source}: no runs in it")
        where = f"{source.name} of a sweep"
    else:
        n = int(ctx.options.get("monte_carlo", MONTE_CARLO_PLANTS))
        specs = robustness_runs(n=n, flavour=ctx.flavour)
        for spec in specs:
            spec.scenario["drive"] = ctx.drive
        rows = run_batch(specs, ctx.fmus)            # instances reset and reused, bit-equal
        where = "this run"
    out = {"source": where, "modes": {}}
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.6))
    cols = {}
    for i, label in enumerate(REMEDIES):
        mode = RUNS[label].mode
        mine = [r for r in rows if r["mode"] == mode]
        ov, unstable = percentiles(rows, "overshoot_pct", mode)
        st, _ = percentiles(rows, "settling_time_s", mode)
        failed = sum(str(r["status"]).startswith("failed") for r in mine)
        out["modes"][label] = {"runs": len(mine), "unstable_fraction": unstable, "failed": failed,
                               "overshoot_pct_p50_p90_p99_max": ov, "settling_s_p50_p90_p99_max": st}
        ok = [r for r in mine if completed(r)]
        o = np.array([r["overshoot_pct"] for r in ok], dtype=float)
        t = np.array([r["settling_time_s"] for r in ok], dtype=float) * 1e3
        cols[f"{label}.overshoot_pct"], cols[f"{label}.settling_ms"] = o, t
        style = dict(histtype="step", lw=1.6, color=f"C{i}", label=f"{RUNS[label].legend} ({len(mine)} runs)")
        axes[0].hist(o, bins=40, **style)
        axes[1].hist(t[np.isfinite(t)], bins=40, **style)
    axes[0].set_xlabel("overshoot (%)")
    axes[1].set_xlabel("settling time, 2 % (ms)")
    for ax in axes:
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    n_plants = max(v["runs"] for v in out["modes"].values())
    fig.suptitle(f"Monte-Carlo robustness: {n_plants} plants with a11, a21, b2 each uniform within "
                 "+-20 % of the model, 2.5 nm position noise, 1-mm step, q_int = 1e12", fontsize=10)
    length = max(len(v) for v in cols.values())
    ctx.save(fig, "monte_carlo", {k: np.r_[v, np.full(length - len(v), np.nan)] for k, v in cols.items()},
             rect=(0, 0, 1, 0.94))
    return out


def _monte_carlo_claim(r):
    m = r["modes"]
    stable = all(v["unstable_fraction"] == 0 and v["failed"] == 0 for v in m.values())
    text = "; ".join(f"{k} overshoot p50/p99 {v['overshoot_pct_p50_p90_p99_max'][0]:.1f}/"
                     f"{v['overshoot_pct_p50_p90_p99_max'][2]:.1f} %, unstable "
                     f"{v['unstable_fraction'] * 100:.2f} %" for k, v in m.items())
    runs = max(v["runs"] for v in m.values())
    better = (m["multiscale"]["overshoot_pct_p50_p90_p99_max"][2]
              < m["lq_1e12"]["overshoot_pct_p50_p90_p99_max"][0])
    return (f"{runs} plants per mode, a11, a21, b2 within +-20 % ({r['source']}): {text}",
            "reproduced" if stable and better else "not reproduced")


EXPERIMENT = Experiment(
    name="monte_carlo",
    title="Monte-Carlo: plants with a11, a21 and b2 each within +-20 %, percentiles per mode",
    run=_monte_carlo, figures=(("monte_carlo", "Monte-Carlo robustness, +-20 % on a11, a21, b2"),),
    claims=(Claim("Sec. I, IV", "robust to the inaccuracy of the linearized model (Monte-Carlo; "
                  "multiscale's 99th-percentile overshoot below conventional's median)", "qualitative",
                  _monte_carlo_claim),))
