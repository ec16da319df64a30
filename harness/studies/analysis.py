"""Loop analysis with python-control, on the matrices an FMU reports.

The controller FMU exposes its model (``a11`` ... ``b2``), its sample period
and the gains it designed (calculated parameters ``K_pos``, ``K_vel``,
``K_int``); :func:`read_design` reads them back through fmpy, so the analysis
is of exactly what the FMU computes, with no second implementation of the
design.

Loop broken at the plant input (point A of the paper's Fig. 1). With full
state feedback and integral action the controller seen from the plant is
``u = -(K_C y + K_I xi)``, ``xi' = C' y`` (the setpoint and the reference model
enter from outside the loop), so

* continuous design: ``L(s) = K (sI - A~)^-1 B~``
* sampled at Ts with ZOH and forward-Euler integral: ``L(z) = C(z) P_zoh(z)``
  with ``C(z) = K_C + K_I Ts C' / (z - 1)``
* sampled with one sample of computational delay (Jacobi): ``z^-1 L(z)``

Closed loop ``1 + L``; the plant has one unstable pole, so stability needs one
counter-clockwise encirclement of -1.
"""

from dataclasses import dataclass

import control as ct
import numpy as np

from ...interface.parameters import MAGLEV_SPEC

from ..runtime.fmu import Fmu

__all__ = ["Design", "read_design", "loops", "margins", "closed_loop_stable", "encirclements",
           "nyquist_contour", "sensitivities"]

#: The integrated output C' = [1, 0] of the scalar maglev controller: the core's.
C_INT = np.asarray(MAGLEV_SPEC.Cp, dtype=float)


@dataclass(frozen=True)
class Design:
    """Model and gains of a controller FMU."""

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray       # [K_pos, K_vel, K_int], shape (1, 3)
    Ts: float

    @property
    def augmented(self):
        At = np.block([[self.A, np.zeros((2, 1))], [C_INT, np.zeros((1, 1))]])
        Bt = np.vstack([self.B, np.zeros((1, 1))])
        return At, Bt


def read_design(controller_fmu, parameters=None):
    """Initialize the controller FMU and read back its model, Ts and gains."""
    f = Fmu(controller_fmu, "analysis", parameters)
    try:
        f.initialize(0.0)
        a11, a12, a21, a22, b1, b2, Ts, kp, kv, ki = f.get(
            ["a11", "a12", "a21", "a22", "b1", "b2", "Ts", "K_pos", "K_vel", "K_int"])
    finally:
        f.close()
    return Design(A=np.array([[a11, a12], [a21, a22]]), B=np.array([[b1], [b2]]),
                  K=np.array([[kp, kv, ki]]), Ts=Ts)


def loops(d, A_plant=None, B_plant=None):
    """The three loop transfer functions at the plant input: continuous, sampled, delayed.

    ``A_plant``, ``B_plant`` give a plant other than the controller's model
    (robustness); the controller is always the FMU's.
    """
    A_p = d.A if A_plant is None else np.asarray(A_plant, float)
    B_p = d.B if B_plant is None else np.asarray(B_plant, float)
    At = np.block([[A_p, np.zeros((2, 1))], [C_INT, np.zeros((1, 1))]])
    Bt = np.vstack([B_p, np.zeros((1, 1))])
    continuous = ct.ss(At, Bt, d.K, 0)
    plant = ct.c2d(ct.ss(A_p, B_p, np.eye(2), 0), d.Ts, "zoh")
    K_C, K_I = d.K[:, :2], d.K[:, 2:]
    controller = ct.ss(np.eye(1), d.Ts * C_INT, K_I, K_C, d.Ts)
    sampled = ct.series(plant, controller)
    delayed = ct.series(sampled, ct.tf([1], [1, 0], d.Ts))
    return {"continuous": continuous, "sampled": sampled, "delayed": delayed}


def margins(L):
    """Gain margins (lower and upper, dB), phase margin (deg), encirclements of -1.

    The lower margin is how far the loop gain may be *reduced* (this loop is
    open-loop unstable, so it has one), the upper how far it may be raised
    (infinite for the continuous LQ design). ``encirclements_ccw`` counts
    counter-clockwise encirclements of -1 (python-control counts clockwise).
    """
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(L, returnall=True)
    gm = np.atleast_1d(gm)
    wpc = np.atleast_1d(wpc)
    db = 20 * np.log10(gm[np.isfinite(gm) & (gm > 0)])
    lower, upper = db[db < 0], db[db > 0]
    to_hz = 1.0 / (2 * np.pi)
    out = {
        "gain_margin_lower_db": float(-lower.max()) if lower.size else float("inf"),
        "gain_margin_upper_db": float(upper.min()) if upper.size else float("inf"),
        "phase_margin_deg": float(np.min(pm)) if np.size(pm) else float("inf"),
        "crossover_hz": float(np.min(wgc) * to_hz) if np.size(wgc) else float("nan"),
        "phase_crossovers_hz": [float(w * to_hz) for w in wpc],
        "encirclements_ccw": encirclements(L),
        "encirclements_ccw_python_control": int(-ct.nyquist_response(L).count),
        "open_loop_unstable_poles": int(np.sum(np.abs(L.poles()) > 1 + 1e-12) if L.isdtime()
                                        else np.sum(L.poles().real > 1e-12)),
    }
    out["gain_margin_db"] = min(out["gain_margin_lower_db"], out["gain_margin_upper_db"])
    out["closed_loop_stable"] = closed_loop_stable(L)
    return out


