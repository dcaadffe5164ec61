"""The ``transitions`` catalog: the road's surface changes while the car drives every maneuver.

:func:`transitions_catalog` builds it deterministically (no random state
outside a fixed generator); the package ships its output as
``roadsurface/data/reference/transitions_catalog.csv`` and a test checks the
two agree. Regenerate after changing this module::

    python -m roadsurface.simulator.transitions --force

Design
------
* Surface pairs: all six ordered pairs of ice, wet and dry (:data:`PAIRS`).
  A row's base ``mu`` is the first surface, a patch along the distance
  travelled the second; every third row (by maneuver and pair) changes
  back (A -> B -> A: one patch with a finite end).
* Friction: uniform in :data:`MU_RANGES` (ice 0.08-0.2, wet 0.45-0.6, dry
  0.8-1.0), inside Table 5.8's classes (boundaries 0.4 and 0.7) with a margin.
* Maneuvers: the ten of Appendix A and the three plain driving ones
  (:data:`~roadsurface.data.catalog.ALL_MANEUVERS`).
* Splits: ``train`` has every (maneuver, pair) once (78 runs); ``val`` two
  pairs per maneuver (26) and ``test`` the other four (52), so val and test
  together have every pair of every maneuver too (50/17/33 %). Seeds are disjoint
  (train 21000+, val 22000+, test 23000+); friction, speed and the place of
  the change are drawn separately for every row.
* Where the change happens (:func:`change_window`, ``_times``): where the
  maneuver excites the tyres, as a time of the plan converted to distance
  with the target speed or, for maneuvers whose speed changes, a point-mass
  estimate of the car (``_speed_profile``, fitted to simulated runs); the
  estimates err on the short side, so a change comes no later than planned.

  ==========================  ===========================  =======================
  maneuver                    change (s)                   A -> B -> A: back (s)
  ==========================  ===========================  =======================
  double lane change, side    curved part of the path      first in its first 40 %,
  drift, S-turn               (within 25 s)                back in its last 40 %
  brake in turn               arc .. 1 s into braking      in the arc, back 0.2-0.8
                                                           s into braking
  rollover steer              1.2-3.0 (the steering)       5-7 s later
  sine sweep, plain driving   10-20                        10-13, back 10 s later
  increasing steer            8-16                         8-10, back 8 s later
  straight                    30-80 % of the acceleration  10 s later
                              time (at most 10-20 s)
  increasing speed            5-12 (throttle ramp)         5-7 s later
  accelerate and brake        6-13 or, every other row,    6-10, back at 15.5-16.5
                              15.5-16.5 (braking)
  ==========================  ===========================  =======================
* Speeds: such that the maneuver can be driven on the lower-friction surface
  of the pair. Path maneuvers with a fixed geometry (double lane change, side
  drift, S-turn): 60-95 % of ``sqrt(0.8 mu g / k_max)`` with ``k_max`` the
  path's largest curvature, at least 20 km/h; the rest from
  :data:`SPEEDS_KMH` by the lower surface. Simulated once, every run completes
  (see ``docs/simulator.md`` for the measured figures).
* Durations: :data:`MIN_AFTER_S` (10 s) after the last change, plus a
  1 s margin (:data:`AFTER_MARGIN_S`); rollover
  steer, increasing speed and the sine sweep at least their own duration (the
  sweep's span follows the duration), brake in turn and accelerate and brake
  until they are at rest (at most 10 s past their own).
"""

from __future__ import annotations

import csv
import functools
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.catalog import (
    ALL_MANEUVERS,
    SPEEDLESS_MANEUVERS,
    TRANSITIONS_FILE,
    Catalog,
    format_patches,
)
from ..data.channels import KMH_TO_M_S
from ._shipped import generator_main, shipped_catalog_path
from .maneuvers import PATH_STEP_M, ManeuverPlan, plan_maneuver
from .vehicle import G

SURFACES: tuple[str, ...] = ("ice", "wet", "dry")
PAIRS: tuple[tuple[str, str], ...] = (
    ("ice", "wet"), ("wet", "ice"), ("ice", "dry"), ("dry", "ice"), ("wet", "dry"), ("dry", "wet"),
)
"""The six ordered surface pairs (before, after)."""

