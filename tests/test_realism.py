"""Beyond the linear model: actuator limits with anti-windup, the reference governor, travel
stops, sensor resolution, measurement delay and the electromagnetic force law, in both
flavours, against oracles written here from the equations (scipy's solve_ivp for the
continuous plant, python-control's gains) and exact properties."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import oracle
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = pytest.mark.fmu
FLAVOURS = ["python", "native"]
A, B, TS = oracle.A, oracle.B, oracle.TS


def run(fmu_dir, flavour, **kw):
    kw.setdefault("duration", 0.3)
    return simulate(Scenario(flavour=flavour, **kw), fmu_dir)


def em_phi(g, u, gap, bias):
    """The electromagnet pair's force minus its linear stiffness, written from its definition."""
    a, e = u / bias, g / gap
    return bias / 4 * ((1 + a) ** 2 / (1 - e) ** 2 - (1 - a) ** 2 / (1 + e) ** 2) - bias * e


def oracle_loop(n, r, u_max=math.inf, anti_windup=True, force=None, travel=math.inf, du_max=math.inf):
    """Conventional optimal PI (mode 0) at Ts = h, Gauss-Seidel, the plant integrated by
    solve_ivp between the samples with the clipped command held; the controller written from
    eq. 6 with python-control's gains, clipping (in magnitude, and in slew: within du_max Ts
    of the last command, 0 before the first) and conditional integration from their
    definitions. Returns x_pos, x_vel and u per step."""
    KC, KI, Nx, Nu = oracle.gains()
    F = (Nu + KC @ Nx).item()
    x, xi, rows, last = np.zeros(2), 0.0, [], 0.0
    for _ in range(n):
        v = F * r - (KC @ x).item() - KI.item() * xi       # y = x (no noise)
        u = min(max(v, -u_max, last - du_max * TS), u_max, last + du_max * TS)
        last = u
        xi_new = xi + TS * (x[0] - r)
        if anti_windup and u != v and (-KI.item() * (xi_new - xi)) * (v - u) > 0:
            xi_new = xi
        xi = xi_new

        def rhs(_, z):
            f = u if force is None else u + force(z[0], u)
            return A @ z + B[:, 0] * f
        x = solve_ivp(rhs, (0.0, TS), x, rtol=1e-12, atol=1e-18, method="DOP853").y[:, -1]
        rows.append((x[0], x[1], u))
    return np.array(rows)


@pytest.mark.parametrize("flavour", FLAVOURS)
@pytest.mark.parametrize("anti_windup", [1, 0])
def test_a_saturated_loop_equals_the_oracle(fmu_dir, flavour, anti_windup):
    """1-mm step, u_max = 10 N in controller and plant (the unlimited law asks 14.8 N)."""
    res = run(fmu_dir, flavour, mode="conventional", amplitude=1e-3, duration=0.08,
              controller={"u_max": 10.0, "anti_windup": anti_windup}, plant={"u_max": 10.0})
    ref = oracle_loop(399, 1e-3, u_max=10.0, anti_windup=bool(anti_windup))
    x, u = res["plant.x_pos"][1:400], res["plant.u"][:399]     # plant.u[k]: the command of step k
    assert np.max(np.abs(u)) == 10.0                      # it did saturate
    assert np.max(np.abs(x - ref[:, 0])) <= 1e-8 * 1e-3
    assert np.max(np.abs(u - ref[:, 2])) <= 1e-6


