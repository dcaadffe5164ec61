"""Brakes: pedal to pressure to wheel torque, proportioning or EBD, ABS, traction control, speed estimate.

* Master cylinder (Gillespie 1992, ch. 3): pressure ``P = pedal * P_max``;
  each wheel cylinder follows its target pressure with a first-order lag
  ``tau`` (hydraulics).
* Proportioning valve: rear pressure ``P_r = P`` up to the knee, then
  ``knee + slope (P - knee)``, so the front axle locks before the rear.
  With electronic brake-force distribution (EBD, ``ebd_enabled``, the default
  on every car with ABS since the late 1990s; Bosch, Automotive Handbook, 9th
  ed. 2014, "Antilock braking system") there is no valve: the rear wheels get
  the full master pressure, and the ABS valves hold a rear wheel's pressure
  while its slip exceeds the front axle's by more than ``ebd_slip_margin``
  (:func:`ebd_hold`), so the rear axle brakes up to its own slip limit instead
  of a fixed fraction.
* Wheel torque capacity ``T_b = K_b P`` (``K_b`` = torque gain of the axle's
  caliper, disc radius and pad friction); the applied torque opposes wheel spin
  and sticks a stopped wheel (Coulomb friction, see ``dynamics``).
* ABS (switchable, on by default: every car sold in the EU since 2004 and in
  the US since 2012 has it, and the thesis targets production cars): a
  per-wheel three-phase slip controller. Above ``abs_min_speed`` a wheel whose
  slip ratio falls below ``-release`` dumps pressure at ``dump_rate``; one
  whose slip is above ``-reapply`` rebuilds it at ``apply_rate`` up to the
  driver's demand; in between it builds slowly (:data:`ABS_PROBE_FRACTION`
  of ``apply_rate``, the stepped build-up that keeps the wheel near the
  peak). The slip is computed from the wheel speeds and the ESTIMATED vehicle speed (:func:`estimate_speed`), not the
  true one. The thresholds follow the measured deceleration
  (:func:`abs_thresholds`): a tyre's peak slip falls with the road's friction
  (Magic Formula with the friction scaled: ``kappa_peak ~ mu``; Burckhardt's
  curves peak at 17 % slip on dry asphalt and below 5 % on ice and snow,
  Kiencke & Nielsen 2005), and the deceleration the car reaches
  tells the controller which road it is on (the deceleration-dependent slip
  thresholds of production ABS; Bosch Automotive Handbook 2014).
  On top of them a per-wheel peak search (:func:`abs_control`; a
  perturb-and-observe hill climb of the slip threshold, our own design: real
  ABS does not know the peak slip either, and its constants are tuned here,
  not taken from a publication): while a wheel
  hovers at its threshold (the slow-build band is then the
  :data:`ABS_SEARCH_NEAR_FRACTION` just below it, fast build up to it) the
  threshold moves at a relative rate (:data:`ABS_SEARCH_UP_PER_S` up,
  :data:`ABS_SEARCH_DOWN_PER_S` down), and the pressure the wheel holds, its
  braking torque, tells whether the force still grows: the search turns round
  where ``d ln P / d ln s`` (low-passed pressure rate over the threshold's
  relative rate) falls below :data:`ABS_SEARCH_MIN_GAIN`, near the peak or
  past it. It runs only on wheels the ABS modulates, from the estimated
  speed and the wheel's pressure, while the car brakes straight
  (``|a_y| <`` :data:`ABS_SEARCH_MAX_AY_M_S2`) and the measured deceleration
  exceeds :data:`ABS_SEARCH_MIN_DECEL_M_S2` (on ice and snow the peak slip is
  a few %, where the thresholds already are), and never beyond
  :data:`ABS_SLIP_MAX`. A wheel the ABS lets go for a moment (its pressure back
  at the demand, or held by the EBD) keeps its allowance while the car brakes
  straight, so its threshold does not fall back and dump it. Straight-line
  braking from 20 m/s, mean over 1-2 s: 0.913-1.012 of mu g on mu 0.1/0.5/0.9
  and every library surface, each of the four cars, dry cobblestones
  (Burckhardt's peak at slip 0.3-0.4) 0.913-0.953 (0.48-0.59 before the search;
  command and table: docs/simulator.md, validation).
* Traction control (on by default, for the same reason): an engine-torque
  factor in [0, 1] from a PI controller of the larger driven-wheel slip
  toward the middle of ``(tcs_slip_resume, tcs_slip_limit)`` (:func:`tcs_factor`).
  Its engine drag torque control (MSR) opens the throttle just enough to
  cancel engine braking while a driven wheel's slip is below
  ``-tcs_slip_limit`` (so engine braking cannot lock the driven wheels on ice).
  Traction control and drag-torque control act on the driven wheels of the
  layout (:class:`~.powertrain.DriveLayout`) with estimated slips.
* Vehicle-speed estimate (:func:`estimate_speed`; Kiencke & Nielsen 2005, on
  vehicle-speed estimation for ABS; Bosch Automotive Handbook 2014): each
  wheel speed is converted to a speed of the centre of gravity with the
  nominal rolling radius, the steering angle and the measured yaw rate, and
  the estimate is predicted with the accelerometer (``dv_x/dt = a_x + r v_y``,
  ``v_y`` from the sideslip estimate). While braking (or coasting) the fastest
  wheel is selected. If no wheel has brake pressure they roll freely and the
  estimate follows the fastest within a 1 g plausibility band; while every
  wheel is braked (ABS) a braked wheel only under-reads, so the estimate falls
  at most at the measured deceleration plus a small tolerance (it integrates
  ``ax``) and rises toward the fastest wheel at most 0.3 g faster than ``ax``
  says, which rejects a wheel's overshoot when it spins back up after a
  pressure dump. While driving, a two-wheel-drive car follows its fastest
  undriven wheel (1 g band while those are unbraked); an all-wheel-drive car
  selects the slowest wheel without brake pressure (a driven wheel only
  over-reads, a braked one under-reads), falling to it within the 1 g band and
  rising at most at the measured acceleration plus the tolerance, unless all
  four wheels agree within 2 % (then none spins and the 1 g band applies).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import _control_kernels as _ck
from ._fast import clip
from .vehicle import Brakes

FloatArray = npt.NDArray[np.float64]

MPA = 1.0e6  # Pa per MPa


def demand_pressures(brakes: Brakes, pedal: FloatArray, proportioning: bool = True) -> FloatArray:
    """Driver-demanded wheel-cylinder pressures (MPa), shape ``pedal.shape + (4,)``, wheel order L1 R1 L2 R2.

    With ``proportioning`` the rear pressure passes the mechanical
    proportioning valve (knee and slope); without it (EBD cars) every wheel
    gets the master pressure and :func:`ebd_hold` limits the rear.
    """
    p = clip(pedal, 0.0, 1.0) * brakes.max_pressure_MPa
    if not proportioning:
        return np.multiply.outer(p, np.ones(4))
    knee = brakes.rear_proportioning_knee_MPa
    p_rear = np.where(p > knee, knee + brakes.rear_proportioning_slope * (p - knee), p)
    return np.stack([p, p, p_rear, p_rear], axis=-1)


def ebd_hold(brakes: Brakes, target: FloatArray, current: FloatArray, slip: FloatArray) -> FloatArray:
    """Rear target pressures after electronic brake-force distribution (MPa, ``(n, 4)``).

    A rear wheel whose (estimated) slip is more negative than the front axle's
    mean slip by more than ``ebd_slip_margin`` keeps its present pressure
    (the inlet valve closes); otherwise its target is unchanged. Fronts are untouched.
    """
    front = 0.5 * (slip[:, 0] + slip[:, 1])
    rear_slip = slip[:, 2:]
    hold = rear_slip < (front - brakes.ebd_slip_margin)[:, None]
    out = target.copy()
    out[:, 2:] = np.where(hold, np.minimum(target[:, 2:], current[:, 2:]), target[:, 2:])
    return out


def abs_thresholds(brakes: Brakes, deceleration: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Release and reapply slip thresholds (``(n, 1)``) for the deceleration the road gives (m/s^2, >= 0).

    ``deceleration`` is the highest deceleration recently measured (the
    control unit's max-hold friction estimate times g, :func:`~.esc.friction_estimate`),
    so a pressure dump, which lowers the present deceleration, does not lower
    the thresholds with it.

    ``release = clip(s_min + (s_max - s_min) a / a_ref, s_min, s_max)`` with
    ``s_max = abs_release_slip``, ``s_min = abs_release_slip_min`` and
    ``a_ref = abs_reference_decel_m_s2``; the reapply threshold keeps the
    file's ratio ``abs_reapply_slip / abs_release_slip``.
    """
    lo, hi = brakes.abs_release_slip_min, brakes.abs_release_slip
    release = clip(lo + (hi - lo) * deceleration / brakes.abs_reference_decel_m_s2, lo, hi)
    reapply = release * (brakes.abs_reapply_slip / brakes.abs_release_slip)
    return release[:, None], reapply[:, None]


