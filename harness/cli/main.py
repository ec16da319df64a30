"""The command line: ``multiscale-fmu COMMAND`` (the console script) or ``python -m multiscale_fmu COMMAND``.

    build [--native] [--spec FILE] [--out DIR]    build, validate and smoke-run the FMUs
    demo [--out DIR]                              the README's default scenario
    step --mode M --amplitude A --duration T [--step-at T] [--order O] [--noise-pos S]
         [--noise-vel S] [--load N@T] [--setpoint X@T] [--random-load S@HZ] [--seed S]
         [--channel I] --out DIR
    paper [--out DIR] [--only NAME ...]           the paper's experiments, report.md
    claims [--channel I] [--amplitude A] [--duration T] [--load N@T] [--out DIR]
    ssp FILE [--order O] [--step H] [--stop T] [--out DIR]
    crosscheck [--out DIR]                        FMI cross-check reference results
    bench [--duration T] [--repeat N]             per-step cost and real-time factor

Global options, in any position: ``--fmus DIR`` (default ./artifacts), ``--flavour
python|native``, ``--pair NAME`` (a spec pair), ``--controller FMU`` and ``--plant
FMU`` (your own FMUs with a compatible interface), ``--param INSTANCE.NAME=VALUE``
(repeatable; instances ``controller`` and ``plant``), ``--version``.

Every argument is checked before anything runs: a bad one gives one line
``<prog>: <option>: <what is allowed>`` and exit status 2. A failure during a
run gives one line and exit status 1; the outputs computed before it are kept,
marked with ``PARTIAL.txt``. Outputs go to the current folder or ``--out``;
each run replaces its output folder as a whole.
"""

import argparse
import difflib
import math
import os
import re
import sys
import zipfile
from pathlib import Path

import numpy as np

from ... import __version__

from ..runtime.files import check_output_folder, output_folder, write_json, write_table
from ..runtime.fmu import FmuError, model_description
from ..runtime.loop import InterfaceError, loop_signals
from ..runtime.master import ORDERS, RunError
from ..runtime.scenario import MODES, Scenario, scenario_paths, segment_metrics, simulate, window_metrics

__all__ = ["main", "UsageError"]

#: White noise of sigma 2.5 nm shows about 18 nm peak-to-peak over 1501 samples (Sec. I).
DEMO_NOISE_POS = 2.5e-9
DEMO_LOAD = (0.15, 0.2)
METRIC_KEYS = ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_m", "u_peak")
LOAD_KEYS = ("peak_deviation_m", "iae_m_s", "recovery_time_s")
#: A negative number, or VALUE@TIME with a negative value: argparse would take "-1e-3" or
#: "-0.1@0.04" for an option.
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?(@\S*)?$")


class UsageError(Exception):
    """A bad argument: the message names the option and what is allowed."""


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message):
        raise UsageError(message)


# -- argument types: each refuses with what is allowed ---------------------------------

def number(kind="any"):
    """A finite float: ``kind`` any, positive (> 0) or nonnegative (>= 0)."""
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if kind == "positive" and not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        if kind == "nonnegative" and not value >= 0:
            raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
        return value
    return parse


def count(low=1):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value
    return parse


def value_at(text):
    """``VALUE@TIME`` -> (time, value), both finite, the time >= 0."""
    value, sep, at = text.partition("@")
    try:
        value, at = float(value), float(at)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected VALUE@TIME, for example 0.2@0.15, got {text!r}") from None
    if not sep or not (math.isfinite(value) and math.isfinite(at)):
        raise argparse.ArgumentTypeError(f"expected finite VALUE@TIME, for example 0.2@0.15, got {text!r}")
    if at < 0:
        raise argparse.ArgumentTypeError(f"the time must be >= 0 s, got {text!r}")
    return at, value


def param(text):
    """``INSTANCE.NAME=VALUE`` -> (instance, name, value text)."""
    target, sep, value = text.partition("=")
    inst, dot, name = target.partition(".")
    if not (sep and dot and name and value):
        raise argparse.ArgumentTypeError(f"expected INSTANCE.NAME=VALUE, for example "
                                         f"controller.q_int=1e10, got {text!r}")
    if inst not in ("controller", "plant"):
        raise argparse.ArgumentTypeError(f"the instance must be controller or plant, got {inst!r}")
    return inst, name, value


