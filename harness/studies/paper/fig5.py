"""Fig. 5 and Sec. IV-C: the Nyquist plot at the plant input, encirclements and margins."""

import numpy as np

from ..analysis import loops, margins, nyquist_contour
from ..experiment import Claim, Experiment
from ..plots import plt, wrap_title

#: Fig. 5 draws |L| beyond this radius on the circle of this radius (the arc at infinity).
NYQUIST_RADIUS = 5.0


def _gm_text(m):
    text = f"GM {m['gain_margin_lower_db']:.1f} dB (gain may be reduced by {m['gain_margin_lower_db']:.1f} dB"
    if np.isfinite(m["gain_margin_upper_db"]):
        text += f" or raised by {m['gain_margin_upper_db']:.1f} dB"
    return text + f"), PM {m['phase_margin_deg']:.1f} deg"


def _arrows(ax, z, keep, color, fractions):
    """Arrows on the drawn curve ``z`` where ``keep``, at these fractions of its length, in the
    direction of the contour."""
    idx = np.flatnonzero(keep)
    if idx.size < 8:
        return
    seg = np.abs(np.diff(z[idx]))
    length = np.concatenate([[0.0], np.cumsum(np.where(np.isfinite(seg), seg, 0.0))])
    for fr in fractions:
        k = int(np.searchsorted(length, fr * length[-1]))
        k = min(max(k, 2), idx.size - 3)
        a, b = z[idx[k - 2]], z[idx[k + 2]]
        ax.annotate("", xy=(b.real, b.imag), xytext=(a.real, a.imag),
                    arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.0,
                                "mutation_scale": 18, "shrinkA": 0, "shrinkB": 0})


def _fig5(ctx):
    L = loops(ctx.design)
    out, cols = {}, {}
    R = NYQUIST_RADIUS
    fig, ax = plt.subplots(figsize=(8, 9.6))
    for k, ((label, sysl), (ls, color)) in enumerate(zip(L.items(), (("-", "C0"), ("--", "C1"),
                                                                       ("-.", "C2")))):
        out[label] = margins(sysl)
        c = nyquist_contour(sysl)
        z = c["L"]
        mag = np.abs(z)
        drawn = np.where(mag > R, z / np.maximum(mag, 1e-300) * R, z)
        cols[f"{label}.f_hz"], cols[f"{label}.re"], cols[f"{label}.im"] = c["f_hz"], z.real, z.imag
        pos, neg, near = c["part"] > 0, c["part"] < 0, mag <= R
        for part, lw, alpha, name in ((pos, 1.7, 1.0, f"{label}: {_gm_text(out[label])}"),
                                      (neg, 0.9, 0.75, None)):
            shown = np.where(part & near, drawn, np.nan)
            ax.plot(shown.real, shown.imag, ls, color=color, lw=lw, alpha=alpha, label=name)
        far = np.where(~near, drawn, np.nan)
        ax.plot(far.real, far.imag, ":", color=color, lw=1.4, alpha=0.8)
        # arrows in the contour's direction: each frequency branch and the arc at infinity
        shift = 0.06 * k
        _arrows(ax, drawn, pos & near & (mag > 0.2), color, (0.3 + shift, 0.75 + shift))
        _arrows(ax, drawn, neg & near & (mag > 0.2), color, (0.25 - shift, 0.7 - shift))
        _arrows(ax, drawn, c["part"] == 0, color, (0.5 + shift,))
    ax.plot([], [], ":", color="0.4", lw=1.4,
            label=f"|L| > {R:g}, drawn on the circle |L| = {R:g}: the contour's small half circle "
                  "round the integrator's pole maps to an arc at infinity")
    theta = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(theta), np.sin(theta), color="0.75", lw=0.8)
    ax.plot(R * np.cos(theta), R * np.sin(theta), color="0.88", lw=0.8, ls="--")
    ax.plot([-1], [0], "r+", ms=14, mew=2)
    ax.annotate("-1", (-1, 0), textcoords="offset points", xytext=(4, -12), color="r", fontsize=9)
    gm = out["continuous"]["gain_margin_lower_db"]
    g = 10 ** (gm / 20)
    ax.plot([-g], [0], "kx", ms=8)
    ax.annotate(f"L = -{g:.2f} (continuous): the closed loop stays\nstable while the loop gain is "
                f"reduced\nby less than {gm:.1f} dB (to 1/{g:.2f})", (-g, 0), xytext=(-3.4, -2.7),
                fontsize=8, arrowprops={"arrowstyle": "->", "color": "0.3", "lw": 0.8})
    lim = R * 1.06
    ax.set_xlim(-lim, 2.0)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title(wrap_title(
        "Fig. 5: Nyquist plot of the multiscale loop broken at the plant input (point A), the "
        "closed contour: positive frequencies thick, negative thin, arrows in the contour's "
        "direction. One counter-clockwise encirclement of -1: the open loop has one unstable "
        "pole, the closed loop is stable. GM: by how much the loop gain may be reduced (or "
        "raised) before the closed loop turns unstable", 80),
        fontsize=10)
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", fontsize=7.5, frameon=False)
    ax.grid(True, alpha=0.3)
    n = max(len(v) for v in cols.values())
    ctx.save(fig, "fig5", {k: np.pad(v, (0, n - len(v)), constant_values=np.nan)
                           for k, v in cols.items()}, rect=(0, 0.08, 1, 1))
    return out