def abs_pressures(
    brakes: Brakes,
    demand: FloatArray,
    current: FloatArray,
    active: FloatArray,
    slip: FloatArray,
    speed: FloatArray,
    dt: float,
    release: FloatArray | float | None = None,
    reapply: FloatArray | float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Wheel-cylinder pressures (MPa) and ABS-active flags (0/1) after one step of ``dt``.

    Without ABS intervention the pressure follows the driver's demand through
    the hydraulic lag. Once a wheel's slip passes ``-release`` the ABS takes
    over that wheel: dump, hold or rebuild (module docstring) until the
    pressure is back at the demand or the car is slower than ``abs_min_speed``.
    ``release`` and ``reapply`` default to the file's fixed thresholds
    (:func:`abs_thresholds` gives the deceleration-dependent ones).
    """
    rel = brakes.abs_release_slip if release is None else release
    rea = brakes.abs_reapply_slip if reapply is None else reapply
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (demand, current, active, slip, speed,
                                                                               rel, rea)))
    d, cur, act, sl, sp, rl, ra = (np.ascontiguousarray(x).reshape(-1) for x in arrays)
    pressure, now_active = np.empty(d.shape), np.empty(d.shape)
    _ck.abs_pressures_flat(_abs_constants(brakes, dt), d, cur, act, sl, sp, rl, ra, dt, pressure, now_active)
    return pressure.reshape(arrays[0].shape), now_active.reshape(arrays[0].shape)


def _abs_constants(brakes: Brakes, dt: float) -> FloatArray:
    """The constants of :func:`~._control_kernels._abs_pressure` (the hydraulic lag of :func:`follow_pressure`)."""
    return np.array([follow_factor(brakes, dt), 1.0 if brakes.abs_enabled else 0.0, brakes.abs_min_speed_m_s,
                     brakes.abs_dump_rate_MPa_s, brakes.abs_apply_rate_MPa_s, ABS_PROBE_FRACTION])


def _wheel_columns(x: FloatArray | float, n: int) -> FloatArray:
    """A threshold as a contiguous float array (n, 1) or (n, 4) (the kernels broadcast a single column)."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 2 and a.shape[0] == n and a.shape[1] in (1, 4) and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.broadcast_to(a, (n, 4)))


def _wheels(x: FloatArray | float, n: int) -> FloatArray:
    """A float or an array broadcastable to (n, 4) as a contiguous (n, 4) float array (no copy if it is one)."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape == (n, 4) and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.broadcast_to(a, (n, 4)))


def abs_control(
    brakes: Brakes,
    demand: FloatArray,
    current: FloatArray,
    active: FloatArray,
    slip: FloatArray,
    speed: FloatArray,
    dt: float,
    release: FloatArray,
    reapply: FloatArray,
    search: tuple[FloatArray, FloatArray, FloatArray],
    deceleration: FloatArray,
    lateral_acceleration: FloatArray,
) -> tuple[FloatArray, FloatArray, tuple[FloatArray, FloatArray, FloatArray]]:
    """One step of the ABS with its peak search (module docstring): pressures, flags and the new search state.

    Parameters
    ----------
    demand, current, active, slip, speed, dt
        As :func:`abs_pressures` (``(n, 4)``; ``slip`` from the estimated speed).
    release, reapply : array (n, 1) or (n, 4)
        The deceleration-dependent thresholds (:func:`abs_thresholds`, the ESC's
        front-wheel limit included): the search adds its allowance to both.
    search : (allowance, trend, direction), arrays (n, 4)
        The peak search's state (:class:`~.dynamics.VehicleState` fields
        ``abs_slip_allowance``, ``abs_pressure_trend``, ``abs_search_direction``):
        the extra release slip, the low-passed rate of the wheel's pressure
        (MPa/s) and the direction (+1 more slip, -1 less).
    deceleration : array (n,)
        The max-hold of the measured deceleration (m/s^2, as :func:`abs_thresholds`):
        below :data:`ABS_SEARCH_MIN_DECEL_M_S2` (ice, snow, wet cobblestones) the
        search stays off.
    lateral_acceleration : array (n,)
        Measured ``a_y`` (m/s^2): beyond :data:`ABS_SEARCH_MAX_AY_M_S2` the
        search stops and its allowance is withdrawn (cornering).

    Returns
    -------
    pressure, active : arrays (n, 4)
        As :func:`abs_pressures`.
    search : tuple of arrays (n, 4)
        The state after this step; idle wheels hold (0, 0, +1), except that a wheel the ABS lets go for a
        moment keeps its allowance while the car brakes straight.
    """
    if not (brakes.abs_enabled and ABS_SEARCH_ENABLED):
        p, a = abs_pressures(brakes, demand, current, active, slip, speed, dt, release, reapply)
        return p, a, search
    n = np.shape(demand)[0]
    demand_, current_, active_, slip_, speed_ = (_wheels(x, n) for x in (demand, current, active, slip, speed))
    allowance, trend, direction = (_wheels(x, n) for x in search)
    pressure, now_active = np.empty((n, 4)), np.empty((n, 4))
    new_search = (np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 4)))
    searched = _ck.abs_control_2d(
        _abs_constants(brakes, dt),
        np.array([ABS_SEARCH_MAX_AY_M_S2, ABS_SEARCH_MIN_DECEL_M_S2, ABS_SLIP_MAX, ABS_SEARCH_NEAR_FRACTION,
                  ABS_SEARCH_UP_PER_S, ABS_SEARCH_DOWN_PER_S, ABS_SEARCH_TREND_TIME_S, ABS_SEARCH_MIN_GAIN,
                  ABS_SEARCH_MIN_PRESSURE_MPA]),
        demand_, current_, active_, slip_, speed_, _wheel_columns(release, n), _wheel_columns(reapply, n),
        allowance, trend, direction, _runs(deceleration, n), _runs(lateral_acceleration, n), dt,
        pressure, now_active, *new_search,
    )
    # idle (no wheel engaged, none was active, no allowance): the state is already (0, 0, +1)
    return pressure, now_active, new_search if searched else search


def _runs(x: FloatArray | float, n: int) -> FloatArray:
    """A float or an (n,) array as a contiguous (n,) float array (no copy if it is one)."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape == (n,) and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.broadcast_to(a, (n,)))


