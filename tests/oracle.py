"""Independent oracle: the sampled-data closed loop built by hand from python-control.

Gains from ``control.lqr`` on the augmented system, ZOH from ``control.c2d``,
the closed-loop matrix written out with ``np.block``; nothing here imports the
project's code.
"""

import control as ct
import numpy as np

A = np.array([[-5.69, 1.0], [5477.53, 0.0]])
B = np.array([[0.0], [3.19]])
CP = np.array([[1.0, 0.0]])
TS = 2e-4


def gains(q_int=1e12, q_pos=2e6, q_vel=1e3, r_u=1.0, A=A, B=B, discrete_Ts=None):
    """(K_C, K_I, N_x, N_u): python-control's LQ gains (``dlqr`` of the sampled system if asked)."""
    Q, R = np.diag([q_pos, q_vel, q_int]), np.array([[r_u]])
    if discrete_Ts is None:
        At = np.block([[A, np.zeros((2, 1))], [CP, np.zeros((1, 1))]])
        Bt = np.vstack([B, np.zeros((1, 1))])
        K, _, _ = ct.lqr(At, Bt, Q, R)
    else:
        d = ct.c2d(ct.ss(A, B, np.eye(2), 0), discrete_Ts, "zoh")
        Atd = np.block([[d.A, np.zeros((2, 1))], [discrete_Ts * CP, np.eye(1)]])
        Btd = np.vstack([d.B, np.zeros((1, 1))])
        K, _, _ = ct.dlqr(Atd, Btd, Q * discrete_Ts, R * discrete_Ts)
    N = np.linalg.solve(np.block([[A, B], [CP, np.zeros((1, 1))]]), np.array([[0.0], [0.0], [1.0]]))
    Nx, Nu = N[:2], N[2:]
    return K[:, :2], K[:, 2:], Nx, Nu


def closed_loop(mode, order="gauss-seidel", q_int=1e12, Ts=TS, A_plant=A, B_plant=B,
                discrete=False):
    """(Phi, Gamma) of z[k+1] = Phi z[k] + Gamma r for z = [x_p, x_m, xi] (+ [u_prev] in Jacobi)."""
    KC, KI, Nx, Nu = gains(q_int, discrete_Ts=Ts if discrete else None)
    F = Nu + KC @ Nx
    Ad, Bd = (np.asarray(m) for m in (lambda d: (d.A, d.B))(ct.c2d(ct.ss(A, B, np.eye(2), 0), Ts, "zoh")))
    Adp, Bdp = (np.asarray(m) for m in (lambda d: (d.A, d.B))(ct.c2d(ct.ss(A_plant, B_plant, np.eye(2), 0), Ts, "zoh")))
    Z = np.zeros
    xi_from_xm = -Ts * CP if mode == "multiscale" else Z((1, 2))
    xi_from_r = Z((1, 1)) if mode == "multiscale" else -Ts * np.eye(1)
    model = [Z((2, 2)), Ad - Bd @ KC, Z((2, 1))]
    integral = [Ts * CP, xi_from_xm, np.eye(1)]
    if order == "gauss-seidel":
        Phi = np.block([[Adp - Bdp @ KC, Z((2, 2)), -Bdp @ KI], model, integral])
        Gam = np.vstack([Bdp @ F, Bd @ F, xi_from_r])
    else:
        Phi = np.block([[Adp, Z((2, 2)), Z((2, 1)), Bdp],
                        model + [Z((2, 1))],
                        integral + [Z((1, 1))],
                        [-KC, Z((1, 2)), -KI, Z((1, 1))]])
        Gam = np.vstack([Z((2, 1)), Bd @ F, xi_from_r, F])
    return Phi, Gam


def simulate(mode, r, n, order="gauss-seidel", **kw):
    """States z[0..n-1] for a constant setpoint r from rest."""
    Phi, Gam = closed_loop(mode, order, **kw)
    z = np.zeros(Phi.shape[0])
    out = np.empty((n, Phi.shape[0]))
    for k in range(n):
        out[k] = z
        z = Phi @ z + Gam[:, 0] * r
    return out
