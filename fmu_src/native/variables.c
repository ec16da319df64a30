/*
 * The design problem from the variables (native.h): the model code's view of its values
 * (model.h's Source tables), and the numbers of its messages. Nothing here knows FMI.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#define MODEL_DEFINE_TABLES       /* the tables of model.h are defined here, declared elsewhere */
#include "model.h"

static double value_of(const State *s, int vr)
{
    return VARS[vr].type == 'R' ? s->R[VARS[vr].slot] : (double)s->I[VARS[vr].slot];
}

void source_values(const State *s, const Source *src, double *out)
{
    int k;
    for (k = 0; k < src->rows * src->cols; ++k)
        out[k] = src->vr[k] >= 0 ? value_of(s, src->vr[k]) : src->base[k];
}

void limit_values(const State *s, const Source *src, double *out)
{
    int k;
    source_values(s, src, out);
    for (k = 0; k < src->rows * src->cols; ++k)
        if (!(out[k] > 0.0 && out[k] < INFINITY)) out[k] = INFINITY;
}

double source_value(const State *s, const Source *src)
{
    return src->vr[0] >= 0 ? value_of(s, src->vr[0]) : src->base[0];
}

const char *entry_name(const Source *src, int k, char *buf, size_t len)
{
    if (src->vr[k] >= 0) snprintf(buf, len, "%s", VARS[src->vr[k]].name);
    else snprintf(buf, len, "%s[%d,%d]", src->key, k / src->cols + 1, k % src->cols + 1);
    return buf;
}

const char *number(double x, char *buf, size_t len)
{
    if (isnan(x)) snprintf(buf, len, "nan");
    else if (isinf(x)) snprintf(buf, len, "%s", x > 0 ? "inf" : "-inf");
    else snprintf(buf, len, "%.17g", x);
    return buf;
}

int check_finite_parameters(const State *s, char *why, size_t len)
{
    int k;
    char x[40];
    for (k = 0; k < N_VARS; ++k) {
        double v = s->R[VARS[k].slot];
        if (VARS[k].type != 'R' || VARS[k].causality != CAUS_PARAMETER) continue;
        if (VARS[k].limit && (isnan(v) || v == -INFINITY)) {
            snprintf(why, len, "%s: must be a number >= 0 (0 or INF: no limit), got %s", VARS[k].name,
                     number(v, x, sizeof x));
            return 0;
        }
        if (!VARS[k].limit && !isfinite(v)) {
            snprintf(why, len, "%s: must be a finite number, got %s", VARS[k].name,
                     number(v, x, sizeof x));
            return 0;
        }
    }
    return 1;
}

int read_inputs(const State *s, const Source *src, double *out, char *why, size_t len)
{
    int k, n = src->rows * src->cols, bad = 0;
    for (k = 0; k < n; ++k) {
        out[k] = s->R[VARS[src->vr[k]].slot];
        if (!isfinite(out[k])) bad = 1;
    }
    if (bad) {
        size_t used;
        char x[40];
        snprintf(why, len, "inputs must be finite, got ");
        for (k = 0; k < n; ++k) {
            used = strlen(why);
            snprintf(why + used, len - used, "%s%s = %s", k ? ", " : "", VARS[src->vr[k]].name,
                     number(out[k], x, sizeof x));
        }
    }
    return !bad;
}
