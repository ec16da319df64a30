/*
 * The native controller: the parameter rules (rules.c), the LQ-PI design
 * of design.c when initialization ends, and law.py's sampled laws (modes 0-3)
 * at the sample instants t0 + j Ts inside a communication step (model_do_step).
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

static int all_finite(const double *v, int n)
{
    int k;
    for (k = 0; k < n; ++k)
        if (!isfinite(v[k])) return 0;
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

/* The reference governor's model (law.py's governor_rows): Am = Ad - Bd K_C, Bd F, the
 * horizon N (rho(Am)^N <= GOVERNOR_DECAY, at most GOVERNOR_MAX) and the steady state
 * Ginf = F - K_C (I - Am)^-1 Bd F. F is Um's setpoint block. */
static int governor(ModelState *m, const double *Ad, const double *K_C, char *why, size_t len)
{
    double wr[NX], wi[NX], IA[NX * NX], X[NX * NP], rho = 0.0;
    int i, j, k;
    for (k = 0; k < NU; ++k)
        for (i = 0; i < NP; ++i) m->F[k * NP + i] = m->Um[k * (NS + NW) + NS + i];
    memcpy(m->KC, K_C, sizeof m->KC);
    for (i = 0; i < NX; ++i) {
        for (j = 0; j < NX; ++j) {
            double acc = 0.0;
            for (k = 0; k < NU; ++k) acc += m->Bd[i * NU + k] * K_C[k * NX + j];
            m->Am[i * NX + j] = Ad[i * NX + j] - acc;
            IA[i * NX + j] = (i == j ? 1.0 : 0.0) - m->Am[i * NX + j];
        }
        for (j = 0; j < NP; ++j) {
            double acc = 0.0;
            for (k = 0; k < NU; ++k) acc += m->Bd[i * NU + k] * m->F[k * NP + j];
            m->BdF[i * NP + j] = X[i * NP + j] = acc;
        }
    }
    if (la_eig(NX, m->Am, wr, wi) != LA_OK || la_solve(NX, NP, IA, X) != LA_OK) {
        snprintf(why, len, "invalid parameter: u_max: the reference governor's model could not "
                 "be computed");
        return 0;
    }
    for (k = 0; k < NX; ++k)
        if (hypot(wr[k], wi[k]) > rho) rho = hypot(wr[k], wi[k]);
    if (rho >= 1.0) m->gov_n = GOVERNOR_MAX;
    else if (rho > 0.0) m->gov_n = (long)ceil(log(GOVERNOR_DECAY) / log(rho));
    else m->gov_n = 1;
    if (m->gov_n < 1) m->gov_n = 1;
    if (m->gov_n > GOVERNOR_MAX) m->gov_n = GOVERNOR_MAX;
    for (k = 0; k < NU; ++k)                           /* Ginf = F - K_C (I - Am)^-1 Bd F */
        for (i = 0; i < NP; ++i) {
            double acc = 0.0;
            for (j = 0; j < NX; ++j) acc += K_C[k * NX + j] * X[j * NP + i];
            m->Ginf[k * NP + i] = m->F[k * NP + i] - acc;
        }
    for (k = 0; k < NP; ++k)                           /* Yinf = Cp (I - Am)^-1 Bd F */
        for (i = 0; i < NP; ++i) {
            double acc = 0.0;
            for (j = 0; j < NX; ++j) acc += m->Cp[k * NX + j] * X[j * NP + i];
            m->Yinf[k * NP + i] = acc;
        }
    return 1;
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
    char body[560];

    /* Check the parameters against the rules (interface/rules.py, generated into model.h) */
    if (!check_rules(s, body, sizeof body)) {
        snprintf(why, len, "invalid parameter: %s", body);
        return 0;
    }
    mode = (int)source_value(s, &SRC_mode);
    design = (int)source_value(s, &SRC_design);
    Ts = source_value(s, &SRC_Ts);
    times[0] = source_value(s, &SRC_switch_time);
    times[1] = source_value(s, &SRC_ramp_time);
    m->reset_band = source_value(s, &SRC_reset_band);
    source_values(s, &SRC_A, A);
    source_values(s, &SRC_B, B);
    source_values(s, &SRC_Cp, Cp);
    source_values(s, &SRC_Q, Q);
    source_values(s, &SRC_R, R);
    source_values(s, &SRC_Q_track, Qt);
    source_values(s, &SRC_xm0, xm0);

    /* Design: the main gains, and mode 2's tracking gains */
    g.K_C = K_C; g.K_I = K_I; g.N_x = N_x; g.N_u = N_u;
    t.K_C = TK_C; t.K_I = TK_I; t.N_x = TN_x; t.N_u = TN_u;
    if (!design_of(A, B, Cp, Q, &SRC_Q, R, Ts, design, &g, why, len)) return 0;
    if (mode == 2 && !design_of(A, B, Cp, Qt, &SRC_Q_track, R, Ts, design, &t, why, len)) return 0;

    /* The law's matrices at Ts */
    if (!zoh(NX, NU, A, B, Ts, Ad, Bd) || !law_matrices(NX, NU, NP, Ad, Bd, Cp, &g, Ts, mode, m->M)
        || !all_finite(m->M, (NU + NS) * (NS + NW))) {
        snprintf(why, len, "invalid parameter: Ts: the law's matrices are not finite at this "
                 "sample period (the model's ZOH at Ts overflows)");
        return 0;
    }
    memset(m->T, 0, sizeof m->T);
    if (mode == 2) {
        if (!law_matrices(NX, NU, NP, Ad, Bd, Cp, &t, Ts, 0, Tfull) ||
            !all_finite(Tfull, (NU + NS) * (NS + NW))) {
            snprintf(why, len, "invalid parameter: Ts: the law's matrices are not finite at this "
                     "sample period (the model's ZOH at Ts overflows)");
            return 0;
        }
        memcpy(m->T, Tfull, sizeof m->T);          /* its first NU rows: [Cu, Du] */
        memcpy(m->KT_I, TK_I, sizeof m->KT_I);
    }
    memcpy(m->KI, K_I, sizeof m->KI);
    memcpy(m->Cp, Cp, sizeof m->Cp);
    /* the saturation (law.py's _limit): u_m = [-K_C, 0 | F, 0] [s; w] with F = N_u + K_C N_x */
    memset(m->Um, 0, sizeof m->Um);
    for (k = 0; k < NU; ++k) {
        for (j = 0; j < NX; ++j) m->Um[k * (NS + NW) + j] = -K_C[k * NX + j];
        for (i = 0; i < NP; ++i) {
            double f = N_u[k * NP + i];
            for (j = 0; j < NX; ++j) f += K_C[k * NX + j] * N_x[j * NP + i];
            m->Um[k * (NS + NW) + NS + i] = f;
        }
    }
    memcpy(m->Bd, Bd, sizeof m->Bd);
    limit_values(s, &SRC_u_max, m->u_max);           /* 0 or INF: none, as INFINITY */
    limit_values(s, &SRC_travel, m->travel);
    limit_values(s, &SRC_du_max, m->du_step);
    m->limited = 0;
    for (k = 0; k < NU; ++k) {
        m->du_step[k] *= Ts;
        if (isfinite(m->u_max[k]) || isfinite(m->du_step[k])) m->limited = 1;
    }
    for (k = 0; k < NP; ++k)
        if (isfinite(m->travel[k])) m->limited = 1;
    m->anti_windup = (int)source_value(s, &SRC_anti_windup);
    if (m->limited && !governor(m, Ad, K_C, why, len)) return 0;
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
        m->r_gov[i] = acc;
    }
    for (k = 0; k < NU; ++k) m->u[k] = m->um[k] = 0.0;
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

