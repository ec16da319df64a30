"""Figures drawn from result tables (matplotlib, Agg backend).

:func:`plot_responses` is the step-response figure of ``step``, ``demo`` and
the paper's step experiments: the tracked output against its setpoint, the
tracking error ``|y - r|`` on a log scale (so that nanometre-level errors of
the holds show beside millimetre steps, each hold's steady-state error written
at its end), the command, and the loads when there are any.
"""

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import EngFormatter, LogLocator, NullFormatter  # noqa: E402

__all__ = ["plot_responses", "length_scale", "time_scale", "eng", "wrap_title", "save_figure",
           "draw_loads", "SCALAR_UNITS", "plt"]

#: Units of the paper's scalar loop: tracked output (position), command and load (forces).
SCALAR_UNITS = {"y": "m", "u": "N", "d": "N"}
#: Columns of a table without the derived loop columns (a partial run of the scalar loop).
_FALLBACK = {"loop.r": "controller.r", "loop.y": "plant.x_pos", "loop.u": "plant.u"}
_PREFIXES = ((1e-15, "f"), (1e-12, "p"), (1e-9, "n"), (1e-6, "µ"), (1e-3, "m"), (1.0, ""),
             (1e3, "k"), (1e6, "M"))
LOAD_COLORS = ("tab:red", "tab:brown", "tab:purple", "tab:olive")
#: The steady-state error of a segment: the mean over its last 10 % (as metrics.step_metrics).
TAIL = 0.1


def length_scale(amplitude):
    """(factor, unit) to show lengths of the size of ``amplitude`` readably."""
    a = abs(amplitude)
    for factor, unit in ((1e3, "mm"), (1e6, "µm"), (1e9, "nm")):
        if a * factor >= 1.0:
            return factor, unit
    return 1e9, "nm"


def time_scale(t_end):
    """(factor, unit) of a time axis ending at ``t_end`` s: ms up to one second, s beyond."""
    return (1.0, "s") if t_end > 1.0 + 1e-9 else (1e3, "ms")


def eng(value, unit="", digits=3):
    """``value`` with an SI prefix and ``digits`` significant digits: ``-17.5 nm``, ``61.4 pm``."""
    if value == 0 or not np.isfinite(value):
        return f"{value:g} {unit}".strip()
    factor, prefix = _PREFIXES[0]
    for f, p in _PREFIXES:
        if abs(value) >= f * (1 - 5e-4):
            factor, prefix = f, p
    return f"{value / factor:.{digits}g} {prefix}{unit}".strip()


def wrap_title(title, width=100):
    """The title broken into lines of at most ``width`` characters (its own breaks kept)."""
    return "\n".join(line for part in str(title).split("\n")
                     for line in (textwrap.wrap(part, width, break_on_hyphens=False) or [""]))


def save_figure(fig, path, dpi=120):
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _column(result, name):
    if name in result.columns:
        return np.asarray(result[name], dtype=float)
    return np.asarray(result[_FALLBACK[name]], dtype=float)


def _load_columns(result):
    """The plant's load inputs (``plant.d`` or ``plant.d[k]``) that are not zero throughout."""
    loop = getattr(result, "loop", None)
    names = [f"plant.{n}" for n in loop.loads] if loop is not None else ["plant.d"]
    return [n for n in names if n in result.columns and np.any(np.asarray(result[n]) != 0)]


def _units(result, units):
    if units is not None:
        return units
    loop = getattr(result, "loop", None)
    return SCALAR_UNITS if loop is None or not loop.structured else {}


def _with_unit(text, unit):
    return f"{text} ({unit})" if unit else text


def _segments(t, r, loads):
    """Index ranges ``[a, b)`` between events: setpoint changes (from ``r``) and load steps."""
    cuts = {0, len(t)}
    cuts.update(int(i) + 1 for i in np.flatnonzero(np.diff(r)))
    cuts.update(int(np.searchsorted(t, at - 1e-12)) for at, _ in loads)
    edges = sorted(c for c in cuts if 0 <= c <= len(t))
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b - a > 1]


def draw_loads(axes, loads, factor, label_ax=None, unit=""):
    """Vertical lines at the load steps ``[(time_s, value)]`` on every axis, labelled on one."""
    for at, value in loads:
        for ax in axes:
            ax.axvline(at * factor, color="tab:red", lw=0.8, alpha=0.5)
        if label_ax is not None:
            label_ax.annotate(f"load step {value:g} {unit}".rstrip(), (at * factor, 0.5),
                              xycoords=("data", "axes fraction"), xytext=(-3, 0),
                              textcoords="offset points", color="tab:red", fontsize=7,
                              va="center", ha="right")


