"""Cart-pole physics, friction law and LQR of the pendulum study (thesis eqs. 3.18-3.27)."""

from __future__ import annotations

import json
import math
from importlib import resources

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from roadsurface.pendulum.dynamics import (
    STATE_NAMES,
    Mode,
    PendulumParams,
    State,
    accelerations,
    derivatives,
    drive_force,
    linearise,
    sample_times,
    simulate,
)
from roadsurface.pendulum.friction import (
    DEFAULT_STICK_BAND,
    NOMINAL,
    FrictionCoefficients,
    FrictionSchedule,
    constant_coefficients,
    karnopp_friction,
    static_friction,
    stribeck_friction,
    time_varying_coefficients,
)
from roadsurface.pendulum.lqr import lqr_gain

P = PendulumParams()
F_N = P.normal_force
ZERO_GAIN = np.zeros(4)


def _stribeck(v: np.ndarray | float, mu: FrictionCoefficients = NOMINAL) -> np.ndarray:
    return stribeck_friction(v, mu.mu_c, mu.mu_s, F_N, P.v_s, P.gamma, P.epsilon)


def test_parameters_are_table_3_3() -> None:
    ref = json.loads(resources.files("roadsurface.data.reference").joinpath("thesis_results.json").read_text())
    par = ref["inverted_pendulum"]["parameters"]
    assert (P.M, P.m, P.l, P.g) == (par["M_kg"], par["m_kg"], par["l_m"], par["g"])
    assert (P.alpha, P.beta, P.epsilon) == (par["alpha_N_per_V"], par["beta_Ns_per_m"], par["epsilon_Ns_per_m"])
    assert (P.v_s, P.gamma) == (par["v_s_m_per_s"], par["gamma"])
    assert (NOMINAL.mu_s, NOMINAL.mu_c) == (par["mu_s"], par["mu_c"])
    assert F_N == pytest.approx((0.815 + 0.210) * 9.8)  # eq. 3.22


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_accelerations_satisfy_eqs_3_18_and_3_19(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s = rng.normal(0.0, [0.2, 0.8, 1.0, 2.0])
    volt, fric = rng.normal(0.0, 5.0), rng.normal(0.0, 1.0)
    xdd, tdd = accelerations(s, volt, fric, P)
    x_dot, th, th_dot = s[2], s[1], s[3]
    f_app = P.alpha * volt - P.beta * x_dot  # eq. 3.21
    r1 = (P.M + P.m) * xdd - P.m * P.l * math.sin(th) * th_dot**2 + P.m * P.l * math.cos(th) * tdd - (f_app + fric)
    r2 = P.m * P.l * math.cos(th) * xdd - P.m * P.g * P.l * math.sin(th) + 4 / 3 * P.m * P.l**2 * tdd
    assert abs(r1) < 1e-12 and abs(r2) < 1e-12


def test_linearisation_matches_finite_differences() -> None:
    A, B = linearise(P)
    h = 1e-6
    s0 = np.zeros(4)
    A_fd = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        A_fd[:, j] = (derivatives(s0 + e, 0.0, 0.0, P) - derivatives(s0 - e, 0.0, 0.0, P)) / (2 * h)
    B_fd = (derivatives(s0, h, 0.0, P) - derivatives(s0, -h, 0.0, P)) / (2 * h)
    np.testing.assert_allclose(A, A_fd, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(B[:, 0], B_fd, rtol=1e-7, atol=1e-7)
    # the upright pendulum is unstable in open loop (one eigenvalue with positive real part)
    assert np.linalg.eigvals(A).real.max() > 1.0


def test_lqr_is_stable_and_solves_the_riccati_equation() -> None:
    design = lqr_gain()
    A, B, Q, R, P_ = design.A, design.B, design.Q, design.R, design.P
    assert np.all(design.closed_loop_eigenvalues.real < 0)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - B @ design.K[None, :])),
                               np.sort_complex(design.closed_loop_eigenvalues))
    # independent solution: stable invariant subspace of the Hamiltonian matrix
    H = np.block([[A, -B @ np.linalg.solve(R, B.T)], [-Q, -A.T]])
    w, v = np.linalg.eig(H)
    stable = v[:, w.real < 0]
    P_ref = np.real(stable[4:] @ np.linalg.inv(stable[:4]))
    np.testing.assert_allclose(P_, P_ref, rtol=1e-6, atol=1e-6)
    residual = A.T @ P_ + P_ @ A - P_ @ B @ np.linalg.solve(R, B.T) @ P_ + Q
    assert np.abs(residual).max() < 1e-6 * np.abs(Q).max()
    assert np.all(np.linalg.eigvalsh(P_) > 0)


