"""Factorial scenario catalogs: every vehicle x surface x maneuver x speed x sensor model x seed.

:func:`sweep_catalog` builds the full factorial product of the factor values
it is given, so a catalog of thousands of runs (every car of a fleet on every
surface, maneuver and speed) needs no hand-written rows. ``roadsurface catalog
sweep`` is its command line (docs/sweep.md).

Rows
----
* Order: vehicle, surface, maneuver, speed, sensor model, seed index, each in
  the order given, the last varying fastest (``itertools.product``).
* Run id: ``sweep-<vehicle>-<surface>-<maneuver>-<speed>[-<sensor model>]-s<k>``
  with ``<surface>`` a surface-library name or ``mu<value>`` (``mu0.5``),
  ``<speed>`` ``<km/h>kmh`` (``60kmh``, ``62.5kmh``) or ``na`` for the maneuvers
  that define their own speed, and ``k`` the seed index ``0 .. seeds - 1``.
  Factor values are lower-case names with ``_``; ``-`` separates the factors,
  so a run id names one combination only. The sensor model appears when the
  row names one (:data:`~roadsurface.data.catalog.SENSOR_MODELS`).
* Seed: a function of the run id alone (BLAKE2b, :func:`run_seed`), in
  ``[2**32, 2**53)``: the same row gets the same seed in every sweep, whatever
  else the sweep holds, and the range is disjoint from the seeds of the
  shipped catalogs (all below 10**5) and exact in the float64 the catalog
  reader parses numbers with.
* Split: the run id (or, with ``split_by="condition"``, the run id without its
  seed index, so every replicate of a condition shares a split) is hashed to a
  number ``u`` uniform in [0, 1) (:func:`split_number`); ``u < f_train`` is
  ``train``, ``u < f_train + f_val`` ``val``, the rest ``test``. A run keeps its
  split when the sweep grows (no run moves from train to test), and the split
  sizes are binomial about ``n f``, not exactly ``n f``.
* Surface: a surface-library name fills ``surface_type`` (its ``mu`` is the
  peak of its Burckhardt curve, rounded to 1e-4 as the catalog reader does); a
  number fills ``mu``; ``surface`` is the Table 5.8 class of that ``mu``.
* Speed: the maneuvers that start from rest and follow their own pedal
  programs (:data:`~roadsurface.data.catalog.SPEEDLESS_MANEUVERS`:
  ``increasing_speed``, ``accelerate_and_brake``) take no target speed, so they
  get one row per combination of the other factors instead of one per speed
  (:attr:`SweepCounts.collapsed` counts the rows not made). Every other
  maneuver runs at every speed: target speeds must lie in (0, 400] km/h, the
  catalog's range.
* Duration: empty (the simulator chooses one that completes the maneuver,
  :func:`roadsurface.simulator.maneuvers.default_duration`), or the seconds
  given, for all maneuvers or per maneuver.
* Group: the values of the ``group_by`` factors joined by ``-`` (default the
  vehicle), so ``roadsurface evaluate`` reports accuracy per vehicle.

Errors (:class:`SweepError`, a :class:`~roadsurface.data.catalog.CatalogError`)
name the bad value and the valid ones: an unknown vehicle, surface, maneuver or
sensor model, a speed outside (0, 400] km/h, ``seeds < 1``, a value given
twice, split fractions that are negative or do not sum to 1.

The vehicle registry lives in the simulator, above this layer: callers that
know it pass ``known_vehicles`` (``roadsurface catalog sweep`` passes
:func:`roadsurface.simulator.vehicles.available_vehicles`); without it vehicle
names are only checked to be lower-case names.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from collections import Counter
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

from .catalog import (
    ALL_MANEUVERS,
    SENSOR_MODELS,
    SPEEDLESS_MANEUVERS,
    Catalog,
    CatalogError,
    Scenario,
    _fmt,
)
from .surfaces import MuToSurface, Surface, SurfaceType, surface_library

SWEEP_PREFIX = "sweep"
"""First part of every sweep run id."""

SWEEP_FACTORS: tuple[str, ...] = ("vehicle", "surface", "maneuver", "speed", "sensor_model", "seed")
"""The factors of a sweep, in row order (the last varies fastest); ``group_by`` takes these names."""

SPLIT_ORDER: tuple[str, ...] = ("train", "val", "test")
"""Splits the fractions of :func:`sweep_catalog` refer to, in this order."""

DEFAULT_SPLIT_FRACTIONS: tuple[float, float, float] = (0.7, 0.15, 0.15)
"""Default train, validation and test fractions."""

SPLIT_BY: tuple[str, ...] = ("run", "condition")
"""What the split hash keys on: the run id, or the run id without its seed index."""

SEED_RANGE: tuple[int, int] = (2**32, 2**53)
"""Run seeds lie in ``[low, high)``: above every shipped catalog's seeds, exact in float64."""

