"""The control core (FMI-free) against python-control and exact properties."""

import math

import control as ct
import numpy as np
import pytest
import scipy.linalg

import oracle
from multiscale_fmu.control import (CONVENTIONAL, MULTISCALE, DesignError, DimensionError,
                                    PlantStepper, SampleClock, SampledLaw, feedforward, lqr_pi, zoh)
from multiscale_fmu.interface import CONTROLLER, PLANT, build_controller, build_plant

A, B, CP, TS = oracle.A, oracle.B, oracle.CP, oracle.TS
Q = [2e6, 1e3, 1e12]
EPS = np.finfo(float).eps


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b))


@pytest.mark.parametrize("q_int", [1e8, 1e12, 1e14])
def test_gains_match_python_control_lqr(q_int):
    KC, KI, _, _ = oracle.gains(q_int)
    d = lqr_pi(A, B, CP, [2e6, 1e3, q_int], [[1.0]])
    assert rel_err(d.K_C, KC) < 1e-9
    assert rel_err(d.K_I, KI) < 1e-9
    assert np.all(d.poles.real < 0)
    # K_I = sqrt(q_int / r_u) for this plant: an exact property of the scalar-input LQ design
    assert d.K_I[0, 0] == pytest.approx(np.sqrt(q_int), rel=1e-9)


def test_feedforward_is_the_equilibrium():
    Nx, Nu = feedforward(A, B, CP)
    r = 1e-3
    # The residual's rounding bound, row by row (Higham, Accuracy and Stability, Thm 9.4):
    # LAPACK's solve (partial pivoting) returns z = [N_x; N_u] with (M + dM) z = [0; 1],
    # |dM| <= gamma_3n P |L||U|, n = 3, for M = [[A, B], [C', 0]] = P L U; evaluating the rows
    # (A N_x r + B N_u r, C' N_x r - r) rounds by at most gamma_4 |M||z| r more (3 products,
    # then r); gamma_k <= k eps. Row 2 is 5477.53 x 1 mm less 3.19 x 1717 x 1 mm: its terms
    # are 5.5, so one rounding of one of them is already 4e-16; the bound there is 3e-14.
    M = np.block([[A, B], [CP, np.zeros((1, 1))]])
    z = np.vstack([Nx, Nu])
    P, L, U = scipy.linalg.lu(M)
    bound = (9 * P @ np.abs(L) @ np.abs(U) @ np.abs(z) + 4 * np.abs(M) @ np.abs(z)) * EPS * r
    assert np.all(np.abs(A @ Nx * r + B @ Nu * r) <= bound[:2])
    assert abs((CP @ Nx)[0, 0] * r - r) <= bound[2]                 # C' x_R = r
    assert Nx[1, 0] == pytest.approx(5.69, rel=1e-12)          # x_vel = 5.69 x_pos at rest
    assert Nu[0, 0] == pytest.approx(-5477.53 / 3.19, rel=1e-12)


@pytest.mark.parametrize("h", [2e-4, 5e-5, 1e-3])
def test_zoh_matches_python_control(h):
    Ad, Bd = zoh(A, B, h)
    d = ct.c2d(ct.ss(A, B, np.eye(2), 0), h, "zoh")
    assert rel_err(Ad, d.A) < 1e-12
    assert rel_err(Bd, d.B) < 1e-12


def loop(mode, r, n, order="gauss-seidel", h=TS, q_int=1e12, plant_params=None, **ctrl):
    """Core steppers in closed loop: returns x_p, xi rows for k = 0..n-1."""
    law, _ = build_controller(CONTROLLER, dict(mode=mode, q_int=q_int, **ctrl))
    plant = build_plant(PLANT, plant_params or {})
    clock = SampleClock(0.0, law.Ts)
    xs, xis, u_prev = [], [], [0.0]
    for k in range(n):
        xs.append(list(plant.x))
        xis.append(law.xi[0])
        y = list(plant.x)
        for _ in range(clock.due(k * h, h)):
            law.sample([r] + y)
        u = law.u if order == "gauss-seidel" else u_prev
        u_prev = list(law.u)
        plant.step(u, h)
    return np.array(xs), np.array(xis)


