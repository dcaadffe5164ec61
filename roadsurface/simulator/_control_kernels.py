"""Compiled (numba) kernels of the control unit, brakes, powertrain and wheel spin: the only implementation.

The public NumPy functions (:func:`~.brakes.estimate_speed`,
:func:`~.brakes.abs_control`, :func:`~.brakes.abs_pressures`,
:func:`~.powertrain.engine_torque`, :func:`~.powertrain.driveline_torque`,
:func:`~.powertrain.launch_speed`, :func:`~.brakes.tcs_factor`,
:func:`~.brakes.tcs_integral`, :func:`~.esc.wheel_pressures`) call these kernels, and so does the time loop
(:func:`~.dynamics.step`); each equation is written once, here, element by
element, in the same floating-point operations and order as the NumPy code
they replaced (no ``fastmath``), so the results agree to the last bit. The
element-wise minimum and maximum follow NumPy's rule (the second operand unless
the first is strictly beyond it or NaN; NaN propagates), and the row sums run
left to right as NumPy's ``sum(axis=1)`` of a four-column array does. No
transcendental function is evaluated here: the few constants that need one
(``1 - exp(-dt / tau)``) are computed with NumPy by the callers.

The constants of a module (thresholds, gains) reach a kernel as a small float
array built by its caller, so a module-level constant changed at run time
(e.g. ``brakes.ABS_SEARCH_ENABLED``) still takes effect.

Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

T = TypeVar("T")

_CACHE: dict[tuple[int, str], tuple[weakref.ref[Any], Any]] = {}


def per_object(obj: Any, name: str, build: Callable[[Any], T]) -> T:
    """``build(obj)``, computed once per (live) object ``obj`` and name (for per-vehicle constant tables)."""
    key = (id(obj), name)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is obj:
        return hit[1]  # type: ignore[no-any-return]
    value = build(obj)

    def forget(_ref: weakref.ref[Any]) -> None:
        _CACHE.pop(key, None)

    _CACHE[key] = (weakref.ref(obj, forget), value)
    return value


# --------------------------------------------------------------------------- scalar helpers


@numba.njit(inline="always")
def _maximum(a: float, b: float) -> float:
    """``np.maximum(a, b)``: ``b`` unless ``a`` is larger or NaN."""
    return a if (a > b or a != a) else b


@numba.njit(inline="always")
def _minimum(a: float, b: float) -> float:
    """``np.minimum(a, b)``: ``b`` unless ``a`` is smaller or NaN."""
    return a if (a < b or a != a) else b


@numba.njit(inline="always")
def _clip(x: float, lo: float, hi: float) -> float:
    """``np.minimum(np.maximum(x, lo), hi)`` (:func:`~._fast.clip`)."""
    return _minimum(_maximum(x, lo), hi)


@numba.njit(inline="always")
def _np_sign(x: float) -> float:
    """``np.sign`` (0.0 for either zero, NaN propagates)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


# --------------------------------------------------------------------------- vehicle-speed estimate


@numba.njit(inline="always")
def _estimate_speed(previous: float, ws: Any, ax: float, braking: bool, u0: int, u1: int, unbraked: Any,
                    dt: float, c: Any) -> float:
    """One run of :func:`~.brakes.estimate_speed`; ``c`` = (tolerance, 1 g band, rise band, agree fraction, agree floor)."""
    tol, free, rise, agree_fraction, agree_min = c[0], c[1], c[2], c[3], c[4]
    fastest = ws[0]
    all_free = unbraked[0]
    for w in range(1, 4):
        fastest = _maximum(fastest, ws[w])
        all_free = all_free and unbraked[w]
    predicted = previous + dt * ax
    if u1 > u0:
        if braking:
            select = fastest
            trusted = all_free
        else:
            select = ws[u0]
            trusted = unbraked[u0]
            for w in range(u0 + 1, u1):
                select = _maximum(select, ws[w])
                trusted = trusted and unbraked[w]
        down = free if trusted else tol
        up = free if trusted else rise
    else:
        some_free = False
        slowest = np.inf
        for w in range(4):
            some_free = some_free or unbraked[w]
            slowest = _minimum(slowest, ws[w] if unbraked[w] else np.inf)
        driving = (not braking) and some_free
        agree = (fastest - slowest) < agree_fraction * abs(previous) + agree_min
        select = slowest if driving else fastest
        trusted = agree if driving else all_free
        down = free if (trusted or driving) else tol
        up = free if trusted else (tol if driving else rise)
    return _clip(select, predicted - dt * down, predicted + dt * up)