MAX_SPEED_KMH = 400.0
"""Highest target speed a catalog row may have (the catalog's range is (0, 400] km/h)."""

NO_SPEED = "na"
"""Speed part of the run id of the maneuvers that define their own speed."""

_SEED_PERSON = b"rs-sweep-seed"
_SPLIT_PERSON = b"rs-sweep-split"
_FRACTION_TOLERANCE = 1e-6


class SweepError(CatalogError):
    """A sweep's factor value is invalid; ``factor`` is the parameter it came from (``vehicles``, ...)."""

    def __init__(self, factor: str, message: str) -> None:
        super().__init__(message)
        self.factor = factor


@dataclass(frozen=True)
class SweepCounts:
    """How many runs a sweep has, per value of each factor.

    Attributes
    ----------
    total : int
        Runs in the catalog.
    per_factor : dict
        Factor (:data:`SWEEP_FACTORS`) -> value -> runs; speeds as ``60kmh`` or
        ``na``, seeds as the seed index ``s0``, surfaces as in the run id.
    collapsed : int
        Rows not made because a maneuver in :data:`SPEEDLESS_MANEUVERS` takes no
        target speed (one run per combination instead of one per speed).
    """

    total: int
    per_factor: dict[str, dict[str, int]]
    collapsed: int = 0


def _digest(key: str, person: bytes) -> int:
    """64-bit BLAKE2b of ``key`` (personalised, so seed and split draws are independent)."""
    return int.from_bytes(hashlib.blake2b(key.encode("utf-8"), digest_size=8, person=person).digest(), "big")


def run_seed(run_id: str) -> int:
    """The seed of a sweep run: BLAKE2b of its run id, mapped into :data:`SEED_RANGE`.

    Example
    -------
    >>> s = run_seed("sweep-c_class_hatchback-ice-straight-60kmh-s0")
    >>> SEED_RANGE[0] <= s < SEED_RANGE[1], s == run_seed("sweep-c_class_hatchback-ice-straight-60kmh-s0")
    (True, True)
    """
    low, high = SEED_RANGE
    return low + _digest(run_id, _SEED_PERSON) % (high - low)


def split_number(key: str) -> float:
    """A number in [0, 1), uniform over keys, from BLAKE2b of ``key`` (the split draw of a run)."""
    return _digest(key, _SPLIT_PERSON) / 2.0**64


def assign_split(key: str, fractions: Sequence[float]) -> str:
    """``train``, ``val`` or ``test`` for ``key``: its :func:`split_number` against the cumulative fractions."""
    u = split_number(key)
    edge = 0.0
    for name, fraction in zip(SPLIT_ORDER, fractions, strict=True):
        edge += fraction
        if u < edge and fraction > 0.0:
            return name
    return next(name for name, f in reversed(list(zip(SPLIT_ORDER, fractions, strict=True))) if f > 0.0)


def _distinct(factor: str, what: str, tokens: Sequence[str]) -> None:
    seen: set[str] = set()
    for token in tokens:
        if token in seen:
            raise SweepError(factor, f"{what} {token!r} is given twice")
        seen.add(token)


