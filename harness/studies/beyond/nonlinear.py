"""Beyond the paper: the electromagnetic force law (``force_model = 1``) under the linear design:
Fig. 3's consistency (the normalized step response does not depend on the step size)
against the step size, and where it breaks."""

import math

import numpy as np

from ....interface.parameters import MAGLEV_SPEC
from ..common import sim
from ..experiment import Claim, Experiment
from ..plots import eng, plt, wrap_title

#: Step sizes of the nonlinear experiment (m), each up and down from rest at 0.
NL_STEPS = (100e-9, 1e-6, 10e-6, 100e-6, 250e-6, 500e-6, 550e-6, 600e-6, 650e-6, 700e-6,
            750e-6, 1e-3, 1.25e-3, 1.5e-3, 1.75e-3, 2e-3)
#: Fig. 3's consistency breaks where a normalized response differs from the 100-nm one by
#: more than this fraction of the step (the lines of the figure part).
BREAK_TOLERANCE = 0.01
#: The electromagnet pair takes |u| <= F_bias (its coil currents cannot reverse): 8.585 N for
#: the paper's axis. Both plants compared, linear and nonlinear, have this limit, known to the
#: controller (its governor), so that the force law is their only difference.
NL_U_MAX = float(MAGLEV_SPEC.F_bias[0])
#: The measures of the experiment, per step size: name -> (legend, plotted style).
NL_MEASURES = {
    "consistency": ("nonlinear plant against its own 100-nm response (Fig. 3's question)", "o-"),
    "range": ("linear plant with the same +-F_bias range against its 100-nm response: the range alone", "^:"),
    "force_law": ("nonlinear against linear plant at the same step: the force law alone", "s--"),
}


def _nonlinear(ctx):
    lim = {"controller": {"u_max": NL_U_MAX}, "plant": {"u_max": NL_U_MAX}}
    runs = {}
    for sign in (1, -1):
        for a in NL_STEPS:
            key = f"{'+' if sign > 0 else '-'}{a:g}"
            nl = sim(ctx, "multiscale", amplitude=sign * a, duration=0.2, controller=lim["controller"],
                     plant={"force_model": 1, **lim["plant"]})
            lin = sim(ctx, "multiscale", amplitude=sign * a, duration=0.2, **lim)
            runs[key] = (sign * a, nl["loop.y"] / (sign * a), lin["loop.y"] / (sign * a))
    t = nl["time"]
    out = {"tolerance": BREAK_TOLERANCE, "u_max_N": NL_U_MAX, "steps": {}}
    cols = {"time_s": t}
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12.5, 5.6))
    for key, (amp, z_nl, z_lin) in runs.items():
        small = runs[key[0] + f"{NL_STEPS[0]:g}"]
        out["steps"][key] = {
            "amplitude_m": amp, "overshoot_pct": float(max(0.0, np.max(z_nl) - 1) * 100),
            "consistency": float(np.max(np.abs(z_nl - small[1]))),
            "range": float(np.max(np.abs(z_lin - small[2]))),
            "force_law": float(np.max(np.abs(z_nl - z_lin)))}
        cols[f"{key}.nonlinear_normalized"] = z_nl
        cols[f"{key}.linear_normalized"] = z_lin
        if abs(amp) in (100e-9, 1e-3, 2e-3):
            ax.plot(t * 1e3, z_nl, lw=1.0, ls="-" if amp > 0 else "--",
                    label=f"nonlinear, {'+' if amp > 0 else ''}{eng(amp, 'm')}")
    for i, (measure, (legend, style)) in enumerate(NL_MEASURES.items()):
        # against the 100-nm response, the 100-nm step itself is 0 by definition: left out
        steps = NL_STEPS if measure == "force_law" else NL_STEPS[1:]
        d = [max(out["steps"][f"+{a:g}"][measure], out["steps"][f"-{a:g}"][measure], 1e-17)
             for a in steps]
        ax2.loglog(np.array(steps) * 1e3, d, style, ms=4, color=f"C{i}", label=legend)
        for sign in "+-":
            out[f"break_{measure}_{'up' if sign == '+' else 'down'}_m"] = _break(out["steps"], sign, measure)
    ax2.axhline(BREAK_TOLERANCE, color="tab:red", lw=0.8, ls=":",
                label=f"{BREAK_TOLERANCE:.0%} of the step: the lines part")
    ax.set_xlim(0, 120)
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("position / step")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax2.set_xlabel("step size (mm)")
    ax2.set_ylabel("max |difference of normalized responses| (up or down)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    fig.suptitle(wrap_title(
        "Beyond the paper: Fig. 3's nano/macro consistency with the electromagnetic force law "
        f"(force_model = 1, gap 5 mm, F_bias {NL_U_MAX:.3f} N: the pair's range, told to the "
        "controller) under the linear design (multiscale, noise-free, from rest at 0)", 120),
        fontsize=10)
    ctx.save(fig, "nonlinear", cols, rect=(0, 0, 1, 0.92))
    return out


