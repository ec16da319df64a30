"""Control core of the multiscale maglev controller: numpy and scipy only, no FMI.

Modules: :mod:`plant` (model, ZOH), :mod:`design` (augmented LQ, feedforward),
:mod:`law` (sampled-data steppers), :mod:`parameters` (the maglev as named
scalars), :mod:`errors`.
"""

from .design import PIDesign, augment, dlqr_pi, feedforward, lqr_pi
from .errors import DesignError, DimensionError
from .law import (CONVENTIONAL, GAIN_SWITCHING, INTEGRAL_RESET, MODES, MULTISCALE,
                  GainSwitchingLaw, IntegralResetLaw, SampleClock, SampledLaw, law_matrices)
from .parameters import (CONTROLLER_DEFAULTS, MAGLEV, PLANT_DEFAULTS, build_controller,
                         build_plant)
from .plant import PlantStepper, zoh

__version__ = "0.1.0"
