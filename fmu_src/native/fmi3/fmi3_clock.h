/*
 * The Clock functions of both FMI 3.0 bindings (the controller's input Clock `sample`): see
 * fmi3_helpers.h. The including file defines, before it: at_tick, next_tick and interval_of
 * (where the Clock's state lives), T_NOW(in), T0(in), TS(in) (the communication point, the
 * first tick and the interval), and the Instance fields clock_active, clock_computed,
 * interval_reported, stop_set and stop.
 */
#ifndef FMI3_CLOCK_H
#define FMI3_CLOCK_H

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    size_t k;
    BEGIN(fmi3GetClock);
    if (!clock_arrays(in, "fmi3GetClock", vr, nvr, values, values)) return fmi3Error;
    for (k = 0; k < nvr; ++k) values[k] = in->clock_active ? fmi3ClockActive : fmi3ClockInactive;
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    size_t k;
    BEGIN(fmi3SetClock);
    if (!clock_arrays(in, "fmi3SetClock", vr, nvr, values, values)) return fmi3Error;
    for (k = 0; k < nvr; ++k) {
        if (!values[k])
            return failf(in, "fmi3SetClock: sample cannot be deactivated (canBeDeactivated = false)");
#if HAS_CLOCK
        if (in->clock_active) continue;                /* already active at this instant */
        if (!at_tick(in, T_NOW(in)))
            return failf(in, "fmi3SetClock: sample does not tick at t = %.17g: its next tick is at "
                         "%.17g (it ticks at t0 + k Ts, t0 = %.17g, Ts = %.17g, once per tick)",
                         T_NOW(in), next_tick(in), T0(in), TS(in));
        in->clock_active = 1;
        in->clock_computed = 0;
#endif
    }
    return fmi3OK;
}

/* fmi3GetInterval*: sample is a fixed periodic Clock without intervalDecimal (its interval is
 * the fixed parameter Ts): in Initialization Mode (where the importer must inquire it) and in
 * Event Mode (any input Clock); in Clock Activation Mode only tunable and changing Clocks, in
 * Clock Update Mode only countdown Clocks may be inquired. */
static int interval_allowed(Instance *in, const char *function)
{
    if (MACHINE(in) == ST_CLOCK_ACTIVATION || MACHINE(in) == ST_CLOCK_UPDATE) {
        failf(in, "%s: sample is a fixed periodic Clock: its interval is inquired in Initialization "
              "Mode (in %s only %s Clocks may be)", function, FMI3_STATE_NAME(MACHINE(in)),
              MACHINE(in) == ST_CLOCK_ACTIVATION ? "tunable and changing" : "countdown");
        return 0;
    }
    return 1;
}

static fmi3IntervalQualifier qualifier(Instance *in, double ts)
{
    if (in->interval_reported == ts) return fmi3IntervalUnchanged;
    in->interval_reported = ts;
    return fmi3IntervalChanged;
}


fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    size_t k;
    double ts;
    BEGIN(fmi3GetIntervalDecimal);
    if (!clock_arrays(in, "fmi3GetIntervalDecimal", vr, nvr, intervals, qualifiers)) return fmi3Error;
    if (!nvr) return fmi3OK;
    if (!interval_allowed(in, "fmi3GetIntervalDecimal") ||
        !interval_of(in, "fmi3GetIntervalDecimal", &ts)) return fmi3Error;
    for (k = 0; k < nvr; ++k) {
        intervals[k] = ts;
        qualifiers[k] = qualifier(in, ts);
    }
    return fmi3OK;
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    size_t k;
    double ts;
    fmi3UInt64 c, r;
    BEGIN(fmi3GetIntervalFraction);
    if (!clock_arrays(in, "fmi3GetIntervalFraction", vr, nvr, counters, resolutions)) return fmi3Error;
    if (!nvr) return fmi3OK;
    if (!qualifiers) return failf(in, "fmi3GetIntervalFraction: NULL qualifiers");
    if (!interval_allowed(in, "fmi3GetIntervalFraction") ||
        !interval_of(in, "fmi3GetIntervalFraction", &ts)) return fmi3Error;
    if (!fraction_of(ts, &c, &r))
        return failf(in, "fmi3GetIntervalFraction: Ts = %.17g is no fraction counter / resolution "
                     "with resolution <= 2^53: use fmi3GetIntervalDecimal", ts);
    for (k = 0; k < nvr; ++k) {
        counters[k] = c;
        resolutions[k] = r;
        qualifiers[k] = qualifier(in, ts);
    }
    return fmi3OK;
}

/* The shift of sample is 0: its first tick is at the start time. */
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[])
{
    size_t k;
    BEGIN(fmi3GetShiftDecimal);
    if (!clock_arrays(in, "fmi3GetShiftDecimal", vr, nvr, shifts, shifts)) return fmi3Error;
    for (k = 0; k < nvr; ++k) shifts[k] = 0.0;
    return fmi3OK;
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    size_t k;
    double ts;
    fmi3UInt64 c, r = 1;
    BEGIN(fmi3GetShiftFraction);
    if (!clock_arrays(in, "fmi3GetShiftFraction", vr, nvr, counters, resolutions)) return fmi3Error;
    if (!nvr) return fmi3OK;
    if (!interval_of(in, "fmi3GetShiftFraction", &ts)) return fmi3Error;
    if (!fraction_of(ts, &c, &r)) r = 1;             /* 0 / the interval's resolution, or 0 / 1 */
    for (k = 0; k < nvr; ++k) {
        counters[k] = 0;
        resolutions[k] = r;
    }
    return fmi3OK;
}

#if HAS_CLOCK
/* fmi3ActivateModelPartition's activationTime: finite, not after the stop time, the next tick
 * (not a skipped one, not one off the ticks). 0 (refused, logged) or 1. */
static int activation_ok(Instance *in, double activationTime)
{
    if (!isfinite(activationTime))
        return !failf(in, "fmi3ActivateModelPartition: expected a finite activationTime, got %g",
                      activationTime);
    if (in->stop_set && activationTime > in->stop + 1e-9 * (TS(in) + fabs(in->stop)))
        return !failf(in, "fmi3ActivateModelPartition: activationTime = %.17g is after stopTime = %.17g",
                      activationTime, in->stop);
    if (activationTime > next_tick(in) + 1e-6 * TS(in))
        return !failf(in, "fmi3ActivateModelPartition: the tick of sample at %.17g was not activated "
                      "(activationTime = %.17g): the importer activates every tick t0 + k Ts, "
                      "t0 = %.17g, Ts = %.17g", next_tick(in), activationTime, T0(in), TS(in));
    if (!at_tick(in, activationTime))
        return !failf(in, "fmi3ActivateModelPartition: activationTime = %.17g is not the next tick of "
                      "sample, %.17g (ticks t0 + k Ts, t0 = %.17g, Ts = %.17g, each activated once, "
                      "in increasing time)", activationTime, next_tick(in), T0(in), TS(in));
    return 1;
}
#endif

#endif
