/*
 * linalg.c: see linalg.h for the interface.
 *
 * Riccati equations (la_care, la_dare): method and why
 * ----------------------------------------------------
 * The design problems are badly scaled: the integral-augmented maglev with
 * Q = diag(2e6, 1e3, 1e8..1e14) has ||Q|| / ||A||^2 up to 1e7 and P entries
 * spanning 15 decades, and random designs with weights over 12 decades are
 * worse. A direct method (Schur vectors of the Hamiltonian, sign function,
 * doubling) loses about eps * cond(H) in P, which is far more than the 1e-9
 * wanted in the gain. So the solution is computed in three stages:
 *
 * 1. Symplectic balancing: Parlett-Reinsch on |[[A, G], [Q, A']]|, then the
 *    scaling imposed as diag(E, E^-1) with E = diag(2^k) (as scipy's
 *    solve_continuous_are). It is the state change z = E x, exact in binary
 *    arithmetic: A <- E A E^-1, B <- E B, Q <- E^-1 Q E^-1, P = E P_s E.
 * 2. A first solution, accurate to roughly eps * cond, that is stabilizing:
 *    CARE: the matrix sign function of H = [[A, -G], [-Q, -A']] by Newton's
 *    iteration with determinant scaling, the Hamiltonian structure re-imposed
 *    every step; P from the least-squares system [W12; W22 + I] P =
 *    -[W11 + I; W21] (W = sign H). It needs no eigenvector or reordering code
 *    and fails cleanly (singular iterate, no convergence, rank-deficient
 *    system) when H has eigenvalues on the imaginary axis or the stable
 *    subspace is not a graph.
 *    DARE: the structure-preserving doubling algorithm (SDA; Chu, Fan and Lin
 *    2005), which needs no inverse of A (sampled augmented plants may have a
 *    singular A) and converges quadratically; it stops when A_k -> 0.
 * 3. Newton refinement in correction form (Kleinman for the CARE, Hewer for
 *    the DARE): A_c' dP + dP A_c = -Res(P), resp. A_c' dP A_c - dP = -Res(P),
 *    the Lyapunov/Stein equation solved exactly through its n^2 x n^2
 *    Kronecker form by LU (hence n <= LA_RICCATI_MAX_N = 24), while the
 *    residual still decreases (at most 30 steps; the best P is kept).
 *    Newton's method is self-correcting, so the accuracy of the result is that
 *    of the residual evaluation, not that of stage 2. The DARE residual and
 *    Stein operator are evaluated in delta form (A = I + D): with fast
 *    sampling, A'PA - P in plain form would cancel away log10(1/Ts) digits.
 *
 * A result is accepted only if it is finite, the closed loop A - B K is
 * stable (la_eig: max Re s < 0, resp. max |z| < 1, by more than the rounding
 * level of the eigenvalues, 10 n eps times the spectral radius of A - B K,
 * resp. of A - I - B K) and the relative residual (linalg.h) is at most
 * LA_RICCATI_TOL = 1e-10. Otherwise the function returns a nonzero code and a
 * reason:
 *   "CARE: no stabilizing solution: ...", "CARE: ... did not converge in N
 *   iterations ...", "CARE: residual X above tolerance Y", "CARE: <argument>".
 * The residual is a backward error: the error of P is about it times the
 * condition number of the equation. For problems whose closed-loop poles span
 * some 9 decades or more the residual cannot be brought below ~1e-10 in double
 * precision, and they are refused.
 */
#include "linalg.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_SWEEPS 100   /* Jacobi sweeps (SVD, symmetric eigenvalues) */
#define MAX_BALANCE 100  /* balancing sweeps */
#define MAX_QR_ITS 60    /* Francis steps per eigenvalue */
#define MAX_SIGN 100     /* sign-function Newton steps */
#define MAX_SDA 100      /* doubling steps */
#define MAX_NEWTON 30    /* Kleinman / Hewer refinement steps */

/* ------------------------------------------------------------------------
 * Helpers
 * ------------------------------------------------------------------------ */

static double *dalloc(size_t count) { return (double *)malloc((count ? count : 1) * sizeof(double)); }
static int *ialloc(size_t count) { return (int *)malloc((count ? count : 1) * sizeof(int)); }

static int all_finite(size_t count, const double *a)
{
    size_t i;
    for (i = 0; i < count; ++i)
        if (!(fabs(a[i]) <= DBL_MAX)) return 0;
    return 1;
}

static double max_abs(size_t count, const double *a)
{
    double big = 0.0;
    size_t i;
    for (i = 0; i < count; ++i)
        if (fabs(a[i]) > big) big = fabs(a[i]);
    return big;
}

/* The power of 2 nearest to 1/max|a_ij| (1 for a zero matrix): scaling by it
 * is exact and keeps the iterations clear of overflow and underflow. */
static double pow2_scale(size_t count, const double *a)
{
    int e;
    double big = max_abs(count, a);
    if (big == 0.0) return 1.0;
    frexp(big, &e);
    return ldexp(1.0, -e);
}

/* Frobenius (2-) norm, scaled against overflow. */
static double fro(size_t count, const double *a)
{
    double big = max_abs(count, a), sum = 0.0;
    size_t i;
    if (big == 0.0) return 0.0;
    for (i = 0; i < count; ++i) sum += (a[i] / big) * (a[i] / big);
    return big * sqrt(sum);
}

/* c (m x n) = op(a) op(b), op(a) m x k (a is k x m if ta), op(b) k x n (b is
 * n x k if tb); c must not alias a or b. */
static void mul(int m, int n, int k, const double *a, int ta, const double *b, int tb, double *c)
{
    int i, j, l;
    for (i = 0; i < m; ++i)
        for (j = 0; j < n; ++j) {
            double s = 0.0;
            for (l = 0; l < k; ++l)
                s += (ta ? a[l * m + i] : a[i * k + l]) * (tb ? b[j * k + l] : b[l * n + j]);
            c[i * n + j] = s;
        }
}

static void symmetrize(int n, double *a)
{
    int i, j;
    for (i = 0; i < n; ++i)
        for (j = 0; j < i; ++j) a[i * n + j] = a[j * n + i] = 0.5 * (a[i * n + j] + a[j * n + i]);
}

static void identity(int n, double *a)
{
    int i;
    memset(a, 0, (size_t)n * n * sizeof(double));
    for (i = 0; i < n; ++i) a[i * n + i] = 1.0;
}

/* ------------------------------------------------------------------------
 * LU with partial pivoting: a = P L U in place (L unit lower), row swaps in
 * piv. LA_ESINGULAR if a pivot is at most rtol*max|a_ij| (or not finite):
 * the public functions use rtol = n*eps; the Riccati iterations use 0 (only
 * an exact zero) and check that their iterates stay finite.
 * ------------------------------------------------------------------------ */

#define NEGLIGIBLE(n) ((n) * DBL_EPSILON)

static int lu_factor(int n, double *a, int *piv, double rtol)
{
    double tol = rtol * max_abs((size_t)n * n, a);
    int i, j, k;
    for (k = 0; k < n; ++k) {
        double big = fabs(a[k * n + k]);
        int p = k;
        for (i = k + 1; i < n; ++i)
            if (fabs(a[i * n + k]) > big) {
                big = fabs(a[i * n + k]);
                p = i;
            }
        piv[k] = p;
        if (!(big > tol)) return LA_ESINGULAR;
        if (p != k)
            for (j = 0; j < n; ++j) {
                double t = a[k * n + j];
                a[k * n + j] = a[p * n + j];
                a[p * n + j] = t;
            }
        for (i = k + 1; i < n; ++i) {
            double l = a[i * n + k] /= a[k * n + k];
            if (l != 0.0)
                for (j = k + 1; j < n; ++j) a[i * n + j] -= l * a[k * n + j];
        }
    }
    return LA_OK;
}

