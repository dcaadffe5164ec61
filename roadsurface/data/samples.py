"""The samples of one input, checked: :class:`CsvData`, :class:`ImportOptions`, :func:`check_samples`.

:func:`check_samples` runs every check of :mod:`~roadsurface.data.column_checks`
on the raw samples of one source (the columns of a CSV file, one signal of a
log) before anything is resampled, so problems name the CSV line or sample
number of the bad cell, and gives them back as :class:`CsvData`. It also checks
the time unit (with ``time_unit="auto"``, a median time step of 1 s or more
over at least :data:`TIME_UNIT_GUESS_MIN_ROWS` rows is an error: the time looks
like milliseconds, and no car log is that slow) and the run period
(:func:`check_period`: at least 2 samples, at most :data:`MAX_UPSAMPLING` times
upsampling). :class:`ImportOptions` says how every input is read and resampled.

Lenient repair
--------------
With ``lenient=True`` missing cells inside a column (at most ``max_gap``
consecutive, valid neighbours on both sides) are filled by linear
interpolation in time (labels: previous value), time gaps of at most
``max_gap`` missing samples are bridged by the resampler's interpolation, and
a truncated last line is dropped. All are warnings in the report; the repairs
are counted in the run's metadata.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from .channels import CHANNEL_BY_NAME
from .column_checks import (
    DEFAULT_MAX_GAP,
    check_gaps,
    check_labels,
    check_missing,
    check_range,
    check_time_order,
    missing_runs,
    parse_numeric,
)
from .column_map import LABEL_COLUMNS
from .problems import LocateFn, Problem, csv_locator
from .resampling import DEFAULT_PERIOD_S, METHODS
from .surfaces import Surface
from .units import TIME_UNIT_CHOICES, TIME_UNIT_DIVISORS

TIME_UNIT_GUESS_MIN_STEP_S = 1.0
"""With ``time_unit="auto"`` and no units row, a median step this long (s) is taken for milliseconds..."""
TIME_UNIT_GUESS_MIN_ROWS = 10
"""... when the file has at least this many rows (a hand-made file of a few rows may be anything)."""
MAX_UPSAMPLING = 100.0
"""The run period may be at most this many times finer than the input's median interval."""
MAX_RUN_SAMPLES = 10_000_000
"""Most samples one imported run may have (about 12 days at 10 Hz)."""
SURFACE_EXPECTED = "a surface label (ice, wet, dry, 0, 1 or 2)"
_SURFACE_WORDS = {s.label: float(int(s)) for s in Surface}


def _fmt(x: float) -> str:
    return f"{x:.6g}"


