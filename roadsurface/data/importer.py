"""Import CSV exports (CarSim) and test-drive logs as runs in the run format.

:func:`import_csv` reads one CSV file, checks its labels against ``--surface`` /
``--mu``, repairs it when lenient and resamples it into a
:class:`~roadsurface.data.runs.Run`; :func:`import_signals` does the same for the
signals of a log; :func:`import_files` imports many files into a run folder, all
or nothing. This module builds the runs; the steps are their own modules:

* :mod:`~roadsurface.data.csv_reader`: the CSV input (text, delimiter, units row);
* :mod:`~roadsurface.data.column_map`: which column gives which channel (``--map``);
* :mod:`~roadsurface.data.units`: unit spellings and conversions;
* :mod:`~roadsurface.data.samples`: the checks of the raw samples, lenient repair;
* :mod:`~roadsurface.data.resampling`: resampling onto the run grid;
* :mod:`~roadsurface.data.ground_truth`: ``--surface`` / ``--mu`` against the labels.

Other sources
-------------
MDF files and CAN logs (:mod:`roadsurface.data.logformats`) come as signals
on their own time bases (:class:`LogSignal`). :func:`import_signals` puts
each through :func:`~roadsurface.data.samples.check_samples`, the checks of a
CSV column, converts the units :func:`~roadsurface.data.units.unit_factor`
knows, and resamples every signal by the rules of
:mod:`~roadsurface.data.resampling` onto one grid over the time they all share;
:func:`roadsurface.data.logformats.import_files` is :func:`import_files` with
the reader picked by suffix.
"""

from __future__ import annotations

import hashlib
import re
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from .._warn import warn
from .channels import CHANNEL_BY_NAME, CHANNEL_NAMES
from .column_map import EXTRA_COLUMNS
from .csv_reader import read_csv
from .ground_truth import RunInfo, has_ground_truth, label_conflicts
from .problems import DataValidationError, Problem, ValidationReport, sample_locator
from .resampling import output_times, resample
from .run_checks import validate_run
from .run_folders import write_runs
from .run_metadata import RunMetadata
from .runs import Run
from .samples import CsvData, ImportOptions, _fmt, check_samples, repair_missing
from .units import UNIT_CONVERSIONS, unit_factor

_RUN_ID_BAD = re.compile(r"[^A-Za-z0-9_.+-]+")


def sanitise_run_id(stem: str) -> str:
    """A valid run id from a file stem: runs of other characters become ``_``.

    Examples
    --------
    >>> sanitise_run_id("DLC 120 km/h (dry)")
    'DLC_120_km_h_dry'
    """
    s = _RUN_ID_BAD.sub("_", stem).strip("_.+-")
    return s or "run"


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
    report.extend(label_conflicts(data, meta_in))
    if not report.ok:
        return None, report
    filled = repair_missing(data) if opts.lenient else 0
    if filled or data.n_gaps:
        report.notes.append(
            f"repaired {filled} missing cell(s) by interpolation and bridged {data.n_gaps} time gap(s) "
            f"({data.gap_samples} missing sample(s)); --max-gap {opts.max_gap}"
        )
    grid, cols, used = resample(data.time, data.columns, opts.period_s, opts.method)
    run = _make_run(Path(path), grid, cols, opts, meta_in, "carsim", {
        "input_samples": len(data.time),
        "input_median_interval_s": data.median_interval_s,
        "input_time_unit": data.time_unit,
        "resample_method": used,
        "column_map": dict(opts.mapping),
        "repaired_cells": filled,
        "bridged_gaps": data.n_gaps,
    })
    return run, report