def _nonempty(factor: str, values: Sequence[object]) -> None:
    if isinstance(values, str):
        raise SweepError(factor, f"give a list of values, not the text {values!r}")
    if len(values) == 0:
        raise SweepError(factor, "give at least one value")


def _check_vehicles(vehicles: Sequence[str], known: Collection[str] | None) -> list[str]:
    _nonempty("vehicles", vehicles)
    out = [str(v).strip() for v in vehicles]
    for name in out:
        if known is not None and name not in known:
            raise SweepError("vehicles", f"unknown vehicle {name!r}; expected one of {', '.join(known)}")
        if not name or not all(c.islower() or c.isdigit() or c == "_" for c in name):
            raise SweepError("vehicles", f"vehicle {name!r} is not a registered vehicle name (lower-case letters, "
                                         "digits and _; vehicle files are not swept)")
    _distinct("vehicles", "vehicle", out)
    return out


@dataclass(frozen=True)
class _SurfaceLevel:
    token: str  # run-id part
    mu: float
    surface_type: str
    label: str


def _check_surfaces(surfaces: Sequence[str | float], library: Mapping[str, SurfaceType],
                    lookup: MuToSurface) -> list[_SurfaceLevel]:
    _nonempty("surfaces", surfaces)
    valid = f"a surface type ({', '.join(sorted(library))}) or a friction coefficient mu in (0, 2]"
    out: list[_SurfaceLevel] = []
    for raw in surfaces:
        if isinstance(raw, bool):
            raise SweepError("surfaces", f"unknown surface {raw!r}; expected {valid}")
        text = str(raw).strip()
        if text in library:
            mu = round(library[text].peak_mu, 4)
            out.append(_SurfaceLevel(text, mu, text, Surface(int(lookup(mu))).label))
            continue
        try:
            mu = float(text)
        except ValueError:
            hint = ""
            if text.lower() in ("wet", "dry"):
                hint = f" ({text!r} is a surface class, not a surface type: name one, e.g. asphalt_{text.lower()}, " \
                       "or give its mu)"
            raise SweepError("surfaces", f"unknown surface {text!r}; expected {valid}{hint}") from None
        if not (math.isfinite(mu) and 0.0 < mu <= 2.0):
            raise SweepError("surfaces", f"mu {text} is outside (0, 2]; expected {valid}")
        out.append(_SurfaceLevel(f"mu{_fmt(mu)}", mu, "", Surface(int(lookup(mu))).label))
    _distinct("surfaces", "surface", [s.token for s in out])
    return out


def _check_maneuvers(maneuvers: Sequence[str]) -> list[str]:
    _nonempty("maneuvers", maneuvers)
    out = [str(m).strip() for m in maneuvers]
    for name in out:
        if name not in ALL_MANEUVERS:
            raise SweepError("maneuvers", f"unknown maneuver {name!r}; expected one of {', '.join(ALL_MANEUVERS)}")
    _distinct("maneuvers", "maneuver", out)
    return out


def _check_speeds(speeds_kmh: Sequence[float], maneuvers: Sequence[str]) -> list[float]:
    if isinstance(speeds_kmh, str):
        raise SweepError("speeds_kmh", f"give a list of speeds, not the text {speeds_kmh!r}")
    out: list[float] = []
    for raw in speeds_kmh:
        try:
            v = float(raw)
        except (TypeError, ValueError):
            raise SweepError("speeds_kmh", f"speed {raw!r} is not a number (km/h)") from None
        if isinstance(raw, bool) or not math.isfinite(v) or not (0.0 < v <= MAX_SPEED_KMH):
            raise SweepError("speeds_kmh", f"speed {_fmt(v)} km/h is outside (0, {MAX_SPEED_KMH:g}]; "
                                           "target speeds must be positive")
        out.append(v)
    _distinct("speeds_kmh", "speed", [f"{_fmt(v)} km/h" for v in out])
    needs_speed = [m for m in maneuvers if m not in SPEEDLESS_MANEUVERS]
    if needs_speed and not out:
        raise SweepError("speeds_kmh", f"give at least one target speed (km/h) for {', '.join(needs_speed)}; only "
                                       f"{', '.join(sorted(SPEEDLESS_MANEUVERS))} define their own speed")
    return out


