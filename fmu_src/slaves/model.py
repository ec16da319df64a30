"""The Python flavour's model: an FMU instance's values and its lifecycle, knowing no FMI.

:class:`ControllerModel` and :class:`PlantModel` hold an FMU's values in one block of doubles
indexed by value reference (the binary shim reads and writes it directly) and do what the
FMI functions ask of them: :meth:`Model.initialize` when initialization ends (the design, or
the plant's stepper, from the parameters), :meth:`Model.step` over a communication step, and
their state beyond the variables (:meth:`~Model.internal_state`, rebuilt and checked by
:meth:`~Model.checked_internal`). Their refusals are exceptions whose messages name the
variables; the FMI binding (:mod:`.fmi2`) turns them into statuses and log messages.
"""

import math

from ..control.law import SampleClock
from ..control.plant import GapClosed, NonFiniteState
from ..interface.parameters import build_controller, build_plant, num

__all__ = ["Model", "ControllerModel", "PlantModel", "InvalidInput"]

INF = math.inf
isfinite = math.isfinite


class InvalidInput(ValueError):
    """An input that initialization cannot take (a non-finite measurement noise)."""


class Model:
    """What both models share: the interface, the value block, the expected communication point."""

    def __init__(self, iface, values):
        self.iface, self.values = iface, values
        self.t_next = 0.0             # the start time (the binding's setup), or 0

    def check_point(self, t, h):
        """Reject a step at a wrong communication point or with h <= 0."""
        if not -math.inf < t < math.inf:
            raise ValueError(f"expected a finite currentCommunicationPoint, got {t!r}")
        if not 0.0 < h < math.inf:
            raise ValueError(f"expected communicationStepSize > 0, got {h!r}")
        if abs(t - self.t_next) > 1e-9 * (h + abs(t)):
            raise ValueError(f"expected currentCommunicationPoint = {self.t_next!r}, "
                             f"got {t!r}")

    def initialize(self, commit=True):
        """Design (or build) from the parameters, set the outputs and calculated parameters;
        ``commit`` False: only those values (a preview in initialization mode)."""
        raise NotImplementedError

    def step(self, t, h):
        """Advance over the communication step ``[t, t + h)``; raises with the reason (and
        keeps the state it had). The point is tested in one expression (:meth:`check_point`
        says why it failed), then the model's own :meth:`_advance`."""
        if not (abs(t) < INF and 0.0 < h < INF and abs(t - self.t_next) <= 1e-9 * (h + abs(t))):
            self.check_point(t, h)
        self._advance(t, h)
        self.t_next = t + h

    def _advance(self, t, h):
        """The model's step over ``[t, t + h)`` at a valid point."""
        raise NotImplementedError

    def internal_state(self):
        """JSON-serializable state beyond the variables (None before initialization)."""
        raise NotImplementedError

    def checked_internal(self, values, internal):
        """The model's attributes from ``internal_state``'s output, rebuilt and checked."""
        raise NotImplementedError

    def _inputs(self, vrs, names):
        """Input values, refused unless every one is finite."""
        values = self.values
        out = [values[vr] for vr in vrs]
        if not all(map(math.isfinite, out)):
            bad = ", ".join(f"{names[vr].name} = {num(values[vr])}" for vr in vrs)
            raise ValueError(f"inputs must be finite, got {bad}")
        return out


class ControllerModel(Model):
    """The sampled control law of :mod:`multiscale_fmu.control.law`: designs when initialization ends,
    samples at its own instants ``t0 + j Ts`` inside :meth:`step`."""

    def __init__(self, iface, values):
        self.law = self.clock = None
        super().__init__(iface, values)
        self._in = iface.vrs("r") + iface.vrs("y")       # w = [r; y]
        self._out = iface.vrs("u") + iface.vrs("xm") + iface.vrs("xi")
        # the same value references as slices of the value block: one read, one write a step
        self._w, self._o = iface.span("r", "y"), iface.span("u", "xm", "xi")
        self._calculated = [(vr, v.targets[0]) for vr, v in enumerate(iface.variables)
                            if v.causality == "calculatedParameter"]

    def initialize(self, commit=True):
        law, design = build_controller(self.iface, self.values)
        gains = {"K_C": design.K_C, "K_I": design.K_I, "N_x": design.N_x, "N_u": design.N_u}
        for vr, (key, i, j) in self._calculated:
            self.values[vr] = float(gains[key][i, j])
        self._outputs(law)
        if commit:
            self.law, self.clock = law, SampleClock(self.t_next, law.Ts)

    def internal_state(self):
        if self.law is None:
            return None
        return {"law": self.law.get_state(), "clock": [self.clock.t0, self.clock.j]}

    def checked_internal(self, values, internal):
        if internal is None:
            return {"law": None, "clock": None}
        law, _ = build_controller(self.iface, values)     # same parameters, same design
        if not isinstance(internal, dict) or set(internal) != {"law", "clock"}:
            raise ValueError("internal: expected law and clock")
        law.set_state(internal["law"])
        t0, j = internal["clock"]
        if not (isinstance(t0, (int, float)) and math.isfinite(t0) and isinstance(j, int)
                and not isinstance(j, bool) and 0 <= j <= 2 ** 53):
            raise ValueError("clock: t0 must be finite and j a count of samples")
        clock = SampleClock(t0, law.Ts)
        clock.j, clock.t_next = j, t0 + j * law.Ts
        return {"law": law, "clock": clock}

    def _outputs(self, law=None):
        law = law or self.law
        self.values[self._o] = law.u + law.s

    def _advance(self, t, h):
        # The per-step path: one read of w, the finiteness of a list tested on its sum first
        # (a sum that is not finite, from an overflow or from an entry, sends it to the test
        # of each entry, which names the entry).
        law = self.law
        if law is None:
            raise RuntimeError("a step before initialization ended")
        w = self.values[self._w]
        if not isfinite(sum(w)):
            w = self._inputs(self._in, self.iface.variables)
        samples = self.clock.due(t, h)
        if samples:
            snap = law.snapshot()
            u = law.sample(w)
            for _ in range(samples - 1):
                u = law.sample(w)
            if not isfinite(sum(u)):
                for vr, value in zip(self._out, u):
                    if not isfinite(value):
                        # refused, and nothing of the step kept: the state is the one before it
                        law.restore(snap)
                        self.clock.undo(samples)
                        raise ValueError(f"the command {self.iface.variables[vr].name} is not "
                                         f"finite ({num(value)}): the inputs are too large for "
                                         "this design")
            self._outputs(law)


