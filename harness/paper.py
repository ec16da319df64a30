"""Reproduce the paper's Sections III and IV with the FMUs: ``python -m harness paper``.

Every experiment runs as a co-simulation of the two FMUs (Gauss-Seidel,
h = Ts = 200 us); the loop analysis (Fig. 5, Fig. 6) uses python-control on the
model and gains read back from the controller FMU. Each experiment writes
``<name>.csv`` and ``<name>.png`` into the output folder; ``summary.json`` holds
the numbers and ``report.md`` sets each claim of the paper beside ours.
"""

from pathlib import Path

import numpy as np

from .analysis import (closed_loop_stable, loops, margins, nyquist_curve, read_design,
                       sensitivities)
from .files import write_columns, write_json
from .metrics import load_metrics, step_metrics
from .plots import plt
from .scenario import Scenario, fmu_paths, simulate

__all__ = ["run_paper", "EXPERIMENTS"]

NOISE_SIGMA = 2.5e-9          # white position noise: about 18 nm peak-to-peak
LOAD = 0.2                    # N, load step of the load experiments
MODEL = {"a21": 5477.53, "b2": 3.19}


# -- helpers -----------------------------------------------------------------

def _sim(ctx, mode="multiscale", q_int=1e12, amplitude=1e-3, duration=1.0, **kw):
    return simulate(Scenario(mode=mode, q_int=q_int, amplitude=amplitude, duration=duration,
                             flavour=ctx["flavour"], **kw), ctx["fmus"])


def _finish(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _step(res, amplitude, y0=0.0, t_end=None):
    t, x, u = res["time"], res["plant.x_pos"], res["plant.u"]
    keep = t < t_end - 1e-12 if t_end is not None else slice(None)
    return step_metrics(t[keep], x[keep], u[keep], y0=y0, target=amplitude)


LQ_LABELS = {"lq_1e8": ("conventional", 1e8), "lq_1e12": ("conventional", 1e12),
             "lq_1e14": ("conventional", 1e14), "multiscale": ("multiscale", 1e12)}
STYLE = {"lq_1e8": "--", "lq_1e12": ":", "lq_1e14": "-.", "multiscale": "-",
         "switching": (0, (5, 1, 1, 1)), "reset": (0, (1, 1))}
NAME = {"lq_1e8": "conventional LQ, q_int = 1e8", "lq_1e12": "conventional LQ, q_int = 1e12",
        "lq_1e14": "conventional LQ, q_int = 1e14", "multiscale": "multiscale, q_int = 1e12",
        "switching": "gain switching 1e8 -> 1e12 (mode 2)",
        "reset": "integral reset, q_int = 1e12 (mode 3)"}
MODE_OF = {"switching": ("switching", 1e12), "reset": ("reset", 1e12)}
RUNS = {**LQ_LABELS, **MODE_OF}          # label -> (mode, q_int)


# -- experiments ---------------------------------------------------------------

def fig2(ctx, labels=("lq_1e8", "lq_1e14", "lq_1e12", "multiscale"), name="fig2", title=None):
    """1-mm steps: conventional LQ with three integral weights against multiscale."""
    runs = {}
    for label in labels:
        mode, q = RUNS[label]
        runs[label] = _sim(ctx, mode, q, duration=1.0)
    t = runs[labels[0]]["time"]
    cols = {"time_s": t}
    for label, res in runs.items():
        cols[f"{label}.x_pos_m"] = res["plant.x_pos"]
        cols[f"{label}.u_N"] = res["plant.u"]
    write_columns(ctx["out"] / f"{name}.csv", cols)
    fig, (ax, axu) = plt.subplots(2, 1, figsize=(8, 7), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.4]})
    for label, res in runs.items():
        ax.plot(t * 1e3, res["plant.x_pos"] * 1e3, linestyle=STYLE[label], lw=1.5, label=NAME[label])
        axu.plot(t * 1e3, res["plant.u"], linestyle=STYLE[label], lw=1.2, label=NAME[label])
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_ylabel("position x (mm)")
    ax.set_title(title or "Fig. 2: 1-mm step responses, multiscale vs conventional optimal PI")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_xlim(0, 300)
    axu.set_ylabel("force u (N)")
    axu.set_xlabel("time (ms)")
    axu.set_ylim(-12, 20)
    for a in (ax, axu):
        a.grid(True, alpha=0.3)
    _finish(fig, ctx["out"] / f"{name}.png")
    return {label: _step(res, 1e-3) for label, res in runs.items()}


