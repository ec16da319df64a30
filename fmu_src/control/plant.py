"""Continuous LTI plant model and its exact zero-order-hold discretization.

.. math::

    \\dot x = A x + B (\\mathrm{sat}(u) + d), \\qquad y = Q(x(t - \\tau) + n)

with ``A`` of shape (n, n) and ``B`` of shape (n, r), and what a real stage adds to the
linear model (:class:`PlantStepper`; each off by default): the actuators' limits ``sat``,
travel stops, a measurement delay ``tau`` of whole steps, the sensors' resolution ``Q``,
and an electromagnetic force law whose linearization is exactly ``(A, B)``.
"""

import math
from operator import add

import numpy as np
from scipy.linalg import expm

from .errors import DesignError, DimensionError
from .kernel import exceeds, matvec

__all__ = ["no_limit", "as_limit", "as_matrix", "check_plant", "zoh", "PlantStepper", "NonFiniteState", "GapClosed",
           "em_force", "RK4_STEP", "contact"]

isfinite = math.isfinite

#: force_model 1 is integrated by classical RK4 in ``m = ceil(h rho(A) / RK4_STEP)`` equal
#: substeps of a communication step h (rho: spectral radius of A).
RK4_STEP = 0.01


class GapClosed(ArithmeticError):
    """force_model 1: the gap of actuator ``index`` (0-based) closed (|g| >= gap)."""

    def __init__(self, index, ratio):
        super().__init__(f"the air gap of actuator {index + 1} closed (g/gap = {ratio!r})")
        self.index, self.ratio = index, ratio


def em_force(g, u, gap, F_bias):
    """The force of an electromagnet pair (force_model 1) in place of the command ``u``.

    Two opposed magnets with a bias ``F_bias`` at the nominal gap ``gap``, the command
    splitting their currents ``i0 (1 +- a)`` (so ``|u| <= F_bias``: a coil current cannot
    reverse; the plant clips the command to it), and ``g`` the gap change::

        F = F_bias/4 [(1 + a)^2 / (1 - e)^2 - (1 - a)^2 / (1 + e)^2] - F_bias e,
        a = u / F_bias,  e = g / gap

    The last term removes the linear negative stiffness ``(F_bias / gap) g``, which the
    plant's A already carries, so ``F = u + O(2)``: the linearization at ``g = u = 0`` is
    exactly ``(A, B)``. Evaluated in the form without cancellation
    ``F = u + (u + F_bias e) e (a + 2 e - e^3) / (1 - e^2)^2``.
    """
    e = g / gap
    a = u / F_bias
    q = 1.0 - e * e
    return u + (u + F_bias * e) * e * (a + 2.0 * e - e * e * e) / (q * q)