/* v within +-u_max and within step of prev (law.py's _clip). */
static double clip(double v, double u_max, double prev, double step)
{
    return fmin(fmin(fmax(fmax(v, -u_max), prev - step), u_max), prev + step);
}

/* The limits of a sample (law.py's _limit): the model driven by its own command limited to
 * u_max and to du_max Ts from its last one, the command limited the same way from uprev
 * (the last command), and conditional integration while a command is limited. */
static void limit(ModelState *m, const double *z, double *u, const double *uprev, double *s_next,
                  const double *ki)
{
    double dm[NU], dxi[NP], sat[NU];
    int i, j, k, any = 0, clipped = 0;
    for (k = 0; k < NU; ++k) {
        const double *row = m->Um + k * (NS + NW);
        double acc = 0.0, lim;
        for (i = 0; i < NS + NW; ++i) acc += row[i] * z[i];
        lim = clip(acc, m->u_max[k], m->um[k], m->du_step[k]);
        dm[k] = lim - acc;
        m->um[k] = lim;
        if (dm[k] != 0.0) any = 1;
    }
    if (any)
        for (j = 0; j < NX; ++j) {
            double acc = s_next[j];
            for (k = 0; k < NU; ++k) acc += m->Bd[j * NU + k] * dm[k];
            s_next[j] = acc;
        }
    for (k = 0; k < NU; ++k) {
        sat[k] = clip(u[k], m->u_max[k], uprev[k], m->du_step[k]);
        if (sat[k] != u[k]) clipped = 1;
    }
    if (m->anti_windup && clipped) {
        for (i = 0; i < NP; ++i) dxi[i] = s_next[NX + i] - m->s[NX + i];
        for (k = 0; k < NU; ++k) {
            double du = 0.0;
            for (i = 0; i < NP; ++i) du -= ki[k * NP + i] * dxi[i];
            if ((u[k] > sat[k] && du > 0.0) || (u[k] < sat[k] && du < 0.0)) {
                for (i = 0; i < NP; ++i) s_next[NX + i] = m->s[NX + i];
                break;
            }
        }
    }
    for (k = 0; k < NU; ++k) u[k] = sat[k];
}