class PlantModel(Model):
    """``x' = A x + B (u + d)``, ``y = x + n``, advanced by the exact ZOH of each communication
    step (u + d held over the step): any step size gives the exact sampled trajectory."""

    def __init__(self, iface, values):
        self.plant = None
        super().__init__(iface, values)
        self._u, self._d, self._n = iface.vrs("u"), iface.vrs("d"), iface.vrs("n")
        self._x = iface.vrs("x")
        self._at_stop = iface.slot(("at_stop",))
        # the inputs u, d, n and the outputs y, x as two slices of the value block (one read
        # and one write a step), cut into u, d and n at r and 2 r
        self._sin, self._sout = iface.span("u", "d", "n"), iface.span("y", "x")
        self._r = len(self._u)

    def initialize(self, commit=True):
        plant = build_plant(self.iface, self.values)
        names = self.iface.variables
        for vr in self._n:                # y = x + n from the first output on
            if not math.isfinite(self.values[vr]):
                raise InvalidInput(f"{names[vr].name}: the measurement noise must be finite, got "
                                   f"{num(self.values[vr])}")
        self._outputs(plant)
        if commit:
            self.plant = plant

    def internal_state(self):
        if self.plant is None:
            return None
        return {"x": list(self.plant.x), "history": [list(x) for x in self.plant.history],
                "at_stop": self.plant.at_stop}

    def checked_internal(self, values, internal):
        if internal is None:
            return {"plant": None}
        plant = build_plant(self.iface, values)
        if not isinstance(internal, dict) or set(internal) != {"x", "history", "at_stop"}:
            raise ValueError("internal: expected x, history and at_stop")
        finite = lambda x: (isinstance(x, list) and len(x) == plant.n and all(  # noqa: E731
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x))
        x, history = internal["x"], internal["history"]
        if not finite(x):
            raise ValueError(f"x: expected {plant.n} finite numbers")
        if not (isinstance(history, list) and len(history) == plant.delay and all(map(finite, history))):
            raise ValueError(f"history: expected {plant.delay} states of {plant.n} finite numbers "
                             "(the delay line)")
        if not isinstance(internal["at_stop"], bool):
            raise ValueError("at_stop: expected true or false")
        plant.x = [float(v) for v in x]
        plant.history = [[float(v) for v in h] for h in history]
        plant.at_stop = internal["at_stop"]
        return {"plant": plant}

    def _outputs(self, plant, noise=None):
        values = self.values
        if noise is None:
            noise = values[self._sin][2 * self._r:]
        values[self._sout] = plant.measured(noise) + plant.x
        values[self._at_stop] = 1.0 if plant.at_stop else 0.0

    def _advance(self, t, h):
        plant = self.plant
        if plant is None:
            raise RuntimeError("a step before initialization ended")
        inputs, r = self.values[self._sin], self._r
        u, d, noise = inputs[:r], inputs[r:2 * r], inputs[2 * r:]
        if not isfinite(sum(inputs)):                # an entry, or an overflow of the sum
            for vrs in (self._u, self._d, self._n):
                self._inputs(vrs, self.iface.variables)     # raises naming the inputs
            f = [a + b for a, b in zip(u, d)]
            if not all(map(isfinite, f)):
                raise ValueError(f"the force u + d is not finite ({f})")
        try:
            plant.step(u, h, d)
        except NonFiniteState as exc:
            name = self.iface.variables[self._x[exc.index]].name
            raise ValueError(f"the state {name} is not finite after the "
                             f"step ({num(exc.value)}): the step of {h:g} s is too long for this "
                             "plant, or its input too large") from None
        except GapClosed as exc:
            raise ValueError(f"force_model 1: the air gap of actuator {exc.index + 1} closed in "
                             f"the step (g/gap = {num(exc.ratio)}): the stage hit the magnet "
                             "(travel beyond the gap)") from None
        self._outputs(plant, noise)
