/*
 * The native plant: plant.py's PlantStepper in C. Linear: x' = A x + B (sat(u) + d),
 * advanced by the exact ZOH of each communication step (design.c's zoh), recomputed when
 * the step size changes; force_model 1: the electromagnetic law of plant.py's em_force,
 * classical RK4 in ceil(h rho(A) / RK4_STEP) substeps, the stops acting on every stage point.
 * Then the travel stops (the state put on the contact, plant.py's contact()), the delay line
 * and the sensor resolution. Every parameter may be set
 * before initialization ends; the checks are the parameter rules (rules.c).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "design.h"
#include "linalg.h"


static int exceeds_any(const ModelState *m, const double *x);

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
    limit_values(s, &SRC_u_max, m->u_max);           /* 0 or INF: none, as INFINITY */
    limit_values(s, &SRC_travel, m->travel);
    source_values(s, &SRC_P, m->P);
    source_values(s, &SRC_res, m->res);
    source_values(s, &SRC_gap, m->gap);
    source_values(s, &SRC_F_bias, m->bias);
    source_values(s, &SRC_G, m->G);
    for (i = 0; i < NSTOP; ++i)                           /* rate = P A */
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
    m->at_stop = exceeds_any(m, m->x);      /* a start on a stop (rules.c: not beyond one) */
    m->have_zoh = 0;
    outputs(s);
    return 1;
}

/* The travel stops: plant.py's contact(), operation for operation. */

/* row . x over the nonzero coefficients, left to right (plant.py's _dot) */
static double dot_nz(int n, const double *row, int stride, const double *x)
{
    double acc = 0.0;
    int j;
    for (j = 0; j < n; ++j)
        if (row[j * stride] != 0.0) acc += row[j * stride] * x[j];
    return acc;
}

/* a z = b for the k x k matrix a (overwritten; z holds b on entry): Gaussian elimination with
 * partial pivoting (plant.py's _solve); 0 if a pivot is at most k eps max|a| */
static int solve_small(int k, double *a, double *z)
{
    double big = 0.0, tol, t;
    int c, i, j, p;
    for (i = 0; i < k * k; ++i)
        if (fabs(a[i]) > big) big = fabs(a[i]);
    tol = k * 2.220446049250313e-16 * big;
    for (c = 0; c < k; ++c) {
        p = c;
        for (i = c + 1; i < k; ++i)
            if (fabs(a[i * k + c]) > fabs(a[p * k + c])) p = i;
        if (!(fabs(a[p * k + c]) > tol)) return 0;
        for (j = 0; j < k; ++j) {
            t = a[c * k + j]; a[c * k + j] = a[p * k + j]; a[p * k + j] = t;
        }
        t = z[c]; z[c] = z[p]; z[p] = t;
        for (i = c + 1; i < k; ++i) {
            double f = a[i * k + c] / a[c * k + c];
            if (f != 0.0) {
                for (j = c + 1; j < k; ++j) a[i * k + j] -= f * a[c * k + j];
                z[i] -= f * z[c];
            }
        }
    }
    for (i = k - 1; i >= 0; --i) {
        double acc = z[i];
        for (j = i + 1; j < k; ++j) acc -= a[i * k + j] * z[j];
        z[i] = acc / a[i * k + i];
    }
    return 1;
}

/* out = x with row . out = target for each of the nrows rows (nrows x NX), changing only the
 * free columns where a row is nonzero, by their least change (plant.py's _meet); 0 if the
 * rows cannot all be met there */
static int meet(int nrows, const double *rows, const double *targets, const double *x,
                const int *freecol, double *out)
{
    double A[NX * NX], b[NX], z[NX], G[NX * NX], y[NX], z0[NX], fixed[NX];
    int cols[NX], in[NX], nc = 0, i, j, k;
    for (j = 0; j < NX; ++j) {
        in[j] = 0;
        if (!freecol[j]) continue;
        for (i = 0; i < nrows; ++i)
            if (rows[i * NX + j] != 0.0) in[j] = 1;
        if (in[j]) cols[nc++] = j;
    }
    if (nc < nrows) return 0;
    for (i = 0; i < nrows; ++i) {
        for (j = 0; j < NX; ++j) fixed[j] = in[j] ? 0.0 : rows[i * NX + j];
        b[i] = targets[i] - dot_nz(NX, fixed, 1, x);
        for (k = 0; k < nc; ++k) A[i * nc + k] = rows[i * NX + cols[k]];
    }
    if (nc == nrows) {
        memcpy(z, b, sizeof(double) * (size_t)nrows);
        if (!solve_small(nrows, A, z)) return 0;
    } else {
        for (k = 0; k < nc; ++k) z0[k] = x[cols[k]];
        for (i = 0; i < nrows; ++i) {
            for (j = 0; j < nrows; ++j) G[i * nrows + j] = dot_nz(nc, A + i * nc, 1, A + j * nc);
            y[i] = b[i] - dot_nz(nc, A + i * nc, 1, z0);
        }
        if (!solve_small(nrows, G, y)) return 0;
        for (k = 0; k < nc; ++k) z[k] = z0[k] + dot_nz(nrows, A + k, nc, y);
    }
    memcpy(out, x, sizeof(double) * NX);
    for (k = 0; k < nc; ++k) out[cols[k]] = z[k];
    return 1;
}

