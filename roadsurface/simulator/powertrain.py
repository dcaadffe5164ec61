"""Powertrain: engine map, torque converter, automatic gearbox and open front differential.

* Engine (Gillespie 1992, ch. 2): torque at throttle ``theta`` in [0, 1] and
  speed ``w_e`` interpolates between the closed-throttle drag (negative) and
  the full-load curve, ``T_e = theta T_full(w_e) - (1 - theta) T_drag(w_e)``.
  Above the last map speed the fuel is cut (rev limiter): only the drag remains.
* Torque converter: below lock-up the engine runs at the launch speed
  ``w_launch = w_idle + theta (w_stall - w_idle)`` and the converter multiplies
  its torque by ``TR(SR) = TR0 - (TR0 - 1) min(SR / SR_c, 1)`` with speed
  ratio ``SR = w_turbine / w_e``. When the turbine speed reaches
  ``w_launch`` the lock-up clutch closes: ``w_e = w_turbine`` and the engine's
  inertia moves with the wheels. Closed throttle below lock-up transmits no
  torque (no creep, no engine braking).
* Gearbox: fixed ratios with a throttle-dependent shift schedule (upshift and
  downshift engine speeds interpolated linearly in throttle) and a minimum time
  between shifts. Shifts are instantaneous.
* Open differential (Gillespie 1992, sec. 2.5): equal torque to both front
  wheels; the carrier turns at the mean wheel speed.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ._fast import clip
from .vehicle import RPM_TO_RAD_S, Powertrain

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def engine_torque(pt: Powertrain, w_e: FloatArray, throttle: FloatArray) -> FloatArray:
    """Engine torque (N m) at engine speed ``w_e`` (rad/s) and ``throttle`` in [0, 1]."""
    speeds = pt.engine_speed_rad_s
    full = np.interp(w_e, speeds, np.asarray(pt.engine_full_load_torque_Nm), right=0.0)
    drag = np.interp(w_e, speeds, np.asarray(pt.engine_drag_torque_Nm))
    full = np.where(w_e > speeds[-1], -drag, full)  # fuel cut above the rev limit
    return throttle * full - (1.0 - throttle) * drag


def throttle_for_torque(pt: Powertrain, w_e: FloatArray, torque: FloatArray) -> FloatArray:
    """Inverse of :func:`engine_torque` in throttle, clipped to [0, 1]."""
    speeds = pt.engine_speed_rad_s
    full = np.interp(w_e, speeds, np.asarray(pt.engine_full_load_torque_Nm), right=0.0)
    drag = np.interp(w_e, speeds, np.asarray(pt.engine_drag_torque_Nm))
    return clip((torque + drag) / np.maximum(full + drag, 1.0), 0.0, 1.0)


def launch_speed(pt: Powertrain, throttle: FloatArray) -> FloatArray:
    """Engine speed (rad/s) while the converter slips: idle at closed throttle, stall at full."""
    return pt.idle_speed_rad_s + throttle * (pt.converter_stall_speed_rpm - pt.idle_speed_rpm) * RPM_TO_RAD_S


def gear_ratio(pt: Powertrain, gear: IntArray) -> FloatArray:
    """Overall ratio (gearbox times final drive) for 1-based ``gear``."""
    ratios = np.asarray(pt.gear_ratios, dtype=np.float64) * pt.final_drive_ratio
    return ratios[np.asarray(gear) - 1]


def driveline_torque(
    pt: Powertrain, w_carrier: FloatArray, gear: IntArray, throttle: FloatArray
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Torque at the differential carrier, engine speed and lock-up state.

    Parameters
    ----------
    w_carrier : array
        Differential carrier speed = mean front wheel speed (rad/s).
    gear : int array
        Engaged gear (1-based).
    throttle : array
        Effective throttle in [0, 1].

    Returns
    -------
    torque : array
        Torque delivered to the carrier (N m), before splitting equally to the wheels,
        after driveline losses.
    w_engine : array
        Engine speed (rad/s).
    locked : bool array
        Lock-up clutch closed (engine inertia coupled to the wheels).
    """
    g = gear_ratio(pt, gear)
    w_turbine = g * w_carrier
    w_launch = launch_speed(pt, throttle)
    locked = w_turbine >= w_launch
    w_e = np.where(locked, w_turbine, w_launch)
    t_e = engine_torque(pt, w_e, throttle)
    sr = clip(w_turbine / w_e, 0.0, 1.0)
    tr0 = pt.converter_stall_torque_ratio
    tr = tr0 - (tr0 - 1.0) * np.minimum(sr / pt.converter_coupling_speed_ratio, 1.0)
    t_in = np.where(locked, t_e, tr * np.maximum(t_e, 0.0))
    return pt.driveline_efficiency * g * t_in, w_e, locked


def shift_thresholds(pt: Powertrain, throttle: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Upshift and downshift engine speeds (rad/s) at ``throttle``."""
    up = pt.upshift_rpm_closed_throttle + throttle * (pt.upshift_rpm_full_throttle - pt.upshift_rpm_closed_throttle)
    down = pt.downshift_rpm_closed_throttle + throttle * (
        pt.downshift_rpm_full_throttle - pt.downshift_rpm_closed_throttle
    )
    return up * RPM_TO_RAD_S, down * RPM_TO_RAD_S


def select_gear(
    pt: Powertrain,
    gear: IntArray,
    w_carrier: FloatArray,
    throttle: FloatArray,
    time_since_shift: FloatArray,
) -> IntArray:
    """Next gear from the shift schedule (one step up or down at most, after the minimum delay)."""
    up, down = shift_thresholds(pt, throttle)
    w_turbine = gear_ratio(pt, gear) * w_carrier
    ready = time_since_shift >= pt.min_time_between_shifts_s
    go_up = ready & (w_turbine > up) & (gear < pt.n_gears)
    go_down = ready & (w_turbine < down) & (gear > 1)
    return np.where(go_up, gear + 1, np.where(go_down, gear - 1, gear)).astype(np.int64)


def cruise_gear(pt: Powertrain, w_carrier: FloatArray, throttle: float = 0.2) -> IntArray:
    """Gear the schedule settles in at steady ``w_carrier``: the highest gear above the downshift speed
    whose engine speed is also below the upshift speed of the gear below."""
    _, down = shift_thresholds(pt, np.asarray(throttle))
    up, _ = shift_thresholds(pt, np.asarray(throttle))
    w = np.asarray(w_carrier, dtype=np.float64)
    gear = np.ones(w.shape, dtype=np.int64)
    for k in range(2, pt.n_gears + 1):
        ok = (gear_ratio(pt, np.full(w.shape, k)) * w >= down) & (
            gear_ratio(pt, np.full(w.shape, k - 1)) * w > 0.6 * up
        )
        gear = np.where(ok, k, gear)
    return gear