def _check_seeds(seeds: int) -> int:
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise SweepError("seeds", f"seeds must be a whole number >= 1 (runs per combination), got {seeds!r}")
    return seeds


def _check_sensor_models(sensor_models: Sequence[str]) -> list[str]:
    _nonempty("sensor_models", sensor_models)
    out = [str(s).strip() for s in sensor_models]
    for name in out:
        if name and name not in SENSOR_MODELS:
            raise SweepError("sensor_models", f"unknown sensor model {name!r}; expected one of "
                                              f"{', '.join(SENSOR_MODELS)} (or '' for the simulator's default)")
    _distinct("sensor_models", "sensor model", out)
    return out


def check_split_fractions(fractions: Sequence[float]) -> tuple[float, float, float]:
    """Validate train, validation and test fractions: three finite numbers >= 0 that sum to 1.

    Raises
    ------
    SweepError
        Not three numbers, a negative one, or a sum other than 1 (the message gives the values).
    """
    values = list(fractions)
    if len(values) != len(SPLIT_ORDER):
        raise SweepError("split_fractions", f"give {len(SPLIT_ORDER)} fractions ({', '.join(SPLIT_ORDER)}), "
                                            f"got {len(values)}: {values!r}")
    try:
        f = tuple(float(x) for x in values)
    except (TypeError, ValueError):
        raise SweepError("split_fractions", f"fractions must be numbers, got {values!r}") from None
    if not all(math.isfinite(x) and x >= 0.0 for x in f):
        raise SweepError("split_fractions", f"fractions must be finite and >= 0, got {', '.join(map(_fmt, f))}")
    if abs(sum(f) - 1.0) > _FRACTION_TOLERANCE:
        raise SweepError("split_fractions", f"fractions {', '.join(map(_fmt, f))} sum to {sum(f):.6g}, not 1")
    return (f[0], f[1], f[2])


def _check_durations(durations: float | Mapping[str, float] | None, maneuvers: Sequence[str]) -> dict[str, float | None]:
    def positive(value: object, what: str) -> float:
        try:
            d = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise SweepError("durations", f"{what} {value!r} is not a number of seconds") from None
        if isinstance(value, bool) or not (math.isfinite(d) and d > 0.0):
            raise SweepError("durations", f"{what} {value!r} s must be a finite duration > 0")
        return d

    if durations is None:
        return {m: None for m in maneuvers}
    if isinstance(durations, Mapping):
        unknown = [k for k in durations if k not in ALL_MANEUVERS]
        if unknown:
            raise SweepError("durations", f"unknown maneuver {unknown[0]!r}; expected one of {', '.join(ALL_MANEUVERS)}")
        return {m: (positive(durations[m], f"duration of {m}") if m in durations else None) for m in maneuvers}
    d = positive(durations, "duration")
    return {m: d for m in maneuvers}


def _check_group_by(group_by: Sequence[str]) -> tuple[str, ...]:
    if isinstance(group_by, str):
        group_by = (group_by,) if group_by else ()
    for name in group_by:
        if name not in SWEEP_FACTORS:
            raise SweepError("group_by", f"unknown factor {name!r}; expected one of {', '.join(SWEEP_FACTORS)}")
    _distinct("group_by", "factor", list(group_by))
    return tuple(group_by)


def speed_token(speed_kmh: float | None) -> str:
    """Run-id part of a target speed: ``60kmh``, ``62.5kmh``, or ``na`` for none."""
    return NO_SPEED if speed_kmh is None else f"{_fmt(speed_kmh)}kmh"