@pytest.mark.parametrize("duration", [0.5, 3.0])
def test_lqr_holds_the_pendulum_up_from_the_test_state(duration: float) -> None:
    traj = simulate(State(0.0, 0.05, 0.0, 0.0), lqr_gain().K, constant_coefficients(), duration=duration)
    theta = traj.column("theta")
    assert np.abs(theta).max() <= 0.05 + 1e-9  # never leans further than it started
    assert np.abs(theta[traj.t > 0.3]).max() < 0.02
    assert np.abs(traj.column("x")).max() < 0.2
    assert np.abs(traj.voltage).max() < 10.0


def test_sample_times_are_500_from_1ms_to_half_a_second() -> None:
    t = sample_times(0.5, 1e-3)
    assert t.size == 500 and t[0] == pytest.approx(0.001) and t[-1] == pytest.approx(0.5)
    np.testing.assert_allclose(np.diff(t), 1e-3)


# ---------------------------------------------------------------- friction law


def test_stribeck_opposes_motion_and_has_its_limits() -> None:
    v = np.concatenate([-np.logspace(-6, 1, 50), np.logspace(-6, 1, 50)])
    f = _stribeck(v)
    assert np.all(np.sign(f) == -np.sign(v))
    # at vanishing speed: the static level; far above v_s: Coulomb + viscous
    assert _stribeck(1e-9) == pytest.approx(-NOMINAL.mu_s * F_N, rel=1e-6)
    assert _stribeck(-1e-9) == pytest.approx(NOMINAL.mu_s * F_N, rel=1e-6)
    assert _stribeck(2.0) == pytest.approx(-NOMINAL.mu_c * F_N - P.epsilon * 2.0, rel=1e-9)
    # the value at v = v_s is mu_c + (mu_s - mu_c)/e
    assert _stribeck(P.v_s) == pytest.approx(-(NOMINAL.mu_c + (NOMINAL.mu_s - NOMINAL.mu_c) / math.e) * F_N - P.epsilon * P.v_s)


def test_stribeck_is_continuous_away_from_zero() -> None:
    for side in (1.0, -1.0):
        v = side * np.linspace(1e-3, 2.0, 20001)
        jumps = np.abs(np.diff(_stribeck(v)))
        assert jumps.max() < 1e-3  # dv = 1e-4 m/s: a Lipschitz function, no jumps
    # the Stribeck dip: below the viscous line the force first decreases in magnitude
    assert abs(_stribeck(0.001)) > abs(_stribeck(0.1)) - P.epsilon * 0.1


def test_static_friction_sticks_below_and_breaks_away_above_mu_s_F_N() -> None:
    limit = NOMINAL.mu_s * F_N
    f = np.array([-2 * limit, -0.5 * limit, 0.0, 0.3 * limit, 0.999 * limit, limit, 3 * limit])
    out = static_friction(f, NOMINAL.mu_s, F_N)
    np.testing.assert_allclose(out, [limit, 0.5 * limit, 0.0, -0.3 * limit, -0.999 * limit, -limit, -limit])


def test_karnopp_band_switches_at_its_edges() -> None:
    limit = NOMINAL.mu_s * F_N
    band = DEFAULT_STICK_BAND

    def fk(v: float, drive: float) -> float:
        return float(karnopp_friction(v, drive, NOMINAL.mu_c, NOMINAL.mu_s, F_N, P.v_s, P.gamma, P.epsilon, band))

    assert fk(0.0, 0.4 * limit) == pytest.approx(-0.4 * limit)  # stuck: cancels the drive exactly
    assert fk(0.5 * band, -0.4 * limit) == pytest.approx(0.4 * limit)
    assert fk(0.0, 5 * limit) == pytest.approx(-limit)  # breaking away
    assert fk(2 * band, 0.4 * limit) == pytest.approx(float(_stribeck(2 * band)))  # sliding: Stribeck
    # at the band edge the sliding force is the break-away level (plus the tiny viscous term)
    assert fk(band, 5 * limit) == pytest.approx(-limit, abs=P.epsilon * band + 1e-6)


def test_time_varying_coefficients_follow_eqs_3_26_3_27() -> None:
    s = time_varying_coefficients()
    assert s.at(0.0) == FrictionCoefficients(0.009, 0.011)
    assert s.at(0.1249) == FrictionCoefficients(0.009, 0.011)
    assert s.at(0.125) == FrictionCoefficients(0.04287, 0.08610)
    assert s.at(0.3754) == FrictionCoefficients(0.04287, 0.08610)
    assert s.at(0.3755) == FrictionCoefficients(0.02, 0.05)
    mu_c, mu_s = s.mu_arrays([0.0, 0.2, 0.4])
    np.testing.assert_allclose(mu_c, [0.009, 0.04287, 0.02])
    np.testing.assert_allclose(mu_s, [0.011, 0.0861, 0.05])
    assert constant_coefficients().at(0.49) == NOMINAL
    with pytest.raises(ValueError, match="breaks"):
        FrictionSchedule("bad", (0.1,), (NOMINAL,))