def fig3(ctx):
    """Multiscale steps of +-1 mm and +-100 nm, normalized; noise-free and with 18 nm p-p noise."""
    amps = {"+1mm": 1e-3, "-1mm": -1e-3, "+100nm": 100e-9, "-100nm": -100e-9}
    clean = {k: _sim(ctx, amplitude=a, duration=0.2) for k, a in amps.items()}
    noisy = {k: _sim(ctx, amplitude=a, duration=0.2, noise_pos=NOISE_SIGMA, seed=3)
             for k, a in amps.items()}
    t = clean["+1mm"]["time"]
    ref = clean["+1mm"]["plant.x_pos"] / 1e-3
    diff = max(float(np.max(np.abs(clean[k]["plant.x_pos"] / a - ref))) for k, a in amps.items())
    noisy_rms = {k: float(np.sqrt(np.mean((noisy[k]["plant.x_pos"] / a - ref) ** 2)))
                 for k, a in amps.items()}
    cols = {"time_s": t}
    for k, a in amps.items():
        cols[f"{k}.normalized"] = clean[k]["plant.x_pos"] / a
        cols[f"{k}.normalized_with_noise"] = noisy[k]["plant.x_pos"] / a
    write_columns(ctx["out"] / "fig3.csv", cols)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, runs, sub in ((axes[0], clean, "noise-free"),
                          (axes[1], noisy, "with 18 nm p-p position noise")):
        for (k, a), ls in zip(amps.items(), ("-", "--", "-.", ":")):
            ax.plot(t * 1e3, runs[k]["plant.x_pos"] / a, ls, lw=1.3, label=f"{k} step")
        ax.set_title(f"Fig. 3: normalized multiscale step responses ({sub})", fontsize=10)
        ax.set_xlabel("time (ms)")
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 100)
    axes[0].set_ylabel("x / step size (-)")
    axes[0].legend(fontsize=8, loc="lower right")
    _finish(fig, ctx["out"] / "fig3.png")
    return {"max_normalized_difference": diff, "noisy_rms_normalized_difference": noisy_rms,
            "metrics": {k: _step(clean[k], a) for k, a in amps.items()}}


#: Fig. 4's start: the stage levitated at rest at 0.5 mm (an equilibrium: the
#: second state is 5.69 x the position there), the controller taking over with a
#: 1-mm setpoint and a model initialized 20 % off that state.
FIG4_X0 = (0.5e-3, 5.69 * 0.5e-3)


