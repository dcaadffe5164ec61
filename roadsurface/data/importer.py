"""Import CSV exports (CarSim) and test-drive logs as runs in the run format.

Input
-----
A CSV file with a header line of column names, optionally followed by a units
line, then one line per sample. CarSim's CSV export writes exactly this: a
``Time`` column in seconds and one column per output variable under CarSim's
short names (``AVy_L1``, ``Ax_SM``, ...) in CarSim's units, which are the
units of Table 5.1 (rpm, deg/s, g, Nm, deg, km/h). Other columns of the export
(``X_o``, ``Yaw``, ...) are ignored and listed in the report.

* The time column may be called ``Time`` (CarSim), ``time`` or ``TIME``; ``T``
  is accepted as time only when none of those is present. Time is in seconds.
* The 15 channels of :data:`~roadsurface.data.channels.CHANNEL_NAMES` are
  required, under their exact names or renamed with a column map
  (``--map yaw_rate=AVz``; ``--map NAME=-`` drops a column).
* Optional extra columns, kept in the run: :data:`EXTRA_COLUMNS` (ground-truth
  ``mu`` and ``surface`` (0/1/2 or ice/wet/dry), ``throttle``, ``brake``, ``x``,
  ``y``).
* A units line is recognised when the time column's cell on line 2 is a time
  unit (``s``, ``sec``, ``(s)``, ``[s]``...). Its units must then match Table
  5.1 (aliases such as ``N-m`` for ``Nm`` or ``kph`` for ``km/h`` are
  accepted); no unit conversion is done on import.
* Comma-separated; semicolon or tab when the header holds no comma.

Every check of :mod:`roadsurface.data.validation` runs on the raw samples
before anything is resampled, so problems name the CSV line of the bad cell.

Resampling (to the run period, default 0.1 s)
---------------------------------------------
The output grid starts at the first input time: ``t_k = t_0 + k P`` for every
``t_k <= t_end``. The method is chosen from the median input interval ``dt``:

``average`` (``dt <= P / 2``, i.e. at least two input samples per output period)
    Anti-aliased decimation by a centred box filter. Each output value is the
    time average of the input over ``[t_k - P/2, t_k + P/2]``, computed exactly
    as the integral of the piecewise-linear interpolant of the samples (running
    trapezoid sum) divided by the interval length. The box filter has zero
    phase (no delay), passes a linear signal unchanged, and has nulls at
    multiples of ``1 / P`` (10, 20, ... Hz for 0.1 s), so wheel and engine
    vibration at those frequencies does not alias into the 10 Hz run; a sine
    of frequency ``f`` is scaled by ``sinc(f P)``. Because the average is
    time-weighted, it stays correct for jittered or irregular fast logs. At
    the two ends of the run the interval is shrunk symmetrically to stay
    inside the data (the very first sample is the input value at ``t_0``).

``interpolate`` (``dt > P / 2``: rates near, at or below the output rate)
    Linear interpolation of the samples at ``t_k``. There is nothing to
    anti-alias; a log already at the run period on the same grid is copied.

Ground-truth labels (``mu``, ``surface``) are never averaged: each output sample
takes the last input sample at or before ``t_k``, so a label is always a value
that was in the log.

Lenient repair
--------------
With ``lenient=True`` missing cells inside a column (at most ``max_gap``
consecutive, valid neighbours on both sides) are filled by linear
interpolation in time (labels: previous value), and time gaps of at most
``max_gap`` missing samples are bridged by the resampler's interpolation.
Both are counted in the report's warnings and the run's metadata.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import re
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from .catalog import MANEUVERS
from .channels import CHANNEL_BY_NAME, CHANNEL_NAMES
from .runs import Run, RunMetadata, write_runs
from .surfaces import Surface
from .validation import (
    DEFAULT_MAX_GAP,
    DataValidationError,
    Problem,
    ValidationReport,
    check_gaps,
    check_labels,
    check_missing,
    check_range,
    check_time_order,
    csv_locator,
    missing_runs,
    parse_numeric,
    validate_run,
)

DEFAULT_PERIOD_S = 0.1
"""Run sample period of the thesis (Section 5.1)."""

TIME_NAMES = ("Time", "time", "TIME")
"""Header names read as the time column (CarSim writes ``Time``)."""
TIME_FALLBACK = "T"
"""Read as time only when no name of :data:`TIME_NAMES` is present."""

EXTRA_COLUMNS: tuple[str, ...] = ("mu", "surface", "throttle", "brake", "x", "y")
"""Optional columns kept in the run besides time and the 15 channels."""
LABEL_COLUMNS = frozenset({"mu", "surface"})
"""Extra columns resampled by sample-and-hold, never averaged."""

DROP = "-"
"""Column-map target that drops a column (``--map NAME=-``)."""

METHODS = ("auto", "average", "interpolate")

TIME_UNITS = frozenset({"s", "sec", "secs", "second", "seconds"})
_UNIT_ALIASES: dict[str, frozenset[str]] = {
    "rpm": frozenset({"rpm", "rev/min", "1/min"}),
    "deg/s": frozenset({"deg/s", "deg/sec", "°/s", "degrees/s", "deg/s."}),
    "g": frozenset({"g", "g's", "gs"}),
    "Nm": frozenset({"nm", "n-m", "n*m", "n.m", "n·m", "n m"}),
    "deg": frozenset({"deg", "degree", "degrees", "°"}),
    "km/h": frozenset({"km/h", "kph", "km/hr", "kmh", "km/h."}),
}
_SURFACE_WORDS = {s.label: float(int(s)) for s in Surface}
_RUN_ID_BAD = re.compile(r"[^A-Za-z0-9_.+-]+")


def _norm_unit(u: str) -> str:
    return u.strip().strip("[]()").strip().lower()


def unit_matches(found: str, unit: str) -> bool:
    """Whether a unit written in a CSV units row means the channel unit ``unit``."""
    f = _norm_unit(found)
    return f == unit.lower() or f in _UNIT_ALIASES.get(unit, frozenset())


def parse_mapping(items: Iterable[str]) -> dict[str, str]:
    """Parse ``NAME=CHANNEL`` column-map items.

    ``NAME`` is a column of the input file; ``CHANNEL`` one of the 15
    channels, ``time``, an extra column (:data:`EXTRA_COLUMNS`) or ``-`` to
    drop the column.

    Examples
    --------
    >>> parse_mapping(["yaw_rate=AVz", "t=time"])
    {'yaw_rate': 'AVz', 't': 'time'}
    """
    allowed = {"time", *CHANNEL_NAMES, *EXTRA_COLUMNS, DROP}
    out: dict[str, str] = {}
    for item in items:
        name, sep, target = item.partition("=")
        name, target = name.strip(), target.strip()
        if not sep or not name or not target:
            raise ValueError(f"--map {item!r}: expected NAME=CHANNEL, e.g. yaw_rate=AVz")
        if target not in allowed:
            raise ValueError(
                f"--map {item!r}: {target!r} is not a channel; use one of time, "
                f"{', '.join(CHANNEL_NAMES)}, {', '.join(EXTRA_COLUMNS)} or - (drop)"
            )
        if name in out:
            raise ValueError(f"--map: column {name!r} is mapped twice")
        out[name] = target
    return out


def sanitise_run_id(stem: str) -> str:
    """A valid run id from a file stem: runs of other characters become ``_``.

    Examples
    --------
    >>> sanitise_run_id("DLC 120 km/h (dry)")
    'DLC_120_km_h_dry'
    """
    s = _RUN_ID_BAD.sub("_", stem).strip("_.+-")
    return s or "run"


@dataclass(frozen=True)
class ImportOptions:
    """How CSV files are read and resampled.

    Parameters
    ----------
    period_s : float
        Output sample period (s).
    mapping : mapping of str to str
        Column map, see :func:`parse_mapping`.
    lenient : bool
        Repair small gaps and missing cells instead of refusing them.
    max_gap : int
        Longest repairable gap / run of missing cells, in samples.
    method : str
        ``"auto"``, ``"average"`` or ``"interpolate"`` (see the module docstring).
    """

    period_s: float = DEFAULT_PERIOD_S
    mapping: Mapping[str, str] = field(default_factory=dict)
    lenient: bool = False
    max_gap: int = DEFAULT_MAX_GAP
    method: str = "auto"

    def __post_init__(self) -> None:
        if not (self.period_s > 0 and math.isfinite(self.period_s)):
            raise ValueError(f"--period must be a positive number of seconds, got {self.period_s}")
        if self.max_gap < 0:
            raise ValueError(f"--max-gap must be >= 0, got {self.max_gap}")
        if self.method not in METHODS:
            raise ValueError(f"resampling method must be one of {', '.join(METHODS)}, got {self.method!r}")


@dataclass
class CsvData:
    """Parsed, checked samples of one CSV file.

    Attributes
    ----------
    file : str
        The file.
    time : ndarray
        Sample times (s).
    columns : dict
        Target name (channel or extra) -> values; NaN where missing.
    missing : dict
        Target name -> mask of missing cells.
    ignored : list of str
        Header names not used.
    """

    file: str
    time: npt.NDArray[np.float64]
    columns: dict[str, npt.NDArray[np.float64]]
    missing: dict[str, npt.NDArray[np.bool_]]
    ignored: list[str]
    median_interval_s: float
    n_gaps: int = 0
    gap_samples: int = 0


def _delimiter(header_line: str) -> str:
    if "," in header_line:
        return ","
    for d in (";", "\t"):
        if d in header_line:
            return d
    return ","


def _too_wide(lines: list[str], delim: str, n_fields: int) -> list[tuple[int, int]]:
    """``(index, fields)`` of lines with more fields than the header (quotes respected)."""
    out = []
    for i, line in enumerate(lines):
        k = line.count(delim) + 1
        if k > n_fields and '"' in line:
            k = len(next(csv.reader([line], delimiter=delim), []))
        if k > n_fields:
            out.append((i, k))
    return out


def _resolve_columns(
    header: list[str], mapping: Mapping[str, str], file: str
) -> tuple[dict[str, list[int]], list[str], list[Problem]]:
    """Target name -> header indices, ignored names, problems (mapping, missing, duplicate)."""
    problems: list[Problem] = []
    for name in mapping:
        if name not in header:
            problems.append(Problem(file, "mapping", f"--map {name}={mapping[name]}: the file has no column {name!r}",
                                    name, 1, None))
    targets: dict[str, list[int]] = defaultdict(list)
    ignored: list[str] = []
    has_time = any(h in TIME_NAMES and h not in mapping for h in header) or "time" in mapping.values()
    for j, h in enumerate(header):
        if h in mapping:
            tgt = mapping[h]
        elif h in CHANNEL_BY_NAME or h in EXTRA_COLUMNS:
            tgt = h
        elif h in TIME_NAMES or (h == TIME_FALLBACK and not has_time):
            tgt = "time"
        else:
            tgt = DROP
        if tgt == DROP:
            if h and h not in mapping:
                ignored.append(h)
        else:
            targets[tgt].append(j)

    def label(j: int) -> str:
        h = header[j]
        return f"{h} (-> {mapping[h]})" if h in mapping else h

    for tgt, cols in targets.items():
        if len(cols) > 1:
            listed = " and ".join(f"{header[j]!r} (column {j + 1})" for j in cols)
            problems.append(Problem(file, "duplicate_channel", f"columns {listed} both give {tgt}",
                                    ", ".join(dict.fromkeys(label(j) for j in cols)), 1, None))
    unused_lower = {h.lower(): h for h in ignored}
    for name in ("time", *CHANNEL_NAMES):
        if name not in targets:
            hint = ""
            if name == "time":
                hint = f"; name it {' / '.join(TIME_NAMES)} or map it (--map NAME=time)"
            elif name.lower() in unused_lower:
                near = unused_lower[name.lower()]
                hint = f"; did you mean {near!r}? (--map {near}={name})"
            else:
                hint = f"; rename a column with --map NAME={name}"
            problems.append(Problem(file, "missing_channel", f"required channel {name} is missing{hint}",
                                    name, 1, None))
    return dict(targets), ignored, problems


def read_csv(path: str | Path, options: ImportOptions | None = None) -> tuple[CsvData | None, ValidationReport]:
    """Read one CSV file and run every check on its raw samples.

    Parameters
    ----------
    path : path
        The CSV file.
    options : ImportOptions, optional
        Column map, lenient, max gap.

    Returns
    -------
    CsvData or None, ValidationReport
        The samples (``None`` when the file cannot be parsed far enough to
        check its values) and everything found. Use the data only when
        ``report.ok``.
    """
    opts = options or ImportOptions()
    p = Path(path)
    file = str(path)
    report = ValidationReport(file, lenient=opts.lenient)

    def stop(code: str, msg: str, line: int | None = None) -> tuple[None, ValidationReport]:
        report.extend([Problem(file, code, msg, line=line)])
        return None, report

    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        return stop("unreadable", "no such file")
    except (OSError, UnicodeDecodeError) as exc:
        return stop("unreadable", f"cannot read the file as UTF-8 text ({exc})")
    if not text.strip():
        return stop("empty", "the file is empty")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    delim = _delimiter(lines[0])
    header = [h.strip() for h in next(csv.reader([lines[0]], delimiter=delim))]
    if not any(header):
        return stop("empty", "line 1 holds no column names", 1)
    targets, ignored, problems = _resolve_columns(header, opts.mapping, file)
    report.extend(problems)
    if ignored:
        report.notes.append(f"ignored {len(ignored)} column(s): {', '.join(ignored[:8])}"
                            + (", ..." if len(ignored) > 8 else ""))

    first_data_line = 2
    units: list[str] | None = None
    if len(lines) > 1 and "time" in targets and len(targets["time"]) == 1:
        cells = next(csv.reader([lines[1]], delimiter=delim), [])
        jt = targets["time"][0]
        if jt < len(cells) and _norm_unit(cells[jt]) in TIME_UNITS:
            units = [c.strip() for c in cells]
            first_data_line = 3
    if units is not None:
        for tgt, cols in targets.items():
            if tgt not in CHANNEL_BY_NAME or len(cols) != 1 or cols[0] >= len(units):
                continue
            found, expected = units[cols[0]], CHANNEL_BY_NAME[tgt].unit
            if found and not unit_matches(found, expected):
                report.extend([Problem(file, "unit", f"unit {found!r} is not {tgt}'s unit {expected} (Table 5.1); "
                                       "convert the column first", header[cols[0]], 2, None, found)])

    data_lines = lines[first_data_line - 1:]
    n = len(data_lines)
    while n and not data_lines[n - 1].strip():  # trailing blank lines are harmless
        n -= 1
    if n == 0:
        return stop("empty", "the file has a header but no data rows")
    if n < 2:
        return stop("empty", "only 1 data row; at least 2 samples are needed to know the sample rate",
                    first_data_line)
    wide = _too_wide(data_lines[:n], delim, len(header))
    if wide:
        more = f" (and {len(wide) - 1} more such line(s))" if len(wide) > 1 else ""
        i, k = wide[0]
        return stop("parse", f"{k} fields where the header has {len(header)}{more}", first_data_line + i)
    used = sorted({j for cols in targets.values() for j in cols})
    if not used:
        return None, report
    df = pd.read_csv(
        io.StringIO("\n".join(data_lines[:n])), sep=delim, header=None, names=list(range(len(header))),
        usecols=used, index_col=False, dtype=object, keep_default_na=False, skip_blank_lines=False,
    )
    if len(df) != n:  # quoted line breaks; line numbers would be wrong
        return stop("parse", "quoted fields spanning lines are not supported", first_data_line)

    locate = csv_locator(first_data_line)
    columns: dict[str, npt.NDArray[np.float64]] = {}
    missing: dict[str, npt.NDArray[np.bool_]] = {}
    labels: dict[str, str] = {}
    for tgt, cols in targets.items():
        j = cols[0]
        col_label = f"{header[j]} (-> {tgt})" if header[j] != tgt and header[j] not in TIME_NAMES else header[j]
        labels[tgt] = col_label
        parsed, probs = parse_numeric(df[j], file, col_label, locate,
                                      labels=_SURFACE_WORDS if tgt == "surface" else None)
        report.extend(probs)
        report.extend(check_missing(parsed.missing, file, col_label, locate, opts.max_gap,
                                    repairable_allowed=tgt != "time"))
        if tgt in CHANNEL_BY_NAME:
            report.extend(check_range(parsed.values, tgt, file, col_label, locate))
        elif tgt in LABEL_COLUMNS:
            report.extend(check_labels(parsed.values, tgt, file, col_label, locate))
        columns[tgt] = parsed.values
        missing[tgt] = parsed.missing
    if "time" not in columns:
        return None, report
    t = columns.pop("time")
    missing.pop("time")
    tcol = labels["time"]
    order = check_time_order(t, file, tcol, locate)
    report.extend(order)
    med, n_gaps, gap_samples = float("nan"), 0, 0
    if not order and np.all(np.isfinite(t)):
        gaps, gap_problems = check_gaps(t, file, tcol, locate, opts.max_gap)
        report.extend(gap_problems)
        med = float(np.median(np.diff(t)))
        n_gaps, gap_samples = len(gaps), sum(g.missing_samples for g in gaps)
    report.problems.sort(key=lambda q: (q.line or 0, q.row or 0))
    return CsvData(file, t, columns, missing, ignored, med, n_gaps, gap_samples), report


# ----------------------------------------------------------------------------- resampling


def output_times(t0: float, t_end: float, period_s: float) -> npt.NDArray[np.float64]:
    """The run grid ``t0 + k * period_s`` for every point not after ``t_end``."""
    k = int(math.floor((t_end - t0) / period_s + 1e-9)) + 1
    return np.round(t0 + np.arange(k) * period_s, 9)


def box_average(
    t: npt.NDArray[np.float64],
    x: npt.NDArray[np.float64],
    centres: npt.NDArray[np.float64],
    half_width: float,
) -> npt.NDArray[np.float64]:
    """Time average of the piecewise-linear interpolant of ``(t, x)`` over ``[c - h, c + h]``.

    The interval is shrunk symmetrically where it would leave ``[t[0], t[-1]]``;
    where it shrinks to a point the interpolated value is returned.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Strictly increasing sample times.
    x : ndarray, shape (n,) or (n, c)
        Samples.
    centres : ndarray, shape (k,)
        Output times within ``[t[0], t[-1]]``.
    half_width : float
        ``h``, half the averaging interval (``P / 2`` for period ``P``).

    Returns
    -------
    ndarray, shape (k,) or (k, c)
        Averages.

    Examples
    --------
    A ramp passes unchanged; a sine at the filter's null frequency vanishes:

    >>> t = np.arange(101) * 0.01
    >>> box_average(t, 2 * t, np.array([0.5]), 0.05).round(12).tolist()
    [1.0]
    >>> bool(abs(box_average(t, np.sin(2 * np.pi * 10 * t), np.array([0.5]), 0.05)[0]) < 1e-12)
    True
    """
    tt = np.asarray(t, dtype=np.float64)
    xx = np.asarray(x, dtype=np.float64)
    one_d = xx.ndim == 1
    if one_d:
        xx = xx[:, None]
    c = np.asarray(centres, dtype=np.float64)
    dt = np.diff(tt)
    # running integral of the interpolant at the knots (trapezoid rule is exact for it)
    knots = np.concatenate([np.zeros((1, xx.shape[1])), np.cumsum(0.5 * (xx[1:] + xx[:-1]) * dt[:, None], axis=0)])
    slope = (xx[1:] - xx[:-1]) / dt[:, None]

    def integral(tau: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        i = np.clip(np.searchsorted(tt, tau, side="right") - 1, 0, len(tt) - 2)
        s = (tau - tt[i])[:, None]
        return knots[i] + xx[i] * s + 0.5 * slope[i] * s * s

    h = np.clip(np.minimum(half_width, np.minimum(c - tt[0], tt[-1] - c)), 0.0, None)
    wide = h > 1e-6 * half_width
    hs = np.where(wide, h, 1.0)
    avg = (integral(c + hs) - integral(c - hs)) / (2.0 * hs)[:, None]
    point = np.column_stack([np.interp(c, tt, xx[:, j]) for j in range(xx.shape[1])])
    out = np.where(wide[:, None], avg, point)
    return out[:, 0] if one_d else out


def sample_and_hold(
    t: npt.NDArray[np.float64], x: npt.NDArray[np.float64], at: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Value of the last sample at or before each time of ``at`` (the first sample before ``t[0]``)."""
    tol = 1e-9 * max(1.0, float(np.max(np.abs(t))))
    i = np.clip(np.searchsorted(t, at + tol, side="right") - 1, 0, len(t) - 1)
    return np.asarray(x, dtype=np.float64)[i]


