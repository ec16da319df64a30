"""Sampled-data control laws as small stateful steppers (paper eq. 6-12).

Both laws run at the sample period ``Ts`` on the samples ``r[k]`` (setpoint of
``y' = C' x``, p values) and ``y[k]`` (measured state, n values). With the
feedforward ``x_R = N_x r``, ``u_R = N_u r`` of :func:`design.feedforward`:

Conventional optimal PI (eq. 6), ``mode = 0``::

    u[k]    = u_R + K_C (x_R - y[k]) - K_I xi[k]
    xi[k+1] = xi[k] + Ts (C' y[k] - r[k])

Multiscale reduced-order model following (eq. 7-12), ``mode = 1``::

    u_m[k]   = u_R + K_C (x_R - x_m[k])
    x_m[k+1] = Ad x_m[k] + Bd u_m[k]             (exact ZOH of (A, B) at Ts)
    u[k]     = u_R + K_C (x_R - y[k]) - K_I xi[k]
    xi[k+1]  = xi[k] + Ts (C' y[k] - C' x_m[k])

The two other remedies of the paper's Sec. III share mode 0's states:

Gain switching, ``mode = 2`` (:class:`GainSwitchingLaw`): after every setpoint
change the gains are those of an a-priori tracking design ``K_T`` (a lower
integral weight), then they blend into the load-rejection design ``K``::

    K(lam) = (1 - lam) K_T + lam K
    lam    = 0 for switch_time after the change, then linear to 1 over ramp_time

and the command is mode 0's with ``K(lam)``. The transfer is bumpless: when
``K_I(lam)`` changes, ``xi`` is rescaled so that the integral force
``K_I(lam) xi`` is continuous (without this, the integral gathered at the
tracking gains is amplified a hundredfold at the switch).

Integral reset, ``mode = 3`` (:class:`IntegralResetLaw`): at every setpoint
change the integral is reset to zero and held there until the output has
reached the new setpoint, ``|C' y - r| <= reset_band |r - r_previous|``; then
it integrates as in mode 0.

The integral is forward Euler, as on the paper's DSP. The reference model is
propagated in every mode (it is the ``xm`` output); only mode 1 feeds it into
the integral. Each law is a discrete LTI system in the controller state
``s = [x_m; xi]`` and the sample ``w = [r; y]``::

    u[k]   = Cu s[k] + Du w[k]
    s[k+1] = As s[k] + Bs w[k]

whose matrices are written out from the equations above in
:func:`law_matrices`; the stepper evaluates them with plain floats.
"""

import math
from operator import attrgetter, mul, sub

import numpy as np

from .design import PIDesign
from .errors import DesignError
from .kernel import matvec
from .plant import as_limit, as_matrix, check_period, check_plant, zoh

__all__ = ["CONVENTIONAL", "MULTISCALE", "GAIN_SWITCHING", "INTEGRAL_RESET", "MODES", "LIMIT_KEYS",
           "MODE_TABLE", "law_matrices", "sample_count", "SampledLaw", "GainSwitchingLaw", "IntegralResetLaw", "SampleClock"]

#: Most samples one communication step may take (a bound on the work of one fmi2DoStep).
MAX_SAMPLES = 1e6
#: The keyword arguments of the laws that limit the command (the design problem's keys of the
#: same names): :class:`SampledLaw`'s ``u_max``, ``du_max``, ``anti_windup``, ``travel`` (a
#: limit of 0 or INF: none).
LIMIT_KEYS = ("u_max", "du_max", "anti_windup", "travel")

CONVENTIONAL = 0
MULTISCALE = 1
GAIN_SWITCHING = 2
INTEGRAL_RESET = 3

#: The one table of the control laws: value of ``mode`` -> (name on the command line, label
#: in tables and figures, description).
MODE_TABLE = {
    CONVENTIONAL: ("conventional", "conventional optimal PI", "conventional optimal PI (eq. 6)"),
    MULTISCALE: ("multiscale", "multiscale", "multiscale model following (eq. 7-12)"),
    GAIN_SWITCHING: ("switching", "gain switching",
                     "gain switching between two designs, ramped (Sec. III)"),
    INTEGRAL_RESET: ("reset", "integral reset",
                     "integral reset until the new setpoint is reached (Sec. III)"),
}
MODES = {value: description for value, (_, _, description) in MODE_TABLE.items()}


