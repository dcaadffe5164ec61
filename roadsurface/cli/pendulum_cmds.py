"""Pendulum subcommand: ``roadsurface pendulum`` (thesis Sections 3.5 and 4.4)."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import typer
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)

from ._common import EXIT_FAILED, console, fail, say, user_errors


class ThresholdReading(StrEnum):
    """Readings of the Nadaraya-Watson closeness threshold 0.63 (ERRATA, Sec. 4.4)."""

    squared = "squared"
    distance = "distance"


STAGES = {
    "simulate": "Simulating data sets",
    "lstm": "Training LSTM (epochs)",
    "predict": "Timing single-query predictions",
}


def pendulum_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Folder for results.json, report.md, figures, data and models."),
    quick: bool = typer.Option(False, "--quick", help="Train the LSTM for 2 epochs instead of 100 (< 1 min in all)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing results.json (and models) in --out."),
    epochs: int | None = typer.Option(None, "--epochs", min=1, help="LSTM epochs (default 100, or 2 with --quick)."),
    nw_reading: ThresholdReading = typer.Option(
        ThresholdReading.squared, "--nw-reading",
        help="Which reading of the threshold 0.63 is reported as nadaraya_watson: 'squared' (Algorithm 3: "
        "squared distance < 0.63) or 'distance' (distance < 0.63 = 3 sigma). The other is reported beside it.",
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the measurement noise."),
    threads: int = typer.Option(1, "--threads", min=1, help="Torch threads for the LSTM."),
) -> None:
    """Friction estimation on the inverted pendulum: LSTM (Table 3.5) vs Nadaraya-Watson (Table 4.3).

    Simulates the LQR-stabilised cart-pole with motor and Stribeck/static
    friction (eqs. 3.18-3.27, Table 3.3) from 24 initial states (12 with
    constant, 12 with time-varying friction), normalises theta, x and V with
    eqs. 3.28-3.30, adds N(0, 0.02) noise (variance), cuts 10-sample windows
    labelled with the next step's friction force, trains the LSTM of Table 3.4
    and the Nadaraya-Watson estimator of Sec. 4.4, and scores both on the 490
    test estimates from the initial state [0, 0.05, 0, 0]. RMSE is in newtons.

    Example: roadsurface pendulum --quick --out results/pendulum
    """
    from .._io import atomic_dir, check_output_dir
    from ..pendulum.datasets import DataConfig
    from ..pendulum.dynamics import SimulationError
    from ..pendulum.report import RESULTS_FILE, write_outputs
    from ..pendulum.study import StudyConfig, run_study

    with user_errors():
        check_output_dir(out, force, RESULTS_FILE)
        base = StudyConfig.quick_config() if quick else StudyConfig()
        config = StudyConfig(
            data=DataConfig(seed=seed), lstm_epochs=epochs or base.lstm_epochs,
            nw_reading=nw_reading.value, torch_threads=threads, quick=quick,
        )
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    try:
        # everything is written into a staging folder that replaces OUT only when complete
        with Progress(*columns, console=console, transient=False) as bar, \
                atomic_dir(out, force=force, marker=RESULTS_FILE) as stage:
            tasks: dict[str, TaskID] = {}

            def progress(stage: str, done: int, total: int) -> None:
                if stage not in tasks:
                    tasks[stage] = bar.add_task(STAGES.get(stage, stage), total=total)
                bar.update(tasks[stage], completed=done, total=total)

            result = run_study(config, stage / "models", progress=progress)
            with user_errors():
                res = write_outputs(result, stage, force=True, command=_command_line(
                    out, quick, force, epochs, nw_reading.value, seed, threads))
    except SimulationError as exc:
        fail(f"simulation failed: {exc}", EXIT_FAILED)
    console.print(f"[bold]RMSE [N][/] (baseline training mean {res['baseline_mean_rmse']:.3f}):")
    for name in ("lstm", "nadaraya_watson", "nadaraya_watson_alternative"):
        r = res[name]
        extra = f", {r['n_no_neighbour']} of {r['n_queries']} queries without neighbour" if r["n_no_neighbour"] else ""
        console.print(
            f"  {name:28s} {r['rmse']:.3f}  (train {r['train_seconds']:.2f} s, "
            f"{r['storage_bytes'] / 1000:.1f} KB, {r['mean_predict_seconds'] * 1e3:.3f} ms/query{extra})"
        )
    say(f"Wrote {out / RESULTS_FILE} and {out / 'report.md'}")


def _command_line(
    out: Path, quick: bool, force: bool, epochs: int | None, nw_reading: str, seed: int, threads: int
) -> str:
    """The command as a user would type it (recorded in results.json)."""
    parts = ["roadsurface", "pendulum"]
    parts += ["--quick"] if quick else []
    parts += ["--force"] if force else []
    parts += [f"--epochs {epochs}"] if epochs else []
    parts += [f"--nw-reading {nw_reading}"] if nw_reading != "squared" else []
    parts += [f"--seed {seed}"] if seed else []
    parts += [f"--threads {threads}"] if threads != 1 else []
    return " ".join([*parts, "--out", str(out)])


def register(app: typer.Typer) -> None:
    """Add ``pendulum`` to ``app``."""
    app.command("pendulum")(pendulum_cmd)