def choose_method(median_interval_s: float, period_s: float, method: str = "auto") -> str:
    """``"average"`` when there are at least two input samples per output period, else ``"interpolate"``."""
    if method != "auto":
        return method
    return "average" if median_interval_s <= 0.5 * period_s * (1 + 1e-9) else "interpolate"


def resample(
    t: npt.NDArray[np.float64],
    columns: Mapping[str, npt.NDArray[np.float64]],
    period_s: float = DEFAULT_PERIOD_S,
    method: str = "auto",
) -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]], str]:
    """Resample complete columns (no NaN) onto the run grid (see the module docstring).

    Returns
    -------
    ndarray, dict, str
        Output times, resampled columns, the method used.
    """
    med = float(np.median(np.diff(t)))
    used = choose_method(med, period_s, method)
    grid = output_times(float(t[0]), float(t[-1]), period_s)
    signals = [k for k in columns if k not in LABEL_COLUMNS]
    out: dict[str, npt.NDArray[np.float64]] = {}
    if signals:
        block = np.column_stack([columns[k] for k in signals])
        if used == "average":
            res = box_average(t, block, grid, 0.5 * period_s)
        else:
            res = np.column_stack([np.interp(grid, t, block[:, j]) for j in range(block.shape[1])])
        out.update({k: res[:, j] for j, k in enumerate(signals)})
    for k in columns:
        if k in LABEL_COLUMNS:
            out[k] = sample_and_hold(t, columns[k], grid)
    return grid, out, used


