"""The ten driving maneuvers of Appendix A and three plain driving ones, as driver programs and paths.

Every maneuver becomes a :class:`ManeuverPlan`: the run's duration, initial
speed, either a path for the closed-loop path follower or an open-loop
steering-wheel program, and either a target speed for the speed controller or
open-loop throttle and brake programs (all sampled on the driver's time grid).

The car starts at the origin heading along +x. Geometry and timing (the
thesis's figures are lost, so these are this project's choices; every number
below is a keyword argument of the maneuver's builder, see
:data:`MANEUVER_OPTIONS`):

``double_lane_change``
    ISO 3888-1 layout: straight lead-in, a 40 m transition to a lane offset of
    3.5 m to the left, 25 m in that lane, a 40 m transition back, then
    straight. Transitions are half-cosines (curvature continuous except at
    their ends). Closed-loop path following at the target speed.
``side_drift``
    A single lane change out and immediately back (Fig. A.6): 30 m out to
    3.5 m, 30 m back, no hold. Closed loop.
``s_turn_clothoids``
    Two clothoid turns in an S (Fig. A.4): curvature linear in arc length
    from 0 to +k_max (length Lc), to -k_max (2 Lc) and back to 0 (Lc), so the
    path is G2-continuous. The road is one fixed geometry driven at every
    target speed, as a test track's S-curve is: minimum radius 300 m
    (``k_max = 1/300``) and clothoid length Lc = 120 m, so the lateral
    acceleration asked for grows with v^2 (0.32 g at 110 km/h, 1.27 g at
    220 km/h) and the wet road saturates from about 140 km/h, the dry one from
    about 185 km/h - "measurements became more distinct between different road
    surfaces at higher speeds" (Sec. 5.2). Closed loop.
``brake_in_turn``
    Lead-in, a clothoid entry (1.5 s x v) into a constant-radius left turn
    designed for 0.3 g at the target speed; 1 s after entering the arc the
    throttle is released and the brake pedal ramps to 0.25 in 0.5 s and is
    held until the end while the path follower keeps steering (Fig. A.9).
``sine_sweep_steer``
    Open-loop steering from t = 1 s: a sine whose frequency rises linearly
    from 0.2 to 1.0 Hz while its amplitude falls linearly from 90 deg to 36
    deg (Fig. A.2), ending 1 s before the run ends. Speed control.
``rollover_steer``
    NHTSA fishhook-like (Fig. A.3): from t = 1 s steer left to 180 deg at
    720 deg/s, hold 0.5 s, steer right to -180 deg at 720 deg/s and hold to
    the end. Speed control.
``increasing_steer``
    Straight for 2 s, then the steering wheel turns left at 20 deg/s until the
    steering lock (Fig. A.7). Speed control (the constant-speed ramp steer of
    SAE J266).
``straight``
    From rest, no steering input; the speed controller accelerates to the
    target speed (at most 3 m/s^2 demanded) and holds it (Fig. A.5).
``increasing_speed``
    From rest, no steering: throttle 0 until 0.5 s, then rising linearly to
    full throttle at 12.5 s and held (Fig. A.8).
``accelerate_and_brake``
    From rest, no steering: throttle rising linearly from 0 at 0.5 s to 0.8
    at 10.5 s, held until 15 s, released; the brake pedal ramps to 0.4 in
    0.5 s from 15 s and is held until the end (Figs. A.10, A.11).

Plain driving (:data:`~roadsurface.data.catalog.PLAIN_DRIVING`, not part of
Appendix A and of none of the thesis's per-maneuver tables): ordinary driving
for runs whose road changes under the car. ``mu`` below is the lowest friction
on the run's road (a driver who knows the road is slippery asks less of it).

``constant_speed``
    Starts at the target speed; no steering input, the speed controller holds
    the speed.
``gentle_curves``
    Closed-loop path following at the target speed along alternating left and
    right arcs: after a straight lead-in of ``lead_in_s`` x v, the curvature
    ramps linearly (clothoids of ``clothoid_s`` x v) between arcs of
    ``arc_s`` x v metres and curvature +-k, ``k = a / v^2`` with
    ``a = min(lateral_accel_g, max_friction_use * mu) g`` (0.15 g; on ice
    ``0.5 mu g``). The first arc is shortened so the heading swings
    symmetrically about +x and the path keeps going along +x.
``random_inputs``
    An ordinary driver's small random steering and speed changes, seeded by
    ``seed`` (a catalog row's seed): the path follower drives along a lateral
    offset ``y(x)``, the sum of four sines of random wavelength (8-25 s of
    driving at the target speed), phase and amplitude after a lead-in of
    ``lead_in_s`` x v, scaled so that the path's largest curvature gives
    ``min(lateral_accel_g, max_friction_use * mu) g`` (0.1 g) at the highest
    target speed; the target speed steps every 4-12 s (uniform, mean
    ``speed_change_s`` = 8 s) to a new value within +-``speed_change_fraction``
    (10 %) of the row's speed, ramped at ``min(speed_change_accel_m_s2,
    0.25 mu g)`` (0.5 m/s^2).

Durations. A catalog row with ``duration_s`` gets exactly that; otherwise
(:func:`default_duration`) the run lasts long enough to complete the
maneuver: path maneuvers until 4 s after the last curved section, the sine
sweep 30 s, rollover steer 10 s, increasing steer until 5 s after reaching
the lock, straight until 10 s after the target speed could be reached at
1.5 m/s^2 (0.4 mu g on slippery roads), increasing speed 20 s, accelerate
and brake 30 s, brake in turn until 3 s after the car could stop at 0.8 mu g
or 3.5 m/s^2, whichever is smaller; constant speed 30 s, gentle curves and
random inputs 60 s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..data.catalog import ALL_MANEUVERS
from .vehicle import DEG_TO_RAD, G

FloatArray = npt.NDArray[np.float64]

PATH_STEP_M = 0.5  # spacing of path samples (m)
SPEEDLESS = frozenset({"increasing_speed", "accelerate_and_brake"})
FROM_REST = frozenset({"straight", "increasing_speed", "accelerate_and_brake"})


@dataclass(frozen=True)
class Path:
    """A reference path sampled every :data:`PATH_STEP_M` metres of arc length."""

    x: FloatArray  # m
    y: FloatArray  # m
    heading: FloatArray  # rad
    curvature: FloatArray  # 1/m

    @property
    def length_m(self) -> float:
        """Arc length covered by the samples."""
        return (len(self.x) - 1) * PATH_STEP_M

    def lateral_offset(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Signed distance (m, positive to the left of the path) of points from the path."""
        px, py, ph = self.x, self.y, self.heading
        out = np.empty(np.shape(x))
        for i, (xi, yi) in enumerate(zip(np.ravel(x), np.ravel(y), strict=True)):
            j = int(np.argmin((px - xi) ** 2 + (py - yi) ** 2))
            out.flat[i] = -(xi - px[j]) * math.sin(ph[j]) + (yi - py[j]) * math.cos(ph[j])
        return out


