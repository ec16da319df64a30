"""Fixed-step co-simulation of FMI 2.0 co-simulation FMUs, in the concepts of libcosim and FMPy.

* The **lifecycle** (instantiate, initialize, terminate, free) belongs to the
  caller; :func:`run` does it for the common case.
* An **algorithm** (:class:`Algorithm`, ``order`` Gauss-Seidel or Jacobi)
  steps initialized FMUs it does not own, over their connections.
* **Sources** drive the inputs no FMU feeds: ``{(instance, variable): array}``,
  sample k set before step k (setpoints, loads, noise; :mod:`.signals`).
* A **recorder** (:class:`Recorder`) is given every communication point and
  keeps every K-th row (and the last), in memory or appended to a CSV file.

Time is ``t_k = t0 + k h`` from the integer step counter. The two orders
(the README's co-simulation semantics):

* ``gauss-seidel``: the FMUs step one after the other in the given order; an
  input connected to an FMU earlier in the order gets that FMU's output from
  *this* step (the plant sees the command computed at ``t_k``);
* ``jacobi``: every FMU steps from the values exchanged at ``t_k`` (one step
  of delay in each connection, as in libcosim's fixed-step algorithm).

Row k of the record holds, for each FMU, the inputs set before step k and the
outputs read at ``t_k`` (after step k-1, or after initialization for k = 0);
``time`` first, then a column ``<instance>.<variable>`` per exchanged signal.
"""

import ctypes
import functools
import time
from dataclasses import dataclass, field

import numpy as np

from . import interrupts
from .fastloop import loop, ports_of
from .fmu import FmuError
from .progress import Progress
from .signals import Source

__all__ = ["Connection", "RunError", "Result", "Algorithm", "Recorder", "run", "ORDERS"]

ORDERS = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class Connection:
    """``src.src_var -> dst.dst_var``, by instance and variable name."""

    src: str
    src_var: str
    dst: str
    dst_var: str


@dataclass
class Result:
    """A recorded run: ``table`` is a structured array with ``time`` first."""

    table: np.ndarray
    order: str
    h: float
    messages: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)   # {instance: {name: value}} after initialization
    step_wall_s: float = float("nan")     # wall time of the stepping loop alone
    every: int = 1                        # the table keeps every K-th communication point

    def __getitem__(self, name):
        return self.table[name]

    @property
    def columns(self):
        return self.table.dtype.names


class RunError(RuntimeError):
    """The run stopped at a failed FMI call; ``partial`` holds the rows before it."""

    def __init__(self, message, partial):
        super().__init__(message)
        self.partial = partial


