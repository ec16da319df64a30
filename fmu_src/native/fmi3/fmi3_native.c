/*
 * FMI 3.0 co-simulation plumbing of the native FMUs, shared by both models: the same model
 * code (controller.c, plant.c) and model.h tables as the FMI 2.0 binding (fmi2_native.c).
 *
 * Every function first checks the state machine (fmi3_states.h): a call the standard does not
 * allow in the current state is refused with fmi3Error and one log line
 * "<function>: not allowed in state <state>", and the instance enters the error state. The
 * functions that do not apply to these FMUs (Model Exchange, derivatives, configuration, types
 * they have no variables of, the plant's clocks and Scheduled Execution) return fmi3Error with a
 * log line naming why; fmi3InstantiateModelExchange (and the plant's
 * fmi3InstantiateScheduledExecution) return NULL and log why.
 *
 * Reals are Float64, Integers Int32, Booleans Boolean, every one a scalar (nValues must equal
 * nValueReferences). The independent variable `time` has the value reference N_VARS, after
 * the model's own (the other value references are those of the FMI 2.0 FMU); it reads the
 * current communication point and cannot be set.
 *
 * The controller's sampling is its input Clock `sample` (value reference N_VARS + 1, after
 * `time`): a fixed periodic Clock whose interval is the fixed parameter Ts and whose shift is 0
 * (the first tick at the start time, then t0 + k Ts); u, x_m and xi are clocked by it. Three
 * ways to run it, the same law code (model_do_step) on the same inputs, so bit for bit equal:
 *
 * (a) co-simulation with eventModeUsed = false: fmi3DoStep samples inside the step exactly as
 *     fmi2DoStep does (the ticks in [t, t + h), with the inputs at t). FMI 3.0 requires
 *     eventModeUsed = true for FMUs with Clocks (2.3.1); this FMU accepts false as a compatibility
 *     mode in which the Clock is internal: u, x_m, xi are then ordinary held outputs.
 * (b) co-simulation with eventModeUsed = true: the importer activates every tick. In Event Mode
 *     at a tick, fmi3SetClock(sample, true) activates the Clock; reading a clocked variable
 *     computes the sample from the current inputs (tentatively: inputs set again recompute it,
 *     event iteration); fmi3UpdateDiscreteStates commits it, deactivates the Clock and returns
 *     nextEventTime = the next tick. fmi3DoStep then only advances time. A doStep whose
 *     [t, t + h) holds a tick that was not activated is refused with fmi3Error naming the tick
 *     (the importer is the source of an input Clock's activations, 2.2.8.2), as are
 *     fmi3SetClock off a tick, deactivating the Clock (canBeDeactivated = false) and
 *     fmi3EnterStepMode with the Clock active before fmi3UpdateDiscreteStates. The importer
 *     reads the clocked variables while the Clock is active (2.2.6); later reads (after the
 *     update, in Step Mode) are not refused and give the last tick's values, held, as
 *     Reference-FMUs do.
 * (c) Scheduled Execution (fmi3InstantiateScheduledExecution, the controller only): Clock
 *     Activation Mode after initialization; fmi3ActivateModelPartition(sample, t_k) samples with
 *     the inputs set before it; activationTime must be the next tick (a skipped tick or a time
 *     off the ticks is refused naming them); the clocked variables are read after it.
 *
 * fmi3DoStep never returns early, never signals event handling and never asks to terminate.
 * The plant has no Clock: its Event Mode (eventModeUsed = true) is trivial, nothing discrete to
 * update, no next event time.
 *
 * Logging follows FMI 3.0: with loggingOn = false the logMessage callback is never called;
 * with loggingOn = true (or fmi3SetDebugLogging(true, 0, NULL)) every category is on, and
 * fmi3SetDebugLogging(true, n, categories) turns on exactly those. The message is plain text
 * (FMI 3.0 has no format argument), "#" escaped as "##" (FMI 3.0's variable references).
 *
 * The FMU state is the State struct (the FMI state included) with this binding's own fields
 * (the interface type, the Clock's activation), serialized with a header (magic "MSFM3", format
 * version, instantiation token, size, checksum); deserializing checks the header, recomputes the
 * design from the state's own parameters and takes only the dynamic fields from the bytes, each
 * checked (model_restore), as fmi2_native.c does.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"
#include "fmi3_states.h"
#include "fmi2_checksum.h"


typedef struct {
    State st;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[256];
    int categories;            /* the categories logged (0: logging off) */
    int event_mode_used;
    int stop_set;              /* fmi3EnterInitializationMode's stopTime, if defined */
    double stop;
    int interface;             /* IF_CO_SIMULATION or IF_SCHEDULED */
    int clock_active;          /* (b): sample activated in this Event Mode, not yet updated */
    int clock_computed;        /* (b): its tentative sample is in the clocked outputs */
    double interval_reported;  /* the interval fmi3GetInterval* last reported (NaN: none) */
} Instance;