def _rk4_source(f_rows, g_rows, gap, bias, stops=False):
    """Source of ``rk4(x, u, d, dt, m)``: m classical RK4 substeps of ``x' = [A B] [x; F]``
    with ``F_k = em_force(g_k, u_k, gap_k, bias_k) + d_k``, ``g = G x``, written out for these
    matrices (``f_rows``: [A B], ``g_rows``: G, lists of floats), with the arithmetic of
    :func:`em_force` and of the loops ``k1 .. k4``: per stage the gaps, their check, the
    forces, then each derivative as the left-to-right sum of its row. It returns the state and
    whether the last substep ended at a stop. A gap that is not open raises ``closed(k,
    g/gap, point)`` (:func:`_closed`: the gap closed, or the point is not finite).

    With ``stops``, the travel stops act inside the step: every stage point and every
    substep's end at or beyond a stop is put on the contact (``stop(z)``, the plant's
    :meth:`PlantStepper._stop` of a list, which first refuses a state that is not finite),
    so the stage meets a stop before its gap can close: with the travel inside the gap the
    gaps of the stopped outputs stay open.
    """
    n, r = len(f_rows), len(g_rows)
    xs, ss = [f"x{j}" for j in range(n)], [f"s{j}" for j in range(n)]
    lines = ["def rk4(x, u, d, dt, m):", f"    {', '.join(xs)}, = x",
             f"    {', '.join(f'u{k}' for k in range(r))}, = u",
             f"    {', '.join(f'd{k}' for k in range(r))}, = d",
             "    hit = False"]
    for k in range(r):
        lines.append(f"    a{k} = u{k} / {bias[k]!r}")
    lines.append("    for _ in range(m):")

    def contact(zs, flag):
        if not stops:
            return []
        tup = ", ".join(zs) + ","
        out = [f"        if exceeds(({tup})):", f"            {tup} = stop([{tup}])"]
        if flag:
            out += ["            hit = True", "        else:", "            hit = False"]
        return out

    def stage(i, at):
        out = []
        for j in range(n):
            out.append(f"        {ss[j]} = {at[j]}")
        out += contact(ss, False)
        for k in range(r):
            g = " + ".join(f"{c!r} * {z}" for c, z in zip(g_rows[k], ss))
            out += [f"        g{k} = {g}",
                    f"        if not abs(g{k}) < {gap[k]!r}:",
                    f"            closed({k}, g{k} / {gap[k]!r}, ({', '.join(ss)},))",
                    f"        e{k} = g{k} / {gap[k]!r}",
                    f"        q{k} = 1.0 - e{k} * e{k}",
                    f"        F{k} = u{k} + (u{k} + {bias[k]!r} * e{k}) * e{k} * (a{k} + 2.0 * e{k} - e{k} * e{k} * e{k})"
                    f" / (q{k} * q{k}) + d{k}"]
        zs = ss + [f"F{k}" for k in range(r)]
        for j in range(n):
            out.append(f"        k{i}_{j} = " + " + ".join(f"{c!r} * {z}" for c, z in zip(f_rows[j], zs)))
        return out

    lines += stage(1, xs)
    lines += stage(2, [f"x{j} + 0.5 * dt * k1_{j}" for j in range(n)])
    lines += stage(3, [f"x{j} + 0.5 * dt * k2_{j}" for j in range(n)])
    lines += stage(4, [f"x{j} + dt * k3_{j}" for j in range(n)])
    for j in range(n):
        lines.append(f"        x{j} = x{j} + dt / 6.0 * (k1_{j} + 2.0 * k2_{j} + 2.0 * k3_{j} + k4_{j})")
    lines += contact(xs, True)
    lines.append(f"    return [{', '.join(xs)}], hit")
    return "\n".join(lines) + "\n"


def _closed(index, ratio, point):
    """Raise :class:`GapClosed` for actuator ``index``, or :class:`NonFiniteState` if the stage
    point ``point`` is not finite (an overflow is no closed gap, though its gap is NaN)."""
    for j, v in enumerate(point):
        if not math.isfinite(v):
            raise NonFiniteState(j, v)
    raise GapClosed(index, ratio)


class NonFiniteState(ArithmeticError):
    """A plant step gave a non-finite state: ``index`` (0-based) and ``value`` of the first."""

    def __init__(self, index, value):
        super().__init__(f"state {index + 1} is not finite after the step ({value!r})")
        self.index, self.value = index, value


def no_limit(value):
    """Whether a limit's value (``u_max``, ``du_max``, ``travel``) means "no limit": 0 (what the
    FMUs' start values say: a finite number every importer reads), +INF (accepted as the
    same), or anything else not > 0 (which the parameter rules refuse)."""
    return not 0.0 < value < math.inf


def as_limit(value):
    """A limit as the laws use it: its value, or +INF where it means no limit
    (:func:`no_limit`); 0 and INF then give the same arithmetic, bit for bit."""
    value = float(value)
    return math.inf if no_limit(value) else value