def path_from_curvature(kappa: Callable[[FloatArray], FloatArray], length_m: float) -> Path:
    """Integrate ``heading' = kappa(s)``, ``x' = cos(heading)``, ``y' = sin(heading)`` (trapezoidal)."""
    s = np.arange(0.0, length_m + PATH_STEP_M, PATH_STEP_M)
    k = kappa(s)
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * PATH_STEP_M)])
    c, sn = np.cos(heading), np.sin(heading)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * PATH_STEP_M)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (sn[1:] + sn[:-1]) * PATH_STEP_M)])
    return Path(x, y, heading, k)


def path_from_offset(offset: Callable[[FloatArray], FloatArray], length_m: float) -> Path:
    """A path ``y = offset(x)`` resampled to equal arc-length steps, with heading and curvature."""
    xs = np.linspace(0.0, length_m, int(length_m / 0.05) + 1)
    ys = offset(xs)
    dy = np.gradient(ys, xs)
    d2y = np.gradient(dy, xs)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(ys)))])
    s = np.arange(0.0, arc[-1], PATH_STEP_M)
    x = np.interp(s, arc, xs)
    y = np.interp(s, arc, ys)
    heading = np.arctan(np.interp(s, arc, dy))
    curvature = np.interp(s, arc, d2y / (1.0 + dy * dy) ** 1.5)
    return Path(x, y, heading, curvature)


