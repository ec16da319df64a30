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


def save_figure(fig, path, dpi=120, rect=(0, 0, 1, 1)):
    """Lay the figure out (within ``rect`` of it: room left for a figure legend) and save it."""
    fig.tight_layout(rect=rect)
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
    """The caller's units, else the declared units of the run's tracked output, command and load
    (a table without them, a partial run of the scalar loop: m, N, N)."""
    if units is not None:
        return units
    return getattr(result, "units", None) or SCALAR_UNITS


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
                              xycoords=("data", "axes fraction"), xytext=(3, 0),
                              textcoords="offset points", color="tab:red", fontsize=7,
                              va="center", ha="left")


def plot_responses(path, runs, amplitude, title, loads=(), styles=None, xlim=None, units=None,
                   inset=None):
    """Tracked output, log tracking error, command and loads of one or more runs.

    ``runs``: ``[(label, result)]`` (results of :func:`~multiscale_fmu.harness.runtime.scenario.simulate`,
    drawn from their ``loop.r``, ``loop.y``, ``loop.u`` and ``plant.d`` columns);
    ``amplitude``: the step size (it sets the length unit and the floor of the
    error panel, ``1e-9 |amplitude|``); ``title``: the caller's description of
    the scenario (wrapped to the width); ``loads``: ``[(time_s, value)]`` load
    steps, marked on every panel; ``styles``: one dict of line properties per
    run; ``xlim``: ``(t0, t1)`` in seconds (default the whole run); ``units``:
    ``{"y": ..., "u": ..., "d": ...}`` (default the scalar loop's m, N, N; none
    for a spec pair); ``inset``: ``(t0, t1)`` in seconds, a zoom of the output
    and command panels on that window (the transients of a long run).

    The loads (``plant.d``, steps and random load alike) get their own axis when
    they are not zero throughout. The steady-state error of each segment between
    events (mean of ``r - y`` over its last 10 %, as ``steady_state_error_m`` of
    the metrics tables) is marked by a bar and written at the segment's end, in
    the run's colour.
    """
    first = runs[0][1]
    units = _units(first, units)
    y_unit, u_unit, d_unit = units.get("y"), units.get("u"), units.get("d")
    t_first = np.asarray(first["time"], dtype=float)
    t0, t1 = xlim if xlim is not None else (float(t_first[0]), float(t_first[-1]))
    ft, tu = time_scale(t1)
    load_cols = _load_columns(first)
    n_rows = 4 if load_cols else 3
    fig, axes = plt.subplots(n_rows, 1, figsize=(9.5, 3.2 + 2.1 * n_rows), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2.6, 1.8, 1.1][:n_rows]})
    ax_y, ax_e, ax_u = axes[:3]
    zoom_y = zoom_u = None
    if inset is not None:
        zoom_y = ax_y.inset_axes([0.2, 0.1, 0.4, 0.5])
        zoom_u = ax_u.inset_axes([0.2, 0.3, 0.4, 0.62])
    f_big, u_big = length_scale(amplitude) if y_unit == "m" else (1.0, y_unit or "")
    floor = abs(amplitude) * 1e-9 or 1e-15
    r0 = _column(first, "loop.r")
    for ax in (ax_y, zoom_y):
        if ax is not None:
            ax.plot(t_first * ft, r0 * f_big, color="0.55", lw=1.0, drawstyle="steps-post",
                    label="setpoint r" if ax is ax_y else None)
    segments = [(a, b) for a, b in _segments(t_first, r0, loads)
                if t_first[b - 1] - t_first[a] >= 0.06 * (t1 - t0)
                and t_first[a] >= t0 - 1e-12 and t_first[b - 1] <= t1 + 1e-12]
    e_max, e_low = floor, np.inf
    for i, (label, res) in enumerate(runs):
        style = {"color": f"C{i}", "ls": ("-", "--", "-.", ":")[i % 4]}
        style.update(styles[i] if styles else {})
        t_s = np.asarray(res["time"], dtype=float)
        t = t_s * ft
        r, y, u = _column(res, "loop.r"), _column(res, "loop.y"), _column(res, "loop.u")
        err = np.abs(y - r)
        visible = err[np.isfinite(err) & (t_s >= t0 - 1e-12) & (t_s <= t1 + 1e-12)]
        e_max = max(e_max, float(np.max(visible, initial=floor)))
        e_low = min(e_low, float(np.percentile(visible, 1)) if visible.size else floor)
        ax_y.plot(t, y * f_big, lw=1.5, label=label, **style)
        ax_e.plot(t, np.maximum(err, floor), lw=1.1, **style)
        ax_u.plot(t, u, lw=1.2, **style)
        if inset is not None:
            zoom_y.plot(t, y * f_big, lw=1.2, **style)
            zoom_u.plot(t, u, lw=1.0, **style)
        for a, b in segments:
            if b > len(t):
                continue
            n = max(1, int(round(TAIL * (b - a))))
            e_ss = float(np.mean(r[b - n:b] - y[b - n:b]))
            level = max(abs(e_ss), floor)
            e_low = min(e_low, level)
            ax_e.hlines(level, t[b - n], t[b - 1], color=style["color"], lw=3.5, alpha=0.7)
            text = eng(e_ss, y_unit or "") if abs(e_ss) >= floor else f"< {eng(floor, y_unit or '')}"
            ax_e.annotate(text, (t[b - 1], 1.0), xycoords=("data", "axes fraction"),
                          xytext=(-2, -3 - 9 * i), textcoords="offset points", ha="right", va="top",
                          fontsize=7, color=style["color"])
    for j, name in enumerate(load_cols):
        drawn = []                            # the runs' loads, each distinct one drawn once
        for _, res in runs:
            if name in res.columns and not any(np.array_equal(res[name], d) for _, d in drawn):
                drawn.append((np.asarray(res["time"], dtype=float), np.asarray(res[name], dtype=float)))
        for k, (t, d) in enumerate(drawn):
            axes[3].plot(t * ft, d, lw=1.0, color=LOAD_COLORS[j % len(LOAD_COLORS)],
                         label=name.split(".", 1)[1] if k == 0 else None)
    if load_cols:
        d_name = load_cols[0].split(".", 1)[1] if len(load_cols) == 1 else "d"
        axes[3].set_ylabel(_with_unit(f"load {d_name}", d_unit), fontsize=9)
        if len(load_cols) > 1:
            axes[3].legend(fontsize=7, loc="upper left")
    draw_loads(axes, loads, ft, label_ax=axes[3] if load_cols else ax_y, unit=d_unit or "")
    names = getattr(first, "names", None) or {}
    y_name, u_name = names.get("y", "y"), names.get("u", "u")
    ax_y.set_ylabel(_with_unit(f"tracked output {y_name}", u_big if y_unit == "m" else ""))
    ax_y.set_title(wrap_title(title), fontsize=10)
    ax_y.legend(loc="lower right" if inset is not None else "best", fontsize=8)
    ax_e.set_yscale("log")
    ax_e.set_ylim(max(floor, e_low) / 3, e_max * 4)
    ax_e.yaxis.set_major_locator(LogLocator(base=10, numticks=6))
    ax_e.yaxis.set_major_formatter(EngFormatter(unit=y_unit or "", places=0))
    ax_e.yaxis.set_minor_formatter(NullFormatter())
    ax_e.set_ylabel("|y - r|, log scale")
    ax_e.set_title("tracking error |y - r| (values below 1e-9 of the step drawn at that floor); "
                   "written: steady-state error r - y, mean over the last 10 % of each segment (bars)",
                   fontsize=8)
    ax_u.set_ylabel(_with_unit(f"command {u_name}", u_unit))
    if y_unit != "m":                   # not a length: SI prefixes on the declared unit
        ax_y.yaxis.set_major_formatter(EngFormatter(unit=y_unit or ""))
    axes[-1].set_xlabel(f"time ({tu})")
    axes[-1].set_xlim(t0 * ft, t1 * ft)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if inset is not None:
        for ax in (zoom_y, zoom_u):
            ax.set_xlim(inset[0] * ft, inset[1] * ft)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            ax.set_facecolor("white")
        for ax in (zoom_y, zoom_u):
            ax.text(0.98, 0.04 if ax is zoom_y else 0.92, f"zoom: {inset[0] * ft:g} to "
                    f"{inset[1] * ft:g} {tu}", transform=ax.transAxes, ha="right",
                    va="bottom" if ax is zoom_y else "top", fontsize=7, color="0.3")
        window = (t_first >= inset[0] - 1e-12) & (t_first <= inset[1] + 1e-12)
        lo = min(float(np.min(_column(res, "loop.u")[window])) for _, res in runs)
        hi = max(float(np.max(_column(res, "loop.u")[window])) for _, res in runs)
        pad = 0.05 * (hi - lo or 1.0)
        zoom_u.set_ylim(lo - pad, hi + pad)
    save_figure(fig, path)