def follow_pressure(brakes: Brakes, current: FloatArray, target: FloatArray, dt: float) -> FloatArray:
    """First-order hydraulic lag toward ``target`` (exact discretisation)."""
    return current + follow_factor(brakes, dt) * (target - current)


def follow_factor(brakes: Brakes, dt: float) -> float:
    """``1 - exp(-dt / tau)`` of the hydraulic lag over a step ``dt`` (:func:`follow_pressure`)."""
    return float(1.0 - np.exp(-dt / brakes.pressure_time_constant_s))


def torque_capacity(brakes: Brakes, pressure: FloatArray) -> FloatArray:
    """Brake torque capacity per wheel (N m) from wheel-cylinder pressures (MPa), order L1 R1 L2 R2."""
    gains = np.array(
        [brakes.torque_gain_front_Nm_per_MPa, brakes.torque_gain_front_Nm_per_MPa,
         brakes.torque_gain_rear_Nm_per_MPa, brakes.torque_gain_rear_Nm_per_MPa]
    )
    return np.maximum(pressure, 0.0) * gains


ABS_PROBE_FRACTION = 0.1
"""Between the thresholds the ABS builds pressure slowly, at this fraction of ``abs_apply_rate_MPa_s``
(the stepped pressure build-up of production ABS, Bosch Automotive Handbook 2014: the wheel keeps probing
toward the friction peak instead of resting below it)."""

