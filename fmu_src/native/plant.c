/*
 * The native plant: x' = A x + B (u + d), y = x + n, advanced by the exact ZOH
 * of each communication step (design.c's zoh), recomputed when the step size
 * changes; any step size gives the exact sampled trajectory. Every parameter
 * may be set before initialization ends.
 */
#include <math.h>
#include <stdio.h>

#include "model.h"
#include "design.h"

static void outputs(State *s)
{
    int j;
    for (j = 0; j < NX; ++j) {
        double n = s->R[VARS[SRC_n.vr[j]].slot];
        s->R[VARS[SRC_x.vr[j]].slot] = s->m.x[j];
        s->R[VARS[SRC_y.vr[j]].slot] = s->m.x[j] + n;
    }
}

int model_exit_initialization(State *s, char *why, size_t len)
{
    char body[500];
    body[0] = '\0';
    if (!check_finite_parameters(s, body, sizeof body)) {
        snprintf(why, len, "invalid parameter: %s", body);
        return 0;
    }
    source_values(s, &SRC_A, s->m.A);
    source_values(s, &SRC_B, s->m.B);
    source_values(s, &SRC_x0, s->m.x);
    s->m.have_zoh = 0;
    outputs(s);
    return 1;
}

int model_do_step(State *s, double t, double h, char *why, size_t len)
{
    ModelState *m = &s->m;
    double u[NU], d[NU], n[NX], x[NX];
    int i, j, k;
    (void)t;
    if (!read_inputs(s, &SRC_u, u, why, len) || !read_inputs(s, &SRC_d, d, why, len) ||
        !read_inputs(s, &SRC_n, n, why, len))
        return 0;
    if (!m->have_zoh || m->h != h) {
        if (!zoh(NX, NU, m->A, m->B, h, m->Ad, m->Bd)) {
            snprintf(why, len, "fmi2DoStep: the ZOH of a step of %g s could not be computed", h);
            return 0;
        }
        m->h = h;
        m->have_zoh = 1;
    }
    for (i = 0; i < NX; ++i) {                 /* [Ad | Bd] [x; u + d], summed as in plant.py */
        double acc = 0.0;
        for (j = 0; j < NX; ++j) acc += m->Ad[i * NX + j] * m->x[j];
        for (k = 0; k < NU; ++k) acc += m->Bd[i * NU + k] * (u[k] + d[k]);
        x[i] = acc;
    }
    for (i = 0; i < NX; ++i)
        if (!isfinite(x[i])) {
            char v[40];
            snprintf(why, len, "fmi2DoStep: the state %s is not finite after the step (%s): the step "
                     "of %g s is too long for this plant, or its input too large",
                     VARS[SRC_x.vr[i]].name, number(x[i], v, sizeof v), h);
            m->have_zoh = 0;
            return 0;
        }
    for (i = 0; i < NX; ++i) m->x[i] = x[i];
    outputs(s);
    return 1;
}

int model_restore(State *dst, const State *src, char *why, size_t len)
{
    int j;
    for (j = 0; j < NX; ++j)
        if (!isfinite(src->m.x[j])) {
            snprintf(why, len, "the plant's state %s is not finite", VARS[SRC_x.vr[j]].name);
            return 0;
        }
    for (j = 0; j < NX; ++j) dst->m.x[j] = src->m.x[j];
    dst->m.have_zoh = 0;                                /* recomputed at the next step */
    outputs(dst);
    return 1;
}
