"""Electronic stability control (ESC): yaw-rate and sideslip control by braking single wheels.

The controller sees what a production ESC sees: the estimated vehicle speed
(:func:`~.brakes.estimate_speed`), the steering angle, the yaw-rate sensor and
the accelerometers. Every function is vectorised over runs (arrays ``(n,)``,
wheel arrays ``(n, 4)`` in the order L1 R1 L2 R2); its states live in
:class:`~.dynamics.VehicleState` (``friction_estimate``, ``sideslip_estimate``,
``yaw_rate_reference``, ``yaw_rate_error``, ``esc_moment``, ``esc_active``,
``esc_clock``).

Reference yaw rate (Rajamani 2012, ch. 8, yaw stability control; van Zanten 2000)::

    r_des = v delta / (L + K_us v^2)                   linear single-track model (then lagged, below)
    r_ref = sign(r_des) min(|r_des|, mu_est g / v)      friction bound

with the understeer gradient ``K_us`` of :func:`~.dynamics.linear_single_track`
(dry tyre). ``r_des`` first passes a first-order lag of
``reference_time_constant_s`` (0.15 s, the yaw response time of a passenger
car: the steady-state reference leads the real yaw rate in quick steering, and
unfiltered it would make the ESC brake in every brisk lane change). The bound's
friction estimate comes from the MEASURED acceleration, not the road's true mu:
``mu_est = max(|a| / g, mu_est - decay dt, mu_min)``, a max-hold of the
combined acceleration that decays slowly, so the bound is what the road has
been seen to give.

Sideslip estimate (van Zanten 2000, on estimating the vehicle side slip angle;
Rajamani 2012, ch. 8): integrated kinematics with drift limiting::

    d beta / dt = a_y / v - r - beta / tau_leak

(``tau_leak`` bounds the drift that sensor offsets would cause: short, 2 s,
while the car drives straight, long, 10 s, in a corner).

Yaw-moment demand, a PD law on the yaw-rate error beyond its dead band plus a
proportional sideslip term beyond the sideslip limit::

    e   = r - r_ref
    M_z = -(K_p dz(e, e_0) + K_d de/dt) + K_beta dz(beta, beta_0)      (dz: dead zone)

ESC acts when ``|e| > e_0`` or ``|beta| > beta_0`` above ``min_speed_m_s``.
The controller computes once per cycle ``update_period_s`` (10 ms; the
demand is held in between, the brake hydraulics still follow it every step).
The moment is made by braking one wheel on the side it points to (a braked
wheel at half track ``t/2`` gives ``dM = -y_i dF_x``): the outer FRONT wheel
when the demand opposes the present yaw (oversteer: the front braking force
and the front lateral force it takes away both reduce the yaw), the inner
REAR wheel when it adds to it (understeer). The brake force ``|M_z| / (t/2)``
becomes a wheel-cylinder pressure through the tyre's loaded radius and the
axle's brake gain, limited to ``max_pressure_MPa`` (the ESC pump); the ABS
still limits that wheel's slip: a front wheel's to ``brake_slip_limit`` (20 %:
ESP controls the brake slip of the wheel it brakes, and a front wheel at a large
slip angle gives its longitudinal force at larger slip, van Zanten 2000), a rear
wheel's to the ABS thresholds (more rear slip would take its side force). The engine torque is reduced in proportion,
to zero at ``engine_cut_moment_Nm``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from . import _control_kernels as _ck
from ._fast import clip
from .vehicle import Brakes, Esc, G

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class EscConstants:
    """Per-vehicle constants of the controller."""

    k_us: float  # understeer gradient of the reference model (rad per m/s^2)
    wheelbase: float  # m
    pressure_per_moment: tuple[float, float]  # (front, rear) MPa per N m of yaw moment from one wheel


def esc_constants(k_us: float, wheelbase: float, half_track: tuple[float, float],
                  loaded_radius: tuple[float, float], brakes: Brakes) -> EscConstants:
    """:class:`EscConstants` from the reference model and the wheel geometry (front, rear).

    A braked wheel at ``y = +-t/2`` with brake torque ``T = K_b P`` gives the
    longitudinal force ``T / r_l`` and the yaw moment ``(t/2) T / r_l``, so
    ``P = |M| r_l / ((t/2) K_b)``.
    """
    gains = (brakes.torque_gain_front_Nm_per_MPa, brakes.torque_gain_rear_Nm_per_MPa)
    ppm = tuple(r / (t * k) for r, t, k in zip(loaded_radius, half_track, gains, strict=True))
    return EscConstants(k_us, wheelbase, (float(ppm[0]), float(ppm[1])))


def dead_zone(x: FloatArray, width: float) -> FloatArray:
    """``sign(x) max(|x| - width, 0)``."""
    return x - clip(x, -width, width)


def friction_estimate(esc: Esc, previous: FloatArray, ax: FloatArray, ay: FloatArray,
                      dt: FloatArray | float) -> FloatArray:
    """Max-hold of the measured combined acceleration in units of g, decaying at ``friction_estimate_decay_per_s``."""
    seen = np.hypot(ax, ay) * (1.0 / G)
    held = previous - dt * esc.friction_estimate_decay_per_s
    return np.maximum(np.maximum(seen, held), esc.friction_estimate_min)


def desired_yaw_rate(c: EscConstants, speed: FloatArray, delta: FloatArray) -> FloatArray:
    """Steady-state yaw rate (rad/s) of the linear single-track model, ``v delta / (L + K_us v^2)``."""
    v = np.maximum(speed, 1.0)
    return v * delta / (c.wheelbase + c.k_us * v * v)


def friction_bounded(reference: FloatArray, speed: FloatArray, mu_est: FloatArray) -> FloatArray:
    """The reference yaw rate limited to ``|r| <= mu_est g / v`` (rad/s)."""
    bound = mu_est * G / np.maximum(speed, 1.0)
    return clip(reference, -bound, bound)


def reference_yaw_rate(c: EscConstants, speed: FloatArray, delta: FloatArray, mu_est: FloatArray) -> FloatArray:
    """Steady-state reference yaw rate (rad/s): :func:`desired_yaw_rate` limited by :func:`friction_bounded`."""
    return friction_bounded(desired_yaw_rate(c, speed, delta), speed, mu_est)


def follow(previous: FloatArray, target: FloatArray, time_constant: float, dt: FloatArray | float) -> FloatArray:
    """First-order lag toward ``target`` over ``dt`` (exact discretisation)."""
    return previous + (1.0 - np.exp(-dt / time_constant)) * (target - previous)


def sideslip_estimate(esc: Esc, previous: FloatArray, ay: FloatArray, yaw_rate: FloatArray,
                      speed: FloatArray, moving: npt.NDArray[np.bool_], dt: FloatArray | float) -> FloatArray:
    """Integrated sideslip (rad): ``d beta/dt = ay / v - r - beta / tau`` (implicit leak), 0 when not moving.

    ``tau`` is ``sideslip_leak_time_s`` while the car drives nearly straight
    (``|ay| < 1 m/s^2``, where the sideslip must be small) and the longer
    ``sideslip_leak_time_cornering_s`` otherwise, so that a slow drift in a
    long corner is still seen.
    """
    v = np.maximum(speed, esc.min_speed_m_s)
    tau = np.where(np.abs(ay) < STRAIGHT_AY_M_S2, esc.sideslip_leak_time_s, esc.sideslip_leak_time_cornering_s)
    beta = (previous + dt * (ay / v - yaw_rate)) / (1.0 + dt / tau)
    return np.where(moving, beta, 0.0)


STRAIGHT_AY_M_S2 = 1.0
"""Below this lateral acceleration the car counts as driving straight for the sideslip estimate's drift limiting."""


