"""What the FMI 2.0 and 3.0 wrappers (:mod:`.fmi2`, :mod:`.fmi3`) have in common, written once:
the start values an instance is given, its log and the FMU's reason of a failed call."""

import os

from .errors import FmuError

__all__ = ["Instance"]


class Instance:
    """The version-free part of a wrapper; the subclass sets ``name``, ``path``, ``variables``
    and ``_instantiated``, and calls :meth:`configure` in its constructor."""

    def configure(self, parameters):
        """The start values (by variable name) that initialization sets; refused with a KeyError
        naming them where the FMU has no such variable. The log starts empty (a
        :class:`~.session.Session` gives a reset instance to its next run this way)."""
        parameters = dict(parameters or {})
        unknown = set(parameters) - set(self.variables)
        if unknown:
            raise KeyError(f"{self.name}: no variable(s) {', '.join(sorted(unknown))} "
                           f"in {os.path.basename(self.path)}")
        self.parameters = parameters
        self.messages = []

    def _log(self, status, category, message):
        self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

    def last_reason(self):
        """The latest message with status warning or worse, or ''."""
        for status, _, text in reversed(self.messages):
            if status >= 1:
                return text
        return ""

    def check(self, function, status):
        """Raise :class:`FmuError` for a status worse than warning (with the FMU's reason)."""
        if status > 1:
            raise FmuError(self.name, function, status, self.last_reason())

    def vr(self, name):
        """Value reference of a variable, by name."""
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise KeyError(f"{self.name}: no variable {name!r}") from None

    def recycle(self):
        """Terminate (if initialized) and reset (if instantiated): the instance as freshly
        instantiated, every variable at its start value, for another run (raises
        :class:`FmuError`)."""
        if self._initialized:
            self._call("terminate")
            self._initialized = False
        if self._instantiated:
            self.reset()