/* result = state with as many of the rows met as can be, in their order (contact's greedy) */
static void greedy(int n, const double *rows, const double *targets, const double *state,
                   const int *freecol, double *result)
{
    double kr[NSTOP * NX], kt[NSTOP], trial[NX];
    int nk = 0, i;
    memcpy(result, state, sizeof(double) * NX);
    for (i = 0; i < n; ++i) {
        memcpy(kr + nk * NX, rows + i * NX, sizeof(double) * NX);
        kt[nk] = targets[i];
        if (meet(nk + 1, kr, kt, state, freecol, trial)) {
            ++nk;
            memcpy(result, trial, sizeof(double) * NX);
        }
    }
}

/* Is any stopped output at or beyond its stop (plant.py's compiled exceeds)? */
static int exceeds_any(const ModelState *m, const double *x)
{
    int i;
    for (i = 0; i < NSTOP; ++i)
        if (isfinite(m->travel[i]) && fabs(dot_nz(NX, m->P + i * NX, 1, x)) >= m->travel[i])
            return 1;
    return 0;
}

/* Put x on the contact with the stops it is at or beyond (plant.py's PlantStepper._stop and
 * contact: the positions first, each unit row's component set from its target, then the
 * rates on the columns the positions left free); 1 if it was at or beyond one. */
static int stop(const ModelState *m, double *x)
{
    double rows[NSTOP * NX], rates[NSTOP * NX], targets[NSTOP], zeros[NSTOP], placed[NX];
    int freecol[NX], na = 0, i, j;
    for (i = 0; i < NSTOP; ++i) {
        double pos;
        if (!isfinite(m->travel[i])) continue;
        pos = dot_nz(NX, m->P + i * NX, 1, x);
        if (!(fabs(pos) >= m->travel[i])) continue;
        memcpy(rows + na * NX, m->P + i * NX, sizeof(double) * NX);
        memcpy(rates + na * NX, m->rate + i * NX, sizeof(double) * NX);
        targets[na] = copysign(m->travel[i], pos);
        zeros[na] = 0.0;
        ++na;
    }
    if (!na) return 0;
    for (j = 0; j < NX; ++j) freecol[j] = 1;
    greedy(na, rows, targets, x, freecol, placed);
    for (i = 0; i < na; ++i)
        for (j = 0; j < NX; ++j)
            if (rows[i * NX + j] != 0.0) freecol[j] = 0;
    greedy(na, rates, zeros, placed, freecol, x);
    return 1;
}

/* the index of the first component of x that is not finite, or -1 */
static int not_finite(const double *x)
{
    int j;
    for (j = 0; j < NX; ++j)
        if (!isfinite(x[j])) return j;
    return -1;
}

/* plant.py's em_force */
static double em_force(double g, double u, double gap, double bias)
{
    double e = g / gap, a = u / bias, q = 1.0 - e * e;
    return u + (u + bias * e) * e * (a + 2.0 * e - e * e * e) / (q * q);
}

/* x' of force_model 1 (plant.py's _rk4_source): 1; 0 and the actuator if its gap closed; -1
 * and the component if x is not finite */
