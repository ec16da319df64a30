"""Fixed-step co-simulation master for FMI 2.0 co-simulation FMUs.

Time is ``t_k = t0 + k h`` from the integer step counter. Two orders
(DESIGN.md section 5):

* ``gauss-seidel``: the FMUs step one after the other in the given order;
  an input connected to an FMU earlier in the order gets that FMU's output
  from *this* step (the plant sees the command computed at ``t_k``).
* ``jacobi``: every FMU steps from the values exchanged at ``t_k``; an input
  connected to any FMU gets its output from before this step (one step of
  delay in each connection, as in libcosim's fixed-step algorithm).

Record: for each FMU, ``IN[k]`` holds the inputs set before step k and
``OUT[k]`` the outputs read at ``t_k`` (after step k-1, or after
initialization for k = 0). The result table has one row per step, with
``time`` first and a column ``<instance>.<variable>`` for every exchanged
signal.
"""

import ctypes
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .fmu import FmuError

__all__ = ["Connection", "RunError", "Result", "run", "ORDERS"]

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
    """Recorded run: ``table`` is a structured array with ``time`` first."""

    table: np.ndarray
    order: str
    h: float
    messages: dict = field(default_factory=dict)
    step_wall_s: float = float("nan")     # wall time of the stepping loop alone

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


