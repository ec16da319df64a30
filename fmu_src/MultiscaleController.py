"""MultiscaleController FMU: optimal PI (mode 0), multiscale model following (mode 1),
gain switching (mode 2) or integral reset (mode 3) for the paper's maglev x-axis.

The first version's scalar interface (``r``, ``y_pos``, ``q_int``, ``a11`` ...),
kept as it was; a thin configuration of :func:`slave_base.controller_class`: the
LQ design runs when initialization ends, the sampled law at its own instants
``t0 + j Ts`` inside ``do_step``.
"""

from maglev_core.parameters import CONTROLLER

from slave_base import controller_class, hold_module_globals

hold_module_globals(globals())   # see its docstring: pythonfmu 0.7 releases this dict's references

MultiscaleController = controller_class(CONTROLLER, (
    "Reduced-order model-following optimal PI controller for a maglev nanopositioner "
    "(Shakir & Kim), sampled at Ts"))