@pytest.mark.parametrize("mode", ["multiscale", "conventional"])
@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_closed_loop_matches_hand_built_matrix(mode, order):
    n = 1500
    ref = oracle.simulate(mode, 1e-3, n, order)
    xs, xis = loop(MULTISCALE if mode == "multiscale" else CONVENTIONAL, 1e-3, n, order)
    assert rel_err(xs[:, 0], ref[:, 0]) < 1e-9
    assert rel_err(xs[:, 1], ref[:, 1]) < 1e-9
    if mode == "conventional":
        assert rel_err(xis, ref[:, 4]) < 1e-9
    # the loop is stable: the position settles at the setpoint
    assert xs[-1, 0] == pytest.approx(1e-3, rel=1e-6)


def test_nominal_multiscale_keeps_integral_at_zero():
    """Eq. 18: model and plant equal and starting together -> x_m = x_p, xi = 0."""
    n = 1500
    xs, xis = loop(MULTISCALE, 1e-3, n)
    _, xis_conv = loop(CONVENTIONAL, 1e-3, n)
    assert np.max(np.abs(xis)) < 1e-12 * np.max(np.abs(xis_conv))
    law, _ = build_controller(CONTROLLER, {"mode": MULTISCALE})
    plant = build_plant(PLANT, {})
    for _ in range(n):
        law.sample([1e-3] + list(plant.x))
        plant.step(law.u, TS)
        assert np.allclose(law.xm, plant.x, rtol=1e-12, atol=1e-20)


def test_responses_are_scale_invariant():
    """100-nm and 1-mm steps, normalized, agree (the loop is linear)."""
    big, _ = loop(MULTISCALE, 1e-3, 1000)
    small, _ = loop(MULTISCALE, 100e-9, 1000)
    assert rel_err(small[:, 0] / 100e-9, big[:, 0] / 1e-3) < 1e-9


def test_controller_samples_only_at_its_instants():
    """A communication step h = Ts/4 gives the same samples as h = Ts."""
    n = 400
    coarse, _ = loop(MULTISCALE, 1e-3, n)
    fine, _ = loop(MULTISCALE, 1e-3, 4 * n, h=TS / 4)
    assert rel_err(fine[::4, 0], coarse[:, 0]) < 1e-9


def test_plant_is_exact_for_any_step():
    p1, p2 = PlantStepper(A, B, [1e-6, 0.0]), PlantStepper(A, B, [1e-6, 0.0])
    for _ in range(10):
        p1.step([0.5], 1e-4)
    p2.step([0.5], 1e-3)
    assert rel_err(p1.x, p2.x) < 1e-10


@pytest.mark.parametrize("kwargs, match", [
    (dict(R=[[0.0]]), "R: must be positive definite"),
    (dict(R=[[-1.0]]), "R: must be positive definite"),
    (dict(Q=[2e6, -1e3, 1e12]), "Q: must be positive semi-definite"),
    (dict(Q=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]), "Q: must be symmetric"),
    (dict(B=[[0.0], [0.0]]), r"\(A~, B~\): not stabilizable"),
    (dict(B=[[0.0], [0.0], [1.0]]), "B: must have 2 rows"),
    (dict(A=[[1.0, 2.0, 3.0]]), "A: must be square"),
    (dict(Q=[1.0, 2.0]), "Q: expected shape"),
    (dict(A=[[np.nan, 1.0], [5477.53, 0.0]]), "A: contains a non-finite number"),
])
def test_invalid_designs_raise_named_errors(kwargs, match):
    args = dict(A=A, B=B, Cp=CP, Q=Q, R=[[1.0]])
    args.update(kwargs)
    with pytest.raises(DesignError, match=match):
        lqr_pi(**args)


def test_dimension_error_is_a_design_error():
    with pytest.raises(DimensionError):
        lqr_pi(A, B, [[1.0, 0.0, 0.0]], Q, [[1.0]])


def test_no_setpoint_equilibrium_is_refused():
    # a zero at s = 0 on the integrated output: C' x_R = r has no equilibrium
    A0 = np.array([[0.0, 1.0], [0.0, -1.0]])
    with pytest.raises(DesignError, match="singular"):
        feedforward(A0, np.array([[1.0], [0.0]]), [[0.0, 1.0]])


