/*
 * The parameter rules of the native FMUs: the generated table RULES (model.h, made by the
 * build from interface/rules.py, the table the Python flavour checks) walked in the same
 * order, with the same messages, as rules.py's check():
 *
 *   1. the choices of the Integer parameters, in table order;
 *   2. every Real parameter finite (a limit: >= 0 or +INF; 0 and INF mean no limit);
 *   3. the ranges of the Real keys, in table order, entry by entry;
 *   4. the LQ weights: diagonal entries in their range, off-diagonal ones within +-high,
 *      each matrix exactly symmetric;
 *   5. across parameters: the plant's initial state within its stops, |P[i,:] x0| <= travel[i]
 *      (a travel of 0 or INF: no stop).
 *
 * A refusal is "<variable>: <text>, got <value>" in why; nothing here knows FMI.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

static int accepts(const Rule *r, double v)
{
    int above, below;
    if (r->infinite && v == INFINITY) return 1;
    above = r->open_low ? v > r->low : v >= r->low;
    below = r->open_high ? v < r->high : v <= r->high;
    return above && below;
}

static int weight(const State *s, const Rule *r, char *why, size_t len)
{
    const Source *src = r->src;
    double M[(NX + NP) * (NX + NP) > NU * NU ? (NX + NP) * (NX + NP) : NU * NU];
    char name[64], other[64], x[40], y[40];
    int n = src->rows, a, b;
    source_values(s, src, M);
    for (a = 0; a < n; ++a)
        if (src->vr[a * n + a] >= 0 && !accepts(r, M[a * n + a])) {
            snprintf(why, len, "%s: %s, got %s", VARS[src->vr[a * n + a]].name, r->text,
                     number(M[a * n + a], x, sizeof x));
            return 0;
        }
    for (a = 0; a < n; ++a)
        for (b = 0; b < n; ++b)
            if (a != b && src->vr[a * n + b] >= 0 && !(fabs(M[a * n + b]) <= r->high)) {
                snprintf(why, len, "%s: an LQ weight must lie in [-%g, %g], got %s",
                         VARS[src->vr[a * n + b]].name, r->high, r->high,
                         number(M[a * n + b], x, sizeof x));
                return 0;
            }
    for (a = 0; a < n; ++a)
        for (b = a + 1; b < n; ++b)
            if (M[a * n + b] != M[b * n + a]) {
                entry_name(src, a * n + b, name, sizeof name);
                entry_name(src, b * n + a, other, sizeof other);
                snprintf(why, len, "%s: %s must be symmetric, but %s = %s and %s = %s", name,
                         src->key, name, number(M[a * n + b], x, sizeof x), other,
                         number(M[b * n + a], y, sizeof y));
                return 0;
            }
    return 1;
}

#if defined(MODEL_PLANT)
/* rules.py's _within: |P[i,:] x0| <= travel[i] for every stop, summed left to right over the
 * nonzero entries of the row */
static int within(const State *s, const Rule *r, char *why, size_t len)
{
    double x0[NX], P[NSTOP * NX], travel[NSTOP];
    char names[400], name[64], output[64], limit[64], x[40], y[40];
    int i, j, support, first = -1;
    source_values(s, &SRC_x0, x0);
    source_values(s, &SRC_P, P);
    source_values(s, &SRC_travel, travel);
    for (i = 0; i < NSTOP; ++i) {
        double pos = 0.0;
        for (j = 0; j < NX; ++j)
            if (P[i * NX + j] != 0.0) pos += P[i * NX + j] * x0[j];
        if (travel[i] == 0.0 || fabs(pos) <= travel[i]) continue;     /* 0 (or INF): no stop */
        names[0] = '\0';
        support = 0;
        for (j = 0; j < NX; ++j) {
            size_t used = strlen(names);
            if (P[i * NX + j] == 0.0) continue;
            if (!support) first = j;
            entry_name(&SRC_x0, j, name, sizeof name);
            snprintf(names + used, sizeof names - used, "%s%s", support ? ", " : "", name);
            ++support;
        }
        if (support == 1 && fabs(P[i * NX + first]) == 1.0)
            entry_name(&SRC_x0, first, output, sizeof output);
        else
            snprintf(output, sizeof output, "P[%d,:] x0", i + 1);
        entry_name(&SRC_travel, i, limit, sizeof limit);
        snprintf(why, len, "%s: %s (|%s| <= %s = %s), got %s", names, r->text, output, limit,
                 number(travel[i], x, sizeof x), number(pos, y, sizeof y));
        return 0;
    }
    return 1;
}
#endif

int check_rules(const State *s, char *why, size_t len)
{
    int i, k;
    char x[40];
    for (i = 0; i < N_RULES; ++i) {                   /* 1. the Integers' choices */
        const Rule *r = &RULES[i];
        if (r->kind == RULE_CHOICE && r->src->vr[0] >= 0) {
            int v = (int)source_value(s, r->src);
            if (v < (int)r->low || v > (int)r->high) {
                snprintf(why, len, "%s: %s, got %d", r->src->key, r->text, v);
                return 0;
            }
        }
    }
    if (!check_finite_parameters(s, why, len)) return 0;        /* 2. finite */
    for (i = 0; i < N_RULES; ++i) {                   /* 3. the Reals' ranges */
        const Rule *r = &RULES[i];
        if (r->kind != RULE_RANGE) continue;
        for (k = 0; k < r->src->rows * r->src->cols; ++k) {
            double v;
            if (r->src->vr[k] < 0) continue;
            v = s->R[VARS[r->src->vr[k]].slot];
            if (!accepts(r, v)) {
                snprintf(why, len, "%s: %s, got %s", VARS[r->src->vr[k]].name, r->text,
                         number(v, x, sizeof x));
                return 0;
            }
        }
    }
    for (i = 0; i < N_RULES; ++i)                     /* 4. the LQ weights */
        if (RULES[i].kind == RULE_WEIGHT && !weight(s, &RULES[i], why, len)) return 0;
#if defined(MODEL_PLANT)
    for (i = 0; i < N_RULES; ++i)                     /* 5. across parameters */
        if (RULES[i].kind == RULE_WITHIN && !within(s, &RULES[i], why, len)) return 0;
#endif
    return 1;
}
