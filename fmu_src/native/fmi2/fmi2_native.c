/*
 * FMI 2.0 co-simulation plumbing of the native FMUs, shared by both models.
 *
 * Every function first checks the state machine (fmi2_states.h): a call the
 * standard does not allow in the current state is refused with fmi2Error and
 * one log line naming the function and the state, and the instance enters the
 * error state. Variables are addressed through model.h's tables (value
 * reference -> type, slot, causality); the model (controller.c, plant.c) does
 * the equations. An invalid parameter makes fmi2ExitInitializationMode return
 * fmi2Error naming it; fmi2DoStep rejects a non-finite or wrong communication
 * point and a step size <= 0 with an expected-versus-actual message. Messages
 * always reach the logger as "%s" arguments.
 *
 * The FMU state is the State struct (the FMI state included). Serialized, it
 * has a header (magic, format version, GUID, size); deserializing checks the
 * header, recomputes the design from the state's own parameters and takes
 * only the dynamic fields from the bytes, each checked (model_restore).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "fmi2_states.h"
#include "fmi2_checksum.h"

typedef struct {
    State st;
    fmi2CallbackFunctions cb;
    char name[256];
    fmi2Boolean logging;
} Instance;

#define SERIAL_MAGIC "MSFMU"
#define SERIAL_VERSION 2u

static void say(Instance *in, fmi2Status status, const char *fmt, ...)
{
    char text[1200];
    va_list args;
    if (!in->cb.logger || (status < fmi2Warning && !in->logging)) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    in->cb.logger(in->cb.componentEnvironment, in->name, status,
                  status >= fmi2Error ? "logStatusError" : "logAll", "%s", text);
}

/* Refuse a call: log "<instance>: <why>", keep why, enter the error state. */
static fmi2Status fail(Instance *in, const char *why)
{
    in->st.machine = ST_ERROR;
    snprintf(in->st.failure, sizeof in->st.failure, "%s", why);
    say(in, fmi2Error, "%s: %s", in->name, why);
    return fmi2Error;
}

static fmi2Status failf(Instance *in, const char *fmt, ...)
{
    char why[sizeof in->st.failure];
    va_list args;
    va_start(args, fmt);
    vsnprintf(why, sizeof why, fmt, args);
    va_end(args);
    return fail(in, why);
}

/* The state machine: may `function` be called now? */
static int allowed(Instance *in, const char *function, int mask)
{
    if (in->st.machine & mask) return 1;
    if (in->st.machine == ST_ERROR && in->st.failure[0]) {
        char before[sizeof in->st.failure];
        snprintf(before, sizeof before, "%s", in->st.failure);
        failf(in, "%s: not allowed in state error (the instance failed before: %.400s)",
              function, before);
        snprintf(in->st.failure, sizeof in->st.failure, "%s", before);   /* the first reason stays */
    } else
        failf(in, "%s: not allowed in state %s", function, FMI2_STATE_NAME(in->st.machine));
    return 0;
}

