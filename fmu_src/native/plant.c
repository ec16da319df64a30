/*
 * MaglevPlantNative: x' = A x + B (u + d), y = x + n (paper eq. 22), advanced
 * by the exact ZOH of each communication step (zoh.c), cached per step size.
 * Every parameter may be changed at run time.
 */
#include <math.h>
#include <stdio.h>

#include "native.h"

static void outputs(State *s)
{
    double *R = s->R;
    R[R_x_pos] = s->m.x[0];
    R[R_x_vel] = s->m.x[1];
    R[R_y_pos] = s->m.x[0] + R[R_n_pos];
    R[R_y_vel] = s->m.x[1] + R[R_n_vel];
}

int model_exit_initialization(State *s, char *why, size_t len)
{
    (void)why;
    (void)len;
    s->m.x[0] = s->R[R_x0_pos];
    s->m.x[1] = s->R[R_x0_vel];
    s->m.have_zoh = 0;
    outputs(s);
    return 1;
}

int model_do_step(State *s, double t, double h, char *why, size_t len)
{
    double *R = s->R, f = R[R_u] + R[R_d], x0, x1;
    (void)t;
    if (!isfinite(f) || !isfinite(R[R_n_pos] + R[R_n_vel])) {
        snprintf(why, len, "fmi2DoStep: inputs must be finite, got u = %.17g, d = %.17g, "
                 "n_pos = %.17g, n_vel = %.17g", R[R_u], R[R_d], R[R_n_pos], R[R_n_vel]);
        return 0;
    }
    if (!s->m.have_zoh || s->m.h != h) {
        const double A[2][2] = {{R[R_a11], R[R_a12]}, {R[R_a21], R[R_a22]}};
        const double B[2] = {R[R_b1], R[R_b2]};
        zoh2(A, B, h, s->m.Ad, s->m.Bd);
        s->m.h = h;
        s->m.have_zoh = 1;
    }
    x0 = s->m.x[0];
    x1 = s->m.x[1];
    s->m.x[0] = s->m.Ad[0][0] * x0 + s->m.Ad[0][1] * x1 + s->m.Bd[0] * f;
    s->m.x[1] = s->m.Ad[1][0] * x0 + s->m.Ad[1][1] * x1 + s->m.Bd[1] * f;
    outputs(s);
    return 1;
}