#: The reference governor looks ahead until the model's closed loop has decayed to this
#: fraction (``rho^N <= GOVERNOR_DECAY``), at most ``GOVERNOR_MAX`` samples, then its steady state.
GOVERNOR_DECAY, GOVERNOR_MAX = 1e-4, 4000


def governor_rows(Ad, Bd, K_C, F, Cp):
    """``(H, G)``: what the reference governor bounds, ``j`` samples ahead with the model's
    setpoint held: the model's own command and its tracked outputs, ``[u_m(j); y_m(j)] =
    H_j x_m + G_j r_m`` (``u_m = F r_m - K_C x_m``, ``y_m = Cp x_m``), stacked for ``j = 0
    .. N-1`` and the steady state (rows ``(N+1) (r+p)``). The model: ``x_m[k+1] = Am x_m +
    Bd F r_m``, ``Am = Ad - Bd K_C``; N: until ``rho(Am)^N <= GOVERNOR_DECAY`` (at most
    GOVERNOR_MAX)."""
    Am = Ad - Bd @ K_C
    n = Am.shape[0]
    rho = float(np.max(np.abs(np.linalg.eigvals(Am)))) if n else 0.0
    N = GOVERNOR_MAX if rho >= 1.0 else max(1, min(GOVERNOR_MAX, math.ceil(
        math.log(GOVERNOR_DECAY) / math.log(rho)) if rho > 0.0 else 1))
    H, G = [], []
    P, S = np.eye(n), np.zeros((n, F.shape[1]))      # Am^j and sum_(i<j) Am^i Bd F
    BF = Bd @ F
    for _ in range(N):
        H += [-K_C @ P, Cp @ P]
        G += [F - K_C @ S, Cp @ S]
        S = Am @ S + BF
        P = Am @ P
    X = np.linalg.solve(np.eye(n) - Am, BF)         # the steady state per unit r_m
    H += [np.zeros_like(K_C), np.zeros_like(Cp)]
    G += [F - K_C @ X, Cp @ X]
    return np.vstack(H), np.vstack(G)


def law_matrices(A, B, Cp, design: PIDesign, Ts, mode):
    """Matrices ``(As, Bs, Cu, Du)`` of the sampled law in state ``[x_m; xi]``.

    Shapes: As (n+p, n+p), Bs (n+p, p+n), Cu (r, n+p), Du (r, p+n). Modes 2
    and 3 have mode 0's matrices; their switching is in their steppers.
    """
    A, B = check_plant(A, B)
    Ts = check_period("Ts", Ts)
    if mode not in MODES:
        raise DesignError(f"mode: must be one of {sorted(MODES)}, got {mode!r}")
    n, r = B.shape
    Cp = as_matrix("C'", Cp)
    p = Cp.shape[0]
    Ad, Bd = zoh(A, B, Ts)
    K_C, K_I = design.K_C, design.K_I
    F = design.N_u + K_C @ design.N_x            # u_R + K_C x_R = F r
    Am = Ad - Bd @ K_C                            # reference model closed loop
    Z = np.zeros
    Cu = np.hstack([Z((r, n)), -K_I])
    Du = np.hstack([F, -K_C])
    if mode == MULTISCALE:
        As = np.block([[Am, Z((n, p))], [-Ts * Cp, np.eye(p)]])
        Bs = np.block([[Bd @ F, Z((n, n))], [Z((p, p)), Ts * Cp]])
    else:
        As = np.block([[Am, Z((n, p))], [Z((p, n)), np.eye(p)]])
        Bs = np.block([[Bd @ F, Z((n, n))], [-Ts * np.eye(p), Ts * Cp]])
    if not all(np.all(np.isfinite(M)) for M in (As, Bs, Cu, Du)):
        raise DesignError("Ts: the law's matrices are not finite at this sample period (the model's ZOH at Ts overflows)")
    return As, Bs, Cu, Du


