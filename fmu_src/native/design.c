/*
 * The augmented LQ-PI design (paper eq. 2-5, 13) and the sampled law's
 * matrices, in C: control/design.py's lqr_pi / dlqr_pi and law.py's
 * law_matrices, check for check and message for message, on the solvers of
 * linalg.c (balanced matrix sign function + Newton refinement for the
 * continuous Riccati equation, doubling + Newton for the discrete one; see
 * there why). Nothing here knows FMI.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "constants.h"
#include "design.h"
#include "linalg.h"

#define RTOL DESIGN_RTOL       /* rank, definiteness and stability checks */
#define MARGIN DESIGN_MARGIN   /* slowest pole >= MARGIN x fastest */

static double maxabs(int n, const double *a)
{
    double m = 0.0;
    int k;
    for (k = 0; k < n; ++k)
        if (fabs(a[k]) > m) m = fabs(a[k]);
    return m;
}

/* C = A B (m x k times k x n) */
static void matmul(int m, int k, int n, const double *A, const double *B, double *C)
{
    int i, j, l;
    for (i = 0; i < m; ++i)
        for (j = 0; j < n; ++j) {
            double acc = 0.0;
            for (l = 0; l < k; ++l) acc += A[i * k + l] * B[l * n + j];
            C[i * n + j] = acc;
        }
}

/* An eigenvalue as design.py's eig_text prints it. */
static void append_eig(char *buf, size_t len, double re, double im, int first)
{
    size_t used = strlen(buf);
    if (used >= len) return;
    if (im == 0.0) snprintf(buf + used, len - used, "%s%.6g", first ? "" : ", ", re);
    else snprintf(buf + used, len - used, "%s%.6g%+.6gj", first ? "" : ", ", re, im);
}

/* Eigenvalues sorted by (real, imaginary) part, as design.py lists them in messages. */
static void sort_eigs(int n, double *wr, double *wi)
{
    int i, j;
    for (i = 1; i < n; ++i)
        for (j = i; j > 0 && (wr[j] < wr[j - 1] || (wr[j] == wr[j - 1] && wi[j] < wi[j - 1])); --j) {
            double t = wr[j]; wr[j] = wr[j - 1]; wr[j - 1] = t;
            t = wi[j]; wi[j] = wi[j - 1]; wi[j - 1] = t;
        }
}

static int out_of_memory(char *why, size_t len)
{
    snprintf(why, len, "design: out of memory");
    return 0;
}

/* ---- checks ------------------------------------------------------------------ */

static int check_weights(int nq, int r, const double *Q, const double *R, char *why, size_t len)
{
    const double *M[2];
    const char *name[2] = {"Q", "R"};
    int size[2], t, i, j, ok = 0;
    double *w = (double *)malloc(sizeof(double) * (size_t)(nq > r ? nq : r));
    M[0] = Q; M[1] = R; size[0] = nq; size[1] = r;
    if (!w) return out_of_memory(why, len);
    for (t = 0; t < 2; ++t) {
        int n = size[t];
        double asym = 0.0, big = maxabs(n * n, M[t]);
        for (i = 0; i < n; ++i)
            for (j = 0; j < n; ++j)
                if (fabs(M[t][i * n + j] - M[t][j * n + i]) > asym)
                    asym = fabs(M[t][i * n + j] - M[t][j * n + i]);
        if (asym > RTOL * big) {
            snprintf(why, len, "%s: must be symmetric", name[t]);
            goto done;
        }
    }
    for (t = 0; t < 2; ++t) {
        int n = size[t];
        double top;
        if (la_sym_eig(n, M[t], w) != LA_OK) {
            snprintf(why, len, "%s: its eigenvalues could not be computed", name[t]);
            goto done;
        }
        top = fabs(w[0]) > fabs(w[n - 1]) ? fabs(w[0]) : fabs(w[n - 1]);
        if (top < 1.0) top = 1.0;
        if (t == 0 && w[0] < -RTOL * top) {
            snprintf(why, len, "Q: must be positive semi-definite (smallest eigenvalue %.6g)", w[0]);
            goto done;
        }
        if (t == 1 && w[0] <= RTOL * top) {
            snprintf(why, len, "R: must be positive definite (smallest eigenvalue %.6g)", w[0]);
            goto done;
        }
    }
    ok = 1;
done:
    free(w);
    return ok;
}

/* The eigenvalues of A (n x n) failing the PBH test with B (n x m), listed into `modes`
 * (design.py's _uncontrollable_modes): the unstable ones (Re >= 0, or |z| >= 1), or with
 * on_axis those on the imaginary axis (|z| = 1). Returns their count, or -1 on failure. */
