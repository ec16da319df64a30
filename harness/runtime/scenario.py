"""The closed loop of the paper's Fig. 1 as a co-simulation of a controller FMU and a plant FMU.

Connections by name (:mod:`harness.loop`): ``plant.y_pos -> controller.y_pos``
... (scalar interface) or ``plant.y[j] -> controller.y[j]``, ``controller.u[k]
-> plant.u[k]`` (a spec pair). Signals: the setpoints ``controller.r`` (or
``r[i]``), the loads ``plant.d`` (or ``d[k]``) and the measurement noise
``plant.n_pos``, ``plant.n_vel`` (or ``n[j]``). The noise set before step k is
the sample that belongs to the end of the step, ``n(t_{k+1})``; ``n(t_0)`` is
the start value, so that ``y(t_k) = x(t_k) + n(t_k)`` for every k.

The result table gets three derived columns for the stepped channel:
``loop.r`` (its setpoint), ``loop.y`` (its true tracked output ``C' x``) and
``loop.u`` (the command with the largest peak).
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...control.law import MODE_TABLE

from . import signals as sig
from .fmu import Fmu, model_description
from .loop import loop_signals
from .interrupts import Interrupted
from .master import RunError, run
from .metrics import load_metrics, step_metrics

__all__ = ["H", "Scenario", "simulate", "fmu_paths", "scenario_paths", "window_metrics",
           "segment_metrics", "MODES", "FLAVOURS", "MissingFmuError", "LOOP_COLUMNS"]

#: Rows a streamed run keeps in memory for its figure.
PREVIEW = 5000
#: Communication step of the paper's DSP: 5 kHz.
H = 2e-4

#: Mode names (the command line's) -> the controller's ``mode``, from the control core's table.
MODES = {name: value for value, (name, _, _) in MODE_TABLE.items()}
LABELS = {name: label for _, (name, label, _) in MODE_TABLE.items()}
FLAVOURS = {"python": "", "native": "Native"}
#: The FMUs of the first version's scalar interface (the paper's x-axis).
SCALAR_PAIR = ("MultiscaleController", "MaglevPlant")


@dataclass
class Scenario:
    """A setpoint step with optional load steps and measurement noise.

    The setpoint of tracked output ``channel`` (1-based) steps from 0 to
    ``amplitude`` at ``step_time``; ``setpoints`` are further ``(time, value)``
    changes of it (a step sequence). ``loads`` are ``(time, value)`` steps on
    load input ``load_channel``; noise is white Gaussian, seeded:
    ``noise_pos``, ``noise_vel`` on the first two measured states, ``noise``
    ``{state index (1-based): sigma}`` on any; ``band_load`` adds seeded
    band-limited random load ``(sigma, cutoff_hz)``. ``drive``: how an FMI 3.0 controller's
    input Clock is ticked (``cs``: inside fmi3DoStep; ``event``: Event Mode at each
    communication point; ``scheduled``: Scheduled Execution). ``pair``: the spec name
    of a structured pair (``<pair>Controller.fmu``, ``<pair>Plant.fmu``);
    None for the paper's scalar FMUs. ``q_int`` is set on the scalar
    controller only (a spec controller has ``Q[a,b]``: use ``controller``).
    """

    mode: str = "multiscale"
    amplitude: float = 1e-3
    duration: float = 0.3
    step_time: float = 0.0
    q_int: float = 1e12
    order: str = "gauss-seidel"
    noise_pos: float = 0.0
    noise_vel: float = 0.0
    noise: dict = field(default_factory=dict)
    loads: list = field(default_factory=list)
    setpoints: list = field(default_factory=list)
    band_load: tuple = None
    seed: int = 0
    h: float = H
    controller: dict = field(default_factory=dict)
    plant: dict = field(default_factory=dict)
    flavour: str = "python"
    pair: str = None
    channel: int = 1
    load_channel: int = 1
    controller_fmu: str = None      # another controller FMU with a compatible interface
    plant_fmu: str = None           # another plant FMU
    drive: str = "cs"               # an FMI 3.0 controller's clock: cs, event or scheduled

    @property
    def n_steps(self):
        """Steps covering [0, duration]: one row per t_k, t_N = duration."""
        return int(round(self.duration / self.h)) + 1

    def label(self):
        name = LABELS.get(self.mode, self.mode)
        return name if self.pair else f"{name} (q_int = {self.q_int:g})"


def fmu_paths(fmu_dir, flavour="python", pair=None):
    """Paths of a pair's controller and plant FMU in ``fmu_dir``: ``{"controller": ..., "plant": ...}``.

    ``python``: the pythonfmu FMUs; ``native``: the C FMUs. ``pair``: a spec
    name (``build --spec``), or None for the paper's scalar FMUs.
    """
    if flavour not in FLAVOURS:
        raise ValueError(f"flavour must be one of {sorted(FLAVOURS)}, got {flavour!r}")
    fmu_dir = Path(fmu_dir)
    suffix = FLAVOURS[flavour]
    names = SCALAR_PAIR if pair is None else (f"{pair}Controller", f"{pair}Plant")
    paths = {kind: fmu_dir / f"{name}{suffix}.fmu" for kind, name in zip(("controller", "plant"), names)}
    for path in paths.values():
        if not path.is_file():
            raise MissingFmuError(path, pair, bool(suffix))
    return paths


class MissingFmuError(FileNotFoundError):
    """An FMU of the pair is not in the folder: ``path``; ``pair`` (None: the paper's FMUs) and
    ``native`` say which build makes it (:meth:`build_arguments`)."""

    def __init__(self, path, pair, native):
        self.path, self.pair, self.native = Path(path), pair, native
        super().__init__(f"{path} not found: build it first (build {self.build_arguments()})")

    def build_arguments(self):
        """The arguments of the build command that makes the missing FMU."""
        if self.pair is not None:
            return f"--spec <the spec file of {self.pair}>"
        return "--native" if self.native else ""


def scenario_paths(sc, fmu_dir):
    """The scenario's two FMUs: its own files if given, else the pair's in ``fmu_dir``."""
    if sc.controller_fmu and sc.plant_fmu:
        return {"controller": Path(sc.controller_fmu), "plant": Path(sc.plant_fmu)}
    paths = fmu_paths(fmu_dir, sc.flavour, sc.pair)
    if sc.controller_fmu:
        paths["controller"] = Path(sc.controller_fmu)
    if sc.plant_fmu:
        paths["plant"] = Path(sc.plant_fmu)
    return paths


def simulate(sc, fmu_dir, progress=False, every=1, stream=None, realtime=None, session=None):
    """Run the scenario; return :class:`~multiscale_fmu.harness.runtime.master.Result` (raises RunError).

    ``every``: keep every K-th communication point (and the last); ``stream``:
    write the kept rows to this CSV file instead of keeping them (the table
    then holds a preview of at most about PREVIEW rows). Either way the signals
    are drawn chunk by chunk and ``step``'s metrics are computed on every row
    as the run goes (``result.metrics``), so a long run's memory stays small
    and its metrics are those of the whole record. ``realtime``: a
    :class:`~.realtime.Config`: the steps against the wall clock (the signals drawn whole
    first; the result's ``timing``). ``session``: a :class:`~.session.Session` whose
    instances and buffers the run uses and keeps (many runs in one process: a sweep).
    """
    if sc.mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {sc.mode!r}")
    paths = scenario_paths(sc, fmu_dir)
    n = sc.n_steps
    mds = {kind: model_description(path) for kind, path in paths.items()}
    start = {"mode": MODES[sc.mode]}
    if any(v.name == "q_int" for v in mds["controller"].modelVariables):
        start["q_int"] = sc.q_int
    loop = (loop_signals if session is None else session.loop)(mds["controller"], mds["plant"])
    for what, index, names in (("channel", sc.channel, loop.setpoints),
                               ("load_channel", sc.load_channel, loop.loads)):
        if not 1 <= index <= len(names):
            raise ValueError(f"{what} must lie in 1..{len(names)}, got {index}")

    # the signals, drawn chunk by chunk (the same samples as signals' array functions)
    d = sig.Piecewise(sc.h, sc.loads, add=True)
    if sc.band_load:
        sigma, cutoff = sc.band_load
        d = sig.SumSource(d, sig.BandSource(sc.h, sigma, cutoff, sc.seed, channel=2))
    sigmas = dict(sc.noise)
    sigmas.setdefault(1, sc.noise_pos)
    sigmas.setdefault(2, sc.noise_vel)
    signals = {("controller", loop.setpoints[sc.channel - 1]):
               sig.Piecewise(sc.h, [(sc.step_time, sc.amplitude)] + list(sc.setpoints)),
               ("plant", loop.loads[sc.load_channel - 1]): d}
    start_plant = {}
    for j, name in enumerate(loop.noises):
        if sigmas.get(j + 1, 0.0):
            noise = sig.WhiteSource(sigmas[j + 1], sc.seed, channel=j if j < 2 else j + 1)
            start_plant[name] = float(noise.take(1)[0])        # n(t_0); the inputs: n(t_(k+1))
            signals[("plant", name)] = noise
        elif not loop.structured:                               # the scalar loop records both
            signals[("plant", name)] = sig.Piecewise(sc.h, [])
    observers = []
    long_run = every > 1 or stream is not None
    if long_run:
        from .streaming import StreamingMetrics

        names = [f"{inst}.{v}" for inst in ("controller", "plant")
                 for v in _inputs_outputs(mds[inst], loop, signals, inst)]
        observers.append(StreamingMetrics(sc, loop, names, n, _Cp(loop, sc)))
    if realtime is not None:               # drawn whole: the loop must not stop to draw them
        signals = {key: source.take(n) for key, source in signals.items()}
    open_fmu = Fmu if session is None else session.fmu
    controller = open_fmu(paths["controller"], "controller", dict(start, **sc.controller), drive=sc.drive)
    try:
        plant = open_fmu(paths["plant"], "plant", dict(sc.plant))
    except Exception:
        if session is not None:
            session.release(controller, True)       # never initialized: kept as it was
        raise
    try:
        result = run([controller, plant], list(loop.connections), signals, sc.h, n, order=sc.order,
                     start_values={"plant": start_plant}, progress=progress, every=every,
                     stream=stream, observers=observers, preview=PREVIEW if stream is not None else 0,
                     realtime=realtime, extra_columns=LOOP_COLUMNS, session=session)
    except (RunError, Interrupted) as exc:     # the rows before it, with the loop's columns too
        if exc.partial is not None:
            exc.partial = _with_loop_columns(exc.partial, loop, sc)
            exc.partial.scenario = sc
        raise
    result = _with_loop_columns(result, loop, sc)
    result.scenario = sc
    if observers:
        result.metrics = observers[0]
    return result


#: The columns the scenario adds to the record: the stepped channel's setpoint, its true
#: tracked output and the command with the largest peak.
LOOP_COLUMNS = ("loop.r", "loop.y", "loop.u")


def _inputs_outputs(md, loop, signals, inst):
    """The record's columns of one FMU (its model description), as the master orders them:
    inputs, then Real outputs, then Boolean outputs."""
    inputs = [c.dst_var for c in loop.connections if c.dst == inst]
    inputs += [var for (i, var) in signals if i == inst and var not in inputs]
    outputs = [v.name for kind in ("Real", "Boolean") for v in md.modelVariables
               if v.causality == "output" and v.type == kind]
    return inputs + outputs


def _Cp(loop, sc):
    """The tracked outputs of the scenario's controller (its Cp parameters may be set)."""
    Cp = loop.Cp.copy()
    for (i, j), _ in np.ndenumerate(Cp):
        Cp[i, j] = sc.controller.get(f"Cp[{i + 1},{j + 1}]", Cp[i, j])
    return Cp


def _with_loop_columns(result, loop, sc):
    """Fill the record's :data:`LOOP_COLUMNS` (made by the master, NaN) and name its signals."""
    table = result.table
    u = [table[f"plant.{c}"] for c in loop.commands]
    peak = int(np.argmax([np.max(np.abs(x)) if len(x) else 0.0 for x in u]))
    table["loop.r"] = table[f"controller.{loop.setpoints[sc.channel - 1]}"]
    table["loop.y"] = loop.tracked(table, sc.channel, _Cp(loop, sc))
    table["loop.u"] = u[peak]
    result.loop = loop
    result.units = {"y": loop.unit(loop.setpoints[sc.channel - 1]), "u": loop.unit(loop.commands[peak]),
                    "d": loop.unit(loop.loads[sc.load_channel - 1])}
    result.names = {"y": loop.setpoints[sc.channel - 1].replace("r", "y", 1) if loop.structured else "y",
                    "u": loop.commands[peak], "d": loop.loads[sc.load_channel - 1]}
    return result


def _rows_from(t, at):
    """The first row with ``t >= at - 1e-12`` (the record's times increase): a window's bound."""
    return int(np.searchsorted(t, at - 1e-12, side="left"))


def _step(result, start, stop, y0, target, t_step):
    """:func:`~.metrics.step_metrics` of rows ``start:stop`` of the record, computed once per
    record and arguments (a step's window and its first setpoint segment are often one)."""
    memo = result.__dict__.setdefault("_step_metrics", {})
    key = (start, stop, float(y0), float(target), float(t_step))
    if key not in memo:
        t, y, u = result["time"], result["loop.y"], result["loop.u"]
        memo[key] = step_metrics(t[start:stop], y[start:stop], u[start:stop], y0=y0, target=target,
                                 t_step=t_step)
    return dict(memo[key])


def window_metrics(sc, result):
    """Step metrics of the stepped output over [step_time, first load or setpoint change) and
    load metrics after each load (``load<i>_...``); all segments in ``segment_metrics``."""
    if getattr(result, "metrics", None) is not None:        # a long run: computed as it went
        return result.metrics.window_metrics()
    t = result["time"]
    y = result["loop.y"]
    end = min([at for at, _ in sc.loads + sc.setpoints] + [t[-1] + sc.h])
    out = _step(result, 0, _rows_from(t, end), y[0], sc.amplitude, sc.step_time)
    for i, (at, value, lm) in enumerate(_load_windows(sc, result)):
        out.update({f"load{i + 1}_{k}": v for k, v in lm.items()})
    if "plant.at_stop" in result.columns:   # the plant's Boolean output: steps ended at a stop
        out["time_at_stop_s"] = float(np.count_nonzero(result["plant.at_stop"][1:]) * sc.h)
    return out


def _events(sc):
    return sorted([at for at, _ in sc.loads] + [at for at, _ in sc.setpoints] + [sc.step_time])


def _load_windows(sc, result):
    t, y, r = result["time"], result["loop.y"], result["loop.r"]
    events = _events(sc)
    for at, value in sorted(sc.loads):
        nxt = min([e for e in events if e > at + 1e-12] + [t[-1] + sc.h])
        start, stop = _rows_from(t, at), _rows_from(t, nxt)
        if stop - start > 1:               # a partial record may end before the load
            yield at, value, load_metrics(t[start:stop], y[start:stop], r[start], at)


def segment_metrics(sc, result):
    """One row per event: each setpoint change (step metrics from the previous setpoint to the
    new one, up to the next event) and each load (load metrics). ``[(label, metrics)]``."""
    if getattr(result, "metrics", None) is not None:
        return result.metrics.segment_metrics()
    t = result["time"]
    rows = []
    changes = [(sc.step_time, sc.amplitude)] + sorted(sc.setpoints)
    previous = 0.0
    events = _events(sc)
    for at, target in changes:
        nxt = min([e for e in events if e > at + 1e-12] + [t[-1] + sc.h])
        start, stop = _rows_from(t, at), _rows_from(t, nxt)
        if target != previous and stop - start > 1:
            rows.append((f"setpoint {previous:g} -> {target:g} at {at:g} s",
                         _step(result, start, stop, previous, target, at)))
        previous = target
    for at, value, lm in _load_windows(sc, result):
        rows.append((f"load {value:g} at {at:g} s", lm))
    return rows
