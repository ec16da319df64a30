/*
 * The Python flavour's FMI 3.0 binding: an FMI 3.0 co-simulation (and, for the controller,
 * Scheduled Execution) FMU in front of the same Python slave as the FMI 2.0 FMU.
 *
 * This file becomes binaries/x86_64-linux/<modelIdentifier>.so of each FMI 3.0 Python FMU.
 * Beside it travel the FMI 2.0 shim (fmi2_shim.c, as fmi2-shim.so) and pythonfmu's library
 * (libpythonfmu-export.so), which the shim loads: this binding speaks FMI 2.0 to the shim, and
 * so keeps every one of the shim's corrections of pythonfmu (statuses, logging, resources,
 * exit, a host without Python, the value block's fast path). pythonfmu has no FMI 3.0, and
 * pythonfmu3 has no Clocks (fmi3SetClock, fmi3GetClock and fmi3ActivateModelPartition are not
 * implemented there): the FMI 3.0 protocol is this file's.
 *
 * It behaves as the native flavour's FMI 3.0 binding (native/fmi3/fmi3_native.c; the same
 * model-independent code, fmi3_helpers.h and fmi3_generic.h, and the same state machine,
 * fmi3_states.h): the same variables and value references, `time` after them and the Clock
 * `sample` after it, the same refusals with the same wording, and the three ways of running
 * the controller:
 *
 * (a) eventModeUsed = false: fmi3DoStep is the slave's fmi2DoStep, which samples at the ticks
 *     in [t, t + h) exactly as in the FMI 2.0 FMU.
 * (b) eventModeUsed = true: fmi3DoStep only advances time (a tick not activated is refused);
 *     at an activated tick the sample is one slave step from the tick to the next one, which
 *     holds exactly that tick: the slave's own sampling, on the inputs set before it. Reading
 *     a clocked variable before fmi3UpdateDiscreteStates computes the sample tentatively: the
 *     slave's state before it is kept, and an input set again restores it (event iteration).
 * (c) Scheduled Execution: fmi3ActivateModelPartition(sample, t_k) is that slave step.
 * The slave steps by the ticks t0 + k Ts (its own clock's instants), so its samples are those
 * of (a) and of the FMI 2.0 FMU, bit for bit.
 *
 * In Instantiated the getters read the slave before initialization (outputs and calculated
 * parameters as initialization would make them), through the shim's one private function
 * msfmu_get_instantiated (FMI 2.0 has no getters in that state). Messages of the slave and of
 * the shim name the FMI 3.0 function called (not the FMI 2.0 one the shim forwarded).
 *
 * The FMU state is the shim's (pythonfmu's, with its own header and checksum) with this
 * binding's fields; serialized: a header (magic "MSPY3", format, instantiation token, size,
 * checksum of all that follows), the fields, the shim's bytes.
 *
 * Build (python_fmu.py): gcc -shared -fPIC -O2 -I<fmpy>/c-code -I<generated layer.h>
 *     -I../native/fmi3 -I../native/fmi2 fmi3_python.c -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmi2FunctionTypes.h"
#include "layer.h"
#include "fmi3_states.h"
#include "fmi2_checksum.h"

#define SHIM_LIBRARY "fmi2-shim.so"

/* ---- the FMI 2.0 shim ------------------------------------------------------------------ */

#define SHIM_FUNCTIONS(X) \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) \
    X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) \
    X(fmi2DoStep)

typedef fmi2Status GetInstantiatedTYPE(fmi2Component, char, const fmi2ValueReference[], size_t, void *);

static struct {
#define X(name) name##TYPE *name;
    SHIM_FUNCTIONS(X)
#undef X
    GetInstantiatedTYPE *get_instantiated;
    void *handle;
} shim;

/* Load the shim beside this binary (once); on failure write the reason to `why`. */
static int load_shim(char *why, size_t len)
{
    Dl_info info;
    char path[4096];
    const char *slash;
    if (shim.handle) return 1;
    if (!dladdr((void *)&load_shim, &info) || !info.dli_fname) {
        snprintf(why, len, "cannot locate its own binary (dladdr failed)");
        return 0;
    }
    slash = strrchr(info.dli_fname, '/');
    snprintf(path, sizeof path, "%.*s/%s", slash ? (int)(slash - info.dli_fname) : 1,
             slash ? info.dli_fname : ".", SHIM_LIBRARY);
    shim.handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!shim.handle) {
        snprintf(why, len, "cannot load the FMI 2.0 shim %s: %s", path, dlerror());
        return 0;
    }