class SampledLaw:
    """One sampled control law: call :meth:`sample` once per period ``Ts``.

    Parameters
    ----------
    A, B, Cp, design, Ts, mode
        As in :func:`law_matrices`.
    xm0 : array_like, shape (n,)
        Initial reference-model state.
    u_max : array_like, shape (r,), optional
        Command limits, ``|u| <= u_max`` (default: no limit; an entry of 0 or INF: none, as
        for ``du_max`` and ``travel``: :func:`.plant.no_limit`); see :meth:`_limit`.
    du_max : array_like, shape (r,), optional
        Slew-rate limits (per second): the command changes by at most ``du_max Ts`` from one
        sample to the next, ``|u[k] - u[k-1]| <= du_max Ts`` (``u[-1] = 0``; default:
        no limit); the reference model's own command is held to it too.
    anti_windup : int, optional
        1 (default): conditional integration while a command is limited (by ``u_max`` or by
        ``du_max``); 0: none.
    travel : array_like, shape (p,), optional
        The tracked outputs' travel the reference model respects (default: none).
    """

    def __init__(self, A, B, Cp, design, Ts, mode, xm0, u_max=None, anti_windup=1, travel=None,
                 du_max=None):
        As, Bs, Cu, Du = law_matrices(A, B, Cp, design, Ts, mode)
        self.mode = mode
        self.Ts = float(Ts)
        self.n = check_plant(A, B)[1].shape[0]
        self.r, self.p = Cu.shape[0], As.shape[0] - self.n
        self.s0 = as_matrix("xm0", xm0, (self.n, 1)).ravel().tolist() + [0.0] * self.p
        M = np.block([[Cu, Du], [As, Bs]])
        self._rows = tuple(tuple(row) for row in M.tolist())
        self._matvec = matvec(self._rows)           # out = M [s; w], compiled once
        self._unlimited = matvec(self._rows, split=(self.n + self.p, self.r))   # (u, s_next)
        # a limit of 0 or INF is none (plant.no_limit): INF from here on, so both give the
        # same arithmetic, bit for bit
        self.u_max = [math.inf] * self.r if u_max is None else [as_limit(v) for v in u_max]
        self.travel = [math.inf] * self.p if travel is None else [as_limit(v) for v in travel]
        du_max = [math.inf] * self.r if du_max is None else [as_limit(v) for v in du_max]
        self.du_step = [v * self.Ts for v in du_max]      # the largest change per sample
        # governed: a finite command limit, slew rate or travel (the model's setpoint then goes
        # through the reference governor and the command through the limits)
        self.limited = any(math.isfinite(v) for v in self.u_max + self.travel + self.du_step)
        self.anti_windup = bool(anti_windup)
        n, r, p = self.n, self.r, self.p
        # the reference model's own command u_m = u_R + K_C (x_R - x_m), and Bd, K_I for
        # the saturation (only used when a limit is finite)
        F = design.N_u + design.K_C @ design.N_x
        self._model_u = matvec(np.hstack([-design.K_C, np.zeros((r, p)), F, np.zeros((r, n))]).tolist())
        Ad, Bd = zoh(A, B, Ts)
        self._bd = tuple(tuple(row) for row in Bd.tolist())
        if self.limited:
            H, G = governor_rows(Ad, Bd, design.K_C, F, as_matrix("C'", Cp))
            blocks = len(H) // (r + p)                 # j = 0 .. N-1, and the steady state
            limits = np.array((self.u_max + self.travel) * blocks)
            # the model's command changes u_m(j) - u_m(j-1), j = 1 .. N-1 (the steady state
            # changes nothing); j = 0 against the last command, u_m(0) - u_m[k-1], in _govern
            Hu, Gu = H.reshape(blocks, r + p, n)[:-1, :r], G.reshape(blocks, r + p, p)[:-1, :r]
            H = np.vstack([H, (Hu[1:] - Hu[:-1]).reshape(-1, n)])
            G = np.vstack([G, (Gu[1:] - Gu[:-1]).reshape(-1, p)])
            limits = np.r_[limits, np.array(self.du_step * (blocks - 2))]
            keep = np.isfinite(limits)                 # rows of an infinite limit never bind
            self._H, self._G, self._limits = H[keep], G[keep], limits[keep]
            first = np.isfinite(self.du_step)
            self._H0, self._G0, self._du0 = Hu[0][first], Gu[0][first], np.array(self.du_step)[first]
            self._first = first
        self._ki = tuple(tuple(row) for row in np.asarray(design.K_I, dtype=float).tolist())
        self._cp = _rows(as_matrix("C'", Cp))                # the tracked outputs
        self._snapshot = attrgetter(*self.STATE)      # this class's STATE, as one tuple
        self.reset()

    def _govern(self, w):
        """The reference model's setpoint, by a scalar reference governor (Gilbert and
        Kolmanovsky): from the previous one, the largest step ``lam`` in [0, 1] toward ``r``
        such that, were ``r_m`` held from now on, the model's own command ``u_m = F r_m -
        K_C x_m`` would stay within ``+-u_max`` and change by at most ``du_max Ts`` per sample
        (from its last command on), and its tracked outputs within the controller's
        ``+-travel``, at every future sample (:func:`governor_rows`:
        the samples of the model's settling, and its steady state). Holding the previous
        ``r_m`` (``lam = 0``) is always admissible, so the model never needs more than its
        limits: it stays a trajectory the plant can follow. Clipping ``u_m`` alone is not
        enough for an open-loop unstable plant: a model driven by a clipped command can leave
        the region its limits can bring it back from (the maglev, 2-mm step at u_max = 5 N:
        the model at 70 m after 0.3 s). Returns ``w`` with ``r_m`` in place of ``r``."""
        p = self.p
        r, g = w[:p], self.r_gov
        d = [a - b for a, b in zip(r, g)]
        if any(d):
            xm, g_, d_ = np.array(self.s[:self.n]), np.array(g), np.array(d)
            a = self._H @ xm + self._G @ g_                    # u_m(j) at lam = 0
            b = self._G @ d_                                   # its change per unit lam
            m = self._limits
            if self._du0.size:                                 # the first change, from u_m[k-1]
                a = np.r_[a, self._H0 @ xm + self._G0 @ g_ - np.array(self.u_m)[self._first]]
                b = np.r_[b, self._G0 @ d_]
                m = np.r_[m, self._du0]
            lam = 1.0
            # a prediction beyond its limit already (by rounding, at an active limit) gives
            # lam = 0 when the step would push it further: no jump where a crosses the limit
            up = (b > 0.0) & (a + b > m)
            down = (b < 0.0) & (a + b < -m)
            if up.any():
                lam = min(lam, float(np.min((m[up] - a[up]) / b[up])))
            if down.any():
                lam = min(lam, float(np.min((-m[down] - a[down]) / b[down])))
            lam = max(0.0, lam)
            g = r if lam == 1.0 else [x + lam * y for x, y in zip(g, d)]
            self.r_gov = list(g)
        return list(g) + list(w[p:])

    def _limit(self, z, u, s_next, ki):
        """The saturation of a sample (law-independent; ``z = [s; w]``, ``u`` the command and
        ``s_next`` the next state of the linear law, ``ki`` the integral gain in use):

        * the reference model is driven by the governed setpoint ``r_m`` (:meth:`_govern`) and
          by its own command limited to ``u_max`` and to ``du_max Ts`` from its last one where
          even that exceeds them, so it stays a trajectory the plant can follow:
          ``x_m[k+1] = Ad x_m + Bd sat(u_m)``;
        * the command is ``sat(u)``: within ``+-u_max`` and within ``du_max Ts`` of ``u[k-1]``;
        * anti-windup by conditional integration: if a command is limited (in magnitude or in
          slew) and the new integral would move it further into its limit (``-K_I (xi[k+1] -
          xi[k])`` of the same sign as the excess), the integral keeps its value. It needs no tuning (back-
          calculation needs a tracking time constant), and leaves the multiscale law, whose
          integral is near zero while tracking, as it is.

        Returns ``(sat(u), s_next)``.
        """
        n, lim, du = self.n, self.u_max, self.du_step
        um = self._model_u(z)              # z carries r_m (mode 1, or the model's own z)
        um_lim = list(map(_clip, um, lim, self.u_m, du))
        dm = list(map(sub, um_lim, um))
        if any(dm):
            for j, row in enumerate(self._bd):
                acc = s_next[j]
                for b, d in zip(row, dm):
                    acc += b * d
                s_next[j] = acc
        self.u_m = um_lim
        sat = list(map(_clip, u, lim, self.u, du))
        if self.anti_windup and sat != u:
            dxi = [a - b for a, b in zip(s_next[n:], self.s[n:])]
            for v, v_sat, row in zip(u, sat, ki):
                du_i = 0.0
                for k_i, d in zip(row, dxi):
                    du_i -= k_i * d
                if (v > v_sat and du_i > 0.0) or (v < v_sat and du_i < 0.0):
                    s_next[n:] = self.s[n:]
                    break
        return sat, s_next

    #: Attributes that make up the stepper's state (see :meth:`get_state`). A sample rebinds
    #: them (never changes a list in place), so :meth:`snapshot` can hold references.
    STATE = ("s", "u", "r_gov", "u_m")

    def snapshot(self):
        """A cheap copy of the state (references: a sample rebinds, never mutates, them)."""
        return self._snapshot(self)

    def restore(self, snap):
        """Back to a :meth:`snapshot`."""
        for k, v in zip(self.STATE, snap):
            setattr(self, k, v)

    def reset(self):
        """Back to ``x_m = xm0``, ``xi = 0``, ``u = 0`` (no command before the first sample),
        the governed setpoint at the model's output."""
        self.s = list(self.s0)
        self.u = [0.0] * self.r
        self.u_m = [0.0] * self.r            # the reference model's own last command
        self.r_gov = [sum(map(mul, row, self.s0[:self.n])) for row in self._cp]

    def _linear(self, w):
        """``(z, z_m, out)`` of a sample: the linear law's ``out = M z``, ``z = [s; w]``; with a
        limit the model runs on the governed setpoint (``z_m``), and in mode 1 so does the
        command (the plant follows the model)."""
        z = self.s + w
        if not self.limited:
            return z, z, self._matvec(z)
        z_m = self.s + self._govern(w)
        if self.mode == MULTISCALE:
            return z_m, z_m, self._matvec(z_m)
        out = self._matvec(z)
        out[self.r:self.r + self.n] = self._matvec(z_m)[self.r:self.r + self.n]
        return z, z_m, out

    def get_state(self):
        """The whole state as a dict of JSON-serializable copies."""
        return {k: (list(v) if isinstance(v, list) else v)
                for k, v in ((k, getattr(self, k)) for k in self.STATE)}

    def set_state(self, state):
        """Restore a state from :meth:`get_state`, every field checked before any is taken.

        Raises DesignError for unknown or missing keys, a wrong length, a
        non-finite number or a value out of range.
        """
        if not isinstance(state, dict) or set(state) != set(self.STATE):
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise DesignError(f"law state: expected keys {sorted(self.STATE)}, got {got}")
        checked = {k: self._checked(k, v) for k, v in state.items()}
        for k, v in checked.items():
            setattr(self, k, v)

    def _checked(self, key, value):
        number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)  # noqa: E731
        sizes = {"s": self.n + self.p, "u": self.r, "r_prev": self.p, "r_gov": self.p, "u_m": self.r}
        if key in sizes:
            if not (isinstance(value, list) and len(value) == sizes[key] and all(map(number, value))):
                raise DesignError(f"law state: {key} must be {sizes[key]} finite numbers")
            return [float(v) for v in value]
        if key == "step_size" and number(value) and value >= 0:
            return float(value)
        if key == "lam" and number(value) and 0.0 <= value <= 1.0:
            return float(value)
        if key == "since" and (value is None or (isinstance(value, int) and not isinstance(value, bool)
                                                 and 0 <= value <= 2 ** 53)):
            return value
        if key == "frozen" and isinstance(value, bool):
            return value
        raise DesignError(f"law state: {key} is out of range ({value!r})")

    @property
    def xm(self):
        """Reference-model state, the value for the next sample."""
        return self.s[:self.n]

    @property
    def xi(self):
        """Integral state, the value for the next sample."""
        return self.s[self.n:]

    def sample(self, w):
        """One sample: command ``u[k]`` from ``w = [r[k]; y[k]]`` (a list of p + n floats).

        Updates the state to ``s[k+1]`` and returns ``u[k]`` (a list of r floats).
        """
        if not self.limited:                      # the paper's law: M [s; w], nothing else
            self.u, self.s = self._unlimited(self.s, w)
            return self.u
        z, z_m, out = self._linear(w)
        u, s_next = self._limit(z_m, out[:self.r], out[self.r:], self._ki)
        self.u, self.s = u, s_next
        return self.u


