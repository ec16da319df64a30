"""The native flavour's LQ-PI design (native/design.c on linalg.c) against python-control and
the Python flavour's design, on the paper's designs and on 200 seeded random plants.

design.c is compiled with linalg.c into a test library (``-DINTERNAL=`` exports its
functions) and called through ctypes with run-time dimensions.
"""

import ctypes
import shutil
import subprocess

import control
import numpy as np
import pytest

from multiscale_fmu.build.native import NATIVE, constants_header
from multiscale_fmu.control import DesignError, dlqr_pi, lqr_pi
from test_native_linalg import refined_gain, stabilizable

A_MAGLEV = np.array([[-5.69, 1.0], [5477.53, 0.0]])
B_MAGLEV = np.array([[0.0], [3.19]])
CP_MAGLEV = np.array([[1.0, 0.0]])
N_RANDOM = 200


class Gains(ctypes.Structure):
    _fields_ = [(name, ctypes.POINTER(ctypes.c_double)) for name in ("K_C", "K_I", "N_x", "N_u")]


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found: cannot build fmu_src/native/design.c")
    folder = tmp_path_factory.mktemp("design")
    (folder / "constants.h").write_text(constants_header())      # the build's generated header
    out = folder / "design.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    "-DINTERNAL=", "-ffp-contract=off", f"-I{folder}", str(NATIVE / "design.c"),
                    str(NATIVE / "linalg.c"), "-o", str(out), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    lib.pi_design.restype = ctypes.c_int

    def call(A, B, Cp, Q, R, Ts=2e-4, discrete=False):
        A, B, Cp, Q, R = (np.ascontiguousarray(x, dtype=float) for x in (A, B, Cp, Q, R))
        n, r = B.shape
        p = Cp.shape[0]
        out = {"K_C": np.zeros((r, n)), "K_I": np.zeros((r, p)), "N_x": np.zeros((n, p)),
               "N_u": np.zeros((r, p))}
        ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
        gains = Gains(*(ptr(out[k]) for k in ("K_C", "K_I", "N_x", "N_u")))
        why = ctypes.create_string_buffer(800)
        ok = lib.pi_design(n, r, p, ptr(A), ptr(B), ptr(Cp), ptr(Q), ptr(R), ctypes.c_double(Ts),
                           int(discrete), ctypes.byref(gains), why, ctypes.c_size_t(800))
        return ok, out, why.value.decode()
    return call


def rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b)


@pytest.mark.parametrize("q_int", [1e8, 1e10, 1e12, 1e14])
@pytest.mark.parametrize("discrete", [False, True])
def test_the_paper_designs_equal_python_control(design, q_int, discrete):
    Q, R, Ts = np.diag([2e6, 1e3, q_int]), np.eye(1), 2e-4
    ok, g, why = design(A_MAGLEV, B_MAGLEV, CP_MAGLEV, Q, R, Ts, discrete)
    assert ok, why
    ref = (dlqr_pi(A_MAGLEV, B_MAGLEV, CP_MAGLEV, Q, R, Ts) if discrete
           else lqr_pi(A_MAGLEV, B_MAGLEV, CP_MAGLEV, Q, R))
    At = np.block([[A_MAGLEV, np.zeros((2, 1))], [CP_MAGLEV, np.zeros((1, 1))]])
    if discrete:
        from scipy.signal import cont2discrete
        Ad, Bd, *_ = cont2discrete((A_MAGLEV, B_MAGLEV, np.eye(2), np.zeros((2, 1))), Ts, "zoh")
        Atd = np.block([[Ad, np.zeros((2, 1))], [Ts * CP_MAGLEV, np.eye(1)]])
        K, _, _ = control.dlqr(Atd, np.vstack([Bd, [[0.0]]]), Q * Ts, R * Ts)
    else:
        K, _, _ = control.lqr(At, np.vstack([B_MAGLEV, [[0.0]]]), Q, R)
    assert rel(np.hstack([g["K_C"], g["K_I"]]), K) <= 1e-9
    for key in ("N_x", "N_u"):
        assert rel(g[key], getattr(ref, key)) <= 1e-12


