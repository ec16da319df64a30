"""What a run writes and prints: ``result.csv``, ``metrics.json``, ``response.png`` and the
table of metrics per setpoint segment and load event."""


from ..runtime.files import write_json, write_table
from ..runtime.interrupts import Interrupted
from ..runtime.master import RunError
from ..runtime.scenario import segment_metrics, simulate, window_metrics

__all__ = ["title", "write_run", "run_into", "table", "METRIC_KEYS", "LOAD_KEYS"]

METRIC_KEYS = ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_m", "u_peak")
LOAD_KEYS = ("peak_deviation_m", "iae_m_s", "recovery_time_s")


def title(sc, units):
    """The scenario in words, in the declared units of the stepped output and the load."""
    from ..studies.plots import eng

    y, d = units.get("y", ""), units.get("d", "")
    what = f"{eng(sc.amplitude, y)} step at {sc.step_time:g} s"
    if sc.setpoints:
        what = "step sequence " + ", ".join([f"{eng(sc.amplitude, y)} at {sc.step_time:g} s"] +
                                              [f"{eng(v, y)} at {t:g} s" for t, v in sorted(sc.setpoints)])
    loads = ", ".join(f"load {eng(v, d)} at {t:g} s" for t, v in sc.loads)
    return f"{sc.label()}: {what}" + (f", {loads}" if loads else "") + f" ({sc.order})"


def write_run(out, result, sc, write_csv=True, note=""):
    """result.csv, metrics.json and response.png of one run; returns the metrics."""
    from ..studies.plots import SCALAR_UNITS, plot_responses

    if write_csv:
        write_table(out / "result.csv", result.table)
    metrics = window_metrics(sc, result) if len(result.table) > 1 else {}
    if len(result.table) > 1:
        metrics["segments"] = [{"event": label, **m} for label, m in segment_metrics(sc, result)]
    write_json(out / "metrics.json", metrics)
    if len(result.table) > 1:
        heading = title(sc, getattr(result, "units", None) or SCALAR_UNITS) + note
        plot_responses(out / "response.png", [(sc.label(), result)], sc.amplitude, heading, sc.loads)
    return metrics


def run_into(sc, fmu_dir, out, every=1, stream=False):
    """Simulate into ``out``; on failure write the partial result, then re-raise."""
    path = out / "result.csv" if stream else None
    try:
        result = simulate(sc, fmu_dir, progress=True, every=every, stream=path)
    except (RunError, Interrupted) as exc:
        if exc.partial is not None:
            why = "an interruption" if isinstance(exc, Interrupted) else "a failure"
            write_run(out, exc.partial, sc, write_csv=not stream, note=f" (stopped by {why})")
        raise
    return result, write_run(out, result, sc, write_csv=not stream)


def table(rows, keys=METRIC_KEYS):
    width = max([40] + [len(label) + 2 for label, _ in rows])
    head = f"{'run':<{width}}" + "".join(f"{k:>22}" for k in keys)
    lines = [head, "-" * len(head)]
    for label, m in rows:
        lines.append(f"{label:<{width}}" + "".join(
            f"{m[k]:>22.6g}" if isinstance(m.get(k), float) else f"{'-':>22}" for k in keys))
    return "\n".join(lines)
