"""Checks of one column's raw samples: numbers, missing cells, time order and gaps, ranges, labels.

They run on every column of a CSV file and every signal of a log before
anything is resampled (:func:`~roadsurface.data.samples.check_samples`), and
on the columns of a run file (:mod:`~roadsurface.data.run_checks`). Each
returns :class:`~roadsurface.data.problems.Problem` objects (the codes are
listed in :mod:`~roadsurface.data.problems`): at most
:data:`~roadsurface.data.problems.MAX_REPORTS_PER_KIND` per column and kind,
then one summary that counts the rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from .channels import CHANNEL_BY_NAME
from .problems import LocateFn, Problem, _cap_places, _cell_problems, _fmt
from .surfaces import N_SURFACES

DEFAULT_MAX_GAP = 3
"""Default longest repairable gap, in samples (``--max-gap``)."""
MU_RANGE = (0.0, 2.0)
"""Ground-truth friction must lie in ``(0, 2]`` (as :class:`~roadsurface.data.runs.RunMetadata`)."""
MISSING_TOKENS = frozenset({"", "nan", "na", "n/a", "null", "none"})
"""Cell texts read as a missing value (case-insensitive, after stripping spaces)."""
_GAP_FACTOR = 1.5  # an interval longer than 1.5 x the median interval has >= 1 missing sample


# ----------------------------------------------------------------------------- cells


@dataclass
class NumericColumn:
    """A column parsed from text.

    Attributes
    ----------
    values : ndarray of float64
        Parsed numbers; NaN where a cell is missing or not a number.
    missing : ndarray of bool
        Empty / NaN-like cells (see :data:`MISSING_TOKENS`).
    """

    values: npt.NDArray[np.float64]
    missing: npt.NDArray[np.bool_]


def parse_numeric(
    cells: pd.Series,
    file: str,
    column: str,
    locate: LocateFn,
    labels: dict[str, float] | None = None,
    decimal_comma: bool = False,
    expected: str = "a number",
) -> tuple[NumericColumn, list[Problem]]:
    """Parse text cells as numbers and report non-numeric and infinite cells.

    Parameters
    ----------
    cells : pandas.Series
        The column's cells as text (NaN for fields absent from short lines).
    file, column : str
        For the problems' messages.
    locate : callable
        0-based index -> ``(line, row)``.
    labels : dict, optional
        Words accepted in place of numbers (case-insensitive), e.g. surface
        names ``{"ice": 0, "wet": 1, "dry": 2}``.
    decimal_comma : bool
        Read ``0,25`` as 0.25 (a cell holding no ``.``).
    expected : str
        What a cell should be, for the message ``"'x' is not <expected>"``.

    Returns
    -------
    NumericColumn, list of Problem
        Parsed values and the ``non_numeric`` / ``infinite`` problems.
        Missing cells are *not* reported here; see :func:`check_missing`.
    """
    raw_cells = cells.to_numpy(dtype=object)
    values = _to_float(raw_cells)
    missing = np.zeros(len(raw_cells), dtype=bool)
    undecided = np.flatnonzero(np.isnan(values))  # only these need a look at their text
    if undecided.size:
        sub = pd.Series(raw_cells[undecided], dtype=object)
        text = sub.where(sub.notna(), "").astype(str).str.strip()
        lower = text.str.lower()
        miss = lower.isin(MISSING_TOKENS).to_numpy(dtype=bool)
        missing[undecided] = miss
        if decimal_comma:
            comma = (text.str.contains(",", regex=False) & ~text.str.contains(".", regex=False)).to_numpy(dtype=bool)
            if comma.any():
                conv = _to_float(text.str.replace(",", ".", regex=False).to_numpy(dtype=object))
                values[undecided] = np.where(comma & ~miss, conv, np.nan)
        if labels:
            mapped = lower.map(labels)
            use = mapped.notna().to_numpy(dtype=bool)
            values[undecided] = np.where(use, mapped.to_numpy(dtype=np.float64, na_value=np.nan), values[undecided])

    def shown(i: int) -> str:
        cell = raw_cells[i]
        return cell.strip() if isinstance(cell, str) else ""

    problems: list[Problem] = []
    bad = np.flatnonzero(np.isnan(values) & ~missing)
    problems += _cell_problems(
        bad, file, "non_numeric", column, locate, lambda i: f"{shown(i)!r} is not {expected}",
        shown, "non-numeric cell(s) from here on",
    )
    problems += _cell_problems(
        np.flatnonzero(np.isinf(values)), file, "infinite", column, locate,
        lambda i: f"value {shown(i)!r} is infinite", shown, "infinite value(s) from here on",
    )
    return NumericColumn(values, missing), problems


def _to_float(cells: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """Cells (text or numbers) as float64, NaN where not a number; huge integers never raise."""
    try:
        return np.array(pd.to_numeric(cells, errors="coerce"), dtype=np.float64)
    except (OverflowError, ValueError, TypeError):
        out = np.full(len(cells), np.nan)
        for i, cell in enumerate(cells):
            try:
                out[i] = float(pd.to_numeric(pd.Series([cell], dtype=object), errors="coerce").iloc[0])
            except (OverflowError, ValueError, TypeError):
                pass
        return out


def missing_runs(missing: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Runs of consecutive ``True`` as ``(start, stop)`` index pairs (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(missing, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def check_missing(
    missing: npt.NDArray[np.bool_],
    file: str,
    column: str,
    locate: LocateFn,
    max_gap: int = DEFAULT_MAX_GAP,
    repairable_allowed: bool = True,
) -> list[Problem]:
    """Report missing cells, one problem per run of consecutive missing cells.

    A run of at most ``max_gap`` cells with valid cells on both sides is
    repairable (interpolated by ``--lenient``). ``repairable_allowed=False``
    (the ``time`` column) makes every missing cell an error.
    """
    found: list[tuple[Problem, int]] = []
    n = len(missing)
    for a, b in missing_runs(missing):
        length = b - a
        line, row = locate(a)
        what = "missing value" if length == 1 else f"{length} consecutive missing values"
        if not repairable_allowed:
            msg, ok = f"{what}; the time column must be complete", False
        elif a == 0 or b == n:
            msg, ok = f"{what} at the {'start' if a == 0 else 'end'} of the data; cannot be interpolated", False
        elif length > max_gap:
            msg, ok = f"{what}, more than --max-gap {max_gap}", False
        else:
            msg, ok = f"{what}; --lenient interpolates up to {max_gap} consecutive cells", True
        found.append((Problem(file, "missing_value", msg, column, line, row, "", repairable=ok), length))
    return _cap_places(found, "missing cell(s)")


# ----------------------------------------------------------------------------- time


@dataclass(frozen=True)
class TimeGap:
    """Missing samples between data indices ``before`` and ``before + 1``."""

    before: int
    interval_s: float
    missing_samples: int


def check_time_order(time: npt.NDArray[np.float64], file: str, column: str, locate: LocateFn) -> list[Problem]:
    """Report every row whose time is not after the previous row's (NaN ignored)."""
    t = np.asarray(time, dtype=np.float64)
    ok = np.isfinite(t)
    idx = np.flatnonzero(ok)
    if idx.size < 2:
        return []
    bad_pos = np.flatnonzero(np.diff(t[idx]) <= 0) + 1
    bad = idx[bad_pos]
    prev = {int(b): int(idx[p - 1]) for b, p in zip(bad, bad_pos, strict=True)}
    return _cell_problems(
        bad, file, "time_order", column, locate,
        lambda i: f"time {_fmt(t[i])} s is not after the previous row's {_fmt(t[prev[i]])} s "
        "(time must increase strictly)",
        lambda i: _fmt(t[i]), "row(s) where time does not increase",
    )


