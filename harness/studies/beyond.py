"""Beyond the paper: what a real maglev stage adds to the paper's linear, unlimited loop.

These experiments run with ``python -m harness paper`` after the reproduction and
are reported apart from it (the report's section "Beyond the paper"; their rows
say "not in the paper"). Each one changes only the plant's and the controller's
realism parameters (the defaults leave the reproduction as it is):

* ``saturation``: large setpoint steps (1 mm, 2 mm, and to the stage's travel
  limit, 2.5 mm) with the actuator limited to :data:`U_MAX` in the plant and the
  controller, modes 0-3, anti-windup (conditional integration) on and off:
  overshoot, settling, time in saturation, time at the hard stop, integral peak;
* ``nonlinear``: the electromagnetic force law (``force_model = 1``) under the
  linear design: Fig. 3's consistency (the normalized step response does not
  depend on the step size) against the step size, and where it breaks;
* ``sensing``: a one-sample measurement delay and 1-nm quantization of the
  position: the jitter at standstill with the paper's noise, a hold between two
  quantization levels without noise, and the load rejection.

Importing this module adds them to :data:`harness.paper.EXPERIMENTS`.
"""

import math

import numpy as np

from ...interface.parameters import MAGLEV_SPEC

from .experiment import Claim
from ..runtime.metrics import load_metrics
from .paper import (HOLD, LOAD, NOISE_SIGMA, REMEDIES, RUNS, STEP, experiment, rest, sim)
from .plots import eng, plt, wrap_title
from .report import fmt_ms

__all__ = ["U_MAX", "U_TIGHT", "TRAVEL", "TOLD_TRAVEL", "SAT_STEPS", "NL_STEPS", "NL_U_MAX", "NL_MEASURES", "BREAK_TOLERANCE", "SENSING"]

#: The actuator limit of the saturation experiments (N): holding at the travel limit
#: (2.5 mm) takes 4.29 N, so 6 N leaves 40 % of it for control; the unlimited law asks
#: 14.8 N for a 1-mm step.
U_MAX = 6.0
#: The stage's hard stops (the plant's default travel, m).
TRAVEL = 2.5e-3
SAT_STEPS = {"1mm": 1e-3, "2mm": 2e-3, "travel": TRAVEL}
#: A tighter limit: holding the stage beyond u_max b2 / a21 (2.33 mm at 4 N) is impossible.
U_TIGHT = 4.0
#: The controller's ``travel`` in the run that tells the governor the stops: 2 % inside them.
TOLD_TRAVEL = 0.98 * TRAVEL
SAT_DURATION = 0.5


def _merge(*parts):
    """``{"plant": {...}, "controller": {...}}`` dicts merged, later ones winning."""
    out = {"plant": {}, "controller": {}}
    for p in parts:
        for k in out:
            out[k].update(p.get(k, {}))
    return out


def _limited(aw):
    return {"plant": {"u_max": U_MAX}, "controller": {"u_max": U_MAX, "anti_windup": aw}}


def _saturation_metrics(res, amplitude):
    t, x, u = res["time"], res["loop.y"], res["loop.u"]
    from .paper import _step

    m = _step(res, amplitude)
    h = float(t[1] - t[0])
    # row k holds the command of step k: it acts for one step
    m["time_saturated_s"] = float(np.count_nonzero(np.abs(u[:-1]) >= U_MAX * (1 - 1e-12)) * h)
    m["time_at_stop_s"] = float(np.count_nonzero(res["plant.at_stop"][1:]) * h)   # the FMU's output
    m["xi_peak_m_s"] = float(np.max(np.abs(res["controller.xi"])))
    m["peak_m"] = float(np.max(x))
    m["model_peak_m"] = float(np.max(res["controller.xm_pos"]))
    m["u_end_N"] = float(u[-1])
    return m


