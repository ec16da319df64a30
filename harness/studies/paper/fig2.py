"""Fig. 2: 1-mm steps, conventional optimal PI with three integral weights against multiscale."""

from ..common import fmt_ms, inf_if_missing, step_figure
from ..experiment import Claim, Experiment

def _fig2(ctx):
    return step_figure(
        ctx, ("lq_1e8", "lq_1e14", "lq_1e12", "multiscale"), "fig2",
        "Fig. 2: 1-mm setpoint step at t = 0 from rest at 0 (noise-free, plant = model): "
        "conventional optimal PI (mode 0) with q_int = 1e8, 1e12, 1e14 against multiscale "
        "(mode 1, q_int = 1e12); 1e8 is sluggish, 1e14 overshoots, multiscale is fast with "
        "little overshoot and no steady-state error")


def _fig2_sluggish(f):
    settle = {k: inf_if_missing(v["settling_time_s"]) for k, v in f.items()}
    return (f"settling {fmt_ms(f['lq_1e8']['settling_time_s'])}, rise "
            f"{f['lq_1e8']['rise_time_s'] * 1e3:.1f} ms",
            "reproduced" if settle["lq_1e8"] == max(settle.values()) else "not reproduced")


def _fig2_overshoot(f):
    over = {k: v["overshoot_pct"] for k, v in f.items()}
    return (f"{over['lq_1e14']:.1f} % (1e12: {over['lq_1e12']:.1f} %, 1e8: {over['lq_1e8']:.1f} %)",
            "reproduced" if over["lq_1e14"] == max(over.values()) else "not reproduced")


def _fig2_multiscale(f):
    settle = {k: inf_if_missing(v["settling_time_s"]) for k, v in f.items()}
    ms = f["multiscale"]
    ok = (ms["overshoot_pct"] < 5 and settle["multiscale"] < min(settle["lq_1e8"], settle["lq_1e14"])
          and abs(ms["steady_state_error_m"]) < 1e-9)
    return (f"overshoot {ms['overshoot_pct']:.2f} %, rise {ms['rise_time_s'] * 1e3:.1f} ms, "
            f"settling {fmt_ms(ms['settling_time_s'])}, error {ms['steady_state_error_m']:.1e} m",
            "reproduced" if ok else "not reproduced")


EXPERIMENT = Experiment(
    name="fig2", title="1-mm steps: conventional LQ with three integral weights against multiscale",
    run=_fig2, figures=(("fig2", "Fig. 2: 1-mm steps, conventional optimal PI against multiscale"),),
    claims=(
        Claim("Fig. 2", "q_int = 1e8 is sluggish", "slowest response", _fig2_sluggish),
        Claim("Fig. 2", "q_int = 1e14 overshoots heavily", "largest overshoot", _fig2_overshoot),
        Claim("Fig. 2", "multiscale (q_int = 1e12): fast rise and settling, little overshoot, "
              "zero steady-state error", "qualitative", _fig2_multiscale),
    ))
