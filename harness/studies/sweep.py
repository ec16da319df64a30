"""Many co-simulations of the FMUs on Dask: ``multiscale-fmu sweep``.

A sweep is a list of runs, each a ``step`` scenario (mode, setpoint, loads,
noise) with some FMU parameters changed:

* ``--vary INSTANCE.NAME=V1,V2,...``: a grid, the runs are the product of all
  ``--vary`` options (a value ``x0.9`` is 0.9 times the parameter's start value);
* ``--monte-carlo N --spread INSTANCE.NAME=10%`` (uniform within +-10 % of the
  start value) or ``=normal:5%`` (normal, sigma 5 %), seeded by ``--seed``:
  N draws, each with its own noise seed;
* every run for every ``--mode``.

Each run is one task on a Dask cluster: a LocalCluster on this machine
(``--workers N``, default the number of cores) or an existing one
(``--scheduler ADDRESS``). A run computes exactly what ``step`` computes with
the same parameters (:func:`run_one` builds the same Scenario and calls the
same functions), and its row of ``DIR/runs.csv``: its parameters, the metrics
of ``step``, a status (``ok``, or the findings of
:mod:`~multiscale_fmu.harness.runtime.status`: ``unstable``, ``at stop``, ``saturated``,
``not settled``, ``hit stop``; or ``failed: <reason>``) and its wall time. Rows are appended as runs finish; a rerun into the same folder skips the
runs already there (by their key). A failed run is recorded, never fatal.

``unstable`` also when an FMU refused a step because a state or the command became
non-finite. Non-finite metrics are written as ``inf`` (a settling time that never came)
and ``nan`` (none defined), never as empty cells, and the percentiles keep them.
"""

import atexit
import csv
import functools
import hashlib
import io
import itertools
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..runtime.interrupts import Interrupted, children_ignore_sigint
from ..runtime.progress import Progress

__all__ = ["RunSpec", "grid_runs", "monte_carlo_runs", "run_one", "run_batch", "run_sweep", "robustness_runs",
           "METRICS", "read_runs", "local_cluster"]

METRICS = ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_m", "u_peak")
LOAD_METRICS = ("peak_deviation_m", "iae_m_s", "recovery_time_s")


@dataclass
class RunSpec:
    """One run: a scenario (the keyword arguments of :class:`~.scenario.Scenario`, JSON-able)
    and what it is in the sweep (the varied parameters, by ``instance.name``)."""

    scenario: dict
    varied: dict = field(default_factory=dict)

    @functools.cached_property
    def key(self):
        """The run's identity in runs.csv: a hash of its scenario, made on first use (and
        carried to the worker with the spec), so the scenario is not to change after."""
        text = json.dumps(self.scenario, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


def _value(base, text, where, kind="Real"):
    """``1.5`` or ``x0.9`` (relative to ``base``) for a Real; a whole number for an Integer or
    an Enumeration, ``true``/``false``/``1``/``0`` for a Boolean, as ``--param`` takes them."""
    text = text.strip()
    if kind in ("Integer", "Enumeration"):
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"{where}: an {kind}: expected a whole number, got {text!r}") from None
    if kind == "Boolean":
        if text.lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"{where}: a Boolean: expected true, false, 1 or 0, got {text!r}")
        return text.lower() in ("true", "1")
    try:
        value = float(base) * float(text[1:]) if text.startswith("x") else float(text)
    except ValueError:
        raise ValueError(f"{where}: expected a number or xFACTOR, got {text!r}") from None
    if text.startswith("x") and float(base) == 0.0:
        # xF of a start of 0 is 0 whatever F (a limit's 0: no limit): every such run the same
        raise ValueError(f"{where}: {text!r} scales the start value, which is 0 (a limit's 0: no "
                         "limit): give the values themselves")
    if not math.isfinite(value):
        raise ValueError(f"{where}: expected a finite value, got {text!r}")
    return value


def _with(scenario, params):
    out = json.loads(json.dumps(scenario))
    for target, value in params.items():
        inst, name = target.split(".", 1)
        out.setdefault(inst, {})[name] = value
    return out