def fig4(ctx):
    """Initial model/plant mismatch of +-20 %: model and plant states, convergence time."""
    runs = {}
    for label, factor in (("nominal", 1.0), ("+20%", 1.2), ("-20%", 0.8)):
        runs[label] = _sim(ctx, duration=0.2,
                           plant={"x0_pos": FIG4_X0[0], "x0_vel": FIG4_X0[1]},
                           controller={"xm0_pos": factor * FIG4_X0[0], "xm0_vel": factor * FIG4_X0[1]})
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
        metrics[label] = _step(res, 1e-3, y0=FIG4_X0[0])
    write_columns(ctx["out"] / "fig4.csv", cols)
    fig, axes = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True)
    colors = {"nominal": "0.3", "+20%": "tab:blue", "-20%": "tab:orange"}
    for label, res in runs.items():
        ls_plant = {"nominal": ":", "+20%": "--", "-20%": "-."}[label]
        for ax, state, scale in ((axes[0], "pos", 1e3), (axes[1], "vel", 1e3)):
            if label != "nominal":
                ax.plot(t * 1e3, res[f"controller.xm_{state}"] * scale, "-", color=colors[label],
                        lw=1.2, label=f"model, {label} initial mismatch")
            ax.plot(t * 1e3, res[f"plant.x_{state}"] * scale, ls_plant, color=colors[label], lw=1.5,
                    label=f"plant, {label}" if label != "nominal" else "plant, no mismatch")
    axes[0].set_ylabel("position (mm)")
    axes[1].set_ylabel("second state (mm/s)")
    axes[1].set_xlabel("time (ms)")
    axes[0].set_title("Fig. 4: model states (solid) and plant states with +-20 % initial mismatch\n"
                      "(a) position, (b) second state; plant starts at rest at 0.5 mm, setpoint 1 mm",
                      fontsize=10)
    axes[0].legend(fontsize=8, loc="lower right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 100)
    _finish(fig, ctx["out"] / "fig4.png")
    return {"convergence_time_s": max(conv.values()), "convergence_time_by_case_s": conv,
            "metrics": metrics, "plant_x0": list(FIG4_X0)}


def fig5(ctx):
    """Nyquist at the plant input: continuous, sampled (ZOH), sampled with one sample of delay."""
    L = loops(ctx["design"])
    out, cols = {}, {}
    fig, ax = plt.subplots(figsize=(7.5, 7))
    for (label, sysl), ls in zip(L.items(), ("-", "--", "-.")):
        out[label] = margins(sysl)
        f, resp = nyquist_curve(sysl)
        cols[f"{label}.f_hz"], cols[f"{label}.re"], cols[f"{label}.im"] = f, resp.real, resp.imag
        line, = ax.plot(resp.real, resp.imag, ls, lw=1.4,
                        label=f"{label}: GM -{out[label]['gain_margin_lower_db']:.1f} dB"
                        + (f" / +{out[label]['gain_margin_upper_db']:.1f} dB"
                           if np.isfinite(out[label]['gain_margin_upper_db']) else "")
                        + f", PM {out[label]['phase_margin_deg']:.1f} deg")
        ax.plot(resp.real, -resp.imag, ls, lw=0.8, color=line.get_color(), alpha=0.5)
    theta = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(theta), np.sin(theta), color="0.7", lw=0.8)
    ax.plot([-1], [0], "r+", ms=14, mew=2)
    g = 10 ** (out["continuous"]["gain_margin_lower_db"] / 20)
    ax.plot([-g], [0], "kx", ms=8)
    ax.annotate(f"-{g:.2f}: gain may drop {out['continuous']['gain_margin_lower_db']:.1f} dB",
                (-g, 0), textcoords="offset points", xytext=(5, 8), fontsize=8)
    ax.set_xlim(-4.5, 1.5)
    ax.set_ylim(-3, 3)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title("Fig. 5: Nyquist plot at the plant input (point A), multiscale loop\n"
                 "one counter-clockwise encirclement of -1 (open loop has one unstable pole)",
                 fontsize=10)
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(True, alpha=0.3)
    _finish(fig, ctx["out"] / "fig5.png")
    n = max(len(v) for v in cols.values())
    write_columns(ctx["out"] / "fig5.csv", {k: np.pad(v, (0, n - len(v)), constant_values=np.nan)
                                   for k, v in cols.items()})
    return out


def fig6(ctx):
    """Eq. 20 and 21: input and output sensitivity magnitudes over frequency."""
    f = np.logspace(-1, np.log10(2500), 3000)
    s = sensitivities(ctx["design"], f)
    db = {k: 20 * np.log10(np.abs(v)) for k, v in s.items()}
    write_columns(ctx["out"] / "fig6.csv", {"f_hz": f, **{f"{k}_db": v for k, v in db.items()}})
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    a.semilogx(f, db["Td_pos"], "-", label="d -> position (dB re 1 m/N)")
    a.semilogx(f, db["Td_vel"], "--", label="d -> second state (dB re 1 (m/s)/N)")
    b.semilogx(f, db["Tn_pos"], "-", label="n_pos -> position")
    b.semilogx(f, db["Tn_vel"], "--", label="n_vel -> second state")
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_ylabel("magnitude (dB)")
    a.set_title("Fig. 6: input sensitivity T_d (eq. 20, top) and output sensitivity T_n (eq. 21, bottom)",
                fontsize=10)
    b.axvline(1000, color="0.6", lw=0.8)
    b.set_xlabel("frequency (Hz)")
    _finish(fig, ctx["out"] / "fig6.png")
    hi = f > 1000
    i = int(np.argmax(db["Td_pos"]))
    j = int(np.argmax(db["Td_vel"]))
    return {"Td_pos_peak_db": float(db["Td_pos"][i]), "Td_pos_peak_hz": float(f[i]),
            "Td_vel_peak_db": float(db["Td_vel"][j]), "Td_vel_peak_hz": float(f[j]),
            "Tn_pos_max_db_above_1khz": float(db["Tn_pos"][hi].max()),
            "Tn_vel_max_db_above_1khz": float(db["Tn_vel"][hi].max()),
            "Tn_pos_peak_db": float(db["Tn_pos"].max()),
            "Tn_pos_below_minus60db_from_hz": float(f[hi][np.argmax(db["Tn_pos"][hi] < -60)])}


