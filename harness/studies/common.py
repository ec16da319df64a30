"""What the experiments of ``multiscale-fmu paper`` share: the paper's plant and numbers, the
controller settings they compare (:data:`RUNS`), the simulation call and the common figures.

Every experiment is a co-simulation of the two FMUs (Gauss-Seidel, h = Ts = 200 us) through
:meth:`~.experiment.Context.sim`, drawn from the record's ``loop.*`` columns.
"""

import math
from dataclasses import dataclass


from ...interface.parameters import CONTROLLER_DEFAULTS, MAGLEV_SPEC
from ..runtime.files import write_columns
from ..runtime.metrics import step_metrics
from ..runtime.scenario import MODES
from .plots import draw_loads, plot_responses, plt, time_scale, wrap_title

__all__ = ["A", "B", "MODEL", "REST_RATIO", "Q_INT", "Q_TRACK", "NOISE_SIGMA", "LOAD", "STEP",
           "rest", "HOLD", "Run", "RUNS", "REMEDIES", "sci", "sim", "step_of", "time_axis",
           "step_figure", "deviation_figure", "fmt_ms", "inf_if_missing", "merge"]

#: The paper's plant (eq. 22), from the interface's spec (its C' = [1, 0] is analysis.C_INT).
A, B = MAGLEV_SPEC.A, MAGLEV_SPEC.B
MODEL = {"a21": float(A[1, 0]), "b2": float(B[1, 0])}
#: At rest (x1' = a11 x1 + a12 x2 = 0) the second state is this multiple of the position: 5.69.
REST_RATIO = -float(A[0, 0]) / float(A[0, 1])
Q_INT = CONTROLLER_DEFAULTS["q_int"]              # the main design, 1e12
Q_TRACK = CONTROLLER_DEFAULTS["q_int_track"]      # mode 2's tracking design, 1e8

NOISE_SIGMA = 2.5e-9          # white position noise: about 18 nm peak-to-peak
LOAD = 0.2                    # N, load step of the load experiments
STEP = 1e-3                   # m, the setpoint step of Figs. 2 and 4


def rest(x_pos):
    """Plant and model start values at rest at ``x_pos``."""
    x_vel = REST_RATIO * x_pos
    return {"plant": {"x0_pos": x_pos, "x0_vel": x_vel},
            "controller": {"xm0_pos": x_pos, "xm0_vel": x_vel}}


#: Holding 1 mm from rest there (the load and noise experiments).
HOLD = rest(STEP)


# -- the runs the experiments compare: one table of modes, weights, legends, styles ----------

@dataclass(frozen=True)
class Run:
    """A controller setting compared in the figures: its mode, q_int, legend and line style."""

    mode: str
    q_int: float
    name: str
    color: str
    ls: object

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {sorted(MODES)}, got {self.mode!r}")

    @property
    def legend(self):
        return f"{self.name} (mode {MODES[self.mode]})"

    @property
    def style(self):
        return {"color": self.color, "ls": self.ls}


def sci(x):
    """A weight as the paper writes it: ``1e12``."""
    mantissa, exponent = f"{x:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


RUNS = {
    "lq_1e8": Run("conventional", 1e8, "conventional LQ, q_int = 1e8", "C0", "--"),
    "lq_1e14": Run("conventional", 1e14, "conventional LQ, q_int = 1e14", "C1", "-."),
    "lq_1e12": Run("conventional", Q_INT, f"conventional LQ, q_int = {sci(Q_INT)}", "C2", ":"),
    "multiscale": Run("multiscale", Q_INT, f"multiscale, q_int = {sci(Q_INT)}", "C3", "-"),
    "switching": Run("switching", Q_INT, f"gain switching {sci(Q_TRACK)} -> {sci(Q_INT)}", "C4",
                     (0, (5, 1, 1, 1))),
    "reset": Run("reset", Q_INT, f"integral reset, q_int = {sci(Q_INT)}", "C5", (0, (1, 1))),
}



