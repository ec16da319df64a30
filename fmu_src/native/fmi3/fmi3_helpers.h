/*
 * The FMI 3.0 plumbing that both FMI 3.0 bindings share, word for word: the native flavour's
 * (fmi3_native.c) and the Python flavour's (slaves/fmi3_python.c, over its FMI 2.0 shim).
 *
 * fmi3_helpers.h: logging (the log categories, "#" escaped, FMI 3.0's rule that no logger is
 * called with logging off), refusing a call (fail, failf: one line, the error state), the state
 * machine check (allowed, BEGIN), the argument checks of getters, setters and Clock functions,
 * and fraction_of. fmi3_generic.h: the functions whose behaviour does not depend on the model
 * (the types these FMUs have none of, Model Exchange, Configuration Mode, derivatives, setting a
 * Clock's interval or shift, fmi3SetDebugLogging).
 *
 * The including file defines, before fmi3_helpers.h: fmi3Functions.h and fmi3_states.h
 * included; a type Instance with the fields env (fmi3InstanceEnvironment), log
 * (fmi3LogMessageCallback), name (char[256]) and categories (int); MACHINE(in) and FAILURE(in),
 * the instance's FMI state (fmi3_states.h) and its failure text (a char array), as lvalues;
 * N_VARS and VARS[vr].name (the variables), VR_TIME, HAS_CLOCK and VR_SAMPLE.
 */
#ifndef FMI3_HELPERS_H
#define FMI3_HELPERS_H

#include <stdarg.h>
#include <stdio.h>
#include <math.h>
#include <string.h>

/* The log categories of modelDescription.xml, one bit each. */
enum { LOG_WARNING = 1, LOG_DISCARD = 2, LOG_ERROR = 4, LOG_FATAL = 8, LOG_ALL = 16 };
static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};
#define N_CATEGORIES 5
#define ALL_CATEGORIES (LOG_WARNING | LOG_DISCARD | LOG_ERROR | LOG_FATAL | LOG_ALL)