def sweep_catalog(
    vehicles: Sequence[str],
    surfaces: Sequence[str | float],
    maneuvers: Sequence[str],
    speeds_kmh: Sequence[float],
    seeds: int = 1,
    *,
    durations: float | Mapping[str, float] | None = None,
    sensor_models: Sequence[str] = ("",),
    split_fractions: Sequence[float] = DEFAULT_SPLIT_FRACTIONS,
    split_by: str = "run",
    group_by: Sequence[str] = ("vehicle",),
    known_vehicles: Collection[str] | None = None,
    library: Mapping[str, SurfaceType] | None = None,
    lookup: MuToSurface | None = None,
    name: str = "sweep",
) -> Catalog:
    """The full factorial catalog of the factor values given (see the module docstring for the rules).

    Parameters
    ----------
    vehicles : sequence of str
        Registered vehicle names (validated against ``known_vehicles`` when given).
    surfaces : sequence of str or float
        Surface-library names (``asphalt_dry``, ``ice``, ...) and/or friction
        coefficients in (0, 2] (``0.5`` or ``"0.5"``).
    maneuvers : sequence of str
        Names of :data:`~roadsurface.data.catalog.ALL_MANEUVERS`.
    speeds_kmh : sequence of float
        Target speeds in (0, 400] km/h; may be empty when every maneuver is
        one of :data:`~roadsurface.data.catalog.SPEEDLESS_MANEUVERS`, which
        get one row per combination whatever the speeds.
    seeds : int
        Runs per combination (seed indices ``0 .. seeds - 1``), >= 1.
    durations : float, mapping or None
        Every run's duration (s), a duration per maneuver (the others
        empty), or None: empty, the simulator completes each maneuver.
    sensor_models : sequence of str
        Sensor models (``ideal``, ``production``); ``""`` leaves the column
        empty (the simulator's default) and out of the run id.
    split_fractions : sequence of 3 float
        Train, validation and test fractions, >= 0, summing to 1.
    split_by : {"run", "condition"}
        Hash the run id, or the run id without the seed index (all
        replicates of one condition in one split).
    group_by : sequence of str
        Factors (:data:`SWEEP_FACTORS`) whose values form the ``group``
        column; empty for none.
    known_vehicles : collection of str, optional
        The valid vehicle names; None only checks that they are names.
    library : mapping, optional
        The surface library (default :func:`~roadsurface.data.surfaces.surface_library`).
    lookup : MuToSurface, optional
        Table 5.8 boundaries for the ``surface`` column (default the thesis's).
    name : str
        Catalog name.

    Returns
    -------
    Catalog
        Rows in the order vehicle, surface, maneuver, speed, sensor model,
        seed index (the last fastest).

    Raises
    ------
    SweepError
        A bad factor value (the message names it and the valid values;
        ``.factor`` is the parameter).

    Example
    -------
    >>> cat = sweep_catalog(["c_class_hatchback"], ["asphalt_dry", 0.3], ["straight", "increasing_speed"],
    ...                     [30, 60], seeds=2)
    >>> len(cat), cat.scenarios[0].run_id
    (12, 'sweep-c_class_hatchback-asphalt_dry-straight-30kmh-s0')
    >>> cat.scenarios[-1].run_id, cat.scenarios[-1].target_speed_kmh
    ('sweep-c_class_hatchback-mu0.3-increasing_speed-na-s1', None)
    """
    cars = _check_vehicles(vehicles, known_vehicles)
    levels = _check_surfaces(surfaces, surface_library() if library is None else library, lookup or MuToSurface())
    moves = _check_maneuvers(maneuvers)
    speeds = _check_speeds(speeds_kmh, moves)
    n_seeds = _check_seeds(seeds)
    sensors = _check_sensor_models(sensor_models)
    fractions = check_split_fractions(split_fractions)
    if split_by not in SPLIT_BY:
        raise SweepError("split_by", f"unknown split_by {split_by!r}; expected one of {', '.join(SPLIT_BY)}")
    duration_of = _check_durations(durations, moves)
    grouping = _check_group_by(group_by)
    speed_levels: list[float | None] = list(speeds)

    scenarios: list[Scenario] = []
    for car, level, move in itertools.product(cars, levels, moves):
        own_speed = move in SPEEDLESS_MANEUVERS
        for speed, sensor in itertools.product([None] if own_speed else speed_levels, sensors):
            condition = "-".join([SWEEP_PREFIX, car, level.token, move, speed_token(speed), *([sensor] if sensor else [])])
            parts = {"vehicle": car, "surface": level.token, "maneuver": move, "speed": speed_token(speed),
                     "sensor_model": sensor or "default"}
            split_fixed = assign_split(condition, fractions) if split_by == "condition" else ""
            for k in range(n_seeds):
                run_id = f"{condition}-s{k}"
                group = "-".join(parts[g] if g != "seed" else f"s{k}" for g in grouping)
                scenarios.append(Scenario(
                    run_id=run_id, split=split_fixed or assign_split(run_id, fractions), surface=level.label,
                    mu=level.mu, maneuver=move, target_speed_kmh=speed, duration_s=duration_of[move],
                    queries=None, seed=run_seed(run_id), surface_type=level.surface_type, vehicle=car,
                    sensor_model=sensor, group=group,
                ))
    _check_seed_collisions(scenarios, name)
    return Catalog(scenarios, name)


