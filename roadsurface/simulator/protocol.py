"""The ``protocol`` catalog: a large, balanced catalog for evaluations that can tell models apart.

:func:`protocol_catalog` builds it deterministically (every random draw comes
from generators seeded by :data:`GENERATOR_SEED`); the package ships its
output as ``roadsurface/data/reference/protocol_catalog.csv`` and a test
checks the two agree. Regenerate after changing this module::

    python -m roadsurface.simulator.protocol --force

Why
---
The thesis catalog (Tables 5.3-5.5) drives its ice runs at 120 km/h at most
while wet and dry go to 200 km/h, and has three friction values only (0.1,
0.5, 0.9): speed alone tells ice from the rest in many of its windows, and a
model that has seen three mu values is never asked about a fourth. Its 12
test runs are too few for intervals narrower than the differences between
models.

Design
------
* Maneuvers: the ten of Appendix A (:data:`~roadsurface.data.catalog.MANEUVERS`,
  those of the thesis's per-maneuver tables). The plain driving ones are left
  out: constant speed and gentle curves hardly excite the tyres, so they test
  an excitation gate rather than a surface classifier (the ``transitions``
  catalog has them).
* Blocks of three: every block is one maneuver at one target speed and
  duration, driven once on ice, once on wet and once on dry asphalt, each with
  its own friction. So every split holds exactly the same number of runs,
  the same speeds and the same durations (hence the same number of windows)
  on each surface: the target speed says nothing about the surface. What the
  car *reaches* may still differ (on ice it accelerates less, and cannot hold
  200 km/h against the drag); that is physics, and the speed-only baseline
  measures it.
* Blocks per maneuver (:data:`BLOCKS`): 10 test, 8 train, 2 validation, so
  300 test, 240 train and 60 validation runs (50/40/10 %). The test split is
  the largest because it carries the claims (a bootstrap over 300 runs gives
  intervals about 5 times narrower than over 12); 240 training runs are 1.8
  times the thesis's 134; 60 validation runs are enough for model selection
  and calibration while keeping the whole catalog cheap to simulate.
* Speeds (maneuvers that take one): stratified uniform over
  :data:`SPEED_RANGE_KMH` (20-200 km/h) for every surface: a maneuver's
  ``n`` blocks of a split split the range into ``n`` equal bands and draw one
  speed uniformly in each (test: bands of 18 km/h; train 22.5; validation 90),
  rounded down to 0.1 km/h. ``increasing_speed`` and ``accelerate_and_brake``
  start from rest and follow their own pedal programs (no target speed).
* Friction: for each (split, maneuver, surface) the ``n`` runs draw ``mu``
  stratified uniform over the surface's range in :data:`MU_RANGES` (ice
  0.05-0.35, wet 0.42-0.68, dry 0.72-1.0: Table 5.8's classes, ice < 0.4 <=
  wet < 0.7 <= dry, with a 0.02 margin at the boundaries), rounded to
  0.0001, then shuffled over the blocks so friction is independent of speed.
  Every surface has 100 distinct test values, not one.
* Durations: the maneuver's own default (what completes it, see
  :func:`~roadsurface.simulator.maneuvers.default_duration`) at the block's
  speed on a road of mu = 1 (the same for the three surfaces of a block),
  limited to :data:`DURATION_RANGE_S` (10-25 s): short runs keep the catalog
  cheap (the simulator steps a batch until its longest run ends), and past
  25 s the long maneuvers (increasing steer, straight to 200 km/h, the sine
  sweep) only repeat what they did.
* Seeds: run seeds :data:`SEED_BASE` (train 31000+, validation 32000+,
  test 33000+) are disjoint from the thesis catalog's (1000-1145), the
  transitions catalog's (21000-23051) and the small training seeds (0, 1, 2,
  ...) of ``train`` / ``reproduce``; :data:`GENERATOR_SEED` differs from the
  transitions generator's. Each split draws from its own stream
  (``default_rng([GENERATOR_SEED, split index])``), so changing one split's
  size leaves the others' rows unchanged.

Run ids: ``pr_<split>_<surface>_<maneuver>_<speed km/h, 3 digits, or na>_<block>``.
"""

