/*
 * MultiscaleControllerNative: the sampled laws of maglev_core/law.py (modes 0-3)
 * in C, with the LQ design done at build time (design.h: K_C, K_I, the
 * feedforward F = N_u + K_C N_x, and mode 2's tracking design).
 *
 * Run-time parameters: mode, Ts (the reference model's ZOH is recomputed),
 * xm0_pos, xm0_vel, switch_time, ramp_time, reset_band. The design inputs
 * (design, q_pos, q_vel, q_int, r_u, q_int_track, a11 ... b2) are fixed at
 * build time: a different value is refused when initialization ends.
 *
 * In the state s = [xm_pos, xm_vel, xi] and the sample w = [r, y_pos, y_vel]:
 *   u[k] = Cu s[k] + Du w[k],  s[k+1] = As s[k] + Bs w[k]
 * with one row per output of [[Cu, Du], [As, Bs]] (see law.py).
 */
#include <math.h>
#include <stdio.h>

#include "native.h"

static const struct { const char *name; int slot; double value; } DESIGNED[] = DESIGN_INPUTS;

static void outputs(State *s)
{
    s->R[R_u] = s->m.u;
    s->R[R_xm_pos] = s->m.s[0];
    s->R[R_xm_vel] = s->m.s[1];
    s->R[R_xi] = s->m.s[2];
}

static double dot6(const double row[6], const double z[6])
{
    double acc = 0.0;
    int i;
    for (i = 0; i < 6; ++i) acc += row[i] * z[i];
    return acc;
}

int model_exit_initialization(State *s, char *why, size_t len)
{
    double *R = s->R, Ts = R[R_Ts], Ad[2][2], Bd[2];
    const double A[2][2] = DESIGN_A, B[2] = DESIGN_B, KC[2] = DESIGN_K_C, KT[2] = DESIGN_KT_C;
    ModelState *m = &s->m;
    int mode = s->I[I_mode], i;
    size_t k;

    /* Check: the mode, the run-time parameters, the build-time design inputs */
    if (s->I[I_design] != 0) {
        snprintf(why, len, "invalid parameter: design: this native FMU was designed at build time "
                 "with the continuous LQ design (design = 0) and cannot re-design at run time "
                 "(got %d): use the Python flavour for the discrete design", s->I[I_design]);
        return 0;
    }
    if (mode < 0 || mode > 3) {
        snprintf(why, len, "invalid parameter: mode: must be one of [0, 1, 2, 3], got %d", mode);
        return 0;
    }
    if (!(Ts > 0.0)) {
        snprintf(why, len, "invalid parameter: Ts: the sample period must be > 0, got %.17g", Ts);
        return 0;
    }
    if (R[R_switch_time] < 0.0 || R[R_ramp_time] < 0.0) {
        snprintf(why, len, "invalid parameter: %s: must be >= 0 s, got %.17g",
                 R[R_switch_time] < 0.0 ? "switch_time" : "ramp_time",
                 R[R_switch_time] < 0.0 ? R[R_switch_time] : R[R_ramp_time]);
        return 0;
    }
    if (!(R[R_reset_band] > 0.0 && R[R_reset_band] < 1.0)) {
        snprintf(why, len, "invalid parameter: reset_band: must lie in (0, 1), got %.17g",
                 R[R_reset_band]);
        return 0;
    }
    for (k = 0; k < sizeof DESIGNED / sizeof DESIGNED[0]; ++k) {
        if (R[DESIGNED[k].slot] != DESIGNED[k].value) {
            snprintf(why, len, "invalid parameter: %s: this native FMU was designed at build time "
                     "for %s = %.17g and cannot re-design at run time (got %.17g): rebuild it with "
                     "build_fmu.py --native, or use the Python flavour, which designs when "
                     "initialization ends", DESIGNED[k].name, DESIGNED[k].name, DESIGNED[k].value,
                     R[DESIGNED[k].slot]);
            return 0;
        }
    }

    /* The law's rows for this Ts and mode */
    zoh2(A, B, Ts, Ad, Bd);
    for (i = 0; i < 4; ++i)
        for (k = 0; k < 6; ++k) m->rows[i][k] = 0.0;
    m->rows[0][2] = -DESIGN_K_I;                       /* u = -K_I xi + F r - K_C y */
    m->rows[0][3] = DESIGN_F;
    m->rows[0][4] = -KC[0];
    m->rows[0][5] = -KC[1];
    for (i = 0; i < 2; ++i) {                          /* x_m+ = (Ad - Bd K_C) x_m + Bd F r */
        m->rows[1 + i][0] = Ad[i][0] - Bd[i] * KC[0];
        m->rows[1 + i][1] = Ad[i][1] - Bd[i] * KC[1];
        m->rows[1 + i][3] = Bd[i] * DESIGN_F;
    }
    m->rows[3][2] = 1.0;                               /* xi+ = xi + Ts (y_pos - ...) */
    m->rows[3][4] = Ts;
    if (mode == 1) m->rows[3][0] = -Ts;                /* ... - x_m,pos (eq. 12) */
    else m->rows[3][3] = -Ts;                          /* ... - r (eq. 6) */
    m->track_u[0] = m->track_u[1] = 0.0;
    m->track_u[2] = -DESIGN_KT_I;
    m->track_u[3] = DESIGN_FT;
    m->track_u[4] = -KT[0];
    m->track_u[5] = -KT[1];
    m->k_switch = (long)(R[R_switch_time] / Ts + 0.5);   /* both >= 0: round half up */
    m->k_ramp = (long)(R[R_ramp_time] / Ts + 0.5);
    if (m->k_ramp < 1) m->k_ramp = 1;
    m->mode = mode;
    m->Ts = Ts;

    /* The initial state: model at xm0, no integral, no command before the first sample */
    m->s[0] = R[R_xm0_pos];
    m->s[1] = R[R_xm0_vel];
    m->s[2] = 0.0;
    m->u = 0.0;
    m->r_prev = R[R_xm0_pos];
    m->step_size = 0.0;
    m->since = -1;
    m->lam = 1.0;
    m->frozen = 0;
    m->t0 = s->t_next;
    m->j = 0;
    m->t_sample = m->t0;
    R[R_K_pos] = KC[0];
    R[R_K_vel] = KC[1];
    R[R_K_int] = DESIGN_K_I;
    R[R_N_u] = DESIGN_N_U;
    outputs(s);
    return 1;
}

