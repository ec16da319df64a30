/* State of the native plant (copied whole with the FMU state). */
#ifndef PLANT_STATE_H
#define PLANT_STATE_H

typedef struct {
    double x[NX];
    double A[NX * NX], B[NX * NU];     /* the model, read when initialization ends */
    double h, Ad[NX * NX], Bd[NX * NU];/* ZOH of the latest step size */
    int have_zoh;
} ModelState;

#endif
