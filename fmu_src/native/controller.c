/*
 * The native controller: maglev_core/parameters.py's checks, the LQ-PI design
 * of design.c when initialization ends, and law.py's sampled laws (modes 0-3)
 * at the sample instants t0 + j Ts inside fmi2DoStep.
 *
 * Every parameter is read from its variable (model.h's Source tables), so any
 * value may be set before initialization ends, as in the Python flavour. The
 * law is the discrete LTI system of law.py in s = [x_m; xi] and w = [r; y]:
 *   u[k] = Cu s[k] + Du w[k],  s[k+1] = As s[k] + Bs w[k]
 * evaluated as one row per output of M = [[Cu, Du], [As, Bs]], summed in the
 * Python flavour's order. Modes 2 and 3 add their scheduling in sample().
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "design.h"
#include "linalg.h"

#define TS_MIN 1e-9          /* parameters.py's TS_MIN, TS_MAX, MAX_TIME */
#define TS_MAX 1e3
#define MAX_TIME 1e6
#define MAX_SAMPLES 1e6      /* law.py's MAX_SAMPLES: samples one fmi2DoStep may take */

static void write_vector(State *s, const Source *src, const double *v, int n)
{
    int k;
    for (k = 0; k < n; ++k)
        if (src->vr[k] >= 0) s->R[VARS[src->vr[k]].slot] = v[k];
}

static void outputs(State *s)
{
    write_vector(s, &SRC_u, s->m.u, NU);
    write_vector(s, &SRC_xm, s->m.s, NX);
    write_vector(s, &SRC_xi, s->m.s + NX, NP);
}

/* Diagonal entries >= 0 (Q, Q_track) or > 0 (R), and exact symmetry, by the variables' names. */
static int check_weight(const Source *src, const double *M, int strict, char *why, size_t len)
{
    int n = src->rows, a, b;
    char name[64], other[64], x[40], y[40];
    for (a = 0; a < n; ++a) {
        if (src->vr[a * n + a] < 0) continue;
        entry_name(src, a * n + a, name, sizeof name);
        if (strict && !(M[a * n + a] > 0)) {
            snprintf(why, len, "%s: the LQ input weight must be > 0, got %s", name,
                     number(M[a * n + a], x, sizeof x));
            return 0;
        }
        if (!strict && !(M[a * n + a] >= 0)) {
            snprintf(why, len, "%s: an LQ state weight must be >= 0, got %s", name,
                     number(M[a * n + a], x, sizeof x));
            return 0;
        }
    }
    for (a = 0; a < n; ++a)
        for (b = a + 1; b < n; ++b)
            if (M[a * n + b] != M[b * n + a]) {
                entry_name(src, a * n + b, name, sizeof name);
                entry_name(src, b * n + a, other, sizeof other);
                snprintf(why, len, "%s: %s must be symmetric, but %s = %s and %s = %s", name,
                         src->key, name, number(M[a * n + b], x, sizeof x), other,
                         number(M[b * n + a], y, sizeof y));
                return 0;
            }
    return 1;
}

/* The design with the weights Qw (labelled by wsrc); on failure the reason names the variables. */
static int design_of(const double *A, const double *B, const double *Cp, const double *Qw,
                     const Source *wsrc, const double *R, double Ts, int discrete, PIGains *g,
                     char *why, size_t len)
{
    char reason[500];
    if (pi_design(NX, NU, NP, A, B, Cp, Qw, R, Ts, discrete, g, reason, sizeof reason)) return 1;
    if (STRUCTURED)
        snprintf(why, len, "invalid parameter: model (%s, %s, %s) and weights (%s, %s): %s",
                 SRC_A.label, SRC_B.label, SRC_Cp.label, wsrc->label, SRC_R.label, reason);
    else
        snprintf(why, len, "invalid parameter: model (%s, %s) and weights (%s, %s): %s",
                 SRC_A.label, SRC_B.label, wsrc->label, SRC_R.label, reason);
    return 0;
}

