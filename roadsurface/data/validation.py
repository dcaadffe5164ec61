"""Checks on measurement data shared by ``roadsurface import`` and ``roadsurface validate``.

Every check returns :class:`Problem` objects instead of raising, so that one
pass over a file lists *all* that is wrong with it (file, column, row, value).
A :class:`ValidationReport` collects them; :class:`DataValidationError` carries
a report out of code that has to stop.

Where a problem is located
--------------------------
* In a CSV file ``line`` is the line number an editor shows (1-based; the
  header is line 1, an optional units row line 2) and ``row`` the 1-based
  data row (the first sample is row 1). Messages print both:
  ``"log.csv, line 57 (data row 55), column 'Ax_SM': ..."``.
* In a run file (Parquet) there are no lines; ``row`` is the 1-based sample
  number.

What is checked
---------------
=====================  ==============================================  ==============
code                   problem                                         ``--lenient``
=====================  ==============================================  ==============
``unreadable``         no such file, not UTF-8 text                    no
``empty``              empty file, no data rows, fewer than 2 samples  no
``parse``              a line that CSV cannot split into the header's  no
                       fields
``missing_channel``    one of ``time`` + the 15 channels is absent     no
``duplicate_channel``  two columns give the same channel               no
``mapping``            a ``--map`` source column is not in the file    no
``unit``               a units row names a unit other than the         no
                       channel's (Table 5.1)
``non_numeric``        a cell that is not a number                     no
``infinite``           ``inf`` / ``-inf``                              no
``missing_value``      empty / ``NaN`` cell                            up to
                                                                       ``max_gap``
                                                                       consecutive
                                                                       cells inside
                                                                       the column
``time_order``         time not strictly increasing                    no
``gap``                missing samples: an interval longer than 1.5    up to
                       times the median interval                       ``max_gap``
                                                                       samples
``range``              a value outside the channel's physical range    no
                       (:attr:`~roadsurface.data.channels.Channel.physical_range`)
``period``             a run file's time step differs from its         no
                       metadata's sample period
``label``              a ``surface`` label not 0/1/2, a ``mu`` outside no
                       (0, 2]
``run_format``         an unreadable run file or manifest entry        no
``duplicate_run``      two imported files give the same run id         no
=====================  ==============================================  ==============

Problems marked repairable are errors by default; with ``lenient=True`` they
become warnings and the importer repairs them by linear interpolation in time
(see :mod:`roadsurface.data.importer`). A missing cell is repairable only when
valid cells exist on both sides (no extrapolation at the start or end).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from .channels import CHANNEL_BY_NAME, CHANNEL_NAMES
from .runs import MANIFEST_NAME, Run, RunFormatError, read_manifest, read_run
from .surfaces import N_SURFACES

DEFAULT_MAX_GAP = 3
"""Default longest repairable gap, in samples (``--max-gap``)."""

MAX_REPORTS_PER_KIND = 3
"""Per file, column and kind of problem, at most this many cells are reported one by one;
the rest are summarised in one further problem that counts them."""

MU_RANGE = (0.0, 2.0)
"""Ground-truth friction must lie in ``(0, 2]`` (as :class:`~roadsurface.data.runs.RunMetadata`)."""

MISSING_TOKENS = frozenset({"", "nan", "na", "n/a", "null", "none"})
"""Cell texts read as a missing value (case-insensitive, after stripping spaces)."""

_GAP_FACTOR = 1.5  # an interval longer than 1.5 x the median interval has >= 1 missing sample


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file.

    Parameters
    ----------
    file : str
        The file (as given by the user).
    code : str
        Kind of problem (see the module docstring's table).
    message : str
        What is wrong, in words, with the offending value.
    column : str, optional
        Column as written in the file (for mapped columns: ``"yaw_rate (-> AVz)"``).
    line : int, optional
        1-based line number in a CSV file (header = line 1).
    row : int, optional
        1-based data row (CSV) or sample number (run file).
    value : str, optional
        The offending cell or value as text.
    repairable : bool
        ``--lenient`` repairs it (then it is a warning, not an error).
    """

    file: str
    code: str
    message: str
    column: str | None = None
    line: int | None = None
    row: int | None = None
    value: str | None = None
    repairable: bool = False

    def location(self) -> str:
        """``"file, line L (data row R), column 'C'"`` with the parts that are known."""
        parts = [self.file]
        if self.line is not None and self.row is not None:
            parts.append(f"line {self.line} (data row {self.row})")
        elif self.line is not None:
            parts.append(f"line {self.line}")
        elif self.row is not None:
            parts.append(f"row {self.row}")
        if self.column is not None:
            parts.append(f"column {self.column!r}")
        return ", ".join(parts)

    def __str__(self) -> str:
        return f"{self.location()}: {self.message}"