@pytest.mark.parametrize("flavour", FLAVOURS)
@pytest.mark.parametrize("anti_windup", [1, 0])
def test_a_slew_limited_loop_equals_the_oracle(fmu_dir, flavour, anti_windup):
    """du_max = 2000 N/s (0.4 N per sample; the 1-mm step asks 14.8 N at once): the command
    ramps, and the anti-windup takes a slew-limited sample for a limited one."""
    res = run(fmu_dir, flavour, mode="conventional", amplitude=1e-3, duration=0.08,
              controller={"du_max": 2000.0, "anti_windup": anti_windup})
    ref = oracle_loop(399, 1e-3, du_max=2000.0, anti_windup=bool(anti_windup))
    x, u = res["plant.x_pos"][1:400], res["plant.u"][:399]
    steps = np.abs(np.diff(np.r_[0.0, u]))
    assert np.max(steps) <= 2000.0 * TS * (1 + 1e-12) and np.max(steps) > 0.99 * 2000.0 * TS
    assert np.max(np.abs(x - ref[:, 0])) <= 1e-8 * 1e-3
    assert np.max(np.abs(u - ref[:, 2])) <= 1e-6


@pytest.mark.parametrize("mode", ["conventional", "multiscale", "switching", "reset"])
def test_the_slew_limit_holds_in_every_mode_and_the_flavours_agree(fmu_dir, mode):
    """du_max = 500 N/s with a step, a return and a load: in every mode the command changes by
    at most du_max Ts per sample; in mode 1 the governed reference model's own command too
    (recovered from its samples), so the plant still follows the model and the integral stays
    at zero until the load; the flavours agree to 1e-9."""
    kw = dict(mode=mode, amplitude=1e-3, duration=0.3, setpoints=[(0.15, 0.0)],
              loads=[(0.25, 0.2)], controller={"du_max": 500.0})
    py, nat = run(fmu_dir, "python", **kw), run(fmu_dir, "native", **kw)
    for res in (py, nat):
        steps = np.abs(np.diff(np.r_[0.0, res["controller.u"]]))
        assert np.max(steps) <= 500.0 * TS * (1 + 1e-12)
    for key in ("controller.u", "plant.x_pos", "controller.xm_pos", "controller.xi"):
        assert np.max(np.abs(py[key] - nat[key])) <= 1e-9 * np.max(np.abs(py[key])), key
    if mode == "multiscale":
        import control as ct
        d = ct.c2d(ct.ss(A, B, np.eye(2), 0), TS, "zoh")
        xm = np.vstack([py["controller.xm_pos"], py["controller.xm_vel"]])
        bd = np.asarray(d.B)[:, 0]
        um = (xm[:, 1:] - np.asarray(d.A) @ xm[:, :-1]).T @ bd / float(bd @ bd)   # sample k's
        assert np.max(np.abs(np.diff(np.r_[0.0, um]))) <= 500.0 * TS * (1 + 1e-9)
        before_load = py["time"] < 0.25
        assert np.max(np.abs(py["controller.xi"][before_load])) < 1e-12
        assert abs(py["plant.x_pos"][int(0.149 / TS)] - 1e-3) < 1e-6     # it did get there


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_anti_windup_holds_the_integral_and_cuts_the_overshoot(fmu_dir, flavour):
    """Conventional PI, 1-mm step, u_max = 6 N (the unlimited law asks 14.8 N): while the
    command is saturated the integral holds, so it winds up less and the overshoot falls
    (44 % -> 27 %); once the command is inside its limit both integrate alike."""
    kw = dict(mode="conventional", amplitude=1e-3, duration=0.4, plant={"u_max": 6.0})
    on = run(fmu_dir, flavour, controller={"u_max": 6.0, "anti_windup": 1}, **kw)
    off = run(fmu_dir, flavour, controller={"u_max": 6.0, "anti_windup": 0}, **kw)
    peak_on, peak_off = (np.max(r["plant.x_pos"]) / 1e-3 - 1 for r in (on, off))
    assert peak_off - peak_on > 0.1 and np.max(np.abs(off["controller.xi"])) > 1.5 * np.max(
        np.abs(on["controller.xi"]))
    held = lambda r: int(np.sum(np.diff(r["controller.xi"][1:]) == 0.0))  # noqa: E731
    assert held(on) >= held(off) + 10                     # held while saturated
    for r in (on, off):
        assert abs(r["plant.x_pos"][-1] - 1e-3) < 1e-8


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_the_governed_reference_model_stays_within_its_limit_and_the_integral_at_zero(fmu_dir, flavour):
    """Mode 1, 2-mm step, u_max = 5 N (holding 2 mm takes 3.4 N): the model's own command,
    recovered from its samples, never exceeds u_max; plant = model, so the plant follows it
    exactly and the integral stays at zero (eq. 18), and the step settles without touching
    the stop. Clipping alone would let the model run away (see law.py)."""
    res = run(fmu_dir, flavour, mode="multiscale", amplitude=2e-3, controller={"u_max": 5.0},
              plant={"u_max": 5.0})
    import control as ct
    d = ct.c2d(ct.ss(A, B, np.eye(2), 0), TS, "zoh")
    xm = np.vstack([res["controller.xm_pos"], res["controller.xm_vel"]])
    um = (xm[:, 2:] - np.asarray(d.A) @ xm[:, 1:-1]).T @ np.asarray(d.B)[:, 0] / float(np.asarray(d.B)[:, 0] @ np.asarray(d.B)[:, 0])
    assert np.max(np.abs(um)) <= 5.0 * (1 + 1e-9) and np.max(np.abs(um)) > 4.9
    assert np.max(np.abs(res["controller.xi"])) < 1e-6 * 2e-3 * 0.3
    assert np.max(res["plant.x_pos"]) < 2.03e-3 and abs(res["plant.x_pos"][-1] - 2e-3) < 1e-9
    assert np.max(np.abs(res["controller.u"])) <= 5.0


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_the_stage_stops_at_its_travel(fmu_dir, flavour):
    """Conventional PI overshoots a 2-mm step by 38 %: the stops at +-2.5 mm (the default)
    hold it; at the stop the stage is at rest (x_vel = dx/dt + 5.69 x = 5.69 x)."""
    res = run(fmu_dir, flavour, mode="conventional", amplitude=2e-3)
    x, v = res["plant.x_pos"], res["plant.x_vel"]
    assert np.max(x) <= 2.5e-3 * (1 + 1e-12) and np.max(x) >= 2.5e-3 * (1 - 1e-12)
    at = x >= 2.5e-3 * (1 - 1e-12)
    assert at.sum() > 5
    assert np.allclose(v[at], 5.69 * x[at], rtol=1e-9)
    assert abs(x[-1] - 2e-3) < 1e-7                       # and it comes back


