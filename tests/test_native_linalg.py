"""The native linear algebra (fmu_src/native/linalg.c) against numpy, scipy and python-control.

linalg.c is compiled once per module into a shared library with the warnings the
FMU build must survive, and called through ctypes. The Riccati solvers are checked
on the paper's maglev designs and on seeded random integral-augmented problems.
The python-control oracle is only trusted where its own gain is accurate: that
gain is refined by two Newton steps whose residual is evaluated in 80-bit long
double, and problems where it moves by more than ORACLE_TOL are rejected (and
counted). python-control (scipy) loses digits on about a third of such badly
weighted problems, so the residual in double alone is no test of the oracle.
"""

import ctypes
import shutil
import subprocess
import threading
import time
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import linear_sum_assignment

SRC = Path(__file__).resolve().parent.parent / "fmu_src" / "native" / "linalg.c"
FLAGS = ["-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-DINTERNAL="]
LA_OK, LA_EARG, LA_ESINGULAR, LA_ENOCONV, LA_ENOSTAB, LA_EOVERFLOW = 0, 1, 3, 4, 5, 7
RICCATI_TOL = 1e-10      # LA_RICCATI_TOL
GAIN_TOL = 1e-9          # ||K_c - K_py||_F <= GAIN_TOL ||K_py||_F
ORACLE_TOL = 1e-10       # the oracle's own gain error (estimated) must be below this
ORACLE_RESID = 1e-8      # and its relative residual (a gross-failure screen only)
N_RANDOM = 200
LD = np.longdouble
EXTENDED = np.finfo(LD).eps < 1e-18

DP = ctypes.POINTER(ctypes.c_double)
EPS = np.finfo(float).eps
# scipy warns about ill-conditioned systems inside the oracle on the problems it then rejects
pytestmark = pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")


def _ptr(a):
    return a.ctypes.data_as(DP)


def _arr(a):
    return np.ascontiguousarray(a, dtype=float)


class Linalg:
    """ctypes wrappers: each returns (return code, results...)."""

    def __init__(self, lib):
        self.lib = lib
        for name in ("la_care", "la_dare"):
            getattr(lib, name).argtypes = [ctypes.c_int, ctypes.c_int] + [DP] * 7 + [
                ctypes.c_char_p, ctypes.c_size_t]

    def solve(self, A, B):
        A, X = _arr(A), _arr(B).copy()
        return self.lib.la_solve(A.shape[0], X.shape[1], _ptr(A), _ptr(X)), X

    def inverse(self, A):
        A = _arr(A)
        X = np.zeros_like(A)
        return self.lib.la_inverse(A.shape[0], _ptr(A), _ptr(X)), X

    def lstsq(self, A, B):
        A, B = _arr(A), _arr(B)
        X = np.zeros((A.shape[1], B.shape[1]))
        return self.lib.la_lstsq(*A.shape, B.shape[1], _ptr(A), _ptr(B), _ptr(X)), X

    def svd_values(self, A):
        A = _arr(A)
        s = np.zeros(min(A.shape))
        return self.lib.la_svd_values(*A.shape, _ptr(A), _ptr(s)), s

    def sym_eig(self, S):
        S = _arr(S)
        w = np.zeros(S.shape[0])
        return self.lib.la_sym_eig(S.shape[0], _ptr(S), _ptr(w)), w

    def eig(self, A):
        A = _arr(A)
        wr, wi = np.zeros(A.shape[0]), np.zeros(A.shape[0])
        return self.lib.la_eig(A.shape[0], _ptr(A), _ptr(wr), _ptr(wi)), wr, wi

    def expm(self, M):
        M = _arr(M)
        E = np.zeros_like(M)
        return self.lib.la_expm(M.shape[0], _ptr(M), _ptr(E)), E

    def _riccati(self, fn, A, B, Q, R):
        A, B, Q, R = (_arr(x) for x in (A, B, Q, R))
        n, m = B.shape
        P, K = np.full((n, n), np.nan), np.full((m, n), np.nan)
        resid, why = ctypes.c_double(), ctypes.create_string_buffer(400)
        rc = fn(n, m, _ptr(A), _ptr(B), _ptr(Q), _ptr(R), _ptr(P), _ptr(K),
                ctypes.pointer(resid), why, len(why))
        return rc, P, K, resid.value, why.value.decode()

    def care(self, A, B, Q, R):
        return self._riccati(self.lib.la_care, A, B, Q, R)

    def dare(self, A, B, Q, R):
        return self._riccati(self.lib.la_dare, A, B, Q, R)