def _cosine_step(x: FloatArray, start: float, length: float, height: float) -> FloatArray:
    xi = np.clip((x - start) / length, 0.0, 1.0)
    return height * 0.5 * (1.0 - np.cos(math.pi * xi))


@dataclass
class ManeuverPlan:
    """What the driver does in one run; time programs are sampled every ``dt`` seconds.

    ``steer_program`` (rad, steering-wheel angle) is used when ``path`` is None.
    ``pedal_open_loop[k]`` selects the open-loop ``throttle``/``brake``
    programs at step k; otherwise the speed controller tracks ``speed_target``.
    """

    maneuver: str
    duration_s: float
    initial_speed_m_s: float
    dt: float
    path: Path | None
    steer_program: FloatArray
    speed_target: FloatArray
    pedal_open_loop: npt.NDArray[np.bool_]
    throttle: FloatArray
    brake: FloatArray
    max_accel_demand: float = 3.0
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def closed_loop_steering(self) -> bool:
        """Whether the path follower steers."""
        return self.path is not None


def _grid(duration_s: float, dt: float) -> FloatArray:
    return np.arange(int(math.ceil(duration_s / dt)) + 2, dtype=np.float64) * dt


def _lead_in(v: float) -> float:
    return max(20.0, 1.0 * v)


def _lane_change_path(v: float, stages: list[tuple[float, float]], run_out: float) -> tuple[Path, float]:
    """Path through successive (transition length, lateral step) stages; returns it and the end of the last stage."""
    x0 = _lead_in(v)
    marks: list[tuple[float, float, float]] = []
    x = x0
    for length, step in stages:
        if length > 0 and step != 0:
            marks.append((x, length, step))
        x += length
    end = x

    def offset(xs: FloatArray) -> FloatArray:
        y = np.zeros_like(xs)
        for start, length, step in marks:
            y = y + _cosine_step(xs, start, length, step)
        return y

    return path_from_offset(offset, end + run_out), end


def _speed_for(v: float | None, name: str) -> float:
    if v is None or not v > 0:
        raise ValueError(f"maneuver {name!r} needs a target speed > 0")
    return float(v)


def _closed_loop_duration(end_m: float, v: float) -> float:
    return max(8.0, end_m / v + 4.0)


def plan_maneuver(
    maneuver: str,
    target_speed_m_s: float | None,
    mu: float,
    duration_s: float | None = None,
    dt: float = 0.01,
    **options: Any,
) -> ManeuverPlan:
    """Build the :class:`ManeuverPlan` of ``maneuver`` (one of :data:`ALL_MANEUVERS`).

    Parameters
    ----------
    maneuver : str
        Maneuver name.
    target_speed_m_s : float or None
        Target speed; None for the speedless maneuvers.
    mu : float
        Road friction; the lowest on the road when it changes (used to choose
        durations of training runs, and the plain driving maneuvers' lateral
        acceleration and speed-change rate).
    duration_s : float, optional
        Run duration; None chooses one that completes the maneuver.
    dt : float
        Driver program sample period (s).
    **options
        Geometry/timing overrides; see :data:`MANEUVER_OPTIONS`.

    Returns
    -------
    ManeuverPlan

    Example
    -------
    >>> plan_maneuver("gentle_curves", 25.0, 0.9, 20.0).closed_loop_steering
    True
    """
    if maneuver not in ALL_MANEUVERS:
        raise ValueError(f"unknown maneuver {maneuver!r}; expected one of {', '.join(ALL_MANEUVERS)}")
    allowed = MANEUVER_OPTIONS[maneuver]
    unknown = set(options) - set(allowed)
    if unknown:
        raise ValueError(
            f"maneuver {maneuver!r} has no option(s) {', '.join(sorted(unknown))}; "
            f"it takes {', '.join(sorted(allowed)) or 'none'}"
        )
    opt = {**allowed, **options}
    builder = _BUILDERS[maneuver]
    return builder(target_speed_m_s, mu, duration_s, dt, opt)


