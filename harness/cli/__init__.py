"""The command line: ``multiscale-fmu COMMAND`` (the console script) or ``python -m multiscale_fmu COMMAND``.

    build [--native] [--spec FILE] [--fmi 2|3] [--out DIR]
                                                  build, validate and smoke-run the FMUs
    demo [--out DIR]                              the README's default scenario
    step --mode M --amplitude A --duration T [--step-at T] [--order O] [--noise-pos S]
         [--noise-vel S] [--load N@T] [--setpoint X@T] [--random-load S@HZ] [--seed S]
         [--channel I] --out DIR
    check [step's options] [--require EXPR ...] [--criteria FILE] [--reference DIR [--rtol R]
          [--atol A]] [--save-reference DIR] [--junit FILE] [--summary FILE] [--out DIR]
                                                  co-simulation tests: exit 1 when one fails
    sweep [--mode M ...] [step's options] [--vary I.NAME=V1,V2 ...] [--monte-carlo N
          --spread I.NAME=10% ...] [--preset robustness] --out DIR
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
marked with ``PARTIAL.txt``, which names the reason. SIGINT (Ctrl-C) and SIGTERM end a
command between two communication steps with one line and exit status 130 / 143,
keeping what it computed (``PARTIAL.txt`` names the signal). Outputs go to the current
folder or ``--out``; each run replaces its output folder as a whole, writing in place, so
that a run killed outright leaves its folder with ``PARTIAL.txt`` saying it never ended.

One module per command (:mod:`.build`, :mod:`.step` with ``demo``, :mod:`.check`, :mod:`.sweep`,
:mod:`.paper` with ``claims``, :mod:`.ssp`, :mod:`.crosscheck`, :mod:`.bench`), each adding its
parser and its run function; :mod:`.options` (argument types, the shared options),
:mod:`.checks` (before a run), :mod:`.advice`, :mod:`.output` (what a run writes and prints).
"""

import os
import sys
from pathlib import Path

from ... import __version__
from ..runtime import interrupts
from ..runtime.fmu import FmuError
from ..runtime.manifest import Manifest
from ..runtime.master import RunError
from . import bench, build, check, crosscheck, paper, realtime, ssp, step, sweep
from .options import Parser, UsageError, global_options
from .record import recording

__all__ = ["main", "parser", "parse_options", "UsageError"]

#: The program name in the messages of the Python API's parsing.
API_PROG = "multiscale_fmu"

#: The commands, in the order of the help.
COMMANDS = (build, step, check, sweep, paper, realtime, ssp, crosscheck, bench)


def parser(prog):
    """The argument parser of the command line (each command module adds its parsers)."""
    common = Parser(add_help=False)
    global_options(common, defaults=False)
    p = Parser(prog=prog, description=__doc__.split("\n\n")[0])
    global_options(p, defaults=True)
    p.add_argument("--version", action="version", version=f"multiscale-fmu {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    add = lambda name, **kw: sub.add_parser(name, parents=[common], **kw)  # noqa: E731
    for command in COMMANDS:
        command.add_parsers(add)
    return p


def parse_options(command, options, where="options"):
    """The parsed arguments of ``command`` (``check`` or ``sweep``) for options given as data
    (:func:`~multiscale_fmu.harness.checking.criteria.options_argv`) or as arguments: the
    Python API's way in, through the same parser and so the same messages."""
    from ..checking.criteria import CriteriaError, options_argv

    try:
        argv = (options_argv(options, where=where, check_keys=False) if isinstance(options, dict)
                else list(options))
    except CriteriaError as exc:
        raise UsageError(str(exc)) from None
    try:
        args = parser(API_PROG).parse_args([command, *argv])
    except UsageError as exc:
        raise UsageError(f"{where}: {exc}" if where != "options" else str(exc)) from None
    args.prog, args.fmus = API_PROG, Path(args.fmus)
    args.manifest = Manifest(command, argv)
    return args



def main(argv=None, prog=None):
    """Run a command; returns the exit status (0 ok, 1 a failed run, 2 a bad argument,
    130 / 143 ended by SIGINT / SIGTERM)."""
    prog = prog or (Path(sys.argv[0]).name if Path(sys.argv[0]).name == "multiscale-fmu"
                    else "python -m multiscale_fmu")
    with interrupts.handled():
        return _main(argv, prog)


def _main(argv, prog):
    try:
        args = parser(prog).parse_args(argv)
        args.prog, args.fmus = prog, Path(args.fmus)
        args.manifest = Manifest(args.command, argv)
        if getattr(args, "record", None) is None:
            status = args.run(args)
        else:
            with recording(args, argv) as record:
                status = args.run(args)
            if not status:
                record.write(getattr(args, "record_extra", ""))
    except UsageError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except (RunError, FmuError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except (OSError, ValueError, KeyError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except interrupts.Interrupted as exc:
        kept = "; the results computed before it are kept" if getattr(exc, "partial", None) else ""
        print(f"{prog}: {exc}{kept}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print(f"{prog}: interrupted by SIGINT", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 (one line, as for every failure: a bug of ours)
        if os.environ.get("MULTISCALE_FMU_TRACEBACK"):
            raise
        print(f"{prog}: internal error: {type(exc).__name__}: {exc} (please report it; "
              "MULTISCALE_FMU_TRACEBACK=1 shows where)", file=sys.stderr)
        return 1
    return status or 0