def archive(kind):
    """An existing zip archive (an .fmu or .ssp file)."""
    def parse(text):
        path = Path(text)
        if not path.is_file():
            raise argparse.ArgumentTypeError(f"no such file: {text}")
        if not zipfile.is_zipfile(path):
            raise argparse.ArgumentTypeError(f"{text} is not an {kind} (not a zip archive; "
                                             "truncated?)")
        return path
    return parse


# -- the parser -------------------------------------------------------------------------

def _global_options(p, defaults):
    """The options every command takes; ``defaults`` False: SUPPRESS (set only if given)."""
    d = (lambda v: v) if defaults else (lambda v: argparse.SUPPRESS)
    p.add_argument("--fmus", default=d("artifacts"), metavar="DIR",
                   help="folder with the built FMUs (default ./artifacts)")
    p.add_argument("--flavour", choices=("python", "native"), default=d("python"),
                   help="pythonfmu FMUs, or the C FMUs of build --native")
    p.add_argument("--pair", default=d(None), metavar="NAME",
                   help="a spec pair NAMEController.fmu, NAMEPlant.fmu (build --spec)")
    p.add_argument("--controller", type=archive("FMU"), default=d(None), metavar="FMU",
                   help="your own controller FMU (an interface like ours)")
    p.add_argument("--plant", type=archive("FMU"), default=d(None), metavar="FMU",
                   help="your own plant FMU (an interface like ours)")
    p.add_argument("--param", type=param, action="append", default=d([]),
                   metavar="INSTANCE.NAME=VALUE", help="set a parameter of the controller or the plant")


