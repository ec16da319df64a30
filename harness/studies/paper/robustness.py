"""Sec. I, IV: the plant's a21 and b2 off by +-10 % from the controller's model."""

import numpy as np

from ...runtime.scenario import MODES
from ..analysis import closed_loop_stable, loops
from ..common import MODEL, REMEDIES, RUNS, sim, STEP, step_of
from ..experiment import Claim, Experiment
from ..plots import plt

ROBUSTNESS_FACTORS = (0.9, 1.0, 1.1)
#: The linear time-invariant modes, whose sampled loop is analysed too.
LTI_MODES = ("conventional", "multiscale")
assert set(LTI_MODES) <= set(MODES)


def _robustness(ctx):
    cases = {f"a21x{fa:g}_b2x{fb:g}": (fa, fb)
             for fa in ROBUSTNESS_FACTORS for fb in ROBUSTNESS_FACTORS if (fa, fb) != (1.0, 1.0)}
    colors = dict(zip(ROBUSTNESS_FACTORS, ("tab:blue", "0.45", "tab:red")))
    styles = dict(zip(ROBUSTNESS_FACTORS, ("--", "-", ":")))
    out, cols = {}, {}
    fig, axes = plt.subplots(2, 2, figsize=(11.5, 8.2), sharex=True, sharey=True)
    d = ctx.design
    for ax, label in zip(axes.ravel(), REMEDIES):
        run = RUNS[label]
        out[label] = {}
        for case, (fa, fb) in cases.items():
            plant = {"a21": MODEL["a21"] * fa, "b2": MODEL["b2"] * fb}
            res = sim(ctx, label, duration=0.5, plant=plant)
            x = res["loop.y"]
            settled = bool(np.all(np.isfinite(x)) and abs(x[-1] - STEP) < 1e-6)
            entry = {"settled": settled, **step_of(res, STEP)}
            if run.mode in LTI_MODES:
                A_p = d.A.copy()
                A_p[1, 0] *= fa
                B_p = d.B * np.array([[1.0], [fb]])
                entry["sampled_loop_stable"] = closed_loop_stable(loops(d, A_p, B_p)["sampled"])
            out[label][case] = entry
            cols[f"{label}.{case}.x_pos_m"] = x
            ax.plot(res["time"] * 1e3, x * 1e3, lw=1.0, color=colors[fa], ls=styles[fb],
                    label=f"a21 x{fa:g}, b2 x{fb:g}")
        nominal = sim(ctx, label, duration=0.5)
        cols[f"{label}.nominal.x_pos_m"] = nominal["loop.y"]
        ax.plot(nominal["time"] * 1e3, nominal["loop.y"] * 1e3, color="k", lw=2.4, alpha=0.85,
                label="nominal: plant = model", zorder=5)
        worst = max(e["overshoot_pct"] for e in out[label].values())
        ax.set_title(f"{run.legend}: worst overshoot {worst:.1f} %", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 120)
    for ax in axes[1]:
        ax.set_xlabel("time (ms)")
    for ax in axes[:, 0]:
        ax.set_ylabel("position (mm)")
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles[-1:] + handles[:-1], names[-1:] + names[:-1], loc="lower center", ncol=5,
               fontsize=8, frameon=False, title="plant parameters relative to the controller's "
               "model (a21 by colour, b2 by line style)", title_fontsize=8)
    fig.suptitle("Robustness: 1-mm setpoint steps (noise-free) with the plant's a21 and b2 off by "
                 "+-10 % from the controller's model, the four modes at q_int = 1e12", fontsize=11)
    ctx.save(fig, "robustness", {"time_s": res["time"], **cols}, rect=(0, 0.1, 1, 1))
    return out


def _robustness_claim(r):
    ok = all(e["settled"] for mode in r.values() for e in mode.values())
    over = {k: max(e["overshoot_pct"] for e in v.values()) for k, v in r.items()}
    return ("a21, b2 off by +-10 %: " + ("all stable and settled" if ok else "NOT all settled")
            + "; worst overshoot " + ", ".join(f"{k} {v:.1f} %" for k, v in over.items()),
            "reproduced" if ok else "not reproduced")


EXPERIMENT = Experiment(
    name="robustness",
    title="Plant a21 and b2 off by +-10 % from the controller's model: stability and step metrics",
    run=_robustness, figures=(("robustness", "Robustness to a model mismatch of +-10 %"),),
    claims=(Claim("Sec. I, IV", "robust to the inaccuracy of the linearized model", "qualitative",
                  _robustness_claim),))