static int uncontrollable(int n, int m, const double *A, const double *B, int discrete,
                          int on_axis, char *modes, size_t len)
{
    int k, i, j, bad = 0, cols = 2 * (n + m);
    double scale = 1.0, scale_a, *wr, *wi, *E, *s;
    wr = (double *)malloc(sizeof(double) * (size_t)(2 * n + 4 * n * (n + m) + 2 * n));
    if (!wr) return -1;
    wi = wr + n;
    E = wi + n;                    /* real embedding of the complex [lam I - A, B], 2n x 2(n+m) */
    s = E + 4 * n * (n + m);
    if (maxabs(n * n, A) > scale) scale = maxabs(n * n, A);
    scale_a = scale;                 /* the axis test scales with A alone: B (then Q) may be huge */
    if (maxabs(n * m, B) > scale) scale = maxabs(n * m, B);
    if (la_eig(n, A, wr, wi) != LA_OK) {
        free(wr);
        return -1;
    }
    sort_eigs(n, wr, wi);
    modes[0] = '\0';
    for (k = 0; k < n; ++k) {
        double re = wr[k], im = wi[k];
        int skip = on_axis ? (discrete ? fabs(hypot(re, im) - 1.0) > RTOL : fabs(re) > RTOL * scale_a)
                           : (discrete ? hypot(re, im) < 1.0 - RTOL : re < -RTOL * scale);
        if (skip) continue;
        for (i = 0; i < n; ++i) {
            for (j = 0; j < n + m; ++j) {
                double x = j < n ? ((i == j ? re : 0.0) - A[i * n + j]) : B[i * m + (j - n)];
                double y = (j < n && i == j) ? im : 0.0;
                E[i * cols + j] = x;                      /* [[X, -Y], [Y, X]] */
                E[i * cols + (n + m) + j] = -y;
                E[(n + i) * cols + j] = y;
                E[(n + i) * cols + (n + m) + j] = x;
            }
        }
        if (on_axis)   /* unit columns: a badly scaled Q (2e6 .. 1e14) must not look rank deficient */
            for (j = 0; j < n + m; ++j) {
                double norm = 0.0;
                for (i = 0; i < n; ++i)
                    norm = hypot(norm, hypot(E[i * cols + j], E[(n + i) * cols + j]));
                if (norm > 0)
                    for (i = 0; i < 2 * n; ++i) {
                        E[i * cols + j] /= norm;
                        E[i * cols + (n + m) + j] /= norm;
                    }
            }
        if (la_svd_values(2 * n, cols, E, s) != LA_OK) {
            free(wr);
            return -1;
        }
        if (s[2 * n - 1] <= 1e-9 * s[0]) {
            append_eig(modes, len, re, im, bad == 0);
            bad++;
        }
    }
    free(wr);
    return bad;
}

/* N_x (n x p), N_u (r x p) from [[A, B], [C', 0]] [N_x; N_u] = [0; I] (design.py's feedforward). */
static int feedforward(int n, int r, int p, const double *A, const double *B, const double *Cp,
                       double *N_x, double *N_u, char *why, size_t len)
{
    int rows = n + p, cols = n + r, i, j, ok = 0;
    double *M = (double *)calloc((size_t)(rows * cols + rows * p + cols * p + rows), sizeof(double));
    double *rhs, *X, *s;
    if (!M) return out_of_memory(why, len);
    rhs = M + rows * cols;
    X = rhs + rows * p;
    s = X + cols * p;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) M[i * cols + j] = A[i * n + j];
        for (j = 0; j < r; ++j) M[i * cols + n + j] = B[i * r + j];
    }
    for (i = 0; i < p; ++i) {
        for (j = 0; j < n; ++j) M[(n + i) * cols + j] = Cp[i * n + j];
        rhs[(n + i) * p + i] = 1.0;
    }
    if (la_svd_values(rows, cols, M, s) != LA_OK || s[rows - 1] <= 1e-12 * s[0]) {
        snprintf(why, len, "[[A, B], [C', 0]]: singular, the plant has a zero at s = 0 on the "
                 "integral channel, so no equilibrium (x_R, u_R) exists for a setpoint");
        goto done;
    }
    if (p == r) {
        memcpy(X, rhs, sizeof(double) * (size_t)(rows * p));
        if (la_solve(rows, p, M, X) != LA_OK) goto singular;
    } else if (la_lstsq(rows, cols, p, M, rhs, X) != LA_OK) {
        goto singular;
    }
    memcpy(N_x, X, sizeof(double) * (size_t)(n * p));
    memcpy(N_u, X + n * p, sizeof(double) * (size_t)(r * p));
    ok = 1;
    goto done;
singular:
    snprintf(why, len, "[[A, B], [C', 0]]: singular, the plant has a zero at s = 0 on the "
             "integral channel, so no equilibrium (x_R, u_R) exists for a setpoint");