def test_at_stop_is_a_boolean_output_of_both_flavours(fmu_dir):
    from multiscale_fmu.harness.runtime.fmu import Fmu

    for name in ("MaglevPlant", "MaglevPlantNative"):
        f = Fmu(fmu_dir / f"{name}.fmu", "p")
        try:
            f.initialize(0.0, {"travel": 1e-6})
            assert f.get(["at_stop"]) == [False]
            f.set("u", 1.0)
            for k in range(50):
                f.do_step(k * TS, TS)
            assert f.get(["at_stop"]) == [True]
        finally:
            f.close()


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_resolution_and_delay_shape_the_measurement(fmu_dir, flavour):
    """y_pos is a multiple of the resolution; with delay = 3 it is x_pos three steps earlier
    (plus the noise, rounded)."""
    res = run(fmu_dir, flavour, mode="multiscale", amplitude=1e-3, duration=0.1, noise_pos=2.5e-9,
              plant={"res_pos": 1e-9, "delay": 3})
    y, x, n = res["plant.y_pos"], res["plant.x_pos"], res["plant.n_pos"]
    q = y / 1e-9
    assert np.max(np.abs(q - np.round(q))) < 1e-6
    # row k (after step k): y measures x of row k-3 plus the noise input of step k, which the
    # master records in row k-1, when it sets it
    expect = 1e-9 * np.floor((x[:-3] + n[2:-1]) / 1e-9 + 0.5)
    assert np.array_equal(y[3:], expect)
    assert np.all(res["loop.y"] == x)                     # the metrics see the true position


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_the_nonlinear_plant_equals_solve_ivp(fmu_dir, flavour):
    """force_model 1 in the conventional loop: the FMU's RK4 against solve_ivp (DOP853 at
    1e-12) of the same law; and its linearization: a 100-nm step is the linear plant's to
    1e-9 of the step (the push-pull force is odd in the gap: the error is cubic) while a 1-mm
    step (a fifth of the gap) differs by tenths of a percent."""
    gap, bias = 5e-3, 5477.53 * 5e-3 / 3.19
    res = run(fmu_dir, flavour, mode="conventional", amplitude=1e-3, duration=0.06,
              plant={"force_model": 1})
    # the coil currents cannot reverse: the pair takes |u| <= F_bias (the law asks 14.8 N)
    ref = oracle_loop(299, 1e-3, force=lambda g, u: em_phi(g, min(max(u, -bias), bias), gap, bias) - u)
    assert np.max(np.abs(res["plant.x_pos"][1:300] - ref[:, 0])) <= 1e-7 * 1e-3
    for amplitude, lo, hi in ((100e-9, 0.0, 1e-9), (1e-3, 1e-3, 5e-2)):
        # the same limit (F_bias) in both, known to the controller: only the force law differs
        lim = {"controller": {"u_max": bias}, "plant": {"u_max": bias}}
        nl = run(fmu_dir, flavour, mode="multiscale", amplitude=amplitude, controller=lim["controller"],
                 plant={"force_model": 1, **lim["plant"]})
        lin = run(fmu_dir, flavour, mode="multiscale", amplitude=amplitude, **lim)
        diff = np.max(np.abs(nl["plant.x_pos"] - lin["plant.x_pos"])) / amplitude
        assert lo <= diff <= hi, (amplitude, diff)


