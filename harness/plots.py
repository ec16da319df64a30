"""Figures of step responses, drawn from result tables (matplotlib, Agg backend)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_responses", "length_scale"]


def length_scale(amplitude):
    """(factor, unit) to show lengths of the size of ``amplitude`` readably."""
    a = abs(amplitude)
    for factor, unit in ((1e3, "mm"), (1e6, "µm"), (1e9, "nm")):
        if a * factor >= 1.0:
            return factor, unit
    return 1e9, "nm"


def plot_responses(path, runs, amplitude, title, loads=()):
    """Position, deviation from the setpoint, and force for one or more runs.

    ``runs`` is a list of ``(label, result)``.
    """
    f_big, u_big = length_scale(amplitude)
    fig, axes = plt.subplots(3, 1, figsize=(9, 9.5), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2, 2]})
    styles = ["-", "--", "-.", ":"]
    first = runs[0][1]
    axes[0].plot(first["time"] * 1e3, first["loop.r"] * f_big, color="0.6", lw=1,
                 label="setpoint r")
    dev = [np.abs(res["loop.y"] - res["loop.r"]) for _, res in runs]
    # zoom on the holds: |x - r| over the second half of each setpoint segment
    r = first["loop.r"]
    edges = np.r_[0, np.flatnonzero(np.diff(r)) + 1, len(r)]
    hold = np.zeros(len(r), dtype=bool)
    for a, b in zip(edges[:-1], edges[1:]):
        hold[(a + b) // 2:b] = True
    tail = max(float(np.max(d[hold])) for d in dev) or abs(amplitude) * 1e-3
    f_dev, u_dev = length_scale(tail)
    for i, (label, res) in enumerate(runs):
        t_ms = res["time"] * 1e3
        ls = styles[i % len(styles)]
        axes[0].plot(t_ms, res["loop.y"] * f_big, ls, lw=1.5, label=label)
        axes[1].plot(t_ms, (res["loop.y"] - res["loop.r"]) * f_dev, ls, lw=1.2, label=label)
        axes[2].plot(t_ms, res["loop.u"], ls, lw=1.2, label=label)
    for at, value in loads:
        for ax in axes:
            ax.axvline(at * 1e3, color="tab:red", lw=0.8, alpha=0.5)
        axes[0].annotate(f"load step {value:g} N", (at * 1e3, amplitude * f_big * 0.5),
                         color="tab:red", fontsize=8, rotation=90, va="center", ha="right")
    axes[0].set_ylabel(f"position x ({u_big})")
    axes[0].set_title(title)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[1].set_ylabel(f"x - r ({u_dev})")
    lim = 3 * tail * f_dev
    axes[1].set_ylim(-lim, lim)
    axes[1].set_title("tracking error (zoomed to the hold)", fontsize=9)
    axes[2].set_ylabel("force u applied to the plant (N)")
    axes[2].set_xlabel("time (ms)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
