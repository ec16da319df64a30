"""The Python API: build the FMUs, run a scenario, check it against requirements and golden
results, run a sweep. Everything here is also importable as ``multiscale_fmu.<name>``::

    import multiscale_fmu as mf

    mf.build_fmus("fmus")                                          # the paper's FMUs, validated
    run = mf.run(mode="multiscale", amplitude=1e-3, duration=0.1, fmus="fmus",
                 param={"controller.q_int": 1e10})
    print(run.status, run.metrics["overshoot_pct"], run.metric("segment[0].settling_time_s"))
    mf.assert_requirements(run, "overshoot_pct <= 3", "settling_time_s < 0.02")
    run.save_reference("golden/step")                         # later: run.compare("golden/step")

The scenario options are those of ``multiscale-fmu step`` and ``check`` without their dashes
(:data:`~multiscale_fmu.harness.checking.criteria.OPTIONS`: ``mode``, ``amplitude``,
``duration``, ``step_at``, ``order``, ``noise_pos``, ``noise_vel``, ``load``, ``setpoint``,
``random_load``, ``seed``, ``channel``, ``load_channel``, ``q_int``, ``param``, ``flavour``,
``pair``, ``controller``, ``plant``, ``fmus``); they are checked by the command line's own
parser and checks, so a bad one raises :class:`UsageError` (a ``ValueError``) with the same
one-line message the command line prints. A run that fails raises :class:`RunError`, whose
``partial`` holds the rows before the failure. :func:`run` and :func:`check` call the very
functions the commands ``step`` and ``check`` call (``cli.step.run_args``,
``cli.check.check_args``), which print nothing: one implementation, two ways in.
"""

from dataclasses import dataclass
from pathlib import Path

from .checking import reference as _reference
from .checking import runs as _runs
from .checking.criteria import CriteriaError, CriteriaScenario, load_criteria, options_argv
from .checking.reports import Outcome
from .checking.requirements import Requirement, RequirementError, Verdict
from .checking.requirements import parse as parse_requirement
from .checking.runs import DEFAULT_ATOL, DEFAULT_RTOL, Run
from .cli import parse_options
from .cli.check import check_args
from .cli.options import UsageError
from .cli.step import run_args
from .runtime.fmu import FmuError
from .runtime.master import RunError
from .runtime.scenario import MODES, Scenario

__all__ = ["build_fmus", "run", "Run", "check", "Outcome", "sweep", "Sweep", "compare",
           "save_reference", "load_reference", "Reference", "SignalComparison", "parse_requirement",
           "Requirement", "Verdict", "RequirementError", "load_criteria", "CriteriaScenario",
           "CriteriaError", "assert_requirements", "assert_reference", "assert_criteria",
           "UsageError", "RunError", "FmuError", "Scenario", "MODES", "DEFAULT_RTOL", "DEFAULT_ATOL"]

Reference = _reference.Reference
SignalComparison = _reference.SignalComparison
load_reference = _reference.load_reference


# -- build ---------------------------------------------------------------------------------

def build_fmus(out="artifacts", *, native=False, spec=None, python=True, fmi_version="2.0",
          win64=None, report=None):
    """Build, validate (``fmpy.validation``) and smoke-run FMUs into ``out``.

    Parameters
    ----------
    out : path
        The folder; a failed build leaves nothing in it.
    native : bool
        Also the native C flavour (``python=False``: that flavour alone).
    spec : path or str, optional
        A plant spec (a JSON file, or the name of a shipped one such as ``sixaxis``): its
        controller and plant pair instead of the paper's scalar FMUs.
    fmi_version : str
        ``"2.0"`` (default) or ``"3.0"``: FMI 3.0 co-simulation FMUs (of the flavours chosen as
        for 2.0), the controller's sampling an input Clock.
    win64 : bool, optional
        Also a win64 binary of the native FMUs (default: when mingw-w64 is installed).
    report : callable, optional
        Given one line per finished stage.

    Returns
    -------
    list of Path
        The files written. Raises ``BuildError`` (with the reason) when a stage fails.
    """
    from ..build import build as _build
    from .cli.build import spec_file

    version = {"2": "2.0", "2.0": "2.0", "3": "3.0", "3.0": "3.0"}.get(str(fmi_version))
    if version is None:
        raise ValueError(f"fmi_version: expected 2.0 or 3.0, got {fmi_version!r}")
    return [Path(p) for p in _build(out, native=native, spec=spec_file(spec), python=python,
                                    win64=win64, report=report, fmi_version=version)]


# -- run -----------------------------------------------------------------------------------

