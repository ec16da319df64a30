"""The runtime's exception: an FMI call that failed, with the FMU's reason."""

__all__ = ["FmuError", "STATUS"]

#: The status names of FMI 2.0 and 3.0 (the same codes 0..5, pending FMI 2.0 only).
STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


class FmuError(RuntimeError):
    """An FMI call returned a status worse than warning.

    The message names the instance, the function, the status and the FMU's
    last log message (its reason).
    """

    def __init__(self, instance, function, status, reason):
        label = STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"
        prefix = function[:4] if function.startswith("fmi") else "fmi"
        text = (f"{instance}: {function} returned NULL" if function.endswith("Instantiate")
                or function.startswith(f"{prefix}Instantiate")
                else f"{instance}: {function} returned {prefix}{label.capitalize()}")
        if reason:
            text += f": {reason}"
        super().__init__(text)
        self.instance, self.function, self.status, self.reason = instance, function, status, reason