@dataclass
class ValidationReport:
    """All problems found in one file (or folder), split into errors and warnings.

    Parameters
    ----------
    file : str
        What was checked.
    problems : list of Problem
        Everything found.
    lenient : bool
        Whether repairable problems count as warnings.
    notes : list of str
        Informational lines (e.g. ignored columns, repairs made).
    """

    file: str
    problems: list[Problem] = field(default_factory=list)
    lenient: bool = False
    notes: list[str] = field(default_factory=list)

    @property
    def errors(self) -> list[Problem]:
        """Problems that make the input unusable."""
        return [p for p in self.problems if not (self.lenient and p.repairable)]

    @property
    def warnings(self) -> list[Problem]:
        """Repairable problems when lenient."""
        return [p for p in self.problems if self.lenient and p.repairable]

    @property
    def ok(self) -> bool:
        """True when there is no error."""
        return not self.errors

    def extend(self, problems: Iterable[Problem]) -> None:
        """Add problems."""
        self.problems.extend(problems)


class DataValidationError(ValueError):
    """Input data failed validation; ``reports`` hold every problem found."""

    def __init__(self, reports: Sequence[ValidationReport]) -> None:
        self.reports = list(reports)
        errors = [p for r in self.reports for p in r.errors]
        lines = [str(p) for p in errors]
        files = sorted({p.file for p in errors})
        head = f"{len(errors)} problem(s) in {len(files)} file(s)"
        super().__init__(head + ":\n  " + "\n  ".join(lines))

    @property
    def errors(self) -> list[Problem]:
        """Every error of every report."""
        return [p for r in self.reports for p in r.errors]


LocateFn = Callable[[int], tuple[int | None, int]]
"""Maps a 0-based data index to ``(line, row)`` for :class:`Problem`."""


def csv_locator(first_data_line: int) -> LocateFn:
    """Locator for a CSV whose first data row is on line ``first_data_line`` (1-based)."""

    def locate(i: int) -> tuple[int | None, int]:
        return first_data_line + i, i + 1

    return locate


def sample_locator(i: int) -> tuple[int | None, int]:
    """Locator for a run file: no lines, 1-based sample numbers."""
    return None, i + 1


def _capped(
    indices: npt.NDArray[np.intp],
    make: Callable[[int], Problem],
    summary: Callable[[int, int], Problem],
) -> list[Problem]:
    """One problem per index, the first :data:`MAX_REPORTS_PER_KIND`, then one summary."""
    idx = [int(i) for i in indices]
    out = [make(i) for i in idx[:MAX_REPORTS_PER_KIND]]
    if len(idx) > MAX_REPORTS_PER_KIND:
        out.append(summary(len(idx) - MAX_REPORTS_PER_KIND, idx[MAX_REPORTS_PER_KIND]))
    return out


def _cell_problems(
    indices: npt.NDArray[np.intp],
    file: str,
    code: str,
    column: str,
    locate: LocateFn,
    message: Callable[[int], str],
    value: Callable[[int], str],
    more: str,
) -> list[Problem]:
    """Problems ``code`` for the cells at ``indices``, capped (see :func:`_capped`).

    Each names its cell's location, ``message(i)`` and ``value(i)``; the summary
    after the cap reads ``"and N more " + more``.
    """

    def make(i: int) -> Problem:
        line, row = locate(i)
        return Problem(file, code, message(i), column, line, row, value(i))

    def summary(n: int, i: int) -> Problem:
        line, row = locate(i)
        return Problem(file, code, f"and {n} more {more}", column, line, row)

    return _capped(indices, make, summary)