from __future__ import annotations

import csv
import functools
import io
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..data.catalog import MANEUVERS, PROTOCOL_FILE, SPEEDLESS_MANEUVERS, Catalog
from ..data.channels import KMH_TO_M_S
from ._shipped import generator_main, shipped_catalog_path
from .maneuvers import default_duration
from .transitions import CSV_COLUMNS, queries_for

SURFACES: tuple[str, ...] = ("ice", "wet", "dry")
SPLIT_ORDER: tuple[str, ...] = ("train", "val", "test")

MU_RANGES: dict[str, tuple[float, float]] = {"ice": (0.05, 0.35), "wet": (0.42, 0.68), "dry": (0.72, 1.0)}
"""Friction drawn stratified uniform in these ranges (Table 5.8: ice < 0.4 <= wet < 0.7 <= dry)."""

SPEED_RANGE_KMH: tuple[float, float] = (20.0, 200.0)
"""Target speeds (km/h), stratified uniform, for the maneuvers that take one."""

BLOCKS: dict[str, int] = {"train": 8, "val": 2, "test": 10}
"""Blocks (one run on each surface) per maneuver and split."""

DURATION_RANGE_S: tuple[float, float] = (10.0, 25.0)
"""Run durations: the maneuver's default at mu = 1, limited to this range."""

DURATION_REFERENCE_MU = 1.0
"""Friction at which a block's duration is computed (the same for its three surfaces)."""

SEED_BASE: dict[str, int] = {"train": 31000, "val": 32000, "test": 33000}
"""First run seed of each split (the thesis catalog uses 1000-1145, transitions 21000-23051)."""

GENERATOR_SEED = 20250301
"""Seed of the generator's draws (speeds, friction); the transitions catalog's is 20240612."""

SPEED_BANDS_KMH: tuple[float, ...] = (20.0, 56.0, 92.0, 128.0, 164.0, 200.0)
"""Speed bands of :func:`balance_table` (five of 36 km/h; each holds two test strata)."""


def _stratified(rng: np.random.Generator, lo: float, hi: float, n: int) -> np.ndarray:
    """One uniform draw in each of ``n`` equal bands of ``[lo, hi]``, in band order."""
    edges = np.linspace(lo, hi, n + 1)
    return edges[:-1] + rng.uniform(0.0, 1.0, n) * np.diff(edges)


def _duration(maneuver: str, v_kmh: float | None) -> float:
    v = None if v_kmh is None else v_kmh * KMH_TO_M_S
    d = default_duration(maneuver, v, DURATION_REFERENCE_MU)
    lo, hi = DURATION_RANGE_S
    return round(min(max(d, lo), hi), 1)


def protocol_records() -> list[dict[str, object]]:
    """The catalog rows as dictionaries (catalog column -> value), in catalog order.

    Order: split (train, val, test), maneuver (Appendix A order), block
    (slowest first), surface (ice, wet, dry).

    Returns
    -------
    list of dict
        One per run, keys :data:`~roadsurface.simulator.transitions.CSV_COLUMNS`
        (``target_speed_kmh`` None for the speedless maneuvers, ``patches`` ``""``).

    Example
    -------
    >>> recs = protocol_records()
    >>> len(recs), sorted({r["split"] for r in recs})
    (600, ['test', 'train', 'val'])
    """
    return [dict(r) for r in _records()]


@functools.cache
def _records() -> tuple[dict[str, object], ...]:
    """The rows, generated once per process (callers copy them)."""
    records: list[dict[str, object]] = []
    for si, split in enumerate(SPLIT_ORDER):
        rng = np.random.default_rng([GENERATOR_SEED, si])
        n = BLOCKS[split]
        seed = SEED_BASE[split]
        for maneuver in MANEUVERS:
            speeds: list[float | None]
            if maneuver in SPEEDLESS_MANEUVERS:
                speeds = [None] * n
            else:
                # down to 0.1 km/h: a speed stays inside its band (the edges are multiples of 0.1)
                speeds = [math.floor(float(v) * 10.0 + 1e-9) / 10.0 for v in _stratified(rng, *SPEED_RANGE_KMH, n)]
            mus = {s: np.round(_stratified(rng, *MU_RANGES[s], n)[rng.permutation(n)], 4) for s in SURFACES}
            for k, v in enumerate(speeds):
                duration = _duration(maneuver, v)
                tag = "na" if v is None else f"{int(round(v)):03d}"
                for surface in SURFACES:
                    records.append({
                        "run_id": f"pr_{split}_{surface}_{maneuver}_{tag}_{k:02d}",
                        "split": split, "surface": surface, "mu": float(mus[surface][k]), "maneuver": maneuver,
                        "target_speed_kmh": v, "duration_s": duration, "queries": queries_for(duration),
                        "seed": seed, "patches": "",
                    })
                    seed += 1
    return tuple(records)


