"""The studies: what the FMUs are run for.

:mod:`.runner` runs the experiments of ``multiscale-fmu paper``: the reproduction of the paper
(:mod:`.paper`, one module per experiment) and the experiments beyond it (:mod:`.beyond`), each
an :class:`~.experiment.Experiment` built on :mod:`.common`; :mod:`.report` lays out what they
return. :mod:`.analysis` (the loop analysis with python-control on the gains read back from the
controller FMU), :mod:`.pair_claims` (the paper's three claims on any pair), :mod:`.sweep`
(many runs on Dask), :mod:`.bench` (the cost of a step in every host), :mod:`.plots`.
"""