def _rows(M):
    return tuple(tuple(row) for row in np.asarray(M).tolist())


def _clip(v, u_max, prev, step):
    """``v`` within the magnitude limit ``+-u_max`` and within ``step`` of ``prev`` (the slew
    limit; ``prev`` is within the magnitude limit). A limit that is off is INF here (the law
    maps a 0 to INF first: a 0 would clip to 0)."""
    return min(max(v, -u_max, prev - step), u_max, prev + step)


class _SwitchingLaw(SampledLaw):
    """Mode 0's states plus what modes 2 and 3 need: C', the previous setpoint, a counter."""

    STATE = SampledLaw.STATE + ("r_prev", "step_size", "since")

    def reset(self):
        super().reset()
        self.r_prev = list(self.r_gov)               # the model's output at rest: C' xm0
        self.step_size = 0.0        # max |r - r_prev| of the latest setpoint change
        self.since = None           # samples since that change (None: no change yet)

    def _track_setpoint(self, w):
        r = w[:self.p]
        change = max(abs(a - b) for a, b in zip(r, self.r_prev))
        self.r_prev = r
        if change > 0.0:
            self.step_size, self.since = change, 0
            return True
        if self.since is not None:
            self.since += 1
        return False


def sample_count(duration, Ts):
    """Whole samples in ``duration``: ``floor(duration / Ts + 0.5)`` (round half up).

    The native flavour computes the same expression in IEEE doubles, so both
    count the same samples (``round`` would round half to even).
    """
    return int(math.floor(duration / Ts + 0.5))