def _make_run(p: Path, grid: npt.NDArray[np.float64], cols: Mapping[str, npt.NDArray[np.float64]],
              opts: ImportOptions, meta_in: RunInfo, default_source: str, extra: Mapping[str, Any]) -> Run:
    """The run of resampled columns, with its metadata; checked against the run format."""
    frame: dict[str, Any] = {"time": grid}
    frame.update({c: cols[c] for c in CHANNEL_NAMES})
    for name in EXTRA_COLUMNS:
        if name in cols:
            frame[name] = cols[name].astype(np.int64) if name == "surface" else cols[name]
    meta = RunMetadata(
        run_id=meta_in.run_id or sanitise_run_id(p.stem),
        sample_period_s=opts.period_s,
        source=meta_in.source or default_source,
        maneuver=meta_in.maneuver,
        target_speed_kmh=meta_in.target_speed_kmh,
        surface=meta_in.surface,
        mu=meta_in.mu,
        vehicle=meta_in.vehicle,
        extra={"imported_from": p.name, "source_sha256": _sha256(p), **extra},
    )
    run = Run(meta, pd.DataFrame(frame))
    own = validate_run(run, str(p))
    if own:  # the resampler must produce a valid run; anything else is a bug worth seeing
        raise AssertionError(f"{p}: resampled run failed validation: {own[0]}")
    return run


# ----------------------------------------------------------------------------- multi-rate logs


@dataclass
class LogSignal:
    """One signal of a measurement log on its own time base (an MDF channel, a decoded CAN signal).

    The readers of :mod:`~roadsurface.data.logformats` make these after
    matching the file's signal names to channels; :func:`import_signals` checks
    and resamples them.

    Attributes
    ----------
    name : str
        The signal as named in the file.
    target : str
        The channel or extra column (:data:`EXTRA_COLUMNS`) it gives.
    time : ndarray
        Its sample times (s), as recorded.
    values : ndarray
        Its samples in ``unit`` (NaN = missing).
    unit : str
        Its unit in the file (``""`` when it has none: taken as the channel's).
    where : str
        Where it is in the file, for messages (``"group 2"``,
        ``"message WheelSpeeds (0x100)"``).
    """

    name: str
    target: str
    time: npt.NDArray[np.float64]
    values: npt.NDArray[np.float64]
    unit: str = ""
    where: str = ""

    @property
    def label(self) -> str:
        """The signal as problems name it: ``"yaw rate (-> AVz)"`` when renamed."""
        return self.name if self.name == self.target else f"{self.name} (-> {self.target})"


def _numeric_cells(values: npt.ArrayLike) -> pd.Series:
    """Numbers as cells for :func:`check_samples`: non-finite values as their text (``nan``, ``inf``)."""
    v = np.asarray(values, dtype=np.float64)
    cells = v.astype(object)
    bad = ~np.isfinite(v)
    if bad.any():
        cells[bad] = [str(x) for x in v[bad]]
    return pd.Series(cells, dtype=object)


def _span(d: CsvData) -> str:
    return f"{_fmt(float(d.time[0]))}..{_fmt(float(d.time[-1]))} s"


