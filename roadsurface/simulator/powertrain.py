"""Powertrain: engine or electric motor, torque converter, automatic gearbox, drive layout, open differentials.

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
* Drive layout (:class:`DriveLayout`, from ``powertrain.layout``): front-,
  rear- or all-wheel drive. Open differentials (Gillespie 1992, sec. 2.5)
  split their input torque in fixed shares: an axle differential equally to
  its two wheels, the all-wheel drive's open centre differential
  ``awd_front_torque_share`` to the front axle and the rest to the rear. Each
  wheel gets ``share_i`` of the torque at the input (the "carrier"), and by
  the power balance of ideal differentials the carrier turns at
  ``w_c = sum_i share_i w_i`` (the mean speed of the driven wheels for 2WD).
* Electric motor (``powertrain.type = "electric"``, :func:`electric_driveline`):
  one motor through a fixed reduction ratio on the carrier, no converter and
  no gearbox. Torque ``T = theta T_full(w) - (1 - theta) T_coast(w)`` with
  ``T_full = min(T_max, P_max / w)`` and the lift-off ("one-pedal") regenerative
  torque ``T_coast = min(T_coast,max, P_regen / w)`` (the same form as the
  engine map, :func:`~.vehicle.electric_powertrain`). The brake pedal first
  asks the motor for regenerative torque: each driven wheel may have
  ``regen_brake_share`` of its friction-brake demand replaced, within the
  motor's regenerative torque and power limits; both fade out linearly below
  ``regen_min_speed_m_s`` (estimated road speed), and the ABS, the ESC and the
  drag-torque control switch regeneration off. Driveline losses act on the
  power flow: ``T_c = g eta T_m`` when driving, ``g T_m / eta`` when
  regenerating. Battery power ``P = T_m w_m / eta_m`` (motoring) or
  ``T_m w_m eta_m`` (regenerating) (Ehsani et al., Modern Electric, Hybrid
  Electric and Fuel Cell Vehicles, CRC Press: traction-motor characteristics
  and series regenerative-braking blending with speed fade-out).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from . import _control_kernels as _ck
from ._fast import clip
from .vehicle import RPM_TO_RAD_S, Motor, Powertrain

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

AXLE_WHEELS: dict[str, tuple[int, int]] = {"front": (0, 1), "rear": (2, 3)}
"""Wheel indices (order L1 R1 L2 R2 of :data:`~.dynamics.WHEELS`) of each axle."""


@dataclass(frozen=True)
class DriveLayout:
    """Which wheels the powertrain drives and each wheel's share of the carrier torque."""

    name: str  # fwd | rwd | awd
    share: FloatArray  # (4,) torque share of each wheel; sums to 1
    driven: IntArray  # indices of the driven wheels
    undriven: IntArray  # indices of the others (empty for awd)
    driven_cols: slice  # the same as a slice of the wheel axis (a view, no copy)
    undriven_cols: slice

    @property
    def all_wheel(self) -> bool:
        """Every wheel driven (no free-rolling wheel to measure the road speed on)."""
        return self.undriven.size == 0


def drive_layout(pt: Powertrain) -> DriveLayout:
    """The :class:`DriveLayout` of ``pt`` (``layout`` fwd | rwd | awd)."""
    front, rear = AXLE_WHEELS["front"], AXLE_WHEELS["rear"]
    share = np.zeros(4)
    if pt.layout == "fwd":
        share[list(front)] = 0.5
    elif pt.layout == "rwd":
        share[list(rear)] = 0.5
    elif pt.layout == "awd":
        share[list(front)] = 0.5 * pt.awd_front_torque_share
        share[list(rear)] = 0.5 * (1.0 - pt.awd_front_torque_share)
    else:
        raise ValueError(f"powertrain.layout: unknown drive layout {pt.layout!r}")
    driven = np.flatnonzero(share > 0).astype(np.int64)
    undriven = np.flatnonzero(share == 0).astype(np.int64)
    cols = {"fwd": (slice(0, 2), slice(2, 4)), "rwd": (slice(2, 4), slice(0, 2)), "awd": (slice(0, 4), slice(0, 0))}
    return DriveLayout(pt.layout, share, driven, undriven, *cols[pt.layout])


