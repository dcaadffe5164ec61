"""The closed-loop driver: path follower with preview and a throttle/brake speed controller.

Path follower (a preview driver in the spirit of MacAdam 1981 and CarSim's
driver model; kinematics from Rajamani 2012, sec. 3.2). From the closest path
point the driver reads the lateral error ``e`` (positive when the car is left
of the path) and heading error ``e_psi``, predicts the lateral error a preview
distance ``L_p = max(L_min, T_p v)`` ahead if it kept its heading,
``e_p = e + L_p sin(e_psi)``, and asks for the curvature that removes it on
top of the path's own curvature a little ahead (``v T_ff``, compensating its
own lag)::

    k_cmd = k_path(s + v T_ff) - 2 e_p / L_p^2

It steers with its internal model of the car, the steady-state single-track
model ``delta = (L + K_us v^2) k_cmd`` (Gillespie 1992, eq. 6.15; ``K_us``
the understeer gradient from the static loads and the tyres' cornering
stiffness), ``Steer_SW = ratio delta``. The steering wheel follows that
command through a first-order neuromuscular lag and the rate and angle limits
of :class:`~roadsurface.simulator.vehicle.Steering`: on ice the command
saturates and the car slides.

Speed controller: a PI controller on speed error asks for an acceleration
``a_des = kp (v_t - v) + ki int(v_t - v) dt`` (limited), turns it into a
traction force with the car's mass and its estimated drag and rolling
resistance, and that into throttle through the inverse engine map in the
engaged gear, or into brake pedal when even closed throttle gives too much
force. The integral stops while an actuator saturates (anti-windup).

Loss of control: when the sideslip exceeds 25 deg or the car rolls backwards
(a spin), the speed-controlling driver lifts off and brakes fully (the ABS
keeps the wheels turning) until the sideslip is below 10 deg and the car moves
forward again (:func:`loss_of_control`). Open-loop programs go on unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from . import powertrain as ptr
from ._fast import clip
from .vehicle import G, Powertrain

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def wrap_angle(a: FloatArray) -> FloatArray:
    """Wrap angles to (-pi, pi]."""
    return np.arctan2(np.sin(a), np.cos(a))


def nearest_path_index(
    px: FloatArray, py: FloatArray, idx: IntArray, x: FloatArray, y: FloatArray, window: int = 40
) -> IntArray:
    """Index of the closest path point, searched from ``idx - 2`` to ``idx + window`` (paths are ``(n, m)``)."""
    n, m = px.shape
    cand = clip(idx[:, None] + np.arange(-2, window)[None, :], 0, m - 1)
    rows = np.arange(n)[:, None]
    d2 = (px[rows, cand] - x[:, None]) ** 2 + (py[rows, cand] - y[:, None]) ** 2
    return np.asarray(cand[np.arange(n), np.argmin(d2, axis=1)], dtype=np.int64)


def path_errors(
    px: FloatArray, py: FloatArray, ph: FloatArray, idx: IntArray, x: FloatArray, y: FloatArray, psi: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Lateral error (m, car left of path positive) and heading error (rad) at path index ``idx``."""
    rows = np.arange(len(idx))
    h = ph[rows, idx]
    e = -(x - px[rows, idx]) * np.sin(h) + (y - py[rows, idx]) * np.cos(h)
    return e, wrap_angle(psi - h)


def preview_curvature_command(
    e: FloatArray, e_psi: FloatArray, k_ahead: FloatArray, preview_m: FloatArray
) -> FloatArray:
    """Curvature the driver asks for: path curvature ahead minus the predicted error's correction."""
    e_p = e + preview_m * np.sin(e_psi)
    return k_ahead - 2.0 * e_p / (preview_m * preview_m)


def steer_for_curvature(
    k_cmd: FloatArray, v: FloatArray, wheelbase_m: float, understeer_gradient: float, ratio: float
) -> FloatArray:
    """Steering-wheel angle (rad) of the steady single-track model for curvature ``k_cmd``."""
    return ratio * (wheelbase_m + understeer_gradient * v * v) * k_cmd


