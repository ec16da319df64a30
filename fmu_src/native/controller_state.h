/* State of the native controller (copied whole with the FMU state). */
#ifndef CONTROLLER_STATE_H
#define CONTROLLER_STATE_H

typedef struct {
    double s[3];            /* [xm_pos, xm_vel, xi] for the next sample */
    double u;               /* command of the latest sample */
    double rows[4][6];      /* [[Cu, Du], [As, Bs]] for this Ts and mode */
    double track_u[6];      /* mode 2: the tracking design's command row */
    double r_prev, step_size, lam, reset_band, Ts, t0, t_sample;
    long since, k_switch, k_ramp, j;
    int mode, frozen;
} ModelState;

#endif