def random_plant(rng):
    """n <= 8 states (some unstable, units over two decades), r <= 3 inputs, p <= r tracked
    outputs; Q diagonal over 12 decades, R over 3."""
    while True:
        n, r = int(rng.integers(1, 9)), int(rng.integers(1, 4))
        p = int(rng.integers(1, r + 1))
        A = 10 ** rng.uniform(-1, 2) * rng.standard_normal((n, n)) / np.sqrt(n)
        if np.linalg.eigvals(A).real.max() > 0:
            break
    T = 10 ** rng.uniform(-1, 1, n)
    A, B = A * T[:, None] / T[None, :], rng.standard_normal((n, r)) * T[:, None]
    Cp = rng.standard_normal((p, n)) / T[None, :]
    return A, B, Cp, np.diag(10 ** rng.uniform(-2, 10, n + p)), np.diag(10 ** rng.uniform(-1, 2, r))


def test_200_random_plants_equal_python_control_or_are_refused_by_both(design):
    """Where python-control's gain is trustworthy (two Newton steps in long double leave it
    within 1e-10), the C design equals it to 1e-9; the feedforward equals the Python
    flavour's. A plant the Python flavour refuses, the C one refuses too."""
    rng = np.random.default_rng(20261213)
    compared, refused_both, untrusted = 0, 0, 0
    while compared < N_RANDOM:
        A, B, Cp, Q, R = random_plant(rng)
        n, p = A.shape[0], Cp.shape[0]
        At = np.block([[A, np.zeros((n, p))], [Cp, np.zeros((p, p))]])
        Bt = np.vstack([B, np.zeros((p, B.shape[1]))])
        ok, g, why = design(A, B, Cp, Q, R)
        try:
            ref = lqr_pi(A, B, Cp, Q, R)
        except DesignError as exc:
            assert not ok, f"C accepted what Python refused: {exc}"
            refused_both += 1
            continue
        if not stabilizable(At, Bt, False):
            continue
        K_py, P_py, _ = control.lqr(At, Bt, Q, R)
        if rel(K_py, refined_gain(At, Bt, Q, R, P_py, False)) > 1e-10:
            untrusted += 1
            continue
        assert ok, why
        assert rel(np.hstack([g["K_C"], g["K_I"]]), K_py) <= 1e-9
        for key in ("N_x", "N_u"):
            assert rel(g[key], getattr(ref, key)) <= 1e-9
        compared += 1
    print(f"\n{compared} random plants compared, {refused_both} refused by both flavours, "
          f"{untrusted} skipped (python-control's own gain off by more than 1e-10)")


@pytest.mark.parametrize("case", ["uncontrollable", "no_integral_weight", "zero_at_origin",
                                  "not_symmetric", "R_not_pd"])
def test_refusals_have_the_python_flavours_message(design, case):
    A, B, Cp, Q, R = A_MAGLEV, B_MAGLEV, CP_MAGLEV, np.diag([2e6, 1e3, 1e12]), np.eye(1)
    if case == "uncontrollable":
        B = np.zeros((2, 1))
    elif case == "no_integral_weight":
        Q = np.diag([2e6, 1e3, 0.0])
    elif case == "zero_at_origin":
        A, B, Cp = np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[1.0], [0.0]]), np.array([[0.0, 1.0]])
    elif case == "not_symmetric":
        Q = Q + np.triu(np.ones((3, 3)), 1) * 1e6
    else:
        R = -np.eye(1)
    ok, _, why = design(A, B, Cp, Q, R)
    with pytest.raises(DesignError) as info:
        lqr_pi(A, B, Cp, Q, R)
    assert not ok
    assert why == str(info.value)