#define X(name) \
    shim.name = (name##TYPE *)dlsym(shim.handle, #name); \
    if (!shim.name) { snprintf(why, len, "%s lacks %s", path, #name); shim.handle = NULL; return 0; }
    SHIM_FUNCTIONS(X)
#undef X
    shim.get_instantiated = (GetInstantiatedTYPE *)dlsym(shim.handle, "msfmu_get_instantiated");
    if (!shim.get_instantiated) {
        snprintf(why, len, "%s lacks msfmu_get_instantiated", path);
        shim.handle = NULL;
        return 0;
    }
    return 1;
}

/* ---- one instance ---------------------------------------------------------------------- */

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[256];
    int categories;            /* the categories logged (0: logging off) */
    int machine;               /* the FMI 3.0 state (fmi3_states.h) */
    char failure[600];         /* why it is in the error state */
    fmi2Component c;           /* the shim's instance */
    fmi2CallbackFunctions callbacks;
    const char *calling;       /* the FMI 3.0 function being called (messages name it) */
    double sampling_at;        /* the tick being sampled (NaN: none), for messages */
    int interface;             /* IF_CO_SIMULATION or IF_SCHEDULED */
    int event_mode_used;
    int initialized;
    int inner_started;         /* the slave has entered initialization (FMI 2.0 getters work) */
    double t_next;             /* the communication point reached */
    int stop_set;
    double stop;
    double t0, Ts;             /* the Clock: ticks t0 + k Ts (Ts once initialized) */
    double k;                  /* ticks sampled (an integer) */
    double inner_t;            /* the slave's communication point ((b), (c): the next tick) */
    int clock_active;          /* (b): sample activated in this Event Mode, not yet updated */
    int clock_computed;        /* (b): its tentative sample is in the slave */
    fmi2FMUstate before;       /* (b): the slave's state before the tentative sample */
    double before_t;
    double interval_reported;  /* the interval fmi3GetInterval* last reported (NaN: none) */
} Instance;

enum { IF_CO_SIMULATION = 1, IF_SCHEDULED = 2 };

#define VR_TIME ((fmi3ValueReference)N_VARS)
#if defined(MODEL_CONTROLLER)
#define HAS_CLOCK 1
#define VR_SAMPLE ((fmi3ValueReference)N_VARS + 1u)
#else
#define HAS_CLOCK 0
#define VR_SAMPLE ((fmi3ValueReference)-1)
#endif

#define MACHINE(in) ((in)->machine)
#define FAILURE(in) ((in)->failure)
#define NOTE_CALL(in, function) ((in)->calling = (function))   /* messages of the slave name it */
#include "fmi3_helpers.h"

/* A call of the shim failed: the slave or the shim logged why (through relay). */
static fmi3Status inner_failed(Instance *in, fmi2Status status)
{
    in->machine = status == fmi2Fatal ? ST_FATAL : ST_ERROR;
    return status == fmi2Fatal ? fmi3Fatal : fmi3Error;
}

#define INNER(call)                                                       \
    do {                                                                  \
        fmi2Status status_ = shim.call;                                   \
        if (status_ > fmi2Warning) return inner_failed(in, status_);      \
    } while (0)

/* The shim's logger: one line of the slave's or the shim's, as the FMI 3.0 FMU says it. Its
 * text is "<instance>: <fmi2 function>: <reason>"; the FMI 2.0 function becomes the FMI 3.0
 * function called (and "the sample at t = ..." when the call sampled). */
static void relay(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                  fmi2String category, fmi2String message, ...)
{
    Instance *in = (Instance *)env;
    char text[1400], out[1600];
    const char *rest = text, *colon;
    size_t prefix = strlen(in->name);
    int renamed = 0;
    va_list args;
    (void)instanceName; (void)category;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    if (strncmp(rest, in->name, prefix) == 0 && strncmp(rest + prefix, ": ", 2) == 0) rest += prefix + 2;
    if (in->calling && strncmp(rest, "fmi2", 4) == 0 && (colon = strstr(rest, ": ")) != NULL &&
        !memchr(rest, ' ', (size_t)(colon - rest))) {
        rest = colon + 2;             /* "fmi2DoStep: why" -> "<the FMI 3.0 call>: why" */
        renamed = 1;
    }
    if (renamed && !isnan(in->sampling_at))
        snprintf(out, sizeof out, "%s: the sample at t = %.17g: %s", in->calling, in->sampling_at, rest);
    else if (renamed)
        snprintf(out, sizeof out, "%s: %s", in->calling, rest);
    else
        snprintf(out, sizeof out, "%s", rest);
    if (status >= fmi2Error) snprintf(in->failure, sizeof in->failure, "%s", out);
    say(in, status > fmi2Fatal ? fmi3Error : (fmi3Status)status, "%s: %s", in->name, out);
}

static void defaults(Instance *in)
{
    in->machine = ST_INSTANTIATED;
    in->failure[0] = '\0';
    in->initialized = in->inner_started = 0;
    in->t_next = in->t0 = in->inner_t = in->before_t = 0.0;
    in->Ts = NAN;
    in->k = 0.0;
    in->stop_set = 0;
    in->stop = 0.0;
    in->clock_active = in->clock_computed = 0;
    in->interval_reported = NAN;
    in->sampling_at = NAN;
}

/* ---- the controller's Clock `sample` --------------------------------------------------- */

static int is_clocked(fmi3ValueReference vr) { return vr < (fmi3ValueReference)N_VARS && VARS[vr].clocked; }

#if HAS_CLOCK
static double next_tick(const Instance *in) { return in->t0 + in->k * in->Ts; }

static int at_tick(const Instance *in, double t) { return fabs(t - next_tick(in)) <= 1e-6 * in->Ts; }

/* The next tick's sample: one slave step from it to the tick after (which holds that tick
 * alone), with the inputs set; the slave's time steps from tick to tick. */
static int sample_now(Instance *in)
{
    double h = in->t0 + (in->k + 1.0) * in->Ts - in->inner_t;
    fmi2Status status;
    in->sampling_at = next_tick(in);
    status = shim.fmi2DoStep(in->c, in->inner_t, h, fmi2False);
    in->sampling_at = NAN;
    if (status > fmi2Warning) {
        inner_failed(in, status);
        return 0;
    }
    in->inner_t += h;
    return 1;
}

/* (b): a tentative sample is dropped (an input is set again, or the state is saved). */
static int drop_tentative(Instance *in)
{
    fmi2Status status;
    if (!in->clock_computed) return 1;
    status = shim.fmi2SetFMUstate(in->c, in->before);
    if (status > fmi2Warning) {
        inner_failed(in, status);
        return 0;
    }
    in->inner_t = in->before_t;
    in->clock_computed = 0;
    return 1;
}
#else
static int drop_tentative(Instance *in) { (void)in; return 1; }
#endif

/* ---- lifecycle --------------------------------------------------------------------- */

#include "fmi3_generic.h"

/* "file://" + the folder, percent-encoded (the shim takes a file URI). */
static void file_uri(const char *path, char *uri, size_t len)
{
    static const char hex[] = "0123456789ABCDEF";
    size_t j = 0;
    const unsigned char *p;
    j = (size_t)snprintf(uri, len, "file://");
    for (p = (const unsigned char *)path; *p && j + 4 < len; ++p) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
            strchr("/-._~", *p))
            uri[j++] = (char)*p;
        else {
            uri[j++] = '%';
            uri[j++] = hex[*p >> 4];
            uri[j++] = hex[*p & 15];
        }
    }
    uri[j] = '\0';
}