/* x (n x nrhs) <- A^-1 x from the factors of lu_factor. */
static void lu_solve(int n, const double *lu, const int *piv, int nrhs, double *x)
{
    int i, j, k;
    for (k = 0; k < n; ++k)
        if (piv[k] != k)
            for (j = 0; j < nrhs; ++j) {
                double t = x[k * nrhs + j];
                x[k * nrhs + j] = x[piv[k] * nrhs + j];
                x[piv[k] * nrhs + j] = t;
            }
    for (i = 1; i < n; ++i)
        for (k = 0; k < i; ++k)
            if (lu[i * n + k] != 0.0)
                for (j = 0; j < nrhs; ++j) x[i * nrhs + j] -= lu[i * n + k] * x[k * nrhs + j];
    for (i = n - 1; i >= 0; --i) {
        for (k = i + 1; k < n; ++k)
            for (j = 0; j < nrhs; ++j) x[i * nrhs + j] -= lu[i * n + k] * x[k * nrhs + j];
        for (j = 0; j < nrhs; ++j) x[i * nrhs + j] /= lu[i * n + i];
    }
}

/* x <- A^-1 x with a copy of A in lu (n x n workspace). */
static int solve_with(int n, const double *A, int nrhs, double *x, double *lu, int *piv, double rtol)
{
    int rc;
    memcpy(lu, A, (size_t)n * n * sizeof(double));
    if ((rc = lu_factor(n, lu, piv, rtol)) != LA_OK) return rc;
    lu_solve(n, lu, piv, nrhs, x);
    return LA_OK;
}

int la_solve(int n, int nrhs, const double *A, double *X)
{
    double *lu;
    int *piv, rc;
    if (n < 1 || nrhs < 1 || !A || !X) return LA_EARG;
    if (!all_finite((size_t)n * n, A) || !all_finite((size_t)n * nrhs, X)) return LA_EARG;
    lu = dalloc((size_t)n * n);
    piv = ialloc((size_t)n);
    rc = (lu && piv) ? solve_with(n, A, nrhs, X, lu, piv, NEGLIGIBLE(n)) : LA_ENOMEM;
    free(lu);
    free(piv);
    return rc;
}

int la_inverse(int n, const double *A, double *Ainv)
{
    double *lu;
    int *piv, rc;
    if (n < 1 || !A || !Ainv) return LA_EARG;
    if (!all_finite((size_t)n * n, A)) return LA_EARG;
    lu = dalloc((size_t)n * n);
    piv = ialloc((size_t)n);
    rc = LA_ENOMEM;
    if (lu && piv) {
        memcpy(lu, A, (size_t)n * n * sizeof(double));
        rc = lu_factor(n, lu, piv, NEGLIGIBLE(n));
        if (rc == LA_OK) {
            identity(n, Ainv);
            lu_solve(n, lu, piv, n, Ainv);
        }
    }
    free(lu);
    free(piv);
    return rc;
}

/* ------------------------------------------------------------------------
 * Householder QR of the m x n matrix a, m >= n, in place: the strict upper
 * triangle holds R off its diagonal, rdiag its diagonal, column k from row k
 * down the vector v_k of H_k = I - tau_k v_k v_k' (Q = H_0 ... H_{n-1}).
 * LA_ESINGULAR if some |R_kk| <= m*eps*||a||_F.
 * ------------------------------------------------------------------------ */

static int house_qr(int m, int n, double *a, double *rdiag, double *tau)
{
    double tol = m * DBL_EPSILON * fro((size_t)m * n, a);
    int i, j, k;
    for (k = 0; k < n; ++k) {
        double big = 0.0, sum = 0.0, norm, x0;
        for (i = k; i < m; ++i)
            if (fabs(a[i * n + k]) > big) big = fabs(a[i * n + k]);
        if (big > 0.0)
            for (i = k; i < m; ++i) sum += (a[i * n + k] / big) * (a[i * n + k] / big);
        norm = big * sqrt(sum);
        if (!(norm > tol)) return LA_ESINGULAR;
        x0 = a[k * n + k];
        rdiag[k] = x0 >= 0.0 ? -norm : norm;
        a[k * n + k] = x0 - rdiag[k];
        tau[k] = 1.0 / (norm * (norm + fabs(x0)));
        for (j = k + 1; j < n; ++j) {
            double w = 0.0;
            for (i = k; i < m; ++i) w += a[i * n + k] * a[i * n + j];
            w *= tau[k];
            for (i = k; i < m; ++i) a[i * n + j] -= w * a[i * n + k];
        }
    }
    return LA_OK;
}

/* x (m x nrhs) <- H_k x for the reflector k of house_qr's a (m x n). */
static void house_apply(int m, int n, const double *a, const double *tau, int k, int nrhs, double *x)
{
    int i, j;
    for (j = 0; j < nrhs; ++j) {
        double w = 0.0;
        for (i = k; i < m; ++i) w += a[i * n + k] * x[i * nrhs + j];
        w *= tau[k];
        for (i = k; i < m; ++i) x[i * nrhs + j] -= w * a[i * n + k];
    }
}

int la_lstsq(int m, int n, int nrhs, const double *A, const double *B, double *X)
{
    int big = m > n ? m : n, small = m < n ? m : n, i, j, k, rc;
    double *a, *rdiag, *tau, *y;
    if (m < 1 || n < 1 || nrhs < 1 || !A || !B || !X) return LA_EARG;
    if (!all_finite((size_t)m * n, A) || !all_finite((size_t)m * nrhs, B)) return LA_EARG;
    a = dalloc((size_t)m * n);
    rdiag = dalloc((size_t)small);
    tau = dalloc((size_t)small);
    y = dalloc((size_t)big * nrhs);
    rc = LA_ENOMEM;
    if (!a || !rdiag || !tau || !y) goto done;

    if (m >= n) {
        /* A = QR: X = R^-1 (Q'B)[0:n] */
        memcpy(a, A, (size_t)m * n * sizeof(double));
        if ((rc = house_qr(m, n, a, rdiag, tau)) != LA_OK) goto done;
        memcpy(y, B, (size_t)m * nrhs * sizeof(double));
        for (k = 0; k < n; ++k) house_apply(m, n, a, tau, k, nrhs, y);
        for (i = n - 1; i >= 0; --i)
            for (j = 0; j < nrhs; ++j) {
                double s = y[i * nrhs + j];
                for (k = i + 1; k < n; ++k) s -= a[i * n + k] * X[k * nrhs + j];
                X[i * nrhs + j] = s / rdiag[i];
            }
    } else {
        /* A' = QR, A = R'Q': X = Q [R'^-1 B; 0] */
        for (i = 0; i < m; ++i)
            for (j = 0; j < n; ++j) a[j * m + i] = A[i * n + j];
        if ((rc = house_qr(n, m, a, rdiag, tau)) != LA_OK) goto done;
        memset(y, 0, (size_t)n * nrhs * sizeof(double));
        for (i = 0; i < m; ++i)
            for (j = 0; j < nrhs; ++j) {
                double s = B[i * nrhs + j];
                for (k = 0; k < i; ++k) s -= a[k * m + i] * y[k * nrhs + j];
                y[i * nrhs + j] = s / rdiag[i];
            }
        for (k = m - 1; k >= 0; --k) house_apply(n, m, a, tau, k, nrhs, y);
        memcpy(X, y, (size_t)n * nrhs * sizeof(double));
    }
    rc = LA_OK;
done:
    free(a);
    free(rdiag);
    free(tau);
    free(y);
    return rc;
}

