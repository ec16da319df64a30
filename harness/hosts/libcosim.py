"""The closed loop in another co-simulation engine: libcosim, through libcosimpy.

libcosim (Open Simulation Platform) steps every FMU from the values exchanged
at the start of the step (its fixed-step algorithm is Jacobi) with time in
integer nanoseconds: 200 us is exactly 200000 ns. Its time-series observer keeps
a sample per step, step s at t_s (step 0: after initialization), which is the
harness's row s; one call returns at most as many samples as steps were taken, so
step 0 is read on its own.
"""

import numpy as np

from ..runtime.fmu import model_description
from ..runtime.loop import loop_signals
from ..runtime.scenario import H, MODES, fmu_paths

__all__ = ["libcosim_execution", "libcosim_loop", "libcosim_ssp", "run", "run_ssp_file"]

NS = 1_000_000_000


def _quiet():
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)


def _record(ex, slaves, names, n_steps):
    """Step ``n_steps`` times and return ``{"time": ..., instance.var: ...}``: the samples of
    steps 0 .. n_steps (t_0 .. t_n, the harness's rows 0 .. n)."""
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
        t0, _, v0 = obs.time_series_real_samples(slaves[inst], refs[inst][var], from_step=0,
                                                 sample_count=n_steps + 1)
        t, _, v = obs.time_series_real_samples(slaves[inst], refs[inst][var], from_step=1,
                                               sample_count=n_steps)
        times, values = list(t0[:1]) + list(t), list(v0[:1]) + list(v)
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
    """Run :func:`libcosim_execution` ``n_steps`` steps; ``{instance.var: samples of rows 0..n}``."""
    ex, slaves = libcosim_execution(fmu_dir, mode, amplitude, h, flavour)
    return _record(ex, slaves, SIGNALS, n_steps)


def libcosim_ssp(ssp_file, n_steps=1500, h=H):
    """Load an SSP archive with ``CosimExecution.from_ssp_file`` and run it."""
    from libcosimpy.CosimExecution import CosimExecution

    _quiet()
    ex = CosimExecution.from_ssp_file(str(ssp_file), step_size=int(round(h * NS)))
    slaves = {info.name.decode(): info.index for info in ex.slave_infos()}
    return _record(ex, slaves, SIGNALS, n_steps)


def _result(samples, h):
    from ..runtime.master import Result
    from . import on_grid

    names = ["time"] + [k for k in samples if k != "time"]
    table = np.zeros(len(samples["time"]), dtype=[(c, float) for c in names])
    for c in names:
        table[c] = samples[c]
    return Result(table=on_grid(table, h, host="libcosim"), order="jacobi", h=h)


def run(sc, fmu_dir):
    """The scenario in libcosim (:mod:`..hosts` interface): a Result of rows 0..n, Jacobi.

    libcosim has no signal sources here: a setpoint step of ``sc.amplitude`` at t = 0 of the
    paper's pair, in any mode, no loads, noise or further setpoints."""
    default = type(sc)()
    plain = dict(q_int=default.q_int, order="jacobi", step_time=0.0, noise_pos=0.0, noise_vel=0.0,
                 noise={}, loads=[], setpoints=[], band_load=None, controller={}, plant={},
                 pair=None, controller_fmu=None, plant_fmu=None)
    other = [k for k, v in plain.items() if getattr(sc, k) != v]
    if other:
        raise ValueError(f"the libcosim host runs the paper's pair with a plain step, Jacobi: it "
                         f"cannot take the scenario's {', '.join(other)}")
    ex, slaves = libcosim_execution(fmu_dir, sc.mode, sc.amplitude, sc.h, sc.flavour)
    return _result(_record(ex, slaves, SIGNALS, sc.n_steps - 1), sc.h)


def run_ssp_file(ssp_file, n_steps=1500, h=H):
    """An SSP archive in libcosim: a Result of rows 0..n_steps."""
    return _result(libcosim_ssp(ssp_file, n_steps, h), h)
