"""The online estimator's workflows: ``stream``, ``predict`` and ``evaluate-online``.

* :func:`stream_estimates` feeds samples one by one to
  :meth:`roadsurface.online.OnlineEstimator.feed` and hands every estimate
  on as a CSV line (:func:`estimate_line`); the samples come from a CSV text
  stream (:class:`CsvSamples`: a file or standard input, a line may hold only
  some channels), a Parquet run (:func:`parquet_samples`) or a CAN bus
  (:func:`roadsurface.online.can_source.can_samples`).
* :func:`predict` estimates every run of a folder or file, labelled or not:
  per window (the calibrated probabilities of
  ``OnlineEstimator.run(..., details=True)``) or fused.
* :func:`evaluate_online` scores the estimator on runs with a per-sample
  ``surface`` column: detection delay, false changes per hour, calibration,
  selective accuracy (:mod:`roadsurface.evaluation.online_metrics`), and writes
  ``online.json``, ``report.md`` and ``figures/`` as one folder.

Columns are resolved as ``roadsurface import`` does for CSV
(:mod:`roadsurface.data.column_map`): the exact channel names, ``Time`` /
``time`` / ``TIME`` for time, ``--map NAME=CHANNEL`` renames; every other
column (``mu``, ``surface``, ``gear`` ...) is ignored. Values are in the run
format's (thesis) units. See ``docs/online-cli.md``.
"""

from __future__ import annotations

import csv
import io
import math
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from .._io import (
    atomic_dir,
    atomic_path,
    check_output_dir,
    check_output_file,
    read_json,
    write_json,
    write_text,
)
from .._warn import warn
from ..data.channels import CHANNEL_NAMES
from ..data.column_map import resolve_columns
from ..data.run_folders import read_runs
from ..data.run_metadata import RunFormatError, RunMetadata
from ..data.runs import Run
from ..data.surfaces import NOMINAL_MU, SURFACE_NAMES, Surface
from ..evaluation import online_metrics as om
from ..models.bundle import TRAINING_RECORD

# ``stream`` must start fast (a live bus): matplotlib (figures, the evaluate workflow) is imported
# only by the functions that draw or choose runs.

if TYPE_CHECKING:
    from ..online import Estimate, OnlineEstimator

ONLINE_FILE = "online.json"
"""The result document of ``evaluate-online`` (also the folder's marker)."""
REPORT_FILE = "report.md"
FIGURES_DIR = "figures"
DEFAULT_MAX_TIMELINES = 12
"""Runs drawn as a timeline in the report by default (all are in ``online.json``)."""

OPTION_FIELDS = ("stale_timeout_s", "change_rate_per_s", "evidence_weight", "excitation_threshold_g",
                 "confidence_threshold", "fusion")
"""The :class:`~roadsurface.online.OnlineOptions` fields the commands forward."""
STREAM_COLUMNS = ("time", "surface", "mu", "confidence", "excitation", "p_ice", "p_wet", "p_dry", "state", "reason")
"""Columns of ``stream``'s output, ``roadsurface.online.ESTIMATE_COLUMNS``."""
WINDOW_COLUMNS = ("run_id", "time", "surface", "mu", "confidence", "excitation", "p_ice", "p_wet", "p_dry")
"""Columns of ``predict``'s per-window output."""
PREDICT_SUFFIXES = (".csv", ".parquet")


# ----------------------------------------------------------------------------- estimator


def load_estimator(model_dir: str | Path, calibrate: bool = True, **options: Any) -> OnlineEstimator:
    """``OnlineEstimator.load(model_dir, calibrate, **options)`` with the options that are not None.

    Parameters
    ----------
    model_dir : path
        A saved model folder.
    calibrate : bool
        Use the folder's ``calibration.json`` (a folder without one loads with a warning).
    **options
        :data:`OPTION_FIELDS`; None leaves the estimator's default.

    Returns
    -------
    OnlineEstimator

    Examples
    --------
    >>> est = load_estimator("models/nw", confidence_threshold=0.8, fusion=None)  # doctest: +SKIP
    >>> est.options.confidence_threshold                                          # doctest: +SKIP
    0.8
    """
    from ..online import OnlineEstimator

    unknown = sorted(set(options) - set(OPTION_FIELDS))
    if unknown:
        raise TypeError(f"unknown estimator option(s) {', '.join(unknown)}; known: {', '.join(OPTION_FIELDS)}")
    given = {k: v for k, v in options.items() if v is not None}
    return OnlineEstimator.load(model_dir, calibrate=calibrate, **given)


def estimator_config(est: OnlineEstimator) -> dict[str, Any]:
    """The options of ``est`` as a JSON-ready dict (every :data:`OPTION_FIELDS` value and ``calibrated``).

    Examples
    --------
    >>> estimator_config(load_estimator("models/nw"))["fusion"]   # doctest: +SKIP
    True
    """
    opts = est.options
    out: dict[str, Any] = {k: getattr(opts, k) for k in OPTION_FIELDS if hasattr(opts, k)}
    out["calibrated"] = bool(getattr(est, "calibrated", False))
    return out


# ----------------------------------------------------------------------------- stream input


@dataclass(frozen=True)
class Sample:
    """One input line or row: a time and the channels it holds (thesis units)."""

    line: int
    time_s: float
    values: dict[str, float]


@dataclass(frozen=True)
class BadSample:
    """An input line that could not be read; ``time_s`` NaN when its time could not be read either."""

    line: int
    time_s: float
    reason: str


