"""Problems found in measurement data: :class:`Problem`, :class:`ValidationReport`, :class:`DataValidationError`.

Every check (:mod:`~roadsurface.data.column_checks`,
:mod:`~roadsurface.data.run_checks`, the importer's) returns :class:`Problem`
objects instead of raising, so that one pass over a file lists *all* that is
wrong with it (file, column, row, value). A :class:`ValidationReport` collects
them; :class:`DataValidationError` carries a report out of code that has to
stop. Shared by ``roadsurface import`` and ``roadsurface validate``.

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
``truncated``          the last line has fewer fields than the header  yes (the line
                       (a log cut off mid-line)                        is dropped)
``missing_channel``    one of ``time`` + the 15 channels is absent     no
``duplicate_channel``  two columns give the same channel               no
``mapping``            a ``--map`` source column is not in the file    no
``unit``               a units row names a unit other than the         no
                       channel's (Table 5.1)
``time_unit``          no units row and a median time step of 1 s or  no
                       more: the time looks like ms (``--time-unit``)
``non_numeric``        a cell that is not a number                     no
``infinite``           ``inf`` / ``-inf``                              no
``missing_value``      empty / ``NaN`` cell                            up to
                                                                       ``max_gap``
                                                                       consecutive
                                                                       cells inside
                                                                       the column
``time_order``         time not strictly increasing                    no
``gap``                missing samples: an interval longer than 1.5    up to
                       times the median interval that timestamp        ``max_gap``
                       jitter (below half an interval) does not        samples
                       explain
``range``              a value outside the channel's physical range    no
                       (:attr:`~roadsurface.data.channels.Channel.physical_range`)
``period``             a run file's time step differs from its         no
                       metadata's sample period; a ``--period`` that
                       gives fewer than 2 samples or upsamples the
                       input more than 100x
``label``              a ``surface`` label not ice/wet/dry/0/1/2, a    no
                       ``mu`` outside (0, 2]
``label_conflict``     ``--surface`` / ``--mu`` contradict the file's  no
                       ``surface`` or ``mu`` column (Table 5.8)
``run_format``         an unreadable run file or manifest entry        no
``duplicate_run``      two imported files give the same run id         no
=====================  ==============================================  ==============

Problems marked repairable are errors by default; with ``lenient=True`` they
become warnings and the importer repairs them by linear interpolation in time
(see :mod:`roadsurface.data.samples`). A missing cell is repairable only when
valid cells exist on both sides (no extrapolation at the start or end).

A problem that summarises others ("and 5 more ...") has a :attr:`Problem.count`
of the places it stands for, so ``N problem(s)`` (:func:`count_problems`)
counts what is wrong, not the lines printed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

MAX_REPORTS_PER_KIND = 3
"""Per file, column and kind of problem, at most this many cells are reported one by one;
the rest are summarised in one further problem that counts them."""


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
    count : int
        How many problems this one stands for: 1, or for a summary
        ("and 5 more ...") the number of places it counts.
    """

    file: str
    code: str
    message: str
    column: str | None = None
    line: int | None = None
    row: int | None = None
    value: str | None = None
    repairable: bool = False
    count: int = 1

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


def count_problems(problems: Iterable[Problem]) -> int:
    """How many problems ``problems`` stand for (a summary counts the places it summarises)."""
    return sum(p.count for p in problems)


class DataValidationError(ValueError):
    """Input data failed validation; ``reports`` hold every problem found."""

    def __init__(self, reports: Sequence[ValidationReport]) -> None:
        self.reports = list(reports)
        errors = [p for r in self.reports for p in r.errors]
        lines = [str(p) for p in errors]
        files = sorted({p.file for p in errors})
        head = f"{count_problems(errors)} problem(s) in {len(files)} file(s)"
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
        return Problem(file, code, f"and {n} more {more}", column, line, row, count=n)

    return _capped(indices, make, summary)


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
                               first.column, first.line, first.row, repairable=repairable, count=len(rest)))
    return out


def _fmt(x: float) -> str:
    return f"{x:.6g}"
