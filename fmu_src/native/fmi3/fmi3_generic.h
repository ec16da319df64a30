/* The model-independent FMI 3.0 functions of both bindings: see fmi3_helpers.h. */
#ifndef FMI3_GENERIC_H
#define FMI3_GENERIC_H

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    return refuse(logMessage, env, loggingOn, "fmi3InstantiateModelExchange: this FMU is for "
                  "co-simulation only (modelDescription.xml has no <ModelExchange>)");
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    size_t k;
    int c, on = 0;
    BEGIN(fmi3SetDebugLogging);
    if (!loggingOn) {
        in->categories = 0;
        return fmi3OK;
    }
    if (nCategories == 0) {
        in->categories = ALL_CATEGORIES;
        return fmi3OK;
    }
    if (!categories) return failf(in, "fmi3SetDebugLogging: NULL categories for %zu categories", nCategories);
    for (k = 0; k < nCategories; ++k) {
        for (c = 0; c < N_CATEGORIES; ++c)
            if (categories[k] && strcmp(categories[k], CATEGORIES[c]) == 0) break;
        if (c == N_CATEGORIES)
            return failf(in, "fmi3SetDebugLogging: %.100s is not a log category of this FMU "
                         "(logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, "
                         "logAll)", categories[k] ? categories[k] : "NULL");
        on |= 1 << c;
    }
    in->categories = on;
    return fmi3OK;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    BEGIN(fmi3EnterConfigurationMode);
    return fail(in, "fmi3EnterConfigurationMode: this FMU has no structural parameters (the "
                "standard allows Configuration Mode only then)");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    BEGIN(fmi3ExitConfigurationMode);  /* only in (Re)Configuration Mode, never entered */
    return fmi3OK;
}

/* The types this FMU has no variables of: n = 0 is fine, any value reference is not one. */
static fmi3Status none_of_type(Instance *in, const char *function, const char *what,
                               const fmi3ValueReference vr[], size_t nvr)
{
    if (!nvr) return fmi3OK;
    return failf(in, "%s: %u is not the value reference of %s (this FMU has none)", function,
                 vr ? vr[0] : 0u, what);
}

#define NONE_GETTER(function, ctype, what)                                                    \
fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,         \
                    ctype values[], size_t nValues)                                           \
{                                                                                             \
    BEGIN_MASK(function, MASK_GET);                                                           \
    (void)values; (void)nValues;                                                              \
    return none_of_type(in, #function, what, vr, nvr);                                       \
}
#define NONE_SETTER(function, ctype, what)                                                    \
fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,         \
                    const ctype values[], size_t nValues)                                     \
{                                                                                             \
    BEGIN_MASK(function, MASK_SET);                                                           \
    (void)values; (void)nValues;                                                              \
    return none_of_type(in, #function, what, vr, nvr);                                       \
}

NONE_GETTER(fmi3GetFloat32, fmi3Float32, "a Float32")
NONE_GETTER(fmi3GetInt8, fmi3Int8, "an Int8")
NONE_GETTER(fmi3GetUInt8, fmi3UInt8, "a UInt8")
NONE_GETTER(fmi3GetInt16, fmi3Int16, "an Int16")
NONE_GETTER(fmi3GetUInt16, fmi3UInt16, "a UInt16")
NONE_GETTER(fmi3GetUInt32, fmi3UInt32, "a UInt32")
NONE_GETTER(fmi3GetInt64, fmi3Int64, "an Int64")
NONE_GETTER(fmi3GetUInt64, fmi3UInt64, "a UInt64")
NONE_GETTER(fmi3GetString, fmi3String, "a String")
NONE_SETTER(fmi3SetFloat32, fmi3Float32, "a Float32")
NONE_SETTER(fmi3SetInt8, fmi3Int8, "an Int8")
NONE_SETTER(fmi3SetUInt8, fmi3UInt8, "a UInt8")
NONE_SETTER(fmi3SetInt16, fmi3Int16, "an Int16")
NONE_SETTER(fmi3SetUInt16, fmi3UInt16, "a UInt16")
NONE_SETTER(fmi3SetUInt32, fmi3UInt32, "a UInt32")
NONE_SETTER(fmi3SetInt64, fmi3Int64, "an Int64")
NONE_SETTER(fmi3SetUInt64, fmi3UInt64, "a UInt64")
NONE_SETTER(fmi3SetString, fmi3String, "a String")

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    BEGIN_MASK(fmi3GetBinary, MASK_GET);
    (void)valueSizes; (void)values; (void)nValues;
    return none_of_type(in, "fmi3GetBinary", "a Binary", vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    BEGIN_MASK(fmi3SetBinary, MASK_SET);
    (void)valueSizes; (void)values; (void)nValues;
    return none_of_type(in, "fmi3SetBinary", "a Binary", vr, nvr);
}

/* Setting the interval or shift: sample's interval is the parameter Ts and its shift 0 (no
 * intervalDecimal in modelDescription.xml: the importer inquires them, it does not set them). */
#define CLOCK_SETTER(function, params, a, b, what)                                            \
fmi3Status function params                                                                    \
{                                                                                             \
    BEGIN(function);                                                                          \
    if (!clock_arrays(in, #function, vr, nvr, a, b)) return fmi3Error;                        \
    if (!nvr) return fmi3OK;                                                                  \
    return fail(in, #function ": sample is a fixed periodic Clock without intervalDecimal: "  \
                what " (fmi3GetIntervalDecimal and fmi3GetShiftDecimal in Initialization Mode)"); \
}
#define SET_INTERVAL "its interval is the parameter Ts, set Ts instead"
#define SET_SHIFT "its shift is 0, the first tick at the start time"

CLOCK_SETTER(fmi3SetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
             const fmi3Float64 intervals[]), intervals, intervals, SET_INTERVAL)
CLOCK_SETTER(fmi3SetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
             const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), counters, resolutions,
             SET_INTERVAL)
CLOCK_SETTER(fmi3SetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
             const fmi3Float64 shifts[]), shifts, shifts, SET_SHIFT)