MU_RANGES: dict[str, tuple[float, float]] = {"ice": (0.08, 0.2), "wet": (0.45, 0.6), "dry": (0.8, 1.0)}
"""Friction drawn uniformly in these ranges (Table 5.8: ice < 0.4 <= wet < 0.7 <= dry)."""

SPEEDS_KMH: dict[str, dict[str, tuple[int, int]]] = {
    "brake_in_turn": {"ice": (30, 45), "wet": (45, 70)},
    "sine_sweep_steer": {"ice": (25, 40), "wet": (45, 70)},
    "rollover_steer": {"ice": (15, 25), "wet": (35, 55)},
    "increasing_steer": {"ice": (25, 40), "wet": (45, 70)},
    "straight": {"ice": (40, 80), "wet": (60, 120)},
    "constant_speed": {"ice": (40, 80), "wet": (60, 120)},
    "gentle_curves": {"ice": (40, 70), "wet": (60, 110)},
    "random_inputs": {"ice": (40, 70), "wet": (60, 110)},
}
"""Target speed ranges (km/h) by the lower-friction surface of the pair, for maneuvers without a fixed path."""

FIXED_PATH = ("double_lane_change", "side_drift", "s_turn_clothoids")
"""Maneuvers whose path does not scale with speed: their speed follows from its curvature."""

SECOND_CHANGE_GAP_S = 10.0
"""Time on the second surface before an A -> B -> A run changes back (long maneuvers)."""

MIN_AFTER_S = 10.0
"""Constant surface after the last change (at least)."""

AFTER_MARGIN_S = 1.0
"""Added to :data:`MIN_AFTER_S`: the rear axle crosses up to 0.5 s after the front, and estimates err."""

SEED_BASE = {"train": 21000, "val": 22000, "test": 23000}
SPLIT_ORDER = ("train", "val", "test")
GENERATOR_SEED = 20240612
"""Seed of the generator's random draws (friction, speed, place of the change)."""

# Point-mass estimates of the default car, used only to place the changes; fitted to runs of the
# simulator on uniform roads of mu 0.08-1.0 (increasing_speed, accelerate_and_brake, straight,
# brake_in_turn at 50 km/h).
_TRACTION = 0.48  # traction-limited acceleration / (mu g): FWD, 61 % of the weight on the driven axle
_THROTTLE_GAIN = 7.0  # m/s^2 per unit throttle above _THROTTLE_DEAD (engine map, converter)
_THROTTLE_DEAD = 0.1
_MAX_ACCEL = 3.0  # m/s^2, low gears
_POWER_W = 150e3 * 0.85  # at the wheels
_MASS_KG = 1420.0
_BRAKE = {"brake_in_turn": (3.5, 0.7), "accelerate_and_brake": (6.0, 0.9)}  # (decel m/s^2, limit / (mu g))


@dataclass(frozen=True)
class _Row:
    split: str
    maneuver: str
    pair: tuple[str, str]
    back: bool
    index: int


def _lower(pair: tuple[str, str]) -> str:
    return min(pair, key=SURFACES.index)