/* ------------------------------------------------------------------------
 * Singular values: one-sided Jacobi (Hestenes). The columns of A (of A' if
 * m < n), scaled by 1/max|a_ij|, are rotated in pairs until every pair is
 * orthogonal to sqrt(length)*eps; the singular values are their norms. The
 * rotations act on columns only, so small singular values keep a relative
 * accuracy independent of the largest one (for well-conditioned column
 * scalings). A column whose squared norm underflows (below DBL_MIN, i.e.
 * norm < 1e-154 of the largest entry) is zero to working accuracy and is
 * not rotated (its orthogonality test could never pass).
 * ------------------------------------------------------------------------ */

int la_svd_values(int m, int n, const double *A, double *s)
{
    int len = m >= n ? m : n, k = m >= n ? n : m, i, j, p, q, sweep, rotated = 1;
    double *c, big, tol = sqrt((double)len) * DBL_EPSILON;
    if (m < 1 || n < 1 || !A || !s) return LA_EARG;
    if (!all_finite((size_t)m * n, A)) return LA_EARG;
    if (!(c = dalloc((size_t)len * k))) return LA_ENOMEM;
    big = max_abs((size_t)m * n, A);
    for (i = 0; i < m; ++i)   /* column j of the working set: c[j*len .. j*len + len-1] */
        for (j = 0; j < n; ++j) {
            double v = big > 0.0 ? A[i * n + j] / big : 0.0;
            if (m >= n) c[j * len + i] = v;
            else c[i * len + j] = v;
        }
    for (sweep = 0; sweep < MAX_SWEEPS && rotated; ++sweep) {
        rotated = 0;
        for (p = 0; p < k - 1; ++p)
            for (q = p + 1; q < k; ++q) {
                double *x = c + (size_t)p * len, *y = c + (size_t)q * len;
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, cs, sn;
                for (i = 0; i < len; ++i) {
                    alpha += x[i] * x[i];
                    beta += y[i] * y[i];
                    gamma += x[i] * y[i];
                }
                if (alpha < DBL_MIN || beta < DBL_MIN || fabs(gamma) <= tol * sqrt(alpha) * sqrt(beta))
                    continue;
                rotated = 1;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + hypot(1.0, zeta));
                cs = 1.0 / sqrt(1.0 + t * t);
                sn = cs * t;
                for (i = 0; i < len; ++i) {
                    double xi = x[i], yi = y[i];
                    x[i] = cs * xi - sn * yi;
                    y[i] = sn * xi + cs * yi;
                }
            }
    }
    for (j = 0; j < k; ++j) s[j] = big * fro((size_t)len, c + (size_t)j * len);
    free(c);
    if (rotated) return LA_ENOCONV;
    for (i = 1; i < k; ++i) {   /* insertion sort, descending */
        double v = s[i];
        for (j = i - 1; j >= 0 && s[j] < v; --j) s[j + 1] = s[j];
        s[j + 1] = v;
    }
    return LA_OK;
}

/* ------------------------------------------------------------------------
 * Symmetric eigenvalues: cyclic Jacobi on S scaled by a power of 2 to
 * max|s_ij| ~ 1. An off-diagonal entry is rotated to zero unless
 * |a_pq| <= eps*sqrt(|a_pp a_qq|) (then it is dropped: relative accuracy of
 * the diagonal) or |a_pq| < DBL_MIN (underflow); convergence is quadratic.
 * ------------------------------------------------------------------------ */

int la_sym_eig(int n, const double *S, double *w)
{
    int i, j, p, q, r, sweep, rotated = 1;
    double *a, scale;
    if (n < 1 || !S || !w) return LA_EARG;
    if (!(a = dalloc((size_t)n * n))) return LA_ENOMEM;
    for (i = 0; i < n; ++i)
        for (j = i; j < n; ++j) a[i * n + j] = a[j * n + i] = S[i * n + j];
    if (!all_finite((size_t)n * n, a)) {
        free(a);
        return LA_EARG;
    }
    scale = pow2_scale((size_t)n * n, a);
    for (i = 0; i < n * n; ++i) a[i] *= scale;
    for (sweep = 0; sweep < MAX_SWEEPS && rotated; ++sweep) {
        rotated = 0;
        for (p = 0; p < n - 1; ++p)
            for (q = p + 1; q < n; ++q) {
                double apq = a[p * n + q], theta, t, c, s;
                if (apq == 0.0) continue;
                if (fabs(apq) < DBL_MIN ||
                    fabs(apq) <= DBL_EPSILON * sqrt(fabs(a[p * n + p])) * sqrt(fabs(a[q * n + q]))) {
                    a[p * n + q] = a[q * n + p] = 0.0;
                    continue;
                }
                rotated = 1;
                theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                t = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + hypot(1.0, theta));
                c = 1.0 / sqrt(1.0 + t * t);
                s = t * c;
                a[p * n + p] -= t * apq;
                a[q * n + q] += t * apq;
                a[p * n + q] = a[q * n + p] = 0.0;
                for (r = 0; r < n; ++r) {
                    double g, h;
                    if (r == p || r == q) continue;
                    g = a[r * n + p];
                    h = a[r * n + q];
                    a[r * n + p] = a[p * n + r] = c * g - s * h;
                    a[r * n + q] = a[q * n + r] = s * g + c * h;
                }
            }
    }
    for (i = 0; i < n; ++i) w[i] = a[i * n + i] / scale;
    free(a);
    if (rotated) return LA_ENOCONV;
    for (i = 1; i < n; ++i) {   /* insertion sort, ascending */
        double v = w[i];
        for (j = i - 1; j >= 0 && w[j] > v; --j) w[j + 1] = w[j];
        w[j + 1] = v;
    }
    return LA_OK;
}

/* ------------------------------------------------------------------------
 * Balancing (Parlett-Reinsch, EISPACK balanc without the permutations):
 * a <- D^-1 a D with d_i powers of 2 so that the off-diagonal 1-norms of
 * row i and column i become comparable. d receives the scaling.
 * ------------------------------------------------------------------------ */