@pytest.mark.parametrize("case", [
    dict(mode="multiscale", amplitude=2e-3, controller={"u_max": 5.0}, plant={"u_max": 5.0}),
    dict(mode="switching", amplitude=2e-3, controller={"u_max": 8.0, "anti_windup": 0}, plant={"u_max": 8.0}),
    dict(mode="reset", amplitude=1e-3, controller={"u_max": 8.0}, plant={"u_max": 8.0, "travel": 1.2e-3}),
    dict(mode="multiscale", amplitude=1e-3, plant={"force_model": 1, "res_pos": 1e-9, "delay": 1},
         noise_pos=2.5e-9),
    dict(mode="conventional", amplitude=1e-3, plant={"force_model": 1, "gap": 4e-3}, loads=[(0.2, 0.3)]),
])
def test_both_flavours_agree(fmu_dir, case):
    py, nat = (run(fmu_dir, fl, **case) for fl in FLAVOURS)
    for key in ("plant.x_pos", "plant.x_vel", "controller.u", "controller.xi", "controller.xm_pos"):
        # xi in mode 1 is rounding noise (~1e-19 m s): compare it on its physical scale
        scale = max(np.max(np.abs(py[key])), case["amplitude"] * TS)
        assert np.max(np.abs(py[key] - nat[key])) <= 1e-9 * scale, key


