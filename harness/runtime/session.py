"""Many runs in one process (a sweep's worker): the FMUs' instances and buffers kept between runs.

A run on its own (:func:`~.master.run`) instantiates its FMUs, makes the exchange buffers and
frees it all at its end. A :class:`Session` keeps them for the next run of the same FMUs:

* an FMU whose run completed is terminated and reset (``fmi2Reset``, ``fmi3Reset``: the
  instance as freshly instantiated, every variable back to its start value); the next run
  that opens the same file under the same instance name gets that instance, with its own
  start values (:meth:`Session.fmu`), and initializes it as it would a fresh one. An FMU
  whose run failed or was interrupted is freed, never reused;
* the exchange buffers and the compiled loop's description of them are kept while the runs
  have one shape (the same instances, connections, signal inputs, steps, order); the next
  run's signals are bound to them (:meth:`~.master.Algorithm.rebind`);
* the loop's signal names of a pair of FMUs are read once (:meth:`Session.loop`).

A run in a session records what a fresh run records, bit for bit (tests/test_sweep.py); that
rests on the FMUs' reset doing what FMI says it does, as the pair built here does
(tests/test_fmi_behaviour.py). For FMUs of your own whose reset you do not trust, a session
with ``keep=False`` (``sweep --fresh``) keeps nothing: every run as on its own.
"""

from .fmu import Fmu, FmuError, file_key
from .loop import loop_signals
from .master import Algorithm

__all__ = ["Session"]


class Session:
    """Instances, buffers and loop descriptions kept from run to run (see the module).

    ``keep``: False for a session that keeps nothing. ``reused`` counts the instances
    handed out again, ``opened`` the new ones.
    """

    def __init__(self, keep=True):
        self.keep = keep
        self._idle = {}           # (file version, instance name, drive, logging) -> instance
        self._loops = {}          # (id, id) of two model descriptions -> (both, LoopSignals)
        self._algorithm = None    # (shape, Algorithm)
        self._out = {}            # id of an instance handed out -> its key
        self.reused = self.opened = 0

    def fmu(self, path, instance_name, parameters=None, logging=False, drive="cs"):
        """An instance as :func:`~.fmu.Fmu` opens it: a kept one of this file and name (reset,
        given ``parameters`` as its start values), else a new one."""
        key = (file_key(str(path)), instance_name, drive, bool(logging))
        fmu = self._idle.pop(key, None)
        if fmu is None:
            self.opened += 1
            fmu = Fmu(path, instance_name, parameters, logging, drive)
        else:
            try:
                fmu.configure(parameters)
            except KeyError:                        # no such variable: kept for the next run
                self._idle[key] = fmu
                raise
            self.reused += 1
        self._out[id(fmu)] = key
        return fmu

    def release(self, fmu, completed):
        """The end of an instance's run: reset and kept if the run ``completed`` (and the
        session keeps), else freed."""
        key = self._out.pop(id(fmu), None)
        if completed and self.keep and key is not None:
            try:
                fmu.recycle()
            except FmuError:
                pass
            else:
                other = self._idle.pop(key, None)   # one kept per key (another freed)
                if other is not None:
                    other.close()
                self._idle[key] = fmu
                return
        fmu.close()
        self._algorithm = None

    def loop(self, controller_md, plant_md):
        """:func:`~.loop.loop_signals` of two model descriptions, read once."""
        key = (id(controller_md), id(plant_md))
        if key not in self._loops:
            self._loops[key] = (controller_md, plant_md, loop_signals(controller_md, plant_md))
        return self._loops[key][2]

    def algorithm(self, fmus, connections, sources, h, n_steps, order="gauss-seidel", t0=0.0,
                  rows=None):
        """An :class:`~.master.Algorithm` (its arguments): the kept one, its signals rebound,
        if the run has its shape, else a new one (kept)."""
        shape = (tuple(id(f) for f in fmus), tuple(connections), tuple(sources), h, n_steps, order,
                 t0, rows)          # the ids: the kept algorithm holds those instances
        if self._algorithm is not None and self._algorithm[0] == shape:
            algorithm = self._algorithm[1]
            algorithm.rebind(sources)
            return algorithm
        algorithm = Algorithm(fmus, connections, sources, h, n_steps, order, t0, rows)
        self._algorithm = (shape, algorithm) if self.keep else None
        return algorithm

    def close(self):
        """Free the kept instances."""
        for fmu in self._idle.values():
            fmu.close()
        self._idle.clear()
        self._algorithm = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