def run(mode="multiscale", amplitude=1e-3, duration=0.3, *, fmus="artifacts", out=None,
        **options) -> Run:
    """Run one scenario of the closed loop (what ``multiscale-fmu step`` runs).

    Parameters
    ----------
    mode : str
        The controller's mode: ``multiscale``, ``conventional``, ``switching`` or ``reset``
        (:data:`MODES`).
    amplitude, duration : float
        The setpoint step (in the stepped output's unit, m for the paper's FMUs) and the
        simulated time (s).
    fmus : path
        The folder with the built FMUs (see :func:`build_fmus`).
    out : path, optional
        Also write result.csv, metrics.json, response.png and manifest.json there.
    **options
        Further scenario options: ``step_at``, ``order``, ``noise_pos``, ``noise_vel``,
        ``load`` (a list of ``"VALUE@TIME"`` or ``(time, value)``), ``setpoint`` (the same),
        ``random_load`` (``"SIGMA@HZ"``), ``seed``, ``channel``, ``load_channel``, ``q_int``,
        ``param`` (``{"controller.q_int": 1e10}``), ``flavour``, ``pair``, ``controller`` and
        ``plant`` (your own FMU files).

    Returns
    -------
    Run
        Raises :class:`UsageError` for a bad option and :class:`RunError` (``partial``: the
        rows before it) when an FMU refuses a step.
    """
    args = parse_options("check", {"mode": mode, "amplitude": amplitude, "duration": duration,
                           "fmus": fmus, **options}, where="run()")
    return run_args(args, out=out)


# -- references ------------------------------------------------------------------------------

def save_reference(run_, folder) -> Path:
    """Store a :class:`Run`'s signals (reference.csv) and manifest as a reference folder."""
    return _runs.save_reference(run_, folder)


def compare(run_, reference, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, signals=None) -> list:
    return _runs.compare(run_, reference, rtol, atol, signals)


compare.__doc__ = _runs.compare.__doc__


# -- check -----------------------------------------------------------------------------------

def check(criteria=None, *, require=(), reference=None, rtol=None, atol=None, signals=None,
          save_reference=None, out=None, junit=None, summary=None, name="run", **options):
    """Check scenarios, as ``multiscale-fmu check`` does; the list of :class:`Outcome`.

    Parameters
    ----------
    criteria : path, optional
        A criteria file (TOML or JSON) of named scenarios with their requirements
        (:mod:`~multiscale_fmu.harness.checking.criteria`); without it, one scenario from
        ``options`` (those of :func:`run`), named ``name``.
    require : list of str
        Requirements (``overshoot_pct<=3``, ``segment[1].settling_time_s<0.02``); with a
        criteria file, added to every scenario's.
    reference : path, optional
        Golden results to compare with (with a criteria file: ``reference/<scenario>``
        unless the scenario names its own).
    rtol, atol : float, optional
        The comparison's tolerances (default 1e-6 and 1e-12).
    save_reference : path, optional
        Store each run's signals there (``save_reference/<scenario>`` with a criteria file).
    out : path, optional
        Write each run's files there (``out/<scenario>`` with a criteria file).
    junit, summary : path, optional
        Write a JUnit XML report; append a Markdown summary.

    Returns
    -------
    list of Outcome
        ``outcome.passed``, ``outcome.failures()`` (one line per violated requirement or
        signal out of tolerance), ``outcome.verdicts``, ``outcome.comparisons``,
        ``outcome.run``.
    """
    require = [require] if isinstance(require, str) else list(require)
    signals = [signals] if isinstance(signals, str) else signals
    try:
        argv = [] if criteria is not None else options_argv(options, where="check()",
                                                            check_keys=False)
    except CriteriaError as exc:
        raise UsageError(str(exc)) from None
    if criteria is not None:
        extra = {k: options[k] for k in ("fmus", "flavour", "pair", "controller", "plant", "param", "drive")
                 if k in options}
        unknown = sorted(set(options) - set(extra))
        if unknown:
            raise UsageError(f"check: {unknown[0]}: with a criteria file the scenario options "
                             "belong in the file (here only fmus, flavour, pair, controller, "
                             "plant and param)")
        argv = options_argv(extra, check_keys=False) + ["--criteria", str(criteria)]
    for flag, value in (("--reference", reference), ("--rtol", rtol), ("--atol", atol),
                        ("--save-reference", save_reference), ("--out", out),
                        ("--junit", junit), ("--summary", summary)):
        if value is not None:
            argv += [flag, str(value)]
    argv += [a for r in require for a in ("--require", r)]
    if signals:
        argv += ["--signals", ",".join(signals)]
    if criteria is None:
        argv += ["--name", name]
    return check_args(parse_options("check", argv))


# -- assertion helpers -------------------------------------------------------------------------

