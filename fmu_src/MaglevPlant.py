"""MaglevPlant FMU: the identified x-axis of the maglev stage (paper eq. 22).

``x' = A x + B (u + d)``, ``y = x + n``, advanced by the exact zero-order-hold
discretization of each communication step (u + d held over the step), so any
step size gives the exact sampled trajectory; no ODE solver is involved.
"""

from maglev_core import PLANT_DEFAULTS, build_plant

from slave_base import TableSlave, Var, model_parameters

INF = float("inf")


class MaglevPlant(TableSlave):
    author = "multiscale-fmu project"
    description = ("Linear maglev nanopositioner x-axis (Shakir & Kim, eq. 22) with input "
                   "disturbance and measurement noise; exact ZOH per communication step")
    version = "0.1.0"

    VARIABLES = (
        Var("u", "Real", "input", "continuous", "N", "Force command, held over the communication step"),
        Var("d", "Real", "input", "continuous", "N", "Input (load) disturbance added to u, held over the step"),
        Var("n_pos", "Real", "input", "continuous", "m", "Position measurement noise at the end of the next step"),
        Var("n_vel", "Real", "input", "continuous", "m/s", "Second-state measurement noise at the end of the next step"),
        Var("y_pos", "Real", "output", "continuous", "m", "Measured position x_pos + n_pos"),
        Var("y_vel", "Real", "output", "continuous", "m/s", "Measured second state x_vel + n_vel"),
        Var("x_pos", "Real", "output", "continuous", "m", "True position"),
        Var("x_vel", "Real", "output", "continuous", "m/s", "True second state (5.69 x_pos at rest)"),
    ) + model_parameters("Plant matrix") + (
        Var("x0_pos", "Real", "parameter", "fixed", "m", "Initial position"),
        Var("x0_vel", "Real", "parameter", "fixed", "m/s", "Initial second state"),
    )

    def __init__(self, **kwargs):
        self.u = self.d = self.n_pos = self.n_vel = 0.0
        for name, value in PLANT_DEFAULTS.items():
            setattr(self, name, value)
        self.x_pos, self.x_vel = self.x0_pos, self.x0_vel
        self.y_pos, self.y_vel = self.x_pos, self.x_vel
        self.plant = None
        super().__init__(**kwargs)

    def exit_initialization_mode(self):
        self.initialized = self.guarded("invalid parameter", self._build)

    def _build(self):
        self.plant = build_plant(self.parameters())
        self._outputs(self.plant.x)

    def internal_state(self):
        return None if self.plant is None else {"x": list(self.plant.x)}

    def restore_internal(self, state):
        if state is None:
            self.plant = None
            return
        self.plant = build_plant(self.parameters())
        self.plant.x = [float(v) for v in state["x"]]

    def _outputs(self, x):
        self.x_pos, self.x_vel = x
        self.y_pos = self.x_pos + self.n_pos
        self.y_vel = self.x_vel + self.n_vel

    def _step(self, t, h):
        self.check_step(t, h)
        if self.plant is None:
            raise RuntimeError("fmi2DoStep before initialization ended")
        force = self.u + self.d
        if not (-INF < force < INF and -INF < self.n_pos + self.n_vel < INF):
            raise ValueError(f"inputs must be finite, got u = {self.u!r}, d = {self.d!r}, "
                             f"n_pos = {self.n_pos!r}, n_vel = {self.n_vel!r}")
        self._outputs(self.plant.step((force,), h))
        self.t_next = t + h
