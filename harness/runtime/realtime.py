"""The closed loop against the wall clock: :func:`steps` runs an :class:`~.master.Algorithm`'s
communication steps with ``fastloop.c``'s ``fastloop_realtime`` (absolute deadlines on
CLOCK_MONOTONIC, an optional busy-wait tail, SCHED_FIFO, mlockall and CPU pinning where
permitted, the plant in a process of its own), and :func:`empty_loop` the same loop with no
FMU: the machine's own latency floor.

What a cycle records (:class:`Timing`): the wake-up latency (wake - deadline), the
controller's time (its fmi2SetReal, fmi2DoStep, fmi2GetReal), the cycle's end relative to its
deadline, and whether it overran. An overrun is a command not ready by the next deadline: the
plant keeps the last command delivered on time for that period (held, as a DAC holds it), the
late one is recorded as the controller's output, the deadlines never move (a late cycle's
successors start at once until the loop has caught up). With no overrun the FMU calls and
their values are those of the offline run: the record equals ``step``'s bit for bit.
"""

import ctypes
import os
from dataclasses import dataclass, field

import numpy as np

from . import interrupts

__all__ = ["Config", "Timing", "steps", "empty_loop", "PERCENTILES", "grants"]

#: The percentiles reported (and p100: the maximum).
PERCENTILES = (50.0, 99.0, 99.9, 99.99, 100.0)


class RtConfig(ctypes.Structure):
    _fields_ = [("period_ns", ctypes.c_longlong), ("busy_ns", ctypes.c_longlong),
                ("lead_ns", ctypes.c_longlong), ("plant_process", ctypes.c_int),
                ("fifo_priority", ctypes.c_int), ("cpu", ctypes.c_int),
                ("lock_memory", ctypes.c_int), ("plant_cpu", ctypes.c_int),
                ("stop", ctypes.POINTER(ctypes.c_int))]


class RtReport(ctypes.Structure):
    _fields_ = [("fifo_granted", ctypes.c_int), ("fifo_errno", ctypes.c_int),
                ("lock_granted", ctypes.c_int), ("lock_errno", ctypes.c_int),
                ("pin_granted", ctypes.c_int), ("pin_errno", ctypes.c_int),
                ("cycles", ctypes.c_longlong),
                ("overruns", ctypes.c_longlong), ("stopped", ctypes.c_int),
                ("child_failed", ctypes.c_int)]


@dataclass
class Config:
    """How to run in real time. ``period_s``: the wall-clock period (the communication step h
    for real time); ``busy_s``: busy-wait this long before each deadline; ``plant_process``:
    the plant in a process of its own; ``fifo_priority``: ask for SCHED_FIFO at this priority
    (0: do not); ``cpu``: pin the loop to this CPU (None: do not; the plant's process then
    goes to another); ``plant_cpu``: the plant's process on this CPU (None: another than
    ``cpu`` when ``cpu`` is given, else not pinned); ``lock_memory``: mlockall; ``lead_s``: the
    first deadline this long after the start."""

    period_s: float
    busy_s: float = 0.0
    plant_process: bool = True
    fifo_priority: int = 80
    cpu: int = None
    lock_memory: bool = True
    lead_s: float = 0.01
    plant_cpu: int = None

    def c(self, stop):
        return RtConfig(int(round(self.period_s * 1e9)), int(round(self.busy_s * 1e9)),
                        int(round(self.lead_s * 1e9)), int(self.plant_process),
                        int(self.fifo_priority), -1 if self.cpu is None else int(self.cpu),
                        int(self.lock_memory), -1 if self.plant_cpu is None else int(self.plant_cpu),
                        ctypes.pointer(stop))


@dataclass
class Timing:
    """One realtime run's records, per cycle (nanoseconds), and what the system granted."""

    latency_ns: np.ndarray
    compute_ns: np.ndarray
    end_ns: np.ndarray
    held: np.ndarray
    period_ns: int
    granted: dict = field(default_factory=dict)
    cycles: int = 0
    overruns: int = 0
    stopped: bool = False

    def summary(self):
        """Percentiles (us) of the wake-up latency, the controller's time and the cycle's end,
        the cycle count and the overruns."""
        n = self.cycles
        out = {"cycles": n, "overruns": self.overruns, "period_us": self.period_ns / 1e3}
        for name, values in (("latency", self.latency_ns), ("compute", self.compute_ns),
                             ("end", self.end_ns)):
            v = np.asarray(values[:n], dtype=float) / 1e3
            out[f"{name}_us"] = ({f"p{p:g}" if p < 100 else "max": float(np.percentile(v, p))
                                  for p in PERCENTILES} if n else {})
        out["late_wakeups_over_a_period"] = int(np.sum(self.latency_ns[:n] > self.period_ns))
        return out


