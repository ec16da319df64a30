"""Exception hierarchy of the control core.

Every message names the offending quantity (matrix, weight, parameter) and the
reason, so that an FMU can pass it to its importer unchanged.
"""


class DesignError(ValueError):
    """A plant model, weight or sample period does not admit a design."""


class DimensionError(DesignError):
    """Matrices or vectors of inconsistent shape."""
