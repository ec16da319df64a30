"""``realtime``: the controller FMU against the plant in wall-clock time at the controller's
period, with the latency it met (:mod:`multiscale_fmu.harness.runtime.realtime`)."""

import csv
import os
import platform
import sys

import numpy as np

from ..runtime.files import output_folder, write_json
from ..runtime.master import RunError
from ..runtime.realtime import PERCENTILES, Config, empty_loop
from ..runtime import interrupts
from ..runtime.interrupts import Interrupted
from ..runtime.scenario import MODES, scenario_paths, simulate
from .checks import check_out, check_step
from .options import UsageError, count, number, scenario_options
from .output import write_run
from .record import add_record_option
from .step import step_scenario

__all__ = ["add_parsers"]


def add_parsers(add):
    r = add("realtime", help="the closed loop in wall-clock time at the controller's period: "
                             "wake-up latency, the controller's time, overruns")
    r.add_argument("--mode", choices=tuple(MODES), default="multiscale",
                   help="controller mode (default multiscale)")
    scenario_options(r, required=False)
    r.add_argument("--period-us", type=number("positive"), default=None, metavar="US",
                   help="the wall-clock period (default: the communication step, 200 us: real time)")
    r.add_argument("--busy-us", type=number("nonnegative"), default=0.0, metavar="US",
                   help="busy-wait the last US microseconds before each deadline (default 0: sleep)")
    r.add_argument("--priority", type=count(0), default=80,
                   help="ask for SCHED_FIFO at this priority (default 80; 0: do not ask)")
    r.add_argument("--cpu", type=count(0), default=None,
                   help="pin the loop to this CPU (the plant's process goes to another)")
    r.add_argument("--plant-cpu", type=count(0), default=None,
                   help="pin the plant's process to this CPU (default: another than --cpu's; the "
                        "same CPU spares a wake-up across CPUs each cycle)")
    r.add_argument("--no-mlock", action="store_true", help="do not ask for mlockall")
    r.add_argument("--same-process", action="store_true",
                   help="step the plant in the controller's process (default: a process of its own, "
                        "exchanging u and y through shared memory)")
    r.add_argument("--floor-seconds", type=number("nonnegative"), default=None, metavar="S",
                   help="first run the same loop without FMUs for S seconds, the machine's latency "
                        "floor (default: as long as the run, at most 10 s; 0: not)")
    r.add_argument("--fail-on-overrun", action="store_true",
                   help="exit with status 1 if a command was late")
    r.add_argument("--out", required=True, help="output folder")
    add_record_option(r)
    r.set_defaults(run=run)


def _config(args, h):
    period = (args.period_us * 1e-6) if args.period_us else h
    if args.busy_us * 1e-6 >= period:
        raise UsageError(f"argument --busy-us: must be shorter than the period ({period * 1e6:g} us)")
    for option, cpu in (("--cpu", args.cpu), ("--plant-cpu", args.plant_cpu)):
        if cpu is not None and cpu >= (os.cpu_count() or 1):
            raise UsageError(f"argument {option}: this machine has CPUs 0..{(os.cpu_count() or 1) - 1}")
    if args.plant_cpu is not None and args.same_process:
        raise UsageError("argument --plant-cpu: the plant runs in this process (--same-process)")
    return Config(period_s=period, busy_s=args.busy_us * 1e-6, plant_process=not args.same_process,
                  fifo_priority=args.priority, cpu=args.cpu, lock_memory=not args.no_mlock,
                  plant_cpu=args.plant_cpu)


def _machine():
    kernel = platform.release()
    rt = os.path.exists("/sys/kernel/realtime") or "PREEMPT_RT" in platform.version()
    return {"kernel": kernel, "preempt_rt": bool(rt), "cpus": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0], "python": platform.python_version()}


def _write_timing(path, timing):
    n = timing.cycles
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["cycle", "latency_us", "controller_us", "end_us", "overrun"])
        for k in range(n):
            w.writerow([k, timing.latency_ns[k] / 1e3, timing.compute_ns[k] / 1e3,
                        timing.end_ns[k] / 1e3, int(timing.held[k])])