@pytest.mark.parametrize("flavour", FLAVOURS)
@pytest.mark.parametrize("who, name, value, says", [
    ("controller", "u_max", -1.0, "u_max: the command limit must be >= 0 (0 or INF: no limit), got -1"),
    ("controller", "u_max", float("nan"), "u_max: must be a number >= 0 (0 or INF: no limit), got nan"),
    ("controller", "du_max", -float("inf"), "du_max: must be a number >= 0 (0 or INF: no limit), got -inf"),
    ("controller", "anti_windup", 2, "anti_windup: must be 0 (off) or 1 (conditional integration), got 2"),
    ("controller", "travel", -1e-3,
     "travel: the reference model's travel must be >= 0 (0 or INF: none), got -0.001"),
    ("plant", "travel", -1e-3, "travel: the travel must be >= 0 (0 or INF: no stops), got -0.001"),
    ("plant", "u_max", float("nan"), "u_max: must be a number >= 0 (0 or INF: no limit), got nan"),
    ("plant", "delay", 1001, "delay: must be a whole number of steps in 0..1000, got 1001"),
    ("plant", "force_model", 3, "force_model: must be 0 (linear) or 1 (electromagnetic), got 3"),
    ("plant", "res_pos", -1e-9, "res_pos: the sensor resolution must be >= 0 (0: off), got -1.0000000000000001e-09"),
    ("plant", "gap", 0.0, "gap: the air gap must be > 0, got 0"),
])
def test_bad_limits_are_refused_naming_the_parameter(fmu_dir, flavour, who, name, value, says):
    from multiscale_fmu.harness.runtime.master import RunError

    with pytest.raises(RunError, match="invalid parameter") as exc:
        run(fmu_dir, flavour, mode="multiscale", amplitude=1e-3, duration=0.01, **{who: {name: value}})
    assert says in str(exc.value)


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_a_closed_gap_is_an_error_not_a_crash(fmu_dir, flavour):
    from multiscale_fmu.harness.runtime.master import RunError

    with pytest.raises(RunError, match="air gap of actuator 1 closed"):
        run(fmu_dir, flavour, mode="multiscale", amplitude=1e-3, duration=0.3,
            plant={"force_model": 1, "travel": float("inf"), "gap": 1.2e-3})


@pytest.mark.parametrize("flavour", FLAVOURS)
@pytest.mark.parametrize("amplitude", [2.5e-3, 4e-3])
def test_the_governor_told_the_travel_keeps_the_model_inside_it(fmu_dir, flavour, amplitude):
    """A setpoint at the stop, or beyond it, with the controller's travel 2 % inside the
    plant's stops: the model and the stage stop at that travel, never at the stop, the
    integral stays at zero; conventional PI with the same setpoint sits on the stop."""
    told = 0.98 * 2.5e-3
    ms = run(fmu_dir, flavour, mode="multiscale", amplitude=amplitude, duration=0.3,
             controller={"u_max": 6.0, "travel": told}, plant={"u_max": 6.0})
    assert np.max(ms["controller.xm_pos"]) <= told * (1 + 1e-12)
    assert np.max(ms["plant.x_pos"]) <= told * (1 + 1e-9) < 2.5e-3
    assert abs(ms["plant.x_pos"][-1] - told) < 1e-12
    assert np.max(np.abs(ms["controller.xi"])) < 1e-15
    lq = run(fmu_dir, flavour, mode="conventional", amplitude=amplitude, duration=0.3,
             controller={"u_max": 6.0, "travel": told}, plant={"u_max": 6.0})
    assert lq["plant.x_pos"][-1] >= 2.5e-3 * (1 - 1e-12)   # the travel governs only the model