enum { IF_CO_SIMULATION = 1, IF_SCHEDULED = 2 };

/* What an FMU state holds: the State (as in the FMI 2.0 binding) and this binding's fields. */
typedef struct {
    State st;
    int interface;
    int clock_active;
    int clock_computed;
} Snapshot;

#define SERIAL_MAGIC "MSFM3"
#define SERIAL_VERSION 2u
#define VR_TIME ((fmi3ValueReference)N_VARS)
#if defined(MODEL_CONTROLLER)
#define HAS_CLOCK 1
#define VR_SAMPLE ((fmi3ValueReference)N_VARS + 1u)
#else
#define HAS_CLOCK 0
#define VR_SAMPLE ((fmi3ValueReference)-1)
#endif

#define MACHINE(in) ((in)->st.machine)
#define FAILURE(in) ((in)->st.failure)
#include "fmi3_helpers.h"


static void defaults(State *s)
{
    int k;
    memset(s, 0, sizeof *s);
    s->magic = STATE_MAGIC;
    s->t_next = 0.0;           /* the start time: fmi3EnterInitializationMode's, or 0 */
    s->t_next_set = 1;
    s->machine = ST_INSTANTIATED;
    for (k = 0; k < N_VARS; ++k) {
        if (VARS[k].type == 'R') s->R[VARS[k].slot] = VARS[k].start;
        else s->I[VARS[k].slot] = (int)VARS[k].start;
    }
}

static int find(fmi3ValueReference vr, char type)
{
    if (vr >= (fmi3ValueReference)N_VARS || VARS[vr].type != type) return -1;
    return VARS[vr].slot;
}

#if HAS_CLOCK
static int in_source(const Source *src, fmi3ValueReference vr)
{
    int k;
    for (k = 0; k < src->rows * src->cols; ++k)
        if (src->vr[k] >= 0 && (fmi3ValueReference)src->vr[k] == vr) return 1;
    return 0;
}

/* u, x_m and xi: the variables clocked by sample (clocks="<sample>" in modelDescription.xml). */
static int is_clocked(fmi3ValueReference vr)
{
    return in_source(&SRC_u, vr) || in_source(&SRC_xm, vr) || in_source(&SRC_xi, vr);
}

static void copy_clocked(State *dst, const State *src)
{
    int v;
    for (v = 0; v < N_VARS; ++v)
        if (is_clocked((fmi3ValueReference)v)) dst->R[VARS[v].slot] = src->R[VARS[v].slot];
}

/* The time of the next tick of sample, t0 + j Ts (the law's own clock). */
static double next_tick(const Instance *in) { return in->st.m.t_sample; }

/* Is t the next tick (within the law's own slack, 1e-6 Ts: model_do_step's)? */
static int at_tick(const Instance *in, double t)
{
    return fabs(t - in->st.m.t_sample) <= 1e-6 * in->st.m.Ts;
}