@numba.njit(cache=True, nogil=True)
def estimate_speed_rows(c: FloatArray, previous: FloatArray, wheel_speeds: FloatArray, ax: FloatArray,
                        braking: BoolArray, u0: int, u1: int, unbraked: BoolArray, dt: float,
                        out: FloatArray) -> None:
    """:func:`_estimate_speed` of every run (``wheel_speeds``, ``unbraked`` (n, 4)) into ``out`` (n,)."""
    for i in range(previous.shape[0]):
        out[i] = _estimate_speed(previous[i], wheel_speeds[i], ax[i], braking[i], u0, u1, unbraked[i], dt, c)


@numba.njit(cache=True, nogil=True)
def wheel_slips(c: FloatArray, r_nominal: FloatArray, x_w: FloatArray, y_w: FloatArray, omega: FloatArray,
                yaw_rate: FloatArray, sideslip: FloatArray, speed_estimate: FloatArray, ax: FloatArray,
                pedal: FloatArray, throttle: FloatArray, cos_d: FloatArray, sin_d: FloatArray,
                pressure: FloatArray, abs_active: FloatArray, u0: int, u1: int, dt: float,
                v_ref: FloatArray, ref_w: FloatArray, slip: FloatArray) -> None:
    """The control unit's speed estimate and estimated slips, one step (:func:`~.dynamics.step`).

    ``c`` = the five constants of :func:`_estimate_speed`, then the free-rolling pressure
    (:data:`~.brakes.FREE_PRESSURE_MPA`) and the slip's speed floor (``min_slip_speed_m_s``).
    Each wheel speed (calibrated radius) becomes a forward speed of the CG with the steering angle,
    the yaw rate and the sideslip estimate; the estimate (:func:`_estimate_speed`) gives each wheel
    centre's reference speed ``ref_w`` and the slip ``(w r_nom - ref_w) / max(|ref_w|, v_min)``.
    """
    free_pressure, min_slip_speed = c[5], c[6]
    ws = np.empty(4)
    wheel_v = np.empty(4)
    yaw_xs = np.empty(4)
    yaw_y = np.empty(4)
    unbraked = np.empty(4, dtype=np.bool_)
    for i in range(omega.shape[0]):
        r = yaw_rate[i]
        lateral = sideslip[i] * speed_estimate[i]
        for w in range(4):
            wheel_v[w] = omega[i, w] * r_nominal[w]
            yaw_xs[w] = (r * x_w[w] + lateral) * sin_d[i, w]
            yaw_y[w] = r * y_w[w]
            ws[w] = (wheel_v[w] - yaw_xs[w]) / cos_d[i, w] + yaw_y[w]
            unbraked[w] = (pressure[i, w] < free_pressure) and (abs_active[i, w] < 0.5)
        braking = (pedal[i] > 0.02) or (throttle[i] < 0.02)
        dvx = ax[i] + r * sideslip[i] * speed_estimate[i]
        v = _estimate_speed(speed_estimate[i], ws, dvx, braking, u0, u1, unbraked, dt, c)
        v_ref[i] = v
        for w in range(4):
            ref = (v - yaw_y[w]) * cos_d[i, w] + yaw_xs[w]
            ref_w[i, w] = ref
            slip[i, w] = (wheel_v[w] - ref) / _maximum(abs(ref), min_slip_speed)