def parser(prog):
    common = Parser(add_help=False)
    _global_options(common, defaults=False)
    p = Parser(prog=prog, description=__doc__.split("\n\n")[0])
    _global_options(p, defaults=True)
    p.add_argument("--version", action="version", version=f"multiscale-fmu {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    add = lambda name, **kw: sub.add_parser(name, parents=[common], **kw)  # noqa: E731

    b = add("build", help="build, validate and smoke-run the FMUs")
    b.add_argument("--native", action="store_true", help="also the native C FMUs")
    b.add_argument("--spec", help="a plant spec (JSON): its controller and plant, both flavours")
    b.add_argument("--out", default="artifacts", help="output folder (default ./artifacts)")

    s = add("step", help="one setpoint step (or a sequence) of the closed loop")
    s.add_argument("--mode", choices=tuple(MODES), required=True, help="controller mode")
    _scenario_options(s, required=True)
    s.add_argument("--record-every", type=count(1), default=1, metavar="K",
                   help="keep every K-th communication point in result.csv (the metrics still see all)")
    s.add_argument("--stream", action="store_true",
                   help="write result.csv while the run goes instead of keeping the record in memory")
    s.add_argument("--out", required=True, help="output folder")

    sw = add("sweep", help="many runs on Dask: grids, Monte-Carlo spreads, the robustness preset")
    sw.add_argument("--mode", choices=tuple(MODES), action="append", help="controller mode (repeatable; "
                    "default all four)")
    _scenario_options(sw, required=False)
    sw.add_argument("--vary", action="append", default=[], metavar="INSTANCE.NAME=V1,V2,...",
                    help="a grid of values (xF: F times the start value); the runs are the product")
    sw.add_argument("--monte-carlo", type=count(1), metavar="N", help="N seeded draws of the --spread parameters")
    sw.add_argument("--spread", action="append", default=[], metavar="INSTANCE.NAME=10%|normal:5%",
                    help="uniform (or normal) relative spread of a parameter for --monte-carlo")
    sw.add_argument("--preset", choices=("robustness",), help="robustness: 1e4 plants, a11, a21, b2 "
                    "within +-20 %%, modes 0-3 (--monte-carlo N to change the count)")
    sw.add_argument("--workers", type=count(1), help="LocalCluster workers (default: the cores)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster, e.g. tcp://host:8786")
    sw.add_argument("--out", required=True, help="output folder (a rerun skips the runs done)")

    d = add("demo", help="the default scenario: multiscale vs conventional")
    d.add_argument("--out", default=os.path.join("artifacts", "demo"))
    d.add_argument("--seed", type=count(0), default=0)

    pp = add("paper", help="reproduce the paper's Figs. 2-6 and claims")
    pp.add_argument("--out", default=os.path.join("artifacts", "paper"))
    pp.add_argument("--only", nargs="+", metavar="NAME", help="run only these experiments")
    pp.add_argument("--monte-carlo", type=count(1), default=100, metavar="N",
                    help="plants per mode of the Monte-Carlo row (default 100)")
    pp.add_argument("--robustness-runs", type=Path, metavar="FILE",
                    help="report the runs.csv of a sweep --preset robustness instead")

    cl = add("claims", help="the paper's claims on a pair: multiscale vs conventional")
    cl.add_argument("--channel", type=count(1), default=1, help="tracked output that steps (1-based)")
    cl.add_argument("--amplitude", type=number(), default=1e-3, help="step size (default 1e-3)")
    cl.add_argument("--duration", type=number("positive"), default=0.3, help="simulated time (s)")
    cl.add_argument("--load", type=value_at, metavar="N@T", help="load step (default 0.2 at half time)")
    cl.add_argument("--out", default=os.path.join("artifacts", "claims"))

    sp = add("ssp", help="run an SSP 1.0 archive of FMUs with this master")
    sp.add_argument("file", type=archive("SSP archive"))
    sp.add_argument("--order", choices=ORDERS, default="jacobi")
    sp.add_argument("--step", type=number("positive"), help="step size in s (default: the archive's)")
    sp.add_argument("--stop", type=number("positive"), help="stop time in s (default: the archive's)")
    sp.add_argument("--out", help="folder for result.csv")

    cc = add("crosscheck", help="reference results in the FMI cross-check layout")
    cc.add_argument("--out", default=os.path.join("artifacts", "cross-check"))

    be = add("bench", help="cost per communication step and real-time factor")
    be.add_argument("--duration", type=number("positive"), default=1.0)
    be.add_argument("--repeat", type=count(1), default=3)
    be.add_argument("--sweep", action="store_true",
                    help="the sweep's scaling instead: runs/s with 1 and 2 Dask workers")
    return p


def _scenario_options(s, required):
    """The scenario of a run (``step``, and every run of a ``sweep``)."""
    s.add_argument("--q-int", type=number("nonnegative"), default=1e12,
                   help="LQ integral weight of the scalar controller (default 1e12)")
    s.add_argument("--amplitude", type=number(), required=required, default=None if required else 1e-3,
                   help="step size (m)" + ("" if required else ", default 1e-3"))
    s.add_argument("--duration", type=number("positive"), required=required,
                   default=None if required else 0.3, help="simulated time (s)")
    s.add_argument("--step-at", type=number("nonnegative"), default=0.0, metavar="T",
                   help="time of the setpoint step (s, default 0)")
    s.add_argument("--order", choices=ORDERS, default="gauss-seidel")
    s.add_argument("--noise-pos", type=number("nonnegative"), default=0.0, help="position noise sigma (m)")
    s.add_argument("--noise-vel", type=number("nonnegative"), default=0.0,
                   help="second-state noise sigma (m/s)")
    s.add_argument("--load", type=value_at, action="append", default=[], metavar="N@T",
                   help="load step of N at T seconds (repeatable)")
    s.add_argument("--setpoint", type=value_at, action="append", default=[], metavar="X@T",
                   help="further setpoint change to X at T seconds (repeatable)")
    s.add_argument("--random-load", type=value_at, metavar="SIGMA@HZ",
                   help="seeded band-limited random load: std SIGMA, Butterworth cutoff HZ")
    s.add_argument("--seed", type=count(0), default=0, help="noise seed")
    s.add_argument("--channel", type=count(1), default=1, help="tracked output that steps (1-based)")
    s.add_argument("--load-channel", type=count(1), default=1, metavar="K",
                   help="plant load input d[K] that --load and --random-load drive (1-based)")


# -- checks before a run -----------------------------------------------------------------

def _check_out(path, option="--out"):
    try:
        check_output_folder(path, option)
    except ValueError as exc:
        raise UsageError(f"argument {exc}") from None


def _memory_check(n_steps, columns, option="--duration"):
    """Refuse a record that would not fit: about 3 copies of n_steps x columns floats."""
    need = 3 * 8 * n_steps * max(columns, 1)
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 8 * 2 ** 30
    if need > total / 2:
        raise UsageError(f"argument {option}: {n_steps} communication steps of {columns} "
                         f"recorded signals need about {need / 2 ** 30:.1f} GiB, more than half of "
                         f"this machine's {total / 2 ** 30:.1f} GiB: use a shorter run")


def _typed(var, text, where):
    try:
        if var.type == "Real":
            value = float(text)
        elif var.type in ("Integer", "Enumeration"):
            value = int(text)
        elif var.type == "Boolean":
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            value = text.lower() in ("true", "1")
        else:
            value = text
    except ValueError:
        raise UsageError(f"argument --param: {where}: expected a {var.type}, got {text!r}") from None
    return value


def _parameters(args, paths):
    """--param values by instance, checked against the FMUs' modelDescriptions."""
    out = {"controller": {}, "plant": {}}
    for inst, name, text in args.param:
        md = model_description(paths[inst])
        variables = {v.name: v for v in md.modelVariables}
        var = variables.get(name)
        if var is None:
            close = difflib.get_close_matches(name, list(variables), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UsageError(f"argument --param: {inst} has no variable {name!r}{hint}")
        if var.causality not in ("parameter", "input"):
            raise UsageError(f"argument --param: {inst}.{name} is an {var.causality}, not a "
                             "parameter or an input")
        out[inst][name] = _typed(var, text, f"{inst}.{name}")
    return out


def _fmus(args, kind="step"):
    """The two FMUs of the run, readable and compatible; their paths."""
    sc = Scenario(flavour=args.flavour, pair=args.pair, controller_fmu=args.controller,
                  plant_fmu=args.plant)
    try:
        paths = scenario_paths(sc, args.fmus)
    except FileNotFoundError as exc:
        raise UsageError(f"argument --fmus: {exc}") from None
    for inst, path in paths.items():
        if not zipfile.is_zipfile(path):
            raise UsageError(f"argument --{inst if getattr(args, inst) else 'fmus'}: {path} is not "
                             "an FMU (not a zip archive; truncated?)")
        try:
            model_description(path)
        except Exception as exc:  # noqa: BLE001 (fmpy's reasons vary)
            raise UsageError(f"argument --{inst if getattr(args, inst) else 'fmus'}: {path}: not a "
                             f"readable FMU ({exc})") from None
    try:
        loop = loop_signals(model_description(paths["controller"]), model_description(paths["plant"]))
    except InterfaceError as exc:
        raise UsageError(f"argument --controller/--plant: the FMUs do not make the loop: {exc}") from None
    return paths, loop


def _check_step(args, check_out=True):
    paths, loop = _fmus(args)
    params = _parameters(args, paths)
    d, t0 = args.duration, args.step_at
    if args.amplitude == 0:
        raise UsageError("argument --amplitude: must not be 0")
    if not t0 < d:
        raise UsageError(f"argument --step-at: must lie in [0, {d:g}) s (before the end), got {t0:g}")
    times = set()
    for option, events in (("--load", args.load), ("--setpoint", args.setpoint)):
        for at, _ in events:
            if not t0 < at <= d:
                raise UsageError(f"argument {option}: the time must lie in ({t0:g}, {d:g}] s (after "
                                 f"the setpoint step at {t0:g} s and within the run), got {at:g}")
    for at, _ in args.setpoint:
        if at in times:
            raise UsageError(f"argument --setpoint: two changes at {at:g} s")
        times.add(at)
    if args.random_load:
        cutoff, sigma = args.random_load
        if sigma < 0 or not 0 < cutoff < 0.5 / 2e-4:
            raise UsageError(f"argument --random-load: expected SIGMA >= 0 and a cutoff in (0, "
                             f"{0.5 / 2e-4:g}) Hz, got {sigma:g}@{cutoff:g}")
    if args.channel > len(loop.setpoints):
        raise UsageError(f"argument --channel: must lie in 1..{len(loop.setpoints)} (the tracked "
                         f"outputs), got {args.channel}")
    if args.load_channel > len(loop.loads):
        raise UsageError(f"argument --load-channel: must lie in 1..{len(loop.loads)} (the plant's "
                         f"load inputs), got {args.load_channel}")
    n = int(round(d / 2e-4)) + 1
    kept = n if getattr(args, "stream", False) is False else 5000
    kept = min(kept, -(-n // getattr(args, "record_every", 1)))
    _memory_check(kept, 2 * (len(loop.setpoints) + len(loop.states)) + len(loop.commands) * 3
                  + len(loop.loads) + len(loop.noises) + 3)
    if check_out:
        _check_out(args.out)
    for line in limit_notes(paths, params):
        print(f"note: {line}", file=sys.stderr)
    return params


def limit_notes(paths, params):
    """Where the plant limits a force below what the controller is told (its ``u_max``, or
    the electromagnet pair's ``F_bias`` with ``force_model`` 1): the integral then winds up
    against a limit the controller does not know, and the multiscale governor plans with the
    wrong one. One line per input, from the modelDescriptions' start values and ``params``."""
    def values(inst):
        md = model_description(paths[inst])
        out = {v.name: v.start for v in md.modelVariables}
        out.update({k: str(v) for k, v in params[inst].items()})
        return out

    def number(text):
        try:
            return float(str(text).replace("INF", "inf"))
        except (TypeError, ValueError):
            return None

    c, p = values("controller"), values("plant")
    nonlinear = number(p.get("force_model")) == 1
    notes = []
    for name in sorted(k for k in p if k == "u_max" or k.startswith("u_max[")):
        limit = number(p[name])
        index = name[len("u_max"):]
        bias = number(p.get(f"F_bias{index}")) if nonlinear else None
        if bias is not None and (limit is None or bias < limit):
            limit, why = bias, f"plant.F_bias{index} (force_model 1: the pair's range)"
        else:
            why = f"plant.{name}"
        told = number(c.get(name))
        if limit is not None and math.isfinite(limit) and told is not None and told > limit * (1 + 1e-12):
            notes.append(f"{why} limits the force to +-{limit:g} but controller.{name} is {told:g}: "
                         f"the controller does not know the limit (set --param controller.{name}={limit:g})")
    return notes


# -- commands ------------------------------------------------------------------------

def _scenario(args, params, **kw):
    band = None
    if getattr(args, "random_load", None):
        cutoff, sigma = args.random_load
        band = (sigma, cutoff)
    return Scenario(flavour=args.flavour, pair=args.pair, controller_fmu=args.controller,
                    plant_fmu=args.plant, controller=params["controller"], plant=params["plant"],
                    band_load=band, **kw)


def _title(sc, units):
    """The scenario in words, in the declared units of the stepped output and the load."""
    from ..studies.plots import eng

    y, d = units.get("y", ""), units.get("d", "")
    what = f"{eng(sc.amplitude, y)} step at {sc.step_time:g} s"
    if sc.setpoints:
        what = "step sequence " + ", ".join([f"{eng(sc.amplitude, y)} at {sc.step_time:g} s"] +
                                              [f"{eng(v, y)} at {t:g} s" for t, v in sorted(sc.setpoints)])
    loads = ", ".join(f"load {eng(v, d)} at {t:g} s" for t, v in sc.loads)
    return f"{sc.label()}: {what}" + (f", {loads}" if loads else "") + f" ({sc.order})"


def _write(out, result, sc, write_csv=True, note=""):
    """result.csv, metrics.json and response.png of one run; returns the metrics."""
    from ..studies.plots import SCALAR_UNITS, plot_responses

    if write_csv:
        write_table(out / "result.csv", result.table)
    metrics = window_metrics(sc, result) if len(result.table) > 1 else {}
    if len(result.table) > 1:
        metrics["segments"] = [{"event": label, **m} for label, m in segment_metrics(sc, result)]
    write_json(out / "metrics.json", metrics)
    if len(result.table) > 1:
        title = _title(sc, getattr(result, "units", None) or SCALAR_UNITS) + note
        plot_responses(out / "response.png", [(sc.label(), result)], sc.amplitude, title, sc.loads)
    return metrics


def _run(sc, fmu_dir, out, every=1, stream=False):
    """Simulate into ``out``; on failure write the partial result, then re-raise."""
    path = out / "result.csv" if stream else None
    try:
        result = simulate(sc, fmu_dir, progress=sys.stderr.isatty(), every=every, stream=path)
    except RunError as exc:
        _write(out, exc.partial, sc, write_csv=not stream, note=" (stopped by a failure)")
        raise
    return result, _write(out, result, sc, write_csv=not stream)


def _table(rows, keys=METRIC_KEYS):
    width = max([40] + [len(label) + 2 for label, _ in rows])
    head = f"{'run':<{width}}" + "".join(f"{k:>22}" for k in keys)
    lines = [head, "-" * len(head)]
    for label, m in rows:
        lines.append(f"{label:<{width}}" + "".join(
            f"{m[k]:>22.6g}" if isinstance(m.get(k), float) else f"{'-':>22}" for k in keys))
    return "\n".join(lines)


def cmd_step(args):
    params = _check_step(args)
    sc = _scenario(args, params, mode=args.mode, amplitude=args.amplitude, duration=args.duration,
                   step_time=args.step_at, q_int=args.q_int, order=args.order,
                   noise_pos=args.noise_pos, noise_vel=args.noise_vel, loads=list(args.load),
                   setpoints=list(args.setpoint), seed=args.seed, channel=args.channel,
                   load_channel=args.load_channel)
    with output_folder(args.out) as out:
        result, metrics = _run(sc, args.fmus, out, every=args.record_every,
                               stream=args.stream)
    steps = [(label, m) for label, m in segment_metrics(sc, result) if "overshoot_pct" in m]
    loads = [(label, m) for label, m in segment_metrics(sc, result) if "peak_deviation_m" in m]
    print(_table(steps))
    if loads:
        print()
        print(_table(loads, LOAD_KEYS))
    if metrics.get("time_at_stop_s"):
        print(f"\nat a travel stop (plant.at_stop) for {metrics['time_at_stop_s'] * 1e3:g} ms of the run")
    print(f"wrote {args.out}/result.csv, metrics.json, response.png")


def cmd_demo(args):
    from ..studies.plots import plot_responses

    paths, _ = _fmus(args)
    params = _parameters(args, paths)
    _check_out(args.out)
    runs, rows = [], []
    with output_folder(args.out) as out:
        for mode in ("multiscale", "conventional"):
            sc = _scenario(args, params, mode=mode, amplitude=1e-3, duration=0.3, q_int=1e12,
                           noise_pos=DEMO_NOISE_POS, loads=[DEMO_LOAD], seed=args.seed)
            (out / mode).mkdir()
            result, metrics = _run(sc, args.fmus, out / mode)
            runs.append((sc.label(), result))
            rows.append((sc.label(), metrics))
        noise = runs[0][1]["plant.n_pos"] if "plant.n_pos" in runs[0][1].columns else np.zeros(1)
        plot_responses(out / "response.png", runs, 1e-3,
                       "1-mm step, multiscale vs conventional optimal PI (q_int = 1e12), "
                       f"noise {np.ptp(noise) * 1e9:.0f} nm p-p, load step {DEMO_LOAD[1]:g} N at "
                       f"{DEMO_LOAD[0]:g} s", [DEMO_LOAD])
        write_json(out / "metrics.json", {label.split(" ")[0]: m for label, m in rows})
    print(f"position noise: sigma {DEMO_NOISE_POS * 1e9:g} nm, {np.ptp(noise) * 1e9:.1f} nm "
          f"peak-to-peak; load step {DEMO_LOAD[1]:g} N at {DEMO_LOAD[0]:g} s")
    print(_table(rows))
    for label, m in rows:
        print(f"{label}: load peak deviation {m['load1_peak_deviation_m'] * 1e6:.2f} µm, "
              f"recovery to 5 % of the peak {m['load1_recovery_time_s'] * 1e3:.1f} ms")
    print(f"wrote {args.out}/response.png and {args.out}/<mode>/result.csv, metrics.json, response.png")


def cmd_paper(args):
    from ..studies.paper import EXPERIMENTS, run_paper
    from ..studies.report import claims

    if args.pair or args.controller or args.plant or args.param:
        raise UsageError("argument --pair/--controller/--plant/--param: the paper's experiments "
                         "run the paper's maglev FMUs with their own parameters")
    unknown = sorted(set(args.only or ()) - set(EXPERIMENTS))
    if unknown:
        raise UsageError(f"argument --only: unknown experiment(s) {', '.join(unknown)}; the "
                         f"experiments are {', '.join(EXPERIMENTS)}")
    _fmus(args)
    if args.robustness_runs is not None and not args.robustness_runs.is_file():
        raise UsageError(f"argument --robustness-runs: {args.robustness_runs} is not a file (the "
                         "runs.csv of sweep --preset robustness)")
    _check_out(args.out)
    print(f"reproducing the paper into {args.out}")
    with output_folder(args.out) as out:
        summary = run_paper(args.fmus, out, only=args.only, flavour=args.flavour,
                            options={"monte_carlo": args.monte_carlo,
                                     "robustness_runs": args.robustness_runs})
    for where, claim, paper, ours, verdict in claims(summary):
        print(f"- {where}: {claim}\n    paper: {paper}\n    ours:  {ours}\n    -> {verdict}")
    print(f"wrote {args.out}/report.md, summary.json and a PNG + CSV per experiment")


def cmd_claims(args):
    from ..studies.pair_claims import pair_claims

    paths, loop = _fmus(args)
    if args.param:
        raise UsageError("argument --param: claims runs the FMUs with their own parameters")
    if args.channel > len(loop.setpoints):
        raise UsageError(f"argument --channel: must lie in 1..{len(loop.setpoints)}, got {args.channel}")
    if args.load and not 0 < args.load[0] < args.duration:
        raise UsageError(f"argument --load: the time must lie in (0, {args.duration:g}) s, "
                         f"got {args.load[0]:g}")
    if args.amplitude == 0:
        raise UsageError("argument --amplitude: must not be 0")
    _check_out(args.out)
    with output_folder(args.out) as out:
        summary = pair_claims(args.fmus, out, pair=args.pair, flavour=args.flavour,
                              channel=args.channel, amplitude=args.amplitude,
                              duration=args.duration, load=args.load)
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


def cmd_ssp(args):
    from ..hosts.ssp import read_ssp, run_ssp

    try:
        system = read_ssp(args.file)
    except Exception as exc:  # noqa: BLE001 (a broken archive: many reasons)
        raise UsageError(f"argument file: {args.file}: not a readable SSP archive ({exc})") from None
    if not (args.step or system.step_size) or (args.stop is None and system.stop_time is None):
        raise UsageError(f"argument --step/--stop: {args.file} gives no step size or stop time: "
                         "give them")
    h = args.step or system.step_size
    stop = args.stop if args.stop is not None else system.stop_time
    _memory_check(int(round(stop / h)) + 1, 40, "--stop")
    if args.out:
        _check_out(args.out)
    try:
        result = run_ssp(args.file, order=args.order, step_size=args.step, stop_time=args.stop,
                         progress=sys.stderr.isatty())
    except RunError as exc:
        if args.out:
            with output_folder(args.out) as out:
                write_table(out / "result.csv", exc.partial.table)
                (out / "PARTIAL.txt").write_text(f"This run stopped before it ended: {exc}\n")
        raise
    last = result.table[-1]
    print(f"{args.file}: {len(result.table)} steps of {result.h:g} s ({result.order})")
    for name in result.columns[1:]:
        print(f"  {name:<24} {last[name]: .9g}")
    if args.out:
        with output_folder(args.out) as out:
            write_table(out / "result.csv", result.table)
        print(f"wrote {args.out}/result.csv")


def _percent(text, where):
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


def _sweep_targets(args, paths, options):
    """``{instance.name: text}`` of --vary or --spread, each a parameter of the FMUs; and the
    start values."""
    out, starts = {}, {}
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
        out[target] = values
        starts[target] = float(var.start)
    return out, starts


def cmd_sweep(args):
    from ..studies import sweep as sw

    params = _check_step(args, check_out=False)
    paths, _ = _fmus(args)
    modes = args.mode or list(MODES)
    scenario = dict(amplitude=args.amplitude, duration=args.duration, step_time=args.step_at,
                    q_int=args.q_int, order=args.order, noise_pos=args.noise_pos,
                    noise_vel=args.noise_vel, loads=list(args.load), setpoints=list(args.setpoint),
                    seed=args.seed, channel=args.channel, load_channel=args.load_channel,
                    flavour=args.flavour, pair=args.pair,
                    controller=params["controller"], plant=params["plant"],
                    controller_fmu=str(args.controller) if args.controller else None,
                    plant_fmu=str(args.plant) if args.plant else None)
    if args.random_load:
        scenario["band_load"] = (args.random_load[1], args.random_load[0])
    vary, starts = _sweep_targets(args, paths, args.vary)
    spread, spread_starts = _sweep_targets(args, paths, args.spread)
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
        spread = {k: _percent(v, k) for k, v in spread.items()}
        specs = sw.monte_carlo_runs(scenario, modes, spread, starts, args.monte_carlo, args.seed)
        grid = None
    else:
        if spread:
            raise UsageError("argument --spread: needs --monte-carlo N")
        try:
            specs = sw.grid_runs(scenario, modes, {k: v.split(",") for k, v in vary.items()}, starts)
        except ValueError as exc:
            raise UsageError(f"argument {exc}") from None
        grid = list(vary) if len(vary) == 2 else None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"argument --out: {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    print(f"sweep: {len(specs)} runs ({len(modes) if not args.preset else 4} modes) into {out}")
    rows = sw.run_sweep(specs, args.fmus, out, workers=args.workers, scheduler=args.scheduler,
                        progress=sys.stderr.isatty())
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
    print(f"wrote {out}/runs.csv ({len(rows)} runs, {failed} failed), summary.md and figures")


def cmd_crosscheck(args):
    from ..hosts.crosscheck import write_cross_check

    _check_out(args.out)
    with output_folder(args.out) as out:
        written = write_cross_check(args.fmus, out)
    for model in written:
        print(f"{model}: {args.out}")


def cmd_bench(args):
    from ..studies.bench import bench

    _fmus(args)
    if args.sweep:
        from ..studies.bench import bench_sweep

        bench_sweep(args.fmus, flavour=args.flavour)
        return
    bench(args.fmus, duration=args.duration, repeat=args.repeat, flavour=args.flavour, pair=args.pair)
    if args.pair is None and args.controller is None and args.plant is None:
        from ..studies.bench import bench_hosts

        print()
        bench_hosts(args.fmus, duration=args.duration, repeat=args.repeat)


def cmd_build(args):
    from ...build import BuildError, build
    from ...interface.spec import SpecError

    try:
        for fmu in build(args.out, native=args.native, spec=args.spec):
            print(f"built {fmu}")
    except SpecError as exc:
        raise UsageError(f"argument --spec: {exc}") from None
    except BuildError as exc:
        print(f"{PROG}: build failed: {exc}", file=sys.stderr)
        return 1


COMMANDS = {"build": cmd_build, "step": cmd_step, "sweep": cmd_sweep, "demo": cmd_demo, "paper": cmd_paper,
            "claims": cmd_claims, "ssp": cmd_ssp, "crosscheck": cmd_crosscheck, "bench": cmd_bench}
PROG = "multiscale-fmu"


def main(argv=None, prog=None):
    """Run a command; returns the exit status (0 ok, 1 a failed run, 2 a bad argument)."""
    global PROG
    PROG = prog or (Path(sys.argv[0]).name if Path(sys.argv[0]).name == "multiscale-fmu"
                    else "python -m multiscale_fmu")
    from ..runtime import scenario

    scenario.BUILD_COMMAND = "multiscale-fmu build" if PROG == "multiscale-fmu" else "python build_fmu.py"
    try:
        args = parser(PROG).parse_args(argv)
        for option in ("fmus",):
            setattr(args, option, Path(getattr(args, option)))
        status = COMMANDS[args.command](args)
    except UsageError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except (RunError, FmuError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    except (OSError, ValueError, KeyError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    return status or 0