/* One sample, the next tick's, with the current inputs: on the state itself (commit) or on a
 * copy whose clocked outputs are published (tentative, for reading in Event Mode). */
static int sample_now(Instance *in, const char *function, int commit)
{
    char why[sizeof ((State *)0)->failure];
    State *s = &in->st;
    double t = next_tick(in);
    if (!commit) {
        s = (State *)malloc(sizeof(State));
        if (!s) {
            failf(in, "%s: out of memory", function);
            return 0;
        }
        *s = in->st;
    }
    if (!model_do_step(s, t, s->m.Ts, why, sizeof why)) {
        if (s != &in->st) free(s);
        failf(in, "%s: the sample at t = %.17g: %s", function, t, why);
        return 0;
    }
    if (s != &in->st) {
        copy_clocked(&in->st, s);
        free(s);
    }
    return 1;
}
#else
static int is_clocked(fmi3ValueReference vr) { (void)vr; return 0; }
#endif

/* ---- lifecycle --------------------------------------------------------------- */

#include "fmi3_generic.h"




static Instance *make(fmi3String instanceName, fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                      fmi3LogMessageCallback logMessage, int interface, int event_mode_used)
{
    Instance *in = (Instance *)calloc(1, sizeof *in);
    if (!in) return NULL;
    in->env = env;
    in->log = logMessage;
    snprintf(in->name, sizeof in->name, "%s", instanceName ? instanceName : "");
    in->categories = loggingOn ? ALL_CATEGORIES : 0;
    in->event_mode_used = event_mode_used;
    in->interface = interface;
    in->interval_reported = NAN;
    defaults(&in->st);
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
    Instance *in;
    (void)resourcePath; (void)visible;
    /* never called: no output or countdown Clocks (no Clock Update Mode), and one model
     * partition, activated synchronously (nothing to lock against) */
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (!HAS_CLOCK)
        return refuse(logMessage, env, loggingOn, "fmi3InstantiateScheduledExecution: this FMU is "
                      "for co-simulation only (modelDescription.xml has no <ScheduledExecution>: "
                      "the plant has no Clock)");
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0)
        return refuse(logMessage, env, loggingOn, "fmi3InstantiateScheduledExecution: the "
                      "instantiationToken is not this FMU's " MODEL_GUID);
    in = make(instanceName, loggingOn, env, logMessage, IF_SCHEDULED, 0);
    if (!in) return refuse(logMessage, env, loggingOn, "fmi3InstantiateScheduledExecution: out of memory");
    return in;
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
    Instance *in;
    (void)resourcePath;        /* the native FMUs need no resources: any location is fine */
    (void)visible;
    (void)earlyReturnAllowed;  /* fmi3DoStep never returns early: either is fine */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;  /* never called: providesIntermediateUpdate is false */
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0)
        return refuse(logMessage, env, loggingOn, "fmi3InstantiateCoSimulation: the "
                      "instantiationToken is not this FMU's " MODEL_GUID);
    if (nRequiredIntermediateVariables)
        return refuse(logMessage, env, loggingOn, "fmi3InstantiateCoSimulation: "
                      "requiredIntermediateVariables must be empty (providesIntermediateUpdate is "
                      "false: no variable has intermediateUpdate = true)");
    in = make(instanceName, loggingOn, env, logMessage, IF_CO_SIMULATION, eventModeUsed ? 1 : 0);
    if (!in) return refuse(logMessage, env, loggingOn, "fmi3InstantiateCoSimulation: out of memory");
    return in;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }


fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN(fmi3EnterInitializationMode);
    (void)toleranceDefined; (void)tolerance;   /* no error-controlled integrator */
    if (!isfinite(startTime))
        return failf(in, "fmi3EnterInitializationMode: startTime must be finite, got %g", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return failf(in, "fmi3EnterInitializationMode: stopTime must be >= startTime = %.17g, got %.17g",
                     startTime, stopTime);
    in->st.t_next = startTime;
    in->st.t_next_set = 1;
    in->stop_set = stopTimeDefined ? 1 : 0;
    in->stop = stopTime;
    in->st.machine = ST_INIT_MODE;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    char why[sizeof ((State *)0)->failure];
    BEGIN(fmi3ExitInitializationMode);
    if (!model_exit_initialization(&in->st, why, sizeof why)) return fail(in, why);
    in->st.initialized = 1;
    in->clock_active = in->clock_computed = 0;
    in->st.machine = in->interface == IF_SCHEDULED ? ST_CLOCK_ACTIVATION
                     : in->event_mode_used ? ST_EVENT_MODE : ST_STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN(fmi3EnterEventMode);
    if (!in->event_mode_used)
        return fail(in, "fmi3EnterEventMode: the instance was made with eventModeUsed = false");
    in->st.machine = ST_EVENT_MODE;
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
    /* sample active: its sample (f_event, with f_disc in it) with the current inputs, committed;
     * the Clock deactivated (2.3.5: by the FMU itself). Either way the next time event is the
     * next tick, where the importer activates sample again. */
    if (in->clock_active) {
        if (!sample_now(in, "fmi3UpdateDiscreteStates", 1)) return fmi3Error;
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
                     "super-dense time instant: it ends the Clock's activation)", in->st.t_next);
    in->st.machine = ST_STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN(fmi3Terminate);
    in->st.machine = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN(fmi3Reset);
    defaults(&in->st);
    in->stop_set = 0;
    in->clock_active = in->clock_computed = 0;
    in->interval_reported = NAN;
    return fmi3OK;
}


/* ---- variables ----------------------------------------------------------------- */

/* In Instantiated and Initialization Mode the outputs and calculated parameters are what
 * initialization would make of the current parameters (the initial unknowns): computed on a
 * copy. */
