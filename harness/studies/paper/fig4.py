"""Fig. 4: an initial model/plant mismatch of +-20 %; model and plant states, convergence."""

import math

import numpy as np

from ..common import fmt_ms, REST_RATIO, sim, STEP, step_of
from ..experiment import Claim, Experiment
from ..plots import plt, wrap_title

#: Fig. 4's start: the stage levitated at rest at 0.5 mm (an equilibrium: the
#: second state is REST_RATIO = 5.69 x the position there), the controller taking
#: over with a 1-mm setpoint and a model initialized 20 % off that state.
FIG4_X0 = (0.5e-3, REST_RATIO * 0.5e-3)
FIG4_CASES = {"nominal": 1.0, "+20%": 1.2, "-20%": 0.8}


def _fig4(ctx):
    runs = {label: sim(ctx, duration=0.2, plant={"x0_pos": FIG4_X0[0], "x0_vel": FIG4_X0[1]},
                       controller={"xm0_pos": factor * FIG4_X0[0], "xm0_vel": factor * FIG4_X0[1]})
            for label, factor in FIG4_CASES.items()}
    t = runs["nominal"]["time"]
    cols = {"time_s": t}
    conv, metrics = {}, {}
    for label, res in runs.items():
        for state in ("pos", "vel"):
            cols[f"{label}.model_{state}"] = res[f"controller.xm_{state}"]
            cols[f"{label}.plant_{state}"] = res[f"plant.x_{state}"]
        gap = np.abs(res["controller.xm_pos"] - res["plant.x_pos"])
        if label != "nominal":
            tol = 0.02 * gap[0]
            outside = np.flatnonzero(gap > tol)
            conv[label] = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(t) else 0.0
        metrics[label] = step_of(res, STEP, y0=FIG4_X0[0])
    fig, axes = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    colors = {"nominal": "0.3", "+20%": "tab:blue", "-20%": "tab:orange"}
    for label, res in runs.items():
        ls_plant = {"nominal": ":", "+20%": "--", "-20%": "-."}[label]
        for ax, state in ((axes[0], "pos"), (axes[1], "vel")):
            if label != "nominal":
                ax.plot(t * 1e3, res[f"controller.xm_{state}"] * 1e3, "-", color=colors[label],
                        lw=1.2, label=f"model, {label} initial mismatch")
            ax.plot(t * 1e3, res[f"plant.x_{state}"] * 1e3, ls_plant, color=colors[label], lw=1.5,
                    label=f"plant, {label}" if label != "nominal" else "plant, no mismatch")
    tc = max(conv.values())
    axes[0].axvline(tc * 1e3, color="0.4", lw=0.8, ls="--")
    axes[0].annotate(f"model within 2 % of the initial\nmismatch from the plant after {tc * 1e3:.0f} ms",
                     (tc * 1e3, 0.8), xytext=(-4, 0), textcoords="offset points", fontsize=8,
                     ha="right", va="center", color="0.3")
    axes[0].set_ylabel("position (mm)")
    axes[1].set_ylabel("second state (mm/s)")
    axes[1].set_xlabel("time (ms)")
    axes[0].set_title(wrap_title(
        "Fig. 4: model states (solid) and plant states of the multiscale loop with +-20 % initial "
        f"model mismatch; the plant starts at rest at 0.5 mm (second state {REST_RATIO:g} x "
        "position), setpoint 1 mm, noise-free. (a) position, (b) second state", 90), fontsize=10)
    axes[0].legend(fontsize=8, loc="lower right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 100)
    ctx.save(fig, "fig4", cols)
    return {"convergence_time_s": max(conv.values()), "convergence_time_by_case_s": conv,
            "metrics": metrics, "plant_x0": list(FIG4_X0)}


def _fig4_responses(f):
    m = f["metrics"]
    stable = all(v["settling_time_s"] is not None and math.isfinite(v["settling_time_s"])
                 for v in m.values())
    nominal = m["nominal"]
    worst_settle = max(v["settling_time_s"] for v in m.values()) if stable else math.inf
    worst_rise = max(v["rise_time_s"] for v in m.values())
    same_rise = worst_rise < 1.3 * nominal["rise_time_s"]
    same_settle = worst_settle < 1.3 * nominal["settling_time_s"]
    if not stable:
        verdict = "not reproduced"
    elif same_rise and same_settle:
        verdict = "reproduced"
    else:
        verdict = (f"partly: stable, moderate overshoot, rise within {worst_rise / nominal['rise_time_s']:.2f}x, "
                   f"but settling up to {worst_settle / nominal['settling_time_s']:.1f}x the nominal "
                   "(the model, not the plant, is off, and the integral must absorb it)")
    return ("overshoot " + ", ".join(f"{k} {v['overshoot_pct']:.1f} %" for k, v in m.items())
            + "; rise " + ", ".join(f"{k} {v['rise_time_s'] * 1e3:.1f} ms" for k, v in m.items())
            + "; settling " + ", ".join(f"{k} {fmt_ms(v['settling_time_s'])}" for k, v in m.items()),
            verdict)


def _fig4_convergence(f):
    return (f"{f['convergence_time_s'] * 1e3:.1f} ms to within 2 % of the initial mismatch",
            "reproduced" if f["convergence_time_s"] < 0.2 else "not reproduced")


EXPERIMENT = Experiment(
    name="fig4", title="Initial model/plant mismatch of +-20 %: model and plant states, convergence time",
    run=_fig4, figures=(("fig4", "Fig. 4: initial model/plant mismatch of +-20 %"),),
    claims=(
        Claim("Fig. 4", "+-20 % initial model mismatch: stable, moderately more overshoot, "
              "about the same rise and settling", "qualitative", _fig4_responses),
        Claim("Fig. 4", "model states converge to the plant states", "about the settling time",
              _fig4_convergence),
    ))