done:
    free(M);
    return ok;
}

static void no_margin(char *why, size_t len, const char *detail)
{
    snprintf(why, len, "closed loop without a stability margin (%s; the margin must be at least "
             "%g): is a weight of an integral or a state zero? Without it the design has no "
             "(integral) action on that mode", detail, MARGIN);
}

/* ---- the design --------------------------------------------------------------- */

int zoh(int n, int r, const double *A, const double *B, double h, double *Ad, double *Bd)
{
    int N = n + r, i, j, ok;
    double *M = (double *)calloc((size_t)(2 * N * N), sizeof(double)), *E;
    if (!M) return 0;
    E = M + N * N;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) M[i * N + j] = A[i * n + j] * h;
        for (j = 0; j < r; ++j) M[i * N + n + j] = B[i * r + j] * h;
    }
    ok = la_expm(N, M, E) == LA_OK;
    for (i = 0; ok && i < n; ++i) {
        for (j = 0; j < n; ++j) Ad[i * n + j] = E[i * N + j];
        for (j = 0; j < r; ++j) Bd[i * r + j] = E[i * N + n + j];
    }
    free(M);
    return ok;
}

int pi_design(int n, int r, int p, const double *A, const double *B, const double *Cp,
              const double *Q, const double *R, double Ts, int discrete,
              PIGains *out, char *why, size_t len)
{
    int N = n + p, i, j, k, count, ok = 0;
    char modes[400], reason[300], detail[200];
    double *At, *Bt, *P, *K, *Acl, *wr, *wi, *Qs, *Rs, *Ad, *Bd, resid;
    double *work = (double *)calloc((size_t)(4 * N * N + 3 * N * r + 2 * N + r * r + n * n + n * r),
                                    sizeof(double));
    if (!work) return out_of_memory(why, len);
    At = work;
    Bt = At + N * N;
    P = Bt + N * r;
    K = P + N * N;
    Acl = K + r * N;
    wr = Acl + N * N;
    wi = wr + N;
    Qs = wi + N;
    Rs = Qs + N * N;
    Ad = Rs + r * r;
    Bd = Ad + n * n;

    /* Check the arguments and build the augmented system (as lqr_pi / dlqr_pi) */
    if (!check_weights(N, r, Q, R, why, len)) goto done;
    if (discrete) {
        if (!feedforward(n, r, p, A, B, Cp, out->N_x, out->N_u, why, len)) goto done;
        if (!zoh(n, r, A, B, Ts, Ad, Bd)) {
            snprintf(why, len, "Ts: the model's ZOH at Ts could not be computed");
            goto done;
        }
    }
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) At[i * N + j] = discrete ? Ad[i * n + j] : A[i * n + j];
        for (k = 0; k < r; ++k) Bt[i * r + k] = discrete ? Bd[i * r + k] : B[i * r + k];
    }
    for (i = 0; i < p; ++i) {
        for (j = 0; j < n; ++j) At[(n + i) * N + j] = discrete ? Ts * Cp[i * n + j] : Cp[i * n + j];
        if (discrete) At[(n + i) * N + n + i] = 1.0;
    }
    count = uncontrollable(N, r, At, Bt, discrete, 0, modes, sizeof modes);
    if (count < 0) {
        snprintf(why, len, "(A~, B~): the eigenvalues could not be computed");
        goto done;
    }
    if (count > 0) {
        snprintf(why, len, "(A~%s, B~%s): not stabilizable, uncontrollable mode(s) at %s",
                 discrete ? "d" : "", discrete ? "d" : "", modes);
        goto done;
    }
    if (!discrete && !feedforward(n, r, p, A, B, Cp, out->N_x, out->N_u, why, len)) goto done;
    /* (Q, A~) detectable on the imaginary axis (design.py's _check_detectable): PBH on (A~', Q) */
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j) Acl[j * N + i] = At[i * N + j];
    count = uncontrollable(N, N, Acl, Q, discrete, 1, modes, sizeof modes);
    if (count != 0) {
        if (count < 0) snprintf(why, len, "(Q, A~): the eigenvalues could not be computed");
        else snprintf(why, len, "(Q, A~%s): unobservable mode(s) on the imaginary axis at %s: the "
                      "Riccati equation has no stabilizing solution; is the weight of an integral "
                      "(or of an undamped mode) zero? Without it the design has no integral action",
                      discrete ? "d" : "", modes);
        goto done;
    }

    /* Compute: the Riccati solution and the gain */
    if (discrete) {
        for (k = 0; k < N * N; ++k) Qs[k] = Q[k] * Ts;
        for (k = 0; k < r * r; ++k) Rs[k] = R[k] * Ts;
        if (la_dare(N, r, At, Bt, Qs, Rs, P, K, &resid, reason, sizeof reason) != LA_OK) {
            snprintf(why, len, "discrete Riccati equation: no stabilizing solution (%s)", reason);
            goto done;
        }
    } else if (la_care(N, r, At, Bt, Q, R, P, K, &resid, reason, sizeof reason) != LA_OK) {
        snprintf(why, len, "Riccati equation: no stabilizing solution (%s); check that (Q, A~) "
                 "has no unobservable mode on the imaginary axis", reason);
        goto done;
    }

    /* Check: the closed loop is stable, with a margin */
    matmul(N, r, N, Bt, K, Acl);
    for (k = 0; k < N * N; ++k) Acl[k] = At[k] - Acl[k];
    for (k = 0; k < r * N; ++k)
        if (!isfinite(K[k])) break;
    if (k < r * N || la_eig(N, Acl, wr, wi) != LA_OK) {
        snprintf(why, len, "%sRiccati equation: closed loop not stable (poles could not be computed)",
                 discrete ? "discrete " : "");
        goto done;
    }
    {
        double slowest = -INFINITY, fastest = 0.0, biggest = 0.0;
        for (k = 0; k < N; ++k) {
            double mag = hypot(wr[k], wi[k]);
            if (wr[k] > slowest) slowest = wr[k];
            if (mag > fastest) fastest = mag;
            if (mag > biggest) biggest = mag;
        }
        if (discrete ? biggest >= 1.0 : slowest >= 0.0) {
            sort_eigs(N, wr, wi);
            modes[0] = '\0';
            for (k = 0; k < N; ++k) append_eig(modes, sizeof modes, wr[k], wi[k], k == 0);
            snprintf(why, len, "%sRiccati equation: closed loop not stable (poles %s)",
                     discrete ? "discrete " : "", modes);
            goto done;
        }
        if (discrete && 1.0 - biggest < MARGIN) {
            snprintf(detail, sizeof detail, "largest pole magnitude 1 - %.6g", 1.0 - biggest);
            no_margin(why, len, detail);
            goto done;
        }
        if (!discrete && slowest > -MARGIN * fastest) {
            snprintf(detail, sizeof detail, "slowest pole decays at %.6g 1/s, the fastest at "
                     "%.6g 1/s", -slowest, fastest);
            no_margin(why, len, detail);
            goto done;
        }
    }
    for (k = 0; k < r; ++k) {
        for (j = 0; j < n; ++j) out->K_C[k * n + j] = K[k * N + j];
        for (i = 0; i < p; ++i) out->K_I[k * p + i] = K[k * N + n + i];
    }
    ok = 1;