@dataclass(frozen=True)
class ImportOptions:
    """How input files (CSV, and through :mod:`~roadsurface.data.logformats` MDF4 and CAN logs) are read and resampled.

    Parameters
    ----------
    period_s : float
        Output sample period (s).
    mapping : mapping of str to str
        Column map, see :func:`~roadsurface.data.column_map.parse_mapping`.
    lenient : bool
        Repair small gaps and missing cells instead of refusing them.
    max_gap : int
        Longest repairable gap / run of missing cells, in samples.
    method : str
        ``"auto"``, ``"average"`` or ``"interpolate"`` (see :mod:`~roadsurface.data.resampling`).
    time_unit : str
        Unit of the time column: ``"s"``, ``"ms"``, ``"us"`` or ``"auto"``
        (a units row's unit, else seconds with the millisecond check of the
        module docstring). CSV only: MDF and CAN logs carry seconds.
    dbc : path, optional
        CAN database that decodes CAN logs (``--dbc``); default the shipped
        :data:`~roadsurface.data.logformats.DEFAULT_DBC`.
    """

    period_s: float = DEFAULT_PERIOD_S
    mapping: Mapping[str, str] = field(default_factory=dict)
    lenient: bool = False
    max_gap: int = DEFAULT_MAX_GAP
    method: str = "auto"
    time_unit: str = "auto"
    dbc: str | Path | None = None

    def __post_init__(self) -> None:
        if not (self.period_s > 0 and math.isfinite(self.period_s)):
            raise ValueError(f"--period must be a positive number of seconds, got {self.period_s}")
        if self.max_gap < 0:
            raise ValueError(f"--max-gap must be >= 0, got {self.max_gap}")
        if self.method not in METHODS:
            raise ValueError(f"resampling method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.time_unit not in TIME_UNIT_CHOICES:
            raise ValueError(f"--time-unit must be one of {', '.join(TIME_UNIT_CHOICES)}, got {self.time_unit!r}")


@dataclass
class CsvData:
    """Parsed, checked samples of one CSV file (or of one signal of a log, see :class:`~roadsurface.data.importer.LogSignal`).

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
    median_interval_s : float
        Median input interval (s).
    n_gaps, gap_samples : int
        Time gaps found and the samples they miss.
    time_unit : str
        Unit the time column was read in (``"s"``, ``"ms"``, ``"us"``).
    labels : dict
        Target name -> the column as written (``"yaw_rate (-> AVz)"``).
    first_data_line : int
        CSV line of the first sample (2, or 3 after a units row).
    locator : callable, optional
        0-based index -> ``(line, row)`` for problems; default the CSV lines
        from ``first_data_line`` (a log signal: sample numbers).
    """

    file: str
    time: npt.NDArray[np.float64]
    columns: dict[str, npt.NDArray[np.float64]]
    missing: dict[str, npt.NDArray[np.bool_]]
    ignored: list[str]
    median_interval_s: float
    n_gaps: int = 0
    gap_samples: int = 0
    time_unit: str = "s"
    labels: dict[str, str] = field(default_factory=dict)
    first_data_line: int = 2
    locator: LocateFn | None = None

    def locate(self) -> LocateFn:
        """The locator of this data's samples (see ``locator``)."""
        return self.locator or csv_locator(self.first_data_line)


def _guess_time_unit(median_s: float) -> str:
    """The unit that makes a median time step ``median_s`` (read as seconds) a car-log rate."""
    return "ms" if median_s <= 1000.0 else "us"


def check_samples(
    file: str,
    cells: Mapping[str, pd.Series],
    labels: Mapping[str, str],
    options: ImportOptions,
    locate: LocateFn,
    time_unit: str = "s",
    decimal_comma: bool = False,
) -> tuple[CsvData | None, list[Problem]]:
    """Every check of the raw samples of one source: the checks of ``read_csv``, for any source.

    Parameters
    ----------
    file : str
        The input, for the problems.
    cells : mapping
        Target name (``"time"``, a channel or an extra column) -> its samples
        in input order, as text (a CSV's cells) or numbers (NaN = missing);
        ``"time"`` is required for any data to come back.
    labels : mapping
        Target name -> the column or signal as written, for the problems.
    options : ImportOptions
        ``max_gap``, ``period_s``.
    locate : callable
        0-based index -> ``(line, row)``.
    time_unit : str
        Unit of the time samples (``"s"``, ``"ms"``, ``"us"``), or ``"auto"``:
        seconds, refused when the median step looks like milliseconds (see
        the module docstring).
    decimal_comma : bool
        Text cells may write ``0,25``.

    Returns
    -------
    CsvData or None, list of Problem
        The samples (``None`` without a usable time column); use them only
        when no problem is an error.
    """
    opts = options
    problems: list[Problem] = []
    columns: dict[str, npt.NDArray[np.float64]] = {}
    missing: dict[str, npt.NDArray[np.bool_]] = {}
    for tgt, col in cells.items():
        col_label = labels.get(tgt, tgt)
        parsed, probs = parse_numeric(col, file, col_label, locate,
                                      labels=_SURFACE_WORDS if tgt == "surface" else None,
                                      decimal_comma=decimal_comma,
                                      expected=SURFACE_EXPECTED if tgt == "surface" else "a number")
        problems += probs
        problems.extend(check_missing(parsed.missing, file, col_label, locate, opts.max_gap,
                                      repairable_allowed=tgt != "time"))
        if tgt in CHANNEL_BY_NAME:
            problems.extend(check_range(parsed.values, tgt, file, col_label, locate))
        elif tgt in LABEL_COLUMNS:
            problems.extend(check_labels(parsed.values, tgt, file, col_label, locate))
        columns[tgt] = parsed.values
        missing[tgt] = parsed.missing
    if "time" not in columns:
        return None, problems
    names = {k: labels.get(k, k) for k in cells}
    unit_used = "s" if time_unit == "auto" else time_unit
    t = columns.pop("time") / TIME_UNIT_DIVISORS[unit_used]
    missing.pop("time")
    tcol = names["time"]
    order = check_time_order(t, file, tcol, locate)
    problems.extend(order)
    med, n_gaps, gap_samples = float("nan"), 0, 0
    if not order and np.all(np.isfinite(t)):
        med = float(np.median(np.diff(t)))
        if time_unit == "auto" and med >= TIME_UNIT_GUESS_MIN_STEP_S and len(t) >= TIME_UNIT_GUESS_MIN_ROWS:
            guess = _guess_time_unit(med)
            problems.extend([Problem(
                file, "time_unit",
                f"the median time step is {_fmt(med)} s over {len(t)} rows, slower than any car log: the time "
                f"looks like {'milliseconds' if guess == 'ms' else 'microseconds'}; pass --time-unit {guess} "
                "(or --time-unit s to accept seconds)", tcol)])
        else:
            gaps, gap_problems = check_gaps(t, file, tcol, locate, opts.max_gap)
            problems.extend(gap_problems)
            n_gaps, gap_samples = len(gaps), sum(g.missing_samples for g in gaps)
            problems.extend(check_period(t, med, opts.period_s, file, tcol))
    return CsvData(file, t, columns, missing, [], med, n_gaps, gap_samples, unit_used, names,
                   locator=locate), problems


def check_period(t: npt.NDArray[np.float64], median_s: float, period_s: float, file: str,
                 column: str) -> list[Problem]:
    """``--period`` against the input: at least 2 output samples, at most 100x upsampling."""
    span = float(t[-1] - t[0])
    n_out = math.floor(span / period_s + 1e-9) + 1 if math.isfinite(span / period_s) else math.inf
    if n_out > MAX_RUN_SAMPLES:
        return [Problem(file, "period", f"the data span {_fmt(span)} s, which at --period {_fmt(period_s)} s gives "
                        f"{n_out:.3g} samples, more than the {MAX_RUN_SAMPLES:,} one run may have; check the time "
                        "column (and --time-unit, --period)", column)]
    if n_out < 2:
        return [Problem(file, "period", f"the data span {_fmt(span)} s, which at --period {_fmt(period_s)} s gives "
                        f"{n_out} sample; a run needs at least 2 (use a shorter --period or a longer log)", column)]
    if median_s > MAX_UPSAMPLING * period_s * (1 + 1e-9):
        return [Problem(file, "period", f"--period {_fmt(period_s)} s is {median_s / period_s:.4g}x finer than the "
                        f"input's median interval {_fmt(median_s)} s; upsampling by more than {MAX_UPSAMPLING:g}x "
                        f"is refused (use --period {_fmt(median_s / MAX_UPSAMPLING)} or more)", column)]
    return []


# ----------------------------------------------------------------------------- lenient repair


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