static double blend(const ModelState *m)
{
    if (m->since < 0 || m->since >= m->k_switch + m->k_ramp) return 1.0;
    if (m->since < m->k_switch) return 0.0;
    return (double)(m->since - m->k_switch + 1) / (double)m->k_ramp;
}

static void sample(ModelState *m, double r, double y_pos, double y_vel)
{
    double z[6], out[4], change;
    int i;

    if (m->mode >= 2) {                                /* setpoint changes (modes 2, 3) */
        change = fabs(r - m->r_prev);
        m->r_prev = r;
        if (change > 0.0) {
            m->step_size = change;
            m->since = 0;
            if (m->mode == 3) {
                m->s[2] = 0.0;
                m->frozen = 1;
            }
        } else if (m->since >= 0) {
            m->since++;
        }
    }
    if (m->mode == 2) {                                /* bumpless: K_I(lam) xi continuous */
        double lam = blend(m);
        if (lam != m->lam) {
            double ki_old = (1.0 - m->lam) * DESIGN_KT_I + m->lam * DESIGN_K_I;
            double ki_new = (1.0 - lam) * DESIGN_KT_I + lam * DESIGN_K_I;
            m->s[2] = m->s[2] * (ki_old / ki_new);
            m->lam = lam;
        }
    }
    if (m->mode == 3 && m->frozen)
        m->frozen = fabs(y_pos - r) > m->reset_band * m->step_size;

    z[0] = m->s[0];
    z[1] = m->s[1];
    z[2] = m->s[2];
    z[3] = r;
    z[4] = y_pos;
    z[5] = y_vel;
    for (i = 0; i < 4; ++i) out[i] = dot6(m->rows[i], z);
    m->u = out[0];
    if (m->mode == 2 && m->lam < 1.0)
        m->u = (1.0 - m->lam) * dot6(m->track_u, z) + m->lam * out[0];
    m->s[0] = out[1];
    m->s[1] = out[2];
    m->s[2] = (m->mode == 3 && m->frozen) ? 0.0 : out[3];
}

int model_do_step(State *s, double t, double h, char *why, size_t len)
{
    double *R = s->R, end = t + h - 1e-6 * s->m.Ts;
    ModelState *m = &s->m;
    if (!isfinite(R[R_r] + R[R_y_pos] + R[R_y_vel])) {
        snprintf(why, len, "fmi2DoStep: inputs must be finite, got r = %.17g, y_pos = %.17g, "
                 "y_vel = %.17g", R[R_r], R[R_y_pos], R[R_y_vel]);
        return 0;
    }
    m->reset_band = R[R_reset_band];
    while (m->t_sample < end) {                        /* the samples in [t, t + h) */
        sample(m, R[R_r], R[R_y_pos], R[R_y_vel]);
        m->j++;
        m->t_sample = m->t0 + (double)m->j * m->Ts;
    }
    outputs(s);
    return 1;
}