class GainSwitchingLaw(_SwitchingLaw):
    """Mode 2: the tracking design's command after a setpoint change, ramped into the main one.

    Parameters
    ----------
    track : PIDesign
        The a-priori tracking design ``K_T``.
    switch_time, ramp_time : float
        Seconds at the tracking gains after a change, then of the linear blend
        (counted in samples with :func:`sample_count`, the ramp at least one).

    With several inputs or integral channels the transfer keeps
    ``K_I(lam) xi`` continuous in the least-squares sense: the new ``xi``
    solves ``K_I(lam_new) xi_new = K_I(lam_old) xi_old`` (exactly when
    ``K_I`` is square and invertible, as for p = r).
    """

    STATE = _SwitchingLaw.STATE + ("lam",)

    def __init__(self, A, B, Cp, design, track, Ts, xm0, switch_time, ramp_time, **limits):
        super().__init__(A, B, Cp, design, Ts, GAIN_SWITCHING, xm0, **limits)
        _, _, Cu, Du = law_matrices(A, B, Cp, track, Ts, CONVENTIONAL)
        self._track_u = matvec(_rows(np.hstack([Cu, Du])))
        self._ki_track = np.array(track.K_I, dtype=float)
        self._ki_main = np.array(design.K_I, dtype=float)
        self.k_switch = sample_count(switch_time, self.Ts)
        self.k_ramp = max(1, sample_count(ramp_time, self.Ts))

    def blend(self):
        """Weight ``lam`` of the main design at the current sample (1: main gains only)."""
        if self.since is None or self.since >= self.k_switch + self.k_ramp:
            return 1.0
        if self.since < self.k_switch:
            return 0.0
        return (self.since - self.k_switch + 1) / self.k_ramp

    def _bumpless(self, lam):
        """Rescale ``xi`` so that the integral force ``K_I(lam) xi`` stays as it was."""
        old = (1.0 - self.lam) * self._ki_track + self.lam * self._ki_main
        new = (1.0 - lam) * self._ki_track + lam * self._ki_main
        force = old @ np.array(self.s[self.n:])
        if self.r == self.p == 1:
            xi = [float(force[0]) / float(new[0, 0])]
        else:
            xi = np.linalg.lstsq(new, force, rcond=None)[0].tolist()
        self.s = self.s[:self.n] + list(xi)      # a new list: snapshots hold the old one

    def sample(self, w):
        self._track_setpoint(w)
        lam = self.blend()
        if lam != self.lam:
            self._bumpless(lam)
            self.lam = lam
        z, z_m, out = self._linear(w)
        u, s_next = out[:self.r], out[self.r:]
        if lam < 1.0:
            u_t = self._track_u(z)
            u = [(1.0 - lam) * a + lam * b for a, b in zip(u_t, u)]
        if self.limited:
            ki = ((1.0 - lam) * self._ki_track + lam * self._ki_main).tolist()
            u, s_next = self._limit(z_m, u, s_next, ki)
        self.u, self.s = u, s_next
        return self.u

    def reset(self):
        super().reset()
        self.lam = 1.0