# ---------------------------------------------------------------- simulation


def test_free_frictionless_cart_pole_conserves_energy() -> None:
    p = PendulumParams(alpha=0.0, beta=0.0, epsilon=0.0)
    free = FrictionSchedule("none", (), (FrictionCoefficients(0.0, 0.0),))
    traj = simulate(State(0.0, 0.2, 0.1, 0.0), ZERO_GAIN, free, p, duration=0.5)
    x_dot, th, th_dot = traj.column("x_dot"), traj.column("theta"), traj.column("theta_dot")
    energy = (0.5 * (p.M + p.m) * x_dot**2 + p.m * p.l * np.cos(th) * x_dot * th_dot
              + 0.5 * 4 / 3 * p.m * p.l**2 * th_dot**2 + p.m * p.g * p.l * np.cos(th))
    assert np.ptp(energy) < 1e-6 * abs(energy[0])
    assert th[-1] > 0.5  # it did fall: the test is not trivially static
    # momentum-like check: no horizontal external force, so (M+m) xdot + m l cos(theta) thetadot is constant
    px = (p.M + p.m) * x_dot + p.m * p.l * np.cos(th) * th_dot
    assert np.ptp(px) < 1e-6


def test_sliding_cart_decelerates_like_the_1d_friction_ode_then_sticks() -> None:
    p = PendulumParams(m=1e-9)  # pendulum of negligible mass: a lone cart
    traj = simulate(State(0.0, 0.0, 0.3, 0.0), ZERO_GAIN, constant_coefficients(), p, duration=0.5)

    def cart(_t: float, y: np.ndarray) -> np.ndarray:
        fric = stribeck_friction(y[1], NOMINAL.mu_c, NOMINAL.mu_s, p.normal_force, p.v_s, p.gamma, p.epsilon)
        return np.array([y[1], (-p.beta * y[1] + float(fric)) / (p.M + p.m)])

    stop = traj.column("x_dot") <= DEFAULT_STICK_BAND
    t_stop = traj.t[np.argmax(stop)]
    assert 0.01 < t_stop < 0.4
    moving = traj.t < t_stop - 2e-3
    ref = solve_ivp(cart, (0.0, float(traj.t[moving][-1])), [0.0, 0.3], t_eval=traj.t[moving], method="LSODA", rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(traj.column("x")[moving], ref.y[0], atol=1e-7)
    np.testing.assert_allclose(traj.column("x_dot")[moving], ref.y[1], atol=1e-6)
    # once stopped it stays stuck at rest, friction balancing the (zero) drive
    after = traj.t > t_stop + 1e-3
    assert np.all(traj.mode[after] == Mode.STUCK)
    assert np.ptp(traj.column("x")[after]) == 0.0
    np.testing.assert_allclose(traj.friction[after], 0.0, atol=1e-7)  # 1e-9 kg pendulum
    assert np.all(traj.friction[moving] < 0)  # opposed the forward motion


def test_stuck_cart_friction_cancels_the_drive_force() -> None:
    traj = simulate(State(0.0, 0.05, 0.0, 0.0), lqr_gain().K)
    stuck = traj.mode == Mode.STUCK
    assert stuck.sum() > 20  # the LQR test run has a stick phase (Campbell et al.'s problem)
    for i in np.flatnonzero(stuck)[::10]:
        drive = drive_force(traj.states[i], float(traj.voltage[i]), P)
        assert traj.friction[i] == pytest.approx(-drive, abs=1e-9)
        assert abs(drive) < NOMINAL.mu_s * F_N
        xdd, _ = accelerations(traj.states[i], float(traj.voltage[i]), float(traj.friction[i]), P)
        assert abs(xdd) < 1e-9
    assert np.all(np.abs(traj.friction) <= NOMINAL.mu_s * F_N + P.epsilon * np.abs(traj.column("x_dot")) + 1e-9)


def test_simulate_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="4 finite numbers"):
        simulate([0.0, 0.1, 0.0], lqr_gain().K)
    with pytest.raises(ValueError, match="gain"):
        simulate(State(0, 0, 0, 0), np.zeros(3))
    with pytest.raises(ValueError, match="whole number"):
        sample_times(0.5, 0.0003)
    assert STATE_NAMES == ("x", "theta", "x_dot", "theta_dot")
