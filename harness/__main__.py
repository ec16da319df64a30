"""Command line of the harness.

    python -m harness demo [--out DIR]          the README's default scenario
    python -m harness step --mode {multiscale,conventional} [--q-int Q]
        --amplitude A --duration T [--order {gauss-seidel,jacobi}]
        [--noise-pos SIGMA] [--noise-vel SIGMA] [--load N@T] [--setpoint X@T]
        [--random-load SIGMA@HZ] [--seed S] --out DIR
    python -m harness paper [--out DIR]         the paper's experiments, report.md
    python -m harness ssp FILE [--order O] [--out DIR]   run an SSP archive
    python -m harness crosscheck [--out DIR]    FMI cross-check reference results
    python -m harness bench                     per-step cost and real-time factor

A failure prints one line, ``harness: <reason>``, exits with status 1 and
still writes what was computed before it.
"""

import argparse
import numpy as np
import sys
from pathlib import Path

from .master import ORDERS, RunError
from .plots import plot_responses
from .files import write_json, write_table
from .scenario import Scenario, simulate, window_metrics
from .signals import parse_at

HERE = Path(__file__).resolve().parent.parent
DEFAULT_FMUS = HERE / "artifacts"

#: The default scenario: white noise of sigma 2.5 nm shows about 18 nm peak-to-peak
#: over its 1501 samples (the paper's positioning noise, Sec. I).
DEMO_NOISE_POS = 2.5e-9
DEMO_LOAD = (0.15, 0.2)
METRIC_KEYS = ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_m", "u_peak")


def _write(out, result, sc, title):
    """result.csv, metrics.json and response.png for one run; returns the metrics."""
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "result.csv", result.table)
    metrics = window_metrics(sc, result) if len(result.table) > 1 else {}
    write_json(out / "metrics.json", metrics)
    if len(result.table) > 1:
        plot_responses(out / "response.png", [(sc.label(), result)], sc.amplitude, title, sc.loads)
    return metrics


def _run(sc, fmu_dir, out, title):
    """Simulate and write; on failure write the partial result, then re-raise."""
    try:
        result = simulate(sc, fmu_dir, progress=sys.stderr.isatty())
    except RunError as exc:
        _write(out, exc.partial, sc, title + " (stopped by a failure)")
        raise
    return result, _write(out, result, sc, title)


def _table(rows):
    head = f"{'run':<40}" + "".join(f"{k:>22}" for k in METRIC_KEYS)
    lines = [head, "-" * len(head)]
    for label, m in rows:
        lines.append(f"{label:<40}" + "".join(f"{m.get(k, float('nan')):>22.6g}" for k in METRIC_KEYS))
    return "\n".join(lines)


def cmd_step(args):
    band = None
    if args.random_load:
        sigma, cutoff = parse_at(args.random_load)[::-1]
        band = (sigma, cutoff)
    sc = Scenario(mode=args.mode, amplitude=args.amplitude, duration=args.duration,
                  q_int=args.q_int, order=args.order, noise_pos=args.noise_pos,
                  noise_vel=args.noise_vel, loads=[parse_at(s) for s in args.load],
                  setpoints=[parse_at(s) for s in args.setpoint], band_load=band,
                  seed=args.seed, flavour=args.flavour, pair=args.pair, channel=args.channel)
    _, metrics = _run(sc, args.fmus, Path(args.out), f"{args.amplitude:g} m step, {sc.label()}, {sc.order}")
    print(_table([(sc.label(), metrics)]))
    print(f"wrote {args.out}/result.csv, metrics.json, response.png")