def as_matrix(name, value, shape=None):
    """Return ``value`` as a finite 2-D float array, or raise naming ``name``.

    Parameters
    ----------
    name : str
        Name used in error messages.
    value : array_like
        Scalar, 1-D or 2-D numbers. A 1-D array becomes a column.
    shape : tuple of int, optional
        Required shape.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"{name}: not a numeric array ({exc})") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    elif arr.ndim != 2:
        raise DimensionError(f"{name}: expected a matrix, got {arr.ndim} dimensions")
    if shape is not None and arr.shape != tuple(shape):
        raise DimensionError(f"{name}: expected shape {tuple(shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name}: contains a non-finite number (NaN or infinity)")
    return arr


def check_plant(A, B):
    """Check and convert the plant matrices; return ``(A, B)`` as float arrays.

    Raises
    ------
    DimensionError
        ``A`` not square, or ``B`` with a row count other than ``A``'s.
    DesignError
        A non-finite entry.
    """
    A = as_matrix("A", A)
    if A.shape[0] != A.shape[1]:
        raise DimensionError(f"A: must be square, got shape {A.shape}")
    B = as_matrix("B", B)
    if B.shape[0] != A.shape[0]:
        raise DimensionError(
            f"B: must have {A.shape[0]} rows (the order of A), got shape {B.shape}")
    return A, B


def check_period(name, value):
    """Return ``value`` as a float if it is a finite positive period."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise DesignError(f"{name}: not a number ({value!r})") from None
    if not np.isfinite(value) or value <= 0.0:
        raise DesignError(f"{name}: must be a finite number > 0, got {value!r}")
    return value


def zoh(A, B, h):
    """Exact zero-order-hold discretization at period ``h``.

    .. math::

        A_d = e^{A h}, \\qquad B_d = \\int_0^h e^{A \\tau} d\\tau \\, B

    computed as one matrix exponential of the block matrix ``[[A, B], [0, 0]] h``.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, r)
    """
    A, B = check_plant(A, B)
    h = check_period("h", h)
    n, r = B.shape
    M = np.zeros((n + r, n + r))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


# -- the travel stops: putting a state on the contact -------------------------------------

def _dot(row, x):
    """``row . x`` as the plain left-to-right sum over the nonzero coefficients (the native
    flavour's loop; independent of Python's ``sum``)."""
    acc = 0.0
    for c, v in zip(row, x):
        if c != 0.0:
            acc += c * v
    return acc


def _dot_all(a, b):
    """``a . b`` summed left to right over every term (plant.c's loops)."""
    acc = 0.0
    for u, v in zip(a, b):
        acc += float(u) * float(v)
    return acc


def _solve(M, b):
    """``M z = b`` for a small square ``M`` (lists of floats) by Gaussian elimination with
    partial pivoting, or None if a pivot is at most ``k eps max|M|`` (k the order): the
    native ``solve`` of plant.c, operation for operation."""
    k = len(M)
    a = [list(row) for row in M]
    z = list(b)
    big = max(abs(v) for row in a for v in row)
    tol = k * 2.220446049250313e-16 * big
    for c in range(k):
        p = c
        for i in range(c + 1, k):
            if abs(a[i][c]) > abs(a[p][c]):
                p = i
        if not abs(a[p][c]) > tol:
            return None
        a[c], a[p] = a[p], a[c]
        z[c], z[p] = z[p], z[c]
        for i in range(c + 1, k):
            f = a[i][c] / a[c][c]
            if f != 0.0:
                for j in range(c + 1, k):
                    a[i][j] -= f * a[c][j]
                z[i] -= f * z[c]
    for i in range(k - 1, -1, -1):
        acc = z[i]
        for j in range(i + 1, k):
            acc -= a[i][j] * z[j]
        z[i] = acc / a[i][i]
    return z


def _meet(rows, targets, x, free):
    """The state ``x`` (a list, not changed) with ``row . x' = target`` for each row, changing
    only the columns of ``free`` (a set) where a row is nonzero, by the least change of those
    (their minimum-norm correction; when there are as many of them as rows, the unique
    solution, computed from the targets alone); None if the rows cannot all be met there."""
    cols = [j for j in range(len(x)) if j in free and any(row[j] != 0.0 for row in rows)]
    if len(cols) < len(rows):
        return None
    # what the fixed columns contribute is moved to the right-hand side
    b = [t - _dot([0.0 if j in cols else c for j, c in enumerate(row)], x)
         for row, t in zip(rows, targets)]
    A = [[row[j] for j in cols] for row in rows]
    if len(cols) == len(rows):
        z = _solve(A, b)
    else:
        z0 = [x[j] for j in cols]
        y = _solve([[_dot(a, c) for c in A] for a in A], [bi - _dot(a, z0) for a, bi in zip(A, b)])
        z = None if y is None else [z0[j] + _dot([a[j] for a in A], y) for j in range(len(cols))]
    if z is None:
        return None
    out = list(x)
    for j, v in zip(cols, z):
        out[j] = v
    return out