def _saturation(ctx):
    out, cols = {"u_max_N": U_MAX, "travel_m": TRAVEL, "steps": {}}, {}
    fig, axes = plt.subplots(len(SAT_STEPS), 2, figsize=(12, 10.5), sharex=True)
    t = None
    for row, (step, amp) in enumerate(SAT_STEPS.items()):
        out["steps"][step] = {"amplitude_m": amp}
        for col, aw in enumerate((1, 0)):
            ax = axes[row, col]
            for label in REMEDIES:
                res = sim(ctx, label, amplitude=amp, duration=SAT_DURATION, **_limited(aw))
                t = res["time"]
                m = _saturation_metrics(res, amp)
                out["steps"][step].setdefault(label, {})["anti_windup" if aw else "no_anti_windup"] = m
                cols[f"{step}.{label}.aw{aw}.x_pos_m"] = res["loop.y"]
                cols[f"{step}.{label}.aw{aw}.u_N"] = res["loop.u"]
                ax.plot(t * 1e3, res["loop.y"] * 1e3, lw=1.2, **RUNS[label].style,
                        label=f"{RUNS[label].legend}: overshoot {m['overshoot_pct']:.1f} %, "
                              f"saturated {m['time_saturated_s'] * 1e3:.1f} ms")
            ax.axhline(TRAVEL * 1e3, color="k", lw=0.8, ls="--")
            ax.axhline(amp * 1e3, color="0.6", lw=0.8)
            ax.set_title(f"step to {amp * 1e3:g} mm, anti-windup {'on' if aw else 'off'}", fontsize=9)
            ax.set_ylabel("position (mm)")
            ax.grid(True, alpha=0.3)
            ax.set_xlim(0, 250)
            ax.set_ylim(-0.1 * amp * 1e3, TRAVEL * 1e3 * 1.06)
            ax.legend(fontsize=6.5, loc="lower right")
        # the unlimited reference: what the paper's loop would do
        free = sim(ctx, "multiscale", amplitude=amp, duration=SAT_DURATION)
        out["steps"][step]["unlimited_u_peak_N"] = float(np.max(np.abs(free["loop.u"])))
        if step == "travel":
            # the governor told the travel, a little inside the stops
            told = _merge(_limited(1), {"controller": {"travel": TOLD_TRAVEL}})
            res = sim(ctx, "multiscale", amplitude=amp, duration=SAT_DURATION, **told)
            out["steps"][step]["multiscale_told_travel"] = _saturation_metrics(res, amp)
            cols[f"{step}.multiscale_told_travel.x_pos_m"] = res["loop.y"]
            ax = axes[row, 0]                     # run with anti-windup on: the left panel
            ax.plot(res["time"] * 1e3, res["loop.y"] * 1e3, color="k", lw=1.0,
                    label=f"multiscale, governor told travel = {TOLD_TRAVEL * 1e3:g} mm: "
                          "stops short of the stop")
            ax.legend(fontsize=6.5, loc="lower right")
    for ax in axes[-1]:
        ax.set_xlabel("time (ms)")
    fig.suptitle(wrap_title(
        f"Beyond the paper: large setpoint steps from rest at 0 with the actuator limited to "
        f"±{U_MAX:g} N (plant and controller) and the stage's hard stops at ±{TRAVEL * 1e3:g} mm "
        "(dashed), noise-free; left: anti-windup (conditional integration), right: none", 120),
        fontsize=10)
    ctx.save(fig, "saturation", {"time_s": t, **cols}, rect=(0, 0, 1, 0.96))
    out["tight"] = _recoverable(ctx)
    return out


def _recoverable(ctx):
    """The 2-mm step with the actuator limited to U_TIGHT in plant and controller: the
    unstable stage can be held only where the limit overcomes its negative stiffness."""
    a21, b2 = float(MAGLEV_SPEC.A[1, 0]), float(MAGLEV_SPEC.B[1, 0])
    out = {"u_max_N": U_TIGHT, "hold_limit_m": U_TIGHT * b2 / a21, "runs": {}}
    fig, ax = plt.subplots(figsize=(8.5, 4.6))
    cols = {}
    for label in ("lq_1e12", "multiscale"):
        res = sim(ctx, label, amplitude=2e-3, duration=SAT_DURATION,
                  **_merge(_limited(1), {"plant": {"u_max": U_TIGHT}, "controller": {"u_max": U_TIGHT}}))
        m = _saturation_metrics(res, 2e-3)
        m["final_m"] = float(res["loop.y"][-1])
        out["runs"][label] = m
        cols[f"{label}.x_pos_m"], cols[f"{label}.u_N"] = res["loop.y"], res["loop.u"]
        ax.plot(res["time"] * 1e3, res["loop.y"] * 1e3, lw=1.3, **RUNS[label].style,
                label=f"{RUNS[label].legend}: ends at {m['final_m'] * 1e3:.3f} mm")
    ax.axhline(TRAVEL * 1e3, color="k", lw=0.8, ls="--", label="hard stop")
    ax.axhline(out["hold_limit_m"] * 1e3, color="tab:red", lw=0.8, ls=":",
               label=f"u_max b2 / a21 = {out['hold_limit_m'] * 1e3:.2f} mm: beyond it {U_TIGHT:g} N "
                     "cannot hold the stage")
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("position (mm)")
    ax.set_xlim(0, 300)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(wrap_title(f"Beyond the paper: 2-mm step with the actuator limited to +-{U_TIGHT:g} N "
                            "(plant and controller, anti-windup on), noise-free: where the limit "
                            "cannot overcome the negative stiffness, an overshoot is for good", 95),
                 fontsize=9)
    ctx.save(fig, "saturation_tight", {"time_s": res["time"], **cols})
    return out


