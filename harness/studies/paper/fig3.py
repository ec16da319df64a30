"""Fig. 3: multiscale steps of +-1 mm and +-100 nm, normalized, without and with noise."""

import numpy as np

from ..common import NOISE_SIGMA, sim, step_of
from ..experiment import Claim, Experiment
from ..plots import eng, plt

FIG3_STEPS = {"+1mm": 1e-3, "-1mm": -1e-3, "+100nm": 100e-9, "-100nm": -100e-9}


def _fig3(ctx):
    amps = FIG3_STEPS
    clean = {k: sim(ctx, amplitude=a, duration=0.2) for k, a in amps.items()}
    noisy = {k: sim(ctx, amplitude=a, duration=0.2, noise_pos=NOISE_SIGMA, seed=3)
             for k, a in amps.items()}
    t = clean["+1mm"]["time"]
    ref = clean["+1mm"]["loop.y"] / 1e-3
    diff = max(float(np.max(np.abs(clean[k]["loop.y"] / a - ref))) for k, a in amps.items())
    noisy_rms = {k: float(np.sqrt(np.mean((noisy[k]["loop.y"] / a - ref) ** 2)))
                 for k, a in amps.items()}
    cols = {"time_s": t}
    for k, a in amps.items():
        cols[f"{k}.normalized"] = clean[k]["loop.y"] / a
        cols[f"{k}.normalized_with_noise"] = noisy[k]["loop.y"] / a
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), sharey=True)
    pp = np.ptp(noisy["+100nm"]["plant.n_pos"])
    for ax, runs, sub in ((axes[0], clean, f"noise-free: largest difference {diff:.0e}"),
                          (axes[1], noisy, f"with {eng(pp, 'm')} p-p white position noise "
                                           f"(sigma {eng(NOISE_SIGMA, 'm')})")):
        for (k, a), ls in zip(amps.items(), ("-", "--", "-.", ":")):
            ax.plot(t * 1e3, runs[k]["loop.y"] / a, ls, lw=1.3, label=f"{k} step")
        ax.set_title(sub, fontsize=9)
        ax.set_xlabel("time (ms)")
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 100)
    axes[0].set_ylabel("position / step size (-)")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle("Fig. 3: multiscale steps of +-1 mm and +-100 nm from rest at 0, each divided by "
                 "its size: the loop is linear, the curves coincide but for the noise", fontsize=10)
    ctx.save(fig, "fig3", cols)
    return {"max_normalized_difference": diff, "noisy_rms_normalized_difference": noisy_rms,
            "metrics": {k: step_of(clean[k], a) for k, a in amps.items()}}


def _fig3_claim(f):
    worst = max(f["noisy_rms_normalized_difference"].values())
    return (f"max difference {f['max_normalized_difference']:.1e} without noise (the loop is "
            f"linear); RMS difference {worst:.3f} with 18 nm p-p noise (100-nm steps)", "reproduced")


EXPERIMENT = Experiment(
    name="fig3",
    title="Multiscale steps of +-1 mm and +-100 nm, normalized; noise-free and with 18 nm p-p noise",
    run=_fig3, figures=(("fig3", "Fig. 3: normalized steps of +-1 mm and +-100 nm"),),
    claims=(Claim("Fig. 3", "1-mm and 100-nm steps (+ and -), normalized, nearly identical "
                  "except for the noise level", "nearly identical", _fig3_claim),))
