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
    double s[NS], u[NU], r_prev[NP];
    double step_size, lam, reset_band, Ts, t0, t_sample;
    long long since, k_switch, k_ramp, j;   /* since < 0: no setpoint change yet */
    int mode, frozen;
} ModelState;

#endif
