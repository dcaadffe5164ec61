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
* ``seed`` - a per-row seed derived from the row index;
* ``patches`` - empty: the road has the row's ``mu`` everywhere. Otherwise
  stretches of road with another friction, ``start-end:mu`` items separated
  by ``;`` (e.g. ``150-300:0.1;520-inf:0.5``): friction ``mu`` from ``start``
  (inclusive) to ``end`` (exclusive) metres of *distance travelled*, ``end``
  may be ``inf``. The distance of a wheel is the car's odometer (the path
  length its centre of gravity has covered since the start, so curves and
  slides count) plus the wheel's longitudinal position relative to the centre
  of gravity, so the front axle reaches a patch about one wheelbase before
  the rear one. Patches must not overlap (touching is fine: ``0-100:0.1;100-
  200:0.5``); they are kept sorted by start. ``mu`` and ``surface`` describe
  the road outside the patches (the base friction).

The thesis catalog (Tables 5.3, 5.4 and 5.5) ships with the package:
134 train/validation runs and 12 test runs whose query counts sum to 2575.
The ``transitions`` catalog (:func:`roadsurface.simulator.transitions.transitions_catalog`,
shipped as ``reference/transitions_catalog.csv``) has surface changes during
every maneuver. The ``protocol`` catalog
(:func:`roadsurface.simulator.protocol.protocol_catalog`, shipped as
``reference/protocol_catalog.csv``) is the large balanced one for evaluations:
300 test, 240 train and 60 validation runs, every maneuver on every surface
at speeds over 20-200 km/h and friction spread over each class. Catalogs are read from CSV or TOML (an array of tables named
``run``; there ``patches`` may also be an array of ``[start, end, mu]``).
"""

from __future__ import annotations

import io
import math
import re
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
"""The ten maneuvers of Appendix A (the thesis's per-maneuver tables use exactly these)."""

PLAIN_DRIVING: tuple[str, ...] = ("constant_speed", "gentle_curves", "random_inputs")
"""Plain driving beyond Appendix A, for surface changes under ordinary driving."""

ALL_MANEUVERS: tuple[str, ...] = (*MANEUVERS, *PLAIN_DRIVING)
"""Every maneuver a catalog row may name."""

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
    "patches",
)
SPLITS = ("trainval", "train", "val", "test")
WINDOW = 10
SAMPLE_PERIOD_S = 0.1
BUILTIN_CATALOGS: tuple[str, ...] = ("thesis", "transitions", "protocol")
"""Names :meth:`Catalog.load` resolves to a shipped catalog instead of a file."""
TRANSITIONS_FILE = "transitions_catalog.csv"
PROTOCOL_FILE = "protocol_catalog.csv"

