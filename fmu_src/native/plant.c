/*
 * The native plant: plant.py's PlantStepper in C. Linear: x' = A x + B (sat(u) + d),
 * advanced by the exact ZOH of each communication step (design.c's zoh), recomputed when
 * the step size changes; force_model 1: the electromagnetic law of plant.py's em_force,
 * classical RK4 in ceil(h rho(A) / RK4_STEP) substeps. Then the travel stops (projection
 * onto the contact), the delay line and the sensor resolution. Every parameter may be set
 * before initialization ends; the checks are the parameter rules (rules.c).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "design.h"
#include "linalg.h"


static const double *delayed(const ModelState *m)
{
    return m->delay ? m->hist + m->head * NX : m->x;
}

static void outputs(State *s)
{
    const ModelState *m = &s->m;
    const double *xd = delayed(m);
    int j;
    for (j = 0; j < NX; ++j) {
        double y = xd[j] + s->R[VARS[SRC_n.vr[j]].slot], q = m->res[j];
        if (q > 0) y = q * floor(y / q + 0.5);
        s->R[VARS[SRC_x.vr[j]].slot] = m->x[j];
        s->R[VARS[SRC_y.vr[j]].slot] = y;
    }
    s->I[VARS[SRC_at_stop.vr[0]].slot] = m->at_stop;
}

int model_exit_initialization(State *s, char *why, size_t len)
{
    ModelState *m = &s->m;
    char body[500], x[40];
    double wr[NX], wi[NX];
    int delay = (int)source_value(s, &SRC_delay), fm = (int)source_value(s, &SRC_force_model);
    int i, j, k;
    body[0] = '\0';
    check_rules(s, body, sizeof body);
    if (body[0]) {
        snprintf(why, len, "invalid parameter: %s", body);
        return 0;
    }
    for (j = 0; j < NX; ++j) {            /* y = x + n from the first output on (slaves/fmi2.py) */
        double n = s->R[VARS[SRC_n.vr[j]].slot];
        if (!isfinite(n)) {
            snprintf(why, len, "invalid input: %s: the measurement noise must be finite, got %s",
                     VARS[SRC_n.vr[j]].name, number(n, x, sizeof x));
            return 0;
        }
    }
    source_values(s, &SRC_A, m->A);
    source_values(s, &SRC_B, m->B);
    source_values(s, &SRC_x0, m->x);
    source_values(s, &SRC_u_max, m->u_max);
    source_values(s, &SRC_travel, m->travel);
    source_values(s, &SRC_P, m->P);
    source_values(s, &SRC_res, m->res);
    source_values(s, &SRC_gap, m->gap);
    source_values(s, &SRC_F_bias, m->bias);
    source_values(s, &SRC_G, m->G);
    for (i = 0; i < NP; ++i)                           /* rate = P A */
        for (j = 0; j < NX; ++j) {
            double acc = 0.0;
            for (k = 0; k < NX; ++k) acc += m->P[i * NX + k] * m->A[k * NX + j];
            m->rate[i * NX + j] = acc;
        }
    m->delay = delay;
    m->head = 0;
    for (k = 0; k < delay; ++k) memcpy(m->hist + k * NX, m->x, sizeof m->x);
    m->force_model = fm;
    m->rho = 0.0;
    if (fm) {
        if (la_eig(NX, m->A, wr, wi) != LA_OK) {
            snprintf(why, len, "invalid parameter: force_model: the eigenvalues of A could not "
                     "be computed");
            return 0;
        }
        for (k = 0; k < NX; ++k)
            if (hypot(wr[k], wi[k]) > m->rho) m->rho = hypot(wr[k], wi[k]);
    }
    m->at_stop = 0;
    m->have_zoh = 0;
    outputs(s);
    return 1;
}

/* plant.py's em_force */
static double em_force(double g, double u, double gap, double bias)
{
    double e = g / gap, a = u / bias, q = 1.0 - e * e;
    return u + (u + bias * e) * e * (a + 2.0 * e - e * e * e) / (q * q);
}

/* x' of force_model 1 (plant.py's _forces); 0 and the actuator if its gap closed */
static int forces(const ModelState *m, const double *x, const double *u, const double *d,
                  double *dx, int *closed, double *ratio)
{
    double F[NU];
    int i, j, k;
    for (k = 0; k < NU; ++k) {
        double g = 0.0;
        for (j = 0; j < NX; ++j) g += m->G[k * NX + j] * x[j];
        if (!(fabs(g) < m->gap[k])) {
            *closed = k;
            *ratio = g / m->gap[k];
            return 0;
        }
        F[k] = em_force(g, u[k], m->gap[k], m->bias[k]) + d[k];
    }
    for (i = 0; i < NX; ++i) {
        double acc = 0.0;
        for (j = 0; j < NX; ++j) acc += m->A[i * NX + j] * x[j];
        for (k = 0; k < NU; ++k) acc += m->B[i * NU + k] * F[k];
        dx[i] = acc;
    }
    return 1;
}