static void balance(int n, double *a, double *d)
{
    int i, j, sweep, done = 0;
    for (i = 0; i < n; ++i) d[i] = 1.0;
    for (sweep = 0; sweep < MAX_BALANCE && !done; ++sweep) {
        done = 1;
        for (i = 0; i < n; ++i) {
            double c = 0.0, r = 0.0, f = 1.0, g, s;
            for (j = 0; j < n; ++j)
                if (j != i) {
                    c += fabs(a[j * n + i]);
                    r += fabs(a[i * n + j]);
                }
            if (c == 0.0 || r == 0.0 || !(c + r <= DBL_MAX)) continue;   /* (overflow: no loop) */
            s = c + r;
            g = r / 2.0;
            while (c < g) {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while (c >= g) {
                f /= 2.0;
                c /= 4.0;
            }
            if ((c + r) / f < 0.95 * s) {
                done = 0;
                d[i] *= f;
                for (j = 0; j < n; ++j) a[i * n + j] /= f;
                for (j = 0; j < n; ++j) a[j * n + i] *= f;
            }
        }
    }
}

/* ------------------------------------------------------------------------
 * General eigenvalues: scale by a power of 2 to max|a_ij| ~ 1, balance,
 * reduce to upper Hessenberg form by stabilized elementary similarity
 * transformations (EISPACK elmhes), then Francis double-shift QR with
 * exceptional shifts every 10 steps (EISPACK hqr).
 * ------------------------------------------------------------------------ */

static void elmhes(int n, double *a)
{
    int i, j, m;
    for (m = 1; m < n - 1; ++m) {
        double x = 0.0;
        int p = m;
        for (j = m; j < n; ++j)
            if (fabs(a[j * n + m - 1]) > fabs(x)) {
                x = a[j * n + m - 1];
                p = j;
            }
        if (p != m) {
            for (j = m - 1; j < n; ++j) {
                double t = a[p * n + j];
                a[p * n + j] = a[m * n + j];
                a[m * n + j] = t;
            }
            for (j = 0; j < n; ++j) {
                double t = a[j * n + p];
                a[j * n + p] = a[j * n + m];
                a[j * n + m] = t;
            }
        }
        if (x != 0.0)
            for (i = m + 1; i < n; ++i) {
                double y = a[i * n + m - 1];
                if (y == 0.0) continue;
                y /= x;
                a[i * n + m - 1] = 0.0;
                for (j = m; j < n; ++j) a[i * n + j] -= y * a[m * n + j];
                for (j = 0; j < n; ++j) a[j * n + m] += y * a[j * n + i];
            }
    }
}

#define H(i, j) a[(i) * n + (j)]

static int hqr(int n, double *a, double *wr, double *wi)
{
    int nn = n - 1, m, l, k, j, its, i, mmin;
    double z = 0.0, y, x, w, v, u, t = 0.0, s, r = 0.0, q = 0.0, p = 0.0, anorm = 0.0;
    for (i = 0; i < n; ++i)
        for (j = (i > 0 ? i - 1 : 0); j < n; ++j) anorm += fabs(H(i, j));
    while (nn >= 0) {
        its = 0;
        do {
            /* look for a negligible subdiagonal element */
            for (l = nn; l >= 1; --l) {
                s = fabs(H(l - 1, l - 1)) + fabs(H(l, l));
                if (s == 0.0) s = anorm;
                if (fabs(H(l, l - 1)) <= DBL_EPSILON * s) {
                    H(l, l - 1) = 0.0;
                    break;
                }
            }
            x = H(nn, nn);
            if (l == nn) {               /* one root */
                wr[nn] = x + t;
                wi[nn--] = 0.0;
            } else {
                y = H(nn - 1, nn - 1);
                w = H(nn, nn - 1) * H(nn - 1, nn);
                if (l == nn - 1) {       /* two roots */
                    p = 0.5 * (y - x);
                    q = p * p + w;
                    z = sqrt(fabs(q));
                    x += t;
                    if (q >= 0.0) {      /* a real pair */
                        z = p + (p >= 0.0 ? z : -z);
                        wr[nn - 1] = wr[nn] = x + z;
                        if (z != 0.0) wr[nn] = x - w / z;
                        wi[nn - 1] = wi[nn] = 0.0;
                    } else {             /* a complex pair */
                        wr[nn - 1] = wr[nn] = x + p;
                        wi[nn - 1] = z;
                        wi[nn] = -z;
                    }
                    nn -= 2;
                } else {                 /* no root yet: a double-shift step */
                    if (its == MAX_QR_ITS) return LA_ENOCONV;
                    if (its > 0 && its % 10 == 0) {   /* exceptional shift */
                        t += x;
                        for (i = 0; i <= nn; ++i) H(i, i) -= x;
                        s = fabs(H(nn, nn - 1)) + fabs(H(nn - 1, nn - 2));
                        y = x = 0.75 * s;
                        w = -0.4375 * s * s;
                    }
                    ++its;
                    for (m = nn - 2; m >= l; --m) {   /* two small subdiagonals? */
                        z = H(m, m);
                        r = x - z;
                        s = y - z;
                        p = (r * s - w) / H(m + 1, m) + H(m, m + 1);
                        q = H(m + 1, m + 1) - z - r - s;
                        r = H(m + 2, m + 1);
                        s = fabs(p) + fabs(q) + fabs(r);
                        p /= s;
                        q /= s;
                        r /= s;
                        if (m == l) break;
                        u = fabs(H(m, m - 1)) * (fabs(q) + fabs(r));
                        v = fabs(p) * (fabs(H(m - 1, m - 1)) + fabs(z) + fabs(H(m + 1, m + 1)));
                        if (u <= DBL_EPSILON * v) break;
                    }
                    for (i = m + 2; i <= nn; ++i) {
                        H(i, i - 2) = 0.0;
                        if (i != m + 2) H(i, i - 3) = 0.0;
                    }
                    for (k = m; k <= nn - 1; ++k) {   /* the double QR step on rows l..nn */
                        if (k != m) {
                            p = H(k, k - 1);
                            q = H(k + 1, k - 1);
                            r = 0.0;
                            if (k != nn - 1) r = H(k + 2, k - 1);
                            if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) {
                                p /= x;
                                q /= x;
                                r /= x;
                            }
                        }
                        s = sqrt(p * p + q * q + r * r);
                        if (p < 0.0) s = -s;
                        if (s != 0.0) {
                            if (k == m) {
                                if (l != m) H(k, k - 1) = -H(k, k - 1);
                            } else {
                                H(k, k - 1) = -s * x;
                            }
                            p += s;
                            x = p / s;
                            y = q / s;
                            z = r / s;
                            q /= p;
                            r /= p;
                            for (j = k; j <= nn; ++j) {       /* row modification */
                                p = H(k, j) + q * H(k + 1, j);
                                if (k != nn - 1) {
                                    p += r * H(k + 2, j);
                                    H(k + 2, j) -= p * z;
                                }
                                H(k + 1, j) -= p * y;
                                H(k, j) -= p * x;
                            }
                            mmin = nn < k + 3 ? nn : k + 3;
                            for (i = l; i <= mmin; ++i) {     /* column modification */
                                p = x * H(i, k) + y * H(i, k + 1);
                                if (k != nn - 1) {
                                    p += z * H(i, k + 2);
                                    H(i, k + 2) -= p * r;
                                }
                                H(i, k + 1) -= p * q;
                                H(i, k) -= p;
                            }
                        }
                    }
                }
            }
        } while (l < nn - 1);
    }
    return LA_OK;
}

#undef H

int la_eig(int n, const double *A, double *wr, double *wi)
{
    double *a, *d, scale;
    int rc, i;
    if (n < 1 || !A || !wr || !wi) return LA_EARG;
    if (!all_finite((size_t)n * n, A)) return LA_EARG;
    a = dalloc((size_t)n * n);
    d = dalloc((size_t)n);
    rc = LA_ENOMEM;
    if (a && d) {
        scale = pow2_scale((size_t)n * n, A);
        for (i = 0; i < n * n; ++i) a[i] = A[i] * scale;
        balance(n, a, d);
        elmhes(n, a);
        rc = hqr(n, a, wr, wi);
        for (i = 0; i < n; ++i) {
            wr[i] /= scale;
            wi[i] /= scale;
        }
    }
    free(a);
    free(d);
    return rc;
}

/* ------------------------------------------------------------------------
 * Matrix exponential: scaling and squaring with the diagonal Pade
 * approximant r_m, m in {3, 5, 7, 9, 13}, as Al-Mohy and Higham, SIAM J.
 * Matrix Anal. Appl. 31 (2009) 970-989, Algorithm 3.1 (scipy.linalg.expm's
 * method) with exact 1-norms: the degree and the number s of squarings come
 * from d_k = ||M^k||_1^(1/k) rather than ||M||_1 (no overscaling of
 * non-normal matrices such as stiff ZOH blocks), raised by ell(M, m) when the
 * backward-error bound of |M| demands it. The backward error is below the
 * unit roundoff.
 * ------------------------------------------------------------------------ */

/* ell(a, m) of the paper: extra squarings so that the leading backward-error
 * term |c_{2m+1}| ||(|a|)^(2m+1)||_1 / ||a||_1 stays below u = 2^-53 (v, t:
 * n doubles each). */