static int forces(const ModelState *m, const double *x, const double *u, const double *d,
                  double *dx, int *closed, double *ratio)
{
    double F[NU];
    int i, j, k;
    for (k = 0; k < NU; ++k) {
        double g = 0.0;
        for (j = 0; j < NX; ++j) g += m->G[k * NX + j] * x[j];
        if (!(fabs(g) < m->gap[k])) {      /* plant.py's _closed: an overflow is no closed gap */
            int bad = not_finite(x);
            *closed = bad >= 0 ? bad : k;
            *ratio = g / m->gap[k];
            return bad >= 0 ? -1 : 0;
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

/* A stage point or a substep's end at or beyond a stop put on the contact (plant.py's
 * _stop_list): -1 and the component in *bad if it is not finite, else whether it was. */
static int contact_point(const ModelState *m, double *x, int *bad)
{
    int j = not_finite(x);
    if (j >= 0) {
        *bad = j;
        return -1;
    }
    return stop(m, x);
}

/* force_model 1 over a step (plant.py's _rk4_source): 1, 0 if a gap closed (the actuator and
 * g/gap in closed, ratio), -1 if a state was not finite where a stop was to act (its index
 * in closed); *hit: the last substep ended at a stop. The stops act on every stage point and
 * every substep's end, so the stage meets a stop before its gap closes. */
static int rk4(const ModelState *m, const double *u, const double *d, double h, double *x,
               int *closed, double *ratio, int *hit)
{
    double k1[NX], k2[NX], k3[NX], k4[NX], t[NX], dt;
    long steps = (long)ceil(h * m->rho / RK4_STEP), n, i;
    int stops = 0, ok;
    for (i = 0; i < NSTOP; ++i)
        if (isfinite(m->travel[i])) stops = 1;
    if (steps < 1) steps = 1;
    dt = h / (double)steps;
    memcpy(x, m->x, sizeof m->x);
    *hit = 0;
#define FAIL(ok) { if (ok < 0) memcpy(x, t, sizeof t); return ok; }
#define AT_STOP(z) if (stops && exceeds_any(m, z) && contact_point(m, z, closed) < 0) { \
        memcpy(x, z, sizeof t); return -1; }
    for (n = 0; n < steps; ++n) {
        memcpy(t, x, sizeof t);
        AT_STOP(t);
        if ((ok = forces(m, t, u, d, k1, closed, ratio)) <= 0) FAIL(ok);
        for (i = 0; i < NX; ++i) t[i] = x[i] + 0.5 * dt * k1[i];
        AT_STOP(t);
        if ((ok = forces(m, t, u, d, k2, closed, ratio)) <= 0) FAIL(ok);
        for (i = 0; i < NX; ++i) t[i] = x[i] + 0.5 * dt * k2[i];
        AT_STOP(t);
        if ((ok = forces(m, t, u, d, k3, closed, ratio)) <= 0) FAIL(ok);
        for (i = 0; i < NX; ++i) t[i] = x[i] + dt * k3[i];
        AT_STOP(t);
        if ((ok = forces(m, t, u, d, k4, closed, ratio)) <= 0) FAIL(ok);
        for (i = 0; i < NX; ++i) x[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        *hit = 0;
        if (stops && exceeds_any(m, x)) {
            if (contact_point(m, x, closed) < 0) return -1;
            *hit = 1;
        }
    }
#undef AT_STOP
#undef FAIL
    return 1;
}

int model_do_step(State *s, double t, double h, char *why, size_t len)
{
    ModelState *m = &s->m;
    double u[NU], d[NU], n[NX], x[NX];
    int i, j, k, at_stop = 0;
    (void)t;
    if (!read_inputs(s, &SRC_u, u, why, len) || !read_inputs(s, &SRC_d, d, why, len) ||
        !read_inputs(s, &SRC_n, n, why, len))
        return 0;
    for (k = 0; k < NU; ++k) u[k] = fmin(fmax(u[k], -m->u_max[k]), m->u_max[k]);
    if (m->force_model)        /* plant.py: the coil currents i0 (1 +- u/F_bias) cannot reverse */
        for (k = 0; k < NU; ++k) u[k] = fmin(fmax(u[k], -m->bias[k]), m->bias[k]);
    if (m->force_model) {
        int closed = 0, hit = 0, ok;
        double ratio = 0.0;
        char v[40];
        ok = rk4(m, u, d, h, x, &closed, &ratio, &hit);
        if (ok == 0) {
            snprintf(why, len, "force_model 1: the air gap of actuator %d closed in "
                     "the step (g/gap = %s): the stage hit the magnet (travel beyond the gap)",
                     closed + 1, number(ratio, v, sizeof v));
            return 0;
        }
        at_stop = hit;                   /* ok < 0: x is a point that is not finite, refused below */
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
    if (!m->force_model) at_stop = stop(m, x);   /* force_model 1: inside the step (rk4) */
    m->at_stop = at_stop;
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