@pytest.mark.parametrize("params, match", [
    ({"r_u": 0.0}, "r_u: the LQ input weight must be > 0"),
    ({"r_u": -1.0}, "r_u: the LQ input weight must be > 0"),
    ({"Ts": 0.0}, "Ts: the sample period must be > 0"),
    ({"Ts": -2e-4}, "Ts: the sample period must be > 0"),
    ({"q_pos": float("nan")}, "q_pos: must be a finite number"),
    ({"a21": float("inf")}, "a21: must be a finite number"),
    ({"q_int": -1.0}, "q_int: an LQ state weight must be >= 0"),
    ({"mode": 7}, "mode: must be one of"),
    ({"b1": 0.0, "b2": 0.0}, "not stabilizable"),
    ({"gain": 1.0}, "unknown parameter"),
])
def test_controller_parameters_are_checked_by_name(params, match):
    with pytest.raises(DesignError, match=match):
        build_controller(CONTROLLER, params)


def test_laws_have_the_documented_matrices():
    """Mode 1's integral is driven by y - x_m, mode 0's by y - r."""
    d = lqr_pi(A, B, CP, Q, [[1.0]])
    ms = SampledLaw(A, B, CP, d, TS, MULTISCALE, [0.0, 0.0])
    cv = SampledLaw(A, B, CP, d, TS, CONVENTIONAL, [0.0, 0.0])
    for law in (ms, cv):
        law.sample([1e-3, 2e-4, 0.0])
    assert ms.xi[0] == pytest.approx(TS * 2e-4, rel=1e-12)
    assert cv.xi[0] == pytest.approx(TS * (2e-4 - 1e-3), rel=1e-12)
    # same command from the same state in both modes
    assert ms.u == cv.u


def _run_mode(mode, n=1500, load_at=None, **params):
    law, design = build_controller(CONTROLLER, dict(mode=mode, **params))
    plant = build_plant(PLANT, {})
    xs, us, xis = [], [], []
    for k in range(n):
        xs.append(plant.x[0])
        law.sample([1e-3] + list(plant.x))
        us.append(law.u[0])
        xis.append(law.xi[0])
        plant.step([law.u[0] + (0.2 if load_at is not None and k >= load_at else 0.0)], TS)
    return np.array(xs), np.array(us), np.array(xis), law, design


def test_integral_reset_holds_the_integral_until_the_setpoint_is_reached():
    xs, _, xis, law, _ = _run_mode(3)
    reached = np.flatnonzero(np.abs(xs - 1e-3) <= 0.02 * 1e-3)[0]
    assert reached > 10
    assert np.all(xis[:reached] == 0.0)
    # released at the sample that sees the band: forward Euler from zero
    assert xis[reached] == pytest.approx(TS * (xs[reached] - 1e-3), rel=1e-12)


def test_gain_switching_schedule_and_bumpless_transfer():
    xs, us, xis, law, design = _run_mode(2, switch_time=0.03, ramp_time=0.02)
    assert (law.k_switch, law.k_ramp) == (150, 100)
    law.since = 0
    assert law.blend() == 0.0
    law.since = 149
    assert law.blend() == 0.0
    law.since = 150
    assert law.blend() == pytest.approx(0.01)
    law.since = 249
    assert law.blend() == 1.0
    # the integral force K_I(lam) xi is continuous through the ramp: no jump in u
    assert np.max(np.abs(np.diff(us[100:400]))) < 0.05 * np.max(np.abs(us))
    assert xs[-1] == pytest.approx(1e-3, rel=1e-4)


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_every_mode_rejects_a_load_with_the_main_gains(mode):
    """After the transients all modes are the same loop: the same load response."""
    x_ref = _run_mode(0, n=2500, load_at=1250)[0]
    x = _run_mode(mode, n=2500, load_at=1250)[0]
    dev, dev_ref = x[1250:] - x[1249], x_ref[1250:] - x_ref[1249]
    assert np.max(np.abs(dev - dev_ref)) < 1e-3 * np.max(np.abs(dev_ref))