def test_the_told_travel_run_is_the_same_in_both_flavours(fmu_dir):
    kw = dict(mode="multiscale", amplitude=3e-3, duration=0.2,
              controller={"u_max": 6.0, "travel": 2.45e-3}, plant={"u_max": 6.0})
    py, nat = (run(fmu_dir, fl, **kw) for fl in FLAVOURS)
    for key in ("plant.x_pos", "controller.u", "controller.xm_pos"):
        assert np.max(np.abs(py[key] - nat[key])) <= 1e-9 * np.max(np.abs(py[key])), key


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_at_stop_is_recorded_by_every_loop_and_counted_in_the_metrics(fmu_dir, flavour, monkeypatch, tmp_path):
    """The master records Boolean outputs (0/1 columns): plant.at_stop is true exactly where
    the stage ended a step on a stop; the compiled loop and the Python loop give the same
    table; window metrics count the steps at the stop, also from a record of every 5th row."""
    import multiscale_fmu.harness.runtime.master as master
    from multiscale_fmu.harness.runtime.scenario import Scenario, simulate, window_metrics

    kw = dict(mode="conventional", amplitude=2e-3, duration=0.1, flavour=flavour,
              controller={"u_max": 6.0, "anti_windup": 0}, plant={"u_max": 6.0})
    fast = simulate(Scenario(**kw), fmu_dir)
    stop, x = fast["plant.at_stop"], fast["plant.x_pos"]
    assert set(np.unique(stop)) == {0.0, 1.0}
    assert np.array_equal(stop == 1.0, np.abs(x) >= 2.5e-3 * (1 - 1e-12))
    m = window_metrics(Scenario(**kw), fast)
    assert m["time_at_stop_s"] == pytest.approx(np.count_nonzero(stop[1:]) * TS, abs=1e-15)
    assert m["time_at_stop_s"] > 0.01
    sparse = simulate(Scenario(**kw), fmu_dir, every=5)
    assert window_metrics(Scenario(**kw), sparse)["time_at_stop_s"] == pytest.approx(m["time_at_stop_s"], abs=1e-15)
    monkeypatch.setattr(master, "loop", lambda: None)           # the Python loop
    slow = simulate(Scenario(**kw), fmu_dir)
    assert fast.columns == slow.columns
    for c in fast.columns:
        assert np.array_equal(fast[c], slow[c]), c


@pytest.mark.parametrize("name", ["MultiscaleController", "MultiscaleControllerNative"])
def test_a_refused_step_keeps_nothing_of_it(fmu_dir, name):
    """An input so large that the command overflows: fmi2DoStep returns fmi2Error naming the
    command, and the state is the one before the step (found by the fuzz run: the Python
    flavour kept u = -inf, and its saved state could then not be restored)."""
    from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError

    f = Fmu(fmu_dir / f"{name}.fmu", "c")
    try:
        f.initialize(0.0, {"mode": 2})
        f.set("r", 1e-3)
        f.set("y_pos", 1e-4)
        for k in range(10):
            f.do_step(k * TS, TS)
        outs = ("u", "xm_pos", "xm_vel", "xi")
        before = f.get(outs)
        f.set("y_vel", 1e308)
        state = f.get_state()                       # the state before the step, its input set
        with pytest.raises(FmuError, match="the command u is not finite"):
            f.do_step(10 * TS, TS)
        assert f.get(outs) == before
        after = f.get_state()                       # allowed in the error state
        f.set_state(after)                          # and restorable (it was not: u = -inf)
        a, b = f.serialize_state(state), f.serialize_state(after)
        if name == "MultiscaleController":          # the model's part (JSON) is the one before
            import json
            part = lambda raw: json.loads(raw[raw.index(b'{"'):])["internal"]  # noqa: E731
            assert part(a) == part(b)
        # the saved states differ only by the state machine's state and the failure's text
        assert b.count(b"the command u is not finite") == 1 and a.count(b"not finite") == 0
        f.free_state(state)
        f.free_state(after)
    finally:
        f.close()


@pytest.mark.parametrize("name", ["MaglevPlant", "MaglevPlantNative"])
def test_a_noise_input_that_is_not_finite_is_refused_at_initialization(fmu_dir, name):
    """y = x + n is an output from initialization on: a NaN noise input set then is refused
    when initialization ends (and by the initial-unknowns preview), naming the input; found
    by the fuzz run (fmi2OK with y_vel = NaN)."""
    from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError

    f = Fmu(fmu_dir / f"{name}.fmu", "p")
    try:
        with pytest.raises(FmuError, match="invalid input: n_vel: the measurement noise must be "
                                           "finite, got nan"):
            f.initialize(0.0, {"n_vel": float("nan")})
    finally:
        f.close()
