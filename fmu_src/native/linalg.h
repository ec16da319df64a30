/*
 * Small dense linear algebra for the native FMUs: libc and libm only, C99,
 * no variable-length arrays; every function is thread-safe (workspace by
 * malloc/free, no mutable static state).
 *
 * Matrices are row-major arrays of double with explicit dimensions: entry
 * (i, j) of an m x n matrix a is a[i*n + j]. Inputs are never modified;
 * outputs may not alias inputs unless stated.
 *
 * Every function returns LA_OK (0) on success or one of the codes below;
 * la_care and la_dare also write a one-line reason to why (if not NULL).
 */
#ifndef LA_LINALG_H
#define LA_LINALG_H

#include <stdlib.h>

#include "internal.h"

enum {
    LA_OK = 0,
    LA_EARG = 1,       /* bad dimension, NULL pointer or non-finite entry */
    LA_ENOMEM = 2,     /* malloc failed */
    LA_ESINGULAR = 3,  /* singular (negligible pivot) or rank deficient */
    LA_ENOCONV = 4,    /* an iteration did not converge within its bound */
    LA_ENOSTAB = 5,    /* Riccati: no stabilizing solution */
    LA_ERESID = 6,     /* Riccati: residual above LA_RICCATI_TOL */
    LA_EOVERFLOW = 7   /* la_expm: the result overflows */
};

/* Largest state and input dimensions of la_care / la_dare (the Newton
 * refinement solves an n^2 x n^2 linear system). */
#define LA_RICCATI_MAX_N 24
/* Largest accepted relative residual of la_care / la_dare. */
#define LA_RICCATI_TOL 1e-10

/* A X = B for the n x n matrix A; X (n x nrhs) holds B on entry. LU with
 * partial pivoting; LA_ESINGULAR if a pivot is below n*eps*max|a_ij|. */
INTERNAL int la_solve(int n, int nrhs, const double *A, double *X);

/* Ainv = A^-1 (same method and failure as la_solve). Ainv may alias A. */
INTERNAL int la_inverse(int n, const double *A, double *Ainv);

/* X (n x nrhs) from the m x n matrix A and B (m x nrhs), Householder QR:
 * m >= n: the least-squares solution of min ||A X - B||_F;
 * m <  n: the minimum-norm solution of A X = B (= pinv(A) B).
 * LA_ESINGULAR if A is rank deficient (|R_kk| <= max(m,n)*eps*||A||_F). */
INTERNAL int la_lstsq(int m, int n, int nrhs, const double *A, const double *B, double *X);

/* The min(m, n) singular values of A, descending (one-sided Jacobi). */
INTERNAL int la_svd_values(int m, int n, const double *A, double *s);

/* The eigenvalues of the symmetric n x n matrix S, ascending (cyclic
 * Jacobi; only the upper triangle is read). */
INTERNAL int la_sym_eig(int n, const double *S, double *w);

/* The eigenvalues wr + i wi of a general real n x n matrix, in no
 * particular order; complex pairs are adjacent (positive imaginary part
 * first) and real eigenvalues have wi exactly 0. Balancing, elimination to
 * Hessenberg form and Francis double-shift QR (EISPACK balanc/elmhes/hqr). */
INTERNAL int la_eig(int n, const double *A, double *wr, double *wi);

/* E = exp(M): scaling and squaring with a diagonal Pade approximant of
 * degree 3..13 (Al-Mohy and Higham 2009, as scipy.linalg.expm). E may alias
 * M; it is not written if the result overflows (LA_EOVERFLOW). */
INTERNAL int la_expm(int n, const double *M, double *E);

/* The stabilizing solution P (n x n, symmetric) of the continuous algebraic
 * Riccati equation
 *     A'P + PA - P B R^-1 B' P + Q = 0
 * (A n x n, B n x m, Q symmetric, R symmetric positive definite), and, if K
 * is not NULL, the gain K = R^-1 B'P (m x n): A - B K is stable.
 * resid (if not NULL) receives the relative residual, or -1 when it was not
 * computed:
 *     ||A'P + PA - PGP + Q||_F / (||Q||_F + 2||A'P||_F + ||PGP||_F),  G = B R^-1 B'.
 * P and K are written only on success. 1 <= n, m <= LA_RICCATI_MAX_N. */
INTERNAL int la_care(int n, int m, const double *A, const double *B, const double *Q, const double *R,
            double *P, double *K, double *resid, char *why, size_t len);

/* The stabilizing solution P of the discrete algebraic Riccati equation
 *     P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q
 * and, if K is not NULL, K = (R + B'PB)^-1 B'PA: A - B K has all
 * eigenvalues inside the unit circle. resid: the relative residual
 *     ||A'PA - A'PB K - P + Q||_F / (||Q||_F + ||P||_F + ||A'PA||_F + ||A'PB K||_F).
 * Otherwise as la_care. */
INTERNAL int la_dare(int n, int m, const double *A, const double *B, const double *Q, const double *R,
            double *P, double *K, double *resid, char *why, size_t len);

#endif