def resolve_stream_columns(
    header: Sequence[str], where: str, mapping: Mapping[str, str] | None = None
) -> tuple[int, dict[int, str], list[str]]:
    """Which column is time and which columns are channels; the ignored columns.

    Parameters
    ----------
    header : sequence of str
        Column names in order.
    where : str
        Names the input in errors.
    mapping : mapping, optional
        ``--map`` renames (``NAME=CHANNEL``, ``NAME=time``, ``NAME=-``).

    Returns
    -------
    (int, dict, list)
        Index of the time column, column index -> channel, ignored column names.

    Raises
    ------
    ValueError
        A channel or the time column missing (all missing ones named), a
        channel given twice, or a ``--map`` entry naming no column.

    Examples
    --------
    >>> t, ch, ignored = resolve_stream_columns(["Time", *CHANNEL_NAMES, "mu"], "x.csv")
    >>> t, ch[5], ignored
    (0, 'AVz', ['mu'])
    """
    names = [str(h).strip() for h in header]
    targets, ignored, problems = resolve_columns(names, dict(mapping or {}), where)
    missing = [str(p.column) for p in problems if p.code == "missing_channel"]
    others = [p.message for p in problems if p.code != "missing_channel"]
    if missing or others:
        parts = []
        if missing:
            what = [m for m in missing if m != "time"]
            text = f"the input lacks channel(s) {', '.join(what)}" if what else ""
            if "time" in missing:
                text = (text + "; " if text else "") + "the input has no time column (Time, time or TIME)"
            parts.append(text + "; rename a column with --map NAME=CHANNEL")
        parts += others
        raise ValueError(f"{where}: " + "; ".join(parts))
    time_col = targets["time"][0]
    channels = {cols[0]: name for name, cols in targets.items() if name in CHANNEL_NAMES}
    extra = [names[cols[0]] for name, cols in targets.items() if name not in CHANNEL_NAMES and name != "time"]
    return time_col, channels, [*extra, *ignored]


class CsvSamples:
    """Samples of a CSV text stream: a header line, then one sample per line.

    A cell left empty means the line does not carry that channel (a CAN
    message carries only some); a line holds the time and any subset of the
    channels. A line whose time or channel cell is not a number, or whose
    number of cells differs from the header's, is a :class:`BadSample` naming
    the line and the column; blank lines are skipped. The header is read
    (and checked) on construction.

    Parameters
    ----------
    lines : iterable of str
        The text, line by line (a file, ``sys.stdin``).
    where : str
        Names the input in messages (a path, or ``"standard input"``).
    mapping : mapping, optional
        ``--map`` renames.

    Examples
    --------
    >>> text = ["time," + ",".join(CHANNEL_NAMES) + "\\n", "0.0,1" + "," * 14 + "\\n", "0.1,x" + "," * 14 + "\\n"]
    >>> src = CsvSamples(text, "demo.csv")
    >>> [type(s).__name__ for s in src]
    ['Sample', 'BadSample']
    """

    def __init__(self, lines: Iterable[str], where: str, mapping: Mapping[str, str] | None = None) -> None:
        self.where = where
        self._reader = csv.reader(iter(lines))
        header = next(self._reader, None)
        while header is not None and not any(c.strip() for c in header):
            header = next(self._reader, None)
        if header is None:
            raise ValueError(f"{where}: no header line (expected time and the channel names, comma-separated)")
        self.header = [c.strip() for c in header]
        self.time_col, self.channels, self.ignored = resolve_stream_columns(self.header, where, mapping)

    def __iter__(self) -> Iterator[Sample | BadSample]:
        width = len(self.header)
        tname = self.header[self.time_col]
        for cells in self._reader:
            line = self._reader.line_num
            if not any(c.strip() for c in cells):
                continue
            t = _number(cells[self.time_col]) if self.time_col < len(cells) else None
            t_s = t if t is not None else math.nan
            if len(cells) != width:
                yield BadSample(line, t_s, f"line {line} of {self.where} has {len(cells)} cells, the header "
                                          f"{width}")
                continue
            if t is None or not math.isfinite(t):
                yield BadSample(line, math.nan, f"line {line} of {self.where}, column {tname}: "
                                                f"{cells[self.time_col].strip()!r} is not a time in seconds")
                continue
            values: dict[str, float] = {}
            bad = None
            for j, name in self.channels.items():
                cell = cells[j].strip()
                if not cell:
                    continue
                v = _number(cell)
                if v is None:
                    bad = f"line {line} of {self.where}, column {self.header[j]}: {cell!r} is not a number"
                    break
                values[name] = v
            if bad is not None:
                yield BadSample(line, t, bad)
            else:
                yield Sample(line, t, values)


def _number(cell: str) -> float | None:
    """The float in ``cell`` (``nan`` and ``inf`` included: the estimator reports them), else None."""
    try:
        return float(cell.strip())
    except ValueError:
        return None