@pytest.fixture(scope="module")
def la(tmp_path_factory):
    cc = shutil.which("gcc")
    if cc is None:
        pytest.skip("gcc not found: cannot build fmu_src/native/linalg.c")
    out = tmp_path_factory.mktemp("linalg") / "liblinalg.so"
    run = subprocess.run([cc, "-shared", "-fPIC", *FLAGS, str(SRC), "-o", str(out), "-lm"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return Linalg(ctypes.CDLL(str(out)))


def rel(a, b):
    return np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b)


def test_compiles_for_windows_with_mingw(tmp_path):
    cc = shutil.which("x86_64-w64-mingw32-gcc")
    if cc is None:
        pytest.skip("x86_64-w64-mingw32-gcc not found")
    run = subprocess.run([cc, "-c", *FLAGS, str(SRC), "-o", str(tmp_path / "linalg.o")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


# ---------------------------------------------------------------------------
# Linear systems, least squares
# ---------------------------------------------------------------------------

def test_solve_and_inverse_match_numpy(la):
    rng = np.random.default_rng(10)
    for _ in range(100):
        n, nrhs = int(rng.integers(1, 25)), int(rng.integers(1, 6))
        A = rng.standard_normal((n, n)) * 10 ** rng.uniform(-5, 5)
        B = rng.standard_normal((n, nrhs))
        bound = 1e-13 * n * np.linalg.cond(A)
        rc, X = la.solve(A, B)
        assert rc == LA_OK and rel(X, np.linalg.solve(A, B)) <= bound
        rc, Ainv = la.inverse(A)
        assert rc == LA_OK and rel(Ainv, np.linalg.inv(A)) <= bound


def test_solve_refuses_singular_and_bad_arguments(la):
    rng = np.random.default_rng(11)
    A = rng.standard_normal((6, 6))
    A[:, 5] = A[:, :5] @ rng.standard_normal(5)           # rank 5
    assert la.solve(A, np.ones((6, 1)))[0] == LA_ESINGULAR
    assert la.inverse(A)[0] == LA_ESINGULAR
    assert la.solve(np.zeros((3, 3)), np.ones((3, 1)))[0] == LA_ESINGULAR
    assert la.solve(np.array([[np.nan]]), np.ones((1, 1)))[0] == LA_EARG
    assert la.lib.la_solve(0, 1, _ptr(np.ones(1)), _ptr(np.ones(1))) == LA_EARG


def test_lstsq_matches_numpy_least_squares_and_minimum_norm(la):
    rng = np.random.default_rng(12)
    for _ in range(150):
        m, n, nrhs = (int(v) for v in rng.integers(1, 25, 3))
        A = rng.standard_normal((m, n)) * 10 ** rng.uniform(-3, 3)
        B = rng.standard_normal((m, min(nrhs, 4)))
        rc, X = la.lstsq(A, B)
        ref = np.linalg.pinv(A) @ B if m < n else np.linalg.lstsq(A, B, rcond=None)[0]
        assert rc == LA_OK
        assert rel(X, ref) <= 1e-13 * max(m, n) * np.linalg.cond(A) ** (2 if m > n else 1)
    A = rng.standard_normal((8, 4))
    A[:, 3] = A[:, 0] - A[:, 1]
    assert la.lstsq(A, np.ones((8, 1)))[0] == LA_ESINGULAR
    assert la.lstsq(A.T, np.ones((4, 1)))[0] == LA_ESINGULAR


# ---------------------------------------------------------------------------
# Singular values, eigenvalues
# ---------------------------------------------------------------------------

def test_svd_values_match_numpy(la):
    rng = np.random.default_rng(13)
    for _ in range(150):
        m, n = (int(v) for v in rng.integers(1, 25, 2))
        A = rng.standard_normal((m, n)) * 10 ** rng.uniform(-5, 5)
        rc, s = la.svd_values(A)
        ref = np.linalg.svd(A, compute_uv=False)
        assert rc == LA_OK and np.all(np.diff(s) <= 0)
        assert np.max(np.abs(s - ref)) <= 1e-14 * max(m, n) * ref[0]
        # columns graded over 12 decades: every value to high relative accuracy. For G = B D,
        # D diagonal and B with unit columns, one-sided Jacobi gets each singular value to a
        # relative error of O(n eps kappa(B)) whatever D (Demmel & Veselic 1992), and LAPACK's
        # bidiagonalization does as well on columns graded in decreasing order: seen at most
        # 2.2 n eps kappa(B) between the two over four OpenBLAS kernels and numpy 1.24 and 2.4.
        # (The fixed 1e-12 this replaces came within 2.4x of failing: numpy 1.24, Nehalem.)
        G = rng.standard_normal((m, n)) * 10.0 ** -np.linspace(0, 12, n)
        rc, s = la.svd_values(G)
        ref = np.linalg.svd(G, compute_uv=False)
        kappa = np.linalg.cond(G / np.linalg.norm(G, axis=0))
        assert rc == LA_OK and np.max(np.abs(s - ref) / ref) <= 8 * max(m, n) * EPS * kappa


def test_svd_and_sym_eig_of_rank_deficient_matrices(la):
    """Exact zero singular values: rotations leave columns of denormal norm that must not stall."""
    A = augmented(A_MAGLEV, B_MAGLEV, CP_MAGLEV)[0]
    X = np.hstack([-A, np.zeros((3, 1))])            # PBH matrix [0 I - A~, B] with B = 0, embedded
    rc, s = la.svd_values(np.block([[X, 0 * X], [0 * X, X]]))
    assert rc == LA_OK and np.allclose(s[:4], [5477.53305] * 2 + [0.99999946] * 2, rtol=1e-6)
    assert np.all(s[4:] <= 1e-12 * s[0])
    rng = np.random.default_rng(22)
    for _ in range(300):
        m, n = (int(v) for v in rng.integers(1, 13, 2))
        r = int(rng.integers(0, min(m, n) + 1))
        M = rng.standard_normal((m, r)) @ rng.standard_normal((r, n))
        M = np.hstack([M, M]) if rng.random() < 0.5 else np.vstack([M, -M])
        rc, s = la.svd_values(M)
        ref = np.linalg.svd(M, compute_uv=False)
        assert rc == LA_OK and np.max(np.abs(s - ref)) <= 1e-13 * max(M.shape) * max(ref[0], 1e-300)
        rc, w = la.sym_eig(M @ M.T)
        ref = np.linalg.eigvalsh(M @ M.T)
        assert rc == LA_OK and np.max(np.abs(w - ref)) <= 1e-13 * len(M) * max(np.abs(ref).max(), 1e-300)


def test_sym_eig_matches_eigvalsh(la):
    rng = np.random.default_rng(14)
    for _ in range(150):
        n = int(rng.integers(1, 25))
        S = rng.standard_normal((n, n)) * 10 ** rng.uniform(-5, 5)
        S = S + S.T
        rc, w = la.sym_eig(S)
        ref = np.linalg.eigvalsh(S)
        assert rc == LA_OK and np.all(np.diff(w) >= 0)
        assert np.max(np.abs(w - ref)) <= 1e-14 * n * np.max(np.abs(ref))


def _eig_bound(A):
    """Reference eigenvalues of A and the error each may carry in any backward-stable method.

    First-order perturbation theory: a backward error E with ||E||_F <= c n eps ||A||_F moves
    an eigenvalue by at most kappa_i ||E||_F, kappa_i = 1 / |y_i^H x_i| its condition number
    (unit left and right eigenvectors). Two such methods (ours and LAPACK's) differ by at most
    twice that; c = 4 covers the Hessenberg reduction and the QR sweeps of both. The bound
    follows from the method, not from one machine's rounding."""
    # LAPACK's dgeev does not prescale: work on A / 2^k (exact), then scale back
    top = np.max(np.abs(A))
    scale = 2.0 ** np.round(np.log2(top)) if top > 0 else 1.0
    w, vl, vr = sl.eig(A / scale, left=True, right=True)
    vl = vl / np.linalg.norm(vl, axis=0)
    vr = vr / np.linalg.norm(vr, axis=0)
    kappa = 1.0 / np.maximum(np.abs(np.sum(vl.conj() * vr, axis=0)), 1e-300)
    n = A.shape[0]
    return w * scale, 2 * 4 * n * EPS * np.linalg.norm(A / scale) * kappa * scale


def _match(w, A):
    """Largest distance between our eigenvalues w and the reference ones of A (best pairing),
    in units of each reference eigenvalue's error bound (:func:`_eig_bound`): <= 1 passes."""
    ref, bound = _eig_bound(A)
    d = np.abs(w[:, None] - ref[None, :])
    r, c = linear_sum_assignment(d)
    return float(np.max(d[r, c] / np.maximum(bound[c], np.finfo(float).tiny)))


def _check_pairs(wr, wi):
    """Complex pairs adjacent, positive imaginary part first; real ones exactly real."""
    j = 0
    while j < len(wr):
        if wi[j] == 0.0:
            j += 1
            continue
        assert wi[j] > 0 and wi[j + 1] == -wi[j] and wr[j + 1] == wr[j]
        j += 2


def test_eig_matches_numpy_on_random_matrices(la):
    rng = np.random.default_rng(15)
    for _ in range(300):
        n = int(rng.integers(1, 25))
        A = rng.standard_normal((n, n)) * 10 ** rng.uniform(-4, 4)
        rc, wr, wi = la.eig(A)
        ref = np.linalg.eigvals(A)
        assert rc == LA_OK and _match(wr + 1j * wi, A) <= 1
        _check_pairs(wr, wi)
        assert np.sum(wi == 0.0) == np.sum(ref.imag == 0.0)     # real ones: wi exactly 0


def test_eig_on_structured_matrices(la):
    rng = np.random.default_rng(16)
    for _ in range(100):
        # nearly defective: pairs of eigenvalues 1e-4 apart (real and complex), random basis
        n = int(rng.integers(2, 25))
        lam = rng.standard_normal(n) + 1j * rng.standard_normal(n) * (rng.random(n) < 0.5)
        lam[1::2] = lam[0:n - 1:2] + 1e-4 * rng.standard_normal(n // 2)
        D = np.zeros((n, n))
        j = 0
        while j < n:                               # real block-diagonal form of the spectrum
            if lam[j].imag != 0 and j + 1 < n:
                D[j:j + 2, j:j + 2] = [[lam[j].real, lam[j].imag], [-lam[j].imag, lam[j].real]]
                j += 2
            else:
                D[j, j] = lam[j].real
                j += 1
        V = rng.standard_normal((n, n))
        A = V @ D @ np.linalg.inv(V)
        rc, wr, wi = la.eig(A)
        assert rc == LA_OK and _match(wr + 1j * wi, A) <= 1
    # the paper's augmented maglev matrix (an exact zero column), triangular, companion
    for A in (np.array([[-5.69, 1, 0], [5477.53, 0, 0], [1, 0, 0]]),
              np.triu(rng.standard_normal((12, 12))),
              np.vstack([-np.poly(np.arange(1.0, 9.0))[1:], np.eye(8)[:7]])):
        rc, wr, wi = la.eig(A)
        assert rc == LA_OK and _match(wr + 1j * wi, A) <= 1
        assert np.all(wi == 0.0)


def test_eig_of_jordan_blocks(la):
    """Defective: each eigenvalue only to eps^(1/k), but the cluster's mean (the trace) to rounding."""
    rng = np.random.default_rng(17)
    for k in (2, 3, 4):
        J = 2.0 * np.eye(k) + np.eye(k, k=1)
        V = rng.standard_normal((k, k))
        rc, wr, wi = la.eig(V @ J @ np.linalg.inv(V))
        z = wr + 1j * wi
        assert rc == LA_OK and abs(z.mean() - 2.0) <= 1e-12 * np.linalg.cond(V)
        assert np.max(np.abs(z - 2.0)) <= 10 * (np.linalg.cond(V) * 2.2e-16) ** (1 / k)


@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_extreme_magnitudes(la, scale):
    """Power-of-2 prescaling: no overflow or underflow inside the iterations."""
    rng = np.random.default_rng(21)
    A = rng.standard_normal((8, 8)) * scale
    rc, wr, wi = la.eig(A)
    assert rc == LA_OK and _match(wr + 1j * wi, A) <= 1
    rc, w = la.sym_eig(A + A.T)
    assert rc == LA_OK and np.max(np.abs(w - np.linalg.eigvalsh(A + A.T))) <= 1e-13 * np.max(np.abs(w))
    rc, s = la.svd_values(A)
    assert rc == LA_OK and np.max(np.abs(s / np.linalg.svd(A, compute_uv=False) - 1)) <= 1e-12
    rc, X = la.solve(A, np.ones((8, 1)))
    ref = np.linalg.solve(A, np.ones((8, 1)))
    assert rc == LA_OK and np.max(np.abs(X - ref)) <= 1e-12 * np.max(np.abs(ref))   # (norm overflows)
    for solve in (la.care, la.dare):          # beyond the range of the products: a refusal, quickly
        t0 = time.perf_counter()
        rc = solve(A, A[:, :1], np.eye(8) * scale, np.eye(1))[0]
        assert time.perf_counter() - t0 < 1.0 and (rc != LA_OK or scale < 1)


# ---------------------------------------------------------------------------
# Matrix exponential
# ---------------------------------------------------------------------------

def test_expm_refuses_overflow(la):
    rc, E = la.expm(np.array([[800.0, 1.0], [0.0, 1.0]]))
    assert rc == LA_EOVERFLOW and np.all(E == 0)
    assert la.expm(np.array([[np.inf]]))[0] == LA_EARG


def _expm_ld(M):
    """exp(M) in long double: scaled to norm <= 1/8, 30 Taylor terms, squared back."""
    M = M.astype(LD)
    s = max(0, int(np.ceil(np.log2(max(np.abs(M).sum(0).max(), 1e-300) / 0.125))))
    X, E, T = M / LD(2) ** s, np.eye(len(M), dtype=LD), np.eye(len(M), dtype=LD)
    for k in range(1, 31):
        T = T @ X / LD(k)
        E = E + T
    for _ in range(s):
        E = E @ E
    return E


def _zoh_exact(A, B, h):
    """exp([[A h, B h], [0, 0]]) of a 2x2 A with distinct real eigenvalues in long double (Sylvester)."""
    A, B, h, eye = A.astype(LD), B.astype(LD), LD(h), np.eye(2, dtype=LD)
    tr, det = A[0, 0] + A[1, 1], A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    l1, l2 = tr / 2 + np.sqrt(tr * tr / 4 - det), tr / 2 - np.sqrt(tr * tr / 4 - det)
    P1, P2 = (A - l2 * eye) / (l1 - l2), (A - l1 * eye) / (l2 - l1)
    E = np.zeros((3, 3), dtype=LD)
    E[:2, :2] = np.exp(l1 * h) * P1 + np.exp(l2 * h) * P2
    E[:2, 2:] = (np.expm1(l1 * h) / l1 * P1 + np.expm1(l2 * h) / l2 * P2) @ B
    E[2, 2] = 1
    return E


def _rel_ld(a, b):
    return float(np.linalg.norm((np.asarray(a, dtype=LD) - b).astype(float)) / np.linalg.norm(b.astype(float)))


def test_expm_matches_scipy_on_random_matrices(la):
    rng = np.random.default_rng(18)
    for _ in range(150):
        n = int(rng.integers(1, 25))
        M = rng.standard_normal((n, n)) * 10 ** rng.uniform(-4, 1.3) / np.sqrt(n)
        rc, E = la.expm(M)
        assert rc == LA_OK
        if np.abs(M).sum(0).max() <= 1:
            assert rel(E, sl.expm(M)) <= 1e-14
        if EXTENDED:   # larger norms: scipy itself is off by up to ~1e-12, so check the truth
            assert _rel_ld(E, _expm_ld(M)) <= 5e-14


@pytest.mark.parametrize("h", np.logspace(-6, 0, 13))
def test_expm_of_stiff_zoh_blocks(la, h):
    A, B = np.array([[-5.69, 1.0], [5477.53, 0.0]]), np.array([[0.0], [3.19]])
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2:] = A * h, B * h
    rc, E = la.expm(M)
    assert rc == LA_OK
    if h <= 1e-2:
        assert rel(E, sl.expm(M)) <= 1e-14
    if EXTENDED:   # h > 1e-2: scipy's error grows to 2e-13 at h = 1 s, ours stays ~1e-14
        assert _rel_ld(E, _zoh_exact(A, B, h)) <= 5e-14


# ---------------------------------------------------------------------------
# Riccati equations: oracle, problems
# ---------------------------------------------------------------------------

def _inv_ld(S):
    X = np.linalg.inv(S.astype(float)).astype(LD)
    for _ in range(2):                           # Newton-Schulz in long double
        X = X + X @ (np.eye(len(S), dtype=LD) - S @ X)
    return X


def _gain_ld(A, B, R, P, discrete):
    return _inv_ld(R + B.T @ P @ B) @ (B.T @ P @ A) if discrete else _inv_ld(R) @ (B.T @ P)


def refined_gain(A, B, Q, R, P, discrete):
    """The gain after two Newton steps from P, residual in long double, correction in double."""
    A, B, Q, R, P = (np.asarray(x, dtype=LD) for x in (A, B, Q, R, P))
    for _ in range(2):
        K = _gain_ld(A, B, R, P, discrete)
        F = A.T @ P @ A - (A.T @ P @ B) @ K + Q - P if discrete else A.T @ P + P @ A - (P @ B) @ K + Q
        Ac, F = (A - B @ K).astype(float), F.astype(float)
        if discrete:
            D = sl.solve_discrete_lyapunov(Ac.T, F)
        else:
            D = sl.solve_continuous_lyapunov(Ac.T, -F)
        P = P + ((D + D.T) / 2).astype(LD)
    return _gain_ld(A, B, R, P, discrete).astype(float)


def care_residual(A, B, Q, R, P):
    """The relative residual of linalg.h; PGP as (B'P)' R^-1 (B'P): P @ G @ P can cancel badly."""
    BP = B.T @ P
    AP, PGP = A.T @ P, BP.T @ np.linalg.solve(R, BP)
    return np.linalg.norm(AP + AP.T - PGP + Q) / (
        np.linalg.norm(Q) + 2 * np.linalg.norm(AP) + np.linalg.norm(PGP))


def dare_residual(A, B, Q, R, P):
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    APA, C = A.T @ P @ A, A.T @ P @ B @ K
    return np.linalg.norm(APA - C - P + Q) / (
        np.linalg.norm(Q) + np.linalg.norm(P) + np.linalg.norm(APA) + np.linalg.norm(C))


def stabilizable(A, B, discrete):
    """PBH test on the unstable (or marginal) eigenvalues."""
    n = len(A)
    for lam in np.linalg.eigvals(A):
        if (abs(lam) < 1 - 1e-9) if discrete else (lam.real < -1e-9 * max(1.0, abs(lam))):
            continue
        s = np.linalg.svd(np.hstack([lam * np.eye(n) - A, B]), compute_uv=False)
        if s[-1] <= 1e-8 * s[0]:
            return False
    return True


A_MAGLEV = np.array([[-5.69, 1.0], [5477.53, 0.0]])
B_MAGLEV = np.array([[0.0], [3.19]])
CP_MAGLEV = np.array([[1.0, 0.0]])
Q_INTS = (1e8, 1e10, 1e12, 1e14)
TS = 2e-4


def zoh(A, B, Ts):
    n, r = B.shape
    M = np.zeros((n + r, n + r))
    M[:n, :n], M[:n, n:] = A * Ts, B * Ts
    E = sl.expm(M)
    return E[:n, :n], E[:n, n:]


def augmented(A, B, Cp, Ts=None):
    """[[A, 0], [Cp, 0]], [B; 0]; sampled: [[Ad, 0], [Ts Cp, I]], [Bd; 0]."""
    n, r = B.shape
    p = len(Cp)
    if Ts is None:
        return np.block([[A, np.zeros((n, p))], [Cp, np.zeros((p, p))]]), np.vstack([B, np.zeros((p, r))])
    Ad, Bd = zoh(A, B, Ts)
    return np.block([[Ad, np.zeros((n, p))], [Ts * Cp, np.eye(p)]]), np.vstack([Bd, np.zeros((p, r))])


def random_problem(rng, discrete):
    """An integral-augmented plant: n <= 8 states (some unstable, state units over two decades),
    r <= 3 inputs, p <= r integrals; Q diagonal over 12 decades, R over 3; sampled at
    Ts = 1e-2..1 over the spectral radius of A, with Q Ts and R Ts."""
    while True:
        n, r = int(rng.integers(1, 9)), int(rng.integers(1, 4))
        p = int(rng.integers(1, r + 1))
        A = 10 ** rng.uniform(-1, 2) * rng.standard_normal((n, n)) / np.sqrt(n)
        if np.linalg.eigvals(A).real.max() > 0:
            break
    T = 10 ** rng.uniform(-1, 1, n)
    A, B, Cp = A * T[:, None] / T[None, :], rng.standard_normal((n, r)) * T[:, None], \
        rng.standard_normal((p, n)) / T[None, :]
    Q, R = np.diag(10 ** rng.uniform(-2, 10, n + p)), np.diag(10 ** rng.uniform(-1, 2, r))
    if not discrete:
        return (*augmented(A, B, Cp), Q, R)
    Ts = 10 ** rng.uniform(-2, 0) / np.abs(np.linalg.eigvals(A)).max()
    return (*augmented(A, B, Cp, Ts), Q * Ts, R * Ts)


def _random_set(la, discrete, seed):
    """Solve N_RANDOM trusted random problems; returns the statistics."""
    solve, oracle = (la.dare, control.dlqr) if discrete else (la.care, control.lqr)
    residual = dare_residual if discrete else care_residual
    rng = np.random.default_rng(seed)
    rejected = dict(not_stabilizable=0, oracle_failed=0, oracle_residual=0, oracle_inaccurate=0)
    st = dict(refused=[], err=[], true_err=[], oracle_err=[], resid=[], resid_np=[])
    while len(st["err"]) + len(st["refused"]) < N_RANDOM:
        A, B, Q, R = random_problem(rng, discrete)
        if not stabilizable(A, B, discrete):
            rejected["not_stabilizable"] += 1
            continue
        try:
            K_py, P_py, _ = oracle(A, B, Q, R)
        except Exception:                                  # noqa: BLE001 (scipy's refusal)
            rejected["oracle_failed"] += 1
            continue
        if residual(A, B, Q, R, P_py) > ORACLE_RESID:
            rejected["oracle_residual"] += 1
            continue
        K_true = refined_gain(A, B, Q, R, P_py, discrete)
        if rel(K_py, K_true) > ORACLE_TOL:
            rejected["oracle_inaccurate"] += 1
            continue
        st["oracle_err"].append(rel(K_py, K_true))
        rc, P, K, resid, why = solve(A, B, Q, R)
        if rc != LA_OK:
            st["refused"].append(why)
            continue
        st["err"].append(rel(K, K_py))
        st["true_err"].append(rel(K, K_true))
        st["resid"].append(resid)
        st["resid_np"].append(residual(A, B, Q, R, P))
    print(f"\n{'DARE' if discrete else 'CARE'} random: {N_RANDOM} trusted problems, rejected {rejected}; "
          f"refused {len(st['refused'])}; max |K - K_py|/|K_py| {max(st['err']):.2e}, "
          f"max error vs refined truth: ours {max(st['true_err']):.2e}, python-control "
          f"{max(st['oracle_err']):.2e}; max resid {max(st['resid']):.2e} (numpy {max(st['resid_np']):.2e})")
    return st


needs_long_double = pytest.mark.skipif(
    not EXTENDED, reason="the oracle check needs an 80-bit long double (x86-64 Linux)")


# ---------------------------------------------------------------------------
# CARE
# ---------------------------------------------------------------------------

def _check_care(A, B, Q, R, rc, P, K, resid, why):
    assert rc == LA_OK, why
    assert why == "" and np.array_equal(P, P.T)
    assert resid <= RICCATI_TOL and care_residual(A, B, Q, R, P) <= 1e-12
    bound = 10 * len(A) * EPS * np.linalg.norm(np.abs(np.linalg.inv(R)) @ np.abs(B.T) @ np.abs(P))
    assert np.linalg.norm(K - np.linalg.solve(R, B.T @ P)) <= bound
    assert np.linalg.eigvals(A - B @ K).real.max() < 0


@pytest.mark.parametrize("q_int", Q_INTS)
def test_care_maglev_designs_equal_control_lqr(la, q_int):
    A, B = augmented(A_MAGLEV, B_MAGLEV, CP_MAGLEV)
    Q, R = np.diag([2e6, 1e3, q_int]), np.eye(1)
    rc, P, K, resid, why = la.care(A, B, Q, R)
    _check_care(A, B, Q, R, rc, P, K, resid, why)
    K_py = control.lqr(A, B, Q, R)[0]
    assert rel(K, K_py) <= GAIN_TOL
    assert K[0, 2] == pytest.approx(np.sqrt(q_int), rel=1e-12)     # K_I = sqrt(q_int / r)


@needs_long_double
def test_care_random_problems_equal_control_lqr(la):
    st = _random_set(la, discrete=False, seed=2024)
    assert st["refused"] == []
    assert max(st["err"]) <= GAIN_TOL
    assert max(st["resid"]) <= RICCATI_TOL


def test_care_largest_dimension(la):
    rng = np.random.default_rng(19)
    n, m = 24, 4
    A, B = rng.standard_normal((n, n)) / np.sqrt(n), rng.standard_normal((n, m))
    Q, R = np.diag(10 ** rng.uniform(-2, 4, n)), np.diag(10 ** rng.uniform(-1, 1, m))
    t0 = time.perf_counter()
    rc, P, K, resid, why = la.care(A, B, Q, R)
    assert time.perf_counter() - t0 < 5.0
    _check_care(A, B, Q, R, rc, P, K, resid, why)
    assert rel(K, control.lqr(A, B, Q, R)[0]) <= GAIN_TOL
    rc, *_, why = la.care(np.eye(25), np.ones((25, 1)), np.eye(25), np.eye(1))
    assert rc == LA_EARG and why == "CARE: dimensions n = 25, m = 1 outside 1..24"


ROT = np.array([[0.0, 1.0], [-1.0, 0.0]])


@pytest.mark.parametrize("name, A, B, Q, code, message", [
    ("not stabilizable (B = 0, A unstable)", np.diag([1.0, -2.0]), np.zeros((2, 1)), np.eye(2),
     LA_ENOSTAB, "CARE: no stabilizing solution: the stable invariant subspace"),
    ("unobservable mode at s = 0", np.diag([0.0, 1.0]), np.ones((2, 1)), np.diag([0.0, 1.0]),
     LA_ENOSTAB, "CARE: no stabilizing solution: the Hamiltonian matrix is singular"),
    ("maglev with q_int = 0 (integrator unobservable)", augmented(A_MAGLEV, B_MAGLEV, CP_MAGLEV)[0],
     augmented(A_MAGLEV, B_MAGLEV, CP_MAGLEV)[1], np.diag([2e6, 1e3, 0.0]),
     LA_ENOSTAB, "CARE: no stabilizing solution: the Hamiltonian matrix is singular"),
    ("unobservable modes at +-i", sl.block_diag(ROT, [[1.0]]), np.array([[0.0], [1.0], [1.0]]),
     np.diag([0.0, 0.0, 1.0]), LA_ENOCONV,
     "CARE: sign function of the Hamiltonian did not converge in 100 iterations"),
    ("uncontrollable modes at +-i", sl.block_diag(ROT, [[1.0]]), np.array([[0.0], [0.0], [1.0]]),
     np.eye(3), LA_ENOSTAB, "CARE: no stabilizing solution: closed-loop eigenvalue with real part"),
])
def test_care_refuses_problems_without_a_stabilizing_solution(la, name, A, B, Q, code, message):
    t0 = time.perf_counter()
    rc, P, K, resid, why = la.care(A, B, Q, np.eye(1))
    assert time.perf_counter() - t0 < 1.0
    assert rc == code and why.startswith(message), (name, why)
    assert np.all(np.isnan(P)) and np.all(np.isnan(K))           # outputs untouched


@pytest.mark.parametrize("solve", ["care", "dare"])
def test_riccati_refuses_bad_arguments(la, solve):
    f, eq = getattr(la, solve), solve.upper()
    A, B, Q, R = 0.5 * np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(1)
    for args, message in [
        ((A, B, Q, -R), f"{eq}: R is not positive definite (smallest eigenvalue -1)"),
        ((A, B, np.array([[1.0, 1.0], [0.0, 1.0]]), R), f"{eq}: Q is not symmetric"),
        ((np.array([[np.nan, 0.0], [0.0, 1.0]]), B, Q, R), f"{eq}: non-finite entry in A, B, Q or R"),
    ]:
        rc, P, K, resid, why = f(*args)
        assert rc == LA_EARG and why == message and resid == -1.0


# ---------------------------------------------------------------------------
# DARE
# ---------------------------------------------------------------------------

def _check_dare(A, B, Q, R, rc, P, K, resid, why):
    assert rc == LA_OK, why
    assert why == "" and np.array_equal(P, P.T)
    assert resid <= RICCATI_TOL and dare_residual(A, B, Q, R, P) <= 1e-12
    S_inv = np.abs(np.linalg.inv(R + B.T @ P @ B))
    bound = 10 * len(A) * EPS * np.linalg.norm(S_inv @ np.abs(B.T) @ np.abs(P) @ np.abs(A))
    assert np.linalg.norm(K - np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)) <= bound
    assert np.abs(np.linalg.eigvals(A - B @ K)).max() < 1


@pytest.mark.parametrize("q_int", Q_INTS)
def test_dare_sampled_maglev_designs_equal_control_dlqr(la, q_int):
    A, B = augmented(A_MAGLEV, B_MAGLEV, CP_MAGLEV, TS)
    Q, R = np.diag([2e6, 1e3, q_int]) * TS, np.eye(1) * TS
    rc, P, K, resid, why = la.dare(A, B, Q, R)
    _check_dare(A, B, Q, R, rc, P, K, resid, why)
    assert rel(K, control.dlqr(A, B, Q, R)[0]) <= GAIN_TOL


@needs_long_double
def test_dare_random_problems_equal_control_dlqr(la):
    st = _random_set(la, discrete=True, seed=2025)
    assert st["refused"] == []
    assert max(st["err"]) <= GAIN_TOL
    assert max(st["resid"]) <= RICCATI_TOL


def test_dare_largest_dimension(la):
    rng = np.random.default_rng(20)
    n, m = 24, 4
    A = rng.standard_normal((n, n))
    A *= 1.05 / np.abs(np.linalg.eigvals(A)).max()
    B, Q, R = rng.standard_normal((n, m)), np.diag(10 ** rng.uniform(-2, 4, n)), np.eye(m)
    rc, P, K, resid, why = la.dare(A, B, Q, R)
    _check_dare(A, B, Q, R, rc, P, K, resid, why)
    assert rel(K, control.dlqr(A, B, Q, R)[0]) <= GAIN_TOL


C3, S3 = np.cos(0.3), np.sin(0.3)
ROT_D = np.array([[C3, -S3], [S3, C3]])


@pytest.mark.parametrize("name, A, B, Q, code, message", [
    ("not stabilizable (B = 0, A unstable)", np.diag([1.5, 0.5]), np.zeros((2, 1)), np.eye(2),
     LA_ENOSTAB, "DARE: no stabilizing solution: the doubling iteration diverged"),
    ("unobservable mode at z = 1", np.diag([1.0, 1.2]), np.ones((2, 1)), np.diag([0.0, 1.0]),
     LA_ENOCONV, "DARE: doubling iteration did not converge in 100 iterations"),
    ("unobservable modes on the unit circle", sl.block_diag(ROT_D, [[1.2]]), np.ones((3, 1)),
     np.diag([0.0, 0.0, 1.0]), LA_ENOSTAB, "DARE: no stabilizing solution: closed-loop eigenvalue with |z| - 1"),
    ("uncontrollable modes on the unit circle", sl.block_diag(ROT_D, [[1.2]]),
     np.array([[0.0], [0.0], [1.0]]), np.eye(3), LA_ENOSTAB,
     "DARE: no stabilizing solution: closed-loop eigenvalue with |z| - 1"),
])
def test_dare_refuses_problems_without_a_stabilizing_solution(la, name, A, B, Q, code, message):
    t0 = time.perf_counter()
    rc, P, K, resid, why = la.dare(A, B, Q, np.eye(1))
    assert time.perf_counter() - t0 < 1.0
    assert rc == code and why.startswith(message), (name, why)
    assert np.all(np.isnan(P)) and np.all(np.isnan(K))


# ---------------------------------------------------------------------------
# Thread safety
# ---------------------------------------------------------------------------

def test_concurrent_calls_give_identical_results(la):
    """ctypes releases the GIL: four threads solve at once, results bit-identical to a lone call."""
    A, B = augmented(A_MAGLEV, B_MAGLEV, CP_MAGLEV)
    Ad, Bd = augmented(A_MAGLEV, B_MAGLEV, CP_MAGLEV, TS)
    jobs = [(la.care, A, B, np.diag([2e6, 1e3, q]), np.eye(1)) for q in Q_INTS] + \
           [(la.dare, Ad, Bd, np.diag([2e6, 1e3, q]) * TS, np.eye(1) * TS) for q in Q_INTS]
    expected = [f(*args)[1] for f, *args in jobs]
    results, errors = {}, []

    def work(t):
        try:
            for rep in range(10):
                for j, (f, *args) in enumerate(jobs):
                    results[t, rep, j] = f(*args)[1]
        except Exception as exc:                          # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert all(np.array_equal(P, expected[j]) for (_, _, j), P in results.items())