def contact(x, active):
    """Put the state ``x`` (a list, changed in place) on the contact with the stops
    ``active``, tuples ``(P_i, (P A)_i, target)`` of the stopped outputs at or beyond their
    travel, ``target = +-travel`` on the side they are: an inelastic contact, each stopped
    output ``P_i x`` at its target and its rate ``(P A)_i x`` zero.

    In two stages, so that a huge state cannot lose the position to cancellation:

    1. the positions: only the columns where the rows ``P_i`` are nonzero change, by the least
       change that meets them. A row that is a unit vector (``P_i = +-e_j``, the default and
       the shipped specs' rows) has one such column, and ``x_j = +-target`` is *set* from the
       target: the stopped output is exactly on the stop whatever the state was. A general
       row is met by the minimum-norm correction of its columns ``z' = z + A' (A A')^-1 (b -
       A z)``, whose rounding leaves ``|P_i x' - target|`` of the order of ``eps |P_i| |x|``;
    2. the rates: the columns the positions did not fix, where the rows ``(P A)_i`` are
       nonzero, by the least change of those (for the maglev: ``x_2 = 5.69 travel``, set).

    A row that cannot be met together with the earlier ones (linearly dependent, or no
    column left) is left out: for the positions in the order of the stops, then the rates.
    The least change is over the columns each stage changes (the columns of the positions
    stay as set), which for unit rows is the least change of x meeting all the rows.
    """
    def greedy(rows, targets, state, free):
        kept, best = [], None
        for row, t in zip(rows, targets):
            trial = _meet([r for r, _ in kept] + [row], [t for _, t in kept] + [t], state, free)
            if trial is not None:
                kept.append((row, t))
                best = trial
        return best if best is not None else list(state)

    everything = set(range(len(x)))
    placed = greedy([p for p, _, _ in active], [t for _, _, t in active], x, everything)
    fixed = {j for p, _, _ in active for j, c in enumerate(p) if c != 0.0}
    x[:] = greedy([r for _, r, _ in active], [0.0] * len(active), placed, everything - fixed)