def intervening(esc: Esc, error: FloatArray, beta: FloatArray, moving: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """Whether the ESC acts: moving, and the yaw-rate error or the sideslip beyond its threshold."""
    return moving & ((np.abs(error) > esc.yaw_rate_deadband_rad_s) | (np.abs(beta) > esc.sideslip_limit_rad))


def yaw_moment_demand(esc: Esc, error: FloatArray, previous_error: FloatArray, beta: FloatArray,
                      active: npt.NDArray[np.bool_], dt: FloatArray | float) -> FloatArray:
    """Yaw-moment demand (N m, positive to the left) where ``active`` (:func:`intervening`), else 0."""
    moment = (
        -esc.kp_yaw_Nm_per_rad_s * dead_zone(error, esc.yaw_rate_deadband_rad_s)
        - esc.kd_yaw_Nm_per_rad_s2 * (error - previous_error) / dt
        + esc.kp_sideslip_Nm_per_rad * dead_zone(beta, esc.sideslip_limit_rad)
    )
    return np.where(active, moment, 0.0)


def wheel_pressures(esc: Esc, c: EscConstants, moment: FloatArray, yaw_rate: FloatArray) -> FloatArray:
    """ESC pressure request per wheel (MPa, ``(n, 4)``): one wheel on the side the moment points to.

    Outer front when the demand opposes the yaw rate (oversteer), inner rear when it adds to it (understeer).
    """
    m = np.ascontiguousarray(moment, dtype=np.float64).reshape(-1)
    out = np.empty((m.shape[0], 4))
    _ck.esc_wheel_pressures(c.pressure_per_moment[0], c.pressure_per_moment[1], esc.max_pressure_MPa, m,
                            np.ascontiguousarray(np.broadcast_to(yaw_rate, m.shape), dtype=np.float64), out)
    return out


def engine_factor(esc: Esc, moment: FloatArray) -> FloatArray:
    """Engine-torque factor in [0, 1]: 1 - |M| / engine_cut_moment, clipped."""
    return 1.0 - np.minimum(np.abs(moment) / esc.engine_cut_moment_Nm, 1.0)
