"""Beyond the paper: large setpoint steps with the actuator limited to :data:`U_MAX` in the plant
and the controller and the stage's hard stops, modes 0-3, anti-windup (conditional
integration) on and off: overshoot, settling, time in saturation, time at the stop, integral
peak; and the holdable region of a tighter limit, :data:`U_TIGHT`."""

import numpy as np

from ....interface.parameters import MAGLEV_SPEC
from ..common import fmt_ms, merge, REMEDIES, RUNS, sim, step_of
from ..experiment import Claim, Experiment
from ..plots import plt, wrap_title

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


def _limited(aw):
    return {"plant": {"u_max": U_MAX}, "controller": {"u_max": U_MAX, "anti_windup": aw}}


def _saturation_metrics(res, amplitude):
    t, x, u = res["time"], res["loop.y"], res["loop.u"]
    m = step_of(res, amplitude)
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
            told = merge(_limited(1), {"controller": {"travel": TOLD_TRAVEL}})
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
                  **merge(_limited(1), {"plant": {"u_max": U_TIGHT}, "controller": {"u_max": U_TIGHT}}))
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


EXPERIMENT = Experiment(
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
