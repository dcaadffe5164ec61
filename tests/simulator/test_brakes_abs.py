"""ABS from the estimated vehicle speed, deceleration-dependent thresholds, EBD; braking within 10 % of mu g."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from simulator_lab import straight_brake

from roadsurface.data.surfaces import SurfaceType, surface_library
from roadsurface.simulator import Road
from roadsurface.simulator import brakes as brk
from roadsurface.simulator.batch import simulate_plans
from roadsurface.simulator.vehicle import G, VehicleParams, default_vehicle, load_vehicle

BR = default_vehicle().brakes
DT = 0.001
VEHICLE_DIR = Path(brk.__file__).parent / "data" / "vehicles"


def _vehicles() -> list[tuple[str, VehicleParams]]:
    """The default car and every shipped vehicle file whose car has ABS."""
    cars = [("c_class_hatchback", default_vehicle())]
    for p in sorted(VEHICLE_DIR.glob("*.json")):
        v = load_vehicle(p)
        if v.brakes.abs_enabled:
            cars.append((p.stem, v))
    return cars


VEHICLES = _vehicles()


BRAKED = np.ones((2, 4), dtype=bool) == 0  # every wheel has brake pressure
FREE = ~BRAKED


def test_speed_estimate_selects_the_fastest_wheel_while_braking_and_integrates_ax_when_all_slip() -> None:
    tol = BR.speed_estimate_accel_tolerance_m_s2
    ax = np.array([-5.0, -5.0])
    previous = np.array([20.0, 20.0])
    wheels = np.array([[19.0, 19.2, 19.997, 19.5], [17.0, 17.5, 18.0, 18.2]])  # run 1: every wheel slips
    est = brk.estimate_speed(BR, previous, wheels, ax, np.array([True, True]), slice(2, 4), BRAKED, DT)
    assert est[0] == pytest.approx(19.997)  # the fastest wheel is within the plausible band
    assert est[1] == pytest.approx(20.0 + DT * (-5.0 - tol))  # falls at most |ax| + tolerance
    # a wheel spinning back up faster than the car can: the estimate rises at most 0.3 g above ax
    up = brk.estimate_speed(BR, previous, np.full((2, 4), 21.0), ax, np.array([True, True]), slice(2, 4), BRAKED, DT)
    assert up == pytest.approx(20.0 + DT * (-5.0 + brk.PLAUSIBLE_RISE))
    # once the ABS has released every wheel they roll freely: the estimate follows them within 1 g of ax
    free = brk.estimate_speed(BR, previous, wheels, ax, np.array([True, True]), slice(2, 4), FREE, DT)
    assert free[1] == pytest.approx(20.0 + DT * (-5.0 - brk.PLAUSIBLE_FREE))


def test_speed_estimate_while_driving_follows_the_undriven_or_the_slowest_wheel() -> None:
    wheels = np.array([[22.0, 22.5, 20.01, 19.99]])  # front-wheel drive spinning the fronts
    ax = np.array([1.0])
    free = FREE[:1]
    fwd = brk.estimate_speed(BR, np.array([20.0]), wheels, ax, np.array([False]), slice(2, 4), free, DT)
    assert fwd[0] == pytest.approx(20.01)  # the fastest undriven (free-rolling) wheel
    awd_wheels = np.array([[22.0, 22.5, 21.0, 21.2]])  # all-wheel drive: every wheel spins
    awd = brk.estimate_speed(BR, np.array([20.0]), awd_wheels, ax, np.array([False]), slice(0, 0), free, DT)
    assert awd[0] == pytest.approx(20.0 + DT * (1.0 + BR.speed_estimate_accel_tolerance_m_s2))
    # the four wheels agree within 2 %: none spins, the estimate follows them within 1 g
    agree = brk.estimate_speed(BR, np.array([20.0]), np.full((1, 4), 20.3), ax, np.array([False]), slice(0, 0),
                               free, DT)
    assert agree[0] == pytest.approx(20.0 + DT * (1.0 + brk.PLAUSIBLE_FREE))
    down = brk.estimate_speed(BR, np.array([20.0]), np.array([[19.5, 21.0, 21.0, 21.0]]), ax, np.array([False]),
                              slice(0, 0), free, DT)
    assert down[0] == pytest.approx(20.0 + DT * (1.0 - brk.PLAUSIBLE_FREE))  # falls toward the slowest within 1 g


def test_abs_thresholds_follow_the_deceleration_and_ebd_holds_an_overbraked_rear() -> None:
    release, reapply = brk.abs_thresholds(BR, np.array([0.0, 0.5 * BR.abs_reference_decel_m_s2, 20.0]))
    lo, hi = BR.abs_release_slip_min, BR.abs_release_slip
    assert release[:, 0] == pytest.approx([lo, 0.5 * (lo + hi), hi])
    assert reapply[:, 0] == pytest.approx(release[:, 0] * BR.abs_reapply_slip / BR.abs_release_slip)
    target = np.full((2, 4), 10.0)
    current = np.full((2, 4), 6.0)
    slip = np.array([[-0.03, -0.03, -0.06, -0.04], [-0.03, -0.03, -0.04, -0.045]])
    held = brk.ebd_hold(BR, target, current, slip)
    assert held[0].tolist() == [10.0, 10.0, 6.0, 10.0]  # rear left slips 0.03 more than the front: held
    assert held[1].tolist() == [10.0, 10.0, 10.0, 10.0]  # within the 0.02 margin: not held
    # without EBD the mechanical proportioning valve's knee limits the rear instead
    p = brk.demand_pressures(BR, np.array([1.0]), proportioning=False)[0]
    assert p.tolist() == [BR.max_pressure_MPa] * 4


def test_abs_peak_search_keeps_its_allowance_while_a_wheel_is_briefly_released() -> None:
    """A wheel the ABS lets go (its pressure at the demand: the EBD holds it, or it rebuilt fully) keeps the slip
    allowance its peak search found while the car brakes straight; cornering (|a_y| above
    ``ABS_SEARCH_MAX_AY_M_S2``) or the end of braking withdraws it (else the threshold would drop back to the
    deceleration-dependent one and dump the wheel: dry cobblestones braked at 0.84 of mu g)."""
    pressure = np.full((4, 4), 5.0)
    demand = pressure.copy()
    demand[2] = 0.0  # pedal released
    slip = np.full((4, 4), -0.05)  # below the threshold: no dump, the ABS does not modulate
    slip[3] = -0.5  # another car's wheels lock: the ABS dumps there
    release, reapply = np.full((4, 1), 0.1), np.full((4, 1), 0.04)
    search = (np.full((4, 4), 0.1), np.zeros((4, 4)), np.ones((4, 4)))
    ay = np.array([0.0, 1.5 * brk.ABS_SEARCH_MAX_AY_M_S2, 0.0, 0.0])
    _, active, (allowance, _, direction) = brk.abs_control(
        BR, demand, pressure, np.zeros((4, 4)), slip, np.full((4, 4), 15.0), DT, release, reapply, search,
        np.full(4, 8.0), ay)
    assert not active[:3].any() and active[3].all()
    assert allowance[0].tolist() == [0.1] * 4  # braking straight: kept
    assert allowance[1:3].tolist() == [[0.0] * 4] * 2  # cornering, pedal released: withdrawn
    assert direction[:3].tolist() == [[1.0] * 4] * 3


LIBRARY = surface_library()
def _available_peak(ground: float | SurfaceType, speed: np.ndarray) -> np.ndarray:
    """The road's peak friction at each speed: ``mu`` for a number, Burckhardt's max over slip for a surface type
    (its exp(-c4 s v) speed term lowers the peak as the car goes faster)."""
    if not isinstance(ground, SurfaceType):
        return np.full(speed.shape, ground)
    slip = np.linspace(0.0, 1.0, 401)
    return np.array([ground.mu_at(slip, v).max() for v in speed])


@pytest.mark.parametrize(("name", "vehicle"), VEHICLES, ids=[n for n, _ in VEHICLES])
def test_abs_straight_line_braking_reaches_mu_g(name: str, vehicle: VehicleParams) -> None:
    """Full braking from 20 m/s on mu 0.1, 0.5, 0.9 and on every library surface (default friction law): the tyres'
    mean braking force over 1.0-2.0 s (ABS cycling, estimated speed; the pedal is pressed at 0.5 s) lies within
    10 % of ``m mu g`` (the ideal of Gillespie 1992, ch. 3; mu the road's peak at the speed driven), and no wheel
    locks. Dry cobblestones (peak at slip 0.3-0.4) included: the ABS's peak search (``brakes.abs_control``) finds it."""
    grounds: list[float | SurfaceType] = [0.1, 0.5, 0.9, *LIBRARY.values()]
    peaks = [g.peak_mu if isinstance(g, SurfaceType) else g for g in grounds]
    raws, failures = simulate_plans([straight_brake(20.0, 2.0, mu=mu) for mu in peaks], [Road(g) for g in grounds],
                                    vehicle)
    assert not failures
    for ground, raw in zip(grounds, raws, strict=True):
        assert raw is not None
        label = ground.name if isinstance(ground, SurfaceType) else ground
        c = raw.columns
        window = slice(10, 21)
        fx = sum(c[f"Fx_{w}"][window] for w in ("L1", "R1", "L2", "R2"))
        ratio = float(np.mean(-fx / (vehicle.body.mass_kg * G * _available_peak(ground, c["Vx_SM"][window]))))
        assert 0.9 <= ratio <= 1.05, (name, label, ratio)
        for w in ("L1", "R1", "L2", "R2"):
            assert c[f"kappa_{w}"][window].min() > -0.5, (name, label, w)