def _sat(r, step, label, aw=True):
    return r["steps"][step][label]["anti_windup" if aw else "no_anti_windup"]


def _saturation_windup(r):
    parts, ok = [], True
    for step in SAT_STEPS:
        on, off = _sat(r, step, "lq_1e12"), _sat(r, step, "lq_1e12", False)
        ok &= ((on["overshoot_pct"] < off["overshoot_pct"] or on["time_at_stop_s"] < off["time_at_stop_s"]
                or on["time_saturated_s"] < off["time_saturated_s"]) and on["xi_peak_m_s"] < off["xi_peak_m_s"])
        parts.append(f"{step}: overshoot {off['overshoot_pct']:.1f} -> {on['overshoot_pct']:.1f} %, "
                     f"integral peak {off['xi_peak_m_s'] * 1e6:.1f} -> {on['xi_peak_m_s'] * 1e6:.1f} um.s, "
                     f"saturated {off['time_saturated_s'] * 1e3:.1f} -> {on['time_saturated_s'] * 1e3:.1f} ms"
                     + (f", at the stop {off['time_at_stop_s'] * 1e3:.1f} -> {on['time_at_stop_s'] * 1e3:.1f} ms"
                        if step != "travel" else
                        f", final command {off['u_end_N']:.2f} -> {on['u_end_N']:.2f} N"))
    return ("conventional (mode 0), without -> with anti-windup: " + "; ".join(parts),
            "anti-windup cuts the integral peak and the overshoot, the time at the stop or in "
            "saturation at every step; without it, a setpoint at the stop winds the integral up "
            "against the stop and the command stays at the limit" if ok else "NOT at every step")


def _saturation_multiscale(r):
    parts, ok = [], True
    for step in ("1mm", "2mm"):
        ms, lq = _sat(r, step, "multiscale"), _sat(r, step, "lq_1e12")
        ok &= (ms["overshoot_pct"] < 5 and ms["xi_peak_m_s"] < 1e-9 * lq["xi_peak_m_s"]
               and ms["time_at_stop_s"] == 0)
        parts.append(f"{step}: overshoot {ms['overshoot_pct']:.2f} %, settling "
                     f"{fmt_ms(ms['settling_time_s'])}, saturated {ms['time_saturated_s'] * 1e3:.1f} ms, "
                     f"integral peak {ms['xi_peak_m_s']:.1e} m.s")
    tr = _sat(r, "travel", "multiscale")
    told = r["steps"]["travel"]["multiscale_told_travel"]
    ok &= told["time_at_stop_s"] == 0 and told["xi_peak_m_s"] < 1e-15
    parts.append(f"travel: the model passes the setpoint at the stop by "
                 f"{(tr['model_peak_m'] - TRAVEL) * 1e6:.1f} um while the stage rests on the stop, so the "
                 f"integral takes {tr['xi_peak_m_s']:.1e} m.s and keeps it; with the controller's travel "
                 f"= {TOLD_TRAVEL * 1e3:g} mm the model stops there (peak {told['peak_m'] * 1e3:.4f} mm, "
                 f"never at the stop, integral {told['xi_peak_m_s']:.1e} m.s)")
    return ("multiscale (mode 1) with its reference governor: " + "; ".join(parts),
            "the reference model stays feasible: little overshoot, integral at rounding level "
            "(eq. 18 holds under saturation); told the travel, the governor keeps the model "
            "inside it: a setpoint at or beyond the stop leaves the stage at that travel, without "
            "contact"
            if ok else "NOT feasible at every step")