# --------------------------------------------------------------------------- ABS


@numba.njit(inline="always")
def _abs_pressure(demand: float, current: float, active: float, slip: float, speed: float, release: float,
                  reapply: float, c: Any, dt: float) -> tuple[float, float]:
    """One wheel of :func:`~.brakes.abs_pressures`: (pressure, still active 0/1).

    ``c`` = (lag factor ``1 - exp(-dt / tau)``, ABS enabled, min speed, dump rate, apply rate, probe fraction).
    """
    normal = current + c[0] * (demand - current)
    if c[1] == 0.0:
        return normal, 0.0
    fast = speed > c[2]
    dump = fast and slip < -release
    engaged = fast and (active > 0.5 or dump)
    if not engaged:
        return normal, 0.0
    if dump:
        modulated = current - c[3] * dt
    else:
        modulated = current + (c[4] if slip > -reapply else c[5] * c[4]) * dt
    modulated = _maximum(_minimum(modulated, demand), 0.0)
    return modulated, 1.0 if modulated < demand - 1e-6 else 0.0


@numba.njit(cache=True, nogil=True)
def abs_pressures_flat(c: FloatArray, demand: FloatArray, current: FloatArray, active: FloatArray,
                       slip: FloatArray, speed: FloatArray, release: FloatArray, reapply: FloatArray, dt: float,
                       pressure: FloatArray, now_active: FloatArray) -> None:
    """:func:`_abs_pressure` over 1-d arrays of equal length."""
    for i in range(demand.shape[0]):
        pressure[i], now_active[i] = _abs_pressure(demand[i], current[i], active[i], slip[i], speed[i], release[i],
                                                   reapply[i], c, dt)


@numba.njit(cache=True, nogil=True)
def abs_control_2d(c: FloatArray, s: FloatArray, demand: FloatArray, current: FloatArray, active: FloatArray,
                   slip: FloatArray, speed: FloatArray, release: FloatArray, reapply: FloatArray,
                   allowance: FloatArray, trend: FloatArray, direction: FloatArray, deceleration: FloatArray,
                   lateral: FloatArray, dt: float, pressure: FloatArray, now_active: FloatArray,
                   new_allowance: FloatArray, new_trend: FloatArray, new_direction: FloatArray) -> bool:
    """One step of the ABS with its peak search (:func:`~.brakes.abs_control`), every wheel (n, 4).

    ``c`` as :func:`_abs_pressure`; ``s`` = the search's constants (max a_y, min deceleration, slip max,
    near fraction, up rate, down rate, trend time, min gain, min pressure). Returns False (and leaves the
    ``new_*`` arrays unwritten) when no wheel of the batch is engaged, was active or has an allowance:
    the search state is then unchanged.
    """
    max_ay, min_decel, slip_max, near_fraction, up, down, trend_time, min_gain, min_p = (
        s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8])
    per_wheel_rel = release.shape[1] > 1
    per_wheel_rea = reapply.shape[1] > 1
    n = demand.shape[0]
    busy = False
    for i in range(n):
        allowed = (abs(lateral[i]) < max_ay) and (deceleration[i] >= min_decel)
        for w in range(4):
            r_eff = _minimum(release[i, w if per_wheel_rel else 0] + allowance[i, w], slip_max)
            rea_eff = r_eff * (1.0 - near_fraction) if allowed else reapply[i, w if per_wheel_rea else 0]
            pressure[i, w], now_active[i, w] = _abs_pressure(
                demand[i, w], current[i, w], active[i, w], slip[i, w], speed[i, w], r_eff, rea_eff, c, dt)
            busy = busy or now_active[i, w] > 0.5 or active[i, w] > 0.5 or allowance[i, w] != 0.0
    if not busy:
        return False  # idle: the state is already (0, 0, +1)
    for i in range(n):
        allowed = (abs(lateral[i]) < max_ay) and (deceleration[i] >= min_decel)
        for w in range(4):
            r_eff = _minimum(release[i, w if per_wheel_rel else 0] + allowance[i, w], slip_max)
            p = pressure[i, w]
            searching = now_active[i, w] > 0.5 and allowed
            tr = trend[i, w]
            if searching:
                rate = (p - current[i, w]) * (1.0 / dt)
                tr = tr + (dt / trend_time) * (rate - tr)
            else:
                tr = 0.0
            near = -slip[i, w] > r_eff * (1.0 - near_fraction)
            moving = searching and near
            d = direction[i, w]
            speed_ln = up if d > 0.0 else -down
            p_ref = _maximum(p, min_p)
            expected = min_gain * p_ref * speed_ln
            flip = moving and tr < expected
            if flip:
                d = -d
            restart = 2.0 * min_gain * p_ref * up
            if flip:
                tr = restart if d > 0.0 else 0.0
            al = allowance[i, w]
            if moving:
                al = al + (up if d > 0.0 else -down) * r_eff * dt
            keep = allowed and (demand[i, w] > 0.0) and (speed[i, w] > c[2])
            if searching:
                al = _clip(al, 0.0, slip_max)
            elif not keep:
                al = 0.0
            bottom = searching and al <= 0.0
            if bottom:
                tr = _maximum(tr, restart)
            elif not searching:
                tr = 0.0
            if not (searching and not bottom) and not (keep and al > 0.0):
                d = 1.0
            new_allowance[i, w] = al
            new_trend[i, w] = tr
            new_direction[i, w] = d
    return True


