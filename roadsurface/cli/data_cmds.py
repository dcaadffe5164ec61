"""Data subcommands: ``import``, ``inspect``, ``validate`` and ``catalog``.

``import`` turns CarSim CSV exports and test-drive logs into runs (see
:mod:`roadsurface.data.importer`), ``inspect`` shows what a run folder holds,
``validate`` checks a CSV, a run file or a run folder (exit 1 with the reasons
when invalid), and ``catalog`` prints a scenario catalog (the thesis's by
default) or, as ``catalog sweep``, writes a factorial one
(:func:`~roadsurface.data.sweep.sweep_catalog`).
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import typer
from rich.markup import escape
from rich.progress import track
from rich.table import Table
from rich.text import Text
from typer.core import TyperCommand

from .._io import OutputExistsError, check_output_file, write_text
from ..data.catalog import ALL_MANEUVERS, SPEEDLESS_MANEUVERS, SPLITS, Catalog, CatalogError
from ..data.channels import CHANNELS
from ..data.column_checks import DEFAULT_MAX_GAP
from ..data.column_map import EXTRA_COLUMNS, load_mapping_file, merge_mappings, parse_mapping
from ..data.csv_reader import read_csv
from ..data.ground_truth import RunInfo
from ..data.logformats import import_files
from ..data.manifest import MANIFEST_NAME
from ..data.problems import DataValidationError, ValidationReport, count_problems
from ..data.resampling import DEFAULT_PERIOD_S, METHODS
from ..data.run_checks import validate_run_file, validate_run_folder
from ..data.run_folders import RunSet, read_runs
from ..data.samples import ImportOptions
from ..data.surfaces import surface_library
from ..data.sweep import SweepError, describe_counts, sweep_catalog, sweep_counts
from ..data.units import TIME_UNIT_CHOICES
from ._common import (
    EXIT_INVALID,
    EXIT_USAGE,
    console,
    err_console,
    error_message,
    fail,
    note_line,
    one_line,
    say,
    show_table,
    user_errors,
    warn_line,
)


class CatalogFormat(StrEnum):
    """Output format of ``roadsurface catalog``."""

    table = "table"
    csv = "csv"


_MAP_HELP = (
    "Rename a column of the input: NAME=CHANNEL, e.g. --map yaw_rate=AVz (repeat for more "
    "columns). CHANNEL is one of the 15 channels, time, mu, surface, throttle, brake, x, y, "
    "or - to drop the column."
)
_MAX_GAP_HELP = (
    "Longest gap, in input samples, that --lenient repairs: missing rows in time, or "
    "consecutive empty/NaN cells in a column. Longer gaps are always errors."
)
_LENIENT_HELP = (
    "Repair gaps of up to --max-gap samples and isolated empty/NaN cells by linear "
    "interpolation (warns with counts) and drop a truncated last line, instead of refusing the file."
)
_TIME_UNIT_HELP = (
    "Unit of the time column: s, ms, us, or auto (a units row's unit, else seconds; a median "
    "time step of 1 s or more is then refused as probably milliseconds)."
)


def _error_line(message: str) -> None:
    """Print ``error: message`` on stderr, literally and on one line, without exiting."""
    err_console.print(f"[red]error:[/] {escape(one_line(message))}", highlight=False)


def _print_report(report: ValidationReport) -> None:
    for p in report.errors:
        _error_line(str(p))
    for p in report.warnings:
        warn_line(str(p))
    for note in report.notes:
        note_line(f"{report.file}: {note}", "dim")


def _cell(value: object) -> Text:
    """A table cell shown literally (no Rich markup)."""
    return Text(str(value))


_MAP_FILE_HELP = (
    'A JSON or TOML file of column / signal renames, {"signal name": "channel"} (targets as for --map); '
    "--map items override it."
)
_DBC_HELP = (
    "CAN database (.dbc, or .kcd/.sym/.arxml) that decodes CAN logs; default the shipped roadsurface.dbc "
    "(signal names = channel names)."
)


def import_cmd(
    files: list[Path] = typer.Argument(
        ..., help="Files to import, by suffix: .csv (CarSim channel names, or mapped), .mf4/.mdf (ASAM MDF), "
        ".blf/.asc/.trc/.log (CAN logs, decoded with --dbc)."),
    out: Path = typer.Option(..., "--out", "-o", help="Run folder to write into (created if needed)."),
    surface: str | None = typer.Option(None, help="Road surface of the whole run: ice, wet or dry."),
    mu: float | None = typer.Option(None, help="Road friction of the whole run (instead of --surface)."),
    maneuver: str | None = typer.Option(None, help="Maneuver name, e.g. double_lane_change."),
    target_speed: float | None = typer.Option(None, "--target-speed", help="Target speed of the maneuver, km/h."),
    vehicle: str | None = typer.Option(None, help="Vehicle name for the metadata."),
    run_id: str | None = typer.Option(None, "--run-id", help="Run id (one FILE only); default: the file name."),
    source: str | None = typer.Option(
        None, help="Producer recorded in the metadata, e.g. carsim or log; default carsim for CSV, log for MDF "
        "and CAN logs."),
    map_: list[str] = typer.Option([], "--map", help=_MAP_HELP),
    map_file: Path | None = typer.Option(None, "--map-file", help=_MAP_FILE_HELP),
    dbc: Path | None = typer.Option(None, "--dbc", help=_DBC_HELP),
    period: float = typer.Option(DEFAULT_PERIOD_S, help="Run sample period in seconds (thesis: 0.1)."),
    time_unit: str = typer.Option("auto", "--time-unit", help=_TIME_UNIT_HELP + " CSV only."),
    resample: str = typer.Option(
        "auto", help="auto (box average when the input is at least 2x faster, else linear interpolation; "
        "per signal for MDF and CAN logs), average or interpolate."
    ),
    lenient: bool = typer.Option(False, "--lenient", help=_LENIENT_HELP),
    max_gap: int = typer.Option(DEFAULT_MAX_GAP, "--max-gap", help=_MAX_GAP_HELP),
    force: bool = typer.Option(False, "--force", help="Overwrite runs that already exist in --out."),
) -> None:
    """Import CSV files (CarSim exports, logs), MDF files and CAN logs as runs resampled to the run period.

    Every file is checked first (channels, numbers, units, time, gaps, physical
    ranges, labels against --surface / --mu); if any file has a problem, all
    problems are listed with file, line (or sample) and column (or signal), and
    nothing is written (exit 2). Examples:

        roadsurface import dlc_120.csv --out runs/ --surface dry --maneuver double_lane_change

        roadsurface import drive.mf4 drive.blf --out runs/ --mu 0.35 --map-file car.toml --dbc car.dbc
    """
    if resample not in METHODS:
        fail(f"--resample must be one of {', '.join(METHODS)}, got {resample!r}")
    if time_unit not in TIME_UNIT_CHOICES:
        fail(f"--time-unit must be one of {', '.join(TIME_UNIT_CHOICES)}, got {time_unit!r}")
    if out.exists() and not out.is_dir():
        fail(f"--out {out} is a file; give a folder for the runs")
    if dbc is not None and not dbc.is_file():
        fail(f"--dbc {dbc}: {'is a folder, not a CAN database' if dbc.is_dir() else 'no such file'}")
    with user_errors():
        mapping = parse_mapping(map_)
        if map_file is not None:
            mapping = merge_mappings(load_mapping_file(map_file), mapping)
        options = ImportOptions(period_s=period, mapping=mapping, lenient=lenient,
                                max_gap=max_gap, method=resample, time_unit=time_unit, dbc=dbc)
        info = RunInfo(run_id=run_id, source=source, surface=surface, mu=mu, maneuver=maneuver,
                       target_speed_kmh=target_speed, vehicle=vehicle)
    try:
        result = import_files(
            files, out, options, info, force=force,
            iterate=lambda fs: track(fs, description="checking and resampling", console=err_console,
                                     transient=True, disable=len(fs) < 2),
        )
    except DataValidationError as exc:
        for report in exc.reports:
            _print_report(report)
        n_err = count_problems(exc.errors)
        hint = "; --lenient would repair some of them" if any(p.repairable for p in exc.errors) else ""
        fail(f"{n_err} problem(s) in {len({p.file for p in exc.errors})} file(s); nothing was written{hint}",
             EXIT_USAGE)
    except OutputExistsError as exc:
        fail(f"{exc}; nothing was written", EXIT_USAGE)
    except (ValueError, OSError) as exc:
        fail(error_message(exc), EXIT_USAGE)
    for report in result.reports:
        _print_report(report)
    table = Table(title=escape(f"imported into {out}"))
    for col in ("file", "run id", "input samples", "input interval (s)", "method", "samples", "duration (s)"):
        table.add_column(col, justify="right" if col not in ("file", "run id", "method") else "left",
                         overflow="fold", no_wrap=col == "run id")
    for run in result.runs:
        ex = run.meta.extra
        table.add_row(*map(_cell, (
            ex.get("imported_from"), run.run_id, ex.get("input_samples"),
            f"{float(ex.get('input_median_interval_s', float('nan'))):.4g}", ex.get("resample_method"),
            run.n_samples, f"{run.duration_s:.2f}",
        )))
    show_table(table)


def _read_run_set(path: Path) -> RunSet:
    if path.suffix.lower() == ".csv":
        fail(f"{path} is a CSV file, not a run; check it with `roadsurface validate {path}` "
             f"or import it with `roadsurface import {path} --out DIR`")
    with user_errors():
        return read_runs(path)
    raise AssertionError("unreachable")


def _ground_truth(run_meta_surface: str | None, run_meta_mu: float | None, columns: list[str]) -> str:
    parts = []
    if run_meta_surface is not None:
        parts.append(run_meta_surface)
    if run_meta_mu is not None:
        parts.append(f"mu {run_meta_mu:g}")
    parts += [f"{c} column" for c in ("surface", "mu") if c in columns]
    return ", ".join(parts) or "-"


def _min_max(v: np.ndarray) -> tuple[str, str]:
    finite = v[np.isfinite(v)]
    if finite.size == 0:
        return "-", "-"
    return f"{finite.min():.4g}", f"{finite.max():.4g}"


def inspect_cmd(
    path: Path = typer.Argument(..., help="A run folder (with manifest.json) or one .parquet run file."),
) -> None:
    """Show the runs of a folder (or one run file) and the range of every channel.

    Example: roadsurface inspect runs/
    """
    runs = _read_run_set(path)
    table = Table(title=escape(f"{len(runs)} run(s) in {path}"))
    for col in ("run id", "source", "maneuver", "surface / mu", "split", "samples", "duration (s)", "period (s)"):
        table.add_column(col, justify="right" if col in ("samples", "duration (s)", "period (s)") else "left",
                         overflow="fold", no_wrap=col == "run id")
    for run in runs:
        m = run.meta
        table.add_row(*map(_cell, (
            run.run_id, m.source, m.maneuver or "-", _ground_truth(m.surface, m.mu, list(run.data.columns)),
            m.split or "-", run.n_samples, f"{run.duration_s:.2f}", f"{m.sample_period_s:g}",
        )))
    show_table(table)
    ranges = Table(title=f"channel ranges over {runs.n_samples} samples")
    for col in ("channel", "unit", "min", "max", "description"):
        ranges.add_column(col, justify="right" if col in ("min", "max") else "left", overflow="fold")
    for ch in CHANNELS:
        v = np.concatenate([r.data[ch.name].to_numpy(dtype=np.float64) for r in runs])
        ranges.add_row(ch.name, ch.unit, *_min_max(v), ch.description)
    for extra in EXTRA_COLUMNS:
        parts = [r.data[extra].to_numpy(dtype=np.float64) for r in runs if extra in r.data.columns]
        if parts:
            ranges.add_row(extra, "", *_min_max(np.concatenate(parts)), f"extra column in {len(parts)} run(s)")
    show_table(ranges)


def validate_cmd(
    path: Path = typer.Argument(..., help="A CSV file to import, a .parquet run file, or a run folder."),
    map_: list[str] = typer.Option([], "--map", help=_MAP_HELP + " (CSV only)"),
    lenient: bool = typer.Option(False, "--lenient", help="Count repairable problems as warnings (CSV only)."),
    max_gap: int = typer.Option(DEFAULT_MAX_GAP, "--max-gap", help=_MAX_GAP_HELP),
    time_unit: str = typer.Option("auto", "--time-unit", help=_TIME_UNIT_HELP + " (CSV only)"),
) -> None:
    """Check data without writing anything: exit 0 when valid, 1 with the reasons when not.

    A CSV file gets every check `roadsurface import` makes; a run file or folder is
    checked against the run format (complete finite channels, fixed period, physical
    ranges, manifest). Example: roadsurface validate export.csv --map yaw_rate=AVz
    """
    if not path.exists():
        fail(f"{path}: no such file or folder")
    if time_unit not in TIME_UNIT_CHOICES:
        fail(f"--time-unit must be one of {', '.join(TIME_UNIT_CHOICES)}, got {time_unit!r}")
    with user_errors():
        options = ImportOptions(mapping=parse_mapping(map_), lenient=lenient, max_gap=max_gap, time_unit=time_unit)
    reports: list[ValidationReport] = []
    if path.is_dir():
        has_runs = (path / MANIFEST_NAME).exists() or any(path.glob("*.parquet"))
        csvs = sorted(path.glob("*.csv"))
        if has_runs:
            reports += validate_run_folder(path)
        reports += [read_csv(f, options)[1] for f in csvs]
        if not reports:
            fail(f"{path}: holds no runs (manifest.json, *.parquet) and no *.csv files")
    elif path.suffix.lower() == ".csv":
        reports.append(read_csv(path, options)[1])
    else:
        reports.append(validate_run_file(path))
    for report in reports:
        _print_report(report)
    n_err = sum(count_problems(r.errors) for r in reports)
    files = reports
    if n_err:
        bad = sum(1 for r in reports if not r.ok)
        err_console.print(f"[bold red]invalid:[/] {n_err} problem(s) in {bad} of {len(files)} file(s)",
                          highlight=False)
        raise typer.Exit(EXIT_INVALID)
    n_warn = sum(count_problems(r.warnings) for r in reports)
    tail = f" ({n_warn} repairable problem(s) that --lenient repairs on import)" if n_warn else ""
    console.print(f"[green]valid:[/] {escape(str(path))}: {len(files)} file(s) checked{tail}", highlight=False)


def _catalog_frame(cat: Catalog) -> pd.DataFrame:
    df = cat.to_frame()
    df["queries"] = df["queries"].astype("Int64")
    df["seed"] = df["seed"].astype("Int64")
    return df


def _catalog_totals(df: pd.DataFrame) -> str:
    counts = df["split"].value_counts()
    per_split = ", ".join(f"{s} {int(counts[s])}" for s in ("trainval", "train", "val", "test") if s in counts)
    test = df[df["split"] == "test"]
    q = int(test["queries"].fillna(0).sum())
    missing = int(test["queries"].isna().sum())
    text = f"runs: {len(df)} ({per_split}); test queries: {q}"
    if missing:
        text += f" ({missing} test run(s) without a query count)"
    return text


def catalog_cmd(
    source: str = typer.Argument(
        "thesis", help="thesis (the shipped Tables 5.3-5.5 catalog), transitions (surface changes during "
                       "every maneuver), protocol (the large balanced evaluation catalog: 300 test, 240 train, "
                       "60 validation runs), generalisation (the thesis test runs under changed conditions), "
                       "a .csv/.toml file, or sweep to build a factorial catalog (roadsurface catalog sweep --help)."),
    fmt: CatalogFormat = typer.Option(CatalogFormat.table, "--format", help="table (Rich) or csv (to stdout)."),
    split: str | None = typer.Option(None, help="Only rows of this split: trainval, train, val or test."),
) -> None:
    """Print a scenario catalog with totals (runs per split, sum of test queries).

    `--format csv` writes plain CSV to stdout (totals go to stderr), so
    `roadsurface catalog --format csv > my.csv` gives an editable catalog that
    `roadsurface catalog my.csv` reads back.

    Example: roadsurface catalog transitions --split test

    Example: roadsurface catalog protocol --split test --format csv > protocol_test.csv

    Large factorial catalogs (every vehicle x surface x maneuver x speed x seed)
    come from `roadsurface catalog sweep`; see `roadsurface catalog sweep --help`.
    """
    if split is not None and split not in SPLITS:
        fail(f"--split must be one of {', '.join(SPLITS)}, got {split!r}")
    with user_errors():
        try:
            cat = Catalog.load(source)
        except CatalogError as exc:
            if len(exc.problems) < 2:
                raise
            for problem in exc.problems:  # every bad row, not only the first
                _error_line(problem)
            fail(f"{len(exc.problems)} problem(s) in catalog {source}", EXIT_USAGE)
        if split is not None:
            cat = cat.filter(split=split)
    df = _catalog_frame(cat)
    totals = _catalog_totals(df)
    if fmt is CatalogFormat.csv:
        typer.echo(df.to_csv(index=False), nl=False)
        err_console.print(totals, highlight=False)
        return
    # the optional columns (surface_type ... group) only where some row uses them
    optional = [c for c in df.columns[list(df.columns).index("patches") + 1:] if not df[c].astype(str).str.strip().any()]
    df = df.drop(columns=optional)
    table = Table(title=escape(f"catalog {cat.name}"))
    short = {"run_id": "run id", "target_speed_kmh": "km/h", "duration_s": "dur. (s)"}
    for col in df.columns:
        table.add_column(short.get(col, col), justify="right" if col in ("mu", "target_speed_kmh", "duration_s", "queries", "seed")
                         else "left", overflow="fold", no_wrap=col == "run_id")
    for row in df.itertuples(index=False):
        table.add_row(*[_cell("" if pd.isna(v) else (f"{v:g}" if isinstance(v, float) else v)) for v in row])
    show_table(table)
    console.print(totals, highlight=False)


# ----------------------------------------------------------------------------- catalog sweep

SWEEP = "sweep"
"""``roadsurface catalog sweep ...`` builds a factorial catalog instead of printing one."""

ALL_VALUES = "all"
"""Factor value that stands for every known value (vehicles, surfaces, maneuvers)."""

_SWEEP_OPTIONS = {"vehicles": "--vehicles", "surfaces": "--surfaces", "maneuvers": "--maneuvers",
                  "speeds_kmh": "--speeds", "seeds": "--seeds", "durations": "--duration",
                  "sensor_models": "--sensor-models", "split_fractions": "--split-fractions",
                  "split_by": "--split-by", "group_by": "--group-by"}
"""Parameter of :func:`~roadsurface.data.sweep.sweep_catalog` -> the option that sets it (for messages)."""


def _items(text: str, option: str, every: Sequence[str] | None = None) -> list[str]:
    """The comma-separated items of ``text``; ``all`` expands to ``every`` where given."""
    items = [part.strip() for part in text.split(",")]
    if not text.strip() or any(not part for part in items):
        fail(f"{option}: {text!r} has an empty item; give comma-separated values, e.g. {option} a,b")
    if every is not None and items == [ALL_VALUES]:
        return list(every)
    return items


def _numbers(text: str, option: str, unit: str) -> list[float]:
    out: list[float] = []
    for item in _items(text, option):
        try:
            out.append(float(item))
        except ValueError:
            fail(f"{option}: {item!r} is not a number ({unit})")
    return out


def _sweep_duration_s(cat: Catalog) -> float:
    """Simulated time of every run: its ``duration_s``, else the duration the simulator would choose."""
    from ..simulator.batch import scenario_plan

    cache: dict[tuple[str, float | None, float], float] = {}
    total = 0.0
    for sc in cat:
        if sc.duration_s is not None:
            total += sc.duration_s
            continue
        key = (sc.maneuver, sc.target_speed_kmh, sc.lowest_mu)
        if key not in cache:
            cache[key] = scenario_plan(sc).duration_s
        total += cache[key]
    return total


def catalog_sweep_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="CSV file to write the catalog to (refused if it exists, "
                             "unless --force)."),
    vehicles: str | None = typer.Option(None, "--vehicles", help="Comma-separated vehicles of `roadsurface "
                                        "vehicles`, or all; default: the default car (c_class_hatchback)."),
    surfaces: str = typer.Option(..., "--surfaces", help="Comma-separated surface types (asphalt_dry, asphalt_wet, "
                                 "concrete_dry, cobblestone_dry, cobblestone_wet, snow, ice), friction "
                                 "coefficients mu in (0, 2] (0.5), or all (every surface type)."),
    maneuvers: str = typer.Option(..., "--maneuvers", help="Comma-separated maneuvers, or all (the 13)."),
    speeds: str = typer.Option("", "--speeds", help="Comma-separated target speeds in km/h, in (0, 400]. "
                               "increasing_speed and accelerate_and_brake define their own speed: one run per "
                               "combination, not one per speed."),
    seeds: int = typer.Option(1, "--seeds", help="Runs per combination (seed indices 0..N-1); each run's seed "
                              "is a hash of its run id."),
    duration: float | None = typer.Option(None, "--duration", help="Duration of every run in s; default: the "
                                          "simulator's, long enough to complete the maneuver."),
    sensor_models: str = typer.Option("", "--sensor-models", help="Comma-separated sensor models (ideal, "
                                      "production) as a factor; default: none named (the simulator's default)."),
    split_fractions: str = typer.Option("0.7,0.15,0.15", "--split-fractions", help="Train, validation and test "
                                        "fractions; each run's split is a hash of its run id."),
    split_by: str = typer.Option("run", "--split-by", help="run (each run on its own) or condition (all seeds of "
                                 "one combination in one split)."),
    group_by: str = typer.Option("vehicle", "--group-by", help="Comma-separated factors (vehicle, surface, "
                                 "maneuver, speed, sensor_model, seed) whose values fill the group column that "
                                 "`roadsurface evaluate` breaks accuracy down by; none for no group."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing --out file."),
) -> None:
    """Build a factorial catalog: every vehicle x surface x maneuver x speed x sensor model x seed.

    Rows are ordered vehicle, surface, maneuver, speed, sensor model, seed (the
    last fastest); run ids name the combination
    (sweep-<vehicle>-<surface>-<maneuver>-<speed>-s<k>). Prints one line: the
    runs per factor value and the total simulated time. docs/sweep.md has the
    details.

    Example: roadsurface catalog sweep --vehicles all --surfaces asphalt_dry,ice,0.5
    --maneuvers double_lane_change,straight --speeds 30,60,90 --seeds 3 --out sweep.csv

    Then: roadsurface simulate --catalog sweep.csv --jobs 2 --out runs/sweep
    """
    from ..simulator.vehicles import DEFAULT_VEHICLE, available_vehicles

    with user_errors():
        check_output_file(out, force)
    known = list(available_vehicles())
    library = surface_library()
    try:
        fractions = _numbers(split_fractions, "--split-fractions", "a fraction")
        speeds_kmh = _numbers(speeds, "--speeds", "km/h") if speeds.strip() else []
        groups = [] if group_by.strip() in ("", "none") else _items(group_by, "--group-by")
        cat = sweep_catalog(
            _items(vehicles or DEFAULT_VEHICLE, "--vehicles", known), _items(surfaces, "--surfaces", sorted(library)),
            _items(maneuvers, "--maneuvers", ALL_MANEUVERS), speeds_kmh, seeds,
            durations=duration, sensor_models=_items(sensor_models, "--sensor-models") if sensor_models else ("",),
            split_fractions=fractions, split_by=split_by, group_by=groups, known_vehicles=known, library=library,
            name=str(out),
        )
    except SweepError as exc:
        fail(f"{_SWEEP_OPTIONS.get(exc.factor, exc.factor)}: {exc}")
    except CatalogError as exc:
        fail(str(exc))
    speedless = sum(1 for sc in cat if sc.maneuver in SPEEDLESS_MANEUVERS)
    counts = sweep_counts(cat, collapsed=speedless * max(0, len(speeds_kmh) - 1))
    total_s = _sweep_duration_s(cat)
    with user_errors():
        write_text(out, _catalog_frame(cat).to_csv(index=False), force=force)
    say(f"wrote {out}: {describe_counts(counts)}; {total_s / 3600.0:.4g} h simulated in all ({total_s:.0f} s)")


class _CatalogCommand(TyperCommand):
    """``roadsurface catalog``: ``catalog sweep ...`` hands its arguments to :func:`catalog_sweep_cmd`.

    One command keeps ``roadsurface catalog [NAME|FILE]`` as it was (a Click
    group would read NAME as a subcommand); the first argument ``sweep``
    selects the sweep command, whose usage line and ``--help`` are its own.
    """

    def make_context(self, info_name: str | None, args: list[str], parent: Any = None,
                     **extra: Any) -> Any:
        if args and args[0] == SWEEP:
            name = f"{info_name or 'catalog'} {SWEEP}"
            return _SWEEP_COMMAND.make_context(name, list(args[1:]), parent=parent, **extra)
        return super().make_context(info_name, args, parent=parent, **extra)


_sweep_app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None)
_sweep_app.command(SWEEP)(catalog_sweep_cmd)
_SWEEP_COMMAND = typer.main.get_command(_sweep_app)


def register(app: typer.Typer) -> None:
    """Add this module's subcommands to ``app``."""
    app.command("import")(import_cmd)
    app.command("inspect")(inspect_cmd)
    app.command("validate")(validate_cmd)
    app.command("catalog", cls=_CatalogCommand)(catalog_cmd)