CLOCK_SETTER(fmi3SetShiftFraction, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
             const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), counters, resolutions,
             SET_SHIFT)


/* ---- what does not apply ------------------------------------------------------------ */

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    BEGIN(fmi3EvaluateDiscreteStates);
    return fail(in, "fmi3EvaluateDiscreteStates: not provided (providesEvaluateDiscreteStates is false)");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr,
                                               size_t *n)
{
    BEGIN(fmi3GetNumberOfVariableDependencies);
    (void)vr; (void)n;
    return fail(in, "fmi3GetNumberOfVariableDependencies: not provided (providesPerElementDependencies "
                "is false: the dependencies are those of modelDescription.xml's ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t n)
{
    BEGIN(fmi3GetVariableDependencies);
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)n;
    return fail(in, "fmi3GetVariableDependencies: not provided (providesPerElementDependencies is "
                "false: the dependencies are those of modelDescription.xml's ModelStructure)");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    BEGIN(fmi3GetDirectionalDerivative);
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return fail(in, "fmi3GetDirectionalDerivative: not provided (providesDirectionalDerivatives is false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    BEGIN(fmi3GetAdjointDerivative);
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return fail(in, "fmi3GetAdjointDerivative: not provided (providesAdjointDerivatives is false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    BEGIN(fmi3GetOutputDerivatives);
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return fail(in, "fmi3GetOutputDerivatives: not provided (maxOutputDerivativeOrder is 0)");
}

/* Model Exchange: never an instance of its (its instantiation returns NULL), so any call is
 * on a co-simulation or Scheduled Execution instance. */
#define NOT_CO_SIMULATION(function, params, uses, kind)                                       \
fmi3Status function params                                                                    \
{                                                                                             \
    Instance *in = (Instance *)instance;                                                      \
    uses;                                                                                     \
    if (!in) return fmi3Error;                                                                \
    return fail(in, #function ": a " kind " function, and this FMU provides no " kind);     \
}
#define ME "Model Exchange"

NOT_CO_SIMULATION(fmi3EnterContinuousTimeMode, (fmi3Instance instance), (void)0, ME)
NOT_CO_SIMULATION(fmi3CompletedIntegratorStep, (fmi3Instance instance, fmi3Boolean noSetPrior,
                  fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation),
                  (void)noSetPrior; (void)enterEventMode; (void)terminateSimulation, ME)
NOT_CO_SIMULATION(fmi3SetTime, (fmi3Instance instance, fmi3Float64 time), (void)time, ME)
NOT_CO_SIMULATION(fmi3SetContinuousStates, (fmi3Instance instance, const fmi3Float64 x[], size_t n),
                  (void)x; (void)n, ME)
NOT_CO_SIMULATION(fmi3GetContinuousStateDerivatives, (fmi3Instance instance, fmi3Float64 dx[], size_t n),
                  (void)dx; (void)n, ME)
NOT_CO_SIMULATION(fmi3GetEventIndicators, (fmi3Instance instance, fmi3Float64 z[], size_t n),
                  (void)z; (void)n, ME)
NOT_CO_SIMULATION(fmi3GetContinuousStates, (fmi3Instance instance, fmi3Float64 x[], size_t n),
                  (void)x; (void)n, ME)
NOT_CO_SIMULATION(fmi3GetNominalsOfContinuousStates, (fmi3Instance instance, fmi3Float64 x[], size_t n),
                  (void)x; (void)n, ME)
NOT_CO_SIMULATION(fmi3GetNumberOfEventIndicators, (fmi3Instance instance, size_t *n), (void)n, ME)
NOT_CO_SIMULATION(fmi3GetNumberOfContinuousStates, (fmi3Instance instance, size_t *n), (void)n, ME)

#endif
