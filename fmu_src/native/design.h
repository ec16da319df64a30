/*
 * The augmented LQ-PI design in C (control/design.py's lqr_pi and dlqr_pi,
 * the same checks in the same order, the same messages) and the sampled
 * law's matrices (control/law.py's law_matrices). Dimensions are run-time
 * arguments: n states, r inputs, p tracked outputs; matrices row-major.
 */
#ifndef DESIGN_H
#define DESIGN_H

#include <stddef.h>

#include "internal.h"

typedef struct {
    double *K_C;     /* r x n */
    double *K_I;     /* r x p */
    double *N_x;     /* n x p */
    double *N_u;     /* r x p */
} PIGains;

/* Exact ZOH at h: Ad = exp(A h) (n x n), Bd = int_0^h exp(A t) dt B (n x r). 1 on success. */
INTERNAL int zoh(int n, int r, const double *A, const double *B, double h, double *Ad, double *Bd);

/* The design of (A, B, Cp) with the weights Q ((n+p) x (n+p)) and R (r x r):
 * discrete = 0 the continuous Riccati equation of (A~, B~) (eq. 4-5),
 * discrete = 1 the discrete one of the model sampled at Ts (cost scaled by Ts).
 * 1 on success; 0 with the reason in why (as lqr_pi / dlqr_pi raise it). */
INTERNAL int pi_design(int n, int r, int p, const double *A, const double *B, const double *Cp,
                       const double *Q, const double *R, double Ts, int discrete,
                       PIGains *out, char *why, size_t len);

/* [[Cu, Du], [As, Bs]] ((r + n + p) x (n + p + p + n)) of the sampled law of `mode`
 * in s = [x_m; xi], w = [r; y] (law_matrices), from the ZOH (Ad, Bd) at Ts. 0: out of memory. */
INTERNAL int law_matrices(int n, int r, int p, const double *Ad, const double *Bd,
                          const double *Cp, const PIGains *g, double Ts, int mode, double *M);

#endif