static int expm_ell(int n, const double *a, int m, double *v, double *t)
{
    static const double c_recip[5] = {100800.0, 10059033600.0, 4487938430976000.0,
                                      5914384781877411840000.0, 113250775606021113483283660800000000.0};
    double norm = 0.0, pnorm = 0.0, value;
    int i, j, k;
    for (j = 0; j < n; ++j) {          /* ||a||_1 and the row vector e' (|a|)^(2m+1) */
        double col = 0.0;
        for (i = 0; i < n; ++i) col += fabs(a[i * n + j]);
        if (col > norm) norm = col;
        v[j] = 1.0;
    }
    for (k = 0; k < 2 * m + 1; ++k) {
        for (j = 0; j < n; ++j) {
            t[j] = 0.0;
            for (i = 0; i < n; ++i) t[j] += v[i] * fabs(a[i * n + j]);
        }
        memcpy(v, t, (size_t)n * sizeof(double));
    }
    for (j = 0; j < n; ++j)
        if (v[j] > pnorm) pnorm = v[j];
    if (pnorm == 0.0) return 0;
    value = ceil(log2(ldexp(pnorm / (norm * c_recip[m == 13 ? 4 : (m - 3) / 2]), 53)) / (2 * m));
    return value > 0.0 ? (int)value : 0;
}

static double norm1_root(int n, const double *a, int k)
{
    double norm = 0.0;
    int i, j;
    for (j = 0; j < n; ++j) {
        double col = 0.0;
        for (i = 0; i < n; ++i) col += fabs(a[i * n + j]);
        if (col > norm) norm = col;
    }
    return pow(norm, 1.0 / k);
}

int la_expm(int n, const double *M, double *E)
{
    static const double theta[4] = {1.495585217958292e-2, 2.539398330063230e-1,
                                    9.504178996162932e-1, 2.097847961257068e0};
    static const double c3[4] = {120.0, 60.0, 12.0, 1.0};
    static const double c5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
    static const double c7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0};
    static const double c9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                                  2162160.0, 110880.0, 3960.0, 90.0, 1.0};
    static const double c13[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                   1187353796428800.0, 129060195264000.0, 10559470521600.0,
                                   670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                                   960960.0, 16380.0, 182.0, 1.0};
    static const double *coef[4] = {c3, c5, c7, c9};
    size_t nn = (size_t)n * n, i;
    double *w, *a, *pw[5], *u, *v, *t, *vec, d6, d8, eta1, eta3;
    int *piv, deg = 13, s = 0, k, rc = LA_OK;

    if (n < 1 || !M || !E) return LA_EARG;
    if (!all_finite(nn, M)) return LA_EARG;
    w = dalloc(9 * nn + 2 * (size_t)n);
    piv = ialloc((size_t)n);
    if (!w || !piv) {
        free(w);
        free(piv);
        return LA_ENOMEM;
    }
    a = w;
    for (k = 0; k < 5; ++k) pw[k] = w + (1 + k) * nn;   /* pw[k] = a^(2k), pw[0] = I */
    u = w + 6 * nn;
    v = w + 7 * nn;
    t = w + 8 * nn;
    vec = w + 9 * nn;

    /* Degree and scaling (Algorithm 3.1) */
    memcpy(a, M, nn * sizeof(double));
    identity(n, pw[0]);
    mul(n, n, n, a, 0, a, 0, pw[1]);
    mul(n, n, n, pw[1], 0, pw[1], 0, pw[2]);
    mul(n, n, n, pw[2], 0, pw[1], 0, pw[3]);
    d6 = norm1_root(n, pw[3], 6);
    eta1 = norm1_root(n, pw[2], 4);
    if (d6 > eta1) eta1 = d6;
    if (eta1 <= theta[0] && expm_ell(n, a, 3, vec, vec + n) == 0) {
        deg = 3;
    } else if (eta1 <= theta[1] && expm_ell(n, a, 5, vec, vec + n) == 0) {
        deg = 5;
    } else {
        mul(n, n, n, pw[2], 0, pw[2], 0, pw[4]);
        d8 = norm1_root(n, pw[4], 8);
        eta3 = d6 > d8 ? d6 : d8;
        if (eta3 <= theta[2] && expm_ell(n, a, 7, vec, vec + n) == 0) {
            deg = 7;
        } else if (eta3 <= theta[3] && expm_ell(n, a, 9, vec, vec + n) == 0) {
            deg = 9;
        } else {
            double d10, eta5;
            mul(n, n, n, pw[2], 0, pw[3], 0, t);
            d10 = norm1_root(n, t, 10);
            eta5 = d8 > d10 ? d8 : d10;
            if (eta3 < eta5) eta5 = eta3;
            if (eta5 > 4.25) s = (int)ceil(log2(eta5 / 4.25));
            for (i = 0; i < nn; ++i) a[i] = ldexp(M[i], -s);
            k = expm_ell(n, a, 13, vec, vec + n);
            s += k;
            for (i = 0; i < nn; ++i) {
                a[i] = ldexp(M[i], -s);
                pw[1][i] = ldexp(pw[1][i], -2 * s);
                pw[2][i] = ldexp(pw[2][i], -4 * s);
                pw[3][i] = ldexp(pw[3][i], -6 * s);
            }
        }
    }

    /* U (odd part) and V (even part) of the numerator: r = (V - U)^-1 (V + U) */
    if (deg == 13) {
        for (i = 0; i < nn; ++i) t[i] = c13[13] * pw[3][i] + c13[11] * pw[2][i] + c13[9] * pw[1][i];
        mul(n, n, n, pw[3], 0, t, 0, u);
        for (i = 0; i < nn; ++i)
            u[i] += c13[7] * pw[3][i] + c13[5] * pw[2][i] + c13[3] * pw[1][i] + c13[1] * pw[0][i];
        for (i = 0; i < nn; ++i) t[i] = c13[12] * pw[3][i] + c13[10] * pw[2][i] + c13[8] * pw[1][i];
        mul(n, n, n, pw[3], 0, t, 0, v);
        for (i = 0; i < nn; ++i)
            v[i] += c13[6] * pw[3][i] + c13[4] * pw[2][i] + c13[2] * pw[1][i] + c13[0] * pw[0][i];
    } else {
        const double *c = coef[(deg - 3) / 2];
        memset(u, 0, nn * sizeof(double));
        memset(v, 0, nn * sizeof(double));
        for (k = 0; 2 * k < deg; ++k)
            for (i = 0; i < nn; ++i) {
                u[i] += c[2 * k + 1] * pw[k][i];
                v[i] += c[2 * k] * pw[k][i];
            }
    }
    mul(n, n, n, a, 0, u, 0, t);                       /* t = U */
    for (i = 0; i < nn; ++i) {
        u[i] = v[i] - t[i];                             /* u = V - U */
        v[i] += t[i];                                   /* v = V + U */
    }
    if (!all_finite(nn, u) || !all_finite(nn, v)) {
        rc = LA_EOVERFLOW;
        goto done;
    }
    if ((rc = lu_factor(n, u, piv, NEGLIGIBLE(n))) != LA_OK) goto done;
    lu_solve(n, u, piv, n, v);

    /* Undo the scaling */
    for (k = 0; k < s; ++k) {
        mul(n, n, n, v, 0, v, 0, t);
        memcpy(v, t, nn * sizeof(double));
    }
    if (!all_finite(nn, v)) {
        rc = LA_EOVERFLOW;
        goto done;
    }
    memcpy(E, v, nn * sizeof(double));
done:
    free(w);
    free(piv);
    return rc;
}

/* ------------------------------------------------------------------------
 * Riccati equations (method: top of this file)
 * ------------------------------------------------------------------------ */