_PHASE_GAINS = (0.1, 0.02)  # how fast the tracked sample grid follows the timestamps (see _grid_steps)


def _grid_steps(t: npt.NDArray[np.float64], period: float, start: float, gain: float) -> npt.NDArray[np.int64]:
    """Grid steps between consecutive samples, tracking a nominal sample grid.

    Each sample's nominal time is the previous one's plus a whole number of
    ``period`` (the number that lands nearest the timestamp), then nudged
    towards the timestamp by ``gain`` (a first-order phase-locked loop): the
    nominal grid averages timestamp jitter out and follows a slow clock drift.
    """
    steps = np.ones(len(t) - 1, dtype=np.int64)
    times = t.tolist()
    g = start
    for i in range(1, len(times)):
        m = max(1, int(round((times[i] - g) / period)))
        pred = g + m * period
        g = pred + gain * (times[i] - pred)
        steps[i - 1] = m
    return steps


def find_gaps(time: npt.NDArray[np.float64]) -> tuple[float, list[TimeGap]]:
    """Median sample interval and the intervals that miss samples.

    An interval is a candidate when it is longer than 1.5 median intervals.
    Timestamp jitter (a sample late or early by less than half an interval)
    can make one that long without any sample missing, so missing samples are
    counted on the nominal sample grid instead (grid steps - 1): a first pass
    tracks the grid at the median interval from the first samples' phase, a
    least-squares fit of time against grid index refines its period and
    phase, and a second, slower pass counts the steps (see
    :func:`_grid_steps`). A candidate with no missing sample is no gap; on a
    regular grid a gap misses ``round(dt / median) - 1`` samples. Tested with
    uniform jitter of up to +-0.3 intervals (+-3 ms at 100 Hz); nearer half an
    interval a late sample and a missing one become hard to tell apart, and an
    occasional one is counted. ``time`` must be strictly increasing.
    """
    t = np.asarray(time, dtype=np.float64)
    dt = np.diff(t)
    if dt.size == 0:
        return float("nan"), []
    med = float(np.median(dt))
    where = np.flatnonzero(dt > _GAP_FACTOR * med)
    if where.size == 0 or not (med > 0 and np.isfinite(med)):
        return med, []
    rel = t - t[0]
    head = rel[: min(9, int(where[0]) + 1)]  # up to 9 samples before the first long interval
    start = float(np.median(head - med * np.arange(head.size)))  # the first samples' phase, not one jittered sample
    steps = _grid_steps(rel, med, start, _PHASE_GAINS[0])
    k = np.concatenate([[0], np.cumsum(steps)]).astype(np.float64)
    with np.errstate(all="ignore"):
        fit = np.polyfit(k, rel, 1)
    if np.all(np.isfinite(fit)) and 0.5 * med < fit[0] < 2.0 * med:
        period, phase = float(fit[0]), float(fit[1])
        start = phase - period * round(phase / period)  # the grid point nearest the first sample
        steps = _grid_steps(rel, period, start, _PHASE_GAINS[1])
    gaps = [TimeGap(int(i), float(dt[i]), int(steps[i]) - 1) for i in where if steps[i] > 1]
    return med, gaps


