"""Continuous LTI plant model and its exact zero-order-hold discretization.

.. math::

    \\dot x = A x + B (u + d), \\qquad y = x + n

with ``A`` of shape (n, n) and ``B`` of shape (n, r).
"""

import math

import numpy as np
from scipy.linalg import expm

from .errors import DesignError, DimensionError
from .kernel import matvec

__all__ = ["as_matrix", "check_plant", "zoh", "PlantStepper", "NonFiniteState"]


class NonFiniteState(ArithmeticError):
    """A plant step gave a non-finite state: ``index`` (0-based) and ``value`` of the first."""

    def __init__(self, index, value):
        super().__init__(f"state {index + 1} is not finite after the step ({value!r})")
        self.index, self.value = index, value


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


class PlantStepper:
    """Sampled plant: ``x[k+1] = Ad(h) x[k] + Bd(h) (u + d)`` for any step ``h``.

    The discretization is exact for inputs held over the step and cached per
    step size. The per-step path uses plain Python floats (no numpy on
    scalars), which is several times faster for the small orders of this
    field.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, r)
    x0 : array_like, shape (n,)
    """

    #: Step sizes whose rows are kept (oldest dropped first): a host whose step
    #: t(n+1) - t(n) varies in its last bits must not grow the cache without bound.
    CACHE_SIZE = 16

    def __init__(self, A, B, x0):
        self.A, self.B = check_plant(A, B)
        self.n, self.r = self.B.shape
        self.x0 = as_matrix("x0", x0, (self.n, 1)).ravel()
        self._cache, self._anchors = {}, {}
        self._h = self._rows_h = None      # the latest step size and its rows
        self.reset()

    def reset(self):
        """Return to the initial state ``x0``."""
        self.x = [float(v) for v in self.x0]

    def rows(self, h):
        """``[Ad(h) | Bd(h)]`` compiled by :func:`~maglev_core.kernel.matvec`, made once per ``h``.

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

    def step(self, u, h):
        """Advance by ``h`` with the input vector ``u`` (length r, u + d) held.

        Raises :class:`NonFiniteState` (and keeps the state) if the new state
        is not finite: a step too long for an unstable plant, or a huge input.
        """
        if h != self._h:
            self._h, self._rows_h = h, self.rows(h)
        x = self._rows_h(self.x + list(u))
        if not all(map(math.isfinite, x)):
            j = next(i for i, v in enumerate(x) if not math.isfinite(v))
            raise NonFiniteState(j, x[j])
        self.x = x
        return x