# --------------------------------------------------------------------------- traction control


@numba.njit(inline="always")
def _tcs_factor(c: FloatArray, integral: float, slip: float) -> float:
    """Engine-torque factor ``clip(I + KP (s_target - s), 0, 1)``, 1 when off (:func:`~.brakes.tcs_factor`).

    ``c`` = (1 if traction control is on else 0, target slip, KP, KI, slip limit).
    """
    if c[0] == 0.0:
        return 1.0
    return _clip(integral + c[2] * (c[1] - slip), 0.0, 1.0)


@numba.njit(inline="always")
def _tcs_integral(c: FloatArray, integral: float, slip: float, dt: float) -> float:
    """Integral state after one step, rate ``KI (s_target - s)`` in [-5, 2] /s, state in [0, 1], 1 when off
    (:func:`~.brakes.tcs_integral`)."""
    if c[0] == 0.0:
        return 1.0
    rate = _clip(c[3] * (c[1] - slip), -5.0, 2.0)
    return _clip(integral + dt * rate, 0.0, 1.0)


@numba.njit(cache=True, nogil=True)
def tcs_flat(c: FloatArray, integral: FloatArray, slip: FloatArray, dt: float, factor: FloatArray,
             new_integral: FloatArray) -> None:
    """:func:`_tcs_factor` and :func:`_tcs_integral` over 1-d arrays."""
    for i in range(integral.shape[0]):
        factor[i] = _tcs_factor(c, integral[i], slip[i])
        new_integral[i] = _tcs_integral(c, integral[i], slip[i], dt)


@numba.njit(cache=True, nogil=True)
def traction_rows(c: FloatArray, slip: FloatArray, first: int, stop: int, throttle: FloatArray,
                  integral: FloatArray, dt: float, throttle_eff: FloatArray, driven_slip: FloatArray,
                  new_integral: FloatArray, dragging: BoolArray) -> None:
    """Per run, from the estimated slips ``(n, 4)`` of the driven wheels (columns ``first .. stop - 1``):

    the largest (``driven_slip``, NaN propagates as ``np.max``), the throttle after the traction control
    (``throttle * _tcs_factor``), the control's next integral state and the drag-torque control's flag (a
    driven wheel below ``-slip limit``, only with traction control on). ``c`` as in :func:`_tcs_factor`.
    """
    for i in range(slip.shape[0]):
        s_max = slip[i, first]
        s_min = slip[i, first]
        for w in range(first + 1, stop):
            s_max = _maximum(s_max, slip[i, w])
            s_min = _minimum(s_min, slip[i, w])
        driven_slip[i] = s_max
        throttle_eff[i] = throttle[i] * _tcs_factor(c, integral[i], s_max)
        new_integral[i] = _tcs_integral(c, integral[i], s_max, dt)
        dragging[i] = c[0] != 0.0 and s_min < -c[4]