def _saturation_recoverable(r):
    t = r["tight"]
    lq, ms = t["runs"]["lq_1e12"], t["runs"]["multiscale"]
    stuck = lq["final_m"] >= TRAVEL * (1 - 1e-9)
    ok = stuck and abs(ms["final_m"] - 2e-3) < 1e-6 and ms["peak_m"] < t["hold_limit_m"]
    return (f"u_max = {t['u_max_N']:g} N: the stage can be held only within {t['hold_limit_m'] * 1e3:.2f} mm "
            f"(u_max b2 / a21); conventional PI overshoots to the stop and ends there "
            f"({lq['final_m'] * 1e3:.3f} mm, at the stop {lq['time_at_stop_s'] * 1e3:.0f} ms of "
            f"{SAT_DURATION * 1e3:.0f}, anti-windup on); multiscale peaks at {ms['peak_m'] * 1e3:.3f} mm and "
            f"settles at 2 mm in {fmt_ms(ms['settling_time_s'])}",
            "an overshoot past the holdable region is unrecoverable for the unstable stage: "
            "the governed reference model never leaves it" if ok else "not as expected")


def _saturation_remedies(r):
    parts = []
    for label in ("switching", "reset"):
        for step in SAT_STEPS:
            on, off = _sat(r, step, label), _sat(r, step, label, False)
            parts.append(f"{label} {step}: overshoot {off['overshoot_pct']:.1f} -> {on['overshoot_pct']:.1f} %, "
                         f"saturated {off['time_saturated_s'] * 1e3:.1f} -> {on['time_saturated_s'] * 1e3:.1f} ms, "
                         f"settling {fmt_ms(on['settling_time_s'])}")
    return ("without -> with anti-windup: " + "; ".join(parts),
            "gain switching's tracking gains stay inside the limit at 1 and 2 mm; reset holds "
            "the integral at zero through the transient, so anti-windup has little left to do")


experiment(
    name="saturation", beyond=True,
    title=f"Large steps with the actuator limited to +-{U_MAX:g} N and hard stops at +-{TRAVEL * 1e3:g} mm",
    run=_saturation, figures=(("saturation", "Beyond the paper: saturation, anti-windup, stops"),
                              ("saturation_tight", "Beyond the paper: the holdable region at 4 N")),
    claims=(
        Claim("beyond", f"saturated conventional PI (u_max = {U_MAX:g} N): anti-windup against none",
              "not in the paper", _saturation_windup),
        Claim("beyond", "saturated multiscale: does the reference model stay a trajectory the "
              "plant can follow?", "not in the paper", _saturation_multiscale),
        Claim("beyond", "saturated gain switching (mode 2) and integral reset (mode 3)",
              "not in the paper", _saturation_remedies),
        Claim("beyond", f"a tighter limit ({U_TIGHT:g} N) on the unstable stage: what an overshoot costs",
              "not in the paper", _saturation_recoverable),
    ))


# The nonlinear force law under the linear design ------------------------------------------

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


experiment(
    name="nonlinear", beyond=True,
    title="The electromagnetic force law under the linear design: Fig. 3's consistency against step size",
    run=_nonlinear, figures=(("nonlinear", "Beyond the paper: nonlinear plant, nano/macro consistency"),),
    claims=(Claim("beyond", "the nonlinear maglev force with the linear design: does Fig. 3's "
                  "nano/macro consistency hold, and from which step size on does it break?",
                  "not in the paper (the linearization is called not very accurate)", _nonlinear_claim),))


# Measurement delay and quantization ---------------------------------------------------------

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
        noisy = sim(ctx, duration=1.0, noise_pos=NOISE_SIGMA, seed=11, **_merge(HOLD, {"plant": plant}))
        x = noisy["loop.y"] - STEP
        quiet = sim(ctx, amplitude=r_hold, duration=1.0, **_merge(rest(r_hold), {"plant": plant}))
        e = quiet["loop.y"] - r_hold
        tail = quiet["time"] >= 0.5
        loaded = sim(ctx, duration=0.3, loads=[(0.05, LOAD)], **_merge(HOLD, {"plant": plant}))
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


experiment(
    name="sensing", beyond=True,
    title="One-sample measurement delay and 1-nm position quantization: jitter, hold, load",
    run=_sensing, figures=(("sensing", "Beyond the paper: measurement delay and quantization"),),
    claims=(
        Claim("beyond", "a one-sample delay and 1-nm quantization: the jitter under the paper's noise",
              "not in the paper (its interferometers resolve below 1 nm)", _sensing_noise),
        Claim("beyond", "the same: the hold without noise, and the load rejection", "not in the paper",
              _sensing_hold),
    ))
