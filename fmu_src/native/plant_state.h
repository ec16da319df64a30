/* State of the native plant (copied whole with the FMU state). */
#ifndef PLANT_STATE_H
#define PLANT_STATE_H

typedef struct {
    double x[2];            /* [x_pos, x_vel] */
    double h, Ad[2][2], Bd[2];   /* ZOH of the latest step size */
    int have_zoh;
} ModelState;

#endif
