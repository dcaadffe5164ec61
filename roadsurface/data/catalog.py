"""Scenario catalogs: which runs to simulate, on which road, for which split.

A catalog is a table with the columns of :data:`CATALOG_COLUMNS`. Only
``maneuver`` and one of ``surface`` / ``mu`` are required; the rest default:

* ``run_id`` - built from split, surface, maneuver and speed;
* ``split`` - ``trainval`` (split 90/10 into train/val later, by run) or ``test``;
* ``surface`` from ``mu`` by Table 5.8, or ``mu`` from the surface's nominal value;
* ``target_speed_kmh`` - empty for maneuvers that define their own speed
  (``increasing_speed``, ``accelerate_and_brake``);
* ``duration_s`` - empty: the simulator chooses a duration that completes the
  maneuver; given: exactly that long;
* ``queries`` - the number of 10-sample windows a run gives (N - 9 for N
  samples). When given and ``duration_s`` is empty, the duration follows:
  ``(queries + 9 - 1) * 0.1`` s at 10 Hz;
* ``seed`` - a per-row seed derived from the row index.

The thesis catalog (Tables 5.3, 5.4 and 5.5) ships with the package:
134 train/validation runs and 12 test runs whose query counts sum to 2575.
Catalogs are read from CSV or TOML (an array of tables named ``run``).
"""

from __future__ import annotations

import io
import math
import tomllib
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import pandas as pd

from .surfaces import MuToSurface, Surface

MANEUVERS: tuple[str, ...] = (
    "double_lane_change",
    "sine_sweep_steer",
    "rollover_steer",
    "s_turn_clothoids",
    "straight",
    "side_drift",
    "increasing_steer",
    "increasing_speed",
    "brake_in_turn",
    "accelerate_and_brake",
)
"""The ten maneuvers of Appendix A."""

SPEEDLESS_MANEUVERS = frozenset({"increasing_speed", "accelerate_and_brake"})
"""Maneuvers that start from rest and define their own speed profile."""

CATALOG_COLUMNS: tuple[str, ...] = (
    "run_id",
    "split",
    "surface",
    "mu",
    "maneuver",
    "target_speed_kmh",
    "duration_s",
    "queries",
    "seed",
)
SPLITS = ("trainval", "train", "val", "test")
WINDOW = 10
SAMPLE_PERIOD_S = 0.1


class CatalogError(ValueError):
    """A catalog row is invalid; the message names the source, row and column.

    ``problems`` lists one message per bad row (or duplicated run id); the
    message itself is the single problem, or a count followed by all of them.
    """

    def __init__(self, message: str, problems: list[str] | None = None) -> None:
        super().__init__(message)
        self.problems: list[str] = list(problems) if problems else [message]

    @classmethod
    def of(cls, name: str, problems: list[str]) -> CatalogError:
        """One error for all ``problems`` of catalog ``name``."""
        if len(problems) == 1:
            return cls(problems[0])
        return cls(f"{len(problems)} problems in catalog {name}: " + "; ".join(problems), problems)


@dataclass(frozen=True)
class Scenario:
    """One catalog row, validated and completed."""

    run_id: str
    split: str
    surface: str
    mu: float
    maneuver: str
    target_speed_kmh: float | None
    duration_s: float | None
    queries: int | None
    seed: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def duration_for_queries(queries: int, window: int = WINDOW, period_s: float = SAMPLE_PERIOD_S) -> float:
    """Run duration that gives ``queries`` windows: ``N = queries + window - 1`` samples."""
    return round((queries + window - 2) * period_s, 9)


def _blank(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v.strip())


def _number(v: Any, col: str, where: str, integer: bool = False) -> float | int | None:
    if _blank(v):
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise CatalogError(f"{where}, column {col!r}: {v!r} is not a number") from None
    if not math.isfinite(x):
        raise CatalogError(f"{where}, column {col!r}: {v!r} is not finite")
    if integer:
        if x != int(x):
            raise CatalogError(f"{where}, column {col!r}: {v!r} is not an integer")
        return int(x)
    return x


