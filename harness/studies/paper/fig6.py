"""Fig. 6 and eq. 20-21: input and output sensitivity magnitudes over frequency."""

import numpy as np

from ..analysis import sensitivities
from ..experiment import Claim, Experiment
from ..plots import plt, wrap_title

#: The paper's Fig. 6 claims: d -> position peaks near -80 dB at 20 Hz; above 1 kHz n ->
#: position is below -60 dB and n -> velocity below -25 dB.
FIG6_CLAIMS = {"Td_pos_peak": (20.0, -80.0), "Tn_pos_above": -60.0, "Tn_vel_above": -25.0,
               "above_hz": 1000.0}


def _fig6(ctx):
    f = np.logspace(-1, np.log10(2500), 3000)
    s = sensitivities(ctx.design, f)
    db = {k: 20 * np.log10(np.abs(v)) for k, v in s.items()}
    hi = f > FIG6_CLAIMS["above_hz"]
    i = int(np.argmax(db["Td_pos"]))
    j = int(np.argmax(db["Td_vel"]))
    result = {"Td_pos_peak_db": float(db["Td_pos"][i]), "Td_pos_peak_hz": float(f[i]),
              "Td_vel_peak_db": float(db["Td_vel"][j]), "Td_vel_peak_hz": float(f[j]),
              "Tn_pos_max_db_above_1khz": float(db["Tn_pos"][hi].max()),
              "Tn_vel_max_db_above_1khz": float(db["Tn_vel"][hi].max()),
              "Tn_pos_peak_db": float(db["Tn_pos"].max()),
              "Tn_pos_below_minus60db_from_hz": float(f[hi][np.argmax(db["Tn_pos"][hi] < -60)])}
    claim_pos = np.where(f >= FIG6_CLAIMS["above_hz"], FIG6_CLAIMS["Tn_pos_above"], np.nan)
    claim_vel = np.where(f >= FIG6_CLAIMS["above_hz"], FIG6_CLAIMS["Tn_vel_above"], np.nan)
    fig, (a, b) = plt.subplots(2, 1, figsize=(8.5, 7.5), sharex=True)
    a.semilogx(f, db["Td_pos"], "-", color="C0", label="d -> position (dB re 1 m/N)")
    a.semilogx(f, db["Td_vel"], "--", color="C1", label="d -> second state (dB re 1 (m/s)/N)")
    fp, dbp = FIG6_CLAIMS["Td_pos_peak"]
    a.plot([fp], [dbp], "kx", ms=9, mew=1.5, label=f"paper: peak about {dbp:g} dB near {fp:g} Hz")
    a.plot([result["Td_pos_peak_hz"]], [result["Td_pos_peak_db"]], "o", color="C0", ms=5,
           label=f"ours: {result['Td_pos_peak_db']:.1f} dB at {result['Td_pos_peak_hz']:.1f} Hz")
    b.semilogx(f, db["Tn_pos"], "-", color="C0", label="n_pos -> position")
    b.semilogx(f, db["Tn_vel"], "--", color="C1", label="n_vel -> second state")
    b.semilogx(f, claim_pos, "-", color="tab:red", lw=2.2, alpha=0.8,
               label=f"paper: n -> position < {FIG6_CLAIMS['Tn_pos_above']:g} dB above 1 kHz")
    b.semilogx(f, claim_vel, "--", color="tab:red", lw=2.2, alpha=0.8,
               label=f"paper: n -> velocity (second state) < {FIG6_CLAIMS['Tn_vel_above']:g} dB "
                 "above 1 kHz")
    fc = result["Tn_pos_below_minus60db_from_hz"]
    b.plot([fc], [-60], "o", color="C0", ms=5,
           label=f"ours: n -> position {result['Tn_pos_max_db_above_1khz']:.1f} dB at 1 kHz, "
                 f"below -60 dB from {fc:.0f} Hz")
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7.5, loc="upper left")
        ax.set_ylabel("magnitude (dB)")
    b.set_ylim(-80, 12)
    a.set_title(wrap_title("Fig. 6: input sensitivity T_d (eq. 20, top) and output sensitivity T_n "
                           "(eq. 21, bottom) of the multiscale design (q_int = 1e12), with the "
                           "paper's claims (x, red lines) and ours (dots)", 95), fontsize=10)
    b.axvline(FIG6_CLAIMS["above_hz"], color="0.6", lw=0.8)
    b.set_xlabel("frequency (Hz)")
    ctx.save(fig, "fig6", {"f_hz": f, **{f"{k}_db": v for k, v in db.items()},
                           "claim_Tn_pos_db": claim_pos, "claim_Tn_vel_db": claim_vel})
    return result


def _fig6_input(f):
    return (f"{f['Td_pos_peak_db']:.1f} dB at {f['Td_pos_peak_hz']:.1f} Hz (re 1 m/N)",
            "reproduced" if abs(f["Td_pos_peak_db"] + 80) < 2 and 15 < f["Td_pos_peak_hz"] < 25
            else "not reproduced")


def _fig6_position(f):
    pos = f["Tn_pos_max_db_above_1khz"]
    return (f"{pos:.1f} dB at 1 kHz, below -60 dB from {f['Tn_pos_below_minus60db_from_hz']:.0f} Hz",
            "reproduced" if pos < -60 else
            f"differs by {pos + 60:+.1f} dB at 1 kHz (read off the paper's plot; our eq. 21 "
            "with the paper's gains crosses -60 dB a little above 1 kHz)")


def _fig6_velocity(f):
    vel = f["Tn_vel_max_db_above_1khz"]
    return f"{vel:.1f} dB", "reproduced" if vel < -25 else f"differs by {vel + 25:+.1f} dB"


EXPERIMENT = Experiment(
    name="fig6", title="Eq. 20 and 21: input and output sensitivity magnitudes over frequency",
    run=_fig6, figures=(("fig6", "Fig. 6: input and output sensitivities"),),
    publish=lambda f: {"sensitivity": f},
    claims=(
        Claim("Fig. 6", "input sensitivity d -> position peaks near -80 dB around 20 Hz",
              "about -80 dB, about 20 Hz", _fig6_input),
        Claim("Fig. 6", "output sensitivity of position below -60 dB above 1 kHz", "< -60 dB",
              _fig6_position),
        Claim("Fig. 6", "output sensitivity of velocity below -25 dB above 1 kHz", "< -25 dB",
              _fig6_velocity),
    ))
