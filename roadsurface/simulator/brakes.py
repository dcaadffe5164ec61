"""Brakes: pedal to pressure to wheel torque, front/rear proportioning, ABS and traction control.

* Master cylinder (Gillespie 1992, ch. 3): pressure ``P = pedal * P_max``;
  each wheel cylinder follows its target pressure with a first-order lag
  ``tau`` (hydraulics).
* Proportioning valve: rear pressure ``P_r = P`` up to the knee, then
  ``knee + slope (P - knee)``, so the front axle locks before the rear.
* Wheel torque capacity ``T_b = K_b P`` (``K_b`` = torque gain of the axle's
  caliper, disc radius and pad friction); the applied torque opposes wheel spin
  and sticks a stopped wheel (Coulomb friction, see ``dynamics``).
* ABS (switchable, on by default: every car sold in the EU since 2004 and in
  the US since 2012 has it, and the thesis targets production cars): a
  per-wheel three-phase slip controller. Above ``abs_min_speed`` a wheel whose
  slip ratio falls below ``-release`` dumps pressure at ``dump_rate``; one
  whose slip is above ``-reapply`` rebuilds it at ``apply_rate`` up to the
  driver's demand; in between it holds. The reference speed is the wheel
  centre's true forward speed (an ideal vehicle-speed estimate).
* Traction control (on by default, for the same reason): an engine-torque
  factor in [0, 1] from a PI controller of the larger driven-wheel slip
  toward the middle of ``(tcs_slip_resume, tcs_slip_limit)`` (:func:`tcs_factor`).
  Its engine drag torque control (MSR) opens the throttle just enough to
  cancel engine braking while a driven wheel's slip is below
  ``-tcs_slip_limit`` (so engine braking cannot lock the front wheels on ice).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ._fast import clip
from .vehicle import Brakes

FloatArray = npt.NDArray[np.float64]

MPA = 1.0e6  # Pa per MPa


def demand_pressures(brakes: Brakes, pedal: FloatArray) -> FloatArray:
    """Driver-demanded wheel-cylinder pressures (MPa), shape ``pedal.shape + (4,)``, wheel order L1 R1 L2 R2."""
    p = clip(pedal, 0.0, 1.0) * brakes.max_pressure_MPa
    knee = brakes.rear_proportioning_knee_MPa
    p_rear = np.where(p > knee, knee + brakes.rear_proportioning_slope * (p - knee), p)
    return np.stack([p, p, p_rear, p_rear], axis=-1)


def abs_pressures(
    brakes: Brakes,
    demand: FloatArray,
    current: FloatArray,
    active: FloatArray,
    slip: FloatArray,
    speed: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray]:
    """Wheel-cylinder pressures (MPa) and ABS-active flags (0/1) after one step of ``dt``.

    Without ABS intervention the pressure follows the driver's demand through
    the hydraulic lag. Once a wheel's slip passes ``-release`` the ABS takes
    over that wheel: dump, hold or rebuild (module docstring) until the
    pressure is back at the demand or the car is slower than ``abs_min_speed``.
    """
    normal = follow_pressure(brakes, current, demand, dt)
    if not brakes.abs_enabled:
        return normal, np.zeros_like(current)
    fast = speed > brakes.abs_min_speed_m_s
    dump = fast & (slip < -brakes.abs_release_slip)
    engaged = fast & ((active > 0.5) | dump)
    build = slip > -brakes.abs_reapply_slip
    modulated = np.where(
        dump,
        current - brakes.abs_dump_rate_MPa_s * dt,
        np.where(build, current + brakes.abs_apply_rate_MPa_s * dt, current),
    )
    modulated = np.maximum(np.minimum(modulated, demand), 0.0)
    still = engaged & (modulated < demand - 1e-6)
    return np.where(engaged, modulated, normal), still.astype(np.float64)


def follow_pressure(brakes: Brakes, current: FloatArray, target: FloatArray, dt: float) -> FloatArray:
    """First-order hydraulic lag toward ``target`` (exact discretisation)."""
    a = 1.0 - np.exp(-dt / brakes.pressure_time_constant_s)
    return current + a * (target - current)


def torque_capacity(brakes: Brakes, pressure: FloatArray) -> FloatArray:
    """Brake torque capacity per wheel (N m) from wheel-cylinder pressures (MPa), order L1 R1 L2 R2."""
    gains = np.array(
        [brakes.torque_gain_front_Nm_per_MPa, brakes.torque_gain_front_Nm_per_MPa,
         brakes.torque_gain_rear_Nm_per_MPa, brakes.torque_gain_rear_Nm_per_MPa]
    )
    return np.maximum(pressure, 0.0) * gains


TCS_KI = 40.0  # 1/s per unit slip, integral gain of the traction control
TCS_KP = 1.5  # per unit slip, proportional gain (damps the wheel-spin loop)


def tcs_target(brakes: Brakes) -> float:
    """Slip the traction control aims at: the middle of ``(tcs_slip_resume, tcs_slip_limit)``."""
    return 0.5 * (brakes.tcs_slip_limit + brakes.tcs_slip_resume)


def tcs_factor(brakes: Brakes, integral: FloatArray, driven_slip_max: FloatArray) -> FloatArray:
    """Engine-torque factor in [0, 1]: PI control of the larger driven-wheel slip toward the target.

    ``factor = I + KP (s_target - s)`` with the integral state ``I`` of
    :func:`tcs_integral`; 1 (no intervention) when traction control is off.
    """
    if not brakes.tcs_enabled:
        return np.ones_like(integral)
    return clip(integral + TCS_KP * (tcs_target(brakes) - driven_slip_max), 0.0, 1.0)


def tcs_integral(brakes: Brakes, integral: FloatArray, driven_slip_max: FloatArray, dt: float) -> FloatArray:
    """Integral state after one step: ``dI/dt = KI (s_target - s)``, limited to -5 /s and +2 /s, I in [0, 1]."""
    if not brakes.tcs_enabled:
        return np.ones_like(integral)
    rate = clip(TCS_KI * (tcs_target(brakes) - driven_slip_max), -5.0, 2.0)
    return clip(integral + dt * rate, 0.0, 1.0)