/* Hand `text` to the logger: "#" escaped as "##", status's category, if that category is on. */
static void emit(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, int categories,
                 fmi3Status status, const char *text)
{
    char escaped[2500];
    size_t i, j = 0;
    int category = status == fmi3Warning ? 0 : status == fmi3Discard ? 1 : status == fmi3Error ? 2
                   : status == fmi3Fatal ? 3 : 4;
    if (!log || !(categories & (1 << category))) return;
    for (i = 0; text[i] && j + 2 < sizeof escaped; ++i) {
        if (text[i] == '#') escaped[j++] = '#';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    log(env, status, CATEGORIES[category], escaped);
}

static void say(Instance *in, fmi3Status status, const char *fmt, ...)
{
    char text[1200];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    emit(in->log, in->env, in->categories, status, text);
}

/* Refuse a call: log "<instance>: <why>", keep why, enter the error state. */
static fmi3Status fail(Instance *in, const char *why)
{
    MACHINE(in) = ST_ERROR;
    snprintf(FAILURE(in), sizeof FAILURE(in), "%s", why);
    say(in, fmi3Error, "%s: %s", in->name, why);
    return fmi3Error;
}

static fmi3Status failf(Instance *in, const char *fmt, ...)
{
    char why[sizeof FAILURE(in)];
    va_list args;
    va_start(args, fmt);
    vsnprintf(why, sizeof why, fmt, args);
    va_end(args);
    return fail(in, why);
}

/* The state machine: may `function` be called now? */
static int allowed(Instance *in, const char *function, int mask)
{
    if (MACHINE(in) & mask) return 1;
    if (MACHINE(in) == ST_ERROR && FAILURE(in)[0]) {
        char before[sizeof FAILURE(in)];
        snprintf(before, sizeof before, "%s", FAILURE(in));
        failf(in, "%s: not allowed in state error (the instance failed before: %.400s)",
              function, before);
        snprintf(FAILURE(in), sizeof FAILURE(in), "%s", before);   /* the first reason stays */
    } else
        failf(in, "%s: not allowed in state %s", function, FMI3_STATE_NAME(MACHINE(in)));
    return 0;
}

#ifndef NOTE_CALL
#define NOTE_CALL(in, function) ((void)0)  /* the Python binding keeps the FMI 3.0 call's name */
#endif
#define BEGIN_MASK(function, mask)                                 \
    Instance *in = (Instance *)instance;                           \
    if (!in) return fmi3Error;                                     \
    if (!allowed(in, #function, mask)) return fmi3Error;           \
    NOTE_CALL(in, #function)

#define BEGIN(function) BEGIN_MASK(function, MASK_##function)

/* The arrays of a getter or setter: not NULL, one value per value reference. */
static int arrays(Instance *in, const char *function, const void *vr, size_t nvr, const void *v,
                  size_t nv)
{
    if (nvr && (!vr || !v)) {
        failf(in, "%s: NULL arrays for %zu values", function, nvr);
        return 0;
    }
    if (nv != nvr) {
        failf(in, "%s: nValues = %zu, expected %zu (every variable of this FMU is a scalar)",
              function, nv, nvr);
        return 0;
    }
    return 1;
}

/* ---- the controller's Clock `sample` ------------------------------------------------- */

/* Refuse vr as a Clock: name what it is. */
static fmi3Status not_a_clock(Instance *in, const char *function, fmi3ValueReference vr)
{
    if (!HAS_CLOCK)
        return failf(in, "%s: %u is not the value reference of a Clock (this FMU has no clocks)",
                     function, vr);
    if (vr < (fmi3ValueReference)N_VARS || vr == VR_TIME)
        return failf(in, "%s: %u is %s, not a Clock (this FMU's Clock is sample, value reference %u)",
                     function, vr, vr == VR_TIME ? "time" : VARS[vr].name, VR_SAMPLE);
    return failf(in, "%s: %u is not the value reference of a Clock (this FMU's Clock is sample, "
                 "value reference %u)", function, vr, VR_SAMPLE);
}

/* The value references and values of a Clock function: not NULL, every one sample. */
static int clock_arrays(Instance *in, const char *function, const fmi3ValueReference vr[],
                        size_t nvr, const void *a, const void *b)
{
    size_t k;
    if (nvr && (!vr || !a || !b)) {
        failf(in, "%s: NULL arrays for %zu Clocks", function, nvr);
        return 0;
    }
    for (k = 0; k < nvr; ++k)
        if (!HAS_CLOCK || vr[k] != VR_SAMPLE) {
            not_a_clock(in, function, vr[k]);
            return 0;
        }
    return 1;
}


/* Log before an instance exists (only if loggingOn: FMI 3.0 calls no logger otherwise). */
static fmi3Instance refuse(fmi3LogMessageCallback log, fmi3InstanceEnvironment env,
                           fmi3Boolean loggingOn, const char *why)
{
    emit(log, env, loggingOn ? ALL_CATEGORIES : 0, fmi3Error, why);
    return NULL;
}

/* x as counter / resolution, exactly (the double of counter / resolution is x): the first
 * continued-fraction convergent that is; 0 if none with resolution <= 2^53. */
static int fraction_of(double x, fmi3UInt64 *counter, fmi3UInt64 *resolution)
{
    const double big = 9007199254740992.0;   /* 2^53 */
    double r = x, h0 = 0.0, h1 = 1.0, k0 = 1.0, k1 = 0.0;
    int i;
    if (!(x >= 0.0) || !isfinite(x)) return 0;
    for (i = 0; i < 80; ++i) {
        double a = floor(r), h2, k2, f;
        if (a > big) return 0;
        h2 = a * h1 + h0;
        k2 = a * k1 + k0;
        if (h2 > big || k2 > big) return 0;
        if (h2 / k2 == x) {
            *counter = (fmi3UInt64)h2;
            *resolution = (fmi3UInt64)k2;
            return 1;
        }
        h0 = h1; h1 = h2; k0 = k1; k1 = k2;
        f = r - a;
        if (!(f > 0.0)) return 0;
        r = 1.0 / f;
    }
    return 0;
}

#endif