def _speed_profile(maneuver: str, v: float | None, plan: ManeuverPlan, mus: list[tuple[float, float]],
                   dt: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Point-mass estimate of the speed and distance (time grid ``dt``) on a road whose friction is
    ``mus`` = [(from_distance, mu), ...]: held speed for maneuvers that start at speed, else the
    acceleration the programs ask for, limited by traction."""
    t = np.arange(0.0, plan.duration_s + dt, dt)
    if maneuver not in _PEDAL:
        assert v is not None
        return t, v * t
    speed = np.zeros_like(t)
    dist = np.zeros_like(t)
    vel = plan.initial_speed_m_s
    pos = 0.0
    t_brake = math.inf
    if maneuver == "brake_in_turn":
        idx = np.flatnonzero(plan.pedal_open_loop)
        t_brake = idx[0] * plan.dt if idx.size else math.inf
    for i, ti in enumerate(t):
        mu = [m for d0, m in mus if pos >= d0][-1]
        j = min(int(round(ti / plan.dt)), len(plan.throttle) - 1)
        if maneuver == "straight":
            a = min(plan.max_accel_demand, _MAX_ACCEL, _TRACTION * mu * G) if vel < plan.speed_target[j] else 0.0
        elif maneuver == "brake_in_turn":
            decel, share = _BRAKE[maneuver]
            a = -min(decel, share * mu * G) if ti >= t_brake else 0.0
        elif float(plan.brake[j]) > 0:
            decel, share = _BRAKE["accelerate_and_brake"]
            a = -min(decel, share * mu * G)
        else:
            engine = _THROTTLE_GAIN * max(0.0, float(plan.throttle[j]) - _THROTTLE_DEAD)
            a = min(engine, _MAX_ACCEL, _POWER_W / (_MASS_KG * max(vel, 1.0)), _TRACTION * mu * G)
        speed[i], dist[i] = vel, pos
        vel = max(0.0, vel + a * dt)
        pos += vel * dt
    return t, dist


def distance_at(t_query: float, t: np.ndarray, dist: np.ndarray) -> float:
    """Estimated distance travelled (m) at time ``t_query``, from :func:`_speed_profile`'s grid."""
    return float(np.interp(t_query, t, dist))


def change_window(maneuver: str, v: float | None, plan: ManeuverPlan) -> tuple[float, float]:
    """Time window (s) in which the maneuver excites the tyres; a change is placed inside it.

    Parameters
    ----------
    maneuver : str
        One of :data:`~roadsurface.data.catalog.ALL_MANEUVERS`.
    v : float or None
        Target speed (m/s).
    plan : ManeuverPlan
        Its plan (default duration).

    Returns
    -------
    (t0, t1) : tuple of float

    Example
    -------
    >>> p = plan_maneuver("side_drift", 10.0, 0.1)
    >>> change_window("side_drift", 10.0, p)  # the 60 m lane change after the 20 m lead-in
    (2.0, 8.05)
    """
    if maneuver in FIXED_PATH:
        assert plan.path is not None and v is not None
        k = np.abs(plan.path.curvature)
        curved = np.flatnonzero(k > 0.02 * k.max())
        s0, s1 = float(curved[0]) * PATH_STEP_M, float(curved[-1]) * PATH_STEP_M
        return round(s0 / v, 3), round(s1 / v, 3)
    if maneuver == "brake_in_turn":
        assert plan.path is not None and v is not None
        k = np.abs(plan.path.curvature)
        s_arc = float(np.flatnonzero(k >= 0.999 * k.max())[0]) * PATH_STEP_M
        t_brake = float(np.flatnonzero(plan.pedal_open_loop)[0]) * plan.dt
        return round(s_arc / v, 3), round(t_brake + 1.0, 3)
    if maneuver == "rollover_steer":
        o = plan.options
        return o["start_s"] + 0.2, o["start_s"] + 2.0 * o["amplitude_deg"] / o["rate_deg_s"] + o["hold_s"] + 0.5
    if maneuver == "straight":
        return 0.3, 0.8  # fractions of the acceleration time, see _place
    if maneuver == "increasing_speed":
        return 5.0, 12.0
    if maneuver == "accelerate_and_brake":
        return 6.0, 13.0
    return 10.0, 20.0  # sine sweep, increasing steer, plain driving


def _speed_kmh(maneuver: str, pair: tuple[str, str], mu_low: float, rng: np.random.Generator) -> int | None:
    if maneuver in SPEEDLESS_MANEUVERS:
        return None
    if maneuver in FIXED_PATH:
        plan = _default_plan(maneuver, 72, 1.0)  # the geometry is the same at every speed
        assert plan.path is not None
        k_max = float(np.abs(plan.path.curvature).max())
        v_ok = math.sqrt(0.8 * mu_low * G / k_max) / KMH_TO_M_S
        return max(20, int(5 * round(rng.uniform(0.6, 0.95) * v_ok / 5)))
    lo, hi = SPEEDS_KMH[maneuver][_lower(pair)]
    return int(5 * round(rng.uniform(lo, hi) / 5))


_PEDAL = ("straight", "increasing_speed", "accelerate_and_brake", "brake_in_turn")
"""Maneuvers whose speed changes: their distances come from :func:`_speed_profile`."""


@functools.cache
def _default_plan(maneuver: str, v_kmh: int | None, mu: float) -> ManeuverPlan:
    """The maneuver's plan with its default duration (the fixed paths do not depend on ``mu``)."""
    v = None if v_kmh is None else v_kmh * KMH_TO_M_S
    return plan_maneuver(maneuver, v, 1.0 if maneuver in FIXED_PATH else mu)


def _times(row: _Row, v: float | None, plan: ManeuverPlan, mu_a: float, rng: np.random.Generator
           ) -> tuple[float, float | None]:
    """Times (s) of the change and, for A -> B -> A rows, of the change back."""
    m, back = row.maneuver, row.back
    t0, t1 = change_window(m, v, plan)
    if m in FIXED_PATH:
        t1 = min(t1, 25.0)
        if back:
            return t0 + rng.uniform(0.1, 0.4) * (t1 - t0), t0 + rng.uniform(0.6, 0.9) * (t1 - t0)
        return t0 + rng.uniform(0.1, 0.9) * (t1 - t0), None
    if m == "brake_in_turn":
        t_brake = t1 - 1.0
        if back:
            return rng.uniform(t0, t_brake - 0.3), t_brake + rng.uniform(0.2, 0.8)
        return t0 + rng.uniform(0.1, 0.9) * (t1 - t0), None
    if m == "straight":
        assert v is not None
        t_acc = v / min(plan.max_accel_demand, _MAX_ACCEL, _TRACTION * mu_a * G)
        t0, t1 = min(t0 * t_acc, 10.0), min(t1 * t_acc, 20.0)  # slow on ice: within the first 20 s
    if m == "accelerate_and_brake":
        if back:
            return rng.uniform(6.0, 10.0), rng.uniform(15.5, 16.5)
        if row.index % 2 == 1:
            t0, t1 = 15.5, 16.5  # during the braking
    if not back:
        return t0 + rng.uniform(0.1, 0.9) * (t1 - t0), None
    gap = {"rollover_steer": (5.0, 7.0), "increasing_speed": (5.0, 7.0), "increasing_steer": (8.0, 8.0)}.get(
        m, (SECOND_CHANGE_GAP_S, SECOND_CHANGE_GAP_S))
    tc = t0 + rng.uniform(0.0, 0.3) * (t1 - t0)
    return tc, tc + rng.uniform(*gap)


def _duration(m: str, plan: ManeuverPlan, last: float) -> float:
    """Run duration (s): :data:`MIN_AFTER_S` after the last change, or what the maneuver needs."""
    after = last + MIN_AFTER_S + AFTER_MARGIN_S
    if m in ("sine_sweep_steer", "rollover_steer", "increasing_speed"):  # at least the maneuver
        d = max(plan.duration_s, after)  # (the sweep's span follows the duration: 30 s where it fits)
    elif m in ("brake_in_turn", "accelerate_and_brake"):  # they end at rest
        d = max(plan.duration_s, min(after, plan.duration_s + 10.0))
    else:  # fixed paths, increasing steer and straight may end before completing; plain driving
        d = after
    return round(d, 1)


def _held_speed_distance(m: str, v: float, t: float) -> float:
    """Distance at time ``t`` of a maneuver that starts at speed ``v`` (m); the increasing steer slows
    down as the front tyres saturate (measured: 0.9 v t at 20 s), estimated on the low side."""
    if m == "increasing_steer":
        return v * t * (1.0 - 0.012 * max(0.0, t - 8.0))
    return v * t


def _place(row: _Row, v_kmh: int | None, mu_a: float, mu_b: float, rng: np.random.Generator
           ) -> tuple[float, float | None, float, tuple[float, float | None]]:
    """Distances (m) of the change(s), the run's duration (s) and the estimated times of the changes."""
    m = row.maneuver
    v = None if v_kmh is None else v_kmh * KMH_TO_M_S
    plan = _default_plan(m, v_kmh, min(mu_a, mu_b))
    tc, tc2 = _times(row, v, plan, mu_a, rng)
    duration = _duration(m, plan, tc if tc2 is None else tc2)
    times = (round(tc, 2), None if tc2 is None else round(tc2, 2))
    if m not in _PEDAL:  # the speed is held
        assert v is not None
        d1 = round(_held_speed_distance(m, v, tc), 1)
        d2 = None if tc2 is None else round(_held_speed_distance(m, v, tc2), 1)
        return d1, d2, duration, times
    plan_d = plan_maneuver(m, v, min(mu_a, mu_b), duration)
    t, dist = _speed_profile(m, v, plan_d, [(0.0, mu_a)])
    d1 = round(distance_at(tc, t, dist), 1)
    d2 = None
    if tc2 is not None:
        t, dist = _speed_profile(m, v, plan_d, [(0.0, mu_a), (d1, mu_b)])
        d2 = round(distance_at(tc2, t, dist), 1)
        if not d2 > d1:
            raise AssertionError(f"{m}: second change at {d2} m not after the first at {d1} m")
    return d1, d2, duration, times


def _rows() -> list[_Row]:
    rows: list[_Row] = []
    for mi, m in enumerate(ALL_MANEUVERS):
        for pi, pair in enumerate(PAIRS):
            rows.append(_Row("train", m, pair, (mi + pi) % 3 == 0, pi))
    for mi, m in enumerate(ALL_MANEUVERS):
        val_pairs = {mi % 6, (mi + 3) % 6}
        for pi, pair in enumerate(PAIRS):
            split = "val" if pi in val_pairs else "test"
            rows.append(_Row(split, m, pair, (mi + pi) % 3 == 1, pi))
    rows.sort(key=lambda r: SPLIT_ORDER.index(r.split))
    return rows


def transitions_records() -> list[dict[str, object]]:
    """The catalog rows as dictionaries (catalog column -> value), in catalog order.

    Besides the catalog columns, ``estimated_change_times_s`` holds the times
    (s) the generator aimed the change(s) at (``None`` for no change back).
    """
    rng = np.random.default_rng(GENERATOR_SEED)
    records: list[dict[str, object]] = []
    counters = dict.fromkeys(SPLIT_ORDER, 0)
    for row in _rows():
        a, b = row.pair
        mu_a = round(float(rng.uniform(*MU_RANGES[a])), 3)
        mu_b = round(float(rng.uniform(*MU_RANGES[b])), 3)
        v_kmh = _speed_kmh(row.maneuver, row.pair, min(mu_a, mu_b), rng)
        d1, d2, duration, times = _place(row, v_kmh, mu_a, mu_b, rng)
        end = math.inf if d2 is None else d2
        seq = f"{a}_{b}_{a}" if d2 is not None else f"{a}_{b}"
        speed_tag = "na" if v_kmh is None else f"{v_kmh:03d}"
        seed = SEED_BASE[row.split] + counters[row.split]
        counters[row.split] += 1
        records.append({
            "run_id": f"tr_{row.split}_{row.maneuver}_{seq}_{speed_tag}",
            "split": row.split, "surface": a, "mu": mu_a, "maneuver": row.maneuver,
            "target_speed_kmh": v_kmh, "duration_s": duration, "queries": queries_for(duration), "seed": seed,
            "patches": format_patches(((d1, end, mu_b),)),
            "estimated_change_times_s": times,
        })
    return records


CSV_COLUMNS = ("run_id", "split", "surface", "mu", "maneuver", "target_speed_kmh", "duration_s", "queries", "seed",
               "patches")


def queries_for(duration_s: float) -> int:
    """10-sample windows of a run of ``duration_s`` at 10 Hz (``N - 9`` for ``N`` samples)."""
    return int(round(duration_s / 0.1)) + 1 - 9


def transitions_csv() -> str:
    """The catalog as the CSV text that ships as ``reference/transitions_catalog.csv``.

    Example
    -------
    >>> transitions_csv().splitlines()[0]
    'run_id,split,surface,mu,maneuver,target_speed_kmh,duration_s,queries,seed,patches'
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in transitions_records():
        w.writerow(["" if r[c] is None else (f"{r[c]:g}" if isinstance(r[c], float) else r[c]) for c in CSV_COLUMNS])
    return buf.getvalue()


def transitions_catalog() -> Catalog:
    """The generated catalog, validated (equal to ``Catalog.transitions()``, the shipped file)."""
    return Catalog.from_csv_text(transitions_csv(), "transitions")


def shipped_path() -> Path:
    """Where the package keeps the generated CSV."""
    return shipped_catalog_path(TRANSITIONS_FILE)


def main(argv: list[str] | None = None) -> int:
    """Write (``--force``) or check (``--check``) the shipped CSV."""
    return generator_main(TRANSITIONS_FILE, transitions_csv, argv)


if __name__ == "__main__":
    raise SystemExit(main())