def first_order(current: FloatArray, target: FloatArray, tau: float, dt: float) -> FloatArray:
    """Exact first-order lag step toward ``target`` with time constant ``tau``."""
    return current + (1.0 - np.exp(-dt / tau)) * (target - current)


def rate_limit(current: FloatArray, target: FloatArray, max_rate: float, dt: float) -> FloatArray:
    """Move ``current`` toward ``target`` by at most ``max_rate * dt``."""
    step = max_rate * dt
    return current + clip(target - current, -step, step)


MAX_DECEL_DEMAND = 8.0  # m/s^2, the speed controller never asks for more deceleration
LOST_SIDESLIP_RAD = float(np.deg2rad(25.0))  # the speed-controlling driver gives up beyond this sideslip ...
RECOVERED_SIDESLIP_RAD = float(np.deg2rad(10.0))  # ... and resumes below this one


@dataclass(frozen=True)
class SpeedController:
    """Constants of the PI speed controller (see the module docstring)."""

    kp: float  # (m/s^2) per (m/s) of speed error
    ki: float  # (m/s^2) per m of integrated error
    mass_kg: float
    drive_radius_m: float  # lever arm of the driving force (loaded tyre radius)
    full_brake_force_n: float  # braking force of the whole car at full pedal (below lock-up)
    max_brake: float  # pedal limit of the speed controller


def speed_control(
    c: SpeedController,
    pt: Powertrain,
    error: FloatArray,
    integral: FloatArray,
    resistance: FloatArray,
    w_carrier: FloatArray,
    gear: IntArray,
    max_accel: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Throttle, brake pedal and the new integral for speed errors ``error`` (m/s).

    ``a_des = clip(kp e + ki I, -8, max_accel)``; traction force
    ``F = m a_des + resistance``; throttle from the inverse engine map at the
    current engine speed; when even closed throttle (engine braking) pushes too
    hard, the remainder is asked from the brakes (above a 0.03 g dead band).
    """
    a_des = clip(c.kp * error + c.ki * integral, -MAX_DECEL_DEMAND, max_accel)
    f_des = c.mass_kg * a_des + resistance
    g = ptr.gear_ratio(pt, gear)
    w_turbine = g * w_carrier
    w_e = np.maximum(w_turbine, pt.idle_speed_rad_s)
    throttle = ptr.throttle_for_torque(pt, w_e, f_des * c.drive_radius_m / (g * pt.driveline_efficiency))
    drag = np.interp(w_e, pt.engine_speed_rad_s, np.asarray(pt.engine_drag_torque_Nm))
    f_coast = np.where(w_turbine > pt.idle_speed_rad_s, -drag * g / c.drive_radius_m, 0.0)
    need_brake = np.maximum(f_coast - f_des, 0.0)
    brake = clip(need_brake / c.full_brake_force_n, 0.0, c.max_brake)
    brake = np.where(need_brake > 0.03 * c.mass_kg * G, brake, 0.0)
    saturated = (
        ((throttle >= 1.0) & (error > 0))
        | ((a_des <= -MAX_DECEL_DEMAND) & (error < 0))
        | ((a_des >= max_accel) & (error > 0))
    )
    return throttle, brake, np.where(saturated, integral, integral + dt * error)


def loss_of_control(vx: FloatArray, vy: FloatArray, lost: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """Whether the driver has given up: sideslip above 25 deg or rolling backwards, until below 10 deg and forward."""
    beta = np.abs(np.arctan2(vy, np.abs(vx)))
    return np.where(
        (beta > LOST_SIDESLIP_RAD) | (vx < -1.0),
        True,
        np.where((beta < RECOVERED_SIDESLIP_RAD) & (vx > 0.0), False, lost),
    )
