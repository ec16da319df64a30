/* State of the native controller (copied whole with the FMU state). */
#ifndef CONTROLLER_STATE_H
#define CONTROLLER_STATE_H

#define NS (NX + NP)         /* law state s = [x_m; xi] */
#define NW (NP + NX)         /* sample w = [r; y] */

typedef struct {
    double M[(NU + NS) * (NS + NW)];   /* [[Cu, Du], [As, Bs]] (law.py's law_matrices) */
    double T[NU * (NS + NW)];          /* mode 2: the tracking design's [Cu, Du] */
    double KI[NU * NP], KT_I[NU * NP]; /* mode 2: main and tracking integral gains */
    double Cp[NP * NX];                /* mode 3: the tracked outputs */
    double Um[NU * (NS + NW)];         /* the reference model's own command u_m = Um [s; w] */
    double Bd[NX * NU];                /* ZOH of B at Ts: the model's response to a clipped u_m */
    double u_max[NU];                  /* command limits (INFINITY: none, a 0 parameter too) */
    double du_step[NU];                /* slew-rate limits times Ts: the largest change per sample */
    double travel[NP];                 /* the model's output limits (INFINITY: none, a 0 parameter too) */
    int limited, anti_windup;          /* a finite limit or travel; conditional integration */
    /* the reference governor (law.py's _govern): the model's closed loop and its horizon, the
     * steady-state command and output per unit setpoint */
    double Am[NX * NX], BdF[NX * NP], KC[NU * NX], F[NU * NP], Ginf[NU * NP], Yinf[NP * NP];
    long gov_n;
    double s[NS], u[NU], r_prev[NP], r_gov[NP];   /* r_gov: the model's governed setpoint */
    double um[NU];                     /* the reference model's own last command */
    double step_size, lam, reset_band, Ts, t0, t_sample;
    long long since, k_switch, k_ramp, j;   /* since < 0: no setpoint change yet */
    int mode, frozen;
} ModelState;

#endif