def cmd_demo(args):
    out = Path(args.out)
    runs, rows = [], []
    for mode in ("multiscale", "conventional"):
        sc = Scenario(mode=mode, amplitude=1e-3, duration=0.3, q_int=1e12,
                      noise_pos=DEMO_NOISE_POS, loads=[DEMO_LOAD], seed=args.seed,
                      flavour=args.flavour)
        result, metrics = _run(sc, args.fmus, out / mode, f"1-mm step, {sc.label()}")
        runs.append((sc.label(), result))
        rows.append((sc.label(), metrics))
    noise = runs[0][1]["plant.n_pos"]
    plot_responses(out / "response.png", runs, 1e-3,
                   "1-mm step, multiscale vs conventional optimal PI (q_int = 1e12), "
                   f"noise {np.ptp(noise) * 1e9:.0f} nm p-p, load step {DEMO_LOAD[1]:g} N",
                   [DEMO_LOAD])
    summary = {label.split(" ")[0]: m for label, m in rows}
    write_json(out / "metrics.json", summary)
    print(f"position noise: sigma {DEMO_NOISE_POS * 1e9:g} nm, {np.ptp(noise) * 1e9:.1f} nm "
          f"peak-to-peak; load step {DEMO_LOAD[1]:g} N at {DEMO_LOAD[0]:g} s")
    print(_table(rows))
    for label, m in rows:
        print(f"{label}: load peak deviation {m['load1_peak_deviation_m'] * 1e6:.2f} µm, "
              f"recovery to 5 % of the peak {m['load1_recovery_time_s'] * 1e3:.1f} ms")
    print(f"wrote {out}/response.png and {out}/<mode>/result.csv, metrics.json, response.png")


def cmd_paper(args):
    from .paper import run_paper
    from .report import claims

    print(f"reproducing the paper into {args.out}")
    summary = run_paper(args.fmus, args.out, only=args.only, flavour=args.flavour)
    for where, claim, paper, ours, verdict in claims(summary):
        print(f"- {where}: {claim}\n    paper: {paper}\n    ours:  {ours}\n    -> {verdict}")
    print(f"wrote {args.out}/report.md, summary.json and a PNG + CSV per experiment")


def cmd_ssp(args):
    from .ssp import run_ssp

    try:
        result = run_ssp(args.file, order=args.order, step_size=args.step, stop_time=args.stop,
                         progress=sys.stderr.isatty())
    except RunError as exc:
        if args.out:
            Path(args.out).mkdir(parents=True, exist_ok=True)
            write_table(Path(args.out) / "result.csv", exc.partial.table)
        raise
    last = result.table[-1]
    print(f"{args.file}: {len(result.table)} steps of {result.h:g} s ({result.order})")
    for name in result.columns[1:]:
        print(f"  {name:<24} {last[name]: .9g}")
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        write_table(Path(args.out) / "result.csv", result.table)
        print(f"wrote {args.out}/result.csv")


def cmd_claims(args):
    from .claims import pair_claims

    summary = pair_claims(args.fmus, args.out, pair=args.pair, flavour=args.flavour,
                          channel=args.channel, amplitude=args.amplitude, duration=args.duration,
                          load=parse_at(args.load) if args.load else None)
    c = summary["claims"]
    print(f"{summary['pair']} ({args.flavour}): step of output {args.channel} by {args.amplitude:g}")
    print(f"  eq. 18, max |xi| multiscale / conventional: {c['eq18_integral_ratio']:.2e} -> "
          f"{'holds' if c['eq18_holds'] else 'does not hold'}")
    print(f"  overshoot: multiscale {c['overshoot_pct']['multiscale']:.2f} %, conventional "
          f"{c['overshoot_pct']['conventional']:.2f} % -> "
          f"{'much less' if c['less_overshoot'] else 'not much less'}")
    print(f"  load: peak deviation {c['load_peak_deviation']:.4g}, responses differ by "
          f"{c['load_response_difference']:.1e} of it -> "
          f"{'the same rejection' if c['same_load_rejection'] else 'different'}")
    print(f"wrote {args.out}/claims.png, claims.csv, claims.json")
    if not (c["eq18_holds"] and c["less_overshoot"] and c["same_load_rejection"]):
        return 3


def cmd_crosscheck(args):
    from .crosscheck import write_cross_check

    for model, folder in write_cross_check(args.fmus, args.out).items():
        print(f"{model}: {folder}")


def cmd_bench(args):
    from .bench import bench

    bench(args.fmus, duration=args.duration, repeat=args.repeat, flavour=args.flavour, pair=args.pair)


