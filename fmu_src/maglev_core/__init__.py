"""Control core of the multiscale maglev controller: numpy and scipy only, no FMI.

Modules: :mod:`plant` (model, ZOH), :mod:`design` (augmented LQ, feedforward),
:mod:`law` (sampled-data steppers), :mod:`spec` (a plant spec and the variable
tables made from it), :mod:`parameters` (variable values to checked designs),
:mod:`errors`.
"""

from .design import PIDesign, augment, dlqr_pi, feedforward, lqr_pi
from .errors import DesignError, DimensionError
from .law import (CONVENTIONAL, GAIN_SWITCHING, INTEGRAL_RESET, MODES, MULTISCALE,
                  GainSwitchingLaw, IntegralResetLaw, SampleClock, SampledLaw, law_matrices,
                  sample_count)
from .parameters import (CONTROLLER, CONTROLLER_DEFAULTS, MAGLEV, MAGLEV_SPEC, PLANT,
                         PLANT_DEFAULTS, build_controller, build_plant)
from .plant import PlantStepper, zoh
from .spec import Interface, Spec, SpecError, builtin_spec, load_spec

__version__ = "0.1.0"