def _check_seed_collisions(scenarios: Sequence[Scenario], name: str) -> None:
    first: dict[int, str] = {}
    for sc in scenarios:
        other = first.setdefault(sc.seed, sc.run_id)
        if other != sc.run_id:
            raise CatalogError(f"{name}: runs {other!r} and {sc.run_id!r} hash to the same seed {sc.seed}; "
                               "rename a factor value")


def _surface_token(sc: Scenario) -> str:
    return sc.surface_type or f"mu{_fmt(sc.mu)}"


def sweep_counts(catalog: Catalog, collapsed: int | None = None) -> SweepCounts:
    """Runs per value of each factor of a sweep catalog (:class:`SweepCounts`).

    ``collapsed`` (rows a speed factor would have added to the speedless
    maneuvers) is counted from the speeds in the catalog when not given.
    """
    counters: dict[str, Counter[str]] = {f: Counter() for f in SWEEP_FACTORS}
    for sc in catalog:
        counters["vehicle"][sc.vehicle or "default"] += 1
        counters["surface"][_surface_token(sc)] += 1
        counters["maneuver"][sc.maneuver] += 1
        counters["speed"][speed_token(sc.target_speed_kmh)] += 1
        counters["sensor_model"][sc.sensor_model or "default"] += 1
        counters["seed"][sc.run_id.rsplit("-", 1)[-1]] += 1
    if collapsed is None:
        n_speeds = sum(1 for token in counters["speed"] if token != NO_SPEED)
        collapsed = counters["speed"][NO_SPEED] * max(0, n_speeds - 1)
    return SweepCounts(len(catalog), {f: dict(c) for f, c in counters.items()}, collapsed)


def describe_counts(counts: SweepCounts) -> str:
    """One line: the runs per factor value (``2 values x 2500 runs``; each value's count when they differ; the value of a one-value factor).

    Example
    -------
    >>> describe_counts(SweepCounts(4, {"vehicle": {"a": 2, "b": 2}, "speed": {"30kmh": 3, "na": 1}, "seed": {"s0": 4}}))
    '4 runs; vehicle: 2 values x 2 runs; speed: 30kmh 3, na 1; seed: s0'
    """
    parts = [f"{counts.total} runs"]
    for factor, per_value in counts.per_factor.items():
        values = set(per_value.values())
        if len(per_value) == 1:
            parts.append(f"{factor}: {next(iter(per_value))}")
        elif len(values) == 1:
            parts.append(f"{factor}: {len(per_value)} values x {next(iter(values))} runs")
        else:
            parts.append(f"{factor}: " + ", ".join(f"{k} {v}" for k, v in per_value.items()))
    if counts.collapsed:
        own = [m for m in counts.per_factor.get("maneuver", {}) if m in SPEEDLESS_MANEUVERS]
        parts.append(f"{counts.collapsed} fewer runs because {', '.join(own) or 'some maneuvers'} "
                     f"{'defines its' if len(own) == 1 else 'define their'} own speed (one run per combination, "
                     "not one per speed)")
    return "; ".join(parts)