int model_exit_initialization(State *s, char *why, size_t len)
{
    ModelState *m = &s->m;
    double A[NX * NX], B[NX * NU], Cp[NP * NX], Q[NS * NS], R[NU * NU], Qt[NS * NS], xm0[NX];
    double Ad[NX * NX], Bd[NX * NU], K_C[NU * NX], K_I[NU * NP], N_x[NX * NP], N_u[NU * NP];
    double TK_C[NU * NX], TK_I[NU * NP], TN_x[NX * NP], TN_u[NU * NP], Tfull[(NU + NS) * (NS + NW)];
    PIGains g, t;
    double Ts, times[2];
    int mode, design, i, j, k;
    char x[40], body[560];
    const char *time_names[2] = {"switch_time", "ramp_time"};

    /* Check the parameters, each by its name (parameters.py's controller_problem) */
    mode = (int)source_value(s, &SRC_mode);
    design = (int)source_value(s, &SRC_design);
    body[0] = '\0';
    if (mode < 0 || mode > 3)
        snprintf(body, sizeof body, "mode: must be one of [0, 1, 2, 3], got %d", mode);
    else if (design != 0 && design != 1)
        snprintf(body, sizeof body, "design: must be 0 (continuous LQ) or 1 (discrete LQ at Ts), "
                 "got %d", design);
    else
        check_finite_parameters(s, body, sizeof body);
    Ts = source_value(s, &SRC_Ts);
    times[0] = source_value(s, &SRC_switch_time);
    times[1] = source_value(s, &SRC_ramp_time);
    if (!body[0] && !(Ts > 0))
        snprintf(body, sizeof body, "Ts: the sample period must be > 0, got %s", number(Ts, x, sizeof x));
    else if (!body[0] && !(Ts >= TS_MIN && Ts <= TS_MAX))
        snprintf(body, sizeof body, "Ts: must lie in [%g, %g] s, got %s", TS_MIN, TS_MAX,
                 number(Ts, x, sizeof x));
    for (k = 0; k < 2 && !body[0]; ++k)
        if (!(times[k] >= 0 && times[k] <= MAX_TIME))
            snprintf(body, sizeof body, "%s: must lie in [0, %g] s, got %s", time_names[k], MAX_TIME,
                     number(times[k], x, sizeof x));
    m->reset_band = source_value(s, &SRC_reset_band);
    if (!body[0] && !(m->reset_band > 0.0 && m->reset_band < 1.0))
        snprintf(body, sizeof body, "reset_band: must lie in (0, 1), got %s",
                 number(m->reset_band, x, sizeof x));
    source_values(s, &SRC_A, A);
    source_values(s, &SRC_B, B);
    source_values(s, &SRC_Cp, Cp);
    source_values(s, &SRC_Q, Q);
    source_values(s, &SRC_R, R);
    source_values(s, &SRC_Q_track, Qt);
    source_values(s, &SRC_xm0, xm0);
    if (!body[0] && check_weight(&SRC_Q, Q, 0, body, sizeof body) &&
        check_weight(&SRC_R, R, 1, body, sizeof body))
        check_weight(&SRC_Q_track, Qt, 0, body, sizeof body);
    if (body[0]) {
        snprintf(why, len, "invalid parameter: %s", body);
        return 0;
    }

    /* Design: the main gains, and mode 2's tracking gains */
    g.K_C = K_C; g.K_I = K_I; g.N_x = N_x; g.N_u = N_u;
    t.K_C = TK_C; t.K_I = TK_I; t.N_x = TN_x; t.N_u = TN_u;
    if (!design_of(A, B, Cp, Q, &SRC_Q, R, Ts, design, &g, why, len)) return 0;
    if (mode == 2 && !design_of(A, B, Cp, Qt, &SRC_Q_track, R, Ts, design, &t, why, len)) return 0;

    /* The law's matrices at Ts */
    if (!zoh(NX, NU, A, B, Ts, Ad, Bd) || !law_matrices(NX, NU, NP, Ad, Bd, Cp, &g, Ts, mode, m->M)) {
        snprintf(why, len, "invalid parameter: Ts: the law's matrices could not be computed");
        return 0;
    }
    memset(m->T, 0, sizeof m->T);
    if (mode == 2) {
        if (!law_matrices(NX, NU, NP, Ad, Bd, Cp, &t, Ts, 0, Tfull)) {
            snprintf(why, len, "invalid parameter: Ts: the law's matrices could not be computed");
            return 0;
        }
        memcpy(m->T, Tfull, sizeof m->T);          /* its first NU rows: [Cu, Du] */
        memcpy(m->KT_I, TK_I, sizeof m->KT_I);
    }
    memcpy(m->KI, K_I, sizeof m->KI);
    memcpy(m->Cp, Cp, sizeof m->Cp);
    m->k_switch = (long long)floor(times[0] / Ts + 0.5);      /* law.py's sample_count */
    m->k_ramp = (long long)floor(times[1] / Ts + 0.5);
    if (m->k_ramp < 1) m->k_ramp = 1;
    m->mode = mode;
    m->Ts = Ts;

    /* The initial state: model at xm0, no integral, no command before the first sample */
    for (j = 0; j < NX; ++j) m->s[j] = xm0[j];
    for (i = 0; i < NP; ++i) {
        double acc = 0.0;
        for (j = 0; j < NX; ++j) acc += Cp[i * NX + j] * xm0[j];
        m->s[NX + i] = 0.0;
        m->r_prev[i] = acc;
    }
    for (k = 0; k < NU; ++k) m->u[k] = 0.0;
    m->step_size = 0.0;
    m->since = -1;
    m->lam = 1.0;
    m->frozen = 0;
    m->t0 = s->t_next;
    m->j = 0;
    m->t_sample = m->t0;
    write_vector(s, &SRC_K_C, K_C, NU * NX);
    write_vector(s, &SRC_K_I, K_I, NU * NP);
    write_vector(s, &SRC_N_x, N_x, NX * NP);
    write_vector(s, &SRC_N_u, N_u, NU * NP);
    outputs(s);
    return 1;
}

