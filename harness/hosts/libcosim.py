"""The closed loop in another co-simulation engine: libcosim, through libcosimpy.

libcosim (Open Simulation Platform) steps every FMU from the values exchanged
at the start of the step (its fixed-step algorithm is Jacobi) with time in
integer nanoseconds: 200 us is exactly 200000 ns. Its observer samples after
each step, so sample i is the state at t_(i+1).
"""

import numpy as np

from ..runtime.fmu import model_description
from ..runtime.loop import loop_signals
from ..runtime.scenario import H, MODES, fmu_paths

__all__ = ["libcosim_execution", "libcosim_loop", "libcosim_ssp"]

NS = 1_000_000_000


def _quiet():
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)


def _record(ex, slaves, names, n_steps):
    """Step ``n_steps`` times and return {instance.var: samples after each step}."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    refs = {inst: {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
            for inst, idx in slaves.items()}
    obs = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    ex.add_observer(obs)
    for full in names:
        inst, var = full.split(".")
        obs.start_time_series(slaves[inst], refs[inst][var], CosimVariableType.REAL)
    for _ in range(n_steps):
        if not ex.step():
            raise RuntimeError(f"libcosim: step failed: {ex.status()}")
    out = {}
    for full in names:
        inst, var = full.split(".")
        times, steps, values = obs.time_series_real_samples(slaves[inst], refs[inst][var],
                                                            from_step=1, sample_count=n_steps)
        out[full] = np.asarray(values, float)
        out["time"] = np.asarray(times, float) / NS
    return out


SIGNALS = ("plant.x_pos", "plant.x_vel", "plant.y_pos", "controller.u", "controller.xi")


def libcosim_execution(fmu_dir, mode="multiscale", amplitude=1e-3, h=H, flavour="python"):
    """The paper's loop built in libcosim by hand (connections and initial values via its
    API): ``(execution, {instance: slave index})``."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    _quiet()
    paths = fmu_paths(fmu_dir, flavour)
    ex = CosimExecution.from_step_size(step_size=int(round(h * NS)))
    slaves = {"controller": ex.add_local_slave(CosimLocalSlave(
                  fmu_path=str(paths["controller"]), instance_name="controller")),
              "plant": ex.add_local_slave(CosimLocalSlave(
                  fmu_path=str(paths["plant"]), instance_name="plant"))}
    refs = {inst: {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
            for inst, idx in slaves.items()}
    loop = loop_signals(model_description(paths["controller"]), model_description(paths["plant"]))
    for c in loop.connections:
        ex.connect_real_variables(slaves[c.src], refs[c.src][c.src_var],
                                  slaves[c.dst], refs[c.dst][c.dst_var])
    ex.real_initial_value(slaves["controller"], refs["controller"]["r"], float(amplitude))
    ex.integer_initial_value(slaves["controller"], refs["controller"]["mode"], MODES[mode])
    return ex, slaves


def libcosim_loop(fmu_dir, mode="multiscale", amplitude=1e-3, n_steps=1500, h=H, flavour="python"):
    """Run :func:`libcosim_execution` ``n_steps`` steps; ``{instance.var: samples}``."""
    ex, slaves = libcosim_execution(fmu_dir, mode, amplitude, h, flavour)
    return _record(ex, slaves, SIGNALS, n_steps)


def libcosim_ssp(ssp_file, n_steps=1500, h=H):
    """Load an SSP archive with ``CosimExecution.from_ssp_file`` and run it."""
    from libcosimpy.CosimExecution import CosimExecution

    _quiet()
    ex = CosimExecution.from_ssp_file(str(ssp_file), step_size=int(round(h * NS)))
    slaves = {info.name.decode(): info.index for info in ex.slave_infos()}
    return _record(ex, slaves, SIGNALS, n_steps)
