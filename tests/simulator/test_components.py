"""Component models against their equations: steering, powertrain, brakes, road, sampling, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roadsurface.simulator import powertrain as ptr
from roadsurface.simulator.brakes import abs_pressures, demand_pressures, torque_capacity
from roadsurface.simulator.noise import SensorNoise
from roadsurface.simulator.road import Patch, Road
from roadsurface.simulator.sampling import TriangleDecimator
from roadsurface.simulator.steering import kingpin_moments, road_wheel_angles, steering_wheel_torque
from roadsurface.simulator.vehicle import RPM_TO_RAD_S, default_vehicle

V = default_vehicle()


def test_full_ackermann_points_both_wheels_at_one_turn_centre() -> None:
    st = V.steering.__class__(**{**V.steering.__dict__, "ackermann_fraction": 1.0})
    L, t = V.body.wheelbase_m, V.body.track_front_m
    sw = np.array([math.radians(90.0)])
    left, right = road_wheel_angles(sw, st, L, t)
    assert left[0] > right[0] > 0  # left is the inner wheel of a left turn
    # cot(outer) - cot(inner) = t / L (Gillespie eq. 6.3)
    assert 1 / math.tan(right[0]) - 1 / math.tan(left[0]) == pytest.approx(t / L, rel=1e-9)
    par = V.steering.__class__(**{**V.steering.__dict__, "ackermann_fraction": 0.0})
    l0, r0 = road_wheel_angles(sw, par, L, t)
    assert l0[0] == r0[0] == pytest.approx(sw[0] / V.steering.ratio)


def test_steering_torque_resists_a_left_turn() -> None:
    """Positive side forces with negative aligning moments: the driver holds with positive torque."""
    fx = np.zeros((1, 2))
    fy = np.full((1, 2), 2000.0)
    mz = np.full((1, 2), -60.0)
    ml, mr = kingpin_moments(fx, fy, mz, V.steering)
    expected_kp = -60.0 - V.steering.mechanical_trail_m * 2000.0
    assert ml[0] == pytest.approx(expected_kp) and mr[0] == pytest.approx(expected_kp)
    tq = steering_wheel_torque(ml, mr, np.zeros(1), V.steering)
    assert tq[0] == pytest.approx(-2 * expected_kp / V.steering.ratio * V.steering.assist_fraction)
    assert tq[0] > 0


def test_engine_map_and_its_inverse() -> None:
    pt = V.powertrain
    w = np.array([2000.0, 4000.0]) * RPM_TO_RAD_S
    full = ptr.engine_torque(pt, w, np.ones(2))
    assert full.tolist() == pytest.approx([320.0, 320.0])
    assert np.all(ptr.engine_torque(pt, w, np.zeros(2)) < 0)  # closed throttle drags
    torque = np.array([100.0, -5.0])
    thr = ptr.throttle_for_torque(pt, w, torque)
    assert ptr.engine_torque(pt, w, thr) == pytest.approx(torque)
    assert ptr.engine_torque(pt, np.array([7000.0 * RPM_TO_RAD_S]), np.ones(1))[0] < 0  # rev limiter


def test_converter_torque_is_continuous_at_lock_up() -> None:
    pt = V.powertrain
    thr = np.full(2, 0.5)
    w_lock = ptr.launch_speed(pt, thr[:1])[0] / ptr.gear_ratio(pt, np.array([1]))[0]
    w = np.array([w_lock * (1 - 1e-6), w_lock * (1 + 1e-6)])
    torque, w_e, locked = ptr.driveline_torque(pt, w, np.array([1, 1]), thr)
    assert locked.tolist() == [False, True]
    assert torque[0] == pytest.approx(torque[1], rel=1e-4)
    # at stall the converter multiplies the engine torque
    t_stall, _, _ = ptr.driveline_torque(pt, np.zeros(1), np.array([1]), np.ones(1))
    t_engine = ptr.engine_torque(pt, np.array([pt.converter_stall_speed_rpm * RPM_TO_RAD_S]), np.ones(1))
    g = ptr.gear_ratio(pt, np.array([1]))
    assert t_stall[0] == pytest.approx(pt.driveline_efficiency * g[0] * t_engine[0] * pt.converter_stall_torque_ratio)


def test_shift_schedule_up_down_and_delay() -> None:
    pt = V.powertrain
    g = np.array([1, 3, 3])
    w_wheel = np.array([6500.0, 900.0, 900.0]) * RPM_TO_RAD_S / ptr.gear_ratio(pt, g)
    new = ptr.select_gear(pt, g, w_wheel, np.array([1.0, 0.0, 0.0]), np.array([5.0, 5.0, 0.1]))
    assert new.tolist() == [2, 2, 3]  # up at the redline, down when lugging, not before the delay


def test_brake_proportioning_and_torque() -> None:
    br = V.brakes
    p = demand_pressures(br, np.array([1.0]))[0]
    assert p[0] == p[1] == br.max_pressure_MPa
    knee = br.rear_proportioning_knee_MPa
    assert p[2] == p[3] == pytest.approx(knee + br.rear_proportioning_slope * (br.max_pressure_MPa - knee))
    tq = torque_capacity(br, p[None, :])[0]
    assert tq[0] == pytest.approx(br.torque_gain_front_Nm_per_MPa * br.max_pressure_MPa)


def test_abs_dumps_a_locking_wheel_and_leaves_a_rolling_one() -> None:
    br = V.brakes
    demand = np.full((1, 2), 10.0)
    current = np.full((1, 2), 10.0)
    slip = np.array([[-0.5, -0.01]])
    p, active = abs_pressures(br, demand, current, np.zeros((1, 2)), slip, np.full((1, 2), 20.0), 0.001)
    assert p[0, 0] == pytest.approx(10.0 - br.abs_dump_rate_MPa_s * 0.001)
    assert p[0, 1] == pytest.approx(10.0)
    assert active.tolist() == [[1.0, 0.0]]


def test_road_patches_and_steps() -> None:
    road = Road(0.9, (Patch(10.0, 20.0, 0.1), Patch(2.0, 3.0, 0.5, along="time")))
    assert road.mu_at(np.array([5.0, 15.0, 25.0]), 0.0).tolist() == [0.9, 0.1, 0.9]
    assert road.mu_at(np.array([5.0]), 2.5).tolist() == [0.5]
    steps = Road.steps([0.9, 0.5, 0.1], [100.0, 200.0])
    assert steps.mu_at(np.array([50.0, 150.0, 250.0]), 0.0).tolist() == [0.9, 0.5, 0.1]
    with pytest.raises(ValueError, match="mu must lie"):
        Road(0.0)


def _decimate(signal: np.ndarray, m: int = 100) -> np.ndarray:
    n_out = len(signal) // m
    d = TriangleDecimator(1, n_out, 1, m)
    for i in range(d.n_steps):
        d.add(i, np.array([[signal[i]]]))
    return d.result()[0, :, 0]


def test_triangle_decimator_keeps_slow_signals_and_rejects_aliases() -> None:
    t = np.arange(0, 20.1, 0.001)
    slow = 2.0 + 0.5 * t  # linear: exactly preserved at interior samples
    out = _decimate(slow)
    assert out[1:] == pytest.approx(2.0 + 0.5 * np.arange(len(out))[1:] * 0.1, abs=1e-9)
    # a 9 Hz vibration would alias to 1 Hz at full amplitude if sampled naively
    vib = np.sin(2 * math.pi * 9.0 * t)
    naive = vib[::100][1 : len(out)]
    filt = _decimate(vib)[1:]  # sample 0 sees only half a window
    assert np.abs(naive).max() > 0.5
    assert np.abs(filt).max() < 0.015  # sinc^2(0.9) = 0.012
    # 1 Hz passes with the sinc^2(0.1) = 0.9675 gain of the window and no phase lag
    one = np.sin(2 * math.pi * 1.0 * t)
    gain = (math.sin(0.1 * math.pi) / (0.1 * math.pi)) ** 2
    assert _decimate(one)[5:-5] == pytest.approx(gain * one[::100][5 : len(out) - 5], abs=1e-5)


def test_sensor_noise_is_reproducible_and_quantised() -> None:
    nz = SensorNoise()
    x = np.linspace(0, 10, 50)
    a = nz.apply("Steer_SW", x, np.random.default_rng(3))
    b = nz.apply("Steer_SW", x, np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert not np.allclose(a, x)
    assert np.allclose(np.round(a / 0.1) * 0.1, a)
    with pytest.raises(ValueError, match="unknown channel"):
        SensorNoise({"Speed": (1.0, 0.0, 0.0)})