typedef struct {
    int n, m;
    const double *a, *b, *q, *r;
} Ric;

/* Residual res of the CARE or DARE at the symmetric p, with the gain k
 * (m x n) and the closed loop ac = A - B K (DARE: ac = A - I - B K, see
 * below). Returns ||res||_F and, in *rel, the relative residual of linalg.h;
 * HUGE_VAL if R (CARE) or R + B'PB (DARE) is singular.
 * The DARE is evaluated in delta form, D = A - I: A'PA - P = D'P + PD + D'PD.
 * For a fast-sampled plant (A = I + O(Ts)) the rounding error is then
 * O(eps Ts ||P||) instead of O(eps ||P||), and D - B K keeps the closed-loop
 * eigenvalues near z = 1 (and the Stein operator) accurate.
 * Workspace w: 3n^2 + 2nm + 2m^2 doubles, piv: m ints. */
static double ric_residual(const Ric *e, int discrete, const double *p, double *res, double *k,
                           double *ac, double *rel, double *w, int *piv)
{
    int n = e->n, m = e->m;
    size_t nn = (size_t)n * n, i;
    double *t = w, *u = t + nn, *bp = u + nn, *pb = bp + (size_t)n * m, *sm = pb + (size_t)n * m;
    double *lu = sm + (size_t)m * m, *d = lu + (size_t)m * m;
    double norm, denom;

    mul(n, n, n, p, 0, e->a, 0, t);                    /* t = P A */
    if (!discrete) {
        mul(m, n, n, e->b, 1, p, 0, bp);               /* bp = B'P */
        memcpy(k, bp, (size_t)m * n * sizeof(double));
        if (solve_with(m, e->r, n, k, lu, piv, 0.0) != LA_OK) return HUGE_VAL;   /* k = R^-1 B'P */
        mul(n, n, m, bp, 1, k, 0, u);                  /* u = P G P */
        for (i = 0; i < nn; ++i) {
            int r = (int)(i / n), c = (int)(i % n);
            res[i] = t[i] + t[c * n + r] - u[i] + e->q[i];
        }
        denom = fro(nn, e->q) + 2.0 * fro(nn, t) + fro(nn, u);
    } else {
        mul(n, m, n, p, 0, e->b, 0, pb);               /* pb = P B */
        mul(m, m, n, e->b, 1, pb, 0, sm);              /* sm = R + B'PB */
        for (i = 0; i < (size_t)m * m; ++i) sm[i] += e->r[i];
        mul(m, n, n, e->b, 1, t, 0, bp);               /* bp = B'PA */
        memcpy(k, bp, (size_t)m * n * sizeof(double));
        if (solve_with(m, sm, n, k, lu, piv, 0.0) != LA_OK) return HUGE_VAL;    /* k = (R + B'PB)^-1 B'PA */
        memcpy(d, e->a, nn * sizeof(double));
        for (i = 0; i < nn; i += n + 1) d[i] -= 1.0;  /* d = A - I */
        mul(n, n, n, p, 0, d, 0, u);                   /* u = P D */
        mul(n, n, n, d, 1, u, 0, res);                 /* res = D'PD */
        for (i = 0; i < nn; ++i) res[i] += u[i] + u[(i % n) * n + i / n];   /* + PD + D'P */
        mul(n, n, n, e->a, 1, t, 0, u);                /* u = A'PA, for the scale */
        denom = fro(nn, e->q) + fro(nn, p) + fro(nn, u);
        mul(n, n, m, bp, 1, k, 0, t);                  /* t = A'PB K */
        for (i = 0; i < nn; ++i) res[i] += e->q[i] - t[i];
        denom += fro(nn, t);
    }
    symmetrize(n, res);
    mul(n, n, m, e->b, 0, k, 0, ac);
    for (i = 0; i < nn; ++i) ac[i] = (discrete ? d[i] : e->a[i]) - ac[i];
    norm = fro(nn, res);
    *rel = denom > 0.0 ? norm / denom : (norm > 0.0 ? HUGE_VAL : 0.0);
    return all_finite(nn, res) ? norm : HUGE_VAL;
}

/* Solve ac' X + X ac = x (discrete, with ac = A_c - I: A_c' X A_c - X =
 * ac' X + X ac + ac' X ac = x) in place through the n^2 x n^2 Kronecker
 * form, row-major vec: L[(i,j),(k,l)]. */
static int kron_solve(int n, const double *ac, int discrete, double *x, double *L, int *piv)
{
    int nn = n * n, i, j, k, l;
    memset(L, 0, (size_t)nn * nn * sizeof(double));
    for (i = 0; i < n; ++i)
        for (j = 0; j < n; ++j) {
            double *row = L + (size_t)(i * n + j) * nn;
            if (discrete)
                for (k = 0; k < n; ++k)
                    for (l = 0; l < n; ++l) row[k * n + l] = ac[k * n + i] * ac[l * n + j];
            for (k = 0; k < n; ++k) row[k * n + j] += ac[k * n + i];
            for (l = 0; l < n; ++l) row[i * n + l] += ac[l * n + j];
        }
    if (lu_factor(nn, L, piv, 0.0) != LA_OK) return LA_ESINGULAR;
    lu_solve(nn, L, piv, 1, x);
    symmetrize(n, x);
    return LA_OK;
}

/* CARE stage 2: sign function of the 2n x 2n Hamiltonian z (destroyed; w:
 * 3 (2n)^2 doubles, piv: 2n ints), then P (n x n) by least squares.
 * LA_ESINGULAR: iterate *its is singular; LA_ENOSTAB: the system for P is
 * rank deficient. */
static int care_sign(int n, double *z, double *p, double *w, int *piv, int *its)
{
    int n2 = 2 * n, i, j, rc, scale = 1;
    size_t nz = (size_t)n2 * n2, idx;
    double *zi = w, *lu = zi + nz, *t = lu + nz, prev = HUGE_VAL;

    for (*its = 1; *its <= MAX_SIGN; ++*its) {
        double logdet = 0.0, c = 1.0, delta;
        memcpy(lu, z, nz * sizeof(double));
        if (lu_factor(n2, lu, piv, 0.0) != LA_OK) return LA_ESINGULAR;
        identity(n2, zi);
        lu_solve(n2, lu, piv, n2, zi);
        if (scale) {                                   /* c = |det Z|^(-1/2n) */
            for (i = 0; i < n2; ++i) logdet += log(fabs(lu[i * n2 + i]));
            c = exp(-logdet / n2);
        }
        for (idx = 0; idx < nz; ++idx) t[idx] = 0.5 * (c * z[idx] + zi[idx] / c);
        for (i = 0; i < n; ++i)                        /* Hamiltonian: W22 = -W11', W12, W21 symmetric */
            for (j = 0; j < n; ++j) {
                double a11 = 0.5 * (t[i * n2 + j] - t[(n + j) * n2 + n + i]);
                t[i * n2 + j] = a11;
                t[(n + j) * n2 + n + i] = -a11;
                if (j < i) {
                    double g = 0.5 * (t[i * n2 + n + j] + t[j * n2 + n + i]);
                    double h = 0.5 * (t[(n + i) * n2 + j] + t[(n + j) * n2 + i]);
                    t[i * n2 + n + j] = t[j * n2 + n + i] = g;
                    t[(n + i) * n2 + j] = t[(n + j) * n2 + i] = h;
                }
            }
        for (idx = 0; idx < nz; ++idx) z[idx] -= t[idx];
        delta = fro(nz, z) / fro(nz, t);
        memcpy(z, t, nz * sizeof(double));
        if (!all_finite(nz, z)) return LA_ENOCONV;
        if (delta < 1e-2) scale = 0;
        if (delta <= 1e-12 || (delta <= 1e-6 && delta >= prev)) break;
        prev = delta;
    }
    if (*its > MAX_SIGN) return LA_ENOCONV;

    /* [W12; W22 + I] P = -[W11 + I; W21] */
    for (i = 0; i < n2; ++i)
        for (j = 0; j < n; ++j) {
            lu[i * n + j] = z[i * n2 + n + j] + (i == n + j ? 1.0 : 0.0);
            t[i * n + j] = -z[i * n2 + j] - (i == j ? 1.0 : 0.0);
        }
    rc = la_lstsq(n2, n, n, lu, t, p);
    if (rc == LA_OK) symmetrize(n, p);
    return rc == LA_ESINGULAR ? LA_ENOSTAB : rc;
}

