"""Read CSV files (CarSim exports, logs): text, delimiters, decimal commas, header, units row, time unit.

:func:`read_csv` reads one CSV file into checked samples
(:class:`~roadsurface.data.samples.CsvData`) and a report of everything wrong
with it; :func:`~roadsurface.data.importer.import_csv` makes a run of them.

Input
-----
A CSV file with a header line of column names, optionally followed by a units
line, then one line per sample. CarSim's CSV export writes exactly this: a
``Time`` column in seconds and one column per output variable under CarSim's
short names (``AVy_L1``, ``Ax_SM``, ...) in CarSim's units, which are the
units of Table 5.1 (rpm, deg/s, g, Nm, deg, km/h). Other columns of the export
(``X_o``, ``Yaw``, ...) are ignored and listed in the report.

* The time column may be called ``Time`` (CarSim), ``time`` or ``TIME``; ``T``
  is accepted as time only when none of those is present. Time is in seconds
  unless a units row or ``time_unit`` (``--time-unit``) says ``ms`` or ``us``.
  With ``time_unit="auto"`` and no units row, a median time step of 1 s or
  more over at least :data:`~roadsurface.data.samples.TIME_UNIT_GUESS_MIN_ROWS`
  rows is an error (the time looks like milliseconds): no car log is that slow.
* The 15 channels of :data:`~roadsurface.data.channels.CHANNEL_NAMES` are
  required, under their exact names or renamed with a column map
  (``--map yaw_rate=AVz``; ``--map NAME=-`` drops a column).
* Optional extra columns, kept in the run:
  :data:`~roadsurface.data.column_map.EXTRA_COLUMNS` (ground-truth ``mu`` and
  ``surface`` (0/1/2 or ice/wet/dry), ``throttle``, ``brake``, ``x``, ``y``).
* A units line is recognised when the time column's cell on line 2 is a time
  unit (``s``, ``sec``, ``ms``, ``us``, ``(s)``, ``[ms]``...). Time in ``ms``
  or ``us`` is converted to seconds; the channels' units must match Table 5.1
  (aliases such as ``N-m`` for ``Nm`` or ``kph`` for ``km/h`` are accepted)
  and are not converted.
* Comma-separated; semicolon or tab when the header holds no comma. A
  semicolon- or tab-separated file may write decimal commas (``0,25``).
* A last line with fewer fields than the header (a log cut off mid-line) is
  an error, repairable: ``lenient`` drops it.
* The run period must give at least 2 samples and may not upsample the input
  by more than :data:`~roadsurface.data.samples.MAX_UPSAMPLING` times.

Every check of :mod:`roadsurface.data.column_checks` runs on the raw samples
before anything is resampled, so problems name the CSV line of the bad cell.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from .channels import CHANNEL_BY_NAME
from .column_map import TIME_NAMES, resolve_columns
from .problems import Problem, ValidationReport, csv_locator
from .samples import CsvData, ImportOptions, check_samples
from .units import _time_unit_of, unit_matches

_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+(?:[eE][+-]?\d+)?$")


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


def _decimal_comma(lines: Sequence[str], delim: str) -> bool:
    """Whether a ``;``- or tab-separated file writes numbers with a decimal comma (``0,25``)."""
    if delim == ",":
        return False
    sample = [c.strip() for line in lines[:200] for c in line.split(delim)]
    return sum(1 for c in sample if _DECIMAL_COMMA.match(c)) > 0


def read_csv(path: str | Path, options: ImportOptions | None = None) -> tuple[CsvData | None, ValidationReport]:
    """Read one CSV file and run every check on its raw samples.

    Parameters
    ----------
    path : path
        The CSV file.
    options : ImportOptions, optional
        Column map, lenient, max gap, time unit, period.

    Returns
    -------
    CsvData or None, ValidationReport
        The samples (``None`` when the file cannot be parsed far enough to
        check its values) and everything found. Use the data only when
        ``report.ok``. Never raises for bad file contents.
    """
    opts = options or ImportOptions()
    p = Path(path)
    file = str(path)
    report = ValidationReport(file, lenient=opts.lenient)

    def stop(code: str, msg: str, line: int | None = None) -> tuple[None, ValidationReport]:
        report.extend([Problem(file, code, msg, line=line)])
        return None, report

    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        return stop("unreadable", "no such file")
    except IsADirectoryError:
        return stop("unreadable", "is a folder, not a CSV file")
    except OSError as exc:
        return stop("unreadable", f"cannot read the file ({exc.strerror or exc})")
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return stop("unreadable", "the file is UTF-16 text; save it as UTF-8")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        return stop("unreadable", f"cannot read the file as UTF-8 text (byte {exc.start}: {exc.reason}); "
                    "save it as UTF-8")
    if "\x00" in text:
        return stop("unreadable", "the file holds NUL bytes; it is not a CSV text file (or is UTF-16: save it as UTF-8)")
    if not text.strip():
        return stop("empty", "the file is empty")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    delim = _delimiter(lines[0])
    header = [h.strip() for h in next(csv.reader([lines[0]], delimiter=delim), [])]
    if not any(header):
        return stop("empty", "line 1 holds no column names", 1)
    targets, ignored, problems = resolve_columns(header, opts.mapping, file)
    report.extend(problems)
    if ignored:
        report.notes.append(f"ignored {len(ignored)} column(s): {', '.join(ignored[:8])}"
                            + (", ..." if len(ignored) > 8 else ""))

    first_data_line = 2
    units: list[str] | None = None
    row_unit: str | None = None
    if len(lines) > 1 and "time" in targets and len(targets["time"]) == 1:
        cells = next(csv.reader([lines[1]], delimiter=delim), [])
        jt = targets["time"][0]
        row_unit = _time_unit_of(cells[jt]) if jt < len(cells) else None
        if row_unit is not None:
            units = [c.strip() for c in cells]
            first_data_line = 3
    time_unit = opts.time_unit
    if units is not None:
        for tgt, cols in targets.items():
            if tgt not in CHANNEL_BY_NAME or len(cols) != 1 or cols[0] >= len(units):
                continue
            found, expected = units[cols[0]], CHANNEL_BY_NAME[tgt].unit
            if found and not unit_matches(found, expected):
                report.extend([Problem(file, "unit", f"unit {found!r} is not {tgt}'s unit {expected} (Table 5.1); "
                                       "convert the column first", header[cols[0]], 2, None, found)])
        jt = targets["time"][0]
        if time_unit != "auto" and row_unit != time_unit:
            report.extend([Problem(file, "unit", f"the units row says time is in {units[jt]!r}, but --time-unit "
                                   f"is {time_unit}; drop --time-unit or fix the units row",
                                   header[jt], 2, None, units[jt])])
        if time_unit == "auto":
            time_unit = row_unit or "s"

    data_lines = lines[first_data_line - 1:]
    n = len(data_lines)
    while n and not data_lines[n - 1].strip():  # trailing blank lines are harmless
        n -= 1
    if n and len(header) > 1:
        k = len(next(csv.reader([data_lines[n - 1]], delimiter=delim), []))
        if k < len(header):  # a log cut off mid-line (power loss): drop the line, lenient or not
            report.extend([Problem(file, "truncated", f"the last line has {k} of the header's {len(header)} "
                                   "fields (the file looks truncated); --lenient drops that line",
                                   line=first_data_line + n - 1, repairable=True)])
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
    try:
        df = pd.read_csv(
            io.StringIO("\n".join(data_lines[:n])), sep=delim, header=None, names=list(range(len(header))),
            usecols=used, index_col=False, dtype=object, keep_default_na=False, skip_blank_lines=False,
        )
    except (pd.errors.ParserError, ValueError, csv.Error) as exc:
        why = " ".join(str(exc).split())
        at = re.search(r"row (\d+)", why)
        line = first_data_line + int(at.group(1)) if at else first_data_line
        if "EOF inside string" in why:
            return stop("parse", 'a quote (") opens a field that is never closed', line)
        return stop("parse", f"cannot split the lines into fields ({why})", line)
    if len(df) != n:  # quoted line breaks; line numbers would be wrong
        return stop("parse", "quoted fields spanning lines are not supported", first_data_line)
    decimal_comma = _decimal_comma(data_lines[:n], delim)
    if decimal_comma:
        name = "tab" if delim == "\t" else repr(delim)
        report.notes.append(f"looks like {name}-separated with decimal commas; read 0,25 as 0.25")

    labels = {tgt: (f"{header[cols[0]]} (-> {tgt})" if header[cols[0]] != tgt and header[cols[0]] not in TIME_NAMES
                    else header[cols[0]]) for tgt, cols in targets.items()}
    data, problems = check_samples(file, {tgt: df[cols[0]] for tgt, cols in targets.items()}, labels, opts,
                                   csv_locator(first_data_line), time_unit=time_unit, decimal_comma=decimal_comma)
    report.extend(problems)
    report.problems.sort(key=lambda q: (q.line or 0, q.row or 0))
    if data is None:
        return None, report
    data.ignored = ignored
    data.first_data_line = first_data_line
    return data, report