def _default_run_id(split: str, surface: str, maneuver: str, speed: float | None) -> str:
    tail = f"{int(round(speed)):03d}" if speed is not None else "na"
    return f"{split}_{surface}_{maneuver}_{tail}"


def _scenario(row: dict[str, Any], index: int, where: str, lookup: MuToSurface) -> Scenario:
    unknown = set(row) - set(CATALOG_COLUMNS) - {"thesis_lstm_correct", "thesis_nw_correct"}
    if unknown:
        raise CatalogError(f"{where}: unknown column(s) {', '.join(sorted(unknown))}")
    maneuver = row.get("maneuver")
    if _blank(maneuver):
        raise CatalogError(f"{where}, column 'maneuver': required")
    maneuver = str(maneuver).strip()
    if maneuver not in MANEUVERS:
        raise CatalogError(
            f"{where}, column 'maneuver': unknown maneuver {maneuver!r}; expected one of {', '.join(MANEUVERS)}"
        )
    split = "trainval" if _blank(row.get("split")) else str(row["split"]).strip()
    if split not in SPLITS:
        raise CatalogError(f"{where}, column 'split': {split!r} is not one of {', '.join(SPLITS)}")
    mu = _number(row.get("mu"), "mu", where)
    surf_raw = row.get("surface")
    if _blank(surf_raw) and mu is None:
        raise CatalogError(f"{where}: give 'surface' or 'mu'")
    if mu is not None and not (0.0 < mu <= 2.0):
        raise CatalogError(f"{where}, column 'mu': {mu} is outside (0, 2]")
    if not _blank(surf_raw):
        try:
            surface = Surface.parse(str(surf_raw))
        except ValueError as exc:
            raise CatalogError(f"{where}, column 'surface': {exc}") from None
    else:
        assert mu is not None
        surface = Surface(int(lookup(mu)))
    if mu is None:
        mu = surface.nominal_mu
    speed = _number(row.get("target_speed_kmh"), "target_speed_kmh", where)
    if speed is None and maneuver not in SPEEDLESS_MANEUVERS:
        raise CatalogError(f"{where}, column 'target_speed_kmh': required for {maneuver}")
    if speed is not None and not (0.0 < speed <= 400.0):
        raise CatalogError(f"{where}, column 'target_speed_kmh': {speed} is outside (0, 400]")
    queries = _number(row.get("queries"), "queries", where, integer=True)
    if queries is not None and queries < 1:
        raise CatalogError(f"{where}, column 'queries': must be >= 1, got {queries}")
    duration = _number(row.get("duration_s"), "duration_s", where)
    if duration is not None and duration <= 0:
        raise CatalogError(f"{where}, column 'duration_s': must be > 0, got {duration}")
    if duration is None and queries is not None:
        duration = duration_for_queries(int(queries))
    seed = _number(row.get("seed"), "seed", where, integer=True)
    run_id = row.get("run_id")
    run_id = _default_run_id(split, surface.label, maneuver, speed) if _blank(run_id) else str(run_id).strip()
    return Scenario(
        run_id=run_id,
        split=split,
        surface=surface.label,
        mu=float(mu),
        maneuver=maneuver,
        target_speed_kmh=speed,
        duration_s=duration,
        queries=None if queries is None else int(queries),
        seed=int(seed) if seed is not None else 1000 + index,
    )