class _Port:
    """One FMU's exchange buffers: ``rows`` rows of inputs and of outputs, with flat ctypes views."""

    def __init__(self, fmu, inputs, rows):
        self.fmu = fmu
        self.inputs = list(inputs)
        self.outputs = [v.name for v in fmu.md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.n_in, self.n_out = len(self.inputs), len(self.outputs)
        self.IN = np.zeros((rows, self.n_in))
        self.OUT = np.zeros((rows, self.n_out))
        self.in_vrs = (ctypes.c_uint * max(1, self.n_in))(*[fmu.vr(v) for v in self.inputs])
        self.out_vrs = (ctypes.c_uint * max(1, self.n_out))(*[fmu.vr(v) for v in self.outputs])
        self.in_flat = (ctypes.c_double * max(1, self.IN.size)).from_buffer(self.IN)
        self.out_flat = (ctypes.c_double * max(1, self.OUT.size)).from_buffer(self.OUT)
        # Boolean outputs (the plant's at_stop), recorded as 0/1 columns after the Reals
        self.bool_outputs = [v.name for v in fmu.md.modelVariables
                             if v.causality == "output" and v.type == "Boolean"]
        self.n_bout = len(self.bool_outputs)
        self.BOUT = np.zeros((rows, max(1, self.n_bout)), dtype=np.intc)
        self.bout_vrs = (ctypes.c_uint * max(1, self.n_bout))(*[fmu.vr(v) for v in self.bool_outputs])
        self.bout_flat = (ctypes.c_int * max(1, self.BOUT.size)).from_buffer(self.BOUT)
        self.links = []          # (input column, source port, source column, same-step)


class Algorithm:
    """Steps initialized FMUs over their connections, with sources on the other inputs.

    Parameters
    ----------
    fmus : list of :class:`~.fmu.Fmu`
        Initialized instances, in Gauss-Seidel order.
    connections : list of :class:`Connection`
    sources : dict
        ``{(instance, variable): array or Source}``: arrays of at least
        ``n_steps`` samples, or :class:`~.signals.Source` objects drawn
        chunk by chunk (for runs too long to hold a signal whole).
    h, t0 : float
        Communication step and start time.
    order : {"gauss-seidel", "jacobi"}
    rows : int
        Rows of the exchange buffers, a ring: ``n_steps + 1`` to keep the
        whole run in them (the recorder then copies nothing), or fewer (the
        recorder keeps what it wants of each chunk of ``rows - 1`` steps).
    """

    def __init__(self, fmus, connections, sources, h, n_steps, order="gauss-seidel", t0=0.0, rows=None):
        if order not in ORDERS:
            raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
        if not h > 0:
            raise ValueError(f"step size must be > 0, got {h!r}")
        by_name = {f.name: f for f in fmus}
        position = {f.name: i for i, f in enumerate(fmus)}
        for c in connections:
            for inst in (c.src, c.dst):
                if inst not in by_name:
                    raise KeyError(f"connection {c}: no instance {inst!r}")
        self.n_steps, self._by_name = n_steps, by_name
        self._check(sources)
        rows = n_steps + 1 if rows is None else max(2, int(rows))
        self.fmus, self.h, self.t0, self.order, self.rows = list(fmus), h, t0, order, rows
        self.ports = {}
        for f in fmus:
            inputs = [c.dst_var for c in connections if c.dst == f.name]
            inputs += [var for (inst, var) in sources if inst == f.name and var not in inputs]
            self.ports[f.name] = _Port(f, inputs, rows)
        for c in connections:
            dst, src = self.ports[c.dst], self.ports[c.src]
            same_step = order == "gauss-seidel" and position[c.src] < position[c.dst]
            dst.links.append((dst.inputs.index(c.dst_var), src, src.outputs.index(c.src_var), same_step))
        # each source is copied (or drawn, a Source) chunk by chunk into its buffer
        self.chunk = max(1, min(rows - 1, n_steps))
        self.source_keys = list(sources)
        self.sources = [(self.ports[inst].inputs.index(var), self.ports[inst],
                         values if isinstance(values, Source) else np.asarray(values, dtype=float),
                         np.zeros(self.chunk))
                        for (inst, var), values in sources.items()]
        self.sequence = [self.ports[f.name] for f in fmus]
        self._c_ports = None

    def _check(self, sources):
        for (inst, var), values in sources.items():
            if inst not in self._by_name:
                raise KeyError(f"signal {inst}.{var}: no instance {inst!r}")
            if not isinstance(values, Source) and len(values) < self.n_steps:
                raise ValueError(f"signal {inst}.{var}: {len(values)} samples for {self.n_steps} steps")

    def rebind(self, sources):
        """The next run of the same shape: new values (arrays or sources) for the same inputs,
        in the same order; the buffers and their C description are kept (a
        :class:`~.session.Session`'s runs)."""
        if list(sources) != self.source_keys:
            raise ValueError(f"rebind: signals {list(sources)}, the algorithm has {self.source_keys}")
        self._check(sources)
        self.sources = [(col, port, values if isinstance(values, Source) else
                         np.asarray(values, dtype=float), buf)
                        for (col, port, _, buf), values in zip(self.sources, sources.values())]

    def c_ports(self):
        """The compiled loop's description of the ports (:func:`~.fastloop.ports_of`), made once
        and again only if an FMU's instance changed."""
        components = tuple(p.fmu.component for p in self.sequence)
        if self._c_ports is None or self._c_ports[0] != components:
            self._c_ports = (components, *ports_of(self))
        return self._c_ports[1]

    def read_outputs(self, k=0):
        """Outputs at ``t_k`` into row k (after initialization: k = 0)."""
        for p in self.sequence:
            row = k % self.rows
            p.fmu.get_real_at(p.out_vrs, ctypes.addressof(p.out_flat) + 8 * row * p.n_out, p.n_out)
            if p.n_bout:
                p.fmu.get_boolean_at(p.bout_vrs, ctypes.addressof(p.bout_flat) + 4 * row * p.n_bout,
                                     p.n_bout)

    def steps(self, k_from, k_to, recorder=None, progress=None, realtime=None):
        """Communication steps ``k_from .. k_to - 1``; raises FmuError at a failed call, and
        :class:`~.interrupts.Interrupted` between two chunks if a signal is pending.

        ``progress``: a callable given ``(done, total)`` after each chunk (a
        :class:`~.progress.Progress`). The steps run in chunks of at most ``rows - 1`` (the
        ring's rows) and :data:`~.interrupts.CHUNK`;
        after each, ``recorder.keep_range(a, b)`` is given its completed steps
        (also those before a failed call). The loop is the compiled one of
        :mod:`.fastloop` where a C compiler exists and every FMU's wrapper takes it
        (``COMPILED_LOOP``: its FMI version's prototypes), else the same calls from Python.
        ``realtime``: a :class:`~.realtime.Config`: the steps against the wall clock, in one
        chunk (the buffers must hold the whole run); their :class:`~.realtime.Timing` is
        ``self.timing``.
        """
        if realtime is not None:
            return self._realtime_steps(k_from, k_to, recorder, realtime)
        fast = loop() if all(p.fmu.COMPILED_LOOP for p in self.sequence) else None
        ports = self.c_ports() if fast is not None else None
        which, status = ctypes.c_int(0), ctypes.c_int(0)
        chunk = min(self.chunk, interrupts.CHUNK)      # a pending signal is seen between chunks
        k = k_from
        while k < k_to:
            end = min(k + chunk, k_to)
            for _, _, values, buf in self.sources:
                buf[:end - k] = values.take(end - k) if isinstance(values, Source) else values[k:end]
            if fast is not None:
                failed = fast(ports, len(self.sequence), k, end, self.rows, k, self.t0, self.h,
                              ctypes.byref(which), ctypes.byref(status))
                culprit = self.sequence[which.value // 4].fmu if failed >= 0 else None
                failure = None if failed < 0 else (failed, culprit, culprit.CALLS[which.value % 4],
                                                   status.value)
            else:
                failure = self._python_steps(k, end, k)
            done = end if failure is None else failure[0]
            if recorder is not None:
                recorder.keep_range(k, done)
            if failure is not None:
                _, fmu, function, code = failure
                fmu.check(function, code)
            k = end
            if progress:
                progress(k, k_to)
            interrupts.check()

    def _realtime_steps(self, k_from, k_to, recorder, config):
        from . import realtime

        if self.rows < k_to - k_from + 1 or any(isinstance(v, Source) for _, _, v, _ in self.sources):
            raise ValueError("a realtime run keeps the whole record: rows = n_steps + 1, array signals")
        if not all(p.fmu.COMPILED_LOOP for p in self.sequence):
            raise ValueError("a realtime run needs FMUs the compiled loop can step (FMI 2.0, or "
                             "FMI 3.0 without Event Mode or Scheduled Execution)")
        failure, self.timing = realtime.steps(self, k_from, k_to, config)
        done = k_from + self.timing.cycles if failure is None else failure[0]
        if recorder is not None:
            recorder.keep_range(k_from, done)
        if failure is not None:
            _, fmu, function, code = failure
            fmu.check(function, code)
        interrupts.check()

    def _python_steps(self, k_from, k_to, k_base):
        """The loop of fastloop.c in Python: None, or (step, fmu, function, status) of a failure."""
        R, t0, h = self.rows, self.t0, self.h
        plan = [(p.fmu, *p.fmu.raw_calls(), p.in_vrs, p.out_vrs, p.n_in, p.n_out, p.in_flat,
                 ctypes.addressof(p.in_flat), ctypes.addressof(p.out_flat), 8 * p.n_in, 8 * p.n_out,
                 [(col, src.out_flat, src.n_out, scol, same) for col, src, scol, same in p.links],
                 [(col, buf) for col, port, _, buf in self.sources if port is p],
                 p.bout_vrs, p.n_bout, ctypes.addressof(p.bout_flat), 4 * p.n_bout)
                for p in self.sequence]
        for k in range(k_from, k_to):
            t = t0 + k * h
            row, nxt = k % R, (k + 1) % R
            for (fmu, comp, set_real, do_step, get_real, get_boolean, in_vrs, out_vrs, n_in, n_out,
                 in_flat, in_addr, out_addr, in_stride, out_stride, links, sources, bout_vrs,
                 n_bout, bout_addr, bout_stride) in plan:
                base = row * n_in
                for col, buf in sources:
                    in_flat[base + col] = buf[k - k_base]
                for col, src_flat, src_n, scol, same in links:
                    in_flat[base + col] = src_flat[(nxt if same else row) * src_n + scol]
                s = set_real(comp, in_vrs, n_in, in_addr + row * in_stride)
                if s > 1:
                    return k, fmu, fmu.CALLS[0], s
                s = do_step(comp, t, h, 1)
                if s > 1:
                    return k, fmu, fmu.CALLS[1], s
                s = get_real(comp, out_vrs, n_out, out_addr + nxt * out_stride)
                if s > 1:
                    return k, fmu, fmu.CALLS[2], s
                if n_bout:
                    s = get_boolean(comp, bout_vrs, n_bout, bout_addr + nxt * bout_stride)
                    if s > 1:
                        return k, fmu, fmu.CALLS[3], s
        return None

    def columns(self):
        """The names of a record row's columns, ``time`` excluded: per FMU in order its inputs,
        Real outputs and Boolean outputs (``<instance>.<variable>``)."""
        return [f"{p.fmu.name}.{var}" for p in self.sequence
                for var in (*p.inputs, *p.outputs, *p.bool_outputs)]


class Recorder:
    """Keeps the rows of a run: every ``every``-th communication point and the last.

    Parameters
    ----------
    algorithm : Algorithm
    n_steps : int
    every : int
        Keep row k if ``k % every == 0`` or it is the last.
    stream : path, optional
        Append the kept rows to this CSV file (header first) as the chunks
        come instead of keeping them; :meth:`table` then holds none. Memory
        stays that of the algorithm's ring, whatever the run's length.
    observers : list of callables, optional
        Each is given ``(steps, rows)`` of every chunk: all its steps (not
        only the kept ones) and their rows (``time`` first, then the columns
        of :meth:`Algorithm.columns`), for statistics of the whole run.
    preview : int
        With ``stream``: also keep about this many rows, evenly spaced, in
        :meth:`table` (for a figure of the run).
    """

    def __init__(self, algorithm, n_steps, every=1, stream=None, observers=(), preview=0):
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every!r}")
        self.alg, self.n, self.every, self.stream = algorithm, n_steps, int(every), stream
        self.observers = list(observers)
        self.names = algorithm.columns()
        self.direct = algorithm.rows >= n_steps + 1 and every == 1 and stream is None
        self.preview_every = max(1, -(-n_steps // preview)) if stream is not None and preview else 0
        self._chunks = []
        self._file = None
        self.last = -1                # the latest step kept

    def _rows(self, steps, index=None, extra=0):
        """Rows of the given steps (still in the ring; ``index``: their rows in it, default
        ``steps % rows``): time, then the columns, then ``extra`` columns of NaN."""
        index = steps % self.alg.rows if index is None else index
        block = np.empty((steps.size, len(self.names) + 1 + extra))
        block[:, 0] = self.alg.t0 + steps * self.alg.h
        col = 1
        for p in self.alg.sequence:
            block[:, col:col + p.n_in] = p.IN[index]
            col += p.n_in
            block[:, col:col + p.n_out] = p.OUT[index]
            col += p.n_out
            block[:, col:col + p.n_bout] = p.BOUT[index, :p.n_bout] != 0
            col += p.n_bout
        block[:, col:] = np.nan
        return block

    def keep_range(self, a, b):
        """Steps ``a .. b-1`` are complete: keep (or stream) their rows that are to be kept."""
        if b <= a:
            return
        self.last = b - 1
        steps = np.arange(a, b)
        if self.observers:
            block = self._rows(steps)
            for observe in self.observers:
                observe(steps, block)
        if self.direct:
            return
        kept = steps[(steps % self.every == 0) | (steps == self.n - 1)]
        if kept.size == 0:
            return
        block = self._rows(kept)
        if self.stream is None:
            self._chunks.append(block)
            return
        if self._file is None:
            self._file = open(self.stream, "w")
            self._file.write(",".join(["time"] + self.names) + "\n")
        np.savetxt(self._file, block, delimiter=",", fmt="%.17g")
        if self.preview_every:
            shown = steps[(steps % self.preview_every == 0) | (steps == self.n - 1)]
            if shown.size:
                self._chunks.append(self._rows(shown))

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None

    def table(self, rows=None, extra=()):
        """The kept rows as a structured array of float64 columns: ``time``, the columns, then
        the ``extra`` columns, NaN for the caller to fill (``rows``: how many steps were done,
        direct mode)."""
        if self.direct:
            rows = self.last + 1 if rows is None else rows
            block = self._rows(np.arange(rows), slice(0, rows), len(extra))
        else:
            width = len(self.names) + 1
            data = np.vstack(self._chunks) if self._chunks else np.zeros((0, width))
            block = np.full((len(data), width + len(extra)), np.nan)
            block[:, :width] = data
        return block.view(_dtype(("time", *self.names, *extra)))[:, 0]


@functools.lru_cache(maxsize=64)
def _dtype(names):
    """The record's structured type (made once: a dtype of some twenty fields costs ~40 us)."""
    return np.dtype([(n, "f8") for n in names])


#: Rows of the ring buffers of a run that does not keep every row in them.
RING = 4097


def run(fmus, connections, signals, h, n_steps, order="gauss-seidel", t0=0.0,
        start_values=None, progress=False, every=1, stream=None, observers=(), preview=0,
        realtime=None, extra_columns=(), session=None):
    """Initialize the FMUs, run ``n_steps`` communication steps, free them: the common lifecycle.

    Parameters
    ----------
    fmus : list of :class:`~.fmu.Fmu`
        Instances in Gauss-Seidel order; each is initialized here and closed
        at the end, also after a failure (with a ``session``: reset for its next run if this
        one completed).
    connections, signals, h, n_steps, order, t0
        As for :class:`Algorithm` (``signals``: its sources).
    start_values : dict, optional
        ``{instance: {variable: value}}`` set in initialization mode.
    every, stream, observers, preview
        As for :class:`Recorder`.
    realtime : :class:`~.realtime.Config`, optional
        Step against the wall clock (the result's ``timing``: :class:`~.realtime.Timing`).
    extra_columns : sequence of str
        Further columns of the result's table (NaN), for the caller to fill (the loop's).
    session : :class:`~.session.Session`, optional
        Keep the FMUs' instances (reset, not freed, after a run that completed) and the
        exchange buffers for the session's next run.

    Returns
    -------
    Result

    Raises
    ------
    RunError
        An FMI call failed; the message names the instance, function, status
        and the FMU's reason; ``partial`` holds the rows recorded before.
    """
    direct = every == 1 and stream is None
    make = Algorithm if session is None else session.algorithm
    alg = make(fmus, connections, signals, h, n_steps, order, t0,
               rows=n_steps + 1 if direct else min(RING, n_steps + 1))
    recorder = Recorder(alg, n_steps, every, stream, observers, preview)
    bar = Progress("co-simulation", n_steps, "steps") if progress else None
    k, values, completed = 0, {}, False
    with interrupts.deferred():
        try:
            start_values = start_values or {}
            for f in fmus:
                f.initialize(t0, start_values.get(f.name))
            alg.read_outputs(0)
            values = {f.name: f.parameter_values() for f in fmus}
            interrupts.check()
            wall0 = time.perf_counter()
            alg.steps(0, n_steps, recorder, None if realtime else bar, realtime=realtime)
            step_wall = time.perf_counter() - wall0
            completed = True
        except (FmuError, interrupts.Interrupted) as exc:
            k = recorder.last + 1
            recorder.close()
            partial = _result(recorder.table(k if direct else None, extra_columns), order, h, fmus,
                              every)
            partial.parameters = values
            partial.timing = getattr(alg, "timing", None)
            where = f" at t = {t0 + k * h:.6g} s (step {k} of {n_steps})"
            if interrupts.pending() is not None:     # a second signal, inside an FMU
                raise interrupts.Interrupted(interrupts.pending(), where, partial) from None
            raise RunError(f"at t = {t0 + k * h:.6g} s (step {k}): {exc}", partial) from None
        finally:
            if bar is not None:
                bar.close()
            for f in fmus:
                if session is None:
                    f.close()
                else:
                    session.release(f, completed)
    recorder.close()
    result = _result(recorder.table(n_steps if direct else None, extra_columns), order, h, fmus,
                     every)
    result.step_wall_s = step_wall
    result.parameters = values
    result.timing = getattr(alg, "timing", None)
    interrupts.check(" after the run's last step", result)   # a signal while the FMUs closed
    return result


def _result(table, order, h, fmus, every=1):
    return Result(table=table, order=order, h=h, messages={f.name: list(f.messages) for f in fmus},
                  every=every)
