"""The metrics of ``step`` computed while the run goes, chunk by chunk, for runs too long to record.

A run of an hour at 5 kHz has 1.8e7 communication steps: one signal alone
would take 144 MB. With ``--record-every K`` (or a streamed record) the
recorder keeps every K-th row, and this observer sees every row as it passes
and gives the same metrics as :func:`harness.metrics.step_metrics` and
:func:`harness.metrics.load_metrics` on the whole record (the same windows,
the same definitions; the tail mean on the same samples; the IAE summed in a
compensated way, so equal to rounding).
"""

import math

import numpy as np

__all__ = ["StreamingMetrics"]


def _first_index(t0, h, n, at):
    """The first step k with ``t0 + k h >= at - 1e-12`` (the windows' rule), exactly as the record's times."""
    k = max(0, min(n, int(math.floor((at - 1e-12 - t0) / h)) - 2))
    while k < n and not (t0 + k * h >= at - 1e-12):
        k += 1
    return k


class _Step:
    """step_metrics of one window, fed in chunks."""

    def __init__(self, k_lo, k_hi, t_step, y0, target, band=0.02, tail=0.1):
        self.k_lo, self.k_hi, self.t_step, self.y0 = k_lo, k_hi, t_step, y0
        self.amp, self.target, self.band = target - y0, target, band
        self.n_tail = max(1, int(round(tail * (k_hi - k_lo))))
        self.max_z, self.u_by_command = -math.inf, None
        self.cross = {0.1: math.nan, 0.9: math.nan}
        self.prev = None                 # (t - t_step, z) of the last sample seen
        self.settle, self.pending = 0.0, False
        self.tail = []

    def feed(self, k, t, y, u):
        tt = t - self.t_step
        z = (y - self.y0) / self.amp
        if self.pending:                 # the sample after the last one outside the band
            self.settle, self.pending = float(tt[0]), False
        self.max_z = max(self.max_z, float(np.max(z)))
        for level in self.cross:
            if math.isnan(self.cross[level]):
                idx = np.flatnonzero(z >= level)
                if idx.size:
                    i = idx[0]
                    if i == 0 and k[0] == self.k_lo:
                        self.cross[level] = float(tt[0])
                    else:
                        tp, zp = (tt[i - 1], z[i - 1]) if i > 0 else self.prev
                        self.cross[level] = float(tp + (level - zp) * (tt[i] - tp) / (z[i] - zp))
        outside = np.flatnonzero(np.abs(z - 1.0) > self.band)
        if outside.size:
            j = outside[-1]
            if k[j] == self.k_hi - 1:
                self.settle = math.inf
            elif j + 1 < len(z):
                self.settle = float(tt[j + 1])
            else:
                self.pending = True
        in_tail = k >= self.k_hi - self.n_tail
        if np.any(in_tail):
            self.tail.append(self.target - y[in_tail])
        peaks = np.max(np.abs(u), axis=0)
        self.u_by_command = peaks if self.u_by_command is None else np.maximum(self.u_by_command, peaks)
        self.prev = (tt[-1], z[-1])

    def result(self):
        return {"overshoot_pct": max(0.0, self.max_z - 1.0) * 100.0,
                "rise_time_s": float(self.cross[0.9] - self.cross[0.1]),
                "settling_time_s": self.settle,
                "steady_state_error_m": float(np.mean(np.concatenate(self.tail)))}


class _Load:
    """load_metrics of one window, fed in chunks; the recovery from a stack of candidates."""

    def __init__(self, k_lo, k_hi, t_load, t0, h, band=0.05):
        self.k_lo, self.k_hi, self.t_load, self.t0, self.h, self.band = k_lo, k_hi, t_load, t0, h, band
        self.target = None
        self.peak, self.sum, self.carry = 0.0, 0.0, 0.0
        self.first = self.last = None
        self.count = 0
        self.stack = []                  # (k, e), e decreasing: the candidates for the last exit

    def feed(self, k, t, y, r):
        if self.target is None:
            self.target = float(r[0])
        e = np.abs(y - self.target)
        tt = t - self.t_load
        self.first = float(tt[0]) if self.first is None else self.first
        self.last = float(tt[-1])
        self.count += len(e)
        part = float(np.sum(e)) - self.carry                # compensated (Kahan) over the chunks
        total = self.sum + part
        self.carry = (total - self.sum) - part
        self.sum = total
        self.peak = max(self.peak, float(np.max(e)))
        floor = self.band * self.peak
        # candidates for the last exit: samples above every later one; the chunk's own (e[i] >
        # max e[i+1:]) replace the older ones they dominate; those below the band never count
        later = np.maximum.accumulate(e[::-1])[::-1]
        own = np.append(e[:-1] > later[1:], True) & (e > floor)
        top = float(later[0])
        while self.stack and self.stack[-1][1] <= top:
            self.stack.pop()
        self.stack.extend(zip(k[own].tolist(), e[own].tolist()))

    def result(self):
        dt = (self.last - self.first) / (self.count - 1) if self.count > 1 else 0.0
        threshold = self.band * self.peak
        last = next((ki for ki, ei in reversed(self.stack) if ei > threshold), None)
        if last is None:
            recovery = 0.0
        elif last == self.k_hi - 1:
            recovery = math.inf
        else:
            recovery = float(self.t0 + (last + 1) * self.h - self.t_load)
        return {"peak_deviation_m": self.peak, "iae_m_s": self.sum * dt, "recovery_time_s": recovery}


