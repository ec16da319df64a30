"""Sec. I-II: a load step while holding 1 mm; the tracking/load trade-off."""

from ...runtime.metrics import load_metrics
from ..common import deviation_figure, fmt_ms, HOLD, LOAD, sim, STEP
from ..experiment import Claim, Experiment

def load_figure(ctx, labels=("multiscale", "lq_1e8", "lq_1e12"), name="load", title=None):
    runs = {label: sim(ctx, label, duration=1.0, loads=[(0.05, LOAD)], **HOLD) for label in labels}
    t = runs[labels[0]]["time"]
    out, curves = {}, {}
    for label, res in runs.items():
        curves[label] = res["loop.y"] - STEP
        out[label] = load_metrics(t, res["loop.y"], STEP, 0.05)
    deviation_figure(
        ctx, name, t, curves, runs[labels[0]]["plant.d"],
        title or f"Load step {LOAD:g} N at 50 ms while holding 1 mm (from rest there, noise-free): "
        "the tracking/load trade-off. Multiscale and conventional 1e12 share their gains, so "
        "their curves coincide; the tracking-tuned 1e8 design recovers slowly",
        "position deviation x - r (µm)", 0.05)
    return out


def _load_claim(f):
    return ("; ".join(f"{k}: peak {v['peak_deviation_m'] * 1e6:.1f} um, IAE "
                      f"{v['iae_m_s'] * 1e9:.0f} nm.s, recovery {fmt_ms(v['recovery_time_s'])}"
                      for k, v in f.items()),
            "reproduced" if (f["lq_1e8"]["iae_m_s"] > 10 * f["multiscale"]["iae_m_s"]
                             and abs(f["multiscale"]["iae_m_s"] - f["lq_1e12"]["iae_m_s"])
                             < 1e-3 * f["lq_1e12"]["iae_m_s"]) else "not reproduced")


EXPERIMENT = Experiment(
    name="load", title="A 0.2-N load step at 50 ms while holding 1 mm (from rest there)",
    run=load_figure, figures=(("load", "Load step while holding 1 mm"),),
    claims=(Claim("Sec. I-II", "gains tuned for tracking recover slowly from load changes; "
                  "multiscale keeps the load rejection of the high integral gain", "qualitative",
                  _load_claim),))