ABS_SEARCH_ENABLED = True
"""Switch of the peak search (off: the thresholds of :func:`abs_thresholds` alone, the controller before 2.1)."""
ABS_SLIP_MAX = 0.45
"""Upper bound of the release slip the peak search may reach (dry cobblestones peak at 0.3-0.4, Burckhardt)."""
ABS_SEARCH_UP_PER_S = 2.0
"""Relative rate (1/s, d ln(release)/dt) at which the search raises the release slip."""
ABS_SEARCH_DOWN_PER_S = 3.0
"""Relative rate (1/s) at which it lowers the release slip."""
ABS_SEARCH_TREND_TIME_S = 0.05
"""Time constant (s) of the low-pass of the wheel pressure's rate (averages the dump/build steps)."""
ABS_SEARCH_MIN_GAIN = 0.15
"""The search turns round where the braking force (the hovering wheel's pressure) grows by less than this
fraction of the relative slip increase (d ln P / d ln s < 0.15: near the peak, or past it; dry cobblestones'
flat peak, Burckhardt's curve with the tyre's Magic Formula fit, has gain 0.15 near slip 0.24, 0.98 of its peak, at 15 m/s)."""
ABS_SEARCH_MIN_PRESSURE_MPA = 0.2
"""Floor of the pressure in the search's gain test (MPa)."""
ABS_SEARCH_NEAR_FRACTION = 0.15
"""A wheel within this fraction below its release slip is at its threshold (the search moves only then)."""
ABS_SEARCH_MAX_AY_M_S2 = 2.0
"""Above this lateral acceleration the search stops and withdraws its allowance (cornering needs side force)."""
ABS_SEARCH_MIN_DECEL_M_S2 = 2.0
"""Below this deceleration (max-hold, m/s^2) the search stays off: on ice and snow the peak is at a few % slip."""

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
    factor, _ = _tcs(brakes, integral, driven_slip_max, 0.0)
    return factor