HOLD = {"plant": {"x0_pos": 1e-3, "x0_vel": 5.69e-3},
        "controller": {"xm0_pos": 1e-3, "xm0_vel": 5.69e-3}}


def load(ctx, labels=("multiscale", "lq_1e8", "lq_1e12"), name="load", title=None):
    """A 0.2-N load step at 50 ms while holding 1 mm (from rest there)."""
    runs = {}
    for label in labels:
        mode, q = RUNS[label]
        runs[label] = _sim(ctx, mode, q, duration=1.0, loads=[(0.05, LOAD)],
                           plant=HOLD["plant"], controller=HOLD["controller"])
    t = runs[labels[0]]["time"]
    out, cols = {}, {"time_s": t}
    fig, ax = plt.subplots(figsize=(8, 5))
    for label, res in runs.items():
        dev = res["plant.x_pos"] - 1e-3
        cols[f"{label}.deviation_m"] = dev
        out[label] = load_metrics(t, res["plant.x_pos"], 1e-3, 0.05)
        ax.plot(t * 1e3, dev * 1e6, linestyle=STYLE[label], lw=1.5, label=NAME[label])
    write_columns(ctx["out"] / f"{name}.csv", cols)
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("x - r (µm)")
    ax.set_title(title or f"Load step {LOAD:g} N at 50 ms while holding 1 mm: the tracking/load "
                 "trade-off\n(multiscale and conventional 1e12 share their gains: the curves coincide)",
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _finish(fig, ctx["out"] / f"{name}.png")
    return out


def noise(ctx):
    """Standstill at 1 mm with 18 nm p-p position measurement noise: positioning jitter."""
    res = _sim(ctx, duration=1.0, noise_pos=NOISE_SIGMA, seed=11, **HOLD)
    t, x, n = res["time"], res["plant.x_pos"] - 1e-3, res["plant.n_pos"]
    write_columns(ctx["out"] / "noise.csv", {"time_s": t, "noise_m": n, "deviation_m": x})
    jitter_rms, noise_rms = float(np.std(x)), float(np.std(n))
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(t * 1e3, n * 1e9, color="0.7", lw=0.6, label="measurement noise n_pos")
    ax.plot(t * 1e3, x * 1e9, "tab:blue", lw=1.2, label="true position deviation x - r")
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("nm")
    ax.set_title(f"Positioning jitter at standstill (Sec. I): noise {np.ptp(n) * 1e9:.1f} nm p-p, "
                 f"jitter {np.ptp(x) * 1e9:.1f} nm p-p", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    _finish(fig, ctx["out"] / "noise.png")
    return {"noise_pp_m": float(np.ptp(n)), "noise_rms_m": noise_rms,
            "jitter_pp_m": float(np.ptp(x)), "jitter_rms_m": jitter_rms,
            "attenuation_db": float(20 * np.log10(jitter_rms / noise_rms))}


def alternatives(ctx):
    """Modes 2 (gain switching) and 3 (integral reset) against modes 0 and 1."""
    labels = ("lq_1e12", "multiscale", "switching", "reset")
    steps = fig2(ctx, labels, name="alternatives_step",
                 title="Sec. III remedies on the 1-mm step: modes 0, 1, 2 and 3")
    loads = load(ctx, labels, name="alternatives_load",
                 title=f"Sec. III remedies: load step {LOAD:g} N at 50 ms while holding 1 mm")
    return {"step": steps, "load": loads, "load_after_step": load_after_step(ctx, labels)}


def load_after_step(ctx, labels, t_load=0.02):
    """The load step 20 ms after the 1-mm setpoint step, while mode 2 is on its tracking gains."""
    runs = {label: _sim(ctx, *RUNS[label], duration=0.3,
                        loads=[(t_load, LOAD)]) for label in labels}
    t = runs[labels[0]]["time"]
    # the load's effect: the difference from the same run without the load
    free = {label: _sim(ctx, *RUNS[label], duration=0.3) for label in labels}
    out, cols = {}, {"time_s": t}
    fig, ax = plt.subplots(figsize=(8, 5))
    for label in labels:
        effect = runs[label]["plant.x_pos"] - free[label]["plant.x_pos"]
        cols[f"{label}.load_effect_m"] = effect
        out[label] = load_metrics(t, 1e-3 + effect, 1e-3, t_load)
        ax.plot(t * 1e3, effect * 1e6, linestyle=STYLE[label], lw=1.5, label=NAME[label])
    write_columns(ctx["out"] / "alternatives_load_after_step.csv", cols)
    ax.axvline(t_load * 1e3, color="tab:red", lw=0.8, alpha=0.5)
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("effect of the load on the position (µm)")
    ax.set_title(f"Sec. III remedies: load step {LOAD:g} N 20 ms after the 1-mm setpoint step\n"
                 "(position with the load minus position without it)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _finish(fig, ctx["out"] / "alternatives_load_after_step.png")
    return out


def robustness(ctx):
    """Plant a21 and b2 off by +-10 % from the controller's model: stability and step metrics."""
    cases = {f"a21x{fa:g}_b2x{fb:g}": (fa, fb)
             for fa in (0.9, 1.0, 1.1) for fb in (0.9, 1.0, 1.1) if (fa, fb) != (1.0, 1.0)}
    out, cols = {}, {}
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True, sharey=True)
    modes = {"lq_1e12": ("conventional", 0), "multiscale": ("multiscale", 1),
             "switching": ("switching", 2), "reset": ("reset", 3)}
    d = ctx["design"]
    for ax, (label, (mode, _)) in zip(axes.ravel(), modes.items()):
        out[label] = {}
        for case, (fa, fb) in cases.items():
            plant = {"a21": MODEL["a21"] * fa, "b2": MODEL["b2"] * fb}
            res = _sim(ctx, mode, 1e12, duration=0.5, plant=plant)
            x = res["plant.x_pos"]
            settled = bool(np.all(np.isfinite(x)) and abs(x[-1] - 1e-3) < 1e-6)
            entry = {"settled": settled, **_step(res, 1e-3)}
            if mode in ("conventional", "multiscale"):
                A_p = d.A.copy()
                A_p[1, 0] *= fa
                B_p = d.B * np.array([[1.0], [fb]])
                entry["sampled_loop_stable"] = closed_loop_stable(loops(d, A_p, B_p)["sampled"])
            out[label][case] = entry
            cols[f"{label}.{case}.x_pos_m"] = x
            ax.plot(res["time"] * 1e3, x * 1e3, lw=1.0, label=case)
        ax.set_title(NAME[label], fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 200)
    for ax in axes[1]:
        ax.set_xlabel("time (ms)")
    for ax in axes[:, 0]:
        ax.set_ylabel("position (mm)")
    axes[0, 0].legend(fontsize=6, loc="lower right")
    fig.suptitle("Robustness: plant a21 and b2 off by +-10 % from the controller's model (1-mm step)")
    _finish(fig, ctx["out"] / "robustness.png")
    write_columns(ctx["out"] / "robustness.csv", {"time_s": res["time"], **cols})
    return out


EXPERIMENTS = {"fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6,
               "load": load, "noise": noise, "alternatives": alternatives, "robustness": robustness}


def context(fmu_dir, out, flavour="python"):
    """What the experiments share: the FMU folder and flavour, the output folder, the design."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = fmu_paths(fmu_dir, flavour)
    return {"fmus": fmu_dir, "flavour": flavour, "out": out,
            "design": read_design(paths["controller"])}


def run_paper(fmu_dir, out, only=None, progress=print, flavour="python"):
    """Run the experiments (all, or the names in ``only``); write summary.json and report.md."""
    from .report import write_report

    ctx = context(fmu_dir, out, flavour)
    summary = {}
    for name, fn in EXPERIMENTS.items():
        if only and name not in only:
            continue
        progress(f"  {name}: {fn.__doc__.splitlines()[0]}")
        summary[name] = fn(ctx)
    if "fig5" in summary:
        summary["margins"] = dict(summary["fig5"]["continuous"])
        summary["margins"]["encirclements"] = summary["margins"]["encirclements_ccw"]
    if "fig6" in summary:
        summary["sensitivity"] = summary["fig6"]
    write_json(ctx["out"] / "summary.json", summary)
    write_report(ctx["out"], summary)
    return summary
