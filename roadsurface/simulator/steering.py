"""Steering: steering-wheel angle to road-wheel angles (Ackermann) and steering-wheel torque.

Kinematics (Gillespie 1992, sec. 6.1; Rajamani 2012, sec. 2.3): the mean
front road-wheel angle is ``delta = Steer_SW / ratio``. Full Ackermann
geometry turns the inner wheel more, so both wheels point at the same turn
centre on the rear-axle line::

    tan(delta_inner) = L tan(delta) / (L - (t/2) tan(delta))
    tan(delta_outer) = L tan(delta) / (L + (t/2) tan(delta))

``ackermann_fraction`` blends between parallel steer (0) and that (1).

Steering-wheel torque ``My_SW`` (the torque the driver applies, positive
counter-clockwise, i.e. steering left). Each front wheel's moment about its
kingpin axis (z up) is the tyre's aligning moment plus the lever arms of the
contact forces (Milliken & Milliken 1995, ch. 19; Pacejka 2012, sec. 1.3)::

    M_kp = Mz - t_m Fy  -/+ s Fx      (left: -s Fx, right: +s Fx)

with mechanical (caster) trail ``t_m`` (contact patch behind the kingpin) and
scrub radius ``s`` (contact patch outboard of it). Both moments act on the
rack; referred to the steering wheel through the steering ratio and reduced by
the power assist, the driver holds them back and adds column damping and
friction::

    My_SW = -(M_kp,L + M_kp,R) / ratio * assist_fraction
            + c_col dSteer_SW/dt + T_fric tanh(dSteer_SW/dt / 0.05)

On a left turn the side forces are positive and the aligning moments negative,
so the driver's torque is positive: it holds the wheel against self-centring.
Kingpin inclination (jacking) and steering-system compliance are neglected.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import _control_kernels as _ck
from . import _kernels
from .vehicle import Steering

FloatArray = npt.NDArray[np.float64]


def road_wheel_angles(
    steer_sw: FloatArray, steering: Steering, wheelbase_m: float, track_front_m: float
) -> tuple[FloatArray, FloatArray]:
    """Left and right front road-wheel angles (rad) for steering-wheel angles ``steer_sw`` (rad)."""
    delta = np.asarray(steer_sw, dtype=np.float64) / steering.ratio
    tan_d = np.tan(delta)
    half_t = 0.5 * track_front_m
    # Left wheel is the inner wheel when steering left (delta > 0).
    delta_left_ack = np.arctan2(wheelbase_m * tan_d, wheelbase_m - half_t * tan_d)
    delta_right_ack = np.arctan2(wheelbase_m * tan_d, wheelbase_m + half_t * tan_d)
    # arctan2 keeps the quadrant; the denominators stay positive for any real lock.
    f = steering.ackermann_fraction
    return (1.0 - f) * delta + f * delta_left_ack, (1.0 - f) * delta + f * delta_right_ack


def kingpin_moments(
    fx: FloatArray, fy: FloatArray, mz: FloatArray, steering: Steering
) -> tuple[FloatArray, FloatArray]:
    """Moments about the left and right kingpin axes (N m) from front tyre forces.

    ``fx``, ``fy``, ``mz`` have a last axis of 2 (left, right front wheel),
    in the wheel frame (ISO signs). Compiled (``_kernels.kingpin_moments_2d``).
    """
    fx_a, fy_a, mz_a = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (fx, fy, mz)))
    shape = fx_a.shape[:-1]
    fx_r, fy_r, mz_r = (np.ascontiguousarray(a).reshape(-1, a.shape[-1]) for a in (fx_a, fy_a, mz_a))
    m_left, m_right = np.empty(shape), np.empty(shape)
    _kernels.kingpin_moments_2d(steering_constants(steering), fx_r, fy_r, mz_r, m_left.reshape(-1),
                                m_right.reshape(-1))
    return m_left, m_right


def steering_wheel_torque(
    m_kp_left: FloatArray, m_kp_right: FloatArray, steer_rate: FloatArray, steering: Steering
) -> FloatArray:
    """Driver's steering-wheel torque ``My_SW`` (N m, positive counter-clockwise).

    Compiled (``_kernels.steering_wheel_torque_flat``) but for the friction's smoothed sign
    ``tanh(rate / 0.05)`` (NumPy's ``tanh``).
    """
    m_l, m_r, rate = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (m_kp_left, m_kp_right, steer_rate)))
    left, right, rate_f = (np.ascontiguousarray(a).reshape(-1) for a in (m_l, m_r, rate))
    out = np.empty(rate.shape)
    _kernels.steering_wheel_torque_flat(steering_constants(steering), left, right, rate_f, friction_sign(rate_f),
                                        out.reshape(-1))
    return out


def friction_sign(steer_rate: FloatArray) -> FloatArray:
    """The column friction's smoothed sign ``tanh(rate / 0.05)`` (rate in rad/s)."""
    return np.tanh(steer_rate / COLUMN_FRICTION_RATE_RAD_S)


COLUMN_FRICTION_RATE_RAD_S = 0.05
"""Steering-wheel rate (rad/s) of the column friction's smoothed sign."""


def steering_constants(steering: Steering) -> FloatArray:
    """The constants of the steering kernels (``_kernels.kingpin_moments_2d``), built once per ``steering``."""
    return _ck.per_object(steering, "steering", lambda st: np.array([
        st.mechanical_trail_m, st.scrub_radius_m, st.ratio, st.assist_fraction, st.column_damping_Nms_per_rad,
        st.column_friction_Nm]))