REMEDIES = ("lq_1e12", "multiscale", "switching", "reset")


def sim(ctx, run="multiscale", amplitude=STEP, duration=1.0, **kw):
    """A co-simulation of the run ``run`` (a key of :data:`RUNS`)."""
    r = RUNS[run]
    return ctx.sim(mode=r.mode, q_int=r.q_int, amplitude=amplitude, duration=duration, **kw)


def step_of(res, amplitude, y0=0.0):
    return step_metrics(res["time"], res["loop.y"], res["loop.u"], y0=y0, target=amplitude)


def time_axis(t):
    """Time axis factor and label of a run's time column ``t``."""
    f, unit = time_scale(float(t[-1]))
    return f, f"time ({unit})"


def step_figure(ctx, labels, name, title, inset=(0.0, 0.1)):
    """1-mm steps of the runs ``labels``: the figure and CSV ``name``; step metrics by label."""
    runs = {label: sim(ctx, label, duration=1.0) for label in labels}
    first = runs[labels[0]]
    cols = {"time_s": first["time"], "r_m": first["loop.r"], "d_N": first["plant.d"]}
    for label, res in runs.items():
        cols[f"{label}.x_pos_m"] = res["loop.y"]
        cols[f"{label}.u_N"] = res["loop.u"]
    write_columns(ctx.out / f"{name}.csv", cols)
    plot_responses(ctx.out / f"{name}.png", [(RUNS[k].legend, runs[k]) for k in labels], STEP,
                   title, styles=[RUNS[k].style for k in labels], inset=inset)
    return {label: step_of(res, STEP) for label, res in runs.items()}


def deviation_figure(ctx, name, t, curves, d, title, ylabel, t_load, column="deviation_m",
                      span=None):
    """Deviations in µm of the runs ``curves`` ({label: m}) over the load ``d`` (N) on its axis;
    the CSV has ``<label>.<column>`` per run. ``span``: ``(t0, t1, text)`` shaded."""
    fig, (ax, axd) = plt.subplots(2, 1, figsize=(8.5, 6.2), sharex=True,
                                  gridspec_kw={"height_ratios": [3.2, 1]})
    ft, tlabel = time_axis(t)
    for label, dev in curves.items():
        ax.plot(t * ft, dev * 1e6, lw=1.5, label=RUNS[label].legend, **RUNS[label].style)
    axd.plot(t * ft, d, color="tab:red", lw=1.2)
    draw_loads((ax, axd), [(t_load, LOAD)], ft, label_ax=axd, unit="N")
    if span is not None:
        ax.axvspan(span[0] * ft, span[1] * ft, color=RUNS["switching"].color, alpha=0.08)
        ax.annotate(span[2], (span[1] * ft, 0.5), xycoords=("data", "axes fraction"),
                    xytext=(4, 0), textcoords="offset points", fontsize=7.5,
                    color=RUNS["switching"].color, va="center")
    ax.set_ylabel(ylabel)
    ax.set_title(wrap_title(title, 95), fontsize=10)
    ax.legend(fontsize=8)
    axd.set_ylabel("load d (N)", fontsize=9)
    axd.set_xlabel(tlabel)
    for a in (ax, axd):
        a.grid(True, alpha=0.3)
    ctx.save(fig, name, {"time_s": t, "d_N": d, **{f"{k}.{column}": v for k, v in curves.items()}})




def fmt_ms(x):
    """A time in ms, or that it never settled."""
    return "not settled in the run" if x is None or not math.isfinite(x) else f"{x * 1e3:.1f} ms"


def inf_if_missing(x):
    """``x``, or infinity when it is missing (never settled)."""
    return math.inf if x is None or not math.isfinite(x) else x


def merge(*parts):
    """``{"plant": {...}, "controller": {...}}`` dicts merged, later ones winning."""
    out = {"plant": {}, "controller": {}}
    for p in parts:
        for k in out:
            out[k].update(p.get(k, {}))
    return out