/* ---- modes 2 and 3: the scheduling of law.py's _SwitchingLaw ------------------------ */

/* A setpoint change at this sample? (law.py's _track_setpoint) */
static int track_setpoint(ModelState *m, const double *r)
{
    double change = 0.0;
    int i;
    for (i = 0; i < NP; ++i) {
        double d = fabs(r[i] - m->r_prev[i]);
        if (i == 0 || d > change) change = d;
        m->r_prev[i] = r[i];
    }
    if (change > 0.0) {
        m->step_size = change;
        m->since = 0;
        return 1;
    }
    if (m->since >= 0) m->since++;
    return 0;
}

static double blend(const ModelState *m)
{
    if (m->since < 0 || m->since >= m->k_switch + m->k_ramp) return 1.0;
    if (m->since < m->k_switch) return 0.0;
    return (double)(m->since - m->k_switch + 1) / (double)m->k_ramp;
}

/* Keep the integral force K_I(lam) xi as it was (law.py's _bumpless). */
static void bumpless(ModelState *m, double lam)
{
    double old[NU * NP], now[NU * NP], force[NU], xi[NP];
    int k, i;
    for (k = 0; k < NU * NP; ++k) {
        old[k] = (1.0 - m->lam) * m->KT_I[k] + m->lam * m->KI[k];
        now[k] = (1.0 - lam) * m->KT_I[k] + lam * m->KI[k];
    }
    for (k = 0; k < NU; ++k) {
        double acc = 0.0;
        for (i = 0; i < NP; ++i) acc += old[k * NP + i] * m->s[NX + i];
        force[k] = acc;
    }
    if (NU == 1 && NP == 1) {
        xi[0] = force[0] / now[0];
    } else {
        memcpy(xi, force, sizeof(double) * NP);
        if ((NU == NP ? la_solve(NP, 1, now, xi) : la_lstsq(NU, NP, 1, now, force, xi)) != LA_OK)
            return;                                  /* singular blend: keep xi */
    }
    for (i = 0; i < NP; ++i) m->s[NX + i] = xi[i];
}

