"""The build's one exception."""


class BuildError(RuntimeError):
    """A step of the build failed; the message says which and why."""