def closed_loop_stable(L):
    """Whether the negative-feedback loop ``1 + L`` is stable (closed-loop poles)."""
    poles = ct.feedback(L, 1).poles()
    return bool(np.all(np.abs(poles) < 1) if L.isdtime() else np.all(poles.real < 0))


def encirclements(L, n=20000):
    """Counter-clockwise encirclements of -1 by L along the Nyquist contour.

    The winding number of ``1 + L`` about 0, with the contour just outside the
    stability boundary (``Re s = 1e-7`` or ``|z| = 1 + 1e-7``) so that the
    integrator's pole on it counts as stable, sampled densely (log-spaced
    towards that pole). Counted here rather than by python-control, whose
    ``nyquist_response`` counts 2 for the delayed loop (poles at z = 0 and
    z = 1): its closed loop is stable with one unstable open-loop pole, which
    needs exactly one.
    """
    if L.isdtime():
        side = np.logspace(-9, np.log10(np.pi), n)
        arg = np.concatenate([-side[::-1], side])
        points = (1 + 1e-7) * np.exp(1j * arg)
    else:
        side = np.logspace(-6, 9, n)
        points = 1e-7 + 1j * np.concatenate([-side[::-1], side])
    phase = np.unwrap(np.angle(1.0 + np.asarray(L(points)).reshape(-1)))
    return int(round((phase[-1] - phase[0]) / (2 * np.pi)))


def nyquist_contour(L, f_min=1e-4, n=3000, indent=None):
    """The image under ``L`` of the whole Nyquist contour, as a closed curve in its direction.

    The contour: the negative frequencies from Nyquist's frequency (or 1 MHz)
    up to ``-f_min``, the small half circle around the integrator's pole (``s =
    0`` or ``z = 1``, passed on its unstable side, so that the pole counts as
    stable, as in :func:`encirclements`), and the positive frequencies from
    ``f_min`` up. (The rest of the continuous contour, the half circle at
    infinity, maps to ``L = 0``; the discrete one is the unit circle, closed.)

    Returns ``{"f_hz": signed frequency (NaN on the half circle), "L": complex,
    "part": -1, 0 or +1}``, arrays in the order of the contour.
    """
    f_max = 0.5 / L.dt if L.isdtime() else 1e6
    f = np.logspace(np.log10(f_min), np.log10(f_max), n)
    w = 2 * np.pi * f
    if L.isdtime():
        rho = w[0] * L.dt if indent is None else indent
        theta = np.linspace(-np.pi / 2, np.pi / 2, n // 4)
        pos = np.exp(1j * w * L.dt)
        around = 1.0 + rho * np.exp(1j * theta)
    else:
        rho = w[0] if indent is None else indent
        theta = np.linspace(-np.pi / 2, np.pi / 2, n // 4)
        pos = 1j * w
        around = rho * np.exp(1j * theta)
    points = np.concatenate([np.conj(pos[::-1]), around, pos])
    values = np.asarray(L(points)).reshape(-1)
    return {"f_hz": np.concatenate([-f[::-1], np.full(len(around), np.nan), f]),
            "L": values,
            "part": np.concatenate([-np.ones(n, int), np.zeros(len(around), int), np.ones(n, int)])}


def sensitivities(d, f):
    """Eq. 20 and 21 at frequencies ``f`` (Hz): d -> (pos, vel) and n_pos -> pos, n_vel -> vel.

    ``T_d = (sI - A~ + B~K)^-1 B~``, ``T_n = (sI - A~ + B~K)^-1 B~ K``.
    """
    At, Bt = d.augmented
    Acl = At - Bt @ d.K
    Td = np.empty((len(f), 3), complex)
    Tn = np.empty((len(f), 3, 3), complex)
    for i, fi in enumerate(f):
        M = 2j * np.pi * fi * np.eye(3) - Acl
        Td[i] = np.linalg.solve(M, Bt)[:, 0]
        Tn[i] = np.linalg.solve(M, Bt @ d.K)
    return {"Td_pos": Td[:, 0], "Td_vel": Td[:, 1], "Tn_pos": Tn[:, 0, 0], "Tn_vel": Tn[:, 1, 1]}
