"""Sec. I: the positioning jitter at standstill with 18 nm p-p measurement noise."""

import numpy as np

from ..common import HOLD, NOISE_SIGMA, sim, STEP, time_axis
from ..experiment import Claim, Experiment
from ..plots import plt, wrap_title

def _noise(ctx):
    res = sim(ctx, duration=1.0, noise_pos=NOISE_SIGMA, seed=11, **HOLD)
    t, x, n = res["time"], res["loop.y"] - STEP, res["plant.n_pos"]
    jitter_rms, noise_rms = float(np.std(x)), float(np.std(n))
    fig, ax = plt.subplots(figsize=(8.5, 4.8))
    ft, tlabel = time_axis(t)
    ax.plot(t * ft, n * 1e9, color="0.7", lw=0.6, label="measurement noise n_pos (fed back)")
    ax.plot(t * ft, x * 1e9, "tab:blue", lw=1.2, label="true position deviation x - r")
    ax.set_xlabel(tlabel)
    ax.set_ylabel("nm")
    ax.set_title(wrap_title(
        f"Positioning jitter at standstill (Sec. I): multiscale holding 1 mm with white position "
        f"noise (sigma {NOISE_SIGMA * 1e9:g} nm): noise {np.ptp(n) * 1e9:.1f} nm p-p, true "
        f"position jitter {np.ptp(x) * 1e9:.1f} nm p-p, {jitter_rms * 1e9:.2f} nm RMS", 95),
        fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ctx.save(fig, "noise", {"time_s": t, "noise_m": n, "deviation_m": x})
    return {"noise_pp_m": float(np.ptp(n)), "noise_rms_m": noise_rms,
            "jitter_pp_m": float(np.ptp(x)), "jitter_rms_m": jitter_rms,
            "attenuation_db": float(20 * np.log10(jitter_rms / noise_rms))}


def _noise_claim(f):
    return (f"measurement noise {f['noise_pp_m'] * 1e9:.1f} nm p-p fed back gives "
            f"{f['jitter_pp_m'] * 1e9:.1f} nm p-p, {f['jitter_rms_m'] * 1e9:.2f} nm RMS of true "
            f"position ({f['attenuation_db']:.1f} dB)",
            "consistent with Fig. 6: white sensor noise spreads over 2.5 kHz and the "
            "loop passes only its part below about 50 Hz; the paper's 18 nm is measured "
            "at the sensor, so it includes the sensor noise itself")


EXPERIMENT = Experiment(
    name="noise", title="Standstill at 1 mm with 18 nm p-p position measurement noise: positioning jitter",
    run=_noise, figures=(("noise", "Jitter at standstill"),),
    claims=(Claim("Sec. I", "positioning noise 18 nm peak-to-peak", "18 nm p-p (measured on the stage)",
                  _noise_claim),))
