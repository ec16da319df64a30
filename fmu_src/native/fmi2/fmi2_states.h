/*
 * The FMI 2.0 co-simulation state machine (the standard's section 4.2.4), shared
 * by both flavours: the native plumbing (fmi2_native.c) and the Python flavour's
 * binary shim (shim/fmi2_shim.c). One bit per state; for every function the
 * mask of the states in which it may be called. A call outside its mask is
 * refused with fmi2Error, one log line naming the function and the state, and
 * the instance enters the error state, in which only the functions the
 * standard allows there may be called (getters, the FMU-state functions,
 * fmi2Reset, fmi2FreeInstance, fmi2SetDebugLogging).
 *
 * These FMUs never return fmi2Pending or fmi2Discard from fmi2DoStep, so
 * stepInProgress, stepFailed and stepCanceled are never entered; the masks
 * keep them as the standard has them.
 */
#ifndef FMI2_STATES_H
#define FMI2_STATES_H

enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT_MODE = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_IN_PROGRESS = 1 << 3,
    ST_STEP_FAILED = 1 << 4,
    ST_STEP_CANCELED = 1 << 5,
    ST_TERMINATED = 1 << 6,
    ST_ERROR = 1 << 7,
    ST_FATAL = 1 << 8
};

#define ST_ALL_BUT_FATAL (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_STEP_IN_PROGRESS \
                          | ST_STEP_FAILED | ST_STEP_CANCELED | ST_TERMINATED | ST_ERROR)

#define MASK_fmi2SetDebugLogging          ST_ALL_BUT_FATAL
#define MASK_fmi2SetupExperiment          ST_INSTANTIATED
#define MASK_fmi2EnterInitializationMode  ST_INSTANTIATED
#define MASK_fmi2ExitInitializationMode   ST_INIT_MODE
#define MASK_fmi2Terminate                (ST_STEP_COMPLETE | ST_STEP_FAILED)
#define MASK_fmi2Reset                    ST_ALL_BUT_FATAL
#define MASK_fmi2GetReal                  (ST_INIT_MODE | ST_STEP_COMPLETE | ST_STEP_FAILED \
                                           | ST_STEP_CANCELED | ST_TERMINATED | ST_ERROR)
#define MASK_fmi2GetInteger               MASK_fmi2GetReal
#define MASK_fmi2GetBoolean               MASK_fmi2GetReal
#define MASK_fmi2GetString                MASK_fmi2GetReal
#define MASK_fmi2SetReal                  (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE)
#define MASK_fmi2SetInteger               MASK_fmi2SetReal
#define MASK_fmi2SetBoolean               MASK_fmi2SetReal
#define MASK_fmi2SetString                MASK_fmi2SetReal
#define MASK_fmi2GetFMUstate              ST_ALL_BUT_FATAL
#define MASK_fmi2SetFMUstate              ST_ALL_BUT_FATAL
#define MASK_fmi2FreeFMUstate             ST_ALL_BUT_FATAL
#define MASK_fmi2SerializedFMUstateSize   ST_ALL_BUT_FATAL
#define MASK_fmi2SerializeFMUstate        ST_ALL_BUT_FATAL
#define MASK_fmi2DeSerializeFMUstate      ST_ALL_BUT_FATAL
#define MASK_fmi2GetDirectionalDerivative (ST_INIT_MODE | ST_STEP_COMPLETE | ST_STEP_FAILED \
                                           | ST_STEP_CANCELED | ST_TERMINATED | ST_ERROR)
#define MASK_fmi2SetRealInputDerivatives  (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE)
#define MASK_fmi2GetRealOutputDerivatives (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_STEP_CANCELED \
                                           | ST_TERMINATED | ST_ERROR)
#define MASK_fmi2DoStep                   ST_STEP_COMPLETE
#define MASK_fmi2CancelStep               ST_STEP_IN_PROGRESS
#define MASK_fmi2GetStatus                (ST_STEP_COMPLETE | ST_STEP_IN_PROGRESS | ST_STEP_FAILED \
                                           | ST_TERMINATED)
#define MASK_fmi2GetRealStatus            MASK_fmi2GetStatus
#define MASK_fmi2GetIntegerStatus         MASK_fmi2GetStatus
#define MASK_fmi2GetBooleanStatus         MASK_fmi2GetStatus
#define MASK_fmi2GetStringStatus          MASK_fmi2GetStatus

/* The name of one state (the standard's words). */
#define FMI2_STATE_NAME(st) \
    ((st) == ST_INSTANTIATED ? "instantiated" : (st) == ST_INIT_MODE ? "initializationMode" : \
     (st) == ST_STEP_COMPLETE ? "stepComplete" : (st) == ST_STEP_IN_PROGRESS ? "stepInProgress" : \
     (st) == ST_STEP_FAILED ? "stepFailed" : (st) == ST_STEP_CANCELED ? "stepCanceled" : \
     (st) == ST_TERMINATED ? "terminated" : (st) == ST_ERROR ? "error" : \
     (st) == ST_FATAL ? "fatal" : "unknown")

/* Is st one valid state (a single bit of the enum)? For a restored FMU state. */
#define FMI2_STATE_VALID(st) ((st) > 0 && (st) <= ST_FATAL && ((st) & ((st) - 1)) == 0)

#endif