static int rk4(const ModelState *m, const double *u, const double *d, double h, double *x,
               int *closed, double *ratio)
{
    double k1[NX], k2[NX], k3[NX], k4[NX], t[NX], dt;
    long steps = (long)ceil(h * m->rho / RK4_STEP), n, i;
    if (steps < 1) steps = 1;
    dt = h / (double)steps;
    memcpy(x, m->x, sizeof m->x);
    for (n = 0; n < steps; ++n) {
        if (!forces(m, x, u, d, k1, closed, ratio)) return 0;
        for (i = 0; i < NX; ++i) t[i] = x[i] + 0.5 * dt * k1[i];
        if (!forces(m, t, u, d, k2, closed, ratio)) return 0;
        for (i = 0; i < NX; ++i) t[i] = x[i] + 0.5 * dt * k2[i];
        if (!forces(m, t, u, d, k3, closed, ratio)) return 0;
        for (i = 0; i < NX; ++i) t[i] = x[i] + dt * k3[i];
        if (!forces(m, t, u, d, k4, closed, ratio)) return 0;
        for (i = 0; i < NX; ++i) x[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    return 1;
}

/* Project x onto the stops it is beyond (plant.py's _stop); 1 if it was beyond one. */
static int stop(const ModelState *m, double *x)
{
    double M[2 * NP * NX], e[2 * NP], dx[NX];
    int rows = 0, i, j;
    for (i = 0; i < NP; ++i) {
        double pos = 0.0, rate = 0.0;
        if (!isfinite(m->travel[i])) continue;
        for (j = 0; j < NX; ++j) pos += m->P[i * NX + j] * x[j];
        if (!(fabs(pos) >= m->travel[i])) continue;
        for (j = 0; j < NX; ++j) {
            M[rows * NX + j] = m->P[i * NX + j];
            M[(rows + 1) * NX + j] = m->rate[i * NX + j];
            rate += m->rate[i * NX + j] * x[j];
        }
        e[rows] = copysign(m->travel[i], pos) - pos;
        e[rows + 1] = -rate;
        rows += 2;
    }
    if (!rows) return 0;
    if (la_lstsq(rows, NX, 1, M, e, dx) != LA_OK) {    /* the positions alone */
        double Mp[NP * NX], ep[NP];
        for (i = 0; i < rows / 2; ++i) {
            memcpy(Mp + i * NX, M + 2 * i * NX, sizeof(double) * NX);
            ep[i] = e[2 * i];
        }
        if (la_lstsq(rows / 2, NX, 1, Mp, ep, dx) != LA_OK) return 1;
    }
    for (j = 0; j < NX; ++j) x[j] += dx[j];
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
    for (k = 0; k < NU; ++k) u[k] = fmin(fmax(u[k], -m->u_max[k]), m->u_max[k]);
    if (m->force_model)        /* plant.py: the coil currents i0 (1 +- u/F_bias) cannot reverse */
        for (k = 0; k < NU; ++k) u[k] = fmin(fmax(u[k], -m->bias[k]), m->bias[k]);
    if (m->force_model) {
        int closed = 0;
        double ratio = 0.0;
        char v[40];
        if (!rk4(m, u, d, h, x, &closed, &ratio)) {
            snprintf(why, len, "force_model 1: the air gap of actuator %d closed in "
                     "the step (g/gap = %s): the stage hit the magnet (travel beyond the gap)",
                     closed + 1, number(ratio, v, sizeof v));
            return 0;
        }
    } else {
        if (!m->have_zoh || m->h != h) {
            if (!zoh(NX, NU, m->A, m->B, h, m->Ad, m->Bd)) {
                snprintf(why, len, "the ZOH of a step of %g s could not be computed", h);
                return 0;
            }
            m->h = h;
            m->have_zoh = 1;
        }
        for (i = 0; i < NX; ++i) {             /* [Ad | Bd] [x; u + d], summed as in plant.py */
            double acc = 0.0;
            for (j = 0; j < NX; ++j) acc += m->Ad[i * NX + j] * m->x[j];
            for (k = 0; k < NU; ++k) acc += m->Bd[i * NU + k] * (u[k] + d[k]);
            x[i] = acc;
        }
    }
    for (i = 0; i < NX; ++i)
        if (!isfinite(x[i])) {
            char v[40];
            snprintf(why, len, "the state %s is not finite after the step (%s): the step "
                     "of %g s is too long for this plant, or its input too large",
                     VARS[SRC_x.vr[i]].name, number(x[i], v, sizeof v), h);
            m->have_zoh = 0;
            return 0;
        }
    m->at_stop = stop(m, x);
    if (m->delay) {
        memcpy(m->hist + m->head * NX, m->x, sizeof m->x);
        m->head = (m->head + 1) % m->delay;
    }
    for (i = 0; i < NX; ++i) m->x[i] = x[i];
    outputs(s);
    return 1;
}

int model_restore(State *dst, const State *src, char *why, size_t len)
{
    const ModelState *a = &src->m;
    ModelState *m = &dst->m;
    int j, k;
    for (j = 0; j < NX; ++j)
        if (!isfinite(a->x[j])) {
            snprintf(why, len, "the plant's state %s is not finite", VARS[SRC_x.vr[j]].name);
            return 0;
        }
    if (a->delay != m->delay || (m->delay && (a->head < 0 || a->head >= m->delay)) ||
        (a->at_stop != 0 && a->at_stop != 1)) {
        snprintf(why, len, "the plant's delay line or stop flag does not fit its parameters");
        return 0;
    }
    for (k = 0; k < m->delay * NX; ++k)
        if (!isfinite(a->hist[k])) {
            snprintf(why, len, "the plant's delay line holds a state that is not finite");
            return 0;
        }
    for (j = 0; j < NX; ++j) m->x[j] = a->x[j];
    memcpy(m->hist, a->hist, sizeof(double) * (size_t)(m->delay * NX));
    m->head = a->head;
    m->at_stop = a->at_stop;
    m->have_zoh = 0;                                /* recomputed at the next step */
    outputs(dst);
    return 1;
}
