"""``roadsurface simulate`` and ``roadsurface plot-run``: the open vehicle simulator's commands."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.markup import escape

from ._common import (
    EXIT_FAILED,
    SCHEDULER_HELP,
    err_console,
    fail,
    say,
    scheduler_spec,
    user_errors,
)


def simulate(
    out: str = typer.Option(..., "--out", help="Folder to write the runs into (Parquet + manifest.json): a path, "
                            "or an fsspec URL such as s3://bucket/runs (docs/fsspec.md)."),
    catalog: str = typer.Option(
        "thesis", "--catalog",
        help="'thesis' for the 146 runs of Tables 5.3-5.5, 'transitions' for surface changes during every "
             "maneuver, 'protocol' for the large balanced evaluation catalog (600 runs), or a catalog CSV/TOML file.",
    ),
    split: str | None = typer.Option(None, "--split", help="Only rows of this split (trainval, train, val or test)."),
    only: list[str] | None = typer.Option(None, "--only", help="Only this run id (repeat for several)."),
    jobs: int = typer.Option(1, "--jobs", min=1, help="Worker processes (runs are vectorised within each)."),
    sensors: str | None = typer.Option(
        None, "--sensors", help="Sensor model of rows that name none: 'production' (default: what a CAN bus "
                                "delivers, docs/sensors.md) or 'ideal' (exact channels)."),
    friction_law: str | None = typer.Option(
        None, "--friction-law", help="Friction law of rows that name none: burckhardt (default), similarity or "
                                     "power (docs/friction.md)."),
    noise: bool = typer.Option(False, "--noise", help="The older white-noise model on ideal sensors (implies "
                               "--sensors ideal)."),
    vehicle: str | None = typer.Option(
        None, "--vehicle", help="Vehicle of rows that name none: a name of `roadsurface vehicles` or a vehicle "
                                "JSON/TOML file (default: the C-class hatchback)."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite runs that already exist in --out."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help=SCHEDULER_HELP + " Every worker must reach --out."),
    shard_runs: int = typer.Option(64, "--shard-runs", min=1, help="Runs per cluster task (with --scheduler)."),
) -> None:
    """Simulate a scenario catalog and write the runs (15 channels + ground truth at 10 Hz).

    Each row's maneuver (Appendix A, or plain driving) is driven on a road of
    the row's mu, with the row's patches of other friction along the distance
    travelled, by the closed-loop driver; the runs are written in the project
    run format with the channels of Table 5.1 in thesis units and per-sample
    ground truth (mu, surface, distance). Runs that go unstable are reported
    with their state and left out; the others are still written (exit code 1).

    Example: roadsurface simulate --catalog thesis --split test --out runs/test

    Example: roadsurface simulate --catalog transitions --jobs 2 --out runs/transitions

    Example: roadsurface simulate --catalog protocol --jobs 2 --out runs/protocol

    Example: roadsurface simulate --catalog sweep.csv --scheduler local:2 --out runs/sweep

    With --scheduler the runs are simulated on a Dask cluster, a task per
    shard of --shard-runs runs; each task writes its runs, and the manifest
    lists them once every task is done (a lost worker's task is retried).
    """
    from .._io import check_output_dir
    from ..data.catalog import FRICTION_LAWS, SENSOR_MODELS, Catalog
    from ..data.run_folders import check_runs_writable, is_url, write_runs
    from ..simulator import simulate_catalog
    from ..simulator.batch import check_scenarios
    from ..simulator.vehicles import vehicle_by_name

    if sensors is not None and sensors not in SENSOR_MODELS:
        fail(f"--sensors must be one of {', '.join(SENSOR_MODELS)}, got {sensors!r}")
    if friction_law is not None and friction_law not in FRICTION_LAWS:
        fail(f"--friction-law must be one of {', '.join(FRICTION_LAWS)}, got {friction_law!r}")
    if noise and sensors == "production":
        fail("--noise adds to ideal sensors; it cannot be combined with --sensors production")
    spec = scheduler_spec(scheduler)
    target: str | Path = out if is_url(out) else Path(out)
    with user_errors():
        if isinstance(target, Path):
            check_output_dir(target, force, marker=None)
        cat = Catalog.load(catalog).filter(split=split, only=list(only) if only else None)
        if len(cat) == 0:
            fail(f"catalog {catalog}: no rows match --split {split}")
        veh = vehicle_by_name(vehicle) if vehicle is not None else None
        check_scenarios(list(cat), default_law=friction_law or "")  # names, vehicles: before the simulation
        check_runs_writable(target, [s.run_id for s in cat], force)
    if spec is not None:
        _simulate_on_cluster(cat, target, spec, shard_runs, force, noise, veh, friction_law, sensors)
        return
    with user_errors():
        result = simulate_catalog(cat, jobs=jobs, progress=True, noise=noise or None, vehicle=veh,
                                  friction_law=friction_law or "", sensor_model=sensors or "")
    with user_errors():
        write_runs(result.runs, target, force=force)
    say(
        f"wrote {len(result.runs)} run(s) to {out} "
        f"({result.simulated_time_s:.0f} s simulated in {result.wall_time_s:.1f} s, "
        f"{result.realtime_factor:.1f}x real time)"
    )
    _report_failures(result.failures)


def _simulate_on_cluster(cat: Any, target: str | Path, spec: Any, shard_runs: int, force: bool, noise: bool,
                         veh: Any, friction_law: str | None, sensors: str | None) -> None:
    from .._cluster import ClusterError
    from ..simulator.noise import SensorNoise
    from ..workflows.cluster_sim import simulate_on_cluster

    try:
        with user_errors():
            result = simulate_on_cluster(
                cat, str(target), spec, shard_runs=shard_runs, force=force, progress=True,
                noise=SensorNoise() if noise else None, vehicle=veh, friction_law=friction_law or "",
                sensor_model=sensors or "")
    except ClusterError as exc:
        fail(str(exc), EXIT_FAILED)
    say(
        f"wrote {len(result.files)} run(s) to {target} with {result.n_tasks} task(s) on {spec.text} "
        f"({result.n_workers} worker(s); {result.simulated_time_s:.0f} s simulated in {result.wall_time_s:.1f} s, "
        f"{result.realtime_factor:.1f}x real time)"
    )
    _report_failures(result.failures)


def _report_failures(failures: dict[str, str]) -> None:
    if failures:
        for run_id, msg in failures.items():
            err_console.print(f"[bold red]failed:[/] {escape(f'{run_id}: {msg}')}", highlight=False)
        raise typer.Exit(EXIT_FAILED)


def plot_run_cmd(
    run: Path = typer.Argument(..., help="A run file (.parquet) or a folder holding exactly one run."),
    out: Path = typer.Option(..., "--out", help="Figure file to write: .png, .pdf or .svg."),
    run_id: str | None = typer.Option(None, "--run-id", help="Which run, when RUN is a folder of several."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing figure file."),
) -> None:
    """Draw the Appendix B figure of a run: all 15 channels against time, with units.

    The format follows the file name: .png, .pdf or .svg.

    Example: roadsurface plot-run runs/test_dry_s_turn_clothoids_095.parquet --out run.png
    """
    from .._io import check_output_file
    from ..data.plots import plot_run
    from ..data.run_folders import read_runs

    with user_errors():
        check_output_file(out, force)
        runs = read_runs(run)
        if run_id is not None:
            chosen = runs.get(run_id)
        elif len(runs) == 1:
            chosen = runs[0]
        else:
            fail(f"{run} holds {len(runs)} runs; choose one with --run-id")
        plot_run(chosen, out, force=force)
    say(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add ``simulate`` and ``plot-run`` to ``app``."""
    app.command("simulate")(simulate)
    app.command("plot-run")(plot_run_cmd)