/* DARE stage 2: structure-preserving doubling (w: 9 n^2 doubles, piv: n ints).
 *   W = I + G_k H_k, A_{k+1} = A_k W^-1 A_k, G_{k+1} = G_k + A_k W^-1 G_k A_k',
 *   H_{k+1} = H_k + A_k' H_k W^-1 A_k  ->  H_k -> P.
 * A_k -> 0 like A_c^(2^k): the last step is the one with ||A_k||_F <=
 * sqrt(eps), after which the increments are below rounding. (The change of
 * H_k is no test: dominated by the largest entries of P, it can be tiny
 * while a slow mode has not converged.) LA_ENOSTAB: an iterate overflowed;
 * LA_ESINGULAR: W singular at step *its. */
static int dare_sda(int n, const double *a0, const double *g0, const double *q0, double *p, double *w,
                    int *piv, int *its)
{
    size_t nn = (size_t)n * n, i;
    double *ak = w, *gk = ak + nn, *wk = gk + nn, *y1 = wk + nn, *y2 = y1 + nn, *t = y2 + nn,
           *an = t + nn, *gn = an + nn, *hn = gn + nn;
    memcpy(ak, a0, nn * sizeof(double));
    memcpy(gk, g0, nn * sizeof(double));
    memcpy(p, q0, nn * sizeof(double));
    for (*its = 1; *its <= MAX_SDA; ++*its) {
        int last = fro(nn, ak) <= sqrt(DBL_EPSILON);
        mul(n, n, n, gk, 0, p, 0, wk);
        for (i = 0; i < (size_t)n; ++i) wk[i * n + i] += 1.0;
        if (lu_factor(n, wk, piv, 0.0) != LA_OK) return LA_ESINGULAR;
        memcpy(y1, ak, nn * sizeof(double));
        lu_solve(n, wk, piv, n, y1);                   /* y1 = W^-1 A_k */
        memcpy(y2, gk, nn * sizeof(double));
        lu_solve(n, wk, piv, n, y2);                   /* y2 = W^-1 G_k */
        mul(n, n, n, ak, 0, y1, 0, an);
        mul(n, n, n, ak, 0, y2, 0, t);
        mul(n, n, n, t, 0, ak, 1, gn);
        for (i = 0; i < nn; ++i) gn[i] += gk[i];
        mul(n, n, n, p, 0, y1, 0, t);
        mul(n, n, n, ak, 1, t, 0, hn);
        for (i = 0; i < nn; ++i) hn[i] += p[i];
        symmetrize(n, gn);
        symmetrize(n, hn);
        if (!all_finite(nn, an) || !all_finite(nn, gn) || !all_finite(nn, hn)) return LA_ENOSTAB;
        memcpy(ak, an, nn * sizeof(double));
        memcpy(gk, gn, nn * sizeof(double));
        memcpy(p, hn, nn * sizeof(double));
        if (last) return LA_OK;
    }
    return LA_ENOCONV;
}

#define FAIL(code, ...)                                   \
    do {                                                  \
        if (why && len) snprintf(why, len, __VA_ARGS__); \
        rc = (code);                                      \
        goto done;                                        \
    } while (0)

