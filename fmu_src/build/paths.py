"""Where the FMUs' sources are, and the FMI headers."""

from pathlib import Path

SRC = Path(__file__).resolve().parent.parent          # fmu_src/
PLATFORM = "linux64"


def fmi_headers():
    """The FMI 2.0 headers shipped with fmpy (``fmi2Functions.h`` ...)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"
