/*
 * FMI 2.0 co-simulation plumbing of the native FMUs, shared by both models.
 *
 * Variables are addressed through model.h's tables (value reference -> type
 * and slot); the model (controller.c, plant.c) does the equations. Protocol
 * checks as in the Python flavour: fmi2DoStep rejects a step after a failure,
 * h <= 0 and a wrong communication point with an expected-versus-actual
 * message; an invalid parameter makes fmi2ExitInitializationMode return
 * fmi2Error naming it. Messages always reach the logger as "%s" arguments.
 * The FMU state is the State struct, copied; serialized with a header that
 * names the model and the struct size.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#define MODEL_DEFINE_TABLES
#include "model.h"

typedef struct {
    State st;
    fmi2CallbackFunctions cb;
    char name[256];
    fmi2Boolean logging;
} Instance;

#define SERIAL_MAGIC "MSFMU1"

static void say(Instance *in, fmi2Status status, const char *fmt, ...)
{
    char text[1024];
    va_list args;
    if (!in->cb.logger || (status < fmi2Warning && !in->logging)) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    in->cb.logger(in->cb.componentEnvironment, in->name, status,
                  status >= fmi2Error ? "logStatusError" : "logAll", "%s", text);
}

static fmi2Status fail(Instance *in, const char *function, const char *why)
{
    in->st.failed = 1;
    snprintf(in->st.failure, sizeof in->st.failure, "%s", why);
    say(in, fmi2Error, "%s: %s: %s", in->name, function, why);
    return fmi2Error;
}

static void defaults(State *s)
{
    int k;
    memset(s, 0, sizeof *s);   /* t_next = 0 until fmi2SetupExperiment */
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

/* ---- the design problem from the variables (native.h) -------------------------- */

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
        if (VARS[k].type == 'R' && VARS[k].causality == CAUS_PARAMETER &&
            !isfinite(s->R[VARS[k].slot])) {
            snprintf(why, len, "%s: must be a finite number, got %s", VARS[k].name,
                     number(s->R[VARS[k].slot], x, sizeof x));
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
        snprintf(why, len, "fmi2DoStep: inputs must be finite, got ");
        for (k = 0; k < n; ++k) {
            used = strlen(why);
            snprintf(why + used, len - used, "%s%s = %s", k ? ", " : "", VARS[src->vr[k]].name,
                     number(out[k], x, sizeof x));
        }
    }
    return !bad;
}