static Instance *make(const char *function, fmi3String instanceName, fmi3String instantiationToken,
                      fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                      fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, int interface,
                      int event_mode_used)
{
    char why[4800], uri[8192];
    Instance *in;
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        snprintf(why, sizeof why, "%s: the instantiationToken is not this FMU's " MODEL_GUID, function);
        refuse(logMessage, env, loggingOn, why);
        return NULL;
    }
    if (!resourcePath || !*resourcePath) {
        snprintf(why, sizeof why, "%s: resourcePath must be this FMU's resources folder (the Python "
                 "flavour runs the slave script and package it holds)", function);
        refuse(logMessage, env, loggingOn, why);
        return NULL;
    }
    if (!load_shim(why, sizeof why)) {
        char line[sizeof why + 100];
        snprintf(line, sizeof line, "%s: %s", function, why);
        refuse(logMessage, env, loggingOn, line);
        return NULL;
    }
    in = (Instance *)calloc(1, sizeof *in);
    if (!in) {
        refuse(logMessage, env, loggingOn, "out of memory");
        return NULL;
    }
    in->env = env;
    in->log = logMessage;
    snprintf(in->name, sizeof in->name, "%s", instanceName ? instanceName : "");
    in->categories = loggingOn ? ALL_CATEGORIES : 0;
    in->interface = interface;
    in->event_mode_used = event_mode_used;
    defaults(in);
    in->callbacks.logger = relay;
    in->callbacks.allocateMemory = calloc;
    in->callbacks.freeMemory = free;
    in->callbacks.componentEnvironment = in;
    in->calling = function;
    file_uri(resourcePath, uri, sizeof uri);
    in->c = shim.fmi2Instantiate(in->name, fmi2CoSimulation, MODEL_GUID, uri, &in->callbacks,
                                 visible ? fmi2True : fmi2False, fmi2True);
    in->calling = NULL;
    if (!in->c) {
        free(in);
        return NULL;                  /* the shim logged why (through relay) */
    }
    return in;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    /* never called: no output or countdown Clocks, one model partition activated synchronously */
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (!HAS_CLOCK)
        return refuse(logMessage, env, loggingOn, "fmi3InstantiateScheduledExecution: this FMU is "
                      "for co-simulation only (modelDescription.xml has no <ScheduledExecution>: "
                      "the plant has no Clock)");
    return make("fmi3InstantiateScheduledExecution", instanceName, instantiationToken, resourcePath,
                visible, loggingOn, env, logMessage, IF_SCHEDULED, 0);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)earlyReturnAllowed;  /* fmi3DoStep never returns early: either is fine */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;  /* never called: providesIntermediateUpdate is false */
    if (nRequiredIntermediateVariables)
        return refuse(logMessage, env, loggingOn, "fmi3InstantiateCoSimulation: "
                      "requiredIntermediateVariables must be empty (providesIntermediateUpdate is "
                      "false: no variable has intermediateUpdate = true)");
    return make("fmi3InstantiateCoSimulation", instanceName, instantiationToken, resourcePath, visible,
                loggingOn, env, logMessage, IF_CO_SIMULATION, eventModeUsed ? 1 : 0);
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *in = (Instance *)instance;
    if (!in) return;
    in->calling = "fmi3FreeInstance";
    if (in->before) shim.fmi2FreeFMUstate(in->c, &in->before);
    shim.fmi2FreeInstance(in->c);
    free(in);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN(fmi3EnterInitializationMode);
    if (!isfinite(startTime))
        return failf(in, "fmi3EnterInitializationMode: startTime must be finite, got %g", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return failf(in, "fmi3EnterInitializationMode: stopTime must be >= startTime = %.17g, got %.17g",
                     startTime, stopTime);
    INNER(fmi2SetupExperiment(in->c, toleranceDefined ? fmi2True : fmi2False, tolerance, startTime,
                              stopTimeDefined ? fmi2True : fmi2False, stopTime));
    INNER(fmi2EnterInitializationMode(in->c));
    in->inner_started = 1;
    in->t_next = in->t0 = in->inner_t = startTime;
    in->stop_set = stopTimeDefined ? 1 : 0;
    in->stop = stopTime;
    in->machine = ST_INIT_MODE;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN(fmi3ExitInitializationMode);
    INNER(fmi2ExitInitializationMode(in->c));
#if HAS_CLOCK
    {
        fmi2ValueReference vr = VR_TS;
        INNER(fmi2GetReal(in->c, &vr, 1, &in->Ts));
    }
#endif
    in->initialized = 1;
    in->k = 0.0;
    in->clock_active = in->clock_computed = 0;
    in->machine = in->interface == IF_SCHEDULED ? ST_CLOCK_ACTIVATION
                  : in->event_mode_used ? ST_EVENT_MODE : ST_STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN(fmi3EnterEventMode);
    if (!in->event_mode_used)
        return fail(in, "fmi3EnterEventMode: the instance was made with eventModeUsed = false");
    in->machine = ST_EVENT_MODE;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    BEGIN(fmi3UpdateDiscreteStates);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return fail(in, "fmi3UpdateDiscreteStates: NULL output pointer");
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
#if HAS_CLOCK
    /* sample active: its sample with the current inputs (or the tentative one), committed; the
     * Clock deactivated. The next time event is the next tick. */
    if (in->clock_active) {
        if (!in->clock_computed && !sample_now(in)) return fmi3Error;
        in->k += 1.0;
        in->clock_active = in->clock_computed = 0;
    }
    *nextEventTimeDefined = fmi3True;
    *nextEventTime = next_tick(in);
#endif
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN(fmi3EnterStepMode);
    if (in->clock_active)
        return failf(in, "fmi3EnterStepMode: sample was activated at t = %.17g and "
                     "fmi3UpdateDiscreteStates was not called (it must be called at least once per "
                     "super-dense time instant: it ends the Clock's activation)", in->t_next);
    in->machine = ST_STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN(fmi3Terminate);
    if (!drop_tentative(in)) return fmi3Error;
    INNER(fmi2Terminate(in->c));
    in->machine = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN(fmi3Reset);
    INNER(fmi2Reset(in->c));
    if (in->before) shim.fmi2FreeFMUstate(in->c, &in->before);
    defaults(in);
    return fmi3OK;
}