#define BEGIN(function)                                            \
    Instance *in = (Instance *)c;                                  \
    if (!in) return fmi2Error;                                     \
    if (!allowed(in, #function, MASK_##function)) return fmi2Error

static void defaults(State *s)
{
    int k;
    memset(s, 0, sizeof *s);
    s->magic = STATE_MAGIC;
    s->t_next = 0.0;           /* the start time: fmi2SetupExperiment's, or 0 */
    s->t_next_set = 1;
    s->machine = ST_INSTANTIATED;
    for (k = 0; k < N_VARS; ++k) {
        if (VARS[k].type == 'R') s->R[VARS[k].slot] = VARS[k].start;
        else s->I[VARS[k].slot] = (int)VARS[k].start;
    }
}

static int find(fmi2ValueReference vr, char type)
{
    if (vr >= (fmi2ValueReference)N_VARS || VARS[vr].type != type) return -1;
    return VARS[vr].slot;
}

/* ---- lifecycle --------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    Instance *in;
    (void)resources;          /* the native FMUs need no resources: any location is fine */
    (void)visible;
    if (!cb || !cb->logger) return NULL;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, MODEL_GUID) != 0) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "%s",
                   type != fmi2CoSimulation
                       ? "fmi2Instantiate: only co-simulation (fmi2CoSimulation) is supported"
                       : "fmi2Instantiate: the GUID is not this FMU's " MODEL_GUID);
        return NULL;
    }
    in = (Instance *)calloc(1, sizeof *in);
    if (!in) return NULL;
    in->cb = *cb;
    snprintf(in->name, sizeof in->name, "%s", name ? name : "");
    in->logging = logging;
    defaults(&in->st);
    return in;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    BEGIN(fmi2SetDebugLogging);
    (void)n;
    (void)cats;
    in->logging = on;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    BEGIN(fmi2SetupExperiment);
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (!isfinite(start)) return failf(in, "fmi2SetupExperiment: startTime must be finite, got %g", start);
    in->st.t_next = start;
    in->st.t_next_set = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN(fmi2EnterInitializationMode);
    in->st.machine = ST_INIT_MODE;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    char why[sizeof ((State *)0)->failure];
    BEGIN(fmi2ExitInitializationMode);
    if (!model_exit_initialization(&in->st, why, sizeof why)) return fail(in, why);
    in->st.initialized = 1;
    in->st.machine = ST_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(fmi2Terminate);
    in->st.machine = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(fmi2Reset);
    defaults(&in->st);
    return fmi2OK;
}

/* ---- variables ----------------------------------------------------------------- */

