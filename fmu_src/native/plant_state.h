/* State of the native plant (copied whole with the FMU state). */
#ifndef PLANT_STATE_H
#define PLANT_STATE_H

typedef struct {
    double x[NX];
    double A[NX * NX], B[NX * NU];     /* the model, read when initialization ends */
    double h, Ad[NX * NX], Bd[NX * NU];/* ZOH of the latest step size */
    int have_zoh;
    /* beyond the linear model (plant.py's PlantStepper), read when initialization ends */
    double u_max[NU];                  /* actuator limits (INFINITY: none, a 0 parameter too) */
    double travel[NSTOP], P[NSTOP * NX], rate[NSTOP * NX];   /* stops at |P x| = travel; rate = P A */
    double res[NX];                    /* sensor resolution (0: off) */
    int delay, head;                   /* measurement delay in steps; oldest entry of hist */
    double hist[(MAX_DELAY > 0 ? MAX_DELAY : 1) * NX];   /* the states of the last delay steps */
    int force_model;
    double gap[NU], bias[NU], G[NU * NX], rho;      /* force_model 1 */
    int at_stop;                       /* the latest step ended at a stop */
} ModelState;

#endif