class StreamingMetrics:
    """An observer of :class:`~.master.Recorder`: ``step``'s metrics of the whole run.

    Parameters
    ----------
    sc : ~.scenario.Scenario
    loop : harness.loop.LoopSignals
    names : list of str
        The recorder's columns (``time`` excluded).
    n_steps : int
    Cp : ndarray
        The tracked outputs (the stepped one's row is used).
    """

    def __init__(self, sc, loop, names, n_steps, Cp):
        col = {n: i + 1 for i, n in enumerate(names)}
        self.y_cols = [(c, col[f"plant.{s}"]) for c, s in zip(Cp[sc.channel - 1], loop.states) if c != 0.0]
        self.u_cols = [col[f"plant.{c}"] for c in loop.commands]
        self.r_col = col[f"controller.{loop.setpoints[sc.channel - 1]}"]
        t0, h, n = 0.0, sc.h, n_steps
        events = sorted([at for at, _ in sc.loads] + [at for at, _ in sc.setpoints] + [sc.step_time])
        end_of = lambda at: min([e for e in events if e > at + 1e-12] + [t0 + n * h])  # noqa: E731
        first = lambda at: _first_index(t0, h, n, at)  # noqa: E731
        # the window of window_metrics: [step_time, first load or setpoint change)
        end = min([at for at, _ in sc.loads + sc.setpoints] + [t0 + (n - 1) * h + sc.h])
        self.main = _Step(first(sc.step_time), first(end), sc.step_time, 0.0, sc.amplitude)
        self.segments = []
        previous = 0.0
        for at, target in [(sc.step_time, sc.amplitude)] + sorted(sc.setpoints):
            lo, hi = first(at), first(end_of(at))
            if target != previous and hi - lo > 1:
                self.segments.append((f"setpoint {previous:g} -> {target:g} at {at:g} s",
                                      _Step(lo, hi, at, previous, target)))
            previous = target
        self.loads = [(at, value, _Load(first(at), first(end_of(at)), at, t0, h))
                      for at, value in sorted(sc.loads)]
        self.u_peaks = np.zeros(len(self.u_cols))
        self.h = h
        # the plant's Boolean output at_stop, when it has one: steps that ended at a stop
        self.stop_col = col.get("plant.at_stop")
        self.stop_steps = 0

    def __call__(self, k, rows):
        if self.stop_col is not None:
            self.stop_steps += int(np.count_nonzero(rows[k >= 1, self.stop_col]))
        t = rows[:, 0]
        y = sum(c * rows[:, j] for c, j in self.y_cols)
        U = rows[:, self.u_cols]
        self.u_peaks = np.maximum(self.u_peaks, np.max(np.abs(U), axis=0))
        r = rows[:, self.r_col]
        for window in [self.main] + [w for _, w in self.segments]:
            m = (k >= window.k_lo) & (k < window.k_hi)
            if np.any(m):
                window.feed(k[m], t[m], y[m], U[m])
        for _, _, window in self.loads:
            m = (k >= window.k_lo) & (k < window.k_hi)
            if np.any(m):
                window.feed(k[m], t[m], y[m], r[m])

    def window_metrics(self):
        """As :func:`~.scenario.window_metrics` of the whole record."""
        out = self._with_u(self.main)
        for i, (_, _, window) in enumerate(self.loads):
            out.update({f"load{i + 1}_{k}": v for k, v in window.result().items()})
        if self.stop_col is not None:
            out["time_at_stop_s"] = float(self.stop_steps * self.h)
        return out

    def segment_metrics(self):
        """As :func:`~.scenario.segment_metrics` of the whole record."""
        rows = [(label, self._with_u(w)) for label, w in self.segments]
        rows += [(f"load {value:g} at {at:g} s", w.result()) for at, value, w in self.loads]
        return rows

    def _with_u(self, window):
        """The window's metrics, u_peak of the command with the largest peak of the run (loop.u)."""
        result = window.result()
        result["u_peak"] = float(window.u_by_command[int(np.argmax(self.u_peaks))])
        return result