#define GETTER(function, ctype, letter, field, what)                                          \
fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t n, ctype v[])    \
{                                                                                             \
    size_t k;                                                                                 \
    BEGIN(function);                                                                          \
    if (n && (!vr || !v)) return failf(in, #function ": NULL arrays for %zu values", n);      \
    for (k = 0; k < n; ++k) {                                                                 \
        int slot = find(vr[k], letter);                                                       \
        if (slot < 0)                                                                         \
            return failf(in, #function ": %u is not the value reference of " what, vr[k]);   \
        v[k] = (ctype)in->st.field[slot];                                                     \
    }                                                                                         \
    return fmi2OK;                                                                            \
}

/* In initialization mode the outputs and calculated parameters are what initialization
 * would make of the current parameters (FMI 2.0's initial unknowns): computed on a copy. */
static int preview(Instance *in, const fmi2ValueReference vr[], size_t n)
{
    size_t k;
    int v, wanted = 0;
    char why[sizeof ((State *)0)->failure];
    State *copy;
    for (k = 0; k < n; ++k)
        if (vr[k] < (fmi2ValueReference)N_VARS && (VARS[vr[k]].causality == CAUS_OUTPUT ||
                                                    VARS[vr[k]].causality == CAUS_CALCULATED))
            wanted = 1;
    if (!wanted) return 1;
    copy = (State *)malloc(sizeof(State));
    if (!copy) {
        failf(in, "fmi2GetReal: out of memory");
        return 0;
    }
    *copy = in->st;
    if (!model_exit_initialization(copy, why, sizeof why)) {
        free(copy);
        failf(in, "fmi2GetReal: the initial outputs and calculated parameters cannot be computed "
              "from the current parameters and inputs: %.400s", why);
        return 0;
    }
    for (v = 0; v < N_VARS; ++v)
        if (VARS[v].type == 'R' && (VARS[v].causality == CAUS_OUTPUT || VARS[v].causality == CAUS_CALCULATED))
            in->st.R[VARS[v].slot] = copy->R[VARS[v].slot];
    free(copy);
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    size_t k;
    BEGIN(fmi2GetReal);
    if (n && (!vr || !v)) return failf(in, "fmi2GetReal: NULL arrays for %zu values", n);
    for (k = 0; k < n; ++k)
        if (find(vr[k], 'R') < 0)
            return failf(in, "fmi2GetReal: %u is not the value reference of a Real", vr[k]);
    if (in->st.machine == ST_INIT_MODE && !preview(in, vr, n)) return fmi2Error;
    for (k = 0; k < n; ++k) v[k] = in->st.R[find(vr[k], 'R')];
    return fmi2OK;
}
GETTER(fmi2GetInteger, fmi2Integer, 'I', I, "an Integer")

/* A value may be set: the right type, not computed by the FMU, and a parameter only
 * before initialization ends (all parameters are fixed). */
static int settable(Instance *in, const char *function, fmi2ValueReference vr, char type,
                    const char *what)
{
    int slot = find(vr, type);
    if (slot < 0) {
        failf(in, "%s: %u is not the value reference of %s", function, vr, what);
        return -1;
    }
    if (VARS[vr].causality == CAUS_OUTPUT || VARS[vr].causality == CAUS_CALCULATED) {
        failf(in, "%s: %s is computed by the FMU (%s): it cannot be set", function, VARS[vr].name,
              VARS[vr].causality == CAUS_OUTPUT ? "output" : "calculatedParameter");
        return -1;
    }
    if (VARS[vr].causality == CAUS_PARAMETER && in->st.machine == ST_STEP_COMPLETE) {
        failf(in, "%s: %s is a fixed parameter, set only before initialization ends", function,
              VARS[vr].name);
        return -1;
    }
    return slot;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    size_t k;
    BEGIN(fmi2SetReal);
    if (n && (!vr || !v)) return failf(in, "fmi2SetReal: NULL arrays for %zu values", n);
    for (k = 0; k < n; ++k) {
        int slot = settable(in, "fmi2SetReal", vr[k], 'R', "a Real");
        if (slot < 0) return fmi2Error;
        in->st.R[slot] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    size_t k;
    BEGIN(fmi2SetInteger);
    if (n && (!vr || !v)) return failf(in, "fmi2SetInteger: NULL arrays for %zu values", n);
    for (k = 0; k < n; ++k) {
        int slot = settable(in, "fmi2SetInteger", vr[k], 'I', "an Integer");
        if (slot < 0) return fmi2Error;
        in->st.I[slot] = v[k];
    }
    return fmi2OK;
}

/* No Boolean or String variables: n = 0 is fine, any value reference is not one. */
#define NONE_OF_TYPE(function, ctype, what)                                                   \
fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t n, ctype v[])    \
{                                                                                             \
    BEGIN(function);                                                                          \
    (void)v;                                                                                  \
    if (!n) return fmi2OK;                                                                    \
    return failf(in, #function ": %u is not the value reference of " what                   \
                 " (this FMU has none)", vr ? vr[0] : 0u);                                   \
}

NONE_OF_TYPE(fmi2GetString, fmi2String, "a String")
NONE_OF_TYPE(fmi2SetString, const fmi2String, "a String")

/* Booleans (the plant's at_stop output) live in the Integer slots. */
GETTER(fmi2GetBoolean, fmi2Boolean, 'B', I, "a Boolean")

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    size_t k;
    BEGIN(fmi2SetBoolean);
    if (n && (!vr || !v)) return failf(in, "fmi2SetBoolean: NULL arrays for %zu values", n);
    for (k = 0; k < n; ++k) {
        int slot = settable(in, "fmi2SetBoolean", vr[k], 'B', "a Boolean");
        if (slot < 0) return fmi2Error;
        in->st.I[slot] = v[k] ? 1 : 0;
    }
    return fmi2OK;
}

/* ---- stepping ---------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    char why[sizeof ((State *)0)->failure];
    BEGIN(fmi2DoStep);
    (void)noSetPrior;
    if (!isfinite(t)) return failf(in, "fmi2DoStep: expected a finite currentCommunicationPoint, got %g", t);
    if (!(h > 0.0) || !isfinite(h))
        return failf(in, "fmi2DoStep: expected communicationStepSize > 0, got %.17g", h);
    if (!in->st.t_next_set) {
        in->st.t_next = t;
        in->st.t_next_set = 1;
    } else if (fabs(t - in->st.t_next) > 1e-9 * (h + fabs(t))) {
        return failf(in, "fmi2DoStep: expected currentCommunicationPoint = %.17g, got %.17g",
                     in->st.t_next, t);
    }
    if (!model_do_step(&in->st, t, h, why, sizeof why)) return failf(in, "fmi2DoStep: %s", why);
    in->st.t_next = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(fmi2CancelStep);             /* only in stepInProgress, never entered */
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    BEGIN(fmi2GetStatus);
    (void)k; (void)v;
    return fmi2Discard;                /* fmi2DoStep never returns fmi2Pending */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    BEGIN(fmi2GetRealStatus);
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    if (!v) return failf(in, "fmi2GetRealStatus: NULL value pointer");
    *v = in->st.t_next;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{
    BEGIN(fmi2GetIntegerStatus);
    (void)k; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    BEGIN(fmi2GetBooleanStatus);
    if (k != fmi2Terminated) return fmi2Discard;
    if (!v) return failf(in, "fmi2GetBooleanStatus: NULL value pointer");
    *v = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    BEGIN(fmi2GetStringStatus);
    (void)k; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    BEGIN(fmi2SetRealInputDerivatives);
    (void)vr; (void)n; (void)order; (void)v;
    return fail(in, "fmi2SetRealInputDerivatives: not provided (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    BEGIN(fmi2GetRealOutputDerivatives);
    (void)vr; (void)n; (void)order; (void)v;
    return fail(in, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[])
{
    BEGIN(fmi2GetDirectionalDerivative);
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fail(in, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative is false)");
}

/* ---- FMU state ---------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    State *copy;
    BEGIN(fmi2GetFMUstate);
    if (!state) return failf(in, "fmi2GetFMUstate: NULL state pointer");
    copy = *state ? (State *)*state : (State *)malloc(sizeof(State));
    if (!copy) return failf(in, "fmi2GetFMUstate: out of memory");
    *copy = in->st;
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    BEGIN(fmi2SetFMUstate);
    if (!state || ((const State *)state)->magic != STATE_MAGIC)
        return failf(in, "fmi2SetFMUstate: not a state of this FMU");
    in->st = *(const State *)state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    BEGIN(fmi2FreeFMUstate);
    if (state) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

#define GUID_SIZE (sizeof MODEL_GUID)
#define HEADER_SIZE (sizeof SERIAL_MAGIC + sizeof(unsigned) + GUID_SIZE + sizeof(unsigned) \
                     + sizeof(unsigned long long))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    BEGIN(fmi2SerializedFMUstateSize);
    if (!state || !size) return failf(in, "fmi2SerializedFMUstateSize: NULL state or size");
    *size = HEADER_SIZE + sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    unsigned version = SERIAL_VERSION, n = (unsigned)sizeof(State);
    unsigned long long sum;
    fmi2Byte *p = bytes;
    BEGIN(fmi2SerializeFMUstate);
    if (!state || ((const State *)state)->magic != STATE_MAGIC)
        return failf(in, "fmi2SerializeFMUstate: not a state of this FMU");
    if (!bytes || size < HEADER_SIZE + sizeof(State))
        return failf(in, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed", size,
                     (size_t)(HEADER_SIZE + sizeof(State)));
    memcpy(p, SERIAL_MAGIC, sizeof SERIAL_MAGIC); p += sizeof SERIAL_MAGIC;
    memcpy(p, &version, sizeof version); p += sizeof version;
    memcpy(p, MODEL_GUID, GUID_SIZE); p += GUID_SIZE;
    memcpy(p, &n, sizeof n); p += sizeof n;
    sum = checksum((const unsigned char *)state, sizeof(State));
    memcpy(p, &sum, sizeof sum); p += sizeof sum;
    memcpy(p, state, sizeof(State));
    return fmi2OK;
}

/* A deserialized state, checked field by field into `out`; 0 and why if it is not valid. */
static int restore(State *out, const State *src, char *why, size_t len)
{
    char model_why[sizeof src->failure];
    if (!FMI2_STATE_VALID(src->machine) || src->machine == ST_FATAL ||
        (src->initialized != 0 && src->initialized != 1) ||
        (src->t_next_set != 0 && src->t_next_set != 1) || !isfinite(src->t_next) ||
        memchr(src->failure, '\0', sizeof src->failure) == NULL) {
        snprintf(why, len, "its protocol fields are out of range");
        return 0;
    }
    defaults(out);
    memcpy(out->R, src->R, sizeof out->R);
    memcpy(out->I, src->I, sizeof out->I);
    out->t_next_set = src->t_next_set;
    memcpy(out->failure, src->failure, sizeof out->failure);
    if (src->initialized) {
        if (src->machine == ST_INSTANTIATED || src->machine == ST_INIT_MODE) {
            snprintf(why, len, "its protocol fields are out of range");
            return 0;
        }
        /* the design from the state's own parameters, then its dynamics, each checked */
        out->t_next = src->t_next;
        if (!model_exit_initialization(out, model_why, sizeof model_why)) {
            snprintf(why, len, "its parameters are not valid: %s", model_why);
            return 0;
        }
        if (!model_restore(out, src, model_why, sizeof model_why)) {
            snprintf(why, len, "%s", model_why);
            return 0;
        }
        out->initialized = 1;
    } else if (src->machine != ST_INSTANTIATED && src->machine != ST_INIT_MODE &&
               src->machine != ST_ERROR) {
        snprintf(why, len, "its protocol fields are out of range");
        return 0;
    }
    out->t_next = src->t_next;
    out->machine = src->machine;
    return 1;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    unsigned version, n;
    unsigned long long sum;
    char why[400];
    State *copy, *raw;
    BEGIN(fmi2DeSerializeFMUstate);
    if (!bytes || !state) return failf(in, "fmi2DeSerializeFMUstate: NULL bytes or state pointer");
    if (size != HEADER_SIZE + sizeof(State) || memcmp(bytes, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0)
        return failf(in, "fmi2DeSerializeFMUstate: not a serialized state of this FMU (%zu bytes, "
                     "expected %zu starting with " SERIAL_MAGIC ")", size,
                     (size_t)(HEADER_SIZE + sizeof(State)));
    memcpy(&version, bytes + sizeof SERIAL_MAGIC, sizeof version);
    memcpy(&n, bytes + sizeof SERIAL_MAGIC + sizeof version + GUID_SIZE, sizeof n);
    memcpy(&sum, bytes + HEADER_SIZE - sizeof sum, sizeof sum);
    if (version != SERIAL_VERSION || n != sizeof(State) ||
        memcmp(bytes + sizeof SERIAL_MAGIC + sizeof version, MODEL_GUID, GUID_SIZE) != 0)
        return failf(in, "fmi2DeSerializeFMUstate: a state of another FMU or version (format %u, "
                     "expected %u; the GUID must be " MODEL_GUID ")", version, SERIAL_VERSION);
    if (sum != checksum((const unsigned char *)bytes + HEADER_SIZE, sizeof(State)))
        return failf(in, "fmi2DeSerializeFMUstate: the state is damaged (truncated or altered: its "
                     "checksum does not match)");
    raw = (State *)malloc(sizeof(State));
    copy = *state ? (State *)*state : (State *)malloc(sizeof(State));
    if (!raw || !copy) {
        free(raw);
        if (copy != *state) free(copy);
        return failf(in, "fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(raw, bytes + HEADER_SIZE, sizeof(State));
    if (!restore(copy, raw, why, sizeof why)) {
        free(raw);
        if (copy != *state) free(copy);
        return failf(in, "fmi2DeSerializeFMUstate: the state is not valid: %s", why);
    }
    free(raw);
    *state = copy;
    return fmi2OK;
}