/* ---- lifecycle --------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    Instance *in;
    (void)resources;
    (void)visible;
    if (!cb || !cb->logger) return NULL;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, MODEL_GUID) != 0) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "%s",
                   type != fmi2CoSimulation ? "fmi2Instantiate: only co-simulation is supported"
                                            : "fmi2Instantiate: GUID does not match " MODEL_GUID);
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
    (void)n;
    (void)cats;
    ((Instance *)c)->logging = on;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    Instance *in = (Instance *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    in->st.t_next = start;
    in->st.t_next_set = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *in = (Instance *)c;
    char why[sizeof in->st.failure];
    if (!model_exit_initialization(&in->st, why, sizeof why)) {
        in->st.failed = 1;
        snprintf(in->st.failure, sizeof in->st.failure, "%s", why);
        say(in, fmi2Error, "%s: %s", in->name, why);
        return fmi2Error;
    }
    in->st.initialized = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *in = (Instance *)c;
    defaults(&in->st);
    return fmi2OK;
}

/* ---- variables ----------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    Instance *in = (Instance *)c;
    size_t k;
    for (k = 0; k < n; ++k) {
        int slot = find(vr[k], 'R');
        if (slot < 0) {
            say(in, fmi2Error, "%s: fmi2GetReal: %u is not the value reference of a Real",
                in->name, vr[k]);
            return fmi2Error;
        }
        v[k] = in->st.R[slot];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    Instance *in = (Instance *)c;
    size_t k;
    for (k = 0; k < n; ++k) {
        int slot = find(vr[k], 'I');
        if (slot < 0) {
            say(in, fmi2Error, "%s: fmi2GetInteger: %u is not the value reference of an Integer",
                in->name, vr[k]);
            return fmi2Error;
        }
        v[k] = in->st.I[slot];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    Instance *in = (Instance *)c;
    size_t k;
    for (k = 0; k < n; ++k) {
        int slot = find(vr[k], 'R');
        if (slot >= 0 && (VARS[vr[k]].causality == CAUS_OUTPUT || VARS[vr[k]].causality == CAUS_CALCULATED)) {
            say(in, fmi2Error, "%s: fmi2SetReal: %s is computed by the FMU (%s): it cannot be set",
                in->name, VARS[vr[k]].name,
                VARS[vr[k]].causality == CAUS_OUTPUT ? "output" : "calculatedParameter");
            return fmi2Error;
        }
        if (slot < 0 || (in->st.initialized && VARS[vr[k]].causality == CAUS_PARAMETER)) {
            if (slot < 0)
                say(in, fmi2Error, "%s: fmi2SetReal: %u is not the value reference of a Real",
                    in->name, vr[k]);
            else
                say(in, fmi2Error, "%s: fmi2SetReal: %s is a fixed parameter, set only before "
                    "initialization ends", in->name, VARS[vr[k]].name);
            return fmi2Error;
        }
        in->st.R[slot] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    Instance *in = (Instance *)c;
    size_t k;
    for (k = 0; k < n; ++k) {
        int slot = find(vr[k], 'I');
        if (slot >= 0 && (VARS[vr[k]].causality == CAUS_OUTPUT || VARS[vr[k]].causality == CAUS_CALCULATED)) {
            say(in, fmi2Error, "%s: fmi2SetInteger: %s is computed by the FMU (%s): it cannot be set",
                in->name, VARS[vr[k]].name,
                VARS[vr[k]].causality == CAUS_OUTPUT ? "output" : "calculatedParameter");
            return fmi2Error;
        }
        if (slot < 0 || (in->st.initialized && VARS[vr[k]].causality == CAUS_PARAMETER)) {
            if (slot < 0)
                say(in, fmi2Error, "%s: fmi2SetInteger: %u is not the value reference of an Integer",
                    in->name, vr[k]);
            else
                say(in, fmi2Error, "%s: fmi2SetInteger: %s is a fixed parameter, set only before "
                    "initialization ends", in->name, VARS[vr[k]].name);
            return fmi2Error;
        }
        in->st.I[slot] = v[k];
    }
    return fmi2OK;
}

static fmi2Status no_such(fmi2Component c, const char *function)
{
    Instance *in = (Instance *)c;
    say(in, fmi2Error, "%s: %s: this FMU has no variable of that type", in->name, function);
    return fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ (void)vr; (void)v; return n ? no_such(c, "fmi2GetBoolean") : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ (void)vr; (void)v; return n ? no_such(c, "fmi2GetString") : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ (void)vr; (void)v; return n ? no_such(c, "fmi2SetBoolean") : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ (void)vr; (void)v; return n ? no_such(c, "fmi2SetString") : fmi2OK; }

/* ---- stepping ---------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Instance *in = (Instance *)c;
    char why[sizeof in->st.failure];
    (void)noSetPrior;
    if (in->st.failed) {
        snprintf(why, sizeof why, "fmi2DoStep: instance is in the error state: %s", in->st.failure);
        say(in, fmi2Error, "%s: %s", in->name, why);
        return fmi2Error;
    }
    if (!in->st.initialized) return fail(in, "fmi2DoStep", "fmi2DoStep before initialization ended");
    if (!isfinite(t)) {
        snprintf(why, sizeof why, "expected a finite currentCommunicationPoint, got %g", t);
        return fail(in, "fmi2DoStep", why);
    }
    if (!(h > 0.0) || !isfinite(h)) {
        snprintf(why, sizeof why, "expected communicationStepSize > 0, got %.17g", h);
        return fail(in, "fmi2DoStep", why);
    }
    if (!in->st.t_next_set) {
        in->st.t_next = t;
        in->st.t_next_set = 1;
    } else if (fabs(t - in->st.t_next) > 1e-9 * (h + fabs(t))) {
        snprintf(why, sizeof why, "expected currentCommunicationPoint = %.17g, got %.17g",
                 in->st.t_next, t);
        return fail(in, "fmi2DoStep", why);
    }
    if (!model_do_step(&in->st, t, h, why, sizeof why)) {
        in->st.failed = 1;
        snprintf(in->st.failure, sizeof in->st.failure, "%s", why);
        say(in, fmi2Error, "%s: %s", in->name, why);
        return fmi2Error;
    }
    in->st.t_next = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

static fmi2Status no_status(fmi2Component c)
{
    Instance *in = (Instance *)c;
    say(in, fmi2Error, "%s: fmi2Get*Status: fmi2DoStep never returns fmi2Pending", in->name);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{ (void)k; (void)v; return no_status(c); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    Instance *in = (Instance *)c;
    if (k == fmi2LastSuccessfulTime) {
        *v = in->st.t_next;
        return fmi2OK;
    }
    return no_status(c);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ (void)k; (void)v; return no_status(c); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    Instance *in = (Instance *)c;
    if (k == fmi2Terminated) {
        *v = fmi2False;
        return fmi2OK;
    }
    return no_status(in);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ (void)k; (void)v; return no_status(c); }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    (void)vr; (void)n; (void)order; (void)v;
    say((Instance *)c, fmi2Error, "%s: fmi2SetRealInputDerivatives: canInterpolateInputs is false",
        ((Instance *)c)->name);
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    (void)vr; (void)n; (void)order; (void)v;
    say((Instance *)c, fmi2Error, "%s: fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0",
        ((Instance *)c)->name);
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    say((Instance *)c, fmi2Error, "%s: fmi2GetDirectionalDerivative: not provided",
        ((Instance *)c)->name);
    return fmi2Error;
}

/* ---- FMU state ---------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Instance *in = (Instance *)c;
    State *copy = *state ? (State *)*state : (State *)malloc(sizeof(State));
    if (!copy) return fmi2Error;
    *copy = in->st;
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    Instance *in = (Instance *)c;
    if (!state) return fail(in, "fmi2SetFMUstate", "no state given");
    in->st = *(State *)state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)c;
    if (state) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

#define HEADER_SIZE (sizeof SERIAL_MAGIC + sizeof MODEL_GUID + sizeof(size_t))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    (void)c;
    (void)state;
    *size = HEADER_SIZE + sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    size_t n = sizeof(State);
    Instance *in = (Instance *)c;
    if (size < HEADER_SIZE + n) return fail(in, "fmi2SerializeFMUstate", "buffer too small");
    memcpy(bytes, SERIAL_MAGIC, sizeof SERIAL_MAGIC);
    memcpy(bytes + sizeof SERIAL_MAGIC, MODEL_GUID, sizeof MODEL_GUID);
    memcpy(bytes + sizeof SERIAL_MAGIC + sizeof MODEL_GUID, &n, sizeof n);
    memcpy(bytes + HEADER_SIZE, state, n);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    Instance *in = (Instance *)c;
    size_t n;
    State *copy;
    if (size != HEADER_SIZE + sizeof(State) || memcmp(bytes, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0
        || memcmp(bytes + sizeof SERIAL_MAGIC, MODEL_GUID, sizeof MODEL_GUID) != 0) {
        return fail(in, "fmi2DeSerializeFMUstate",
                    "not a state of this FMU (model, GUID or size differ)");
    }
    memcpy(&n, bytes + sizeof SERIAL_MAGIC + sizeof MODEL_GUID, sizeof n);
    copy = *state ? (State *)*state : (State *)malloc(sizeof(State));
    if (!copy || n != sizeof(State)) return fail(in, "fmi2DeSerializeFMUstate", "bad state size");
    memcpy(copy, bytes + HEADER_SIZE, n);
    *state = copy;
    return fmi2OK;
}