def tcs_integral(brakes: Brakes, integral: FloatArray, driven_slip_max: FloatArray, dt: float) -> FloatArray:
    """Integral state after one step: ``dI/dt = KI (s_target - s)``, limited to -5 /s and +2 /s, I in [0, 1]."""
    _, new_integral = _tcs(brakes, integral, driven_slip_max, dt)
    return new_integral


def tcs_constants(brakes: Brakes) -> FloatArray:
    """The constants of the traction-control kernels (``_control_kernels._tcs_factor``; built on each call, so
    a change of :data:`TCS_KP` or :data:`TCS_KI` takes effect)."""
    return np.array([1.0 if brakes.tcs_enabled else 0.0, tcs_target(brakes), TCS_KP, TCS_KI, brakes.tcs_slip_limit])


def _tcs(brakes: Brakes, integral: FloatArray, driven_slip_max: FloatArray, dt: float
         ) -> tuple[FloatArray, FloatArray]:
    """(:func:`tcs_factor`, :func:`tcs_integral`) of the broadcast shape, from ``_control_kernels.tcs_flat``."""
    i_a, s_a = np.broadcast_arrays(np.asarray(integral, dtype=np.float64), np.asarray(driven_slip_max, dtype=np.float64))
    factor, new_integral = np.empty(i_a.shape), np.empty(i_a.shape)
    _ck.tcs_flat(tcs_constants(brakes), np.ascontiguousarray(i_a).reshape(-1), np.ascontiguousarray(s_a).reshape(-1),
                 dt, factor.reshape(-1), new_integral.reshape(-1))
    return factor, new_integral