@pytest.mark.parametrize("params, match", [
    ({"mode": 2, "switch_time": -1.0}, r"switch_time: must lie in \[0, 1e\+06\] s, got -1"),
    ({"mode": 3, "reset_band": 1.5}, "reset_band: must lie in"),
    ({"mode": 2, "q_int_track": -1.0}, "q_int_track: an LQ state weight"),
])
def test_switching_parameters_are_checked(params, match):
    with pytest.raises(DesignError, match=match):
        build_controller(CONTROLLER, params)


def test_discrete_design_matches_python_control_dlqr():
    from multiscale_fmu.control import dlqr_pi
    KC, KI, _, _ = oracle.gains(1e12, discrete_Ts=TS)
    d = dlqr_pi(A, B, CP, Q, [[1.0]], TS)
    assert rel_err(d.K_C, KC) < 1e-9 and rel_err(d.K_I, KI) < 1e-9
    assert np.abs(d.poles).max() < 1.0
    # close to the continuous design at 5 kHz, not equal
    c = lqr_pi(A, B, CP, Q, [[1.0]])
    assert 1e-3 < rel_err(d.K, c.K) < 0.1


def test_discrete_design_is_used_only_when_asked():
    _, cont = build_controller(CONTROLLER, {})
    _, disc = build_controller(CONTROLLER, {"design": 1})
    KC, KI, _, _ = oracle.gains(1e12)
    assert rel_err(cont.K_C, KC) < 1e-9
    assert rel_err(disc.K_C, KC) > 1e-3
    with pytest.raises(DesignError, match="design: must be 0"):
        build_controller(CONTROLLER, {"design": 2})


def test_discrete_design_closed_loop_matches_the_oracle():
    law, _ = build_controller(CONTROLLER, {"design": 1, "mode": CONVENTIONAL})
    plant = build_plant(PLANT, {})
    xs = []
    for _ in range(1000):
        xs.append(plant.x[0])
        law.sample([1e-3] + list(plant.x))
        plant.step(law.u, TS)
    ref = oracle.simulate("conventional", 1e-3, 1000, discrete=True)
    assert rel_err(xs, ref[:, 0]) < 1e-9


def test_matvec_is_the_left_to_right_sum_of_each_row():
    """The compiled product equals the plain left-to-right sum bit for bit (the native
    flavour's loop) and numpy's product to rounding; bad matrices are refused."""
    from multiscale_fmu.control.kernel import matvec

    rng = np.random.default_rng(5)
    for m, n in ((1, 1), (3, 6), (24, 36)):
        M = rng.standard_normal((m, n)) * 10.0 ** rng.uniform(-8, 8, (m, n))
        z = (rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 6, n)).tolist()
        f = matvec(M.tolist())
        out = f(z)
        for row, value in zip(M.tolist(), out):
            acc = 0.0
            for c, x in zip(row, z):
                acc = acc + c * x
            assert value == acc
        assert np.allclose(out, M @ np.array(z), rtol=1e-12, atol=0)
        assert f.rows == tuple(map(tuple, M.tolist()))
    for bad in ([[1.0, float("nan")]], [[1.0], [1.0, 2.0]], [[]]):
        with pytest.raises(ValueError, match="matvec"):
            matvec(bad)