def _errno_text(granted, err):
    return "granted" if granted else f"refused ({os.strerror(err)})" if err else "not asked"


def grants(report, config):
    """What the system granted, by name: ``{"SCHED_FIFO 80": "granted", ...}``."""
    out = {}
    if config.fifo_priority:
        out[f"SCHED_FIFO {config.fifo_priority}"] = _errno_text(report.fifo_granted, report.fifo_errno)
    if config.lock_memory:
        out["mlockall"] = _errno_text(report.lock_granted, report.lock_errno)
    if config.cpu is not None:
        out[f"CPU {config.cpu}"] = _errno_text(report.pin_granted, report.pin_errno)
    return out


def _run(fn, ports, n_ports, k_from, k_to, rows, k_base, t0, h, config):
    n = k_to - k_from
    lat, comp, end = (np.zeros(n, dtype=np.int64) for _ in range(3))
    held = np.zeros(max(1, n), dtype=np.uint8)
    which, status, stop = ctypes.c_int(0), ctypes.c_int(0), ctypes.c_int(0)
    report = RtReport()
    P = ctypes.POINTER
    with interrupts.listening(lambda signum: setattr(stop, "value", 1)):
        failed = fn(ports, n_ports, k_from, k_to, rows, k_base, t0, h, ctypes.byref(which),
                    ctypes.byref(status), ctypes.byref(config.c(stop)),
                    lat.ctypes.data_as(P(ctypes.c_longlong)), comp.ctypes.data_as(P(ctypes.c_longlong)),
                    end.ctypes.data_as(P(ctypes.c_longlong)), held.ctypes.data_as(P(ctypes.c_ubyte)),
                    ctypes.byref(report))
    timing = Timing(lat, comp, end, held[:n], int(round(config.period_s * 1e9)), grants(report, config),
                    int(report.cycles), int(report.overruns), bool(report.stopped))
    return failed, which.value, status.value, timing, report


def steps(algorithm, k_from, k_to, config):
    """Run ``algorithm``'s steps ``k_from .. k_to - 1`` (its buffers hold them all) in real
    time; ``(failure, timing)``, failure None or ``(step, fmu, function, status)`` as the
    offline loop gives it."""
    from .fastloop import realtime_loop

    fn = realtime_loop()
    if fn is None:
        raise RuntimeError("realtime needs the compiled loop (a C compiler, Linux)")
    if len(algorithm.sequence) != 2 and config.plant_process:
        raise ValueError("plant_process needs a controller and a plant")
    for _, _, values, buf in algorithm.sources:
        buf[:k_to - k_from] = values[k_from:k_to]
    ports = algorithm.c_ports()
    failed, which, status, timing, report = _run(fn, ports, len(algorithm.sequence), k_from, k_to,
                                                 algorithm.rows, k_from, algorithm.t0, algorithm.h,
                                                 config)
    failure = None
    if report.child_failed == 2:               # no call failed: the plant's process is gone
        plant = algorithm.sequence[1].fmu
        failure = (failed, plant, f"{plant.CALLS[1]} (its process ended or fell silent)", 3)
    elif failed >= 0:
        culprit = algorithm.sequence[which // 4].fmu
        failure = (failed, culprit, culprit.CALLS[which % 4], status)
    return failure, timing


def empty_loop(config, cycles):
    """The same loop, no FMU: the machine's latency floor (:class:`Timing`)."""
    from .fastloop import realtime_loop

    fn = realtime_loop()
    if fn is None:
        raise RuntimeError("realtime needs the compiled loop (a C compiler, Linux)")
    from dataclasses import replace

    _, _, _, timing, _ = _run(fn, None, 0, 0, int(cycles), 1, 0, 0.0, 1.0,
                              replace(config, plant_process=False))
    return timing
