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

The integral is forward Euler, as on the paper's DSP. The reference model is
propagated in both modes (it is the ``xm`` output); only mode 1 feeds it into
the integral. Each law is a discrete LTI system in the controller state
``s = [x_m; xi]`` and the sample ``w = [r; y]``::

    u[k]   = Cu s[k] + Du w[k]
    s[k+1] = As s[k] + Bs w[k]

whose matrices are written out from the equations above in
:func:`law_matrices`; the stepper evaluates them with plain floats.
"""

from operator import mul

import numpy as np

from .design import PIDesign
from .errors import DesignError
from .plant import as_matrix, check_period, check_plant, zoh

__all__ = ["CONVENTIONAL", "MULTISCALE", "MODES", "law_matrices", "SampledLaw", "SampleClock"]

CONVENTIONAL = 0
MULTISCALE = 1
MODES = {CONVENTIONAL: "conventional optimal PI (eq. 6)",
         MULTISCALE: "multiscale model following (eq. 7-12)"}


def law_matrices(A, B, Cp, design: PIDesign, Ts, mode):
    """Matrices ``(As, Bs, Cu, Du)`` of the sampled law in state ``[x_m; xi]``.

    Shapes: As (n+p, n+p), Bs (n+p, p+n), Cu (r, n+p), Du (r, p+n).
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
    return As, Bs, Cu, Du


class SampledLaw:
    """One sampled control law: call :meth:`sample` once per period ``Ts``.

    Parameters
    ----------
    A, B, Cp, design, Ts, mode
        As in :func:`law_matrices`.
    xm0 : array_like, shape (n,)
        Initial reference-model state.
    """

    def __init__(self, A, B, Cp, design, Ts, mode, xm0):
        As, Bs, Cu, Du = law_matrices(A, B, Cp, design, Ts, mode)
        self.mode = mode
        self.Ts = float(Ts)
        self.n = check_plant(A, B)[1].shape[0]
        self.r, self.p = Cu.shape[0], As.shape[0] - self.n
        self.s0 = as_matrix("xm0", xm0, (self.n, 1)).ravel().tolist() + [0.0] * self.p
        M = np.block([[Cu, Du], [As, Bs]])
        self._rows = tuple(tuple(row) for row in M.tolist())
        self.reset()

    def reset(self):
        """Back to ``x_m = xm0``, ``xi = 0``, ``u = 0`` (no command before the first sample)."""
        self.s = list(self.s0)
        self.u = [0.0] * self.r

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
        z = self.s + w
        out = [sum(map(mul, row, z)) for row in self._rows]
        self.u = out[:self.r]
        self.s = out[self.r:]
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
        """Number of samples to take in ``[t, t + h)``; advances the counter."""
        count = 0
        end = t + h - self.eps
        while self.t_next < end:
            self.j += 1
            self.t_next = self.t0 + self.j * self.Ts
            count += 1
        return count
