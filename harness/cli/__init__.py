"""The command line: ``multiscale-fmu COMMAND`` or ``python -m multiscale_fmu COMMAND``."""

from .main import main

__all__ = ["main"]
