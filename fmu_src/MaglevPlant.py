"""MaglevPlant FMU: the identified x-axis of the maglev stage (paper eq. 22).

``x' = A x + B (u + d)``, ``y = x + n``, advanced by the exact zero-order-hold
discretization of each communication step (u + d held over the step), so any
step size gives the exact sampled trajectory; no ODE solver is involved. The
first version's scalar interface (``u``, ``y_pos``, ``a11`` ...).
"""

from maglev_core.parameters import PLANT

from slave_base import plant_class, hold_module_globals

hold_module_globals(globals())   # see its docstring: pythonfmu 0.7 releases this dict's references

MaglevPlant = plant_class(PLANT, (
    "Linear maglev nanopositioner x-axis (Shakir & Kim, eq. 22) with input disturbance "
    "and measurement noise; exact ZOH per communication step"))