class PlantStepper:
    """Sampled plant: ``x[k+1] = Ad(h) x[k] + Bd(h) (sat(u) + d)`` for any step ``h``.

    The discretization is exact for inputs held over the step and cached per
    step size. The per-step path uses plain Python floats (no numpy on
    scalars), which is several times faster for the small orders of this
    field.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, r)
    x0 : array_like, shape (n,)
    u_max : array_like, shape (r,), optional
        Actuator limits: the force applied is ``u`` clipped to ``+-u_max`` (default: no limit;
        an entry of 0 or INF: none, :func:`no_limit`).
    travel, P : array_like, shapes (m,) and (m, n), optional
        Hard stops at ``|P[i] x| = travel[i]`` (default: none; a travel of 0 or INF: no stop). After a step that ends at or
        beyond a stop, the state is put on the contact (:func:`contact`): the stopped outputs
        at the stop and their rates ``P[i] A x`` zero (an inelastic contact), a unit row's
        state set to the stop whatever the force. While the force pushes into the stop the
        next free step ends beyond it again and the stage stays; it leaves when the force
        pulls it away. The contact is resolved at the end of each communication step
        (force_model 1: at every RK4 stage point and substep's end).
    res : array_like, shape (n,), optional
        Sensor resolution: ``y[j]`` rounded to a multiple of ``res[j]`` (``floor(v/q + 1/2)``;
        0: off).
    delay : int, optional
        Measurement delay in communication steps: ``y`` after step k measures ``x[k - delay]``.
    force_model : int, optional
        0 linear (exact ZOH), 1 the electromagnetic law of :func:`em_force` per actuator, with
        gap change ``G[k] x``, integrated by RK4 (see :data:`RK4_STEP`).
    gap, F_bias, G : array_like, shapes (r,), (r,), (r, n), optional
        The law's parameters (required for force_model 1).
    """

    #: Step sizes whose rows are kept (oldest dropped first): a host whose step
    #: t(n+1) - t(n) varies in its last bits must not grow the cache without bound.
    CACHE_SIZE = 16

    def __init__(self, A, B, x0, u_max=None, travel=None, P=None, res=None, delay=0,
                 force_model=0, gap=None, F_bias=None, G=None):
        self.A, self.B = check_plant(A, B)
        self.n, self.r = self.B.shape
        n, r = self.n, self.r
        self.x0 = as_matrix("x0", x0, (self.n, 1)).ravel()
        self._cache, self._anchors = {}, {}
        self._h = self._rows_h = None      # the latest step size and its rows
        self.u_max = [math.inf] * r if u_max is None else [as_limit(v) for v in u_max]
        self.limited = any(math.isfinite(v) for v in self.u_max)
        travel = [] if travel is None else [as_limit(v) for v in travel]     # 0, INF: no stop
        P = np.zeros((len(travel), n)) if P is None else np.asarray(P, dtype=float)
        # (index, travel, row of P, the row as a tuple: the check of every step in plain floats)
        self._stops = [(i, t, tuple(float(v) for v in P[i]))
                       for i, t in enumerate(travel) if math.isfinite(t)]
        # the check of every step, compiled: is any stopped output at or beyond its stop?
        self._exceeds = exceeds([row for _, _, row in self._stops],
                              [t for _, t, _ in self._stops]) if self._stops else None
        # d/dt P x = P A x (+ P B f): the rows of the rates, summed as the native loop sums them
        self._rate = [tuple(_dot_all(P[i], self.A[:, j]) for j in range(n)) for i in range(len(travel))]
        self.res = [0.0] * n if res is None else [float(v) for v in res]
        self.quantized = any(q > 0 for q in self.res)
        self.delay = int(delay)
        self.force_model = int(force_model)
        if self.force_model:
            self._gap, self._bias = [float(v) for v in gap], [float(v) for v in F_bias]
            rho = float(np.max(np.abs(np.linalg.eigvals(self.A)))) if n else 0.0
            self._rho = rho
            scope = {"closed": _closed, "exceeds": self._exceeds, "stop": self._stop_list}
            f_rows = np.hstack([self.A, self.B]).tolist()                 # x' = [A B] [x; F]
            g_rows = np.asarray(G, dtype=float).tolist()                  # the gaps G x
            exec(compile(_rk4_source(f_rows, g_rows, self._gap, self._bias,  # noqa: S102
                                     stops=self._exceeds is not None),
                         "<rk4>", "exec"), scope)                       # (numbers only)
            self._rk4_compiled = scope["rk4"]
        self.reset()

    def reset(self):
        """Return to the initial state ``x0``, with a delay line of ``x0``; at a stop if ``x0``
        is on one (the parameter rules refuse an ``x0`` beyond one)."""
        self.x = [float(v) for v in self.x0]
        self.history = [list(self.x) for _ in range(self.delay)]
        self.at_stop = bool(self._exceeds is not None and self._exceeds(self.x))

    def rows(self, h):
        """``[Ad(h) | Bd(h)]`` compiled by :func:`~.kernel.matvec`, made once per ``h``.

        A host that passes ``h = t(n+1) - t(n)`` gives step sizes that differ
        in their last bits, and a jittered step differs from the last one by
        a little: a step within 1 % of a cached ``h0`` is composed from it
        exactly, ``Ad(h) = E Ad(h0)`` and ``Bd(h) = E Bd(h0) + Bd(d)`` with
        ``d = h - h0``, ``E = exp(A d)`` and ``Bd(d)`` from their Taylor series
        (as many terms as bring the remainder below rounding), instead of a
        new matrix exponential.
        """
        rows = self._cache.get(h)
        if rows is None:
            near = min(self._anchors, key=lambda h0: abs(h - h0), default=None)
            if near is not None and abs(h - near) <= 1e-2 * near:
                rows = self._composed(near, h - near)
            else:
                Ad, Bd = zoh(self.A, self.B, h)
                rows = matvec(np.hstack([Ad, Bd]).tolist())
                if len(self._anchors) >= self.CACHE_SIZE:
                    del self._anchors[next(iter(self._anchors))]
                self._anchors[h] = rows       # composed steps start only from exponentials
            if len(self._cache) >= self.CACHE_SIZE:
                del self._cache[next(iter(self._cache))]
            self._cache[h] = rows
        return rows

    def _composed(self, h0, d):
        """Rows for the step ``h0 + d`` from those of ``h0`` (see :meth:`rows`)."""
        n = self.n
        M0 = np.array(self._anchors[h0].rows)
        Ad0, Bd0 = M0[:, :n], M0[:, n:]
        X = self.A * d
        norm = np.abs(X).sum(axis=0).max()
        term = np.eye(n)                  # (A d)^k / k!
        E, F = np.eye(n), np.eye(n)       # F = sum (A d)^k / (k+1)!: Bd(d) = F B d
        k = 0
        while True:
            k += 1
            term = term @ X / k
            E = E + term
            F = F + term / (k + 1)
            if norm ** (k + 1) / math.factorial(k + 1) < 1e-18 or k >= 30:
                break
        return matvec(np.hstack([E @ Ad0, E @ Bd0 + F @ self.B * d]).tolist())

    def step(self, u, h, d=None):
        """Advance by ``h`` with the command ``u`` (length r) and the disturbance ``d`` held.

        Raises :class:`NonFiniteState` (and keeps the state) if the new state is not
        finite: a step too long for an unstable plant, or a huge input; :class:`GapClosed`
        if force_model 1 closes a gap.
        """
        if self.limited:
            u = [min(max(v, -m), m) for v, m in zip(u, self.u_max)]
        if self.force_model:
            # the coil currents i0 (1 +- u / F_bias) cannot reverse: |u| <= F_bias (beyond it
            # the pair's force is no longer monotonic in the command)
            u = [min(max(v, -b), b) for v, b in zip(u, self._bias)]
            x, hit = self._rk4(u, [0.0] * self.r if d is None else list(d), h)
        else:
            f = list(u) if d is None else list(map(add, u, d))
            if h != self._h:
                self._h, self._rows_h = h, self.rows(h)
            x = self._rows_h(self.x + f)
        if not isfinite(sum(x)) and not all(map(isfinite, x)):   # the sum: one test
            j = next(i for i, v in enumerate(x) if not isfinite(v))
            raise NonFiniteState(j, x[j])
        if self.force_model:
            at_stop = hit                   # the stops acted inside the step, substep by substep
        else:
            at_stop = self._exceeds is not None and self._exceeds(x) and self._stop(x)
        if self.delay:
            self.history = self.history[1:] + [self.x]
        self.x, self.at_stop = x, at_stop
        return x

    def measured(self, noise):
        """``y``: the state ``delay`` steps ago plus ``noise``, rounded to the resolution."""
        x = self.history[0] if self.delay else self.x
        y = list(map(add, x, noise))
        if self.quantized:
            y = [q * math.floor(v / q + 0.5) if q > 0 else v for v, q in zip(y, self.res)]
        return y

    def _rk4(self, u, d, h):
        """Classical RK4 over the step in m = ceil(h rho(A) / RK4_STEP) equal substeps, the
        command and the load held: ``x' = A x + B F``, ``F_k = em_force(G_k x, u_k) + d_k``
        (a gap that closes raises :class:`GapClosed`). Compiled once per plant into
        straight-line code (:func:`_rk4_source`), the same operations in the same order as
        the loops written out there."""
        m = max(1, math.ceil(h * self._rho / RK4_STEP))
        return self._rk4_compiled(self.x, u, d, h / m, m)

    def _stop(self, x):
        """Put ``x`` (in place) on the stops it is at or beyond (:func:`contact`); True if it
        was at or beyond one."""
        active = []
        for i, travel, row in self._stops:
            pos = _dot(row, x)
            if abs(pos) >= travel:
                active.append((row, self._rate[i], math.copysign(travel, pos)))
        if not active:
            return False
        contact(x, active)
        return True

    def _stop_list(self, z):
        """:meth:`_stop` of a stage point of the RK4 step (force_model 1): ``z`` put on the
        contact and returned; a point that is not finite raises :class:`NonFiniteState`
        (an overflow must not be put on a stop as if it were a state)."""
        for j, v in enumerate(z):
            if not math.isfinite(v):
                raise NonFiniteState(j, v)
        self._stop(z)
        return z