# --------------------------------------------------------------------------- powertrain


@numba.njit(inline="always")
def _engine_torque(w_e: float, throttle: float, speeds: FloatArray, full_load: FloatArray,
                   drag_torque: FloatArray) -> float:
    """Engine torque (N m) of the map (:func:`~.powertrain.engine_torque`): fuel cut above the last speed."""
    drag = np.interp(w_e, speeds, drag_torque)
    full = -drag if w_e > speeds[-1] else np.interp(w_e, speeds, full_load)
    return throttle * full - (1.0 - throttle) * drag


@numba.njit(cache=True, nogil=True)
def engine_torque_flat(speeds: FloatArray, full_load: FloatArray, drag_torque: FloatArray, w_e: FloatArray,
                       throttle: FloatArray, out: FloatArray) -> None:
    """:func:`_engine_torque` over 1-d arrays."""
    for i in range(w_e.shape[0]):
        out[i] = _engine_torque(w_e[i], throttle[i], speeds, full_load, drag_torque)


@numba.njit(inline="always")
def _launch_speed(idle: float, stall_span_rpm: float, rpm: float, throttle: float) -> float:
    """Engine speed (rad/s) while the converter slips: idle at closed throttle, stall at full
    (:func:`~.powertrain.launch_speed`)."""
    return idle + throttle * stall_span_rpm * rpm


@numba.njit(cache=True, nogil=True)
def launch_speed_flat(c: FloatArray, throttle: FloatArray, out: FloatArray) -> None:
    """:func:`_launch_speed` over a 1-d array; ``c`` as in :func:`driveline_flat`."""
    for i in range(throttle.shape[0]):
        out[i] = _launch_speed(c[0], c[1], c[2], throttle[i])


@numba.njit(cache=True, nogil=True)
def driveline_flat(c: FloatArray, speeds: FloatArray, full_load: FloatArray, drag_torque: FloatArray,
                   ratio: FloatArray, w_carrier: FloatArray, throttle: FloatArray, torque: FloatArray,
                   w_engine: FloatArray, locked: BoolArray) -> None:
    """Torque converter, lock-up and engine (:func:`~.powertrain.driveline_torque`) over 1-d arrays.

    ``c`` = (idle speed rad/s, stall minus idle rpm, rpm to rad/s, stall torque ratio, coupling speed
    ratio, driveline efficiency).
    """
    idle, stall_span_rpm, rpm, tr0, coupling, efficiency = c[0], c[1], c[2], c[3], c[4], c[5]
    for i in range(w_carrier.shape[0]):
        g = ratio[i]
        thr = throttle[i]
        w_turbine = g * w_carrier[i]
        w_launch = _launch_speed(idle, stall_span_rpm, rpm, thr)
        lock = w_turbine >= w_launch
        w_e = w_turbine if lock else w_launch
        t_e = _engine_torque(w_e, thr, speeds, full_load, drag_torque)
        sr = _clip(w_turbine / w_e, 0.0, 1.0)
        tr = tr0 - (tr0 - 1.0) * _minimum(sr / coupling, 1.0)
        t_in = t_e if lock else tr * _maximum(t_e, 0.0)
        torque[i] = efficiency * g * t_in
        w_engine[i] = w_e
        locked[i] = lock


# --------------------------------------------------------------------------- wheel spin and brake torque


