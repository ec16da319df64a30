"""Sec. III: the remedies gain switching (mode 2) and integral reset (mode 3) against modes 0, 1."""

from ....interface.parameters import CONTROLLER_DEFAULTS
from ...runtime.metrics import load_metrics
from ..common import deviation_figure, fmt_ms, LOAD, Q_INT, Q_TRACK, REMEDIES, sci, sim, STEP, step_figure
from ..experiment import Claim, Experiment
from .load import load_figure

def _alternatives(ctx):
    d = CONTROLLER_DEFAULTS
    steps = step_figure(
        ctx, REMEDIES, "alternatives_step",
        "Sec. III remedies on the 1-mm setpoint step (from rest at 0, noise-free): conventional "
        f"(mode 0) and multiscale (mode 1) at q_int = {sci(Q_INT)}, gain switching (mode 2: the "
        f"q_int = {sci(Q_TRACK)} design for {d['switch_time'] * 1e3:g} ms, then a "
        f"{d['ramp_time'] * 1e3:g}-ms ramp to {sci(Q_INT)}) and integral reset (mode 3: the "
        f"integral held at zero until |y - r| <= {d['reset_band']:g} x the step)")
    loads = load_figure(ctx, REMEDIES, name="alternatives_load",
                  title=f"Sec. III remedies: load step {LOAD:g} N at 50 ms while holding 1 mm "
                  "(from rest there, noise-free): all four modes have the same load rejection")
    return {"step": steps, "load": loads, "load_after_step": _load_after_step(ctx, REMEDIES)}


def _load_after_step(ctx, labels, t_load=0.02):
    """The load step 20 ms after the 1-mm setpoint step, while mode 2 is on its tracking gains."""
    sw, ramp = CONTROLLER_DEFAULTS["switch_time"], CONTROLLER_DEFAULTS["ramp_time"]
    runs = {label: sim(ctx, label, duration=0.3, loads=[(t_load, LOAD)]) for label in labels}
    # the load's effect: the difference from the same run without the load
    free = {label: sim(ctx, label, duration=0.3) for label in labels}
    t = runs[labels[0]]["time"]
    out, curves = {}, {}
    for label in labels:
        effect = runs[label]["loop.y"] - free[label]["loop.y"]
        curves[label] = effect
        out[label] = load_metrics(t, STEP + effect, STEP, t_load)
    deviation_figure(
        ctx, "alternatives_load_after_step", t, curves, runs[labels[0]]["plant.d"],
        f"Sec. III remedies: load step {LOAD:g} N 20 ms after the 1-mm setpoint step (noise-free), "
        "while gain switching is still on its weak tracking gains: the position with the load "
        "minus the position without it", "effect of the load on the position (µm)", t_load,
        column="load_effect_m",
        span=(sw, sw + ramp, f"mode 2: tracking gains ({sci(Q_TRACK)}) until {sw * 1e3:g} ms,\n"
                             f"then the ramp to {sci(Q_INT)} (shaded) until {(sw + ramp) * 1e3:g} ms"))
    return out


def _alternatives_step(f):
    st, ld = f["step"], f["load"]
    return ("; ".join(f"{k}: overshoot {st[k]['overshoot_pct']:.1f} %, settling "
                      f"{fmt_ms(st[k]['settling_time_s'])}, load IAE {ld[k]['iae_m_s'] * 1e9:.0f} nm.s"
                      for k in st),
            "both avoid most of the overshoot; reset matches multiscale here, switching "
            "is slower (its tracking gains are the sluggish 1e8 design)")


def _alternatives_after(f):
    after = f.get("load_after_step")
    if not after:
        return None
    return ("; ".join(f"{k}: peak {v['peak_deviation_m'] * 1e6:.1f} um, IAE "
                      f"{v['iae_m_s'] * 1e9:.0f} nm.s" for k, v in after.items()),
            "multiscale keeps the full load rejection during tracking; gain "
            "switching is on its weak tracking gains then"
            if after["switching"]["iae_m_s"] > 2 * after["multiscale"]["iae_m_s"]
            else "no clear difference")


EXPERIMENT = Experiment(
    name="alternatives", title="Modes 2 (gain switching) and 3 (integral reset) against modes 0 and 1",
    run=_alternatives,
    figures=(("alternatives_step", "Sec. III remedies, 1-mm step"),
             ("alternatives_load", "Sec. III remedies, load step while holding"),
             ("alternatives_load_after_step", "Sec. III remedies, load step during the transient")),
    claims=(
        Claim("Sec. III", "gain switching (mode 2) and integral reset (mode 3) also avoid the "
              "overshoot", "described, no numbers", _alternatives_step),
        Claim("Sec. III", "a load during the transient (20 ms after the step): the "
              "remedies against multiscale", "not in the paper", _alternatives_after),
    ))
