"""The control mathematics: numpy and scipy only, no FMI.

Modules: :mod:`.design` (the augmented LQ-PI design, setpoint feedforward), :mod:`.law`
(the sampled-data laws of the four modes, the reference governor, saturation and
anti-windup, the sample clock), :mod:`.plant` (the plant model, its exact ZOH and the
stepper with limits, stops, sensing, delay and the electromagnetic force law),
:mod:`.kernel` (fixed matrix-vector products compiled to straight-line Python),
:mod:`.errors`.
"""

from .design import PIDesign, augment, dlqr_pi, feedforward, lqr_pi
from .errors import DesignError, DimensionError
from .law import (CONVENTIONAL, GAIN_SWITCHING, INTEGRAL_RESET, MODES, MULTISCALE,
                  GainSwitchingLaw, IntegralResetLaw, SampleClock, SampledLaw, law_matrices,
                  sample_count)
from .plant import PlantStepper, zoh

__all__ = ["PIDesign", "augment", "dlqr_pi", "feedforward", "lqr_pi", "DesignError",
           "DimensionError", "CONVENTIONAL", "GAIN_SWITCHING", "INTEGRAL_RESET", "MODES",
           "MULTISCALE", "GainSwitchingLaw", "IntegralResetLaw", "SampleClock", "SampledLaw",
           "law_matrices", "sample_count", "PlantStepper", "zoh"]