def plot_responses(path, runs, amplitude, title, loads=(), styles=None, xlim=None, units=None):
    """Tracked output, log tracking error, command and loads of one or more runs.

    ``runs``: ``[(label, result)]`` (results of :func:`harness.scenario.simulate`,
    drawn from their ``loop.r``, ``loop.y``, ``loop.u`` and ``plant.d`` columns);
    ``amplitude``: the step size (it sets the length unit and the floor of the
    error panel, ``1e-9 |amplitude|``); ``title``: the caller's description of
    the scenario (wrapped to the width); ``loads``: ``[(time_s, value)]`` load
    steps, marked on every panel; ``styles``: one dict of line properties per
    run; ``xlim``: ``(t0, t1)`` in seconds (default the whole run); ``units``:
    ``{"y": ..., "u": ..., "d": ...}`` (default the scalar loop's m, N, N; none
    for a spec pair). The steady-state error of each segment between events
    (mean of ``r - y`` over its last 10 %, as in the metrics tables) is written
    at its end, in the run's colour.
    """
    first = runs[0][1]
    units = _units(first, units)
    t_first = np.asarray(first["time"], dtype=float)
    t0, t1 = xlim if xlim is not None else (float(t_first[0]), float(t_first[-1]))
    ft, tu = time_scale(t1)
    load_cols = _load_columns(first)
    n_rows = 4 if load_cols else 3
    ratios = [3, 2.6, 1.8, 1.1][:n_rows]
    fig, axes = plt.subplots(n_rows, 1, figsize=(9.5, 3.2 + 2.1 * n_rows), sharex=True,
                             gridspec_kw={"height_ratios": ratios})
    ax_y, ax_e, ax_u = axes[:3]
    y_unit = units.get("y")
    f_big, u_big = length_scale(amplitude) if y_unit == "m" else (1.0, y_unit or "")
    floor = abs(amplitude) * 1e-9 or 1e-15
    r0 = _column(first, "loop.r")
    ax_y.plot(t_first * ft, r0 * f_big, color="0.55", lw=1.0, drawstyle="steps-post",
              label="setpoint r")
    segments = [(a, b) for a, b in _segments(t_first, r0, loads)
                if t_first[b - 1] - t_first[a] >= 0.06 * (t1 - t0)
                and t_first[a] >= t0 - 1e-12 and t_first[b - 1] <= t1 + 1e-12]
    e_max, e_low = floor, np.inf
    for i, (label, res) in enumerate(runs):
        style = {"color": f"C{i}", "ls": ("-", "--", "-.", ":")[i % 4]}
        style.update(styles[i] if styles else {})
        t = np.asarray(res["time"], dtype=float) * ft
        r, y = _column(res, "loop.r"), _column(res, "loop.y")
        err = np.abs(y - r)
        visible = err[np.isfinite(err) & (res["time"] >= t0 - 1e-12) & (res["time"] <= t1 + 1e-12)]
        e_max = max(e_max, float(np.max(visible, initial=floor)))
        e_low = min(e_low, float(np.percentile(visible, 1)) if visible.size else floor)
        ax_y.plot(t, y * f_big, lw=1.5, label=label, **style)
        ax_e.plot(t, np.maximum(err, floor), lw=1.1, **style)
        ax_u.plot(t, _column(res, "loop.u"), lw=1.2, **style)
        for k, (a, b) in enumerate(segments):
            n = max(1, int(round(TAIL * (b - a))))
            if b > len(t):
                continue
            e_ss = float(np.mean(r[b - n:b] - y[b - n:b]))
            level = max(abs(e_ss), floor)
            e_low = min(e_low, level)
            ax_e.hlines(level, t[b - n], t[b - 1], color=style["color"], lw=3.5, alpha=0.7)
            text = eng(e_ss, y_unit or "") if abs(e_ss) >= floor else f"< {eng(floor, y_unit or '')}"
            ax_e.annotate(text, (t[b - 1], 1.0), xycoords=("data", "axes fraction"),
                          xytext=(-2, -3 - 9 * i), textcoords="offset points", ha="right", va="top",
                          fontsize=7, color=style["color"])
    for j, name in enumerate(load_cols):
        d_label = name.split(".", 1)[1]
        drawn = []                            # the runs' loads, each distinct one drawn once
        for res in runs:
            res = res[1]
            if name in res.columns and not any(np.array_equal(res[name], d) for _, d in drawn):
                drawn.append((np.asarray(res["time"], dtype=float), np.asarray(res[name], dtype=float)))
        for k, (t, d) in enumerate(drawn):
            axes[3].plot(t * ft, d, lw=1.0, color=LOAD_COLORS[j % len(LOAD_COLORS)],
                         label=d_label if k == 0 else None)
        axes[3].set_ylabel(_with_unit("load d", units.get("d")), fontsize=9)
        if len(load_cols) > 1:
            axes[3].legend(fontsize=7, loc="upper left")
    draw_loads(axes, loads, ft, label_ax=axes[3] if load_cols else ax_y, unit=units.get("d", ""))
    ax_y.set_ylabel(_with_unit("tracked output y", u_big))
    ax_y.set_title(wrap_title(title), fontsize=10)
    ax_y.legend(loc="best", fontsize=8)
    ax_e.set_yscale("log")
    ax_e.set_ylim(max(floor, e_low) / 3, e_max * 4)
    ax_e.yaxis.set_major_locator(LogLocator(base=10, numticks=6))
    ax_e.yaxis.set_major_formatter(EngFormatter(unit=y_unit or "", places=0))
    ax_e.yaxis.set_minor_formatter(NullFormatter())
    ax_e.set_ylabel("|y - r|, log scale")
    ax_e.set_title("tracking error |y - r| (values below 1e-9 of the step drawn at that floor); "
                   "written: steady-state error r - y, mean over the last 10 % of each segment (bars)",
                   fontsize=8)
    ax_u.set_ylabel(_with_unit("command u", units.get("u")))
    axes[-1].set_xlabel(f"time ({tu})")
    axes[-1].set_xlim(t0 * ft, t1 * ft)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    save_figure(fig, path)