/* The tightest lam in [0, 1] of one predicted command u_m = a + lam b (law.py's _govern). */
static double bound(double lam, double a, double b, double mx)
{
    if (b > 0.0 && a + b > mx) return fmin(lam, (mx - a) / b);
    if (b < 0.0 && a + b < -mx) return fmin(lam, (-mx - a) / b);
    return lam;
}

/* The reference model's governed setpoint (law.py's _govern): the largest step toward r
 * such that, with r_m held, the model's own command stays within u_max and its tracked
 * outputs within the travel at each of the
 * next gov_n samples and in its steady state; wm = [r_m; y]. The predictions run forward
 * from x_m (a: with r_gov, b: the response to r - r_gov) instead of law.py's stored rows. */
static void govern(ModelState *m, const double *w, double *wm)
{
    double d[NP], xa[NX], xb[NX], ta[NX], tb[NX], pa[NU], pb[NU], lam = 1.0;
    long n;
    int i, j, k, any = 0;
    for (i = 0; i < NP; ++i) {
        d[i] = w[i] - m->r_gov[i];
        if (d[i] != 0.0) any = 1;
    }
    if (any) {
        for (j = 0; j < NX; ++j) {
            xa[j] = m->s[j];
            xb[j] = 0.0;
        }
        for (n = 0; n <= m->gov_n; ++n) {
            for (k = 0; k < NU; ++k) {
                double a = 0.0, b = 0.0;
                if (n < m->gov_n) {
                    for (j = 0; j < NX; ++j) {
                        a -= m->KC[k * NX + j] * xa[j];
                        b -= m->KC[k * NX + j] * xb[j];
                    }
                    for (i = 0; i < NP; ++i) {
                        a += m->F[k * NP + i] * m->r_gov[i];
                        b += m->F[k * NP + i] * d[i];
                    }
                    /* its change from the sample before (n = 0: from the last command) */
                    lam = bound(lam, a - (n ? pa[k] : m->um[k]), b - (n ? pb[k] : 0.0),
                                m->du_step[k]);
                    pa[k] = a;
                    pb[k] = b;
                } else {                               /* the steady state */
                    for (i = 0; i < NP; ++i) {
                        a += m->Ginf[k * NP + i] * m->r_gov[i];
                        b += m->Ginf[k * NP + i] * d[i];
                    }
                }
                lam = bound(lam, a, b, m->u_max[k]);
            }
            for (i = 0; i < NP; ++i) {                 /* the model's tracked outputs */
                double a = 0.0, b = 0.0;
                if (!isfinite(m->travel[i])) continue;
                if (n < m->gov_n) {
                    for (j = 0; j < NX; ++j) {
                        a += m->Cp[i * NX + j] * xa[j];
                        b += m->Cp[i * NX + j] * xb[j];
                    }
                } else {
                    for (j = 0; j < NP; ++j) {
                        a += m->Yinf[i * NP + j] * m->r_gov[j];
                        b += m->Yinf[i * NP + j] * d[j];
                    }
                }
                lam = bound(lam, a, b, m->travel[i]);
            }
            if (n + 1 >= m->gov_n) continue;
            for (j = 0; j < NX; ++j) {
                double sa = 0.0, sb = 0.0;
                for (k = 0; k < NX; ++k) {
                    sa += m->Am[j * NX + k] * xa[k];
                    sb += m->Am[j * NX + k] * xb[k];
                }
                for (i = 0; i < NP; ++i) {
                    sa += m->BdF[j * NP + i] * m->r_gov[i];
                    sb += m->BdF[j * NP + i] * d[i];
                }
                ta[j] = sa;
                tb[j] = sb;
            }
            memcpy(xa, ta, sizeof xa);
            memcpy(xb, tb, sizeof xb);
        }
        if (lam < 0.0) lam = 0.0;
        for (i = 0; i < NP; ++i) m->r_gov[i] = lam == 1.0 ? w[i] : m->r_gov[i] + lam * d[i];
    }
    for (i = 0; i < NP; ++i) wm[i] = m->r_gov[i];
    for (k = 0; k < NX; ++k) wm[NP + k] = w[NP + k];
}