def repair_missing(data: CsvData) -> int:
    """Fill missing cells in place (linear in time; labels: previous value). Returns the count."""
    filled = 0
    for name, mask in data.missing.items():
        if not mask.any():
            continue
        v = data.columns[name]
        ok = ~mask
        if name in LABEL_COLUMNS:
            for a, b in missing_runs(mask):
                v[a:b] = v[a - 1]
        else:
            v[mask] = np.interp(data.time[mask], data.time[ok], v[ok])
        filled += int(mask.sum())
    return filled


# ----------------------------------------------------------------------------- import


@dataclass(frozen=True)
class RunInfo:
    """Metadata the user gives on import (``--surface``, ``--mu``, ``--maneuver`` ...)."""

    run_id: str | None = None
    source: str = "carsim"
    surface: str | None = None
    mu: float | None = None
    maneuver: str | None = None
    target_speed_kmh: float | None = None
    vehicle: str | None = None

    def __post_init__(self) -> None:
        if self.surface is not None and self.mu is not None:
            raise ValueError("give --surface or --mu, not both")
        if self.surface is not None:
            Surface.parse(self.surface)
        if self.mu is not None and not (0.0 < self.mu <= 2.0):
            raise ValueError(f"--mu must lie in (0, 2], got {self.mu}")
        if self.maneuver is not None and self.maneuver not in MANEUVERS:
            raise ValueError(f"--maneuver {self.maneuver!r}: expected one of {', '.join(MANEUVERS)}")
        if self.target_speed_kmh is not None and not (0.0 < self.target_speed_kmh <= 400.0):
            raise ValueError(f"--target-speed must lie in (0, 400] km/h, got {self.target_speed_kmh}")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def import_csv(
    path: str | Path, options: ImportOptions | None = None, info: RunInfo | None = None
) -> tuple[Run | None, ValidationReport]:
    """Read, check, (when lenient) repair and resample one CSV file into a run.

    Parameters
    ----------
    path : path
        The CSV file.
    options : ImportOptions, optional
        Reading and resampling options.
    info : RunInfo, optional
        Metadata; the run id defaults to the sanitised file stem.

    Returns
    -------
    Run or None, ValidationReport
        The run (``None`` when the report has errors) and the report.

    Examples
    --------
    >>> import tempfile, os
    >>> from roadsurface.data.channels import CHANNEL_NAMES
    >>> d = tempfile.mkdtemp(); f = os.path.join(d, "dlc.csv")
    >>> rows = [",".join(["Time", *CHANNEL_NAMES])]
    >>> rows += [",".join([f"{i / 100:.2f}"] + ["0"] * 15) for i in range(101)]
    >>> _ = open(f, "w").write("\\n".join(rows))
    >>> run, report = import_csv(f, info=RunInfo(surface="dry"))
    >>> run.n_samples, run.meta.sample_period_s, report.ok
    (11, 0.1, True)
    """
    opts = options or ImportOptions()
    meta_in = info or RunInfo()
    data, report = read_csv(path, opts)
    if data is None or not report.ok:
        return None, report
    filled = repair_missing(data) if opts.lenient else 0
    if filled or data.n_gaps:
        report.notes.append(
            f"repaired {filled} missing cell(s) by interpolation and bridged {data.n_gaps} time gap(s) "
            f"({data.gap_samples} missing sample(s)); --max-gap {opts.max_gap}"
        )
    grid, cols, used = resample(data.time, data.columns, opts.period_s, opts.method)
    frame: dict[str, Any] = {"time": grid}
    frame.update({c: cols[c] for c in CHANNEL_NAMES})
    for extra in EXTRA_COLUMNS:
        if extra in cols:
            frame[extra] = cols[extra].astype(np.int64) if extra == "surface" else cols[extra]
    p = Path(path)
    meta = RunMetadata(
        run_id=meta_in.run_id or sanitise_run_id(p.stem),
        sample_period_s=opts.period_s,
        source=meta_in.source,
        maneuver=meta_in.maneuver,
        target_speed_kmh=meta_in.target_speed_kmh,
        surface=meta_in.surface,
        mu=meta_in.mu,
        vehicle=meta_in.vehicle,
        extra={
            "imported_from": p.name,
            "source_sha256": _sha256(p),
            "input_samples": len(data.time),
            "input_median_interval_s": data.median_interval_s,
            "resample_method": used,
            "column_map": dict(opts.mapping),
            "repaired_cells": filled,
            "bridged_gaps": data.n_gaps,
        },
    )
    run = Run(meta, pd.DataFrame(frame))
    own = validate_run(run, str(p))
    if own:  # the resampler must produce a valid run; anything else is a bug worth seeing
        raise AssertionError(f"{p}: resampled run failed validation: {own[0]}")
    return run, report


