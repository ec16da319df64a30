"""MultiscaleController FMU: optimal PI (mode 0) or multiscale model following (mode 1).

A thin FMI wrapper of :mod:`maglev_core`: the LQ design runs when
initialization ends (``exit_initialization_mode``), the sampled law runs at
its own sample instants ``t0 + j Ts`` inside ``do_step``.
"""

from maglev_core import CONTROLLER_DEFAULTS, SampleClock, build_controller

from slave_base import TableSlave, Var, model_parameters

D = CONTROLLER_DEFAULTS
NAN = float("nan")
INF = float("inf")


class MultiscaleController(TableSlave):
    author = "multiscale-fmu project"
    description = ("Reduced-order model-following optimal PI controller for a maglev "
                   "nanopositioner (Shakir & Kim), sampled at Ts")
    version = "0.1.0"

    VARIABLES = (
        Var("r", "Real", "input", "continuous", "m", "Position setpoint y'_R, sampled at t0 + j*Ts"),
        Var("y_pos", "Real", "input", "continuous", "m", "Measured position, sampled at t0 + j*Ts"),
        Var("y_vel", "Real", "input", "continuous", "m/s", "Measured second state (velocity), sampled at t0 + j*Ts"),
        Var("u", "Real", "output", "discrete", "N", "Force command from the latest sample, held until the next one"),
        Var("xm_pos", "Real", "output", "discrete", "m", "Reference-model position after the latest sample (its value for the next sample)"),
        Var("xm_vel", "Real", "output", "discrete", "m/s", "Reference-model second state after the latest sample"),
        Var("xi", "Real", "output", "discrete", "m.s", "Integral state after the latest sample (forward Euler)"),
        Var("mode", "Integer", "parameter", "fixed", None, "Control law: 0 conventional optimal PI (eq. 6), 1 multiscale model following (eq. 7-12), 2 gain switching with a ramp (Sec. III), 3 integral reset until the setpoint is reached (Sec. III)"),
        Var("design", "Integer", "parameter", "fixed", None, "Gain design: 0 continuous LQ as in the paper (default), 1 discrete LQ of the model sampled at Ts"),
        Var("q_pos", "Real", "parameter", "fixed", "1/m2", "LQ weight on the position error"),
        Var("q_vel", "Real", "parameter", "fixed", "s2/m2", "LQ weight on the second-state error"),
        Var("q_int", "Real", "parameter", "fixed", "1/(m2.s2)", "LQ weight on the position integral"),
        Var("r_u", "Real", "parameter", "fixed", "1/N2", "LQ weight on the force, > 0"),
    ) + model_parameters("Controller's plant model") + (
        Var("Ts", "Real", "parameter", "fixed", "s", "Sample period of the control law, > 0"),
        Var("xm0_pos", "Real", "parameter", "fixed", "m", "Initial reference-model position"),
        Var("xm0_vel", "Real", "parameter", "fixed", "m/s", "Initial reference-model second state"),
        Var("q_int_track", "Real", "parameter", "fixed", "1/(m2.s2)", "Mode 2: integral weight of the tracking design used right after a setpoint change"),
        Var("switch_time", "Real", "parameter", "fixed", "s", "Mode 2: time at the tracking gains after a setpoint change, >= 0"),
        Var("ramp_time", "Real", "parameter", "fixed", "s", "Mode 2: duration of the linear blend into the main gains, >= 0"),
        Var("reset_band", "Real", "parameter", "fixed", None, "Mode 3: the integral restarts once |y_pos - r| <= reset_band * |setpoint change|, in (0, 1)"),
        Var("K_pos", "Real", "calculatedParameter", "fixed", "N/m", "Resulting LQ gain on the position, K_C[1]"),
        Var("K_vel", "Real", "calculatedParameter", "fixed", "N.s/m", "Resulting LQ gain on the second state, K_C[2]"),
        Var("K_int", "Real", "calculatedParameter", "fixed", "N/(m.s)", "Resulting LQ gain on the integral, K_I"),
        Var("N_u", "Real", "calculatedParameter", "fixed", "N/m", "Setpoint feedforward u_R = N_u r"),
    )

    def __init__(self, **kwargs):
        self.r = self.y_pos = self.y_vel = 0.0
        self.u = self.xm_pos = self.xm_vel = self.xi = 0.0
        for name, value in D.items():
            setattr(self, name, value)
        self.K_pos = self.K_vel = self.K_int = self.N_u = NAN
        self.law = self.clock = None
        super().__init__(**kwargs)

    def exit_initialization_mode(self):
        self.initialized = self.guarded("invalid parameter", self._design)

    def _design(self):
        self.law, design = build_controller(self.parameters())
        self.K_pos, self.K_vel = (float(k) for k in design.K_C[0])
        self.K_int = float(design.K_I[0, 0])
        self.N_u = float(design.N_u[0, 0])
        self.clock = SampleClock(self.t_next or 0.0, self.Ts)
        self._outputs()

    def internal_state(self):
        if self.law is None:
            return None
        return {"law": self.law.get_state(), "clock": [self.clock.t0, self.clock.j]}

    def restore_internal(self, state):
        if state is None:
            self.law = self.clock = None
            return
        self.law, _ = build_controller(self.parameters())     # same parameters, same design
        self.law.set_state(state["law"])
        t0, j = state["clock"]
        self.clock = SampleClock(t0, self.Ts)
        self.clock.j, self.clock.t_next = j, t0 + j * self.Ts

    def _outputs(self):
        self.u = self.law.u[0]
        self.xm_pos, self.xm_vel, self.xi = self.law.s

    def _step(self, t, h):
        self.check_step(t, h)
        law = self.law
        if law is None:
            raise RuntimeError("fmi2DoStep before initialization ended")
        r, y_pos, y_vel = self.r, self.y_pos, self.y_vel
        if not -INF < r + y_pos + y_vel < INF:
            raise ValueError(f"inputs must be finite, got r = {r!r}, "
                             f"y_pos = {y_pos!r}, y_vel = {y_vel!r}")
        samples = self.clock.due(t, h)
        if samples:
            w = [r, y_pos, y_vel]
            for _ in range(samples):
                law.sample(w)
            self._outputs()
        self.t_next = t + h
