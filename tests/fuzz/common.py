"""Constants shared by the runner (also in the child process), the judge and the report: the
fmi2Status codes and their names. It imports nothing, so that the child can load it."""

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = {OK: "fmi2OK", WARNING: "fmi2Warning", DISCARD: "fmi2Discard", ERROR: "fmi2Error",
                FATAL: "fmi2Fatal", PENDING: "fmi2Pending"}


def sname(st):
    if st is None:
        return "(no status)"
    return STATUS_NAMES.get(st, str(st)) if isinstance(st, int) else str(st)