static int preview(Instance *in, const fmi3ValueReference vr[], size_t n)
{
    size_t k;
    int v, wanted = 0;
    char why[sizeof ((State *)0)->failure];
    State *copy;
    for (k = 0; k < n; ++k)
        if (vr[k] < (fmi3ValueReference)N_VARS && (VARS[vr[k]].causality == CAUS_OUTPUT ||
                                                    VARS[vr[k]].causality == CAUS_CALCULATED))
            wanted = 1;
    if (!wanted) return 1;
    copy = (State *)malloc(sizeof(State));
    if (!copy) {
        failf(in, "fmi3GetFloat64: out of memory");
        return 0;
    }
    *copy = in->st;
    if (!model_exit_initialization(copy, why, sizeof why)) {
        free(copy);
        failf(in, "fmi3GetFloat64: the initial outputs and calculated parameters cannot be computed "
              "from the current parameters and inputs: %.400s", why);
        return 0;
    }
    for (v = 0; v < N_VARS; ++v)
        if (VARS[v].type == 'R' && (VARS[v].causality == CAUS_OUTPUT || VARS[v].causality == CAUS_CALCULATED))
            in->st.R[VARS[v].slot] = copy->R[VARS[v].slot];
    free(copy);
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    size_t k;
    int clocked = 0;
    BEGIN_MASK(fmi3GetFloat64, MASK_GET);
    if (!arrays(in, "fmi3GetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; ++k) {
        if (vr[k] != VR_TIME && find(vr[k], 'R') < 0)
            return failf(in, "fmi3GetFloat64: %u is not the value reference of a Float64", vr[k]);
        if (vr[k] != VR_TIME && is_clocked(vr[k])) clocked = 1;
    }
    if ((in->st.machine == ST_INSTANTIATED || in->st.machine == ST_INIT_MODE) && !preview(in, vr, nvr))
        return fmi3Error;
#if HAS_CLOCK
    /* (b): the first read of a clocked variable at an active tick computes the sample (its
     * f_event, from the inputs set). FMI 3.0.2 (2.2.6) lets the importer read clocked variables
     * only while their Clock is active (and in Initialization Mode); like Reference-FMUs this FMU
     * does not enforce it: otherwise a read gives the value of the last tick, held. */
    if (clocked && in->st.machine == ST_EVENT_MODE && in->clock_active && !in->clock_computed) {
        if (!sample_now(in, "fmi3GetFloat64", 0)) return fmi3Error;
        in->clock_computed = 1;
    }
#else
    (void)clocked;
#endif
    for (k = 0; k < nvr; ++k) values[k] = vr[k] == VR_TIME ? in->st.t_next : in->st.R[find(vr[k], 'R')];
    return fmi3OK;
}

#define GETTER(function, ctype, letter, what, convert)                                         \
fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,          \
                    ctype values[], size_t nValues)                                            \
{                                                                                              \
    size_t k;                                                                                  \
    BEGIN_MASK(function, MASK_GET);                                                            \
    if (!arrays(in, #function, vr, nvr, values, nValues)) return fmi3Error;                    \
    for (k = 0; k < nvr; ++k) {                                                                \
        int slot = find(vr[k], letter);                                                        \
        if (slot < 0)                                                                          \
            return failf(in, #function ": %u is not the value reference of " what, vr[k]);    \
        values[k] = convert(in->st.I[slot]);                                                   \
    }                                                                                          \
    return fmi3OK;                                                                             \
}

#define AS_INT32(x) ((fmi3Int32)(x))
#define AS_BOOLEAN(x) ((x) ? fmi3True : fmi3False)
GETTER(fmi3GetInt32, fmi3Int32, 'I', "an Int32", AS_INT32)
/* Booleans (the plant's at_stop output) live in the Integer slots. */
GETTER(fmi3GetBoolean, fmi3Boolean, 'B', "a Boolean", AS_BOOLEAN)

/* A value may be set: the right type, not computed by the FMU, and a parameter only
 * before initialization ends (all parameters are fixed). */
static int settable(Instance *in, const char *function, fmi3ValueReference vr, char type,
                    const char *what)
{
    int slot = find(vr, type);
    if (vr == VR_TIME) {
        failf(in, "%s: time is the independent variable: it cannot be set", function);
        return -1;
    }
    if (slot < 0) {
        failf(in, "%s: %u is not the value reference of %s", function, vr, what);
        return -1;
    }
    if (VARS[vr].causality == CAUS_OUTPUT || VARS[vr].causality == CAUS_CALCULATED) {
        failf(in, "%s: %s is computed by the FMU (%s): it cannot be set", function, VARS[vr].name,
              VARS[vr].causality == CAUS_OUTPUT ? "output" : "calculatedParameter");
        return -1;
    }
    if (VARS[vr].causality == CAUS_PARAMETER && in->st.machine != ST_INSTANTIATED &&
        in->st.machine != ST_INIT_MODE) {
        failf(in, "%s: %s is a fixed parameter, set only before initialization ends", function,
              VARS[vr].name);
        return -1;
    }
    return slot;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    size_t k;
    BEGIN_MASK(fmi3SetFloat64, MASK_SET);
    if (!arrays(in, "fmi3SetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; ++k) {
        int slot = settable(in, "fmi3SetFloat64", vr[k], 'R', "a Float64");
        if (slot < 0) return fmi3Error;
        in->st.R[slot] = values[k];
    }
    if (nvr) in->clock_computed = 0;     /* (b): a tentative sample is computed again */
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    size_t k;
    BEGIN_MASK(fmi3SetInt32, MASK_SET);
    if (!arrays(in, "fmi3SetInt32", vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; ++k) {
        int slot = settable(in, "fmi3SetInt32", vr[k], 'I', "an Int32");
        if (slot < 0) return fmi3Error;
        in->st.I[slot] = values[k];
    }
    if (nvr) in->clock_computed = 0;     /* (b): a tentative sample is computed again */
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    size_t k;
    BEGIN_MASK(fmi3SetBoolean, MASK_SET);
    if (!arrays(in, "fmi3SetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; ++k) {
        int slot = settable(in, "fmi3SetBoolean", vr[k], 'B', "a Boolean");
        if (slot < 0) return fmi3Error;
        in->st.I[slot] = values[k] ? 1 : 0;
    }
    if (nvr) in->clock_computed = 0;     /* (b): a tentative sample is computed again */
    return fmi3OK;
}


/* ---- Clocks -------------------------------------------------------------------------- */

/* The interval of sample: the parameter Ts (as set, in Initialization Mode; the law's after). */
static int interval_of(Instance *in, const char *function, double *ts)
{
#if HAS_CLOCK
    char x[40];
    *ts = in->st.initialized ? in->st.m.Ts : source_value(&in->st, &SRC_Ts);
    if (isfinite(*ts) && *ts > 0.0) return 1;
    failf(in, "%s: the interval of sample is the parameter Ts, which must be > 0, got %s", function,
          number(*ts, x, sizeof x));
#else
    (void)function; *ts = 0.0;
    failf(in, "%s: this FMU has no clocks", function);
#endif
    return 0;
}

#define T_NOW(in) ((in)->st.t_next)
#define T0(in) ((in)->st.m.t0)
#define TS(in) ((in)->st.m.Ts)
#include "fmi3_clock.h"

/* ---- stepping ---------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    char why[sizeof ((State *)0)->failure];
    BEGIN(fmi3DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return fail(in, "fmi3DoStep: NULL output pointer");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = in->st.t_next;
    if (!isfinite(t)) return failf(in, "fmi3DoStep: expected a finite currentCommunicationPoint, got %g", t);
    if (!(h > 0.0) || !isfinite(h))
        return failf(in, "fmi3DoStep: expected communicationStepSize > 0, got %.17g", h);
    if (!in->st.t_next_set) {
        in->st.t_next = t;
        in->st.t_next_set = 1;
    } else if (fabs(t - in->st.t_next) > 1e-9 * (h + fabs(t))) {
        return failf(in, "fmi3DoStep: expected currentCommunicationPoint = %.17g, got %.17g",
                     in->st.t_next, t);
    }
    if (in->stop_set && t + h > in->stop + 1e-9 * (h + fabs(in->stop)))
        return failf(in, "fmi3DoStep: the step from %.17g by %.17g ends after stopTime = %.17g",
                     t, h, in->stop);
#if HAS_CLOCK
    if (in->event_mode_used) {
        /* (b): the ticks are the importer's (Event Mode, fmi3SetClock); the step only advances
         * time, u held. A tick in [t, t + h) not activated is refused, nothing of the step done. */
        if (next_tick(in) < t + h - 1e-6 * in->st.m.Ts)
            return failf(in, "fmi3DoStep: the step from %.17g by %.17g passes the tick of sample at "
                         "%.17g, which was not activated (eventModeUsed = true: the importer "
                         "activates the input Clock sample with fmi3SetClock in Event Mode at each "
                         "tick t0 + k Ts)", t, h, next_tick(in));
        in->st.t_next = t + h;
        *lastSuccessfulTime = in->st.t_next;
        return fmi3OK;
    }
#endif
    if (!model_do_step(&in->st, t, h, why, sizeof why)) return failf(in, "fmi3DoStep: %s", why);
    in->st.t_next = t + h;
    *lastSuccessfulTime = in->st.t_next;
    return fmi3OK;
}

/* ---- Scheduled Execution ------------------------------------------------------------ */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    BEGIN(fmi3ActivateModelPartition);
    if (!HAS_CLOCK || clockReference != VR_SAMPLE)
        return not_a_clock(in, "fmi3ActivateModelPartition", clockReference);
#if HAS_CLOCK
    if (!activation_ok(in, activationTime)) return fmi3Error;
    if (!sample_now(in, "fmi3ActivateModelPartition", 1)) return fmi3Error;
    in->st.t_next = activationTime;
#else
    (void)activationTime;
#endif
    return fmi3OK;
}

/* ---- FMU state ---------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    Snapshot *copy;
    BEGIN_MASK(fmi3GetFMUState, MASK_FMU_STATE);
    if (!state) return failf(in, "fmi3GetFMUState: NULL state pointer");
    copy = *state ? (Snapshot *)*state : (Snapshot *)malloc(sizeof(Snapshot));
    if (!copy) return failf(in, "fmi3GetFMUState: out of memory");
    memset(copy, 0, sizeof *copy);       /* padding too: a serialized state is checksummed whole */
    copy->st = in->st;
    copy->interface = in->interface;
    copy->clock_active = in->clock_active;
    copy->clock_computed = in->clock_computed;
    *state = copy;
    return fmi3OK;
}

#define INTERFACE_NAME(i) ((i) == IF_SCHEDULED ? "Scheduled Execution" : "co-simulation")

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    const Snapshot *snap = (const Snapshot *)state;
    BEGIN_MASK(fmi3SetFMUState, MASK_FMU_STATE);
    if (!state || snap->st.magic != STATE_MAGIC)
        return failf(in, "fmi3SetFMUState: not a state of this FMU");
    if (snap->interface != in->interface)
        return failf(in, "fmi3SetFMUState: a state of a %s instance, and this one is for %s",
                     INTERFACE_NAME(snap->interface), INTERFACE_NAME(in->interface));
    if (snap->st.machine == ST_EVENT_MODE && !in->event_mode_used)
        return failf(in, "fmi3SetFMUState: a state in Event Mode, and this instance was made with "
                     "eventModeUsed = false");
    in->st = snap->st;
    in->clock_active = snap->clock_active;
    in->clock_computed = snap->clock_computed;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    BEGIN_MASK(fmi3FreeFMUState, MASK_FMU_STATE);
    if (state) {
        free(*state);
        *state = NULL;
    }
    return fmi3OK;
}

#define TOKEN_SIZE (sizeof MODEL_GUID)
#define HEADER_SIZE (sizeof SERIAL_MAGIC + sizeof(unsigned) + TOKEN_SIZE + sizeof(unsigned) \
                     + sizeof(unsigned long long))

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    BEGIN_MASK(fmi3SerializedFMUStateSize, MASK_FMU_STATE);
    if (!state || !size) return failf(in, "fmi3SerializedFMUStateSize: NULL state or size");
    *size = HEADER_SIZE + sizeof(Snapshot);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte bytes[],
                                 size_t size)
{
    unsigned version = SERIAL_VERSION, n = (unsigned)sizeof(Snapshot);
    unsigned long long sum;
    fmi3Byte *p = bytes;
    BEGIN_MASK(fmi3SerializeFMUState, MASK_FMU_STATE);
    if (!state || ((const State *)state)->magic != STATE_MAGIC)
        return failf(in, "fmi3SerializeFMUState: not a state of this FMU");
    if (!bytes || size < HEADER_SIZE + sizeof(Snapshot))
        return failf(in, "fmi3SerializeFMUState: buffer of %zu bytes, %zu needed", size,
                     (size_t)(HEADER_SIZE + sizeof(Snapshot)));
    memcpy(p, SERIAL_MAGIC, sizeof SERIAL_MAGIC); p += sizeof SERIAL_MAGIC;
    memcpy(p, &version, sizeof version); p += sizeof version;
    memcpy(p, MODEL_GUID, TOKEN_SIZE); p += TOKEN_SIZE;
    memcpy(p, &n, sizeof n); p += sizeof n;
    sum = checksum((const unsigned char *)state, sizeof(Snapshot));
    memcpy(p, &sum, sizeof sum); p += sizeof sum;
    memcpy(p, state, sizeof(Snapshot));
    return fmi3OK;
}