def check_gaps(
    time: npt.NDArray[np.float64],
    file: str,
    column: str,
    locate: LocateFn,
    max_gap: int = DEFAULT_MAX_GAP,
) -> tuple[list[TimeGap], list[Problem]]:
    """Report missing samples; gaps of at most ``max_gap`` samples are repairable."""
    med, gaps = find_gaps(time)
    found: list[tuple[Problem, int]] = []
    for g in gaps:
        line, row = locate(g.before + 1)
        prev_line, _ = locate(g.before)
        after = f" after line {prev_line}" if prev_line is not None else ""
        desc = (
            f"gap of {_fmt(g.interval_s)} s{after} (about {g.missing_samples} missing sample(s) "
            f"at the median interval of {_fmt(med)} s)"
        )
        ok = g.missing_samples <= max_gap
        msg = f"{desc}; --lenient interpolates across gaps of up to {max_gap}" if ok else \
            f"{desc}, longer than --max-gap {max_gap}"
        found.append((Problem(file, "gap", msg, column, line, row, _fmt(float(time[g.before + 1])), repairable=ok),
                      g.missing_samples))
    return gaps, _cap_places(found, "missing sample(s)")


# ----------------------------------------------------------------------------- values


def check_range(
    values: npt.NDArray[np.float64],
    name: str,
    file: str,
    column: str,
    locate: LocateFn,
) -> list[Problem]:
    """Report finite values of channel ``name`` outside its physical range (thesis units)."""
    ch = CHANNEL_BY_NAME[name]
    lo, hi = ch.physical_range
    v = np.asarray(values, dtype=np.float64)
    bad = np.flatnonzero(np.isfinite(v) & ((v < lo) | (v > hi)))
    return _cell_problems(
        bad, file, "range", column, locate,
        lambda i: f"{name} = {_fmt(v[i])} {ch.unit} is outside the physical range "
        f"[{_fmt(lo)}, {_fmt(hi)}] {ch.unit}",
        lambda i: _fmt(v[i]), f"value(s) outside [{_fmt(lo)}, {_fmt(hi)}] {ch.unit}",
    )


def check_labels(
    values: npt.NDArray[np.float64], name: str, file: str, column: str, locate: LocateFn
) -> list[Problem]:
    """Ground-truth columns: ``surface`` must be 0, 1 or 2; ``mu`` in (0, 2]."""
    v = np.asarray(values, dtype=np.float64)
    fin = np.isfinite(v)
    if name == "surface":
        bad = np.flatnonzero(fin & ~np.isin(v, np.arange(N_SURFACES)))
        rule = "a surface label must be 0 (ice), 1 (wet) or 2 (dry)"
    elif name == "mu":
        bad = np.flatnonzero(fin & ((v <= MU_RANGE[0]) | (v > MU_RANGE[1])))
        rule = f"mu must lie in ({MU_RANGE[0]:g}, {MU_RANGE[1]:g}]"
    else:
        return []
    return _cell_problems(
        bad, file, "label", column, locate, lambda i: f"{name} = {_fmt(v[i])}: {rule}",
        lambda i: _fmt(v[i]), f"invalid {name} value(s)",
    )