static void law_rows(const double *M, int first, int count, const double *z, double *out)
{
    int i, k;
    for (i = first; i < first + count; ++i) {
        const double *row = M + i * (NS + NW);
        double acc = 0.0;
        for (k = 0; k < NS + NW; ++k) acc += row[k] * z[k];
        out[i] = acc;
    }
}

static void sample(ModelState *m, const double *w)
{
    double z[NS + NW], zm[NS + NW], wm[NW], out[NU + NS], uprev[NU];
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
    memcpy(uprev, m->u, sizeof uprev);               /* the last command: the slew limit's base */
    for (k = 0; k < NS; ++k) z[k] = zm[k] = m->s[k];
    for (k = 0; k < NW; ++k) z[NS + k] = w[k];
    if (m->limited) {                    /* law.py's _linear: the model on the governed setpoint */
        govern(m, w, wm);
        for (k = 0; k < NW; ++k) zm[NS + k] = wm[k];
        if (m->mode == 1) memcpy(z, zm, sizeof z);
    }
    law_rows(m->M, 0, NU + NS, z, out);
    if (m->limited && m->mode != 1) law_rows(m->M, NU, NX, zm, out);
    for (k = 0; k < NU; ++k) m->u[k] = out[k];
    if (m->mode == 2 && m->lam < 1.0) {
        for (i = 0; i < NU; ++i) {
            const double *row = m->T + i * (NS + NW);
            double acc = 0.0;
            for (k = 0; k < NS + NW; ++k) acc += row[k] * z[k];
            m->u[i] = (1.0 - m->lam) * acc + m->lam * out[i];
        }
    }
    if (m->limited) {
        double ki[NU * NP];
        for (k = 0; k < NU * NP; ++k)
            ki[k] = m->mode == 2 ? (1.0 - m->lam) * m->KT_I[k] + m->lam * m->KI[k] : m->KI[k];
        limit(m, zm, m->u, uprev, out + NU, ki);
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
        snprintf(why, len, "a step of %g s needs %.0f samples at Ts = %g s, more than "
                 "the bound of %g per step: use shorter communication steps", h,
                 ceil((end - m->t_sample) / m->Ts), m->Ts, MAX_SAMPLES);
        return 0;
    }
    if (m->t_sample < end) {
        /* what a sample changes, kept to restore on a refusal (slaves/fmi2.py: law.snapshot) */
        double s0[NS], u0[NU], um0[NU], rg0[NP], rp0[NP], step_size = m->step_size, lam = m->lam,
               t_sample = m->t_sample;
        long long since = m->since, j = m->j;
        int frozen = m->frozen;
        memcpy(s0, m->s, sizeof s0);
        memcpy(u0, m->u, sizeof u0);
        memcpy(um0, m->um, sizeof um0);
        memcpy(rg0, m->r_gov, sizeof rg0);
        memcpy(rp0, m->r_prev, sizeof rp0);
        while (m->t_sample < end) {                    /* the samples in [t, t + h) */
            sample(m, w);
            m->j++;
            m->t_sample = m->t0 + (double)m->j * m->Ts;
        }
        for (k = 0; k < NU; ++k)
            if (!isfinite(m->u[k])) {
                char x[40];
                snprintf(why, len, "the command %s is not finite (%s): the inputs are "
                         "too large for this design", VARS[SRC_u.vr[k]].name,
                         number(m->u[k], x, sizeof x));
                /* refused, and nothing of the step kept: the state is the one before it */
                memcpy(m->s, s0, sizeof s0);
                memcpy(m->u, u0, sizeof u0);
                memcpy(m->um, um0, sizeof um0);
                memcpy(m->r_gov, rg0, sizeof rg0);
                memcpy(m->r_prev, rp0, sizeof rp0);
                m->step_size = step_size;
                m->lam = lam;
                m->t_sample = t_sample;
                m->since = since;
                m->j = j;
                m->frozen = frozen;
                return 0;
            }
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
    for (k = 0; ok && k < NU; ++k) ok = isfinite(a->u[k]) && isfinite(a->um[k]);
    for (k = 0; ok && k < NP; ++k) ok = isfinite(a->r_prev[k]) && isfinite(a->r_gov[k]);
    if (!ok) {
        snprintf(why, len, "the controller's state (x_m, xi, u, sample clock, mode 2/3 fields) "
                 "is out of range or does not fit its parameters");
        return 0;
    }
    memcpy(m->s, a->s, sizeof m->s);
    memcpy(m->u, a->u, sizeof m->u);
    memcpy(m->um, a->um, sizeof m->um);
    memcpy(m->r_prev, a->r_prev, sizeof m->r_prev);
    memcpy(m->r_gov, a->r_gov, sizeof m->r_gov);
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
