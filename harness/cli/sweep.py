"""``sweep``: many runs on Dask: grids, Monte-Carlo spreads, the robustness preset."""

import difflib
import math
import re
import sys
import time
from pathlib import Path

from ..runtime.files import write_json
from ..runtime.fmu import model_description
from ..runtime.interrupts import Interrupted
from ..runtime.manifest import start_values
from ..runtime.scenario import MODES
from .checks import OPTION_PARAMETERS, check_step, fmus
from .options import UsageError, count, scenario_options
from .record import add_record_option

__all__ = ["add_parsers"]


def add_parsers(add):
    sw = add("sweep", help="many runs on Dask: grids, Monte-Carlo spreads, the robustness preset")
    sw.add_argument("--mode", choices=tuple(MODES), action="append", help="controller mode (repeatable; "
                    "default all four)")
    scenario_options(sw, required=False)
    sw.add_argument("--vary", action="append", default=[], metavar="INSTANCE.NAME=V1,V2,...",
                    help="a grid of values (xF: F times the start value); the runs are the product")
    sw.add_argument("--monte-carlo", type=count(1), metavar="N", help="N seeded draws of the --spread parameters")
    sw.add_argument("--spread", action="append", default=[], metavar="INSTANCE.NAME=10%|normal:5%",
                    help="uniform (or normal) relative spread of a parameter for --monte-carlo")
    sw.add_argument("--preset", choices=("robustness",), help="robustness: 1e4 plants, a11, a21, b2 "
                    "within +-20 %%, modes 0-3 (--monte-carlo N to change the count)")
    sw.add_argument("--workers", type=count(1), help="LocalCluster workers (default: the cores)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster, e.g. tcp://host:8786")
    sw.add_argument("--fresh", action="store_true",
                    help="instantiate the FMUs for every run (default: a worker resets and reuses "
                         "its instances, fmi2Reset, bit-equal; for FMUs whose reset you doubt)")
    sw.add_argument("--out", required=True, help="output folder (a rerun skips the runs done)")
    add_record_option(sw)
    sw.set_defaults(run=run)


def percent(text, where):
    kind, _, width = text.rpartition(":")
    kind = kind or "uniform"
    if kind not in ("uniform", "normal") or not width.endswith("%"):
        raise UsageError(f"argument --spread: {where}: expected 10% or normal:5%, got {text!r}")
    try:
        value = float(width[:-1]) / 100.0
    except ValueError:
        raise UsageError(f"argument --spread: {where}: expected 10% or normal:5%, got {text!r}") from None
    if not (math.isfinite(value) and 0 < value < (1.0 if kind == "uniform" else 0.5)):
        raise UsageError(f"argument --spread: {where}: the spread must lie in (0, 100) % (uniform) or "
                         f"(0, 50) % (normal), got {text!r}")
    return kind, value


