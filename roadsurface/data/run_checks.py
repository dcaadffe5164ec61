"""Checks of data in the run format: one run, one run file, a run folder and its manifest.

What ``roadsurface validate`` does with a ``.parquet`` file or a run folder,
and the check every run the importer makes must pass (:func:`validate_run`).
Problems name the file and the 1-based sample number.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .channels import CHANNEL_BY_NAME, CHANNEL_NAMES
from .column_checks import check_labels, check_range, check_time_order
from .manifest import MANIFEST_NAME, read_manifest
from .problems import Problem, ValidationReport, _cell_problems, _fmt, sample_locator
from .run_metadata import RunFormatError
from .runs import Run, read_run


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
    if run.n_samples < 2:
        problems.append(Problem(file, "empty", f"run {run.run_id} has 1 sample; a run needs at least 2"))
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
        report.extend([Problem(str(p), "run_format", str(exc).removeprefix(f"{p}: "))])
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
    if (root / MANIFEST_NAME).exists():
        extra = sorted(set(present) - set(listed))
        if extra:
            more = f" and {len(extra) - 5} more" if len(extra) > 5 else ""
            manifest_report.notes.append(
                f"{len(extra)} run file(s) not in the manifest, ignored by every command: "
                f"{', '.join(extra[:5])}{more} (left by an interrupted write, or copied in; add them with "
                "roadsurface.data.run_folders.add_to_manifest)")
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