class IntegralResetLaw(_SwitchingLaw):
    """Mode 3: integral reset at a setpoint change and held at zero until the setpoint is reached.

    Parameters
    ----------
    reset_band : float
        Fraction of the step: the integral restarts once ``|C' y - r| <= reset_band * |step|``.
    """

    STATE = _SwitchingLaw.STATE + ("frozen",)

    def __init__(self, A, B, Cp, design, Ts, xm0, reset_band, **limits):
        self.reset_band = float(reset_band)
        super().__init__(A, B, Cp, design, Ts, INTEGRAL_RESET, xm0, **limits)

    def reset(self):
        super().reset()
        self.frozen = False

    def sample(self, w):
        if self._track_setpoint(w):
            self.s = self.s[:self.n] + [0.0] * self.p
            self.frozen = True
        if self.frozen:
            y, r = w[self.p:], w[:self.p]
            err = max(abs(sum(map(mul, row, y)) - ri) for row, ri in zip(self._cp, r))
            self.frozen = err > self.reset_band * self.step_size
        z, z_m, out = self._linear(w)
        u, s_next = out[:self.r], out[self.r:]
        if self.limited:
            u, s_next = self._limit(z_m, u, s_next, self._ki)
        self.u, self.s = u, s_next
        if self.frozen:
            self.s[self.n:] = [0.0] * self.p
        return self.u