def _fmt(x: float) -> str:
    return f"{x:.6g}"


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

    Returns
    -------
    NumericColumn, list of Problem
        Parsed values and the ``non_numeric`` / ``infinite`` problems.
        Missing cells are *not* reported here; see :func:`check_missing`.
    """
    text = cells.astype("object").where(cells.notna(), "").astype(str).str.strip()
    lower = text.str.lower()
    missing = lower.isin(MISSING_TOKENS).to_numpy(dtype=bool)
    values = np.array(pd.to_numeric(text.where(~missing, "nan"), errors="coerce"), dtype=np.float64)
    if labels:
        mapped = lower.map(labels)
        use = mapped.notna().to_numpy(dtype=bool)
        values = np.where(use, mapped.to_numpy(dtype=np.float64, na_value=np.nan), values)
    raw = text.to_numpy(dtype=object)
    problems: list[Problem] = []
    bad = np.flatnonzero(np.isnan(values) & ~missing)
    problems += _cell_problems(
        bad, file, "non_numeric", column, locate, lambda i: f"{raw[i]!r} is not a number",
        lambda i: str(raw[i]), "non-numeric cell(s) from here on",
    )
    problems += _cell_problems(
        np.flatnonzero(np.isinf(values)), file, "infinite", column, locate,
        lambda i: f"value {raw[i]!r} is infinite", lambda i: str(raw[i]), "infinite value(s) from here on",
    )
    return NumericColumn(values, missing), problems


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


def _cap_places(found: list[tuple[Problem, int]], what: str) -> list[Problem]:
    """At most :data:`MAX_REPORTS_PER_KIND` problems per repairability, then a counting summary.

    ``found`` pairs each problem with its size (cells or samples).
    """
    out: list[Problem] = []
    for repairable in (False, True):
        group = [(p, k) for p, k in found if p.repairable == repairable]
        out += [p for p, _ in group[:MAX_REPORTS_PER_KIND]]
        rest = group[MAX_REPORTS_PER_KIND:]
        if rest:
            first = rest[0][0]
            out.append(Problem(first.file, first.code,
                               f"and {sum(k for _, k in rest)} more {what} in {len(rest)} more place(s)"
                               + ("; all repairable with --lenient" if repairable else ""),
                               first.column, first.line, first.row, repairable=repairable))
    return out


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


def find_gaps(time: npt.NDArray[np.float64]) -> tuple[float, list[TimeGap]]:
    """Median sample interval and the intervals that miss samples.

    An interval ``dt`` misses ``round(dt / median) - 1`` samples; it is a gap
    when that is at least 1 (``dt`` longer than 1.5 median intervals).
    ``time`` must be strictly increasing.
    """
    dt = np.diff(np.asarray(time, dtype=np.float64))
    if dt.size == 0:
        return float("nan"), []
    med = float(np.median(dt))
    where = np.flatnonzero(dt > _GAP_FACTOR * med)
    gaps = [TimeGap(int(i), float(dt[i]), max(1, int(round(dt[i] / med)) - 1)) for i in where]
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


# ----------------------------------------------------------------------------- runs


def _check_run_column(v: npt.NDArray[np.float64], name: str, file: str) -> list[Problem]:
    problems = _cell_problems(
        np.flatnonzero(np.isnan(v)), file, "missing_value", name, sample_locator,
        lambda i: "value is NaN (a run must be complete)", lambda i: "nan", "NaN value(s) from here on",
    )
    problems += _cell_problems(
        np.flatnonzero(np.isinf(v)), file, "infinite", name, sample_locator,
        lambda i: f"value {v[i]} is infinite", lambda i: str(v[i]), "infinite value(s) from here on",
    )
    if name in CHANNEL_BY_NAME:
        problems += check_range(v, name, file, name, sample_locator)
    elif name in ("mu", "surface"):
        problems += check_labels(v, name, file, name, sample_locator)
    return problems


def validate_run(run: Run, file: str, period_rtol: float = 1e-6) -> list[Problem]:
    """Check a run in the run format: complete finite channels, fixed period, ranges, labels.

    Rows are 1-based sample numbers.
    """
    problems: list[Problem] = []
    if run.n_samples == 0:
        return [Problem(file, "empty", f"run {run.run_id} has no samples")]
    for name in ("time", *CHANNEL_NAMES, *[c for c in ("mu", "surface") if c in run.data.columns]):
        try:
            v = run.data[name].to_numpy(dtype=np.float64)
        except (TypeError, ValueError):
            problems.append(Problem(file, "non_numeric", f"column of {run.data[name].dtype} is not numeric", name))
            continue
        problems += _check_run_column(v, name, file)
    t = run.time
    problems += check_time_order(t, file, "time", sample_locator)
    if t.size >= 2 and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0):
        period = run.meta.sample_period_s
        dt = np.diff(t)
        off = np.flatnonzero(np.abs(dt - period) > period_rtol * max(period, 1.0) + 1e-9)
        problems += _cell_problems(
            off + 1, file, "period", "time", sample_locator,
            lambda i: f"time step {_fmt(dt[i - 1])} s differs from the run's sample period {_fmt(period)} s",
            lambda i: _fmt(t[i]), "time step(s) off the sample period",
        )
    return problems


def validate_run_file(path: str | Path) -> ValidationReport:
    """Read and check one ``.parquet`` run file."""
    p = Path(path)
    report = ValidationReport(str(p))
    try:
        run = read_run(p)
    except (RunFormatError, FileNotFoundError, OSError, ValueError) as exc:
        report.extend([Problem(str(p), "run_format", str(exc))])
        return report
    if run.run_id != p.stem:
        report.extend([Problem(str(p), "run_format", f"file name does not match the run id {run.run_id!r}")])
    report.extend(validate_run(run, str(p)))
    return report


def validate_run_folder(folder: str | Path) -> list[ValidationReport]:
    """Check a folder of runs: its manifest and every run file (listed or present)."""
    root = Path(folder)
    manifest_report = ValidationReport(str(root / MANIFEST_NAME))
    reports = [manifest_report]
    try:
        entries = read_manifest(root)
    except (RunFormatError, ValueError) as exc:
        manifest_report.extend([Problem(str(root / MANIFEST_NAME), "run_format", str(exc))])
        entries = []
    present = {p.name: p for p in sorted(root.glob("*.parquet"))}
    listed: dict[str, dict[str, Any]] = {}
    for k, e in enumerate(entries):
        name = str(e.get("file", ""))
        if name in listed:
            manifest_report.extend([Problem(manifest_report.file, "run_format", f"entry {k + 1} lists {name} twice")])
        listed[name] = e
        if name not in present:
            manifest_report.extend(
                [Problem(manifest_report.file, "run_format", f"entry {k + 1} lists {name!r}, which is missing")]
            )
    if entries:
        extra = sorted(set(present) - set(listed))
        if extra:
            manifest_report.notes.append(f"{len(extra)} run file(s) not in the manifest: {', '.join(extra[:5])}")
    if not present and not entries:
        manifest_report.extend([Problem(str(root), "empty", "folder holds no runs (no manifest.json, no *.parquet)")])
    for name, p in present.items():
        rep = validate_run_file(p)
        reports.append(rep)
        entry = listed.get(name)
        if entry is not None and rep.ok:
            run_n = _n_samples(p)
            said = entry.get("n_samples")
            if said is not None and run_n is not None and int(said) != run_n:
                manifest_report.extend([Problem(manifest_report.file, "run_format",
                                                f"{name}: manifest says {said} samples, file has {run_n}")])
    return reports


def _n_samples(path: Path) -> int | None:
    import pyarrow.parquet as pq

    try:
        return int(pq.ParquetFile(path).metadata.num_rows)
    except (OSError, ValueError):
        return None