def _base(maneuver: str, duration: float, v0: float, dt: float, path: Path | None, opt: dict[str, Any]) -> ManeuverPlan:
    t = _grid(duration, dt)
    z = np.zeros_like(t)
    return ManeuverPlan(
        maneuver=maneuver, duration_s=duration, initial_speed_m_s=v0, dt=dt, path=path,
        steer_program=z.copy(), speed_target=np.full_like(t, v0), pedal_open_loop=np.zeros(t.shape, bool),
        throttle=z.copy(), brake=z.copy(), options=dict(opt),
    )


def _double_lane_change(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "double_lane_change")
    path, end = _lane_change_path(
        v, [(o["transition_out_m"], o["offset_m"]), (o["hold_m"], 0.0), (o["transition_back_m"], -o["offset_m"])],
        run_out=max(200.0, v * 60.0),
    )
    d = duration if duration is not None else _closed_loop_duration(end, v)
    return _base("double_lane_change", d, v, dt, _extend(path, v, d), o)


def _side_drift(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "side_drift")
    path, end = _lane_change_path(
        v, [(o["transition_out_m"], o["offset_m"]), (o["transition_back_m"], -o["offset_m"])],
        run_out=max(200.0, v * 60.0),
    )
    d = duration if duration is not None else _closed_loop_duration(end, v)
    return _base("side_drift", d, v, dt, _extend(path, v, d), o)


def _extend(path: Path, v: float, duration: float) -> Path:
    """Make sure the path reaches beyond where the car can get in ``duration`` plus preview."""
    need = v * 1.3 * duration + 100.0
    if path.length_m >= need:
        return path
    n_more = int((need - path.length_m) / PATH_STEP_M) + 1
    h = path.heading[-1]
    s = np.arange(1, n_more + 1) * PATH_STEP_M
    return Path(
        np.concatenate([path.x, path.x[-1] + s * math.cos(h)]),
        np.concatenate([path.y, path.y[-1] + s * math.sin(h)]),
        np.concatenate([path.heading, np.full(n_more, h)]),
        np.concatenate([path.curvature, np.zeros(n_more)]),
    )


def _s_turn(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "s_turn_clothoids")
    k_max = 1.0 / o["min_radius_m"]
    lc = o["clothoid_length_m"]
    s0 = _lead_in(v)

    def kappa(s: FloatArray) -> FloatArray:
        u = s - s0
        return np.interp(u, [0.0, lc, 3.0 * lc, 4.0 * lc], [0.0, k_max, -k_max, 0.0], left=0.0, right=0.0)

    end = s0 + 4.0 * lc
    d = duration if duration is not None else _closed_loop_duration(end, v)
    path = path_from_curvature(kappa, max(end + 200.0, v * 1.3 * d + 100.0))
    return _base("s_turn_clothoids", d, v, dt, path, o)


def _brake_in_turn(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "brake_in_turn")
    k_arc = o["design_lateral_accel_g"] * G / (v * v)
    lc = max(20.0, 1.5 * v)
    s0 = _lead_in(v)

    def kappa(s: FloatArray) -> FloatArray:
        return np.interp(s - s0, [0.0, lc], [0.0, k_arc], left=0.0, right=k_arc)

    t_brake = (s0 + lc) / v + o["brake_delay_s"]
    decel = min(3.5, 0.8 * mu * G)
    d = duration if duration is not None else t_brake + v / decel + 3.0
    path = path_from_curvature(kappa, v * 1.3 * d + 100.0)
    plan = _base("brake_in_turn", d, v, dt, path, o)
    t = _grid(d, dt)
    braking = t >= t_brake
    plan.pedal_open_loop = braking
    plan.brake = np.clip((t - t_brake) / o["brake_ramp_s"], 0.0, 1.0) * o["brake_pedal"] * braking
    return plan