class Catalog:
    """A validated scenario catalog.

    Parameters
    ----------
    scenarios : list of Scenario
        The rows.
    name : str
        Where it came from (``"thesis"`` or a file name).

    Examples
    --------
    >>> cat = Catalog.thesis()
    >>> len(cat), len(cat.filter(split="test"))
    (146, 12)
    """

    def __init__(self, scenarios: list[Scenario], name: str = "catalog") -> None:
        ids = [s.run_id for s in scenarios]
        seen: set[str] = set()
        twice: list[str] = []
        for i in ids:
            if i in seen and i not in twice:
                twice.append(i)
            seen.add(i)
        if twice:
            raise CatalogError.of(name, [f"{name}: run id {i!r} appears "
                                           f"{'twice' if ids.count(i) == 2 else f'{ids.count(i)} times'}"
                                           for i in twice])
        self.scenarios = scenarios
        self.name = name

    def __len__(self) -> int:
        return len(self.scenarios)

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.scenarios)

    def filter(self, split: str | None = None, only: list[str] | None = None) -> Catalog:
        """Rows of ``split`` and/or with run ids in ``only`` (unknown ids raise)."""
        rows = self.scenarios
        if split is not None:
            rows = [s for s in rows if s.split == split]
        if only:
            known = {s.run_id for s in self.scenarios}
            missing = [i for i in only if i not in known]
            if missing:
                raise CatalogError(f"{self.name}: no run(s) {', '.join(missing)}")
            rows = [s for s in rows if s.run_id in set(only)]
        return Catalog(rows, self.name)

    def to_frame(self) -> pd.DataFrame:
        """The catalog as a table with :data:`CATALOG_COLUMNS`."""
        return pd.DataFrame([s.to_dict() for s in self.scenarios], columns=list(CATALOG_COLUMNS))

    @classmethod
    def from_records(
        cls, records: list[dict[str, Any]], name: str = "catalog", lookup: MuToSurface | None = None
    ) -> Catalog:
        """Validate rows given as dictionaries."""
        lk = lookup or MuToSurface()
        scenarios: list[Scenario] = []
        problems: list[str] = []
        for i, r in enumerate(records):
            if not isinstance(r, dict):
                problems.append(f"{name}, row {i + 1}: not a table of column values")
                continue
            try:
                scenarios.append(_scenario(r, i, f"{name}, row {i + 1}", lk))
            except CatalogError as exc:
                problems.append(str(exc))
        if problems:
            raise CatalogError.of(name, problems)
        return cls(scenarios, name)

    @classmethod
    def read(cls, path: str | Path) -> Catalog:
        """Read a catalog from a ``.csv`` or ``.toml`` file."""
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such catalog file")
        if p.suffix.lower() == ".toml":
            try:
                doc = tomllib.loads(p.read_text(encoding="utf-8"))
            except tomllib.TOMLDecodeError as exc:
                raise CatalogError(f"{p}: not valid TOML ({exc})") from None
            rows = doc.get("run")
            if not isinstance(rows, list) or not rows:
                raise CatalogError(f"{p}: a TOML catalog needs [[run]] tables")
            return cls.from_records(rows, str(p))
        text = p.read_text(encoding="utf-8")
        return cls.from_csv_text(text, str(p))

    @classmethod
    def from_csv_text(cls, text: str, name: str) -> Catalog:
        """Parse CSV text."""
        try:
            df = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
        except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise CatalogError(f"{name}: not a readable CSV catalog ({exc})") from None
        if df.empty:
            raise CatalogError(f"{name}: catalog has no rows")
        records: list[dict[str, Any]] = [{str(k): v for k, v in r.items()} for r in df.to_dict("records")]
        return cls.from_records(records, name)

    @classmethod
    def thesis(cls) -> Catalog:
        """The thesis catalog: Tables 5.3 and 5.4 (134 runs) and Table 5.5 (12 test runs)."""
        text = resources.files("roadsurface.data").joinpath("reference/thesis_catalog.csv").read_text()
        return cls.from_csv_text(text, "thesis")

    @classmethod
    def load(cls, name_or_path: str | Path) -> Catalog:
        """``"thesis"`` for the shipped catalog, else a file path."""
        if str(name_or_path) == "thesis":
            return cls.thesis()
        return cls.read(name_or_path)