def parquet_samples(
    path: str | Path, mapping: Mapping[str, str] | None = None
) -> tuple[list[str], Iterator[Sample | BadSample]]:
    """Samples of a Parquet table (a run written by roadsurface, or any table with time and the channels).

    A null cell means the row does not carry that channel (as an empty CSV
    cell); a NaN is a value (the estimator reports it). A row with a null time
    is a :class:`BadSample`. Columns are checked before the first sample.

    Returns
    -------
    (list of str, iterator)
        The ignored columns, and the samples (``line`` = 1-based row number).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    try:
        table = pq.read_table(p)
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such file") from None
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise ValueError(f"{p}: not a readable Parquet file ({' '.join(str(exc).split())})") from None
    time_col, channels, ignored = resolve_stream_columns(table.column_names, str(p), mapping)

    def column(j: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
        col = table.column(j)
        name = table.column_names[j]
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            raise ValueError(f"{p}: column {name!r} must be numeric, got {col.type}")
        nulls = col.is_null().to_numpy(zero_copy_only=False)
        vals = col.cast(pa.float64()).fill_null(0.0).to_numpy(zero_copy_only=False)
        return np.asarray(vals, dtype=np.float64), np.asarray(nulls, dtype=bool)

    t, t_null = column(time_col)
    cols = {name: column(j) for j, name in channels.items()}
    tname = table.column_names[time_col]

    def rows() -> Iterator[Sample | BadSample]:
        for i in range(table.num_rows):
            if t_null[i] or not math.isfinite(t[i]):
                shown = "empty" if t_null[i] else f"{t[i]}"
                yield BadSample(i + 1, math.nan, f"row {i + 1} of {p}, column {tname}: {shown} is not a time")
                continue
            yield Sample(i + 1, float(t[i]), {c: float(v[i]) for c, (v, null) in cols.items() if not null[i]})

    return ignored, rows()


# ----------------------------------------------------------------------------- stream output


def _fmt(x: Any, digits: int = 6) -> str:
    if isinstance(x, str):
        return x
    v = float(x)
    if math.isnan(v):
        return "nan"
    return f"{v:.{digits}g}"


def estimate_line(row: Mapping[str, Any]) -> str:
    """One CSV line (with its newline) of an estimate's row (:data:`STREAM_COLUMNS` keys).

    Times are written with 9 significant digits, the other numbers with 6, NaN
    as ``nan``; a reason with a comma is quoted.

    Examples
    --------
    >>> estimate_line({"time": 0.30000000000000004, "surface": "ice", "mu": 0.1, "confidence": 0.9,
    ...                "excitation": float("nan"), "p_ice": 0.9, "p_wet": 0.05, "p_dry": 0.05,
    ...                "state": "estimating", "reason": "a, b"})
    '0.3,ice,0.1,0.9,nan,0.9,0.05,0.05,estimating,"a, b"\\r\\n'
    """
    buf = io.StringIO()
    cells = [_fmt(row["time"], 9), *(_fmt(row[c]) for c in STREAM_COLUMNS[1:])]
    csv.writer(buf).writerow(cells)
    return buf.getvalue()


def header_line() -> str:
    """The CSV header line of ``stream``'s output.

    Examples
    --------
    >>> header_line().split(",")[:3]
    ['time', 'surface', 'mu']
    """
    buf = io.StringIO()
    csv.writer(buf).writerow(STREAM_COLUMNS)
    return buf.getvalue()


def reset_estimate(time_s: float, reason: str) -> Estimate:
    """A ``reset`` estimate (no surface, no belief) at ``time_s`` for an input fault found outside the estimator.

    Examples
    --------
    >>> reset_estimate(1.5, "line 7: 'x' is not a number").to_row()["state"]
    'reset'
    """
    from ..online import Estimate

    nan = math.nan
    return Estimate(time=time_s, surface="unknown", mu=nan, proba={s: nan for s in SURFACE_NAMES},
                    confidence=0.0, excitation=nan, state="reset", reason=reason)


@dataclass
class StreamStats:
    """What :func:`stream_estimates` did."""

    samples: int = 0
    bad: int = 0
    estimates: int = 0
    states: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        """One line for the console."""
        states = ", ".join(f"{n} {s}" for s, n in sorted(self.states.items()))
        bad = f", {self.bad} unreadable" if self.bad else ""
        return f"{self.samples} sample(s){bad} -> {self.estimates} estimate(s) ({states or 'none'})"


def stream_estimates(
    estimator: OnlineEstimator,
    samples: Iterable[Sample | BadSample | tuple[float, Mapping[str, float]]],
    emit: Callable[[str], None],
) -> StreamStats:
    """Feed every sample to ``estimator`` and ``emit`` one CSV line per estimate, in order.

    A :class:`BadSample` first flushes the ticks the estimator still holds
    (:meth:`~roadsurface.online.OnlineEstimator.finish`), then emits a
    ``reset`` estimate with its reason and resets the estimator: it warms up
    again from the next good sample. At the end the pending ticks are flushed.
    The header line is not emitted here (:func:`header_line`).

    Parameters
    ----------
    estimator : OnlineEstimator
        The estimator (fresh, or reset).
    samples : iterable
        :class:`Sample`, :class:`BadSample`, or ``(time_s, {channel: value})`` pairs (a CAN source).
    emit : callable
        Called with each CSV line (e.g. a write and a flush).

    Returns
    -------
    StreamStats

    Examples
    --------
    >>> src = CsvSamples(open("drive.csv"), "drive.csv")                         # doctest: +SKIP
    >>> stream_estimates(load_estimator("models/nw"), src, print).estimates      # doctest: +SKIP
    240
    """
    stats = StreamStats()

    def out(estimates: Iterable[Estimate]) -> None:
        for e in estimates:
            emit(estimate_line(e.to_row()))
            stats.estimates += 1
            stats.states[e.state] = stats.states.get(e.state, 0) + 1

    for s in samples:
        if isinstance(s, BadSample):
            stats.bad += 1
            out(estimator.finish())
            out([reset_estimate(s.time_s, s.reason)])
            estimator.reset()
            continue
        values: Mapping[str, float]
        if isinstance(s, Sample):
            t, values = s.time_s, s.values
        else:
            t, values = s
        stats.samples += 1
        out(estimator.feed(t, values))
    out(estimator.finish())
    return stats


def open_stream_input(
    path: str | Path, lines: Iterable[str] | None = None, mapping: Mapping[str, str] | None = None
) -> tuple[list[str], Iterable[Sample | BadSample], Callable[[], None]]:
    """The samples of ``--input``: a ``.parquet`` table, ``-`` (``lines``: standard input) or a CSV file.

    Returns
    -------
    (list of str, iterable, callable)
        Ignored columns, the samples, and a function that closes the input.

    Examples
    --------
    >>> ignored, samples, close = open_stream_input("runs/dlc.parquet")   # doctest: +SKIP
    >>> ignored                                                            # doctest: +SKIP
    ['surface', 'mu']
    """
    if str(path) == "-":
        src = CsvSamples(lines if lines is not None else [], "standard input", mapping)
        return src.ignored, src, lambda: None
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"--input {p} is a folder; give a run file (.parquet or .csv) or - for standard input")
    if p.suffix.lower() == ".parquet":
        ignored, rows = parquet_samples(p, mapping)
        return ignored, rows, lambda: None
    try:
        fh = open(p, encoding="utf-8-sig", newline="")  # noqa: SIM115 - closed by the returned callable
    except FileNotFoundError:
        raise FileNotFoundError(f"--input {p}: no such file") from None
    try:
        src = CsvSamples(fh, str(p), mapping)
    except BaseException:
        fh.close()
        raise
    return src.ignored, src, fh.close


def stream_to_file(
    out: str | Path, force: bool, run: Callable[[Callable[[str], None]], StreamStats]
) -> StreamStats:
    """Call ``run(emit)`` writing every line into a temporary file beside ``out``, renamed onto it at the end.

    A crash or Ctrl-C leaves ``out`` as it was (no torn file). The header line is written first.

    Examples
    --------
    >>> est = load_estimator("models/nw")                                   # doctest: +SKIP
    >>> stream_to_file("live.csv", False, lambda emit: stream_estimates(est, samples, emit))  # doctest: +SKIP
    """
    check_output_file(out, force)
    with atomic_path(out, force=force) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        def emit(line: str) -> None:
            fh.write(line)
            fh.flush()

        emit(header_line())
        return run(emit)


# ----------------------------------------------------------------------------- runs


def _safe_id(name: str) -> str:
    out = "".join(c if c.isalnum() or c in "_.+-" else "_" for c in name).lstrip("_.+-")
    return out or "run"


def read_csv_run(path: str | Path, mapping: Mapping[str, str] | None = None) -> Run:
    """A CSV table (time and the 15 channels, one sample per row) as an unlabelled run named after the file.

    Empty cells are read as NaN (a fault the estimator reports); the sample
    period is the median time step.

    Examples
    --------
    >>> read_csv_run("log 1.csv").run_id   # doctest: +SKIP
    'log_1'
    """
    p = Path(path)
    try:
        df = pd.read_csv(p, encoding="utf-8-sig")
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such file") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: not a readable CSV table ({' '.join(str(exc).split())})") from None
    time_col, channels, _ignored = resolve_stream_columns(list(df.columns), str(p), mapping)
    cols = {"time": df.columns[time_col], **{name: df.columns[j] for j, name in channels.items()}}
    data = pd.DataFrame({k: pd.to_numeric(df[c], errors="coerce") for k, c in cols.items()})
    if data["time"].isna().any():
        i = int(np.flatnonzero(data["time"].isna().to_numpy())[0])
        raise ValueError(f"{p}: column {cols['time']!r} row {i + 1} ({df[cols['time']].iloc[i]!r}) is not a time")
    t = data["time"].to_numpy(dtype=np.float64)
    if t.size > 1 and (np.diff(t) <= 0).any():
        i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"{p}: time must increase; row {i + 1} at {t[i]:g} s follows {t[i - 1]:g} s")
    period = float(np.median(np.diff(t))) if t.size > 1 else 0.1
    return Run(RunMetadata(_safe_id(p.stem), sample_period_s=period, source="csv"), data)


def read_input_runs(path: str | Path, mapping: Mapping[str, str] | None = None) -> list[Run]:
    """The runs of ``--input``: a run folder, one ``.parquet`` run, or one ``.csv`` table.

    Examples
    --------
    >>> [r.run_id for r in read_input_runs("imported/")]   # doctest: +SKIP
    ['drive_2024']
    """
    p = Path(path)
    if p.is_file() and p.suffix.lower() == ".csv":
        return [read_csv_run(p, mapping)]
    return list(read_runs(p))


def _check_periods_online(runs: Sequence[Run], model_dir: str | Path) -> None:
    from .evaluate import check_run_periods

    doc_path = Path(model_dir) / "model.json"
    doc = read_json(doc_path) if doc_path.exists() else {}
    check_run_periods(runs, doc, model_dir)


def _progress(progress: bool, label: str) -> Progress:
    return Progress(TextColumn(f"[bold]{label}[/] " + "{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), disable=not progress, transient=False, console=Console(stderr=True))


def estimate_runs(
    estimator: OnlineEstimator, runs: Sequence[Run], progress: bool = False, label: str = "online"
) -> dict[str, pd.DataFrame]:
    """``estimator.run(run.data, details=True)`` for every run (the estimator reset before each).

    Examples
    --------
    >>> estimate_runs(load_estimator("models/nw"), list(read_runs("runs/")))["dlc_120"].columns[-1]  # doctest: +SKIP
    'win_p_dry'
    """
    out: dict[str, pd.DataFrame] = {}
    with _progress(progress, label) as bar:
        task = bar.add_task("runs", total=len(runs))
        for run in runs:
            bar.update(task, description=run.run_id)
            estimator.reset()
            out[run.run_id] = estimator.run(run.data, details=True)
            bar.advance(task)
    return out


def window_estimates(ticks: pd.DataFrame, confidence_threshold: float, excitation_threshold_g: float) -> pd.DataFrame:
    """Per-window estimates from the ``details`` columns of ``OnlineEstimator.run``.

    One row per tick that has a window (finite ``win_p_*``): the calibrated
    probabilities, ``confidence = max p``, ``mu = sum_s p_s * nominal_mu_s``
    and ``surface = argmax p`` when ``confidence >= confidence_threshold``
    and ``excitation >= excitation_threshold_g``, else ``unknown``.

    Examples
    --------
    >>> t = pd.DataFrame({"time": [0.0, 0.1], "excitation": [0.5, 0.01], "win_p_ice": [0.8, 0.8],
    ...                   "win_p_wet": [0.1, 0.1], "win_p_dry": [0.1, 0.1]})
    >>> window_estimates(t, 0.6, 0.05)["surface"].tolist()
    ['ice', 'unknown']
    """
    cols = [f"win_p_{s}" for s in SURFACE_NAMES]
    missing = [c for c in (*cols, "time", "excitation") if c not in ticks.columns]
    if missing:
        raise ValueError(f"the estimator's run() gave no column(s) {', '.join(missing)} (details=True)")
    p = ticks[cols].to_numpy(dtype=np.float64)
    ok = np.isfinite(p).all(axis=1)
    p = p[ok]
    exc = ticks["excitation"].to_numpy(dtype=np.float64)[ok]
    conf = p.max(axis=1) if len(p) else np.zeros(0)
    top = p.argmax(axis=1) if len(p) else np.zeros(0, dtype=np.int64)
    with np.errstate(invalid="ignore"):
        known = (conf >= confidence_threshold) & (exc >= excitation_threshold_g)
    nominal = np.array([NOMINAL_MU[Surface(k)] for k in range(len(SURFACE_NAMES))])
    names = np.array(SURFACE_NAMES, dtype=object)
    return pd.DataFrame({
        "time": ticks["time"].to_numpy(dtype=np.float64)[ok],
        "surface": np.where(known, names[top], "unknown") if len(p) else np.zeros(0, dtype=object),
        "mu": p @ nominal,
        "confidence": conf,
        "excitation": exc,
        **{f"p_{s}": p[:, k] for k, s in enumerate(SURFACE_NAMES)},
    })


def _write_table(df: pd.DataFrame, out: Path, force: bool) -> None:
    with atomic_path(out, force=force) as tmp:
        if out.suffix.lower() == ".parquet":
            df.to_parquet(tmp, index=False)
        else:
            df.to_csv(tmp, index=False, float_format="%.9g", na_rep="nan")


def predict(
    model_dir: str | Path,
    input_path: str | Path,
    out: str | Path,
    *,
    fused: bool = False,
    force: bool = False,
    mapping: Mapping[str, str] | None = None,
    calibrate: bool = True,
    progress: bool = True,
    **options: Any,
) -> dict[str, Any]:
    """Estimate every run of ``input_path`` (labels not needed) and write one table.

    Parameters
    ----------
    model_dir : path
        A saved model folder.
    input_path : path
        A run folder, one ``.parquet`` run or one ``.csv`` table.
    out : path
        ``.csv`` or ``.parquet`` (by suffix), written atomically; an existing
        file is replaced only with ``force``.
    fused : bool
        False: per-window estimates (:func:`window_estimates`, columns
        :data:`WINDOW_COLUMNS`); True: the fused online output per tick
        (``run_id`` and the estimate columns).
    force : bool
        Replace an existing ``out``.
    mapping : mapping, optional
        ``--map`` renames for a CSV input.
    calibrate : bool
        Use the model's calibration (:func:`load_estimator`).
    progress : bool
        Show a progress bar (on stderr).
    **options
        Estimator options (:func:`load_estimator`).

    Returns
    -------
    dict
        ``rows``, ``runs``, ``out``, ``surfaces`` (rows per reported surface).

    Examples
    --------
    >>> predict("models/nw", "imported/", "surfaces.csv", progress=False)["rows"]   # doctest: +SKIP
    31
    """
    dest = Path(out)
    if dest.suffix.lower() not in PREDICT_SUFFIXES:
        raise ValueError(f"--out {dest}: give a .csv or .parquet file name (the suffix picks the format)")
    check_output_file(dest, force)
    runs = read_input_runs(input_path, mapping)
    _check_periods_online(runs, model_dir)
    est = load_estimator(model_dir, calibrate, **options)
    ticks = estimate_runs(est, runs, progress, "predict")
    parts = []
    for run in runs:
        df = ticks[run.run_id]
        if fused:
            table = df.loc[:, list(STREAM_COLUMNS)].copy()
        else:
            table = window_estimates(df, est.options.confidence_threshold, est.options.excitation_threshold_g)
        table.insert(0, "run_id", run.run_id)
        parts.append(table)
    result = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(WINDOW_COLUMNS))
    _write_table(result, dest, force)
    counts = {str(k): int(v) for k, v in result["surface"].value_counts().items()} if len(result) else {}
    return {"rows": int(len(result)), "runs": [r.run_id for r in runs], "out": str(dest), "surfaces": counts}


# ----------------------------------------------------------------------------- evaluate-online


def _truth_source(run: Run) -> str:
    if "surface" in run.data.columns:
        return "surface column"
    if run.meta.surface is not None:
        return "metadata surface"
    return "mu column (Table 5.8 lookup)" if "mu" in run.data.columns else "metadata mu (Table 5.8 lookup)"


def truth_at_ticks(run: Run, tick_times: npt.ArrayLike, period: float) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """True surface and mu at each tick: the run's last sample at or before the tick (zero-order hold).

    Raises
    ------
    RunFormatError
        The run has no ground truth at all (names the run).

    Examples
    --------
    >>> y, mu = truth_at_ticks(run, [0.0, 0.1], 0.1)   # doctest: +SKIP
    """
    t = run.time
    ticks = np.asarray(tick_times, dtype=np.float64)
    idx = np.searchsorted(t, ticks + 1e-6 * period, side="right") - 1
    idx = np.clip(idx, 0, max(0, t.size - 1))
    surface = run.surface_per_sample()
    mu = run.mu_per_sample()
    before = ticks < t[0] - 1e-6 * period if t.size else np.ones(ticks.size, dtype=bool)
    y = np.where(before, om.UNKNOWN, surface[idx]).astype(np.int64)
    m = np.where(before, np.nan, mu[idx])
    return y, m


def _proba(df: pd.DataFrame, prefix: str) -> npt.NDArray[np.float64]:
    cols = [f"{prefix}{s}" for s in SURFACE_NAMES]
    if not all(c in df.columns for c in cols):
        return np.full((len(df), len(SURFACE_NAMES)), np.nan)
    return df[cols].to_numpy(dtype=np.float64)


@dataclass
class RunTicks:
    """One run's ticks as arrays, with the truth."""

    run_id: str
    time: npt.NDArray[np.float64]
    y: npt.NDArray[np.int64]
    mu_true: npt.NDArray[np.float64]
    reported: npt.NDArray[np.int64]
    mu: npt.NDArray[np.float64]
    confidence: npt.NDArray[np.float64]
    excitation: npt.NDArray[np.float64]
    state: list[str]
    p: npt.NDArray[np.float64]
    raw: npt.NDArray[np.float64]
    win: npt.NDArray[np.float64]