def _fig5_encirclements(f):
    c, d, j = f["continuous"], f["sampled"], f["delayed"]
    return (f"continuous {c['encirclements_ccw']}, sampled {d['encirclements_ccw']}, "
            f"with one sample of delay {j['encirclements_ccw']}",
            "reproduced" if c["encirclements_ccw"] == 1 and c["closed_loop_stable"] else "not reproduced")


def _fig5_gain_margin(f):
    c, d, j = f["continuous"], f["sampled"], f["delayed"]
    return (f"{c['gain_margin_lower_db']:.2f} dB (gain reduction; no upper limit) continuous, "
            f"{d['gain_margin_lower_db']:.2f} dB sampled, {j['gain_margin_lower_db']:.2f} dB / "
            f"+{j['gain_margin_upper_db']:.1f} dB with one sample of delay",
            "reproduced (continuous design)" if abs(c["gain_margin_lower_db"] - 11.2) < 0.05
            else f"differs by {c['gain_margin_lower_db'] - 11.2:+.2f} dB")


def _fig5_phase_margin(f):
    c, d, j = f["continuous"], f["sampled"], f["delayed"]
    return (f"{c['phase_margin_deg']:.1f} deg continuous, {d['phase_margin_deg']:.1f} deg "
            f"sampled, {j['phase_margin_deg']:.1f} deg with one sample of delay",
            "reproduced (continuous design)" if c["phase_margin_deg"] >= 62.95
            else f"differs by {c['phase_margin_deg'] - 63:+.1f} deg")


def _fig5_publish(f):
    m = dict(f["continuous"])
    m["encirclements"] = m["encirclements_ccw"]
    return {"margins": m}


EXPERIMENT = Experiment(
    name="fig5",
    title="Nyquist at the plant input: continuous, sampled (ZOH), sampled with one sample of delay",
    run=_fig5, figures=(("fig5", "Fig. 5: Nyquist plot at point A, closed contour"),),
    publish=_fig5_publish,
    claims=(
        Claim("Fig. 5", "one counter-clockwise encirclement of -1 (stable closed loop)", "1",
              _fig5_encirclements),
        Claim("Sec. IV-C", "gain margin at least 11.2 dB", ">= 11.2 dB", _fig5_gain_margin),
        Claim("Sec. IV-C", "phase margin at least 63 deg", ">= 63 deg", _fig5_phase_margin),
    ))