/* ---- variables ------------------------------------------------------------------- */

static int find(fmi3ValueReference vr, char type)
{
    return vr < (fmi3ValueReference)N_VARS && VARS[vr].type == type;
}

/* Read from the slave: before it entered initialization (Instantiated, or the error state from
 * there) with the shim's msfmu_get_instantiated, otherwise with the FMI 2.0 getter. `time` (only in Float64s) is this binding's. */
static fmi3Status read_values(Instance *in, char type, const fmi3ValueReference vr[], size_t nvr,
                              void *values)
{
    fmi2Status status;
    size_t k;
    int with_time = 0;
    for (k = 0; k < nvr; ++k)
        if (vr[k] == VR_TIME) with_time = 1;
    if (with_time) {                  /* one at a time, time from here */
        for (k = 0; k < nvr; ++k) {
            fmi3Status one;
            if (vr[k] == VR_TIME) {
                ((double *)values)[k] = in->t_next;
                continue;
            }
            one = read_values(in, type, vr + k, 1, (double *)values + k);
            if (one != fmi3OK) return one;
        }
        return fmi3OK;
    }
    if (type == 'R' && in->machine == ST_ERROR && !in->initialized)
        status = shim.get_instantiated(in->c, 'r', vr, nvr, values);   /* as they are, as native */
    else if (!in->inner_started)
        status = shim.get_instantiated(in->c, type, vr, nvr, values);
    else if (type == 'R')
        status = shim.fmi2GetReal(in->c, vr, nvr, (fmi2Real *)values);
    else
        status = shim.fmi2GetInteger(in->c, vr, nvr, (fmi2Integer *)values);
    if (status > fmi2Warning) return inner_failed(in, status);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    size_t k;
    int clocked = 0;
    BEGIN_MASK(fmi3GetFloat64, MASK_GET);
    if (!arrays(in, "fmi3GetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; ++k) {
        if (vr[k] != VR_TIME && !find(vr[k], 'R'))
            return failf(in, "fmi3GetFloat64: %u is not the value reference of a Float64", vr[k]);
        if (is_clocked(vr[k])) clocked = 1;
    }
#if HAS_CLOCK
    /* (b): the first read of a clocked variable at an active tick computes the sample from the
     * inputs set, tentatively (the slave's state before it is kept) */
    if (clocked && in->machine == ST_EVENT_MODE && in->clock_active && !in->clock_computed) {
        fmi2Status status = shim.fmi2GetFMUstate(in->c, &in->before);
        if (status > fmi2Warning) return inner_failed(in, status);
        in->before_t = in->inner_t;
        if (!sample_now(in)) return fmi3Error;
        in->clock_computed = 1;
    }
#else
    (void)clocked;
#endif
    return read_values(in, 'R', vr, nvr, values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    size_t k;
    BEGIN_MASK(fmi3GetInt32, MASK_GET);
    if (!arrays(in, "fmi3GetInt32", vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; ++k)
        if (!find(vr[k], 'I'))
            return failf(in, "fmi3GetInt32: %u is not the value reference of an Int32", vr[k]);
    return read_values(in, 'I', vr, nvr, values);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues)
{
    size_t k;
    fmi2Boolean small[16], *ints = small;
    fmi2Status status;
    BEGIN_MASK(fmi3GetBoolean, MASK_GET);
    if (!arrays(in, "fmi3GetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; ++k)
        if (!find(vr[k], 'B'))
            return failf(in, "fmi3GetBoolean: %u is not the value reference of a Boolean", vr[k]);
    if (nvr > 16 && !(ints = (fmi2Boolean *)malloc(nvr * sizeof *ints)))
        return failf(in, "fmi3GetBoolean: out of memory");
    status = !in->inner_started ? shim.get_instantiated(in->c, 'B', vr, nvr, ints)
                                            : shim.fmi2GetBoolean(in->c, vr, nvr, ints);
    for (k = 0; status <= fmi2Warning && k < nvr; ++k) values[k] = ints[k] ? fmi3True : fmi3False;
    if (ints != small) free(ints);
    if (status > fmi2Warning) return inner_failed(in, status);
    return fmi3OK;
}

/* A value may be set: the right type, not computed by the FMU, and a parameter only before
 * initialization ends (all parameters are fixed). */
static int settable(Instance *in, const char *function, fmi3ValueReference vr, char type,
                    const char *what)
{
    if (vr == VR_TIME) {
        failf(in, "%s: time is the independent variable: it cannot be set", function);
        return 0;
    }
    if (!find(vr, type)) {
        failf(in, "%s: %u is not the value reference of %s", function, vr, what);
        return 0;
    }
    if (VARS[vr].causality == CAUS_OUTPUT || VARS[vr].causality == CAUS_CALCULATED) {
        failf(in, "%s: %s is computed by the FMU (%s): it cannot be set", function, VARS[vr].name,
              VARS[vr].causality == CAUS_OUTPUT ? "output" : "calculatedParameter");
        return 0;
    }
    if (VARS[vr].causality == CAUS_PARAMETER && in->machine != ST_INSTANTIATED &&
        in->machine != ST_INIT_MODE) {
        failf(in, "%s: %s is a fixed parameter, set only before initialization ends", function,
              VARS[vr].name);
        return 0;
    }
    return 1;
}

#define CHECK_SETTABLE(function, letter, what)                                        \
    do {                                                                              \
        size_t k_;                                                                    \
        if (!arrays(in, #function, vr, nvr, values, nValues)) return fmi3Error;       \
        for (k_ = 0; k_ < nvr; ++k_)                                                  \
            if (!settable(in, #function, vr[k_], letter, what)) return fmi3Error;     \
        if (nvr && !drop_tentative(in)) return fmi3Error;  /* (b): computed again */  \
    } while (0)

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    BEGIN_MASK(fmi3SetFloat64, MASK_SET);
    CHECK_SETTABLE(fmi3SetFloat64, 'R', "a Float64");
    INNER(fmi2SetReal(in->c, vr, nvr, values));
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    BEGIN_MASK(fmi3SetInt32, MASK_SET);
    CHECK_SETTABLE(fmi3SetInt32, 'I', "an Int32");
    INNER(fmi2SetInteger(in->c, vr, nvr, values));
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    size_t k;
    fmi2Boolean small[16], *ints = small;
    fmi2Status status;
    BEGIN_MASK(fmi3SetBoolean, MASK_SET);
    CHECK_SETTABLE(fmi3SetBoolean, 'B', "a Boolean");
    if (nvr > 16 && !(ints = (fmi2Boolean *)malloc(nvr * sizeof *ints)))
        return failf(in, "fmi3SetBoolean: out of memory");
    for (k = 0; k < nvr; ++k) ints[k] = values[k] ? fmi2True : fmi2False;
    status = shim.fmi2SetBoolean(in->c, vr, nvr, ints);
    if (ints != small) free(ints);
    if (status > fmi2Warning) return inner_failed(in, status);
    return fmi3OK;
}

/* ---- Clocks ------------------------------------------------------------------------ */

/* The interval of sample: the parameter Ts (as set, in Initialization Mode; the law's after). */
static int interval_of(Instance *in, const char *function, double *ts)
{
#if HAS_CLOCK
    char x[40];
    if (in->initialized) *ts = in->Ts;
    else {
        fmi2ValueReference vr = VR_TS;
        fmi2Status status = shim.fmi2GetReal(in->c, &vr, 1, ts);
        if (status > fmi2Warning) {
            inner_failed(in, status);
            return 0;
        }
    }
    if (isfinite(*ts) && *ts > 0.0) return 1;
    snprintf(x, sizeof x, "%.17g", *ts);
    failf(in, "%s: the interval of sample is the parameter Ts, which must be > 0, got %s", function, x);
#else
    (void)function; *ts = 0.0;
    failf(in, "%s: this FMU has no clocks", function);
#endif
    return 0;
}

#define T_NOW(in) ((in)->t_next)
#define T0(in) ((in)->t0)
#define TS(in) ((in)->Ts)
#include "fmi3_clock.h"

/* ---- stepping ---------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    BEGIN(fmi3DoStep);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(in, "fmi3DoStep: NULL output pointer");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = in->t_next;
    if (!isfinite(t)) return failf(in, "fmi3DoStep: expected a finite currentCommunicationPoint, got %g", t);
    if (!(h > 0.0) || !isfinite(h))
        return failf(in, "fmi3DoStep: expected communicationStepSize > 0, got %.17g", h);
    if (fabs(t - in->t_next) > 1e-9 * (h + fabs(t)))
        return failf(in, "fmi3DoStep: expected currentCommunicationPoint = %.17g, got %.17g",
                     in->t_next, t);
    if (in->stop_set && t + h > in->stop + 1e-9 * (h + fabs(in->stop)))
        return failf(in, "fmi3DoStep: the step from %.17g by %.17g ends after stopTime = %.17g",
                     t, h, in->stop);
#if HAS_CLOCK
    if (in->event_mode_used) {
        /* (b): the ticks are the importer's; the step only advances time, u held */
        if (next_tick(in) < t + h - 1e-6 * in->Ts)
            return failf(in, "fmi3DoStep: the step from %.17g by %.17g passes the tick of sample at "
                         "%.17g, which was not activated (eventModeUsed = true: the importer "
                         "activates the input Clock sample with fmi3SetClock in Event Mode at each "
                         "tick t0 + k Ts)", t, h, next_tick(in));
        in->t_next = t + h;
        *lastSuccessfulTime = in->t_next;
        return fmi3OK;
    }
#endif
    INNER(fmi2DoStep(in->c, t, h, noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False));
    in->t_next = t + h;
    *lastSuccessfulTime = in->t_next;
    return fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    BEGIN(fmi3ActivateModelPartition);
    if (!HAS_CLOCK || clockReference != VR_SAMPLE)
        return not_a_clock(in, "fmi3ActivateModelPartition", clockReference);
#if HAS_CLOCK
    if (!activation_ok(in, activationTime)) return fmi3Error;
    if (!sample_now(in)) return fmi3Error;
    in->k += 1.0;
    in->t_next = activationTime;
#else
    (void)activationTime;
#endif
    return fmi3OK;
}

/* ---- FMU state ---------------------------------------------------------------------- */

/* This binding's part of an FMU state (serialized as it is, after the header). */
typedef struct {
    unsigned magic;
    int machine, interface, initialized, inner_started, stop_set, clock_active;
    double t_next, stop, t0, Ts, k, inner_t;
    char failure[600];
} Fields;

typedef struct {
    Fields f;
    fmi2FMUstate inner;       /* the shim's state */
} Snapshot;

#define STATE_MAGIC3 0x4d535033u
#define SERIAL_MAGIC "MSPY3"
#define SERIAL_VERSION 1u
#define TOKEN_SIZE (sizeof MODEL_GUID)
#define HEADER_SIZE (sizeof SERIAL_MAGIC + sizeof(unsigned) + TOKEN_SIZE + sizeof(unsigned) \
                     + sizeof(unsigned long long))

static Snapshot *snapshot_of(fmi3FMUState state)
{
    Snapshot *s = (Snapshot *)state;
    return s && s->f.magic == STATE_MAGIC3 ? s : NULL;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    Snapshot *snap;
    Fields *f;
    fmi2FMUstate inner = NULL;
    BEGIN_MASK(fmi3GetFMUState, MASK_FMU_STATE);
    if (!state) return failf(in, "fmi3GetFMUState: NULL state pointer");
    if (*state && !snapshot_of(*state)) return failf(in, "fmi3GetFMUState: not a state of this FMU");
    if (!drop_tentative(in)) return fmi3Error;     /* a state holds no tentative sample */
    snap = *state ? snapshot_of(*state) : NULL;
    if (snap) inner = snap->inner;
    INNER(fmi2GetFMUstate(in->c, &inner));
    if (!snap && !(snap = (Snapshot *)calloc(1, sizeof *snap))) {
        shim.fmi2FreeFMUstate(in->c, &inner);
        return failf(in, "fmi3GetFMUState: out of memory");
    }
    f = &snap->f;
    memset(f, 0, sizeof *f);          /* padding too: a serialized state is checksummed whole */
    f->magic = STATE_MAGIC3;
    f->machine = in->machine;
    f->interface = in->interface;
    f->initialized = in->initialized;
    f->inner_started = in->inner_started;
    f->stop_set = in->stop_set;
    f->clock_active = in->clock_active;
    f->t_next = in->t_next;
    f->stop = in->stop;
    f->t0 = in->t0;
    f->Ts = in->Ts;
    f->k = in->k;
    f->inner_t = in->inner_t;
    memcpy(f->failure, in->failure, sizeof f->failure);
    snap->inner = inner;
    *state = snap;
    return fmi3OK;
}

#define INTERFACE_NAME(i) ((i) == IF_SCHEDULED ? "Scheduled Execution" : "co-simulation")

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    const Snapshot *snap = snapshot_of(state);
    const Fields *f;
    BEGIN_MASK(fmi3SetFMUState, MASK_FMU_STATE);
    if (!snap) return failf(in, "fmi3SetFMUState: not a state of this FMU");
    f = &snap->f;
    if (f->interface != in->interface)
        return failf(in, "fmi3SetFMUState: a state of a %s instance, and this one is for %s",
                     INTERFACE_NAME(f->interface), INTERFACE_NAME(in->interface));
    if (f->machine == ST_EVENT_MODE && !in->event_mode_used)
        return failf(in, "fmi3SetFMUState: a state in Event Mode, and this instance was made with "
                     "eventModeUsed = false");
    INNER(fmi2SetFMUstate(in->c, snap->inner));
    in->machine = f->machine;
    in->initialized = f->initialized;
    in->inner_started = f->inner_started;
    in->stop_set = f->stop_set;
    in->clock_active = f->clock_active;
    in->clock_computed = 0;
    in->t_next = f->t_next;
    in->stop = f->stop;
    in->t0 = f->t0;
    in->Ts = f->Ts;
    in->k = f->k;
    in->inner_t = f->inner_t;
    memcpy(in->failure, f->failure, sizeof in->failure);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    Snapshot *snap;
    BEGIN_MASK(fmi3FreeFMUState, MASK_FMU_STATE);
    if (!state || !*state) return fmi3OK;
    if (!(snap = snapshot_of(*state))) return failf(in, "fmi3FreeFMUState: not a state of this FMU");
    if (snap->inner) shim.fmi2FreeFMUstate(in->c, &snap->inner);
    snap->f.magic = 0;
    free(snap);
    *state = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    const Snapshot *snap = snapshot_of(state);
    size_t inner = 0;
    BEGIN_MASK(fmi3SerializedFMUStateSize, MASK_FMU_STATE);
    if (!snap || !size) return failf(in, "fmi3SerializedFMUStateSize: NULL state or size");
    INNER(fmi2SerializedFMUstateSize(in->c, snap->inner, &inner));
    *size = HEADER_SIZE + sizeof(Fields) + inner;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte bytes[],
                                 size_t size)
{
    const Snapshot *snap = snapshot_of(state);
    unsigned version = SERIAL_VERSION, n = (unsigned)sizeof(Fields);
    unsigned long long sum;
    size_t inner = 0;
    fmi3Byte *p = bytes;
    BEGIN_MASK(fmi3SerializeFMUState, MASK_FMU_STATE);
    if (!snap) return failf(in, "fmi3SerializeFMUState: not a state of this FMU");
    INNER(fmi2SerializedFMUstateSize(in->c, snap->inner, &inner));
    if (!bytes || size < HEADER_SIZE + sizeof(Fields) + inner)
        return failf(in, "fmi3SerializeFMUState: buffer of %zu bytes, %zu needed", size,
                     HEADER_SIZE + sizeof(Fields) + inner);
    INNER(fmi2SerializeFMUstate(in->c, snap->inner, (fmi2Byte *)bytes + HEADER_SIZE + sizeof(Fields),
                                inner));
    memcpy(p, SERIAL_MAGIC, sizeof SERIAL_MAGIC); p += sizeof SERIAL_MAGIC;
    memcpy(p, &version, sizeof version); p += sizeof version;
    memcpy(p, MODEL_GUID, TOKEN_SIZE); p += TOKEN_SIZE;
    memcpy(p, &n, sizeof n); p += sizeof n;
    memcpy(bytes + HEADER_SIZE, &snap->f, sizeof(Fields));
    sum = checksum((const unsigned char *)bytes + HEADER_SIZE, sizeof(Fields) + inner);
    memcpy(p, &sum, sizeof sum);
    return fmi3OK;
}

/* The fields of a deserialized state, checked: 0 if out of range. */
static int valid_fields(const Fields *f)
{
    int m = f->machine, se = f->interface == IF_SCHEDULED;
    if (f->interface != IF_CO_SIMULATION && !se) return 0;
    if (!FMI3_STATE_VALID(m) || m == ST_FATAL || m == ST_CONFIGURATION || m == ST_RECONFIGURATION ||
        m == ST_INTERMEDIATE_UPDATE || m == ST_CLOCK_UPDATE) return 0;
    if ((se && (m == ST_EVENT_MODE || m == ST_STEP_MODE)) || (!se && m == ST_CLOCK_ACTIVATION))
        return 0;
    if ((f->clock_active != 0 && f->clock_active != 1) || (f->clock_active && (!HAS_CLOCK || m != ST_EVENT_MODE)))
        return 0;
    if ((f->initialized != 0 && f->initialized != 1) || (f->stop_set != 0 && f->stop_set != 1) ||
        (f->inner_started != 0 && f->inner_started != 1) || (f->initialized && !f->inner_started) ||
        (m == ST_INIT_MODE && !f->inner_started) || (m == ST_INSTANTIATED && f->inner_started)) return 0;
    if (f->initialized && (m == ST_INSTANTIATED || m == ST_INIT_MODE)) return 0;
    if (!f->initialized && m != ST_INSTANTIATED && m != ST_INIT_MODE && m != ST_ERROR) return 0;
    if (!isfinite(f->t_next) || !isfinite(f->t0) || !isfinite(f->inner_t) ||
        (f->stop_set && !isfinite(f->stop)) || !(f->k >= 0.0 && f->k <= 9007199254740992.0) ||
        f->k != floor(f->k)) return 0;
    if (HAS_CLOCK && f->initialized && !(isfinite(f->Ts) && f->Ts > 0.0)) return 0;
    return memchr(f->failure, '\0', sizeof f->failure) != NULL;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[], size_t size,
                                   fmi3FMUState *state)
{
    unsigned version, n;
    unsigned long long sum;
    Snapshot *snap;
    Fields f;
    fmi2FMUstate inner = NULL;
    BEGIN_MASK(fmi3DeserializeFMUState, MASK_FMU_STATE);
    if (!bytes || !state) return failf(in, "fmi3DeserializeFMUState: NULL bytes or state pointer");
    if (*state && !snapshot_of(*state)) return failf(in, "fmi3DeserializeFMUState: not a state of this FMU");
    if (size <= HEADER_SIZE + sizeof(Fields) || memcmp(bytes, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0)
        return failf(in, "fmi3DeserializeFMUState: not a serialized state of this FMU (%zu bytes, "
                     "expected more than %zu starting with " SERIAL_MAGIC ")", size,
                     (size_t)(HEADER_SIZE + sizeof(Fields)));
    memcpy(&version, bytes + sizeof SERIAL_MAGIC, sizeof version);
    memcpy(&n, bytes + sizeof SERIAL_MAGIC + sizeof version + TOKEN_SIZE, sizeof n);
    memcpy(&sum, bytes + HEADER_SIZE - sizeof sum, sizeof sum);
    if (version != SERIAL_VERSION || n != sizeof(Fields) ||
        memcmp(bytes + sizeof SERIAL_MAGIC + sizeof version, MODEL_GUID, TOKEN_SIZE) != 0)
        return failf(in, "fmi3DeserializeFMUState: a state of another FMU or version (format %u, "
                     "expected %u; the instantiationToken must be " MODEL_GUID ")", version,
                     SERIAL_VERSION);
    if (sum != checksum((const unsigned char *)bytes + HEADER_SIZE, size - HEADER_SIZE))
        return failf(in, "fmi3DeserializeFMUState: the state is damaged (truncated or altered: its "
                     "checksum does not match)");
    memcpy(&f, bytes + HEADER_SIZE, sizeof f);
    if (f.magic != STATE_MAGIC3 || !valid_fields(&f))
        return failf(in, "fmi3DeserializeFMUState: the state is not valid: its protocol fields are "
                     "out of range");
    snap = *state ? snapshot_of(*state) : NULL;
    if (snap) inner = snap->inner;
    INNER(fmi2DeSerializeFMUstate(in->c, (const fmi2Byte *)bytes + HEADER_SIZE + sizeof(Fields),
                                  size - HEADER_SIZE - sizeof(Fields), &inner));
    if (!snap && !(snap = (Snapshot *)calloc(1, sizeof *snap))) {
        shim.fmi2FreeFMUstate(in->c, &inner);
        return failf(in, "fmi3DeserializeFMUState: out of memory");
    }
    snap->f = f;
    snap->inner = inner;
    *state = snap;
    return fmi3OK;
}