def run_ticks(run: Run, df: pd.DataFrame, period: float) -> RunTicks:
    """Arrays of one run's ``OnlineEstimator.run(..., details=True)`` output and the truth at its ticks.

    Examples
    --------
    >>> rt = run_ticks(run, est.run(run.data, details=True), 0.1)   # doctest: +SKIP
    >>> rt.win.shape[1]                                             # doctest: +SKIP
    3
    """
    t = df["time"].to_numpy(dtype=np.float64)
    y, mu_true = truth_at_ticks(run, t, period)
    return RunTicks(
        run.run_id, t, y, mu_true, om.surface_codes(df["surface"].tolist()),
        df["mu"].to_numpy(dtype=np.float64), df["confidence"].to_numpy(dtype=np.float64),
        df["excitation"].to_numpy(dtype=np.float64), [str(s) for s in df["state"]],
        _proba(df, "p_"), _proba(df, "raw_p_"), _proba(df, "win_p_"),
    )


@dataclass(frozen=True)
class OnlineEvalSettings:
    """The metric settings of ``evaluate-online`` (documented in :mod:`roadsurface.evaluation.online_metrics`)."""

    min_dwell_s: float = om.DEFAULT_MIN_DWELL_S
    settle_s: float = om.DEFAULT_SETTLE_S
    excited_within_s: float = om.DEFAULT_EXCITED_WITHIN_S
    n_bins: int = om.DEFAULT_BINS