def import_signals(
    path: str | Path,
    signals: Sequence[LogSignal],
    options: ImportOptions | None = None,
    info: RunInfo | None = None,
    report: ValidationReport | None = None,
    extra: Mapping[str, Any] | None = None,
) -> tuple[Run | None, ValidationReport]:
    """Check, (when lenient) repair and resample the signals of one log into a run.

    The log counterpart of :func:`import_csv`, with its rules:

    * units: a signal in a unit that is not its channel's is converted when
      :func:`unit_factor` knows the unit (``m/s`` -> ``km/h``, noted in the
      report) and refused (``unit``, naming the signal and its unit)
      otherwise; a signal without a unit is taken in the channel's unit;
    * every signal gets the checks of a CSV column (:func:`check_samples`) on
      its own time base: missing (NaN) and infinite values, physical range,
      time order, gaps, the period; ``row`` in a problem is the signal's
      1-based sample number;
    * the run's grid ``t_0 + k P`` spans the time all signals share (from the
      latest first sample to the earliest last one; ``time_span`` when that
      is shorter than one period); each signal is resampled onto it with the
      method chosen from its own median interval (box average when at least
      2x faster than the run, else interpolation), labels by sample-and-hold.

    Parameters
    ----------
    path : path
        The log file (for the run id, the metadata and the problems).
    signals : sequence of LogSignal
        One per target: the 15 channels and any extras.
    options, info : optional
        See :func:`import_csv`.
    report : ValidationReport, optional
        The reader's report (problems found while reading); added to.
    extra : mapping, optional
        More metadata for the run's ``extra`` (the reader's: format, DBC ...).

    Returns
    -------
    Run or None, ValidationReport
        The run (``None`` when the report has errors) and the report.
    """
    opts = options or ImportOptions()
    meta_in = info or RunInfo()
    p = Path(path)
    file = str(path)
    rep = report if report is not None else ValidationReport(file, lenient=opts.lenient)
    datas: dict[str, CsvData] = {}
    used_signals: dict[str, LogSignal] = {}
    factors: dict[str, float] = {}
    no_unit: list[str] = []
    for sig in signals:
        values = np.asarray(sig.values, dtype=np.float64)
        factor = 1.0
        ch = CHANNEL_BY_NAME.get(sig.target)
        if ch is not None and not sig.unit.strip():
            no_unit.append(sig.label)
        elif ch is not None:
            f = unit_factor(sig.unit, ch.unit)
            if f is None:
                known = ", ".join([ch.unit, *UNIT_CONVERSIONS.get(ch.unit, {})])
                at = f" ({sig.where})" if sig.where else ""
                rep.extend([Problem(file, "unit", f"signal {sig.name!r}{at} is in {sig.unit!r}, which is not "
                                    f"{ch.name}'s unit {ch.unit} (Table 5.1) nor one converted to it ({known}); "
                                    "convert the signal first or map another one", sig.label, value=sig.unit)])
                continue
            if f != 1.0:
                factor, values = f, values * f
                rep.notes.append(f"converted {sig.label} from {sig.unit} to {ch.unit} (x {_fmt(f)})")
        if len(sig.time) != len(values):
            rep.extend([Problem(file, "parse", f"signal {sig.name!r} has {len(values)} samples but "
                                f"{len(sig.time)} times", sig.label)])
            continue
        if len(values) < 2:
            rep.extend([Problem(file, "empty", f"signal {sig.name!r} has {len(values)} sample(s); at least 2 are "
                                "needed to know its rate", sig.label)])
            continue
        cells = {"time": _numeric_cells(sig.time), sig.target: _numeric_cells(values)}
        data, problems = check_samples(file, cells, {"time": sig.label, sig.target: sig.label}, opts,
                                       sample_locator, time_unit="s")
        rep.extend(problems)
        if data is not None:
            datas[sig.target] = data
            used_signals[sig.target] = sig
            factors[sig.target] = factor
    if no_unit:
        rep.notes.append(f"{len(no_unit)} signal(s) carry no unit and are taken in Table 5.1's units: "
                         + ", ".join(no_unit[:8]) + (", ..." if len(no_unit) > 8 else ""))
    if rep.ok:  # a reader reports what it could not find; this is the backstop
        rep.extend([Problem(file, "missing_channel", f"required channel {c} is missing", c)
                    for c in CHANNEL_NAMES if c not in datas])
    if not rep.ok:
        return None, rep
    t0 = max(float(d.time[0]) for d in datas.values())
    t1 = min(float(d.time[-1]) for d in datas.values())
    if t1 - t0 < opts.period_s * (1 - 1e-9):
        late = max(datas, key=lambda k: float(datas[k].time[0]))
        early = min(datas, key=lambda k: float(datas[k].time[-1]))
        shared = f"from {_fmt(t0)} s to {_fmt(t1)} s" if t1 >= t0 else "no time at all"
        rep.extend([Problem(file, "time_span", f"the signals share {shared}: {datas[late].labels[late]} covers "
                            f"{_span(datas[late])} and {datas[early].labels[early]} {_span(datas[early])}; a run "
                            f"needs at least 2 samples of --period {_fmt(opts.period_s)} s in the shared span")])
        return None, rep
    for d in datas.values():
        rep.extend(label_conflicts(d, meta_in))
    if not rep.ok:
        return None, rep
    filled = sum(repair_missing(d) for d in datas.values()) if opts.lenient else 0
    n_gaps = sum(d.n_gaps for d in datas.values())
    if filled or n_gaps:
        rep.notes.append(
            f"repaired {filled} missing value(s) by interpolation and bridged {n_gaps} time gap(s) "
            f"({sum(d.gap_samples for d in datas.values())} missing sample(s)); --max-gap {opts.max_gap}"
        )
    starts = [float(d.time[0]) for d in datas.values()]
    ends = [float(d.time[-1]) for d in datas.values()]
    if t0 - min(starts) > opts.period_s or max(ends) - t1 > opts.period_s:
        rep.notes.append(f"the run covers {_fmt(t0)}..{_fmt(t1)} s, the time all signals share (they start "
                         f"between {_fmt(min(starts))} and {_fmt(t0)} s and end between {_fmt(t1)} and "
                         f"{_fmt(max(ends))} s)")
    grid = output_times(t0, t1, opts.period_s)
    cols: dict[str, npt.NDArray[np.float64]] = {}
    methods: dict[str, str] = {}
    for target, d in datas.items():
        _, out, methods[target] = resample(d.time, d.columns, opts.period_s, opts.method, grid=grid)
        cols.update(out)
    kinds = sorted(set(methods.values()))
    run = _make_run(p, grid, cols, opts, meta_in, "log", {
        **(extra or {}),
        "input_samples": sum(len(d.time) for d in datas.values()),
        "input_median_interval_s": min(d.median_interval_s for d in datas.values()),
        "input_time_unit": "s",
        "resample_method": kinds[0] if len(kinds) == 1 else "mixed",
        "column_map": dict(opts.mapping),
        "signals": {
            target: {"signal": used_signals[target].name, "unit": used_signals[target].unit,
                     "factor": factors[target], "samples": len(d.time),
                     "median_interval_s": d.median_interval_s, "resample_method": methods[target]}
            for target, d in datas.items()
        },
        "repaired_cells": filled,
        "bridged_gaps": n_gaps,
    })
    return run, rep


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
    read: Callable[[str | Path, ImportOptions | None, RunInfo | None], tuple[Run | None, ValidationReport]]
    | None = None,
) -> ImportResult:
    """Import files (CSV, or any kind ``read`` reads) into the run folder ``out``: all or nothing.

    Every file is read and checked first; if any has an error (or two files
    would give the same run id) a :class:`DataValidationError` listing every
    problem is raised and nothing is written. Then the runs are written with
    :func:`~roadsurface.data.run_folders.write_runs` (atomic; existing run files are
    refused without ``force``, raising
    :class:`~roadsurface._io.OutputExistsError` before any write).

    Parameters
    ----------
    files : sequence of path
        Input files (CSV files unless ``read`` reads others).
    out : path
        Run folder (created when needed).
    options, info : optional
        See :func:`import_csv`. ``info.run_id`` requires a single file.
    force : bool
        Overwrite existing runs of the same ids.
    iterate : callable, optional
        Wraps the file list for progress display.
    read : callable, optional
        ``read(file, options, info) -> (run or None, report)`` for each file;
        default :func:`import_csv`.
        :func:`roadsurface.data.logformats.import_files` passes the reader
        that picks CSV, MDF or CAN log by suffix.
    """
    if not files:
        raise ValueError("no input files given")
    meta_in = info or RunInfo()
    if meta_in.run_id is not None and len(files) > 1:
        raise ValueError("--run-id names one run; give a single FILE or leave it out")
    read = read or import_csv
    reports: list[ValidationReport] = []
    runs: list[Run] = []
    for f in (iterate or (lambda x: x))(files):
        run, report = read(f, options, meta_in)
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
    unlabelled = [r.run_id for r in runs if not has_ground_truth(r)]
    if unlabelled:
        listed = ", ".join(unlabelled[:5]) + (", ..." if len(unlabelled) > 5 else "")
        warn(f"{len(unlabelled)} of {len(runs)} imported run(s) have no ground truth ({listed}): no --surface or "
             "--mu and no surface or mu column; `roadsurface train` and `evaluate` will need a surface or mu "
             "(import again with --surface or --mu and --force)")
    return ImportResult(paths, runs, reports)