def _break(steps, sign, measure):
    """The step size where ``measure`` first exceeds the tolerance (log-interpolated between
    the grid's steps), or infinity if no step of the grid breaks it."""
    prev = None
    for a in NL_STEPS:
        d = steps[f"{sign}{a:g}"][measure]
        if d > BREAK_TOLERANCE:
            if prev is None:
                return a
            (a0, d0) = prev
            f = (math.log(BREAK_TOLERANCE) - math.log(d0)) / (math.log(d) - math.log(d0))
            return float(math.exp(math.log(a0) + f * (math.log(a) - math.log(a0))))
        prev = (a, max(d, 1e-300))
    return math.inf


def _mm(x):
    return "none up to 2 mm" if not math.isfinite(x) else f"{x * 1e3:.2f} mm"


def _nonlinear_claim(r):
    s = r["steps"]
    text = (f"against the 100-nm response: {s['+0.0001']['consistency']:.1e} at 100 um, "
            f"{s['+0.001']['consistency']:.2%} at +1 mm, {s['-0.001']['consistency']:.2%} at -1 mm, "
            f"{s['+0.002']['consistency']:.2%} at +2 mm (overshoot {s['+0.002']['overshoot_pct']:.2f} % "
            f"against {s['+1e-07']['overshoot_pct']:.2f} %); beyond {r['tolerance']:.0%} from "
            f"{_mm(r['break_consistency_up_m'])} up, {_mm(r['break_consistency_down_m'])} down. Of it, the "
            f"+-{r['u_max_N']:.3f}-N range alone (linear plant): {s['+0.002']['range']:.2%} at 2 mm, "
            f"beyond 1 % from {_mm(r['break_range_up_m'])}; the force law alone: "
            f"{s['+0.001']['force_law']:.2%} at 1 mm, {s['+0.002']['force_law']:.2%} at 2 mm, beyond 1 % "
            f"from {_mm(r['break_force_law_up_m'])} (it grows as the step squared: the push-pull "
            "force is odd in the gap)")
    holds = s["+0.001"]["consistency"] < r["tolerance"] and s["-0.001"]["consistency"] < r["tolerance"]
    return text, ("Fig. 3's consistency holds to +-1 mm, a fifth of the gap" if holds
                  else f"Fig. 3's consistency holds up to {_mm(r['break_consistency_up_m'])}; it breaks "
                       "first by the pair's force range, then by the force law")


EXPERIMENT = Experiment(
    name="nonlinear", beyond=True,
    title="The electromagnetic force law under the linear design: Fig. 3's consistency against step size",
    run=_nonlinear, figures=(("nonlinear", "Beyond the paper: nonlinear plant, nano/macro consistency"),),
    claims=(Claim("beyond", "the nonlinear maglev force with the linear design: does Fig. 3's "
                  "nano/macro consistency hold, and from which step size on does it break?",
                  "not in the paper (the linearization is called not very accurate)", _nonlinear_claim),))