def score_runs(
    ticks: Sequence[RunTicks], excitation_threshold_g: float, confidence_threshold: float,
    settings: OnlineEvalSettings | None = None,
) -> dict[str, Any]:
    """Every metric of ``evaluate-online``: per run and pooled over ``ticks``.

    Returns
    -------
    dict
        ``summary``, ``reliability`` (bins of ``raw_window``,
        ``calibrated_window``, ``fused``), ``risk_coverage``, ``changes``
        and ``runs`` (one dict per run).

    Examples
    --------
    >>> score_runs([rt], 0.1, 0.9)["summary"]["accuracy_all"]   # doctest: +SKIP
    0.9
    """
    s = settings or OnlineEvalSettings()
    per_run: list[dict[str, Any]] = []
    changes: list[tuple[str, om.SurfaceChange]] = []
    fc_total = om.FalseChanges(0, 0, 0.0)
    for rt in ticks:
        cs = om.detection_delays(rt.time, rt.y, rt.reported, rt.excitation, excitation_threshold_g,
                                 s.min_dwell_s, s.excited_within_s)
        fc = om.false_changes(rt.time, rt.y, rt.reported, s.settle_s)
        fc_total = fc_total + fc
        changes += [(rt.run_id, c) for c in cs]
        sel = om.selective_scores(rt.y, rt.reported)
        states: dict[str, int] = {}
        for st in rt.state:
            states[st] = states.get(st, 0) + 1
        per_run.append({
            "run_id": rt.run_id,
            "ticks": int(rt.time.size),
            "duration_s": float(rt.time[-1] - rt.time[0]) if rt.time.size else 0.0,
            "accuracy_all": sel["accuracy_all"],
            "coverage": sel["coverage"],
            "selective_accuracy": sel["selective_accuracy"],
            "changes": [c.to_dict() for c in cs],
            "false_changes": fc.to_dict(),
            "false_change_times_s": list(fc.times_s),
            "ece_fused": om._num(om.reliability(rt.y, rt.p, s.n_bins).ece),
            "mu_mae": om.mu_abs_error(rt.mu_true, rt.mu),
            "states": states,
        })

    def cat(get: Callable[[RunTicks], np.ndarray]) -> np.ndarray:
        parts = [get(rt) for rt in ticks]
        return np.concatenate(parts) if parts else np.zeros(0)

    y = cat(lambda r: r.y).astype(np.int64)
    rep = cat(lambda r: r.reported).astype(np.int64)
    p = np.concatenate([r.p for r in ticks]) if ticks else np.zeros((0, 3))
    raw = np.concatenate([r.raw for r in ticks]) if ticks else np.zeros((0, 3))
    win = np.concatenate([r.win for r in ticks]) if ticks else np.zeros((0, 3))
    rel = {"raw_window": om.reliability(y, raw, s.n_bins), "calibrated_window": om.reliability(y, win, s.n_bins),
           "fused": om.reliability(y, p, s.n_bins)}
    rc = {"fused": om.risk_coverage(y, p), "calibrated_window": om.risk_coverage(y, win)}
    sel = om.selective_scores(y, rep)
    from ..evaluation.probability import brier_score

    known = (y != om.UNKNOWN) & np.isfinite(p).all(axis=1)
    delays = om.summarise_delays([c for _, c in changes])
    summary = {
        "ticks": int(y.size),
        "accuracy_all": sel["accuracy_all"],
        "selective": {"coverage": sel["coverage"], "accuracy": sel["selective_accuracy"],
                      "confident_ticks": sel["confident"]},
        "detection_delay_s": delays,
        "false_changes": fc_total.to_dict(),
        "ece": {k: om._num(v.ece) for k, v in rel.items()},
        "brier_fused": om._num(brier_score(p[known], y[known])) if known.any() else None,
        "aurc": {k: om._num(v.aurc) for k, v in rc.items()},
        "mu_mae": om.mu_abs_error(cat(lambda r: r.mu_true), cat(lambda r: r.mu)),
    }
    return {
        "summary": summary,
        "reliability": {k: v.to_dict() for k, v in rel.items()},
        "risk_coverage": {k: v.to_dict() for k, v in rc.items()},
        "changes": [{"run_id": rid, **c.to_dict()} for rid, c in changes],
        "runs": per_run,
        "_objects": {"reliability": rel, "risk_coverage": rc, "changes": [c for _, c in changes]},
    }


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _sec(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f} s"