def _plot(path, timing, floor, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    period = timing.period_ns / 1e3
    for ax, (name, values, label) in zip(axes, (
            ("wake-up latency", timing.latency_ns, "wake - deadline (us)"),
            ("controller (set, doStep, get)", timing.compute_ns, "time (us)"),
            ("cycle end after its deadline", timing.end_ns, "end - deadline (us)"))):
        v = np.asarray(values[:timing.cycles], dtype=float) / 1e3
        top = max(1.0, float(np.max(v)) if v.size else 1.0)
        bins = np.linspace(0.0, top * 1.02, 120)
        if name == "wake-up latency" and floor is not None and floor.cycles:
            f = np.asarray(floor.latency_ns[:floor.cycles], dtype=float) / 1e3
            bins = np.linspace(0.0, max(top, float(np.max(f))) * 1.02, 120)
            ax.hist(f, bins=bins, color="0.6", alpha=0.7, label=f"empty loop ({floor.cycles} cycles)")
        ax.hist(v, bins=bins, alpha=0.8, label=f"FMU loop ({timing.cycles} cycles)")
        if name == "cycle end after its deadline":
            ax.axvline(period, color="r", lw=1, label=f"the next deadline ({period:g} us)")
        ax.set_yscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("cycles")
        ax.set_title(name)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _percentile_table(rows):
    keys = [f"p{p:g}" if p < 100 else "max" for p in PERCENTILES]
    head = f"{'(us)':<44}" + "".join(f"{k:>10}" for k in keys)
    lines = [head, "-" * len(head)]
    for label, values in rows:
        lines.append(f"{label:<44}" + "".join(f"{values.get(k, float('nan')):>10.1f}" for k in keys))
    return "\n".join(lines)


def run(args):
    params = check_step(args, with_out=False)
    sc = step_scenario(args, params)
    if sc.drive != "cs":
        raise UsageError("argument --drive: realtime steps the compiled loop, which ticks an FMI 3.0 "
                         "controller's clock inside fmi3DoStep: use --drive cs")
    config = _config(args, sc.h)
    paths = scenario_paths(sc, args.fmus)
    check_out(args.out)
    floor_s = min(sc.duration, 10.0) if args.floor_seconds is None else args.floor_seconds
    manifest = args.manifest
    with output_folder(args.out, manifest=manifest) as out:
        floor = None
        if floor_s > 0:
            print(f"realtime: the empty loop (no FMU) for {floor_s:g} s ...", file=sys.stderr, flush=True)
            floor = empty_loop(config, int(round(floor_s / config.period_s)))
            interrupts.check(" in the empty loop")
        print(f"realtime: {sc.duration:g} s of closed loop at a {config.period_s * 1e6:g}-us period, "
              f"the plant {'in its own process' if config.plant_process else 'in this process'} ...",
              file=sys.stderr, flush=True)
        try:
            result = simulate(sc, args.fmus, realtime=config)
        except (RunError, Interrupted) as exc:
            if exc.partial is not None:
                why = "an interruption" if isinstance(exc, Interrupted) else "a failure"
                write_run(out, exc.partial, sc, note=f" (stopped by {why})", failure=str(exc),
                          manifest=manifest, fmus=paths)
                if getattr(exc.partial, "timing", None) is not None:
                    _write_timing(out / "timing.csv", exc.partial.timing)
            raise
        timing = result.timing
        metrics = write_run(out, result, sc, manifest=manifest, fmus=paths)
        offline = simulate(sc, args.fmus)
        equal = all(np.array_equal(offline[c], result[c]) for c in offline.columns)
        granted = timing.granted
        report = {"scenario": {"mode": sc.mode, "flavour": sc.flavour, "duration_s": sc.duration,
                               "h_s": sc.h},
                  "period_us": config.period_s * 1e6, "busy_us": config.busy_s * 1e6,
                  "plant": "own process" if config.plant_process else "same process",
                  "cpu": config.cpu, "plant_cpu": config.plant_cpu,
                  "granted": granted, "machine": _machine(),
                  "loop": timing.summary(), "floor": floor.summary() if floor else None,
                  "status": metrics["status"], "equals_offline_run": bool(equal),
                  "overrun_policy": "a command not ready by the next deadline: the plant keeps the "
                                    "last command delivered on time for that period; deadlines "
                                    "never move"}
        write_json(out / "realtime.json", report)
        _write_timing(out / "timing.csv", timing)
        title = (f"{sc.flavour} FMUs, {sc.mode}, {timing.cycles} cycles at {config.period_s * 1e6:g} us, "
                 f"plant {'in its own process' if config.plant_process else 'in the same process'}; "
                 f"{timing.overruns} overruns; " + ", ".join(f"{k} {v}" for k, v in granted.items()))
        _plot(out / "latency.png", timing, floor, title)
    print("realtime: " + "; ".join(f"{k}: {v}" for k, v in granted.items()) if granted else
          "realtime: asked for no privileges")
    rows = []
    if floor is not None:
        rows.append(("empty loop: wake-up latency", floor.summary()["latency_us"]))
    s = timing.summary()
    rows += [("FMU loop: wake-up latency", s["latency_us"]),
             ("FMU loop: controller (set, doStep, get)", s["compute_us"]),
             ("FMU loop: cycle end after its deadline", s["end_us"])]
    print(_percentile_table(rows))
    print(f"\ncycles {timing.cycles}, overruns {timing.overruns} (a command later than the next "
          f"deadline: the plant kept the last one), wake-ups later than a whole period "
          f"{s['late_wakeups_over_a_period']}")
    print(f"the trajectory {'equals' if equal else 'differs from'} the offline step run "
          f"{'bit for bit' if equal else '(overruns held commands)' if timing.overruns else ''}".rstrip())
    print(f"status: {metrics['status']}")
    print(f"wrote {args.out}/realtime.json, timing.csv, latency.png, result.csv, metrics.json, "
          "response.png, manifest.json")
    if args.fail_on_overrun and timing.overruns:
        return 1
    return 0
