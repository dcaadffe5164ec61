"""Acceptance tests of issue 3: the simulator's physics against theory and the stated limits."""

from __future__ import annotations

from typing import Any

import numpy as np
from simulator_lab import KMH, Lab

from roadsurface.simulator.dynamics import linear_single_track, yaw_rate_gain
from roadsurface.simulator.tyre import default_tyre, effective_rolling_radius
from roadsurface.simulator.vehicle import G, default_vehicle


def _tail(x: np.ndarray, seconds: float = 1.0) -> float:
    return float(np.mean(x[-int(seconds / 0.1):]))


def _moving_mean(x: np.ndarray, n: int = 10) -> np.ndarray:
    return np.convolve(x, np.ones(n) / n, mode="valid")


def test_yaw_rate_gain_matches_linear_single_track(dry_lab: Lab) -> None:
    """Steady cornering <= 0.3 g on dry: yaw rate / road-wheel angle within 10 % of the bicycle model."""
    v, t = default_vehicle(), default_tyre()
    lst = linear_single_track(v, t)
    assert lst["K_us"] > 0  # the FWD hatchback understeers
    for name, speed in (("corner_15", 15.0), ("corner_25", 25.0)):
        run = dry_lab[name]
        ay = abs(_tail(run["Ay_SM"]))
        assert 0.05 * G < ay <= 0.3 * G, (name, ay / G)
        delta = 0.5 * (_tail(run["delta_L1"]) + _tail(run["delta_R1"]))
        gain = _tail(run["AVz"]) / delta
        expected = yaw_rate_gain(v, t, _tail(run["Vx_SM"]))
        assert abs(gain / expected - 1.0) < 0.10, (name, gain, expected, speed)


def test_max_steady_lateral_acceleration_follows_mu(dry_lab: Lab) -> None:
    """The largest steady (1 s mean) lateral acceleration lies in [0.8, 1.05] mu g."""
    for mu in (0.1, 0.5, 0.9):
        ay = _moving_mean(np.abs(dry_lab[f"limit_{mu}"]["Ay_SM"])).max()
        assert 0.8 * mu * G <= ay <= 1.05 * mu * G, (mu, ay / (mu * G))


def _tyre_braking(run: Any) -> Any:
    """Deceleration the tyres' braking forces give the car (m/s^2), without drag and rolling resistance."""
    fx = sum(run[f"Fx_{w}"] for w in ("L1", "R1", "L2", "R2"))
    return -fx / default_vehicle().body.mass_kg


def test_peak_braking_deceleration_bounded_by_mu(dry_lab: Lab, no_abs_lab: Lab) -> None:
    """Peak straight-line braking deceleration <= 1.05 mu g; >= 0.8 mu g with ABS on.

    The upper bound is on what the road's friction gives (the tyres' braking
    forces); aerodynamic drag and rolling resistance come on top and are about
    0.2 mu g on ice at 90 km/h. The lower bound is on the measured ``Ax_SM``.
    """
    for mu in (0.1, 0.5, 0.9):
        abs_on, abs_off = dry_lab[f"brake_abs_{mu}"], no_abs_lab[f"brake_noabs_{mu}"]
        assert _tyre_braking(abs_on).max() <= 1.05 * mu * G, (mu, _tyre_braking(abs_on).max() / (mu * G))
        assert _tyre_braking(abs_off).max() <= 1.05 * mu * G, (mu, _tyre_braking(abs_off).max() / (mu * G))
        assert (-abs_on["Ax_SM"]).max() >= 0.8 * mu * G, (mu, (-abs_on["Ax_SM"]).max() / (mu * G))


def test_abs_keeps_wheels_rolling_and_locking_without_it(dry_lab: Lab, no_abs_lab: Lab) -> None:
    """With ABS the wheels keep turning under full pedal; without it the fronts lock on ice."""
    on = dry_lab["brake_abs_0.1"]
    off = no_abs_lab["brake_noabs_0.1"]
    late = slice(15, None)  # from 1.5 s
    assert np.all(on["kappa_L1"][late] > -0.5)
    assert np.all(off["kappa_L1"][late] < -0.9)


def test_free_rolling_wheel_speed_times_effective_radius_is_speed(dry_lab: Lab) -> None:
    """At constant speed, omega r_e equals the forward speed within 1 % (all four wheels)."""
    run = dry_lab["free_rolling"]
    t = default_tyre()
    vx = _tail(run["Vx_SM"])
    for w in ("L1", "R1", "L2", "R2"):
        r_e = float(effective_rolling_radius(t, _tail(run[f"Fz_{w}"])))
        assert abs(_tail(run[f"AVy_{w}"]) * r_e / vx - 1.0) < 0.01, w


def test_coasting_never_gains_kinetic_energy(dry_lab: Lab) -> None:
    run = dry_lab["coast"]
    v = default_vehicle()
    ke = 0.5 * v.body.mass_kg * (run["Vx_SM"] ** 2 + run["Vy_SM"] ** 2)
    assert np.all(np.diff(ke) <= 1e-6 * ke[0])
    assert ke[-1] < 0.9 * ke[0]  # and it does slow down (drag, rolling resistance, engine braking)


def test_double_lane_change_tracks_path(dry_lab: Lab) -> None:
    """Closed-loop driver keeps the ISO double lane change within 0.3 m of the path at 80 km/h on dry."""
    run = dry_lab["dlc_80"]
    path = dry_lab.plans["dlc_80"].path
    assert path is not None
    err = path.lateral_offset(run["x"], run["y"])
    assert np.abs(err).max() <= 0.3, np.abs(err).max()
    assert run["y"].max() > 3.0  # it did change lanes


def test_accelerate_and_brake_ends_at_rest(dry_lab: Lab) -> None:
    run = dry_lab["acc_brake"]
    assert run["Vx_SM"].max() > 15.0
    assert abs(run["Vx_SM"][-1]) < 0.05  # m/s
    assert np.all(np.abs(run["AVy_L1"][-5:]) < 0.5)


def test_increasing_speed_reaches_full_throttle(dry_lab: Lab) -> None:
    run = dry_lab["inc_speed"]
    assert run["throttle"].max() > 0.99
    assert np.all(np.diff(run["Vx_SM"][30:]) > 0)  # keeps accelerating
    assert run["Vx_SM"][0] == 0.0


def test_sine_sweep_lateral_acceleration_carries_the_surface(dry_lab: Lab) -> None:
    """The same sine sweep at 100 km/h peaks at |Ay| <= 0.13 g on ice and >= 0.5 g on dry."""
    ice = np.abs(dry_lab["sweep_0.1"]["Ay_SM"]).max()
    dry = np.abs(dry_lab["sweep_0.9"]["Ay_SM"]).max()
    assert ice <= 0.13 * G, ice / G
    assert dry >= 0.5 * G, dry / G


def test_speed_is_held_in_steady_cornering(dry_lab: Lab) -> None:
    run = dry_lab["corner_25"]
    assert abs(_tail(run["Vx_SM"]) - 25.0) < 0.5


def test_sixty_kmh_limit_runs_start_at_speed(dry_lab: Lab) -> None:
    for mu in (0.1, 0.5, 0.9):
        assert abs(dry_lab[f"limit_{mu}"]["Vx_SM"][0] - 60 * KMH) < 0.01