def parser():
    p = argparse.ArgumentParser(prog="python -m harness", description=__doc__.split("\n\n")[0])
    p.add_argument("--fmus", default=str(DEFAULT_FMUS), help="folder with the built FMUs")
    p.add_argument("--flavour", choices=("python", "native"), default="python",
                   help="pythonfmu FMUs, or the C FMUs of build_fmu.py --native")
    p.add_argument("--pair", help="a spec pair <PAIR>Controller.fmu, <PAIR>Plant.fmu (build_fmu.py "
                                  "--spec) instead of the paper's scalar FMUs")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("step", help="one setpoint step of the closed loop")
    s.add_argument("--mode", choices=("multiscale", "conventional", "switching", "reset"),
                   required=True, help="controller mode 1, 0, 2 or 3")
    s.add_argument("--q-int", type=float, default=1e12, help="LQ integral weight (default 1e12)")
    s.add_argument("--amplitude", type=float, required=True, help="step size in m")
    s.add_argument("--duration", type=float, required=True, help="simulated time in s")
    s.add_argument("--order", choices=ORDERS, default="gauss-seidel")
    s.add_argument("--noise-pos", type=float, default=0.0, help="position noise sigma in m")
    s.add_argument("--noise-vel", type=float, default=0.0, help="velocity noise sigma in m/s")
    s.add_argument("--load", action="append", default=[], metavar="N@T",
                   help="load step of N newtons at T seconds (repeatable)")
    s.add_argument("--setpoint", action="append", default=[], metavar="X@T",
                   help="further setpoint change to X metres at T seconds (repeatable: a step sequence)")
    s.add_argument("--random-load", metavar="SIGMA@HZ",
                   help="seeded band-limited random load: std SIGMA newtons, Butterworth cutoff HZ")
    s.add_argument("--seed", type=int, default=0, help="noise seed")
    s.add_argument("--channel", type=int, default=1,
                   help="tracked output that steps (1-based, for a spec pair; default 1)")
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_step)

    d = sub.add_parser("demo", help="the default scenario: multiscale vs conventional")
    d.add_argument("--out", default=str(HERE / "artifacts" / "demo"))
    d.add_argument("--seed", type=int, default=0)
    d.set_defaults(func=cmd_demo)

    pp = sub.add_parser("paper", help="reproduce the paper's Figs. 2-6 and claims")
    pp.add_argument("--out", default=str(HERE / "artifacts" / "paper"))
    pp.add_argument("--only", nargs="*", help="run only these experiments (default: all)")
    pp.set_defaults(func=cmd_paper)

    sp = sub.add_parser("ssp", help="run an SSP 1.0 archive of FMUs with this master")
    sp.add_argument("file")
    sp.add_argument("--order", choices=ORDERS, default="jacobi")
    sp.add_argument("--step", type=float, help="step size in s (default: the archive's)")
    sp.add_argument("--stop", type=float, help="stop time in s (default: the archive's)")
    sp.add_argument("--out", help="folder for result.csv")
    sp.set_defaults(func=cmd_ssp)

    cl = sub.add_parser("claims", help="the paper's claims on a pair: multiscale vs conventional")
    cl.add_argument("--channel", type=int, default=1, help="tracked output that steps (1-based)")
    cl.add_argument("--amplitude", type=float, default=1e-3, help="step size (default 1e-3)")
    cl.add_argument("--duration", type=float, default=0.3, help="simulated time in s")
    cl.add_argument("--load", metavar="N@T", help="load step (default 0.2 at half the duration)")
    cl.add_argument("--out", default=str(HERE / "artifacts" / "claims"))
    cl.set_defaults(func=cmd_claims)

    cc = sub.add_parser("crosscheck", help="reference results in the FMI cross-check layout")
    cc.add_argument("--out", default=str(HERE / "artifacts" / "cross-check"))
    cc.set_defaults(func=cmd_crosscheck)

    b = sub.add_parser("bench", help="cost per communication step and real-time factor")
    b.add_argument("--duration", type=float, default=1.0)
    b.add_argument("--repeat", type=int, default=3)
    b.set_defaults(func=cmd_bench)
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        status = args.func(args)
    except (RunError, FileNotFoundError, ValueError, KeyError) as exc:
        print(f"harness: {exc}", file=sys.stderr)
        return 1
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
