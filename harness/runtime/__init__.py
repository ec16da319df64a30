"""The runtime: driving FMUs through fmpy, as an importer does, knowing them only by their
modelDescription.

:mod:`.fmu` (one FMU instance: extract, value references by name, lifecycle, the per-step calls;
the FMI 2.0 wrapper), :mod:`.master` (the fixed-step algorithm, Gauss-Seidel or Jacobi, and the
recorder), :mod:`.fastloop` (the stepping loop compiled in C), :mod:`.loop` (the closed loop
read from two modelDescriptions), :mod:`.signals` (setpoints, loads and noise as seeded data),
:mod:`.metrics` and :mod:`.streaming` (step and load metrics, whole or chunk by chunk),
:mod:`.scenario` (the paper's loop as a scenario, the harness's own host), :mod:`.files`
(results written whole).
"""
