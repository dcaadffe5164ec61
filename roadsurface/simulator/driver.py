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
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ._fast import clip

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