static int riccati(int discrete, int n, int m, const double *A, const double *B, const double *Q,
                   const double *R, double *P, double *K, double *resid, char *why, size_t len)
{
    const char *eq = discrete ? "DARE" : "CARE";
    size_t nn = (size_t)n * n, nm = (size_t)n * m, mm = (size_t)m * m, nh = 4 * nn, nrw, i;
    double *w = NULL, *e, *as, *bs, *qs, *rs, *gs, *h, *p, *pbest, *res, *k, *ac, *rw, *L;
    double *wr = NULL, *wi = NULL, rel, best, worst = 0.0, radius = 0.0, qmax, rmax;
    int *piv = NULL, rc = LA_OK, its = 0, j, stall = 0;
    Ric scaled, orig;

    if (resid) *resid = -1.0;
    if (why && len) why[0] = '\0';

    /* Check the arguments */
    if (n < 1 || n > LA_RICCATI_MAX_N || m < 1 || m > LA_RICCATI_MAX_N)
        FAIL(LA_EARG, "%s: dimensions n = %d, m = %d outside 1..%d", eq, n, m, LA_RICCATI_MAX_N);
    if (!A || !B || !Q || !R || !P) FAIL(LA_EARG, "%s: NULL argument", eq);
    if (!all_finite(nn, A) || !all_finite(nm, B) || !all_finite(nn, Q) || !all_finite(mm, R))
        FAIL(LA_EARG, "%s: non-finite entry in A, B, Q or R", eq);
    qmax = max_abs(nn, Q);
    rmax = max_abs(mm, R);
    for (i = 0; i < nn; ++i)
        if (fabs(Q[i] - Q[(i % n) * n + i / n]) > 1e-10 * qmax) FAIL(LA_EARG, "%s: Q is not symmetric", eq);
    for (i = 0; i < mm; ++i)
        if (fabs(R[i] - R[(i % m) * m + i / m]) > 1e-10 * rmax) FAIL(LA_EARG, "%s: R is not symmetric", eq);

    /* Allocate: e, 7 n x n, 2 n x m, m x m (rs: R symmetrized), the 2n x 2n h, the workspace rw
     * (residual: 3 nn + 2 nm + 2 mm; stage 2: 12 nn), the n^2 x n^2 Kronecker
     * matrix; pivots for the largest LU (n^2, 2n or m) */
    nrw = 12 * nn + 2 * nm + 2 * mm;   /* >= 3 nn + 2 nm + 2 mm */
    w = dalloc(n + 7 * nn + 2 * nm + mm + nh + nrw + nn * nn);
    piv = ialloc(nn + 2 * (size_t)n + m);
    wr = dalloc(2 * (size_t)n + m);
    wi = dalloc(2 * (size_t)n + m);
    if (!w || !piv || !wr || !wi) FAIL(LA_ENOMEM, "%s: out of memory", eq);
    e = w;
    as = e + n;
    qs = as + nn;
    gs = qs + nn;
    p = gs + nn;
    pbest = p + nn;
    res = pbest + nn;
    ac = res + nn;
    bs = ac + nn;
    k = bs + nm;
    rs = k + nm;
    h = rs + mm;
    rw = h + nh;
    L = rw + nrw;
    orig.n = scaled.n = n;
    orig.m = scaled.m = m;
    orig.a = A;
    orig.b = B;
    orig.q = Q;
    orig.r = rs;

    /* R positive definite, G = B R^-1 B' (in gs) */
    if ((rc = la_sym_eig(m, R, wr)) != LA_OK) FAIL(rc, "%s: eigenvalues of R did not converge", eq);
    if (!(wr[0] > m * DBL_EPSILON * fabs(wr[m - 1])))
        FAIL(LA_EARG, "%s: R is not positive definite (smallest eigenvalue %.6g)", eq, wr[0]);
    for (i = 0; i < mm; ++i) rs[i] = 0.5 * (R[i] + R[(i % m) * m + i / m]);
    for (i = 0; i < nm; ++i) k[(i % m) * n + i / m] = B[i];                /* k = B' */
    if (solve_with(m, rs, n, k, rw, piv, 0.0) != LA_OK) FAIL(LA_EARG, "%s: R is singular", eq);
    mul(n, n, m, B, 0, k, 0, gs);
    symmetrize(n, gs);

    /* Symplectic balancing: d from |[[A, G], [Q, A']]| off the diagonal,
     * e_i = 2^round((log2 d_{n+i} - log2 d_i) / 2) */
    for (i = 0; i < (size_t)n; ++i)
        for (j = 0; j < n; ++j) {
            size_t r = 2 * (size_t)n;
            h[i * r + j] = fabs(A[i * n + j]);
            h[i * r + n + j] = fabs(gs[i * n + j]);
            h[(n + i) * r + j] = fabs(Q[i * n + j]);
            h[(n + i) * r + n + j] = fabs(A[j * n + i]);
        }
    balance(2 * n, h, wr);
    for (i = 0; i < (size_t)n; ++i) {
        int e1, e2;
        frexp(wr[i], &e1);
        frexp(wr[n + i], &e2);
        e[i] = ldexp(1.0, (int)floor((e2 - e1) / 2.0 + 0.5));
    }
    for (i = 0; i < nn; ++i) {
        size_t r = i / n, c = i % n;
        as[i] = A[i] * e[r] / e[c];
        gs[i] *= e[r] * e[c];
        qs[i] = 0.5 * (Q[i] + Q[c * n + r]) / (e[r] * e[c]);
    }
    for (i = 0; i < nm; ++i) bs[i] = B[i] * e[i / m];
    scaled.a = as;
    scaled.b = bs;
    scaled.q = qs;
    scaled.r = rs;

    /* Stage 2: a first, stabilizing solution */
    if (!discrete) {
        size_t r = 2 * (size_t)n;
        for (i = 0; i < (size_t)n; ++i)   /* H = [[A, -G], [-Q, -A']] */
            for (j = 0; j < n; ++j) {
                h[i * r + j] = as[i * n + j];
                h[i * r + n + j] = -gs[i * n + j];
                h[(n + i) * r + j] = -qs[i * n + j];
                h[(n + i) * r + n + j] = -as[j * n + i];
            }
        rc = care_sign(n, h, p, rw, piv, &its);
        if (rc == LA_ESINGULAR && its == 1)
            FAIL(LA_ENOSTAB, "%s: no stabilizing solution: the Hamiltonian matrix is singular "
                 "(an uncontrollable or unobservable mode at s = 0?)", eq);
        if (rc == LA_ESINGULAR)
            FAIL(LA_ENOSTAB, "%s: no stabilizing solution: the sign-function iterate became singular "
                 "at step %d (Hamiltonian eigenvalues on the imaginary axis)", eq, its);
        if (rc == LA_ENOCONV)
            FAIL(LA_ENOCONV, "%s: sign function of the Hamiltonian did not converge in %d iterations "
                 "(eigenvalues on or near the imaginary axis: a mode there is uncontrollable or "
                 "unobservable?)", eq, MAX_SIGN);
        if (rc == LA_ENOSTAB)
            FAIL(LA_ENOSTAB, "%s: no stabilizing solution: the stable invariant subspace of the "
                 "Hamiltonian is not a graph ((A, B) not stabilizable?)", eq);
        if (rc != LA_OK) FAIL(rc, "%s: out of memory", eq);
    } else {
        rc = dare_sda(n, as, gs, qs, p, rw, piv, &its);
        if (rc == LA_ESINGULAR)
            FAIL(LA_ENOSTAB, "%s: no stabilizing solution: I + G H singular in the doubling "
                 "iteration at step %d", eq, its);
        if (rc == LA_ENOSTAB)
            FAIL(LA_ENOSTAB, "%s: no stabilizing solution: the doubling iteration diverged at step %d "
                 "((A, B) not stabilizable?)", eq, its);
        if (rc != LA_OK)
            FAIL(LA_ENOCONV, "%s: doubling iteration did not converge in %d iterations (a mode on "
                 "the unit circle uncontrollable or unobservable?)", eq, MAX_SDA);
    }

    /* Stage 3: Newton refinement while the residual decreases */
    best = ric_residual(&scaled, discrete, p, res, k, ac, &rel, rw, piv);
    memcpy(pbest, p, nn * sizeof(double));
    for (its = 0; its < MAX_NEWTON && best > 0.0 && best < HUGE_VAL; ++its) {
        double r;
        for (i = 0; i < nn; ++i) h[i] = -res[i];
        if (kron_solve(n, ac, discrete, h, L, piv) != LA_OK) break;
        for (i = 0; i < nn; ++i) p[i] += h[i];
        r = ric_residual(&scaled, discrete, p, res, k, ac, &rel, rw, piv);
        if (r < best) {
            best = r;
            stall = 0;
            memcpy(pbest, p, nn * sizeof(double));
        } else if (!(r < HUGE_VAL) || ++stall >= 2) {
            break;
        }
        if (fro(nn, h) <= DBL_EPSILON * fro(nn, p)) break;
    }

    /* Back to the original coordinates; check stability and the residual */
    for (i = 0; i < nn; ++i) p[i] = pbest[i] * e[i / n] * e[i % n];
    symmetrize(n, p);
    if (!all_finite(nn, p) || !(ric_residual(&orig, discrete, p, res, k, ac, &rel, rw, piv) < HUGE_VAL))
        FAIL(LA_ENOSTAB, "%s: no stabilizing solution: the iteration diverged", eq);
    if (resid) *resid = rel;
    /* Stable: max Re(s) < 0, resp. max |z| < 1 with z = 1 + mu, mu the
     * eigenvalues of A - I - B K (|z| - 1 = (2 Re mu + |mu|^2) / (|z| + 1)),
     * by more than the rounding level 10 n eps max|s|, resp. max|mu| */
    if ((rc = la_eig(n, ac, wr, wi)) != LA_OK)
        FAIL(rc, "%s: eigenvalues of the closed loop did not converge", eq);
    for (j = 0; j < n; ++j) {
        double v = wr[j], mod = hypot(wr[j], wi[j]);
        if (discrete) v = (2.0 * wr[j] + mod * mod) / (hypot(1.0 + wr[j], wi[j]) + 1.0);
        if (j == 0 || v > worst) worst = v;
        if (mod > radius) radius = mod;
    }
    if (!(worst < -10.0 * n * DBL_EPSILON * radius))
        FAIL(LA_ENOSTAB, "%s: no stabilizing solution: closed-loop eigenvalue with %s %.6g",
             eq, discrete ? "|z| - 1 =" : "real part", worst);
    if (!(rel <= LA_RICCATI_TOL))
        FAIL(LA_ERESID, "%s: residual %.3g above tolerance %.3g", eq, rel, LA_RICCATI_TOL);
    memcpy(P, p, nn * sizeof(double));
    if (K) memcpy(K, k, nm * sizeof(double));
done:
    free(w);
    free(piv);
    free(wr);
    free(wi);
    return rc;
}

#undef FAIL

int la_care(int n, int m, const double *A, const double *B, const double *Q, const double *R,
            double *P, double *K, double *resid, char *why, size_t len)
{
    return riccati(0, n, m, A, B, Q, R, P, K, resid, why, len);
}

int la_dare(int n, int m, const double *A, const double *B, const double *Q, const double *R,
            double *P, double *K, double *resid, char *why, size_t len)
{
    return riccati(1, n, m, A, B, Q, R, P, K, resid, why, len);
}
