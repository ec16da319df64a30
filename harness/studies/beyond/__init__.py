"""Beyond the paper: what a real maglev stage adds to the paper's linear, unlimited loop.

These experiments run with ``multiscale-fmu paper`` after the reproduction and are reported
apart from it (the report's section "Beyond the paper"). Each changes only the plant's and
the controller's realism parameters (the defaults leave the reproduction as it is):
:mod:`.saturation` (the actuator limit, anti-windup, the hard stops), :mod:`.nonlinear` (the
electromagnetic force law), :mod:`.sensing` (measurement delay and quantization).
"""

from . import nonlinear, saturation, sensing

__all__ = ["EXPERIMENTS"]

EXPERIMENTS = (saturation.EXPERIMENT, nonlinear.EXPERIMENT, sensing.EXPERIMENT)
