"""The FMU interface: the spec format, the variable tables and the parameter rules.

Modules: :mod:`.spec` (a plant spec file and its checks), :mod:`.variables` (the variable
table of each FMU, made from a spec), :mod:`.parameters` (from variable values to the
control core's checked objects). Both flavours and the modelDescription are made from these
tables; nothing here knows FMI calls.
"""

from .parameters import (CONTROLLER, CONTROLLER_DEFAULTS, MAGLEV, MAGLEV_SPEC, PLANT,
                         PLANT_DEFAULTS, build_controller, build_plant)
from .spec import Interface, Spec, SpecError, builtin_spec, load_spec

__all__ = ["CONTROLLER", "CONTROLLER_DEFAULTS", "MAGLEV", "MAGLEV_SPEC", "PLANT",
           "PLANT_DEFAULTS", "build_controller", "build_plant", "Interface", "Spec",
           "SpecError", "builtin_spec", "load_spec"]
