"""The closed loop of the paper's Fig. 1 as a co-simulation of the two FMUs.

Connections: ``plant.y_pos -> controller.y_pos``, ``plant.y_vel ->
controller.y_vel``, ``controller.u -> plant.u``. Signals: the setpoint
``controller.r``, the load ``plant.d`` and the measurement noise
``plant.n_pos``, ``plant.n_vel``. The noise set before step k is the sample
that belongs to the end of the step, ``n(t_{k+1})``; ``n(t_0)`` is the start
value, so that ``y(t_k) = x(t_k) + n(t_k)`` for every k.
"""

from dataclasses import dataclass, field
from pathlib import Path


from . import signals as sig
from .fmu import Fmu
from .master import Connection, run
from .metrics import load_metrics, step_metrics

__all__ = ["H", "Scenario", "simulate", "fmu_paths", "LOOP"]

#: Communication step of the paper's DSP: 5 kHz.
H = 2e-4

LOOP = (Connection("plant", "y_pos", "controller", "y_pos"),
        Connection("plant", "y_vel", "controller", "y_vel"),
        Connection("controller", "u", "plant", "u"))

MODES = {"conventional": 0, "multiscale": 1, "switching": 2, "reset": 3}


@dataclass
class Scenario:
    """A setpoint step with optional load steps and measurement noise.

    The setpoint steps from 0 to ``amplitude`` at ``step_time``; ``setpoints``
    are further ``(time, metres)`` changes (a step sequence). ``loads`` are
    ``(time, newtons)`` steps; noise is white Gaussian with the given standard
    deviations, seeded; ``band_load`` adds seeded band-limited random load
    ``(sigma_N, cutoff_hz)``.
    """

    mode: str = "multiscale"
    amplitude: float = 1e-3
    duration: float = 0.3
    step_time: float = 0.0
    q_int: float = 1e12
    order: str = "gauss-seidel"
    noise_pos: float = 0.0
    noise_vel: float = 0.0
    loads: list = field(default_factory=list)
    setpoints: list = field(default_factory=list)
    band_load: tuple = None
    seed: int = 0
    h: float = H
    controller: dict = field(default_factory=dict)
    plant: dict = field(default_factory=dict)
    flavour: str = "python"

    @property
    def n_steps(self):
        """Steps covering [0, duration]: one row per t_k, t_N = duration."""
        return int(round(self.duration / self.h)) + 1

    def label(self):
        names = {"multiscale": "multiscale", "conventional": "conventional optimal PI",
                 "switching": "gain switching", "reset": "integral reset"}
        return f"{names.get(self.mode, self.mode)} (q_int = {self.q_int:g})"


FLAVOURS = {"python": "", "native": "Native"}


def fmu_paths(fmu_dir, flavour="python"):
    """Paths of the two FMUs of a flavour in ``fmu_dir``, keyed by the Python names.

    ``python``: the pythonfmu FMUs; ``native``: the C FMUs of ``build_fmu.py --native``.
    """
    if flavour not in FLAVOURS:
        raise ValueError(f"flavour must be one of {sorted(FLAVOURS)}, got {flavour!r}")
    fmu_dir = Path(fmu_dir)
    suffix = FLAVOURS[flavour]
    paths = {name: fmu_dir / f"{name}{suffix}.fmu" for name in ("MultiscaleController", "MaglevPlant")}
    for name, path in paths.items():
        if not path.is_file():
            hint = "python build_fmu.py --native" if suffix else "python build_fmu.py"
            raise FileNotFoundError(f"{path} not found: run `{hint}` first")
    return paths


def simulate(sc, fmu_dir, progress=False):
    """Run the scenario; return :class:`harness.master.Result` (raises RunError)."""
    if sc.mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {sc.mode!r}")
    paths = fmu_paths(fmu_dir, sc.flavour)
    n = sc.n_steps
    controller = Fmu(paths["MultiscaleController"], "controller",
                     dict({"mode": MODES[sc.mode], "q_int": sc.q_int}, **sc.controller))
    plant = Fmu(paths["MaglevPlant"], "plant", dict(sc.plant))
    d = sig.load_steps(n, sc.h, sc.loads)
    if sc.band_load:
        sigma, cutoff = sc.band_load
        d = d + sig.band_limited_noise(n, sc.h, sigma, cutoff, sc.seed, channel=2)
    n_pos = sig.white_noise(n + 1, sc.noise_pos, sc.seed, channel=0)
    n_vel = sig.white_noise(n + 1, sc.noise_vel, sc.seed, channel=1)
    setpoint = sig.steps(n, sc.h, [(sc.step_time, sc.amplitude)] + list(sc.setpoints))
    signals = {("controller", "r"): setpoint,
               ("plant", "d"): d,
               ("plant", "n_pos"): n_pos[1:],
               ("plant", "n_vel"): n_vel[1:]}
    start = {"plant": {"n_pos": n_pos[0], "n_vel": n_vel[0]}}
    return run([controller, plant], list(LOOP), signals, sc.h, n, order=sc.order,
               start_values=start, progress=progress)


def window_metrics(sc, result):
    """Step metrics over [step_time, first load) and load metrics after each load."""
    t = result["time"]
    x = result["plant.x_pos"]
    u = result["plant.u"]
    end = min([at for at, _ in sc.loads + sc.setpoints] + [t[-1] + sc.h])
    win = t < end - 1e-12
    out = step_metrics(t[win], x[win], u[win], y0=x[0], target=sc.amplitude, t_step=sc.step_time)
    events = sorted(at for at, _ in sc.loads + sc.setpoints)
    r = result["controller.r"]
    for i, (at, _) in enumerate(sorted(sc.loads)):
        nxt = min([e for e in events if e > at + 1e-12] + [t[-1] + sc.h])
        w = (t >= at - 1e-12) & (t < nxt - 1e-12)
        lm = load_metrics(t[w], x[w], r[w][0], at)
        out.update({f"load{i + 1}_{k}": v for k, v in lm.items()})
    return out