done:
    free(work);
    return ok;
}

int law_matrices(int n, int r, int p, const double *Ad, const double *Bd, const double *Cp,
                 const PIGains *g, double Ts, int mode, double *M)
{
    int S = n + p, W = p + n, cols = S + W, i, j, k;
    double *F = (double *)calloc((size_t)(r * p + n * p + n * n), sizeof(double));
    double *BF, *BK;
    if (!F) return 0;
    BF = F + r * p;
    BK = BF + n * p;
    /* F = N_u + K_C N_x (u_R + K_C x_R = F r); Bd F; Bd K_C */
    matmul(r, n, p, g->K_C, g->N_x, F);
    for (k = 0; k < r * p; ++k) F[k] = g->N_u[k] + F[k];
    matmul(n, r, p, Bd, F, BF);
    matmul(n, r, n, Bd, g->K_C, BK);
    memset(M, 0, sizeof(double) * (size_t)((r + S) * cols));
    for (k = 0; k < r; ++k) {                       /* u = -K_I xi + F r - K_C y */
        for (i = 0; i < p; ++i) M[k * cols + n + i] = -g->K_I[k * p + i];
        for (i = 0; i < p; ++i) M[k * cols + S + i] = F[k * p + i];
        for (j = 0; j < n; ++j) M[k * cols + S + p + j] = -g->K_C[k * n + j];
    }
    for (i = 0; i < n; ++i) {                       /* x_m+ = (Ad - Bd K_C) x_m + Bd F r */
        double *row = M + (r + i) * cols;
        for (j = 0; j < n; ++j) row[j] = Ad[i * n + j] - BK[i * n + j];
        for (j = 0; j < p; ++j) row[S + j] = BF[i * p + j];
    }
    for (i = 0; i < p; ++i) {                       /* xi+ = xi + Ts (C' y - C' x_m or - r) */
        double *row = M + (r + n + i) * cols;
        row[n + i] = 1.0;
        for (j = 0; j < n; ++j) row[S + p + j] = Ts * Cp[i * n + j];
        if (mode == 1)
            for (j = 0; j < n; ++j) row[j] = -Ts * Cp[i * n + j];
        else
            row[S + i] = -Ts;
    }
    free(F);
    return 1;
}