def protocol_csv() -> str:
    """The catalog as the CSV text that ships as ``reference/protocol_catalog.csv``.

    Example
    -------
    >>> protocol_csv().splitlines()[0]
    'run_id,split,surface,mu,maneuver,target_speed_kmh,duration_s,queries,seed,patches'
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in _records():
        w.writerow(["" if r[c] is None else (f"{r[c]:g}" if isinstance(r[c], float) else r[c]) for c in CSV_COLUMNS])
    return buf.getvalue()


def protocol_catalog() -> Catalog:
    """The generated catalog, validated (equal to ``Catalog.protocol()``, the shipped file).

    Example
    -------
    >>> cat = protocol_catalog()
    >>> len(cat.filter(split="test"))
    300
    """
    return Catalog.from_csv_text(protocol_csv(), "protocol")


def balance_table(catalog: Catalog | None = None, bands_kmh: tuple[float, ...] = SPEED_BANDS_KMH) -> pd.DataFrame:
    """Runs per split, maneuver, surface and target-speed band.

    Parameters
    ----------
    catalog : Catalog, optional
        Default: the generated protocol catalog.
    bands_kmh : tuple of float
        Band edges (km/h), increasing; a band includes its lower edge, the
        last one also its upper edge. Speedless maneuvers count in band ``"-"``.

    Returns
    -------
    pandas.DataFrame
        Index (split, maneuver), columns (surface, band label such as
        ``"20-56"``), values run counts.

    Raises
    ------
    ValueError
        If ``bands_kmh`` is not increasing or a target speed lies outside it.

    Example
    -------
    >>> t = balance_table()
    >>> int(t.loc[("test", "double_lane_change"), ("ice", "20-56")])
    2
    """
    cat = catalog if catalog is not None else protocol_catalog()
    edges = np.asarray(bands_kmh, dtype=float)
    if edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"bands_kmh must be at least two increasing edges, got {bands_kmh}")
    labels = [f"{a:g}-{b:g}" for a, b in zip(edges[:-1], edges[1:], strict=True)]
    rows = []
    for s in cat:
        if s.target_speed_kmh is None:
            band = "-"
        else:
            v = s.target_speed_kmh
            if not edges[0] <= v <= edges[-1]:
                raise ValueError(f"{cat.name}: run {s.run_id}: target speed {v:g} km/h is outside the bands "
                                 f"{edges[0]:g}-{edges[-1]:g} km/h")
            band = labels[min(int(np.searchsorted(edges, v, side="right")) - 1, len(labels) - 1)]
        rows.append((s.split, s.maneuver, s.surface, band))
    df = pd.DataFrame(rows, columns=["split", "maneuver", "surface", "band"])
    table = df.groupby(["split", "maneuver", "surface", "band"]).size().unstack(["surface", "band"], fill_value=0)
    cols = [(s, b) for s in SURFACES for b in ["-", *labels] if (s, b) in table.columns]
    return table.reindex(columns=pd.MultiIndex.from_tuples(cols, names=["surface", "band"]), fill_value=0)


def shipped_path() -> Path:
    """Where the package keeps the generated CSV."""
    return shipped_catalog_path(PROTOCOL_FILE)


def main(argv: list[str] | None = None) -> int:
    """Write (``--force``) or check (``--check``) the shipped CSV."""
    return generator_main(PROTOCOL_FILE, protocol_csv, argv)


if __name__ == "__main__":
    raise SystemExit(main())