def sweep_targets(args, paths, options, params=None, option="--vary/--spread"):
    """``{instance.name: text}`` of --vary or --spread, each a parameter of the FMUs given once
    and not also by --param or an option; the start values; and the variables."""
    out, starts, kinds = {}, {}, {}
    for text in options:
        target, sep, values = text.partition("=")
        inst, dot, name = target.partition(".")
        if not (sep and dot and values) or inst not in ("controller", "plant"):
            raise UsageError(f"argument --vary/--spread: expected controller.NAME=... or plant.NAME=..., "
                             f"got {text!r}")
        variables = {v.name: v for v in model_description(paths[inst]).modelVariables}
        var = variables.get(name)
        if var is None or var.causality != "parameter":
            close = difflib.get_close_matches(name, [n for n, v in variables.items()
                                                     if v.causality == "parameter"], n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UsageError(f"argument --vary/--spread: {inst} has no parameter {name!r}{hint}")
        if target in out:
            raise UsageError(f"argument {option}: {target} given twice: give it once, with all "
                             "its values")
        if params is not None and name in params[inst]:
            raise UsageError(f"argument {option}: {target} is also set by --param {target}: give "
                             "one of them")
        for opt, attribute, pname in OPTION_PARAMETERS:
            if inst == "controller" and name == pname:
                if pname == "mode":
                    raise UsageError(f"argument {option}: {target}: the modes of a sweep are "
                                     "chosen by --mode (repeatable), which also labels the runs")
                if getattr(args, attribute, None) is not None:
                    raise UsageError(f"argument {option}: {target} and {opt} both set the "
                                     f"controller's {pname}: give one of them")
        out[target] = values
        starts[target] = float(var.start)
        kinds[target] = var
    return out, starts, kinds


def run(args):
    from ..studies import sweep as sw

    params = check_step(args, with_out=False)
    paths, _ = fmus(args)
    modes = args.mode or list(MODES)
    scenario = dict(amplitude=args.amplitude, duration=args.duration, step_time=args.step_at,
                    q_int=args.q_int if args.q_int is not None else
                    params["controller"].get("q_int", 1e12), order=args.order, noise_pos=args.noise_pos,
                    noise_vel=args.noise_vel, loads=list(args.load), setpoints=list(args.setpoint),
                    seed=args.seed, channel=args.channel, load_channel=args.load_channel,
                    flavour=args.flavour, pair=args.pair,
                    controller=params["controller"], plant=params["plant"],
                    controller_fmu=str(args.controller) if args.controller else None,
                    plant_fmu=str(args.plant) if args.plant else None, drive=args.drive)
    if args.random_load:
        scenario["band_load"] = (args.random_load[1], args.random_load[0])
    vary, starts, kinds = sweep_targets(args, paths, args.vary, params, "--vary")
    spread, spread_starts, spread_kinds = sweep_targets(args, paths, args.spread, params, "--spread")
    both = sorted(set(vary) & set(spread))
    if both:
        raise UsageError(f"argument --vary/--spread: {both[0]} is given by both")
    for target, var in spread_kinds.items():
        if var.type != "Real":
            raise UsageError(f"argument --spread: {target} is an {var.type}: only Real "
                             "parameters can be spread (use --vary with its values)")
    starts.update(spread_starts)
    if args.preset:
        if vary or spread:
            raise UsageError("argument --preset: a preset defines its own --vary/--spread")
        specs = sw.robustness_runs(args.monte_carlo or 10_000, args.seed, args.flavour)
        for spec in specs:
            spec.scenario.update(pair=args.pair)
        grid = None
    elif args.monte_carlo:
        if vary or not spread:
            raise UsageError("argument --monte-carlo: give --spread (and no --vary)")
        spread = {k: percent(v, k) for k, v in spread.items()}
        specs = sw.monte_carlo_runs(scenario, modes, spread, starts, args.monte_carlo, args.seed)
        grid = None
    else:
        if spread:
            raise UsageError("argument --spread: needs --monte-carlo N")
        try:
            specs = sw.grid_runs(scenario, modes, {k: v.split(",") for k, v in vary.items()}, starts,
                                 {k: v.type for k, v in kinds.items()})
        except ValueError as exc:
            raise UsageError(f"argument {exc}") from None
        grid = list(vary) if len(vary) == 2 else None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"argument --out: {out} is a file, not a folder")
    if args.scheduler:
        check_scheduler(args.scheduler)
    out.mkdir(parents=True, exist_ok=True)
    manifest = args.manifest
    base = {inst: dict(start_values(p), **params[inst]) for inst, p in paths.items()}
    manifest.add_run("sweep", scenario, paths, base, "running", runs=len(specs),
                     varied=sorted({k for spec in specs for k in spec.varied}),
                     note="parameters: the FMUs' start values with --param; each run's varied "
                          "values and status are in runs.csv")
    manifest.write(out / "manifest.json")
    print(f"sweep: {len(specs)} runs ({len(modes) if not args.preset else 4} modes) into {out}")
    started = time.monotonic()
    try:
        rows = sw.run_sweep(specs, args.fmus, out, workers=args.workers, scheduler=args.scheduler,
                            fresh=args.fresh,
                            progress=True)
    except BaseException as exc:
        manifest.finish(str(exc) if isinstance(exc, Interrupted) else f"failed: {exc}")
        raise
    elapsed = time.monotonic() - started
    wanted = {s.key for s in specs}
    rows = [r for r in rows if r["key"] in wanted]
    varied = [k for k in sw.columns_of(specs, 0) if k not in ("key", "mode") and k not in sw.METRICS
              and k not in ("status", "wall_s")]
    sw.figures(out, rows, varied, grid)
    table = sw.summary_table(rows)
    (out / "summary.md").write_text(table)
    write_json(out / "sweep.json", {"runs": len(specs), "modes": modes, "vary": vary,
                                    "spread": args.spread, "preset": args.preset, "seed": args.seed})
    print(table)
    failed = sum(r["status"].startswith("failed") for r in rows)
    manifest.data["runs"][0]["status"] = "done"
    manifest.finish("ok" if not failed else f"failed: {failed} of {len(rows)} runs failed")
    print(f"wrote {out}/runs.csv ({len(rows)} runs, {failed} failed, {elapsed:.0f} s), summary.md, "
          "manifest.json and figures")
    if failed:
        first = next(r for r in rows if r["status"].startswith("failed"))
        print(f"{args.prog}: {failed} of {len(rows)} runs failed (the first: {first['status']}); "
              f"their rows are in {out}/runs.csv", file=sys.stderr)
        return 1


def check_scheduler(address, timeout=5):
    """Refuse (exit 2) a scheduler address that is malformed, does not answer within
    ``timeout`` seconds, or has no worker."""
    if not re.fullmatch(r"(tcp|tls|ucx|ws|wss)://[^\s/:]+(:\d+)?|[\w.-]+:\d+", address):
        raise UsageError(f"argument --scheduler: expected tcp://HOST:PORT (or HOST:PORT), got "
                         f"{address!r}")
    import logging

    from dask.distributed import Client

    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        try:
            client = Client(address, timeout=f"{timeout}s")
        except (OSError, TimeoutError) as exc:
            raise UsageError(f"argument --scheduler: no Dask scheduler answers at {address} within "
                             f"{timeout} s ({type(exc).__name__})") from None
        try:
            client.wait_for_workers(1, timeout=timeout)
        except (OSError, TimeoutError):
            raise UsageError(f"argument --scheduler: the scheduler at {address} has no worker "
                             f"(none joined within {timeout} s): start some with dask worker "
                             f"{address}") from None
        finally:
            client.close()
    finally:
        quiet.setLevel(level)