def assert_requirements(run_, *requirements):
    """Raise ``AssertionError`` naming each violated requirement (metric, limit, value, run).
    The requirements: texts (or lists of them) such as ``"overshoot_pct <= 3"``."""
    __tracebackhide__ = True
    requirements = [r for item in requirements
                    for r in ([item] if isinstance(item, (str, Requirement)) else item)]
    if not requirements:
        raise TypeError("assert_requirements: give at least one requirement, e.g. 'overshoot_pct <= 3'")
    failed = [v.message() for v in run_.check(*requirements) if not v.passed]
    if failed:
        raise AssertionError(f"{len(failed)} of {len(requirements)} requirements violated "
                             f"({run_.label}, status {run_.status}):\n" + "\n".join(failed))


def assert_reference(run_, reference, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, signals=None):
    """Raise ``AssertionError`` naming each signal out of tolerance (deviation, time,
    tolerance)."""
    __tracebackhide__ = True
    comparisons = compare(run_, reference, rtol, atol, signals)
    failed = [c.message() for c in comparisons if not c.passed]
    if failed:
        raise AssertionError(f"{len(failed)} of {len(comparisons)} signals differ from the "
                             f"reference {reference}:\n" + "\n".join(failed))


def assert_criteria(criteria, **options):
    """Check every scenario of a criteria file (:func:`check`'s options); raise
    ``AssertionError`` with one line per violated requirement, signal out of tolerance or
    failed run. Returns the outcomes when all pass."""
    __tracebackhide__ = True
    outcomes = check(criteria, **options)
    failed = [line for o in outcomes for line in o.failures()]
    if failed:
        bad = sum(not o.passed for o in outcomes)
        raise AssertionError(f"{bad} of {len(outcomes)} scenarios of {criteria} failed:\n"
                             + "\n".join(failed))
    return outcomes


# -- sweep -----------------------------------------------------------------------------------

@dataclass
class Sweep:
    """A sweep's rows (one dict per run, as runs.csv holds them: the key, the mode, the varied
    values, the metrics and the status) and its folder (runs.csv, summary.md, figures,
    manifest.json)."""

    rows: list
    folder: Path
    failed: int


def sweep(out, *, mode=None, vary=None, spread=None, monte_carlo=None, preset=None,
          workers=None, scheduler=None, **options) -> Sweep:
    """Many runs on Dask: ``multiscale-fmu sweep``, in a process of its own (a rerun into
    ``out`` skips the runs done). Raises :class:`UsageError` for a bad option, with the
    command's message; runs that failed are rows with a ``failed: ...`` status.

    Parameters
    ----------
    out : path
        The output folder.
    mode : str or list of str, optional
        The controller modes (default all four).
    vary : dict, optional
        ``{"plant.a11": [v1, v2, ...]}`` (or ``"x0.9,x1.1"``: factors of the start value); the
        runs are the product of the grids.
    spread : dict, optional
        ``{"plant.b2": "10%"}`` (or ``"normal:5%"``) for ``monte_carlo`` draws.
    preset : str, optional
        ``robustness``.
    **options
        The scenario options of :func:`run`.
    """
    import subprocess
    import sys

    from .studies.sweep import read_runs

    try:
        argv = options_argv(options, where="sweep()")
    except CriteriaError as exc:
        raise UsageError(str(exc)) from None
    modes = [mode] if isinstance(mode, str) else list(mode or [])
    argv += [a for m in modes for a in ("--mode", m)]
    for key, values in (vary or {}).items():
        text = values if isinstance(values, str) else ",".join(repr(v) if isinstance(v, float)
                                                               else str(v) for v in values)
        argv += ["--vary", f"{key}={text}"]
    argv += [a for key, value in (spread or {}).items() for a in ("--spread", f"{key}={value}")]
    for flag, value in (("--monte-carlo", monte_carlo), ("--preset", preset),
                        ("--workers", workers), ("--scheduler", scheduler)):
        if value is not None:
            argv += [flag, str(value)]
    argv += ["--out", str(out)]
    parse_options("sweep", argv)            # the parser's refusals, raised here
    # The sweep runs in a process of its own: its Dask workers are spawned processes, which
    # import the main module again, and the caller's script (unlike the command line) would
    # run once more in each of them.
    proc = subprocess.run([sys.executable, "-m", "multiscale_fmu", "sweep", *argv],
                          stderr=subprocess.PIPE, text=True)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    reason = lines[-1].split(": ", 1)[-1] if lines else f"exit status {proc.returncode}"
    if proc.returncode == 2:
        raise UsageError(reason)
    if proc.returncode in (130, 143):
        raise KeyboardInterrupt(reason)
    runs = Path(out) / "runs.csv"
    if proc.returncode not in (0, 1) or not runs.is_file():
        raise RunError(f"sweep: {reason}", None)
    rows = read_runs(runs)
    return Sweep(rows, Path(out), sum(str(r.get("status", "")).startswith("failed") for r in rows))