@dataclass
class ImportResult:
    """What :func:`import_files` wrote and what it found."""

    paths: list[Path]
    runs: list[Run]
    reports: list[ValidationReport]


def import_files(
    files: Sequence[str | Path],
    out: str | Path,
    options: ImportOptions | None = None,
    info: RunInfo | None = None,
    force: bool = False,
    iterate: Callable[[Sequence[str | Path]], Iterable[str | Path]] | None = None,
) -> ImportResult:
    """Import CSV files into the run folder ``out``: all or nothing.

    Every file is read and checked first; if any has an error (or two files
    would give the same run id) a :class:`DataValidationError` listing every
    problem is raised and nothing is written. Then the runs are written with
    :func:`~roadsurface.data.runs.write_runs` (atomic; existing run files are
    refused without ``force``, raising
    :class:`~roadsurface._io.OutputExistsError` before any write).

    Parameters
    ----------
    files : sequence of path
        CSV files.
    out : path
        Run folder (created when needed).
    options, info : optional
        See :func:`import_csv`. ``info.run_id`` requires a single file.
    force : bool
        Overwrite existing runs of the same ids.
    iterate : callable, optional
        Wraps the file list for progress display.
    """
    if not files:
        raise ValueError("no input files given")
    meta_in = info or RunInfo()
    if meta_in.run_id is not None and len(files) > 1:
        raise ValueError("--run-id names one run; give a single FILE or leave it out")
    reports: list[ValidationReport] = []
    runs: list[Run] = []
    for f in (iterate or (lambda x: x))(files):
        run, report = import_csv(f, options, meta_in)
        reports.append(report)
        if run is not None:
            runs.append(run)
    by_id: dict[str, list[str]] = defaultdict(list)
    for r, rep in zip(runs, [rep for rep in reports if rep.ok], strict=True):
        by_id[r.run_id].append(rep.file)
    for rid, fs in by_id.items():
        if len(fs) > 1:
            for rep in reports:
                if rep.file in fs:
                    rep.extend([Problem(rep.file, "duplicate_run", f"run id {rid!r} also comes from "
                                        f"{', '.join(x for x in fs if x != rep.file)}; rename a file or import separately")])
    if any(not r.ok for r in reports):
        raise DataValidationError(reports)
    paths = write_runs(runs, out, force=force)
    return ImportResult(paths, runs, reports)