def carrier_speed(layout: DriveLayout, omega: FloatArray) -> FloatArray:
    """Speed of the powertrain's output (differential carrier, rad/s) from wheel spins ``(n, 4)``.

    ``w_c = sum_i share_i w_i`` (ideal open differentials), e.g. the mean front
    wheel speed of a front-wheel-drive car.
    """
    return (np.asarray(omega, dtype=np.float64) * layout.share).sum(axis=-1)


def engine_torque(pt: Powertrain, w_e: FloatArray, throttle: FloatArray) -> FloatArray:
    """Engine torque (N m) at engine speed ``w_e`` (rad/s) and ``throttle`` in [0, 1]."""
    w, thr = np.broadcast_arrays(np.asarray(w_e, dtype=np.float64), np.asarray(throttle, dtype=np.float64))
    out = np.empty(w.shape)
    _ck.engine_torque_flat(*engine_map(pt), np.ascontiguousarray(w).reshape(-1),
                           np.ascontiguousarray(thr).reshape(-1), out.reshape(-1))
    return out


def engine_map(pt: Powertrain) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The engine map as float arrays: speeds (rad/s), full-load and drag torque (N m), once per powertrain."""
    return _ck.per_object(pt, "engine_map", lambda p: (
        p.engine_speed_rad_s, np.asarray(p.engine_full_load_torque_Nm, dtype=np.float64),
        np.asarray(p.engine_drag_torque_Nm, dtype=np.float64)))


def throttle_for_torque(pt: Powertrain, w_e: FloatArray, torque: FloatArray) -> FloatArray:
    """Inverse of :func:`engine_torque` in throttle, clipped to [0, 1]."""
    speeds = pt.engine_speed_rad_s
    full = np.interp(w_e, speeds, np.asarray(pt.engine_full_load_torque_Nm), right=0.0)
    drag = np.interp(w_e, speeds, np.asarray(pt.engine_drag_torque_Nm))
    return clip((torque + drag) / np.maximum(full + drag, 1.0), 0.0, 1.0)


def launch_speed(pt: Powertrain, throttle: FloatArray) -> FloatArray:
    """Engine speed (rad/s) while the converter slips: idle at closed throttle, stall at full.

    The kernel ``_control_kernels.launch_speed_flat`` (its helper is also :func:`driveline_torque`'s).
    """
    thr = np.asarray(throttle, dtype=np.float64)
    out = np.empty(thr.shape)
    _ck.launch_speed_flat(_driveline_constants(pt), np.ascontiguousarray(thr).reshape(-1), out.reshape(-1))
    return out


def gear_ratio(pt: Powertrain, gear: IntArray) -> FloatArray:
    """Overall ratio (gearbox times final drive) for 1-based ``gear``."""
    ratios = np.asarray(pt.gear_ratios, dtype=np.float64) * pt.final_drive_ratio
    return ratios[np.asarray(gear) - 1]


def driveline_torque(
    pt: Powertrain, w_carrier: FloatArray, gear: IntArray, throttle: FloatArray, ratio: FloatArray | None = None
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
    ratio : array, optional
        ``gear_ratio(pt, gear)`` if already computed.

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
    g = gear_ratio(pt, gear) if ratio is None else ratio
    if all(isinstance(x, np.ndarray) and x.ndim == 1 and x.dtype == np.float64 and x.flags.c_contiguous
           for x in (g, w_carrier, throttle)) and len(g) == len(w_carrier) == len(throttle):
        arrays: tuple[FloatArray, ...] = (g, w_carrier, throttle)  # the time loop's case: no copies
    else:
        arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (g, w_carrier, throttle)))
    shape = arrays[0].shape
    g_, w_c, thr = (np.ascontiguousarray(x).reshape(-1) for x in arrays)
    torque, w_e, locked = np.empty(g_.shape), np.empty(g_.shape), np.empty(g_.shape, dtype=np.bool_)
    _ck.driveline_flat(_driveline_constants(pt), *engine_map(pt), g_, w_c, thr, torque, w_e, locked)
    return torque.reshape(shape), w_e.reshape(shape), locked.reshape(shape)


def _driveline_constants(pt: Powertrain) -> FloatArray:
    """The constants of :func:`~._control_kernels.driveline_flat` (launch speed of :func:`launch_speed`)."""
    return _ck.per_object(pt, "driveline", lambda p: np.array([
        p.idle_speed_rad_s, p.converter_stall_speed_rpm - p.idle_speed_rpm, RPM_TO_RAD_S,
        p.converter_stall_torque_ratio, p.converter_coupling_speed_ratio, p.driveline_efficiency]))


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
    ratio: FloatArray | None = None,
) -> IntArray:
    """Next gear from the shift schedule (one step up or down at most, after the minimum delay).

    ``ratio`` is ``gear_ratio(pt, gear)`` if already computed.
    """
    up, down = shift_thresholds(pt, throttle)
    w_turbine = (gear_ratio(pt, gear) if ratio is None else ratio) * w_carrier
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


def regen_fade(motor: Motor, road_speed: FloatArray) -> FloatArray:
    """Regeneration scale in [0, 1]: 1 above ``regen_min_speed_m_s``, falling linearly to 0 at standstill."""
    return clip(road_speed / motor.regen_min_speed_m_s, 0.0, 1.0)


def electric_driveline(
    pt: Powertrain,
    motor: Motor,
    layout: DriveLayout,
    w_carrier: FloatArray,
    throttle: FloatArray,
    brake_demand_torque: FloatArray,
    fade: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Carrier torque, motor speed, motor torque and the regenerative braking torque per wheel.

    Parameters
    ----------
    pt, motor, layout
        The electric powertrain (:func:`~.vehicle.electric_powertrain`), its motor and drive layout.
    w_carrier : array (n,)
        Carrier speed (rad/s), :func:`carrier_speed`.
    throttle : array (n,)
        Accelerator position in [0, 1] after the traction and stability controls.
    brake_demand_torque : array (n, 4)
        The driver's friction-brake torque demand per wheel (N m, >= 0).
    fade : array (n,)
        Regeneration scale in [0, 1]: :func:`regen_fade` of the estimated road
        speed, 0 where the ABS, ESC or drag-torque control forbid regeneration.

    Returns
    -------
    t_carrier : array (n,)
        Torque at the carrier (N m) after the reduction and its losses.
    w_motor : array (n,)
        Motor speed (rad/s).
    t_motor : array (n,)
        Motor shaft torque (N m; negative = regenerating).
    regen_wheel : array (n, 4)
        Brake-pedal regenerative torque delivered at each wheel (N m, >= 0): the
        friction brakes of that wheel supply ``brake_demand_torque - regen_wheel``.
    """
    g = pt.gear_ratios[0] * pt.final_drive_ratio
    eta = pt.driveline_efficiency
    w_m = g * w_carrier
    speed = np.abs(w_m)
    speeds = pt.engine_speed_rad_s
    full = np.interp(speed, speeds, np.asarray(pt.engine_full_load_torque_Nm), right=0.0)
    coast = np.interp(speed, speeds, np.asarray(pt.engine_drag_torque_Nm)) * fade
    limit = np.minimum(motor.regen_max_torque_Nm, motor.regen_max_power_kW * 1e3 / np.maximum(speed, 1e-6)) * fade
    t_pedal = throttle * full - (1.0 - throttle) * coast
    # each driven wheel may have regen_brake_share of its own demand replaced
    driven = layout.driven
    per_share = brake_demand_torque[:, driven] / layout.share[driven]
    carrier_request = motor.regen_brake_share * per_share.min(axis=1)
    request_m = carrier_request * eta / g  # motor torque that gives it at the carrier
    t_m = np.maximum(t_pedal - request_m, -limit)
    t_brake_m = clip(t_pedal - t_m, 0.0, request_m)
    regen_wheel = (g / eta * t_brake_m)[:, None] * layout.share[None, :]
    t_carrier = g * t_m * np.where(t_m > 0.0, eta, 1.0 / eta)
    return t_carrier, w_m, t_m, regen_wheel


def battery_power(motor: Motor, t_motor: FloatArray, w_motor: FloatArray) -> FloatArray:
    """Electrical power drawn from the battery (W; negative = charging) for motor torque and speed."""
    p_mech = t_motor * w_motor
    return np.where(p_mech > 0.0, p_mech / motor.efficiency, p_mech * motor.efficiency)