PatchSpec = tuple[float, float, float]
"""One friction patch: ``(start_m, end_m, mu)`` in metres of distance travelled."""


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
    patches: tuple[PatchSpec, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form; ``patches`` as its catalog text (``""`` when none)."""
        d = asdict(self)
        d["patches"] = format_patches(self.patches)
        return d

    @property
    def lowest_mu(self) -> float:
        """The lowest friction on the row's road (its ``mu`` or a patch's)."""
        return min([self.mu, *(p[2] for p in self.patches)])


_NUM = r"(\d+(?:\.\d*)?(?:[eE]\+?\d+)?|\.\d+(?:[eE]\+?\d+)?)"
_PATCH_RE = re.compile(rf"^{_NUM}\s*-\s*({_NUM[1:-1]}|inf)\s*:\s*(\S+)$")


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf"
    r = repr(float(x))
    return r[:-2] if r.endswith(".0") else r


def format_patches(patches: tuple[PatchSpec, ...] | list[PatchSpec]) -> str:
    """Catalog text of ``patches``: ``start-end:mu`` items joined by ``;`` (exact round trip).

    Example
    -------
    >>> format_patches(((150.0, 300.0, 0.1), (520.0, math.inf, 0.5)))
    '150-300:0.1;520-inf:0.5'
    """
    return ";".join(f"{_fmt(a)}-{_fmt(b)}:{_fmt(m)}" for a, b, m in patches)


def _check_patches(items: list[tuple[str, float, float, float]], where: str) -> tuple[PatchSpec, ...]:
    """Range and overlap checks; ``items`` are (text, start, end, mu). Returns them sorted by start."""
    col = f"{where}, column 'patches'"
    for text, a, b, m in items:
        if not (math.isfinite(a) and a >= 0.0):
            raise CatalogError(f"{col}: item {text!r}: start {a:g} m must be a finite distance >= 0")
        if math.isnan(b) or not b > a:
            raise CatalogError(f"{col}: item {text!r}: end {b:g} m must exceed start {a:g} m")
        if not (0.0 < m <= 2.0):
            raise CatalogError(f"{col}: item {text!r}: mu {m:g} is outside (0, 2]")
    ordered = sorted(items, key=lambda it: it[1])
    for (t1, _, b1, _), (t2, a2, _, _) in zip(ordered, ordered[1:], strict=False):
        if a2 < b1:
            raise CatalogError(f"{col}: items {t1!r} and {t2!r} overlap (patches must not overlap)")
    return tuple((a, b, m) for _, a, b, m in ordered)


def parse_patches(value: Any, where: str = "patches") -> tuple[PatchSpec, ...]:
    """Validate a ``patches`` cell: text ``start-end:mu;...`` or a list of ``[start, end, mu]``.

    Parameters
    ----------
    value : str, list or None
        The cell; blank or None means no patches.
    where : str
        Source and row for messages (``"my.csv, row 3"``).

    Returns
    -------
    tuple of (start_m, end_m, mu)
        Sorted by start.

    Raises
    ------
    CatalogError
        Bad syntax, ``end <= start``, a negative start, ``mu`` outside (0, 2]
        or overlapping patches; the message names ``where``, the column and
        the item.

    Example
    -------
    >>> parse_patches("520-700:0.5; 150-300:0.1")
    ((150.0, 300.0, 0.1), (520.0, 700.0, 0.5))
    """
    col = f"{where}, column 'patches'"
    if _blank(value):
        return ()
    items: list[tuple[str, float, float, float]] = []
    if isinstance(value, (list, tuple)):
        for k, it in enumerate(value):
            text = repr(it)
            if (not isinstance(it, (list, tuple)) or len(it) != 3
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in it)):
                raise CatalogError(f"{col}: item {k + 1} ({text}) must be [start_m, end_m, mu] numbers")
            items.append((text, float(it[0]), float(it[1]), float(it[2])))
        return _check_patches(items, where)
    if not isinstance(value, str):
        raise CatalogError(f"{col}: {value!r} is neither text 'start-end:mu;...' nor a list of [start, end, mu]")
    for raw in value.split(";"):
        text = raw.strip()
        if not text:
            raise CatalogError(f"{col}: empty item in {value!r} (items are 'start-end:mu' separated by ';')")
        mt = _PATCH_RE.match(text)
        if mt is None:
            raise CatalogError(f"{col}: item {text!r} is not 'start-end:mu' (e.g. '150-300:0.1', "
                               f"distances in m >= 0, end may be 'inf')")
        try:
            m = float(mt.group(3))
        except ValueError:
            raise CatalogError(f"{col}: item {text!r}: mu {mt.group(3)!r} is not a number") from None
        items.append((text, float(mt.group(1)), float(mt.group(2)), m))
    return _check_patches(items, where)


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


def _default_run_id(split: str, surface: str, maneuver: str, speed: float | None, after: tuple[str, ...] = ()) -> str:
    tail = f"{int(round(speed)):03d}" if speed is not None else "na"
    changes = "".join(f"_{a}" for a in after)
    return f"{split}_{surface}_{maneuver}_{tail}{changes}"


def _scenario(row: dict[str, Any], index: int, where: str, lookup: MuToSurface) -> Scenario:
    unknown = set(row) - set(CATALOG_COLUMNS) - {"thesis_lstm_correct", "thesis_nw_correct"}
    if unknown:
        raise CatalogError(f"{where}: unknown column(s) {', '.join(sorted(unknown))}")
    maneuver = row.get("maneuver")
    if _blank(maneuver):
        raise CatalogError(f"{where}, column 'maneuver': required")
    maneuver = str(maneuver).strip()
    if maneuver not in ALL_MANEUVERS:
        raise CatalogError(
            f"{where}, column 'maneuver': unknown maneuver {maneuver!r}; expected one of {', '.join(ALL_MANEUVERS)}"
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
    patches = parse_patches(row.get("patches"), where)
    run_id = row.get("run_id")
    if _blank(run_id):
        after = tuple(Surface(int(lookup(p[2]))).label for p in patches)
        run_id = _default_run_id(split, surface.label, maneuver, speed, after)
    else:
        run_id = str(run_id).strip()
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
        patches=patches,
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
    def transitions(cls) -> Catalog:
        """Surface changes during every maneuver (``reference/transitions_catalog.csv``).

        Generated by :func:`roadsurface.simulator.transitions.transitions_catalog`;
        see that module for its design.
        """
        text = resources.files("roadsurface.data").joinpath(f"reference/{TRANSITIONS_FILE}").read_text()
        return cls.from_csv_text(text, "transitions")

    @classmethod
    def protocol(cls) -> Catalog:
        """The large balanced evaluation catalog (``reference/protocol_catalog.csv``).

        300 test, 240 train and 60 validation runs in blocks of three (one
        maneuver at one speed on ice, wet and dry); generated by
        :func:`roadsurface.simulator.protocol.protocol_catalog`, see that
        module for its design.

        Example
        -------
        >>> cat = Catalog.protocol()
        >>> len(cat.filter(split="test")), len(cat.filter(split="train")), len(cat.filter(split="val"))
        (300, 240, 60)
        """
        text = resources.files("roadsurface.data").joinpath(f"reference/{PROTOCOL_FILE}").read_text()
        return cls.from_csv_text(text, "protocol")

    @classmethod
    def load(cls, name_or_path: str | Path) -> Catalog:
        """A shipped catalog by name (:data:`BUILTIN_CATALOGS`: thesis, transitions, protocol), else a file path.

        Example
        -------
        >>> len(Catalog.load("transitions")) >= 60
        True
        """
        if str(name_or_path) == "thesis":
            return cls.thesis()
        if str(name_or_path) == "transitions":
            return cls.transitions()
        if str(name_or_path) == "protocol":
            return cls.protocol()
        return cls.read(name_or_path)
