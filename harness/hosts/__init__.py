"""The hosts: importers the closed loop runs in, behind one interface.

:func:`run` takes a host's name, a :class:`~..runtime.scenario.Scenario` and the FMU folder and
returns a :class:`~..runtime.master.Result` in the harness's sampling convention: ``table`` has
``time`` first, ``t_k = t0 + k h`` for k = 0 .. n, and a column ``<instance>.<variable>`` per
signal the host records; row k holds the outputs read at ``t_k`` (after step k - 1; k = 0:
after initialization) and, where the host records them, the inputs set before step k. A host
refuses (ValueError, naming the fields) a scenario it cannot run.

=========== ==================================================================================
``fmpy``    the harness's own master on fmpy (:mod:`..runtime`): every scenario, either order,
            every exchanged signal
``c``       a C importer in a process with no Python (:mod:`.chost`): Gauss-Seidel, the paper's
            pair, a plain step; x_pos, x_vel, u, xi
``libcosim`` the Open Simulation Platform's engine (:mod:`.libcosim`): Jacobi, the paper's pair,
            a plain step in any mode; x_pos, x_vel, y_pos, u, xi
=========== ==================================================================================

SSP archives run in the harness's master (:func:`.ssp.run_ssp`) and in libcosim
(:func:`.libcosim.run_ssp_file`), with the same convention; :mod:`.crosscheck` writes the FMI
cross-check layout from the fmpy host's runs.
"""

import numpy as np

__all__ = ["HOSTS", "run", "on_grid"]

#: The hosts by name.
HOSTS = ("fmpy", "c", "libcosim")


def run(host, sc, fmu_dir):
    """Run the scenario ``sc`` of the FMUs in ``fmu_dir`` in ``host``; a Result (see above)."""
    if host == "fmpy":
        from ..runtime.scenario import simulate

        return simulate(sc, fmu_dir)
    if host == "c":
        from .chost import run as run_c

        return run_c(sc, fmu_dir)
    if host == "libcosim":
        from .libcosim import run as run_libcosim

        return run_libcosim(sc, fmu_dir)
    raise ValueError(f"host must be one of {', '.join(HOSTS)}, got {host!r}")


def on_grid(table, h, t0=0.0, host="the host"):
    """``table`` with its ``time`` column replaced by the convention's ``t0 + k h`` (k = 0 .. n),
    after checking the host's own times agree to 1e-9 h (libcosim counts nanoseconds, a C host
    prints decimal text)."""
    grid = t0 + np.arange(len(table)) * h
    if len(table) and np.max(np.abs(table["time"] - grid)) > 1e-9 * h:
        raise RuntimeError(f"{host}'s rows are not at t_k = t0 + k h")
    table["time"] = grid
    return table
