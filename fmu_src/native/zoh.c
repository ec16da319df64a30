/*
 * Exact zero-order-hold discretization of a 2-state, 1-input model:
 * exp([[A, B], [0, 0]] h) by scaling and squaring of a Taylor series
 * (the scaled matrix has norm <= 1/2, so 20 terms are exact to rounding).
 */
#include <math.h>
#include <string.h>

#include "native.h"

static void mul3(const double X[3][3], const double Y[3][3], double Z[3][3])
{
    double T[3][3];
    int i, j, k;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) {
            T[i][j] = 0.0;
            for (k = 0; k < 3; ++k) T[i][j] += X[i][k] * Y[k][j];
        }
    memcpy(Z, T, sizeof T);
}

void zoh2(const double A[2][2], const double B[2], double h, double Ad[2][2], double Bd[2])
{
    double M[3][3] = {{A[0][0] * h, A[0][1] * h, B[0] * h},
                      {A[1][0] * h, A[1][1] * h, B[1] * h},
                      {0.0, 0.0, 0.0}};
    double E[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, P[3][3];
    double norm = 0.0;
    int i, j, k, squarings = 0;

    for (j = 0; j < 3; ++j) {            /* 1-norm: largest column sum */
        double col = 0.0;
        for (i = 0; i < 3; ++i) col += fabs(M[i][j]);
        if (col > norm) norm = col;
    }
    while (norm > 0.5) {
        norm *= 0.5;
        squarings++;
    }
    for (k = 0; k < squarings; ++k)      /* exact: scaling by a power of two */
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) M[i][j] *= 0.5;
    memcpy(P, E, sizeof P);
    for (k = 1; k <= 20; ++k) {          /* E = sum M^k / k! */
        mul3(P, M, P);
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) P[i][j] /= k;
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) E[i][j] += P[i][j];
    }
    for (k = 0; k < squarings; ++k) mul3(E, E, E);
    for (i = 0; i < 2; ++i) {
        Ad[i][0] = E[i][0];
        Ad[i][1] = E[i][1];
        Bd[i] = E[i][2];
    }
}