class _Plan:
    """Per-FMU buffers: inputs and outputs as float64 arrays with flat ctypes views."""

    def __init__(self, fmu, inputs, n):
        self.fmu = fmu
        self.inputs = list(inputs)
        self.outputs = [v.name for v in fmu.md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.n_in, self.n_out = len(self.inputs), len(self.outputs)
        self.IN = np.zeros((n, self.n_in))
        self.OUT = np.zeros((n + 1, self.n_out))
        self.in_vrs = (ctypes.c_uint * max(1, self.n_in))(*[fmu.vr(v) for v in self.inputs])
        self.out_vrs = (ctypes.c_uint * max(1, self.n_out))(*[fmu.vr(v) for v in self.outputs])
        self.in_flat = (ctypes.c_double * self.IN.size).from_buffer(self.IN)
        self.out_flat = (ctypes.c_double * self.OUT.size).from_buffer(self.OUT)
        self.links = []          # (input column, source plan, source column, lag)

    def column(self, name):
        return self.inputs.index(name)


def _progress(k, n, state):
    pct = (100 * k) // n
    if pct != state[0]:
        state[0] = pct
        bar = "#" * (pct // 4)
        sys.stderr.write(f"\r  co-simulation [{bar:<25}] {pct:3d}% ")
        sys.stderr.flush()


def run(fmus, connections, signals, h, n_steps, order="gauss-seidel", t0=0.0,
        start_values=None, progress=False):
    """Initialize the FMUs, run ``n_steps`` communication steps, free them.

    Parameters
    ----------
    fmus : list of :class:`harness.fmu.Fmu`
        Instances in Gauss-Seidel order; each is initialized here and closed
        at the end, also after a failure.
    connections : list of :class:`Connection`
    signals : dict
        ``{(instance, variable): array}``: the value set before step k is
        ``array[k]``; length at least ``n_steps``.
    h : float
        Communication step size.
    start_values : dict, optional
        ``{instance: {variable: value}}`` set in initialization mode (the
        signals' values at t0 for inputs that need one, for instance).

    Returns
    -------
    Result

    Raises
    ------
    RunError
        An FMI call failed; the message names the instance, function, status
        and the FMU's reason; ``partial`` holds the rows computed before.
    """
    # Check the arguments
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    if not (h > 0):
        raise ValueError(f"step size must be > 0, got {h!r}")
    by_name = {f.name: f for f in fmus}
    position = {f.name: i for i, f in enumerate(fmus)}
    for c in connections:
        for inst in (c.src, c.dst):
            if inst not in by_name:
                raise KeyError(f"connection {c}: no instance {inst!r}")
    for (inst, var), values in signals.items():
        if inst not in by_name:
            raise KeyError(f"signal {inst}.{var}: no instance {inst!r}")
        if len(values) < n_steps:
            raise ValueError(f"signal {inst}.{var}: {len(values)} samples for {n_steps} steps")

    # Plans: inputs are the connected ones plus the driven ones
    plans = {}
    for f in fmus:
        inputs = [c.dst_var for c in connections if c.dst == f.name]
        inputs += [var for (inst, var) in signals if inst == f.name and var not in inputs]
        plans[f.name] = _Plan(f, inputs, n_steps)
    for c in connections:
        dst, src = plans[c.dst], plans[c.src]
        earlier = position[c.src] < position[c.dst]
        lag = 1 if (order == "gauss-seidel" and earlier) else 0
        dst.links.append((dst.column(c.dst_var), src, src.outputs.index(c.src_var), lag))
    for (inst, var), values in signals.items():
        plans[inst].IN[:, plans[inst].column(var)] = np.asarray(values, dtype=float)[:n_steps]
    sequence = [plans[f.name] for f in fmus]

    k = 0
    try:
        # Initialize, then read the outputs at t0
        start_values = start_values or {}
        for f in fmus:
            f.initialize(t0, start_values.get(f.name))
        for p in sequence:
            p.fmu.get_real_at(p.out_vrs, ctypes.addressof(p.out_flat), p.n_out)

        # Step: local names keep the loop free of attribute look-ups
        steps = [(p.fmu, p.fmu.component, p.fmu._set_real, p.fmu._do_step, p.fmu._get_real,
                  p.in_vrs, p.out_vrs, p.n_in, p.n_out, p.in_flat, ctypes.addressof(p.in_flat),
                  ctypes.addressof(p.out_flat), 8 * p.n_in, 8 * p.n_out,
                  [(col, src.out_flat, src.n_out, scol, lag) for col, src, scol, lag in p.links])
                 for p in sequence]
        state = [-1]
        wall0 = time.perf_counter()
        for k in range(n_steps):
            t = t0 + k * h
            for (fmu, comp, set_real, do_step, get_real, in_vrs, out_vrs, n_in, n_out,
                 in_flat, in_addr, out_addr, in_stride, out_stride, links) in steps:
                base = k * n_in
                for col, src_flat, src_n, scol, lag in links:
                    in_flat[base + col] = src_flat[(k + lag) * src_n + scol]
                s = set_real(comp, in_vrs, n_in, in_addr + k * in_stride)
                if s > 1:
                    fmu._check("fmi2SetReal", s)
                s = do_step(comp, t, h, 1)
                if s > 1:
                    fmu._check("fmi2DoStep", s)
                s = get_real(comp, out_vrs, n_out, out_addr + (k + 1) * out_stride)
                if s > 1:
                    fmu._check("fmi2GetReal", s)
            if progress:
                _progress(k + 1, n_steps, state)
        step_wall = time.perf_counter() - wall0
        if progress:
            sys.stderr.write("\n")
    except FmuError as exc:
        if progress:
            sys.stderr.write("\n")
        t_fail = t0 + k * h
        partial = _table(sequence, t0, h, k)
        raise RunError(f"at t = {t_fail:.6g} s (step {k}): {exc}", _result(partial, order, h, fmus)) from None
    finally:
        for f in fmus:
            f.close()
    result = _result(_table(sequence, t0, h, n_steps), order, h, fmus)
    result.step_wall_s = step_wall
    return result


def _result(table, order, h, fmus):
    return Result(table=table, order=order, h=h, messages={f.name: list(f.messages) for f in fmus})


def _table(sequence, t0, h, rows):
    """Structured array of the first ``rows`` steps: time, inputs, outputs."""
    names, cols = ["time"], [t0 + np.arange(rows) * h]
    for p in sequence:
        for j, var in enumerate(p.inputs):
            names.append(f"{p.fmu.name}.{var}")
            cols.append(p.IN[:rows, j])
        for j, var in enumerate(p.outputs):
            names.append(f"{p.fmu.name}.{var}")
            cols.append(p.OUT[:rows, j])
    table = np.zeros(rows, dtype=[(n, "f8") for n in names])
    for n, c in zip(names, cols):
        table[n] = c
    return table