@numba.njit(cache=True, nogil=True)
def wheel_spin_free(share: FloatArray, inertia: FloatArray, soi: FloatArray, share_sq: float, omega: FloatArray,
                    t_carrier: FloatArray, j_c: FloatArray, m_rr: FloatArray, r_loaded: FloatArray,
                    fx: FloatArray, dt: float, drive: FloatArray, k_cpl: FloatArray, omega_free: FloatArray) -> None:
    """Wheel spins after one step of drive and tyre torques, before the brakes (:func:`~.dynamics.step`).

    ``(diag(I_w) + J_c s s^T) dw/dt = s T_c + T_ext`` by Sherman-Morrison: ``dw/dt = D^-1 b - k D^-1 s
    (s^T D^-1 b)``, ``k = J_c / (1 + J_c s^T D^-1 s)``; ``T_ext = M_y,rr - r_l Fx``. Writes the wheel
    drive torques ``drive`` (n, 4), ``k_cpl`` (n,) and ``omega_free`` (n, 4).
    """
    for i in range(omega.shape[0]):
        j = j_c[i]
        k = j / (1.0 + j * share_sq)
        k_cpl[i] = k
        acc = 0.0
        for w in range(4):
            d = t_carrier[i] * share[w]
            drive[i, w] = d
            b = d + (m_rr[i, w] - r_loaded[i, w] * fx[i, w])
            omega_free[i, w] = b  # the right-hand side, for now
            acc = acc + b * soi[w] if w > 0 else b * soi[w]
        for w in range(4):
            b = omega_free[i, w]
            omega_free[i, w] = omega[i, w] + dt * (b * (1.0 / inertia[w]) - k * soi[w] * acc)


@numba.njit(cache=True, nogil=True)
def brake_torques(gains: FloatArray, inertia: FloatArray, soi: FloatArray, pressure: FloatArray,
                  k_cpl: FloatArray, omega_free: FloatArray, dt: float, brake_torque: FloatArray,
                  omega_new: FloatArray) -> None:
    """Coulomb brake torque with stick and the wheel spins after it (:func:`~.dynamics.step`).

    The torque ``-sign(w) min(K_b P, |w| / (m_self dt))`` opposes spin and at most stops the wheel
    within the step; ``m_self`` is the wheel's mobility (diagonal of the inverse mass matrix).
    """
    for i in range(omega_free.shape[0]):
        k = k_cpl[i]
        acc = 0.0
        for w in range(4):
            inv_i = 1.0 / inertia[w]
            capacity = pressure[i, w] * gains[w]
            m_self = inv_i - k * soi[w] * soi[w]
            of = omega_free[i, w]
            t = -_np_sign(of) * _minimum(capacity, abs(of) / (m_self * dt))
            brake_torque[i, w] = t
            acc = acc + t * soi[w] if w > 0 else t * soi[w]
        for w in range(4):
            omega_new[i, w] = omega_free[i, w] + dt * (brake_torque[i, w] * (1.0 / inertia[w]) - k * soi[w] * acc)


# --------------------------------------------------------------------------- stability control


@numba.njit(cache=True, nogil=True)
def esc_wheel_pressures(ppm_front: float, ppm_rear: float, max_pressure: float, moment: FloatArray,
                        yaw_rate: FloatArray, out: FloatArray) -> None:
    """ESC pressure request per wheel (:func:`~.esc.wheel_pressures`) into ``out`` (n, 4)."""
    for i in range(moment.shape[0]):
        m = moment[i]
        size = abs(m)
        front = m * yaw_rate[i] <= 0.0
        p_front = _minimum(size * ppm_front, max_pressure) if front else 0.0
        p_rear = 0.0 if front else _minimum(size * ppm_rear, max_pressure)
        on_left = 1.0 if m > 0.0 else 0.0
        on_right = 1.0 - on_left
        out[i, 0] = p_front * on_left
        out[i, 1] = p_front * on_right
        out[i, 2] = p_rear * on_left
        out[i, 3] = p_rear * on_right