def test_beyond_is_the_stop_check_of_the_left_to_right_sums():
    """The plant's compiled stop check equals any(|row . z| >= limit) with the rows summed
    left to right (zero terms left out change no magnitude), at and around the limits."""
    from multiscale_fmu.control.kernel import exceeds

    rng = np.random.default_rng(8)
    for m, n in ((1, 2), (3, 12), (6, 12)):
        for _ in range(50):
            M = rng.standard_normal((m, n)) * (rng.random((m, n)) < 0.5)
            M[rng.random((m, n)) < 0.2] = 1.0
            limits = rng.uniform(1e-4, 1e-2, m)
            f = exceeds(M.tolist(), limits.tolist())
            for scale in (1e-4, 3e-3, 1e-1):
                z = (rng.standard_normal(n) * scale).tolist()
                sums = []
                for row in M.tolist():
                    acc = 0.0
                    for c, x in zip(row, z):
                        acc = acc + c * x
                    sums.append(acc)
                assert f(z) == any(abs(v) >= t for v, t in zip(sums, limits))
            # exactly at a limit counts as beyond (the stop is reached)
            row = [0.0] * n
            row[0] = 1.0
            g = exceeds([row], [2.5e-3])
            assert g([2.5e-3] + [7.0] * (n - 1)) and not g([np.nextafter(2.5e-3, 0)] + [0.0] * (n - 1))
    for rows, limits in (([[1.0]], [0.0]), ([[1.0]], [float("inf")]), ([[1.0], [2.0]], [1.0]), ([], [])):
        with pytest.raises(ValueError, match="beyond"):
            exceeds(rows, limits)


def test_the_compiled_rk4_is_the_readable_one_bit_for_bit():
    """force_model 1's integrator is generated straight-line code; it must be the RK4 written
    with em_force and left-to-right sums, bit for bit, for one and several substeps, SISO
    and MIMO, and raise GapClosed where that one does."""
    from multiscale_fmu.control.plant import GapClosed, PlantStepper, em_force

    def reference(A, B, G, gap, bias, x, u, d, dt, m):
        F_rows = np.hstack([A, B]).tolist()

        def dot(row, z):
            acc = None
            for c, v in zip(row, z):
                acc = c * v if acc is None else acc + c * v
            return acc

        def deriv(s):
            F = []
            for k in range(B.shape[1]):
                g = dot(G[k], s)
                if not abs(g) < gap[k]:
                    raise GapClosed(k, g / gap[k])
                F.append(em_force(g, u[k], gap[k], bias[k]) + d[k])
            return [dot(row, s + F) for row in F_rows]

        for _ in range(m):
            k1 = deriv(x)
            k2 = deriv([a + 0.5 * dt * b for a, b in zip(x, k1)])
            k3 = deriv([a + 0.5 * dt * b for a, b in zip(x, k2)])
            k4 = deriv([a + dt * b for a, b in zip(x, k3)])
            x = [a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        return x

    rng = np.random.default_rng(12)
    A = np.array([[-5.69, 1.0], [5477.53, 0.0]])
    cases = [(A, np.array([[0.0], [3.19]]), np.array([[1.0, 0.0]]), [5e-3], [8.585470219435736])]
    A2 = np.kron(np.eye(2), A)
    B2 = np.array([[0.0, 0.0], [3.19, 1.0], [0.0, 0.0], [-1.0, 3.19]])
    cases.append((A2, B2, np.array([[1.0, 0.0, 0.3, 0.0], [-0.2, 0.0, 1.0, 0.0]]), [5e-3, 4e-3], [8.6, 5.0]))
    for A_, B_, G, gap, bias in cases:
        n, r = B_.shape
        plant = PlantStepper(A_, B_, np.zeros(n), force_model=1, gap=gap, F_bias=bias, G=G)
        for h in (2e-4, 3e-3):                                   # 1 and several substeps
            m = max(1, math.ceil(h * plant._rho / 0.01))
            for _ in range(20):
                x = (rng.standard_normal(n) * 1e-3).tolist()
                u = (rng.standard_normal(r) * 3).tolist()
                d = (rng.standard_normal(r) * 0.2).tolist()
                try:
                    want = reference(A_, B_, G.tolist(), gap, bias, x, u, d, h / m, m)
                except GapClosed as exc:
                    with pytest.raises(GapClosed) as got:
                        plant._rk4_compiled(x, u, d, h / m, m)
                    assert (got.value.index, got.value.ratio) == (exc.index, exc.ratio)
                    continue
                assert plant._rk4_compiled(x, u, d, h / m, m) == (want, False)   # (no stops)
        x = [1.2 * gap[0]] + [0.0] * (n - 1)                  # beyond the first gap
        with pytest.raises(GapClosed) as got:
            plant._rk4_compiled(x, [0.0] * r, [0.0] * r, 2e-4, 1)
        assert got.value.index == 0 and got.value.ratio == pytest.approx(1.2)