def grid_runs(scenario, modes, vary, starts, kinds=None):
    """The product of the ``vary`` lists ``{"controller.q_int": ["1e8", "x10"]}`` for each mode.

    ``starts``: the parameters' start values by ``instance.name`` (for ``xFACTOR``);
    ``kinds``: their FMI types (default Real). A value given twice (``x1,1`` where the start
    is 1) is refused: two rows with one key would be one run.
    """
    names = list(vary)
    kinds = kinds or {}
    values = [[_value(starts[n], v, f"--vary {n}", kinds.get(n, "Real")) for v in vary[n]]
              for n in names]
    for n, vs in zip(names, values):
        twice = sorted({v for v in vs if vs.count(v) > 1})
        if twice:
            raise ValueError(f"--vary {n}: the value {twice[0]:g} is given twice ({','.join(vary[n])})")
    runs = []
    for mode in modes:
        for combo in itertools.product(*values) if names else [()]:
            params = dict(zip(names, combo))
            runs.append(RunSpec(_with(dict(scenario, mode=mode), params), params))
    return runs


def monte_carlo_runs(scenario, modes, spread, starts, n, seed):
    """``n`` seeded draws of the ``spread`` parameters ``{"plant.a21": ("uniform", 0.1)}``, each
    with its own noise seed; the same draws for every mode."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    draws = []
    for i in range(n):
        params = {}
        for name, (kind, width) in spread.items():
            factor = (1.0 + rng.uniform(-width, width)) if kind == "uniform" else (1.0 + width * rng.standard_normal())
            params[name] = float(starts[name]) * factor
        draws.append((params, int(seed) * 1_000_003 + i))
    return [RunSpec(_with(dict(scenario, mode=mode, seed=noise_seed), params), dict(params, seed=noise_seed))
            for mode in modes for params, noise_seed in draws]


def robustness_runs(n=10_000, seed=0, flavour="python"):
    """The preset: n plants with a11, a21 and b2 each within +-20 % (uniform) and a noise seed
    each, for modes 0-3: a 1-mm step held 0.3 s, 2.5 nm position noise."""
    from ..runtime.scenario import MODES

    from ...interface.parameters import PLANT_DEFAULTS

    scenario = dict(amplitude=1e-3, duration=0.3, noise_pos=2.5e-9, flavour=flavour)
    spread = {f"plant.{p}": ("uniform", 0.2) for p in ("a11", "a21", "b2")}
    starts = {f"plant.{k}": v for k, v in PLANT_DEFAULTS.items()}
    return monte_carlo_runs(scenario, list(MODES), spread, starts, n, seed)


def completed(row):
    """A run that ended with a record to measure (not failed, not unstable): its metrics count
    in the percentiles, a settling time that never came as ``inf`` (longer than the run)."""
    status = str(row["status"])
    return not status.startswith("failed") and "unstable" not in status


def run_one(spec, fmu_dir, session=None):
    """One run, as ``step`` does it: its row (parameters, metrics, status, wall time).
    ``session``: a :class:`~.runtime.session.Session` whose instances the run reuses."""
    from ..runtime.master import RunError
    from ..runtime.scenario import Scenario, segment_metrics, simulate, window_metrics
    from ..runtime.status import run_status, status_text

    t0 = time.perf_counter()
    row = {"key": spec.key, "mode": spec.scenario.get("mode")}
    row.update({k: v for k, v in spec.varied.items()})
    try:
        kw = dict(spec.scenario)
        kw["loads"] = [tuple(x) for x in kw.get("loads", [])]
        kw["setpoints"] = [tuple(x) for x in kw.get("setpoints", [])]
        if kw.get("band_load") is not None:
            kw["band_load"] = tuple(kw["band_load"])
        if "noise" in kw:
            kw["noise"] = {int(k): v for k, v in kw["noise"].items()}
        sc = Scenario(**kw)
        result = simulate(sc, fmu_dir, session=session)
        metrics = window_metrics(sc, result)
        row.update(metrics)
        row["status"] = status_text(run_status(sc, result, metrics, segment_metrics(sc, result)))
    except RunError as exc:
        text = str(exc)
        row["status"] = ("unstable" if "is not finite" in text else
                         "failed: " + text.replace("\n", " ")[:300])
    except Exception as exc:  # noqa: BLE001 (a failed run is recorded, never fatal)
        row["status"] = f"failed: {type(exc).__name__}: {exc}".replace("\n", " ")[:300]
    row["wall_s"] = time.perf_counter() - t0
    return row


#: The session of this process's runs (a worker's), by whether it keeps instances; its kept
#: instances are freed when the process exits.
_SESSIONS = {}


@atexit.register
def _close_sessions():
    for session in _SESSIONS.values():
        session.close()
    _SESSIONS.clear()


def run_batch(specs, fmu_dir, fresh=False):
    """Several runs in one task (fewer, longer tasks: less work for the scheduler), in this
    process's :class:`~.runtime.session.Session`: the FMUs' instances reset and reused from
    run to run and task to task (``fresh``: every run instantiates its own)."""
    from ..runtime.session import Session

    session = _SESSIONS.get(fresh)
    if session is None:
        session = _SESSIONS[fresh] = Session(keep=not fresh)
    return [run_one(spec, fmu_dir, session) for spec in specs]


def batches(specs, workers):
    """Specs in batches: about 8 tasks per worker, at most 128 runs each (a task costs the
    scheduler about as much as a few runs of 0.3 s cost a worker)."""
    size = max(1, min(128, len(specs) // (8 * max(1, workers))))
    return [specs[i:i + size] for i in range(0, len(specs), size)]


def read_runs(path):
    """The rows of a runs.csv (numbers as floats, NaN for empty)."""
    if not Path(path).is_file():
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for k, v in row.items():
            if k in ("key", "mode", "status"):
                continue
            try:
                row[k] = float(v) if v != "" else float("nan")
            except ValueError:
                pass
    return rows


class _Writer:
    """runs.csv, appended a task's rows at a time; the header (a sweep's columns) written first."""

    def __init__(self, path, columns):
        self.path, self.columns = Path(path), columns
        new = not self.path.is_file()
        if not new:
            with open(self.path, newline="") as f:
                header = next(csv.reader(f), None)
            if header and header != columns:
                raise ValueError(f"{self.path}: written by a different sweep (its columns differ); "
                                 "use another --out")
            new = not header
        self.file = open(self.path, "a", newline="")
        self.writer = csv.writer(self.file)
        if new:
            self.writer.writerow(columns)

    def write(self, text):
        """Append a task's rows (:func:`csv_rows`) and flush: what a crash would lose is the
        runs in flight."""
        self.file.write(text)
        self.file.flush()

    def close(self):
        self.file.close()


def csv_rows(rows, columns):
    """Rows as runs.csv's lines in ``columns``' order (floats to 17 digits: exact)."""
    out = io.StringIO()
    writer = csv.writer(out)
    for row in rows:
        writer.writerow([_cell(row.get(c, "")) for c in columns])
    return out.getvalue()


def _cell(value):
    return f"{value:.17g}" if isinstance(value, float) else value


def sweep_task(specs, fmu_dir, fresh, columns):
    """A sweep's task on a worker: :func:`run_batch`, its rows as runs.csv's text (made here,
    so the client only appends it), their count and how many failed."""
    rows = run_batch(specs, fmu_dir, fresh)
    return (csv_rows(rows, columns), len(rows),
            sum(str(row["status"]).startswith("failed") for row in rows))


def columns_of(specs, loads):
    varied = []
    for s in specs:
        for k in s.varied:
            if k not in varied:
                varied.append(k)
    load_cols = [f"load{i + 1}_{m}" for i in range(loads) for m in LOAD_METRICS]
    return ["key", "mode"] + varied + list(METRICS) + load_cols + ["status", "wall_s"]


def local_cluster(workers, **kwargs):
    """A Dask LocalCluster of ``workers`` processes, one thread each, for runs of this package.

    Its workers start without Dask's ``MALLOC_TRIM_THRESHOLD_`` (unless this process's
    environment sets it): glibc then keeps its dynamic mmap threshold, and a run's record
    (some 250 kB) is taken from the heap instead of a fresh mmap, whose 60 page faults made
    every run 25 % slower (measured: 1.05 -> 1.31 ms a run)."""
    import dask
    from dask.distributed import LocalCluster

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=":0", **kwargs)


def run_sweep(specs, fmu_dir, out, workers=None, scheduler=None, progress=True, fresh=False):
    """Run the specs on Dask into ``out/runs.csv`` (skipping those already there); return all rows.

    ``scheduler``: the address of an existing cluster; else a LocalCluster of
    ``workers`` processes (default: the number of cores), one thread each. ``fresh``: every
    run instantiates its FMUs (else each worker resets and reuses them: :func:`run_batch`).
    """
    from dask.distributed import Client, as_completed

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "runs.csv"
    done = {row["key"] for row in read_runs(path)}
    todo = [s for s in specs if s.key not in done]
    loads = max((len(s.scenario.get("loads", [])) for s in specs), default=0)
    columns = columns_of(specs, loads)
    writer = _Writer(path, columns)
    fmu_dir = str(Path(fmu_dir).resolve())
    cluster = None
    try:
        if todo:
            if scheduler:
                client = Client(scheduler)
            else:
                # the workers never see SIGINT (a Ctrl-C reaches the whole process group: this
                # process ends the sweep and closes them) and log nothing below critical
                with children_ignore_sigint():
                    cluster = local_cluster(workers or os.cpu_count() or 1,
                                            silence_logs=logging.CRITICAL)
                    client = Client(cluster)
            try:
                # a window of tasks in flight, topped up as they finish: the scheduler never
                # holds the whole sweep, and rows are written as they come
                n_workers = max(1, len(client.scheduler_info().get("workers", {})) or 1)
                pending = iter(batches(todo, n_workers))
                running = as_completed([client.submit(sweep_task, batch, fmu_dir, fresh, columns,
                                                      pure=False)
                                        for batch in itertools.islice(pending, 4 * n_workers)])
                count, failed = 0, 0
                bar = Progress("sweep", len(todo), "runs",
                               extra=lambda: f", {failed} failed") if progress else None
                try:
                    for future in running:
                        text, done, failures = future.result()
                        writer.write(text)
                        count += done
                        failed += failures
                        batch = next(pending, None)
                        if batch is not None:
                            running.add(client.submit(sweep_task, batch, fmu_dir, fresh, columns,
                                                      pure=False))
                        if bar is not None:
                            bar(count)
                except Interrupted as exc:
                    raise Interrupted(exc.signum, f" after {count} of {len(todo)} runs (written to "
                                      f"{path}: a rerun into {out} resumes)", partial=count) from None
                finally:
                    if bar is not None:
                        bar.close()
            finally:
                client.close()
    finally:
        writer.close()
        if cluster is not None:
            cluster.close()
    return read_runs(path)


def percentiles(rows, metric, mode):
    """(50, 90, 99, max) of a metric over a mode's :func:`completed` runs, and the fraction
    unstable. Each percentile is a value of a run (the inverted-CDF rule), so a settling time
    that never came (``inf``) counts as longer than every other, never as missing."""
    mine = [r for r in rows if r["mode"] == mode]
    values = np.array([r[metric] for r in mine if completed(r)], dtype=float)
    values = values[~np.isnan(values)]
    unstable = sum("unstable" in str(r["status"]) for r in mine) / max(len(mine), 1)
    if values.size == 0:
        return [float("nan")] * 4, unstable
    return [float(np.percentile(values, q, method="inverted_cdf")) for q in (50, 90, 99)] + \
        [float(values.max())], unstable


def status_counts(rows, mode):
    """``{finding: runs}`` of a mode: ok, each finding of :mod:`.status`, failed."""
    from ..runtime.status import FINDINGS

    mine = [str(r["status"]) for r in rows if r["mode"] == mode]
    counts = {"ok": sum(s == "ok" for s in mine)}
    for finding in FINDINGS:
        counts[finding] = sum(finding in s.split(", ") for s in mine)
    counts["failed"] = sum(s.startswith("failed") for s in mine)
    return counts


def _ms(v):
    return f"{v * 1e3:.1f}" if math.isfinite(v) else ("never" if v > 0 else "nan")


def summary_table(rows):
    """Markdown: per mode the runs and their statuses, and percentiles of overshoot and settling
    over the runs that completed (a run that never settled counts, as "never")."""
    from ..runtime.status import FINDINGS

    modes = [m for m in ("conventional", "multiscale", "switching", "reset") if any(r["mode"] == m for r in rows)]
    heads = ["ok", *FINDINGS, "failed"]
    lines = ["| mode | runs | " + " | ".join(heads) + " | overshoot % p50 / p90 / p99 / max | "
             "settling ms p50 / p90 / p99 / max |",
             "|---|---|" + "---|" * len(heads) + "---|---|"]
    for mode in modes:
        n = sum(r["mode"] == mode for r in rows)
        counts = status_counts(rows, mode)
        ov, _ = percentiles(rows, "overshoot_pct", mode)
        st, _ = percentiles(rows, "settling_time_s", mode)
        lines.append(f"| {mode} | {n} | " + " | ".join(str(counts[h]) for h in heads) + " | "
                     + " / ".join(f"{v:.2f}" for v in ov) + " | "
                     + " / ".join(_ms(v) for v in st) + " |")
    return "\n".join(lines) + "\n\nStatuses: a run counts under each of its findings (one run can be " \
        "at a stop and not settled); percentiles over the runs neither failed nor unstable; " \
        "\"never\": a settling time longer than the run.\n"


def figures(out, rows, varied, grid=None):
    """Histograms per metric and mode, metric against each varied parameter, and for a
    two-parameter grid the stable region and the overshoot per mode. PNG + the CSV drawn."""
    from ..runtime.files import write_columns
    from .plots import plt

    out = Path(out)
    modes = [m for m in ("conventional", "multiscale", "switching", "reset") if any(r["mode"] == m for r in rows)]
    ok = [r for r in rows if completed(r)]
    for metric in METRICS:
        fig, ax = plt.subplots(figsize=(7, 4))
        for mode in modes:
            v = np.array([r[metric] for r in ok if r["mode"] == mode], dtype=float)
            never = int(np.count_nonzero(np.isinf(v)))
            v = v[np.isfinite(v)]
            label = f"{mode} ({v.size} runs" + (f"; {never} never, not drawn" if never else "") + ")"
            if v.size:
                ax.hist(v, bins=40, histtype="step", lw=1.4, label=label)
            elif never:
                ax.plot([], [], label=label)
        ax.set_xlabel(metric)
        ax.set_ylabel("runs")
        ax.set_title(f"{metric}: distribution over the sweep, per mode", fontsize=10)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"hist_{metric}.png", dpi=110)
        plt.close(fig)
    for name in varied:
        if name == "seed":
            continue
        for metric in ("overshoot_pct", "settling_time_s"):
            fig, ax = plt.subplots(figsize=(7, 4))
            tops = []
            for i, mode in enumerate(modes):
                pts = [(r[name], r[metric]) for r in ok if r["mode"] == mode and name in r]
                if pts:
                    x, y = np.array(pts, dtype=float).T
                    ax.plot(x[np.isfinite(y)], y[np.isfinite(y)], ".", ms=3, alpha=0.6,
                            color=f"C{i}", label=mode)
                    tops.append((x[np.isinf(y)], f"C{i}", mode))
            finite = [r[metric] for r in ok if math.isfinite(r[metric])]
            top = max(finite, default=1.0)
            for x, colour, mode in tops:       # never settled: a marker on the top edge
                if x.size:
                    ax.plot(x, np.full(x.size, top * 1.05 if top > 0 else 1.0), "^", ms=5,
                            color=colour, label=f"{mode}: never ({x.size} runs)")
            ax.set_xlabel(name)
            ax.set_ylabel(metric)
            ax.set_title(f"{metric} against {name} (runs neither failed nor unstable)", fontsize=10)
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8, markerscale=3)
            fig.tight_layout()
            fig.savefig(out / f"{metric}_vs_{name}.png", dpi=110)
            plt.close(fig)
    if grid and len(grid) == 2:
        a, b = grid
        xs = sorted({r[a] for r in rows if a in r})
        ys = sorted({r[b] for r in rows if b in r})
        fig, axes = plt.subplots(2, len(modes), figsize=(3.6 * len(modes), 6.4), squeeze=False)
        cols = {"a": [], "b": [], "mode": [], "stable": [], "overshoot_pct": []}
        for j, mode in enumerate(modes):
            S = np.full((len(ys), len(xs)), np.nan)
            O = np.full((len(ys), len(xs)), np.nan)
            for r in rows:
                if r["mode"] != mode:
                    continue
                iy, ix = ys.index(r[b]), xs.index(r[a])
                S[iy, ix] = 1.0 if completed(r) else 0.0
                O[iy, ix] = r["overshoot_pct"] if completed(r) else np.nan
                cols["a"].append(r[a]); cols["b"].append(r[b]); cols["mode"].append(list(modes).index(mode))
                cols["stable"].append(S[iy, ix]); cols["overshoot_pct"].append(O[iy, ix])
            ext = dict(origin="lower", aspect="auto")
            axes[0, j].imshow(S, cmap="RdYlGn", vmin=0, vmax=1, **ext)
            im = axes[1, j].imshow(O, cmap="viridis", **ext)
            fig.colorbar(im, ax=axes[1, j], label="overshoot %")
            for ax in axes[:, j]:
                ax.set_xticks(range(len(xs)), [f"{x:.3g}" for x in xs], rotation=45, fontsize=7)
                ax.set_yticks(range(len(ys)), [f"{y:.3g}" for y in ys], fontsize=7)
                ax.set_xlabel(a, fontsize=8)
            axes[0, j].set_title(f"{mode}: stable (green)", fontsize=9)
            axes[1, j].set_title(f"{mode}: overshoot", fontsize=9)
            axes[0, j].set_ylabel(b, fontsize=8)
            axes[1, j].set_ylabel(b, fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "grid_map.png", dpi=110)
        plt.close(fig)
        write_columns(out / "grid_map.csv", {k: np.array(v, dtype=float) for k, v in cols.items()})