def _sine_sweep(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "sine_sweep_steer")
    d = duration if duration is not None else 30.0
    plan = _base("sine_sweep_steer", d, v, dt, None, o)
    t = _grid(d, dt)
    t0 = o["start_s"]
    span = max(d - t0 - 1.0, 1.0)
    tau = np.clip(t - t0, 0.0, span)
    f0, f1 = o["start_frequency_hz"], o["end_frequency_hz"]
    phase = 2.0 * math.pi * (f0 * tau + 0.5 * (f1 - f0) * tau * tau / span)
    a0 = o["amplitude_deg"] * DEG_TO_RAD
    amp = a0 * (1.0 - (1.0 - o["end_amplitude_fraction"]) * tau / span)
    active = (t >= t0) & (t <= t0 + span)
    plan.steer_program = np.where(active, amp * np.sin(phase), 0.0)
    return plan


def _ramp_to(t: FloatArray, t0: float, rate: float, target: float, start: float = 0.0) -> FloatArray:
    """Value ramping from ``start`` at ``t0`` toward ``target`` at ``rate`` (per s)."""
    return start + np.sign(target - start) * np.minimum(np.clip(t - t0, 0.0, None) * rate, abs(target - start))


def _rollover(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "rollover_steer")
    d = duration if duration is not None else 10.0
    plan = _base("rollover_steer", d, v, dt, None, o)
    t = _grid(d, dt)
    a = o["amplitude_deg"] * DEG_TO_RAD
    rate = o["rate_deg_s"] * DEG_TO_RAD
    t0 = o["start_s"]
    t_left = t0 + a / rate
    t1 = t_left + o["hold_s"]
    left = _ramp_to(t, t0, rate, a)
    right = _ramp_to(t, t1, rate, -a, start=a)
    plan.steer_program = np.where(t < t1, left, right)
    return plan


def _increasing_steer(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "increasing_steer")
    rate = o["rate_deg_s"] * DEG_TO_RAD
    lock = o["max_angle_deg"] * DEG_TO_RAD
    d = duration if duration is not None else o["start_s"] + lock / rate + 5.0
    plan = _base("increasing_steer", d, v, dt, None, o)
    t = _grid(d, dt)
    plan.steer_program = _ramp_to(t, o["start_s"], rate, lock)
    return plan


def _straight(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "straight")
    accel = min(1.5, 0.4 * mu * G)
    d = duration if duration is not None else v / accel + 10.0
    plan = _base("straight", d, 0.0, dt, None, o)
    plan.speed_target[:] = v
    plan.max_accel_demand = o["max_accel_demand_m_s2"]
    return plan


def _pedal_program(maneuver: str, duration: float, dt: float, o: dict[str, Any]) -> tuple[ManeuverPlan, FloatArray]:
    """A plan from rest, no steering, whose pedals follow a program; and its time grid."""
    plan = _base(maneuver, duration, 0.0, dt, None, o)
    plan.pedal_open_loop[:] = True
    return plan, _grid(duration, dt)