/* A deserialized state, checked field by field into `snap`; 0 and why if it is not valid. The
 * clocked outputs are those of the law's state (model_restore), so a tentative sample of an
 * active Clock is computed again when read. */
static int restore(Snapshot *snap, const Snapshot *raw, char *why, size_t len)
{
    char model_why[sizeof raw->st.failure];
    State *out = &snap->st;
    const State *src = &raw->st;
    int m = src->machine, se = raw->interface == IF_SCHEDULED;
    if ((raw->interface != IF_CO_SIMULATION && !se) || (raw->clock_active != 0 && raw->clock_active != 1) ||
        (raw->clock_active && (!HAS_CLOCK || m != ST_EVENT_MODE)) ||
        (se && (m == ST_EVENT_MODE || m == ST_STEP_MODE)) || (!se && m == ST_CLOCK_ACTIVATION) ||
        (raw->clock_computed != 0 && raw->clock_computed != 1)) {
        snprintf(why, len, "its protocol fields are out of range");
        return 0;
    }
    if (!FMI3_STATE_VALID(m) || m == ST_FATAL || m == ST_CONFIGURATION || m == ST_RECONFIGURATION ||
        m == ST_INTERMEDIATE_UPDATE || m == ST_CLOCK_UPDATE ||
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
        if (m == ST_INSTANTIATED || m == ST_INIT_MODE) {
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
    } else if (m != ST_INSTANTIATED && m != ST_INIT_MODE && m != ST_ERROR) {
        snprintf(why, len, "its protocol fields are out of range");
        return 0;
    }
    out->t_next = src->t_next;
    out->machine = m;
    snap->interface = raw->interface;
    snap->clock_active = raw->clock_active;
    snap->clock_computed = 0;
    return 1;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[], size_t size,
                                   fmi3FMUState *state)
{
    unsigned version, n;
    unsigned long long sum;
    char why[400];
    Snapshot *copy, *raw;
    BEGIN_MASK(fmi3DeserializeFMUState, MASK_FMU_STATE);
    if (!bytes || !state) return failf(in, "fmi3DeserializeFMUState: NULL bytes or state pointer");
    if (size != HEADER_SIZE + sizeof(Snapshot) || memcmp(bytes, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0)
        return failf(in, "fmi3DeserializeFMUState: not a serialized state of this FMU (%zu bytes, "
                     "expected %zu starting with " SERIAL_MAGIC ")", size,
                     (size_t)(HEADER_SIZE + sizeof(Snapshot)));
    memcpy(&version, bytes + sizeof SERIAL_MAGIC, sizeof version);
    memcpy(&n, bytes + sizeof SERIAL_MAGIC + sizeof version + TOKEN_SIZE, sizeof n);
    memcpy(&sum, bytes + HEADER_SIZE - sizeof sum, sizeof sum);
    if (version != SERIAL_VERSION || n != sizeof(Snapshot) ||
        memcmp(bytes + sizeof SERIAL_MAGIC + sizeof version, MODEL_GUID, TOKEN_SIZE) != 0)
        return failf(in, "fmi3DeserializeFMUState: a state of another FMU or version (format %u, "
                     "expected %u; the instantiationToken must be " MODEL_GUID ")", version,
                     SERIAL_VERSION);
    if (sum != checksum((const unsigned char *)bytes + HEADER_SIZE, sizeof(Snapshot)))
        return failf(in, "fmi3DeserializeFMUState: the state is damaged (truncated or altered: its "
                     "checksum does not match)");
    raw = (Snapshot *)malloc(sizeof(Snapshot));
    copy = *state ? (Snapshot *)*state : (Snapshot *)malloc(sizeof(Snapshot));
    if (!raw || !copy) {
        free(raw);
        if (copy != *state) free(copy);
        return failf(in, "fmi3DeserializeFMUState: out of memory");
    }
    memcpy(raw, bytes + HEADER_SIZE, sizeof(Snapshot));
    if (!restore(copy, raw, why, sizeof why)) {
        free(raw);
        if (copy != *state) free(copy);
        return failf(in, "fmi3DeserializeFMUState: the state is not valid: %s", why);
    }
    free(raw);
    *state = copy;
    return fmi3OK;
}