class SampleClock:
    """Sample instants ``t_j = t0 + j Ts`` counted with an integer, never summed.

    :meth:`due` tells how many instants fall in the communication step
    ``[t, t + h)``, with a tolerance of ``1e-6 Ts`` for the rounding of ``t``.
    """

    def __init__(self, t0, Ts):
        self.t0 = float(t0)
        self.Ts = check_period("Ts", Ts)
        self.eps = 1e-6 * self.Ts
        self.j = 0
        self.t_next = self.t0

    def due(self, t, h):
        """Number of samples to take in ``[t, t + h)``; advances the counter.

        Raises ValueError if that is more than :data:`MAX_SAMPLES`.
        """
        end = t + h - self.eps
        t_next = self.t_next
        if not t_next < end:
            return 0
        Ts = self.Ts
        if (end - t_next) / Ts > MAX_SAMPLES:
            raise ValueError(f"a step of {h:g} s needs {math.ceil((end - t_next) / Ts):.0f} "
                             f"samples at Ts = {Ts:g} s, more than the bound of {MAX_SAMPLES:g} "
                             "per step: use shorter communication steps")
        t0, j, count = self.t0, self.j, 0
        while t_next < end:
            j += 1
            t_next = t0 + j * Ts
            count += 1
        self.j, self.t_next = j, t_next
        return count

    def undo(self, count):
        """Take back the latest :meth:`due` of ``count`` samples (a step that was refused)."""
        self.j -= count
        self.t_next = self.t0 + self.j * self.Ts
