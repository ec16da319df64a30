"""Augmented optimal PI design and setpoint feedforward (paper eq. 2-6, 13).

For the plant ``x' = A x + B u`` (n states, r inputs) with integral action on
``y' = C' x`` (p channels, p <= r) the augmented system is

.. math::

    \\tilde A = \\begin{bmatrix} A & 0 \\\\ C' & 0 \\end{bmatrix}, \\qquad
    \\tilde B = \\begin{bmatrix} B \\\\ 0 \\end{bmatrix}

and the gain ``K = R^{-1} \\tilde B^T P = [K_C | K_I]`` with ``P`` the
stabilizing solution of the continuous algebraic Riccati equation

.. math::

    \\tilde A^T P + P \\tilde A - P \\tilde B R^{-1} \\tilde B^T P + \\tilde Q = 0.
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are

from .errors import DesignError, DimensionError
from .plant import as_matrix, check_plant

__all__ = ["PIDesign", "augment", "lqr_pi", "dlqr_pi", "feedforward"]

#: Relative tolerance of the rank, definiteness and stability checks.
RTOL = 1e-10

#: Stability margin a design must have: the slowest closed-loop pole decays at
#: least MARGIN times as fast as the fastest one, ``max Re(s) <= -MARGIN max |s|``
#: (discrete: ``1 - max |z| >= MARGIN``). A smaller margin is stability by
#: rounding only, e.g. a zero integral weight: the integral pole then sits at
#: about -1e-23 and there is no integral action.
MARGIN = 1e-9


@dataclass(frozen=True)
class PIDesign:
    """Result of :func:`lqr_pi`.

    Attributes
    ----------
    K_C : ndarray, shape (r, n)   state-feedback part of the gain
    K_I : ndarray, shape (r, p)   integral part of the gain
    P : ndarray, shape (n+p, n+p) Riccati solution
    N_x : ndarray, shape (n, p)   setpoint-to-state feedforward, x_R = N_x r
    N_u : ndarray, shape (r, p)   setpoint-to-input feedforward, u_R = N_u r
    poles : ndarray, shape (n+p,) closed-loop poles of A~ - B~ K
    """

    K_C: np.ndarray
    K_I: np.ndarray
    P: np.ndarray
    N_x: np.ndarray
    N_u: np.ndarray
    poles: np.ndarray

    @property
    def K(self):
        """The full gain ``[K_C | K_I]``, shape (r, n+p)."""
        return np.hstack([self.K_C, self.K_I])


def augment(A, B, Cp):
    """Return ``(A~, B~)`` of the integral-augmented system (eq. 2)."""
    A, B = check_plant(A, B)
    n = A.shape[0]
    Cp = as_matrix("C'", Cp)
    if Cp.shape[1] != n:
        raise DimensionError(f"C': must have {n} columns (the order of A), got shape {Cp.shape}")
    p = Cp.shape[0]
    At = np.block([[A, np.zeros((n, p))], [Cp, np.zeros((p, p))]])
    Bt = np.vstack([B, np.zeros((p, B.shape[1]))])
    return At, Bt


def _check_weights(Q, R, nq, r):
    Q = as_matrix("Q", Q)
    if Q.shape == (nq, 1) or Q.shape == (1, nq):
        Q = np.diag(Q.ravel())
    if Q.shape != (nq, nq):
        raise DimensionError(f"Q: expected shape ({nq}, {nq}) or a diagonal of {nq}, got {Q.shape}")
    R = as_matrix("R", R)
    if R.shape == (r, 1) and r > 1:
        R = np.diag(R.ravel())
    if R.shape != (r, r):
        raise DimensionError(f"R: expected shape ({r}, {r}), got {R.shape}")
    for name, M in (("Q", Q), ("R", R)):
        if np.max(np.abs(M - M.T)) > RTOL * np.max(np.abs(M)):
            raise DesignError(f"{name}: must be symmetric")
    eig_q = np.linalg.eigvalsh(Q)
    if eig_q.min() < -RTOL * max(1.0, np.abs(eig_q).max()):
        raise DesignError(f"Q: must be positive semi-definite (smallest eigenvalue {eig_q.min():.6g})")
    eig_r = np.linalg.eigvalsh(R)
    if eig_r.min() <= RTOL * max(1.0, np.abs(eig_r).max()):
        raise DesignError(f"R: must be positive definite (smallest eigenvalue {eig_r.min():.6g})")
    return Q, R


def eig_text(lam):
    """An eigenvalue in messages, as the native flavour prints it: ``%.6g`` or ``%.6g%+.6gj``."""
    lam = complex(lam)
    return f"{lam.real:.6g}" if lam.imag == 0 else f"{lam.real:.6g}{lam.imag:+.6g}j"


def sorted_eigs(values):
    """Eigenvalues sorted by real, then imaginary part (the order messages list them in)."""
    return sorted((complex(v) for v in values), key=lambda z: (z.real, z.imag))


def _uncontrollable_modes(A, B, discrete=False, on_axis=False):
    """Eigenvalues of ``A`` that fail the PBH test with ``B``: the unstable ones (Re >= 0, or
    |z| >= 1), or with ``on_axis`` those on the imaginary axis (|z| = 1)."""
    n = A.shape[0]
    scale = max(1.0, np.abs(A).max(), np.abs(B).max())
    bad = []
    for lam in sorted_eigs(np.linalg.eigvals(A)):
        if on_axis:     # the axis test scales with A alone: B (then Q) may be huge
            skip = (abs(abs(lam) - 1.0) > RTOL if discrete
                    else abs(lam.real) > RTOL * max(1.0, np.abs(A).max()))
        else:
            skip = (abs(lam) < 1.0 - RTOL) if discrete else (lam.real < -RTOL * scale)
        if skip:
            continue
        M = np.hstack([lam * np.eye(n) - A, B])
        if on_axis:     # unit columns: a badly scaled Q (2e6 .. 1e14) must not look rank deficient
            norms = np.linalg.norm(M, axis=0)
            M = M / np.where(norms > 0, norms, 1.0)
        s = np.linalg.svd(M, compute_uv=False)
        if s[-1] <= 1e-9 * s[0]:
            bad.append(lam)
    return bad


def _check_detectable(A, Q, discrete, name):
    """Refuse a mode on the imaginary axis that ``Q`` does not see (PBH on (A', Q)): the
    Riccati equation then has no stabilizing solution, e.g. an integral weighted zero."""
    bad = _uncontrollable_modes(A.T, Q, discrete, on_axis=True)
    if bad:
        modes = ", ".join(eig_text(lam) for lam in bad)
        raise DesignError(f"(Q, {name}): unobservable mode(s) on the imaginary axis at {modes}: "
                          "the Riccati equation has no stabilizing solution; is the weight of an "
                          "integral (or of an undamped mode) zero? Without it the design has no "
                          "integral action")


def _no_margin(detail):
    return (f"closed loop without a stability margin ({detail}; the margin must be at least "
            f"{MARGIN:g}): is a weight of an integral or a state zero? Without it the design "
            "has no (integral) action on that mode")


def feedforward(A, B, Cp):
    """Setpoint feedforward ``(N_x, N_u)`` from eq. 13 and ``C' x_R = r``.

    Solves

    .. math::

        \\begin{bmatrix} A & B \\\\ C' & 0 \\end{bmatrix}
        \\begin{bmatrix} N_x \\\\ N_u \\end{bmatrix} =
        \\begin{bmatrix} 0 \\\\ I_p \\end{bmatrix}

    exactly when p = r; for p < r the minimum-norm solution is returned.

    Raises
    ------
    DesignError
        The matrix has rank below n + p: some setpoint admits no equilibrium.
    """
    A, B = check_plant(A, B)
    n, r = B.shape
    Cp = as_matrix("C'", Cp)
    p = Cp.shape[0]
    if Cp.shape[1] != n:
        raise DimensionError(f"C': must have {n} columns (the order of A), got shape {Cp.shape}")
    if p > r:
        raise DimensionError(f"C': {p} integral channels need at least as many inputs, B has {r}")
    M = np.block([[A, B], [Cp, np.zeros((p, r))]])
    rhs = np.vstack([np.zeros((n, p)), np.eye(p)])
    s = np.linalg.svd(M, compute_uv=False)   # min(2n+p, n+r) = n+p values
    if s[n + p - 1] <= 1e-12 * s[0]:
        raise DesignError(
            "[[A, B], [C', 0]]: singular, the plant has a zero at s = 0 on the integral "
            "channel, so no equilibrium (x_R, u_R) exists for a setpoint")
    N = np.linalg.solve(M, rhs) if p == r else np.linalg.pinv(M) @ rhs
    return N[:n], N[n:]


def lqr_pi(A, B, Cp, Q, R):
    """Optimal PI gains for the integral-augmented plant (eq. 2-5).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, r)
    Cp : array_like, shape (p, n)
        Rows of the outputs with integral action, ``y' = C' x``.
    Q : array_like, shape (n+p, n+p) or (n+p,)
        State weight of the augmented system ``[x - x_R; xi]``; a vector is a
        diagonal. Symmetric positive semi-definite.
    R : array_like, shape (r, r)
        Input weight, symmetric positive definite.

    Returns
    -------
    PIDesign

    Raises
    ------
    DimensionError, DesignError
        Inconsistent shapes, non-finite numbers, Q not PSD, R not PD,
        (A~, B~) not stabilizable, no setpoint equilibrium, or a Riccati
        equation without a stabilizing solution.
    """
    # Check the arguments
    At, Bt = augment(A, B, Cp)
    A, B = check_plant(A, B)
    n, r = B.shape
    nq = At.shape[0]
    Q, R = _check_weights(Q, R, nq, r)
    bad = _uncontrollable_modes(At, Bt)
    if bad:
        modes = ", ".join(eig_text(lam) for lam in bad)
        raise DesignError(f"(A~, B~): not stabilizable, uncontrollable mode(s) at {modes}")
    N_x, N_u = feedforward(A, B, Cp)
    _check_detectable(At, Q, False, "A~")

    # Compute: Riccati solution and gain
    try:
        P = solve_continuous_are(At, Bt, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"Riccati equation: no stabilizing solution ({exc}); "
                          "check that (Q, A~) has no unobservable mode on the imaginary axis") from None
    K = np.linalg.solve(R, Bt.T @ P)
    poles = np.linalg.eigvals(At - Bt @ K)
    if not np.all(np.isfinite(K)) or poles.real.max() >= 0.0:
        raise DesignError(f"Riccati equation: closed loop not stable (poles "
                          f"{', '.join(eig_text(z) for z in sorted_eigs(poles))})")
    slowest, fastest = poles.real.max(), np.abs(poles).max()
    if slowest > -MARGIN * fastest:
        raise DesignError(_no_margin(f"slowest pole decays at {-slowest:.6g} 1/s, the fastest "
                                     f"at {fastest:.6g} 1/s"))
    return PIDesign(K_C=K[:, :n], K_I=K[:, n:], P=P, N_x=N_x, N_u=N_u, poles=poles)


def dlqr_pi(A, B, Cp, Q, R, Ts):
    """Discrete optimal PI gains for the plant sampled at ``Ts`` (an option; the paper's is :func:`lqr_pi`).

    The augmented sampled system, with the exact ZOH ``(Ad, Bd)`` and the
    forward-Euler integral of the sampled laws,

    .. math::

        \\tilde A_d = \\begin{bmatrix} A_d & 0 \\\\ T_s C' & I \\end{bmatrix}, \\qquad
        \\tilde B_d = \\begin{bmatrix} B_d \\\\ 0 \\end{bmatrix}

    with the cost ``sum (z' Q z + u' R u) Ts`` (the continuous cost's Riemann
    sum), solved by the discrete algebraic Riccati equation:
    ``K = (R Ts + B~d' P B~d)^-1 B~d' P A~d``. Same checks and result type as
    :func:`lqr_pi`; ``poles`` are the closed-loop eigenvalues (inside the unit
    circle).
    """
    from scipy.linalg import solve_discrete_are

    from .plant import check_period, zoh

    # Check the arguments, as for the continuous design
    A, B = check_plant(A, B)
    Ts = check_period("Ts", Ts)
    At, Bt = augment(A, B, Cp)
    n, r = B.shape
    nq = At.shape[0]
    p = nq - n
    Q, R = _check_weights(Q, R, nq, r)
    Cp = as_matrix("C'", Cp)
    N_x, N_u = feedforward(A, B, Cp)

    # The sampled augmented system
    Ad, Bd = zoh(A, B, Ts)
    Atd = np.block([[Ad, np.zeros((n, p))], [Ts * Cp, np.eye(p)]])
    Btd = np.vstack([Bd, np.zeros((p, r))])
    bad = _uncontrollable_modes(Atd, Btd, discrete=True)
    if bad:
        modes = ", ".join(eig_text(lam) for lam in bad)
        raise DesignError(f"(A~d, B~d): not stabilizable, uncontrollable mode(s) at {modes}")
    _check_detectable(Atd, Q, True, "A~d")

    # Compute: Riccati solution and gain
    try:
        P = solve_discrete_are(Atd, Btd, Q * Ts, R * Ts)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"discrete Riccati equation: no stabilizing solution ({exc})") from None
    K = np.linalg.solve(R * Ts + Btd.T @ P @ Btd, Btd.T @ P @ Atd)
    poles = np.linalg.eigvals(Atd - Btd @ K)
    if not np.all(np.isfinite(K)) or np.abs(poles).max() >= 1.0:
        raise DesignError(f"discrete Riccati equation: closed loop not stable (poles "
                          f"{', '.join(eig_text(z) for z in sorted_eigs(poles))})")
    if 1.0 - np.abs(poles).max() < MARGIN:
        raise DesignError(_no_margin(f"largest pole magnitude 1 - {1.0 - np.abs(poles).max():.6g}"))
    return PIDesign(K_C=K[:, :n], K_I=K[:, n:], P=P, N_x=N_x, N_u=N_u, poles=poles)