def estimate_speed(
    brakes: Brakes,
    previous: FloatArray,
    wheel_speeds: FloatArray,
    ax: FloatArray,
    braking: npt.NDArray[np.bool_],
    undriven: slice,
    unbraked: npt.NDArray[np.bool_],
    dt: float,
) -> FloatArray:
    """Vehicle-speed estimate (m/s) after one step (module docstring).

    Parameters
    ----------
    previous : array (n,)
        Last estimate.
    wheel_speeds : array (n, 4)
        Each wheel's speed converted to the centre of gravity's forward speed (m/s).
    ax : array (n,)
        Rate of change of the forward speed from the accelerometer (m/s^2,
        slope-compensated; ``a_x + r v_y`` with the estimated lateral speed).
    braking : bool array (n,)
        Brake pedal pressed or no drive torque asked for.
    undriven : slice
        The undriven wheels' columns (empty for all-wheel drive).
    unbraked : bool array (n, 4)
        Wheels without brake pressure and not under ABS control (the last
        step's pressure below :data:`FREE_PRESSURE_MPA`). When every candidate wheel is unbraked (and
        undriven, or not driven now) the wheels roll freely and the estimate
        follows them within the 1 g plausibility band; only when every wheel
        is braked (ABS) does it integrate ``ax`` with the tight tolerance.
        This also pulls a drifted estimate back once the ABS has released
        every wheel.
    """
    n = len(previous)
    out = np.empty(n)
    _ck.estimate_speed_rows(
        estimate_constants(brakes), _runs(previous, n), _wheels(wheel_speeds, n), _runs(ax, n),
        np.ascontiguousarray(np.broadcast_to(braking, (n,)), dtype=np.bool_), undriven.start or 0,
        undriven.stop or 0, np.ascontiguousarray(np.broadcast_to(unbraked, (n, 4)), dtype=np.bool_), dt, out,
    )
    return out


def estimate_constants(brakes: Brakes) -> FloatArray:
    """The constants of :func:`estimate_speed`'s kernel (:func:`~._control_kernels.wheel_slips` adds two)."""
    return np.array([brakes.speed_estimate_accel_tolerance_m_s2, PLAUSIBLE_FREE, PLAUSIBLE_RISE, AGREE_FRACTION,
                     AGREE_MIN_M_S])


AGREE_FRACTION = 0.02
AGREE_MIN_M_S = 0.3
"""All-wheel drive: wheels within ``AGREE_FRACTION`` of the speed plus ``AGREE_MIN_M_S`` of each other are not spinning."""

FREE_PRESSURE_MPA = 0.05
"""A wheel with less brake pressure than this (and no drive torque) rolls freely for the speed estimate."""
BIG_RATE = 1.0e3  # m/s^2: "at once" for a one-sided band
PLAUSIBLE_FREE = 9.80665  # m/s^2: a free-rolling wheel's speed may differ from ax by at most 1 g
PLAUSIBLE_RISE = 0.3 * 9.80665  # m/s^2: while braking the estimate rises to the fastest wheel at most this fast
# above ax (a wheel spinning back up after a pressure dump overshoots the road speed for a few ms)