def _n(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def render_online_report(doc: Mapping[str, Any]) -> str:
    """The Markdown text of ``evaluate-online``'s report; figure links point into ``figures/``.

    Examples
    --------
    >>> render_online_report(read_json("online_eval/online.json")).splitlines()[0]   # doctest: +SKIP
    '# Online surface estimate: nadaraya_watson'
    """
    cfg = doc["config"]
    s = doc["summary"]
    opts = cfg["estimator"]
    d = s["detection_delay_s"]
    ex = d["excited"]
    fc = s["false_changes"]
    lines = [
        f"# Online surface estimate: {cfg['model_name']}",
        "",
        f"Model `{cfg.get('model_dir', cfg['model_name'])}` on {len(doc['runs'])} run(s) of "
        f"`{cfg.get('runs_dir', '-')}` (split {cfg.get('split', '-')}), "
        f"{s['ticks']} ticks of {cfg['sample_period_s']:g} s. Estimator options: "
        + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in opts.items()) + ".",
        "",
        "## Summary",
        "",
        _table(["metric", "value"], [
            ["accuracy, every tick (unknown counts as wrong)", _pct(s["accuracy_all"])],
            ["coverage (ticks with a surface)", _pct(s["selective"]["coverage"])],
            ["selective accuracy (of the ticks with a surface)", _pct(s["selective"]["accuracy"])],
            [f"detection delay, median / 90th percentile ({d['changes']} changes)",
             f"{_sec(d['median_s'])} / {_sec(d['p90_s'])}"],
            ["changes never detected", _pct(d["share_undetected"])],
            [f"excited changes: delay median / 90th percentile ({ex['changes']} changes)",
             f"{_sec(ex['median_s'])} / {_sec(ex['p90_s'])}"],
            ["excited changes never detected", _pct(ex["share_undetected"])],
            ["false changes per hour (count / hours evaluated)",
             f"{_n(fc['per_hour'], 2)} ({fc['count']} / {fc['hours']:.4f} h)"],
            ["ECE per window, raw model output", _n(s["ece"]["raw_window"])],
            ["ECE per window, calibrated", _n(s["ece"]["calibrated_window"])],
            ["ECE of the fused output", _n(s["ece"]["fused"])],
            ["Brier score of the fused output", _n(s["brier_fused"])],
            ["AURC fused / per window", f"{_n(s['aurc']['fused'])} / {_n(s['aurc']['calibrated_window'])}"],
            ["mean absolute error of mu", _n(s["mu_mae"])],
        ]),
        "",
        f"A surface change is a change of the true per-sample surface that then holds for at least "
        f"{cfg['min_dwell_s']:g} s; its delay runs to the first tick reporting the new surface (before the next "
        f"change). It is excited when the excitation reaches {opts.get('excitation_threshold_g')} g within "
        f"{cfg['excited_within_s']:g} s. False changes are counted on stretches of constant true surface after a "
        f"settling margin (until the first correct report, at most {cfg['settle_s']:g} s): a change of the reported "
        "known surface (unknown gaps skipped) to a wrong surface. ECE: 10 equal-width bins of the top probability. "
        "Definitions and formulas: docs/online-cli.md.",
        "",
        "## Calibration",
        "",
        f"![reliability]({FIGURES_DIR}/reliability.png)",
        "",
        "## Selective prediction",
        "",
        f"![risk-coverage]({FIGURES_DIR}/risk_coverage.png)",
        "",
        "## Detection delay",
        "",
        f"![delays]({FIGURES_DIR}/delays.png)",
        "",
    ]
    if doc["changes"]:
        rows = [[c["run_id"], f"{c['time_s']:.2f} s", f"{c['before']} -> {c['after']}", _sec(c["delay_s"])
                 if c["delay_s"] is not None else "never", "yes" if c["excited"] else "no"]
                for c in doc["changes"][:50]]
        lines += [_table(["run", "time", "change", "delay", "excited"], rows), ""]
        if len(doc["changes"]) > 50:
            lines += [f"({len(doc['changes'])} changes in all; every one is in {ONLINE_FILE}.)", ""]
    else:
        lines += ["No surface change in these runs (runs on one surface only).", ""]
    lines += ["## Runs", ""]
    rows = []
    for r in doc["runs"]:
        rows.append([r["run_id"], r["truth"], str(r["ticks"]), _pct(r["accuracy_all"]), _pct(r["coverage"]),
                     _pct(r["selective_accuracy"]), str(len(r["changes"])),
                     str(sum(c["delay_s"] is not None for c in r["changes"])), str(r["false_changes"]["count"])])
    lines += [_table(["run", "truth", "ticks", "accuracy", "coverage", "selective accuracy", "changes", "detected",
                      "false changes"], rows), ""]
    drawn = [r for r in doc["runs"] if r.get("figure")]
    if drawn:
        more = len(doc["runs"]) - len(drawn)
        lines += ["## Timelines", ""]
        if more:
            lines += [f"The first {len(drawn)} runs (of {len(doc['runs'])}; `--timelines` draws more).", ""]
        for r in drawn:
            lines += [f"### {r['run_id']}", "", f"![{r['run_id']}]({r['figure']})", ""]
    return "\n".join(lines)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def evaluate_online(
    model_dir: str | Path,
    runs_dir: str | Path,
    out: str | Path,
    *,
    split: str | None = "auto",
    allow_train_runs: bool = False,
    max_timelines: int = DEFAULT_MAX_TIMELINES,
    settings: OnlineEvalSettings | None = None,
    force: bool = False,
    calibrate: bool = True,
    progress: bool = True,
    console: Console | None = None,
    command: str | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Run the online estimator over runs with ground truth and write ``online.json`` and a report.

    Runs are chosen by :func:`~roadsurface.workflows.evaluate.choose_evaluation_runs`
    (``split="auto"``: the ``test`` runs, else those the model never saw;
    ``None``: all; training runs refused unless ``allow_train_runs``) and must
    have the model's sample period. The truth is the per-sample ``surface``
    column; a run without one is scored against its metadata surface or mu
    (said on the console; such a run has no surface change). ``out`` is
    checked before any work and written whole (a staging folder renamed into
    place; marker ``online.json``).

    Parameters
    ----------
    model_dir, runs_dir, out : path
        Model folder, run folder (or one run file), result folder.
    split : str or None
        ``"auto"``, ``None`` (all) or a split name.
    allow_train_runs : bool
        Score runs the model was trained on (a warning).
    max_timelines : int
        Runs drawn as a timeline figure (the first ones).
    settings : OnlineEvalSettings, optional
        Metric settings.
    force : bool
        Replace an earlier result folder.
    calibrate : bool
        Use the model's calibration (:func:`load_estimator`).
    progress : bool
        Progress bars.
    console : Console, optional
        For messages.
    command : str, optional
        Recorded in ``online.json``.
    **options
        Estimator options (:func:`load_estimator`).

    Returns
    -------
    dict
        The ``online.json`` document.

    Examples
    --------
    >>> doc = evaluate_online("models/nw", "runs/", "online_eval/", progress=False)   # doctest: +SKIP
    >>> doc["summary"]["detection_delay_s"]["median_s"]                               # doctest: +SKIP
    0.9
    """
    from .evaluate import choose_evaluation_runs

    con = console or Console(stderr=True)
    t_start = time.perf_counter()
    s = settings or OnlineEvalSettings()
    if max_timelines < 0:
        raise ValueError(f"--timelines must be >= 0, got {max_timelines}")
    dest = Path(out)
    check_output_dir(dest, force, ONLINE_FILE, inputs=(runs_dir, model_dir))
    rec_path = Path(model_dir) / TRAINING_RECORD
    record = dict(read_json(rec_path)) if rec_path.exists() else {}
    all_runs = list(read_runs(runs_dir))
    chosen = choose_evaluation_runs(all_runs, split, record, runs_dir, allow_train_runs, con)
    _check_periods_online(chosen, model_dir)
    for r in chosen:  # every run needs some truth: fail before the work, naming the run
        try:
            r.surface_per_sample()
        except RunFormatError as exc:
            raise ValueError(f"{exc}; evaluate-online needs the true surface (a per-sample 'surface' column, "
                             "or the run's surface / mu); use `roadsurface predict` for unlabelled logs") from None
    without = [r.run_id for r in chosen if "surface" not in r.data.columns]
    if without:
        warn(f"{len(without)} of {len(chosen)} run(s) have no per-sample 'surface' column (first: {without[0]}); "
             "they are scored against their metadata surface or mu, and show no surface change")
    est = load_estimator(model_dir, calibrate, **options)
    mname = record.get("name") or Path(model_dir).name
    config = {
        "command": command,
        "model_dir": str(model_dir),
        "model_name": str(mname),
        "runs_dir": str(runs_dir),
        "split": split if split is not None else "all",
        "allow_train_runs": allow_train_runs,
    }
    with atomic_dir(dest, force=force, marker=ONLINE_FILE, inputs=(runs_dir, model_dir)) as stage:
        doc = write_online_evaluation(est, chosen, stage, model_name=str(mname), settings=s,
                                      max_timelines=max_timelines, progress=progress, config=config,
                                      t_start=t_start)
    return doc


def write_online_evaluation(
    est: OnlineEstimator,
    chosen: Sequence[Run],
    stage: Path,
    *,
    model_name: str,
    settings: OnlineEvalSettings | None = None,
    max_timelines: int = 12,
    progress: bool = True,
    config: Mapping[str, Any] | None = None,
    t_start: float | None = None,
) -> dict[str, Any]:
    """Score ``est`` on runs with ground truth and write ``online.json``, ``report.md`` and figures into ``stage``.

    ``stage`` is an empty folder the caller makes atomic (``evaluate-online``'s
    staging folder, or a sub-folder of ``reproduce``'s). Returns the document.
    """
    from ..evaluation import online_figures as figs
    from ..evaluation.results import to_jsonable

    s = settings or OnlineEvalSettings()
    t_start = time.perf_counter() if t_start is None else t_start
    period = float(chosen[0].meta.sample_period_s)
    outputs = estimate_runs(est, chosen, progress, "evaluate-online")
    ticks = [run_ticks(r, outputs[r.run_id], period) for r in chosen]
    thr_e = float(est.options.excitation_threshold_g)
    thr_c = float(est.options.confidence_threshold)
    scores = score_runs(ticks, thr_e, thr_c, s)
    objects = scores.pop("_objects")
    by_id = {r.run_id: r for r in chosen}
    for r in scores["runs"]:
        r["truth"] = _truth_source(by_id[r["run_id"]])
        r["figure"] = None
    draw = [rt for rt in ticks if rt.time.size][:max_timelines]
    for rt in draw:
        next(r for r in scores["runs"] if r["run_id"] == rt.run_id)["figure"] = (
            f"{FIGURES_DIR}/timeline_{_safe(rt.run_id)}.png")
    mname = model_name
    doc: dict[str, Any] = {
        "kind": "roadsurface.online_evaluation",
        "version": 1,
        "config": {
            **dict(config or {}),
            "sample_period_s": period,
            "estimator": estimator_config(est),
            "min_dwell_s": s.min_dwell_s,
            "settle_s": s.settle_s,
            "excited_within_s": s.excited_within_s,
            "n_bins": s.n_bins,
            "max_timelines": max_timelines,
        },
        **scores,
    }
    sel = doc["summary"]["selective"]
    fused_point = (sel["coverage"] or 0.0, 1.0 - sel["accuracy"] if sel["accuracy"] is not None else math.nan)
    fig_dir = stage / FIGURES_DIR
    fig_dir.mkdir(parents=True, exist_ok=True)
    jobs: list[tuple[str, Callable[[], Path]]] = [
        ("reliability", lambda: figs.plot_reliability(fig_dir / "reliability.png", {
            "per window, raw": objects["reliability"]["raw_window"],
            "per window, calibrated": objects["reliability"]["calibrated_window"],
            "fused": objects["reliability"]["fused"]}, title=f"Reliability: {mname}")),
        ("risk-coverage", lambda: figs.plot_risk_coverage(fig_dir / "risk_coverage.png", {
            "fused": objects["risk_coverage"]["fused"],
            "per window, calibrated": objects["risk_coverage"]["calibrated_window"]},
            {"fused": fused_point})),
        ("delays", lambda: figs.plot_delays(fig_dir / "delays.png", [c.delay_s for c in objects["changes"]],
                                            [c.excited for c in objects["changes"]])),
    ]
    for rt in draw:
        def timeline(rt: RunTicks = rt) -> Path:
            return figs.plot_timeline(
                fig_dir / f"timeline_{_safe(rt.run_id)}.png", rt.run_id, rt.time, rt.y, rt.reported,
                rt.mu_true, rt.mu, rt.p, rt.confidence, rt.excitation, rt.state, thr_c, thr_e)
        jobs.append((f"timeline {rt.run_id}", timeline))
    with _progress(progress, "report") as bar:
        task = bar.add_task("figures", total=len(jobs))
        for desc, job in jobs:
            bar.update(task, description=desc)
            job()
            bar.advance(task)
    doc["timings"] = {"total": time.perf_counter() - t_start}
    write_text(stage / REPORT_FILE, render_online_report(doc))
    doc = to_jsonable(doc)
    write_json(stage / ONLINE_FILE, doc)
    return doc