def _increasing_speed(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    plan, t = _pedal_program("increasing_speed", duration if duration is not None else 20.0, dt, o)
    plan.throttle = np.clip((t - o["start_s"]) / o["ramp_s"], 0.0, 1.0)
    return plan


def _accelerate_and_brake(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    plan, t = _pedal_program("accelerate_and_brake", duration if duration is not None else 30.0, dt, o)
    t0, tr, tb = o["start_s"], o["throttle_ramp_s"], o["brake_start_s"]
    thr = np.clip((t - t0) / tr, 0.0, 1.0) * o["max_throttle"]
    plan.throttle = np.where(t < tb, thr, 0.0)
    plan.brake = np.clip((t - tb) / o["brake_ramp_s"], 0.0, 1.0) * o["brake_pedal"]
    return plan


def _plain_accel(o: dict[str, Any], mu: float) -> float:
    """Design lateral acceleration (m/s^2) of a plain driving maneuver on a road of lowest friction ``mu``."""
    return float(min(o["lateral_accel_g"], o["max_friction_use"] * mu) * G)


def _constant_speed(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "constant_speed")
    return _base("constant_speed", duration if duration is not None else 30.0, v, dt, None, o)


def gentle_curves_curvature(v: float, mu: float, **options: Any) -> Callable[[FloatArray], FloatArray]:
    """Curvature (1/m) of the ``gentle_curves`` path as a function of arc length (m).

    Parameters
    ----------
    v : float
        Target speed (m/s).
    mu : float
        Lowest road friction.
    **options
        Overrides of ``MANEUVER_OPTIONS["gentle_curves"]``.

    Returns
    -------
    callable
        ``kappa(s)`` for arrays of arc length ``s``.

    Example
    -------
    >>> k = gentle_curves_curvature(25.0, 0.9)
    >>> round(float(k(np.array([90.0]))[0]) * 25.0**2 / 9.80665, 3)  # 0.15 g in the first arc
    0.15
    """
    o = {**MANEUVER_OPTIONS["gentle_curves"], **options}
    k = _plain_accel(o, mu) / (v * v)
    lc, la, s0 = o["clothoid_s"] * v, o["arc_s"] * v, o["lead_in_s"] * v
    if la < lc:
        raise ValueError(f"gentle_curves: arc_s ({o['arc_s']}) must be at least clothoid_s ({o['clothoid_s']})")
    h = 0.5 * (la - lc)  # first arc: heading swing H/2
    period = 4.0 * lc + 2.0 * la
    first = lc + h + lc  # ramp up, short hold, ramp down to 0 (a zero crossing)
    # one period of the trapezoid wave, starting at a falling zero crossing
    knots = np.array([0.0, lc, lc + la, 3.0 * lc + la, 3.0 * lc + 2.0 * la, period])
    vals = np.array([0.0, -1.0, -1.0, 1.0, 1.0, 0.0])

    def kappa(s: FloatArray) -> FloatArray:
        u = np.asarray(s, dtype=np.float64) - s0
        head = np.interp(u, [0.0, lc, lc + h, first], [0.0, 1.0, 1.0, 0.0])
        wave = np.interp(np.mod(u - first, period), knots, vals)
        return k * np.where(u < 0.0, 0.0, np.where(u < first, head, wave))

    return kappa


def _gentle_curves(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "gentle_curves")
    d = duration if duration is not None else 60.0
    kappa = gentle_curves_curvature(v, mu, **o)
    path = path_from_curvature(kappa, v * 1.3 * d + 100.0)
    return _base("gentle_curves", d, v, dt, path, o)


def _random_inputs(v: float | None, mu: float, duration: float | None, dt: float, o: dict[str, Any]) -> ManeuverPlan:
    v = _speed_for(v, "random_inputs")
    d = duration if duration is not None else 60.0
    rng = np.random.default_rng(int(o["seed"]))
    frac = float(o["speed_change_fraction"])
    v_max = v * (1.0 + frac)
    # lateral offset: four sines with random wavelengths (8-25 s of driving), phases and weights
    wavelengths = rng.uniform(8.0, 25.0, 4) * v
    phases = rng.uniform(0.0, 2.0 * math.pi, 4)
    weights = rng.uniform(0.3, 1.0, 4)
    s0 = o["lead_in_s"] * v
    ramp = 2.0 * v
    length = v_max * 1.3 * d + 100.0
    xs = np.linspace(0.0, length, int(length / 0.05) + 1)

    def raw(x: FloatArray) -> FloatArray:
        u = np.clip((x - s0) / ramp, 0.0, 1.0)
        window = 0.5 * (1.0 - np.cos(math.pi * u))
        return window * (weights[None, :] * np.sin(2.0 * math.pi * x[:, None] / wavelengths + phases)).sum(axis=1)

    # curvature ~ y'' for small slopes: scale the offset so the largest |y''| gives the design acceleration
    y_raw = raw(xs)
    curv = np.abs(np.gradient(np.gradient(y_raw, xs), xs))
    k_max = _plain_accel(o, mu) / (v_max * v_max)
    peak = float(curv[xs > s0].max()) if (xs > s0).any() else 0.0
    scale = k_max / peak if peak > 0 else 0.0
    path = path_from_offset(lambda x: scale * raw(x), length)
    plan = _base("random_inputs", d, v, dt, path, o)
    # speed target: a new value every 4-12 s, ramped at a gentle rate
    t = _grid(d, dt)
    rate = min(float(o["speed_change_accel_m_s2"]), 0.25 * mu * G)
    mean_gap = float(o["speed_change_s"])
    t_next = o["lead_in_s"] + rng.uniform(0.5, 1.5) * mean_gap
    current = v
    times, values = [0.0], [v]
    while t_next < d:
        goal = v * (1.0 + frac * rng.uniform(-1.0, 1.0))
        t_end = t_next + abs(goal - current) / rate
        times += [t_next, t_end]
        values += [current, goal]
        current = goal
        t_next = t_end + rng.uniform(0.5, 1.5) * mean_gap
    plan.speed_target = np.interp(t, times, values)
    return plan


MANEUVER_OPTIONS: dict[str, dict[str, Any]] = {
    "double_lane_change": {"offset_m": 3.5, "transition_out_m": 40.0, "hold_m": 25.0, "transition_back_m": 40.0},
    "side_drift": {"offset_m": 3.5, "transition_out_m": 30.0, "transition_back_m": 30.0},
    "s_turn_clothoids": {"min_radius_m": 300.0, "clothoid_length_m": 120.0},
    "brake_in_turn": {"design_lateral_accel_g": 0.3, "brake_delay_s": 1.0, "brake_pedal": 0.25, "brake_ramp_s": 0.5},
    "sine_sweep_steer": {"start_s": 1.0, "amplitude_deg": 90.0, "end_amplitude_fraction": 0.4,
                         "start_frequency_hz": 0.2, "end_frequency_hz": 1.0},
    "rollover_steer": {"start_s": 1.0, "amplitude_deg": 180.0, "rate_deg_s": 720.0, "hold_s": 0.5},
    "increasing_steer": {"start_s": 2.0, "rate_deg_s": 20.0, "max_angle_deg": 540.0},
    "straight": {"max_accel_demand_m_s2": 3.0},
    "increasing_speed": {"start_s": 0.5, "ramp_s": 12.0},
    "accelerate_and_brake": {"start_s": 0.5, "throttle_ramp_s": 10.0, "max_throttle": 0.8,
                             "brake_start_s": 15.0, "brake_ramp_s": 0.5, "brake_pedal": 0.4},
    "constant_speed": {},
    "gentle_curves": {"lateral_accel_g": 0.15, "max_friction_use": 0.5, "lead_in_s": 1.0, "clothoid_s": 1.5,
                      "arc_s": 4.0},
    "random_inputs": {"seed": 0, "lateral_accel_g": 0.1, "max_friction_use": 0.5, "lead_in_s": 2.0,
                      "speed_change_fraction": 0.1, "speed_change_s": 8.0, "speed_change_accel_m_s2": 0.5},
}
"""Each maneuver's options and their defaults."""

_BUILDERS: dict[str, Callable[[float | None, float, float | None, float, dict[str, Any]], ManeuverPlan]] = {
    "double_lane_change": _double_lane_change,
    "side_drift": _side_drift,
    "s_turn_clothoids": _s_turn,
    "brake_in_turn": _brake_in_turn,
    "sine_sweep_steer": _sine_sweep,
    "rollover_steer": _rollover,
    "increasing_steer": _increasing_steer,
    "straight": _straight,
    "increasing_speed": _increasing_speed,
    "accelerate_and_brake": _accelerate_and_brake,
    "constant_speed": _constant_speed,
    "gentle_curves": _gentle_curves,
    "random_inputs": _random_inputs,
}


def default_duration(maneuver: str, target_speed_m_s: float | None, mu: float, **options: Any) -> float:
    """Duration (s) a training run of ``maneuver`` lasts when the catalog gives none."""
    return plan_maneuver(maneuver, target_speed_m_s, mu, None, **options).duration_s
