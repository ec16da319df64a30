"""Beyond the paper: a one-sample measurement delay and 1-nm quantization of the position: the
jitter at standstill with the paper's noise, a hold between two quantization levels without
noise, and the load rejection."""

import numpy as np

from ...runtime.metrics import load_metrics
from ..common import HOLD, LOAD, merge, NOISE_SIGMA, rest, sim, STEP
from ..experiment import Claim, Experiment
from ..plots import plt, wrap_title

#: The sensing cases: plant parameters.
SENSING = {"ideal": {}, "delay 1": {"delay": 1}, "res 1 nm": {"res_pos": 1e-9},
           "delay 1 + res 1 nm": {"delay": 1, "res_pos": 1e-9}}
#: The noise-free hold sits this far above a quantization level (m).
HOLD_OFFSET = 0.3e-9


def _sensing(ctx):
    out = {"noise_sigma_m": NOISE_SIGMA, "hold_offset_m": HOLD_OFFSET, "cases": {}}
    cols = {}
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6))
    r_hold = STEP + HOLD_OFFSET
    for i, (case, plant) in enumerate(SENSING.items()):
        noisy = sim(ctx, duration=1.0, noise_pos=NOISE_SIGMA, seed=11, **merge(HOLD, {"plant": plant}))
        x = noisy["loop.y"] - STEP
        quiet = sim(ctx, amplitude=r_hold, duration=1.0, **merge(rest(r_hold), {"plant": plant}))
        e = quiet["loop.y"] - r_hold
        tail = quiet["time"] >= 0.5
        loaded = sim(ctx, duration=0.3, loads=[(0.05, LOAD)], **merge(HOLD, {"plant": plant}))
        lm = load_metrics(loaded["time"], loaded["loop.y"], STEP, 0.05)
        out["cases"][case] = {
            "jitter_rms_m": float(np.std(x)), "jitter_pp_m": float(np.ptp(x)),
            "hold_error_mean_m": float(np.mean(e[tail])), "hold_error_pp_m": float(np.ptp(e[tail])),
            "hold_error_max_m": float(np.max(np.abs(e[tail]))),
            "load_peak_m": lm["peak_deviation_m"], "load_iae_m_s": lm["iae_m_s"]}
        t = noisy["time"]
        cols[f"{case}.noisy_deviation_m"] = x
        cols[f"{case}.hold_error_m"] = e
        c = f"C{i}"
        axes[0].plot(t * 1e3, x * 1e9, color=c, lw=0.7, alpha=0.8,
                     label=f"{case}: {np.std(x) * 1e9:.2f} nm RMS")
        axes[1].plot(t * 1e3, e * 1e9, color=c, lw=1.0, label=f"{case}")
        axes[2].plot(loaded["time"] * 1e3, (loaded["loop.y"] - STEP) * 1e6, color=c, lw=1.0,
                     label=f"{case}: peak {lm['peak_deviation_m'] * 1e6:.2f} um")
        cols[f"{case}.load_deviation_m"] = np.r_[loaded["loop.y"] - STEP,
                                                 np.full(len(t) - len(loaded["time"]), np.nan)]
    axes[0].set_title(f"jitter at standstill, noise sigma {NOISE_SIGMA * 1e9:g} nm", fontsize=9)
    axes[0].set_ylabel("true x - r (nm)")
    axes[1].set_title(f"noise-free hold {HOLD_OFFSET * 1e9:g} nm above a 1-nm level", fontsize=9)
    axes[1].set_ylabel("x - r (nm)")
    axes[1].set_xlim(400, 1000)
    axes[1].set_ylim(-1, 1)
    axes[2].set_title(f"load step {LOAD:g} N at 50 ms", fontsize=9)
    axes[2].set_ylabel("x - r (um)")
    for ax in axes:
        ax.set_xlabel("time (ms)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(wrap_title(
        "Beyond the paper: a one-sample measurement delay and 1-nm position quantization, "
        "multiscale holding 1 mm from rest there", 120), fontsize=10)
    ctx.save(fig, "sensing", {"time_s": t, **cols}, rect=(0, 0, 1, 0.93))
    return out


def _sensing_noise(r):
    c = r["cases"]
    base = c["ideal"]["jitter_rms_m"]
    return ("jitter RMS " + ", ".join(f"{k} {v['jitter_rms_m'] * 1e9:.3f} nm "
                                      f"({(v['jitter_rms_m'] / base - 1) * 100:+.1f} %)"
                                      for k, v in c.items()),
            f"small: at most {max(v['jitter_rms_m'] / base - 1 for v in c.values()) * 100:+.1f} % "
            "(the rounding adds about q^2/12 to a 2.5-nm noise; the delay costs phase near the "
            "loop's 50-Hz bandwidth, 1.8 degrees per sample there)")


def _sensing_hold(r):
    c = r["cases"]
    q = 1e-9
    ok = all(v["hold_error_max_m"] <= q for k, v in c.items() if "res" in k)
    return ("noise-free hold " + ", ".join(
        f"{k}: error {v['hold_error_mean_m'] * 1e9:+.2f} nm mean, {v['hold_error_pp_m'] * 1e9:.2f} nm p-p"
        for k, v in c.items()) + "; load peak " + ", ".join(
        f"{k} {v['load_peak_m'] * 1e6:.3f} um" for k, v in c.items()),
            "with quantization the stage hunts at the rounding threshold (setpoint 0.3 nm above a "
            "level: held at the level + q/2, inside one quantization step); the delay raises the "
            "load peak a little" if ok else "the hold leaves the quantization step")


EXPERIMENT = Experiment(
    name="sensing", beyond=True,
    title="One-sample measurement delay and 1-nm position quantization: jitter, hold, load",
    run=_sensing, figures=(("sensing", "Beyond the paper: measurement delay and quantization"),),
    claims=(
        Claim("beyond", "a one-sample delay and 1-nm quantization: the jitter under the paper's noise",
              "not in the paper (its interferometers resolve below 1 nm)", _sensing_noise),
        Claim("beyond", "the same: the hold without noise, and the load rejection", "not in the paper",
              _sensing_hold),
    ))