static void sample(ModelState *m, const double *w)
{
    double z[NS + NW], out[NU + NS];
    int i, j, k, changed = 0;

    if (m->mode >= 2) changed = track_setpoint(m, w);
    if (m->mode == 2) {
        double lam = blend(m);
        if (lam != m->lam) {
            bumpless(m, lam);
            m->lam = lam;
        }
    }
    if (m->mode == 3) {
        if (changed) {
            for (i = 0; i < NP; ++i) m->s[NX + i] = 0.0;
            m->frozen = 1;
        }
        if (m->frozen) {
            double err = 0.0;
            for (i = 0; i < NP; ++i) {
                double acc = 0.0, e;
                for (j = 0; j < NX; ++j) acc += m->Cp[i * NX + j] * w[NP + j];
                e = fabs(acc - w[i]);
                if (i == 0 || e > err) err = e;
            }
            m->frozen = err > m->reset_band * m->step_size;
        }
    }
    for (k = 0; k < NS; ++k) z[k] = m->s[k];
    for (k = 0; k < NW; ++k) z[NS + k] = w[k];
    for (i = 0; i < NU + NS; ++i) {
        const double *row = m->M + i * (NS + NW);
        double acc = 0.0;
        for (k = 0; k < NS + NW; ++k) acc += row[k] * z[k];
        out[i] = acc;
    }
    for (k = 0; k < NU; ++k) m->u[k] = out[k];
    if (m->mode == 2 && m->lam < 1.0) {
        for (i = 0; i < NU; ++i) {
            const double *row = m->T + i * (NS + NW);
            double acc = 0.0;
            for (k = 0; k < NS + NW; ++k) acc += row[k] * z[k];
            m->u[i] = (1.0 - m->lam) * acc + m->lam * out[i];
        }
    }
    for (k = 0; k < NS; ++k) m->s[k] = out[NU + k];
    if (m->mode == 3 && m->frozen)
        for (i = 0; i < NP; ++i) m->s[NX + i] = 0.0;
}

int model_do_step(State *s, double t, double h, char *why, size_t len)
{
    ModelState *m = &s->m;
    double w[NW], end = t + h - 1e-6 * m->Ts;
    int k;

    if (!read_inputs(s, &SRC_r, w, why, len) || !read_inputs(s, &SRC_y, w + NP, why, len))
        return 0;
    if (m->t_sample < end && (end - m->t_sample) / m->Ts > MAX_SAMPLES) {
        snprintf(why, len, "fmi2DoStep: a step of %g s needs %.0f samples at Ts = %g s, more than "
                 "the bound of %g per step: use shorter communication steps", h,
                 ceil((end - m->t_sample) / m->Ts), m->Ts, MAX_SAMPLES);
        return 0;
    }
    while (m->t_sample < end) {                        /* the samples in [t, t + h) */
        sample(m, w);
        m->j++;
        m->t_sample = m->t0 + (double)m->j * m->Ts;
    }
    for (k = 0; k < NU; ++k)
        if (!isfinite(m->u[k])) {
            char x[40];
            snprintf(why, len, "fmi2DoStep: the command %s is not finite (%s): the inputs are too "
                     "large for this design", VARS[SRC_u.vr[k]].name, number(m->u[k], x, sizeof x));
            return 0;
        }
    outputs(s);
    return 1;
}

int model_restore(State *dst, const State *src, char *why, size_t len)
{
    const ModelState *a = &src->m;
    ModelState *m = &dst->m;
    int k, ok = isfinite(a->t0) && isfinite(a->step_size) && a->step_size >= 0.0 &&
                a->lam >= 0.0 && a->lam <= 1.0 && a->since >= -1 && a->j >= 0 &&
                a->j <= 9007199254740992LL && (a->frozen == 0 || a->frozen == 1) && a->mode == m->mode;
    for (k = 0; ok && k < NS; ++k) ok = isfinite(a->s[k]);
    for (k = 0; ok && k < NU; ++k) ok = isfinite(a->u[k]);
    for (k = 0; ok && k < NP; ++k) ok = isfinite(a->r_prev[k]);
    if (!ok) {
        snprintf(why, len, "the controller's state (x_m, xi, u, sample clock, mode 2/3 fields) "
                 "is out of range or does not fit its parameters");
        return 0;
    }
    memcpy(m->s, a->s, sizeof m->s);
    memcpy(m->u, a->u, sizeof m->u);
    memcpy(m->r_prev, a->r_prev, sizeof m->r_prev);
    m->step_size = a->step_size;
    m->lam = a->lam;
    m->since = a->since;
    m->frozen = a->frozen;
    m->t0 = a->t0;
    m->j = a->j;
    m->t_sample = m->t0 + (double)m->j * m->Ts;       /* from the clock, never taken as given */
    outputs(dst);
    return 1;
}
