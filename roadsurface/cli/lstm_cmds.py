"""LSTM subcommands: ``roadsurface tune`` (Hyperband, Table 5.6) and ``roadsurface export`` (ONNX)."""

from __future__ import annotations

import contextlib
from enum import StrEnum
from pathlib import Path
from typing import Any

import typer

from ._common import (
    EXIT_FAILED,
    EXIT_USAGE,
    SCHEDULER_HELP,
    console,
    fail,
    say,
    scheduler_spec,
    user_errors,
)


class ExportFormat(StrEnum):
    """Formats of ``roadsurface export``."""

    onnx = "onnx"


class Normalisation(StrEnum):
    """Normalisations of :class:`roadsurface.data.windows.Normaliser`."""

    thesis = "thesis"
    minmax = "minmax"
    zscore = "zscore"


class Activation(StrEnum):
    """LSTM cell activations."""

    relu = "relu"
    tanh = "tanh"


BEST_FILE = "best_params.json"
TRIALS_FILE = "trials.csv"
FIGURE_FILE = "tuning_history.png"


def tune_cmd(
    runs: Path = typer.Option(..., "--runs", help="Run folder (simulated or imported) with train/trainval runs."),
    out: Path = typer.Option(..., "--out", "-o", help=f"Folder for {BEST_FILE}, {TRIALS_FILE}, {FIGURE_FILE} and the default study file."),
    trials: int = typer.Option(20, "--trials", min=1, help="Trials this worker runs (others may share the study); "
                               "with --scheduler: the trials of all the cluster's workers together."),
    timeout: float | None = typer.Option(None, "--timeout", help="Stop starting new trials after this many seconds."),
    storage: str | None = typer.Option(
        None, "--storage",
        help="Optuna storage URL shared by workers, e.g. sqlite:///tune/study.db or postgresql://... "
        "Default: an SQLite file study.db in --out (run again to resume).",
    ),
    study: str = typer.Option("lstm", "--study", help="Study name; workers with the same storage and name share it."),
    max_epochs: int = typer.Option(30, "--max-epochs", min=1, help="Epochs of a trial that is never pruned (Hyperband's max resource)."),
    min_epochs: int = typer.Option(1, "--min-epochs", min=1, help="Hyperband's min resource in epochs."),
    batch_size: int = typer.Option(256, "--batch-size", min=1, help="Batch size during the search."),
    activation: Activation = typer.Option(Activation.relu, "--activation", help="LSTM cell activation (relu = the thesis's)."),
    normalisation: Normalisation = typer.Option(Normalisation.zscore, "--normalisation", help="Channel normalisation, fitted on the training runs: zscore (the default of train and reproduce too), thesis (eq. 5.1) or minmax."),
    val_fraction: float = typer.Option(0.1, "--val-fraction", help="Share of trainval runs held out for validation (by run)."),
    split_seed: int = typer.Option(0, "--split-seed", help="Seed of the run-wise train/validation split."),
    seed: int | None = typer.Option(None, "--seed", help="Sampler seed; give each worker its own (default random). "
                                    "With --scheduler, worker task k samples with seed + k."),
    threads: int | None = typer.Option(None, "--threads", help="Torch threads for this worker."),
    force: bool = typer.Option(False, "--force", help=f"Overwrite a {BEST_FILE} written for another study."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help=SCHEDULER_HELP + " The trials are spread over the workers, one study shared through the scheduler."),
) -> None:
    """Search the LSTM architecture with Hyperband over Table 5.6's space.

    Layers 1-10, units 5-150 in steps of 5, dropout 0.1-0.8, L1 1e-6..1e-1;
    objective: validation accuracy (best epoch); Optuna's Hyperband pruner
    stops weak trials early. The study is stored (SQLite by default), so the
    same command resumes it, and several workers share it:

    \b
      roadsurface tune --runs runs/ --out tune/ --trials 50
      roadsurface tune --runs runs/ --out tune/ --storage sqlite:///$PWD/tune/study.db --seed 2 &

    On a Dask cluster, one task per worker runs its share of --trials in the
    same study (held by the scheduler; Hyperband prunes across all workers);
    the windows are sent to every worker once. With local:N the scheduler
    writes every trial to the study file as it finishes; with a remote
    scheduler the trials are added to --storage when the tasks end:

    \b
      roadsurface tune --runs runs/ --out tune/ --trials 50 --seed 0 --scheduler local:2
      roadsurface tune --runs runs/ --out tune/ --trials 200 --scheduler tcp://10.0.0.5:8786

    Writes best_params.json (LSTMClassifier arguments and the study's tally),
    trials.csv and tuning_history.png in --out; train the chosen network with

      roadsurface train --model lstm --runs runs/ --out models/lstm --params tune/best_params.json
    """
    import optuna

    from .. import _cluster
    from .._cluster import ClusterError, n_workers
    from .._io import check_output_dir, read_json, write_json, write_text
    from ..data.run_folders import read_runs
    from ..data.windows import protocol_datasets
    from ..models.hyperband import best_params, default_storage, make_study, tune

    spec = scheduler_spec(scheduler)
    with user_errors():
        check_output_dir(out, force=True, marker=None, inputs=(runs,))
    best_path = out / BEST_FILE
    if best_path.exists() and not force:
        with user_errors():
            previous = read_json(best_path)
        if previous.get("study") != study:
            fail(f"{best_path} holds study {previous.get('study')!r}, not {study!r}; pass --force to overwrite it")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with contextlib.ExitStack() as stack:
        client = None
        if spec is not None:  # connect first: an unreachable scheduler fails before the runs are read
            try:
                client = stack.enter_context(_cluster.connect(spec))
            except ClusterError as exc:
                fail(str(exc), EXIT_FAILED)
            say(f"tuning on {spec.text}: {n_workers(client)} worker(s)")
        with user_errors():
            run_set = read_runs(runs)
            data = protocol_datasets(run_set, method=normalisation.value, val_fraction=val_fraction, seed=split_seed)
            if len(data.train) == 0:
                fail(f"{runs}: no training windows (runs shorter than 10 samples?)")
            if len(data.val) == 0:
                fail(f"{runs}: no validation windows; add runs or raise --val-fraction")
            url = storage or default_storage(out)
            make_study(url, study, min_epochs, max_epochs, seed=seed)
        say(
            f"study {study} at {url}: {len(data.train)} training / {len(data.val)} validation windows "
            f"from {len(data.train_ids)} / {len(data.val_ids)} runs"
        )
        try:
            if client is None:
                result = tune(
                    data.train.X, data.train.surface, data.val.X, data.val.surface, url, study,
                    n_trials=trials, timeout=timeout, min_epochs=min_epochs, max_epochs=max_epochs,
                    batch_size=batch_size, cell_activation=activation.value, seed=seed, num_threads=threads,
                    show_progress_bar=True,
                )
            else:
                result = _tune_on_cluster(client, data, url, study, trials, timeout, min_epochs, max_epochs,
                                          batch_size, activation.value, seed, threads)
        except ClusterError as exc:
            fail(str(exc), EXIT_FAILED)
        except (RuntimeError, optuna.exceptions.OptunaError) as exc:
            fail(f"tuning failed: {exc}", EXIT_FAILED)
        try:
            best = best_params(result, url)
        except ValueError as exc:
            fail(str(exc), EXIT_FAILED)
        best.update({"cell_activation": activation.value, "normalisation": normalisation.value,
                     "max_epochs": max_epochs, "batch_size": batch_size})
        write_json(best_path, best, force=True)
        write_text(out / TRIALS_FILE, result.trials_dataframe().to_csv(index=False), force=True)
        _plot_history(result, out / FIGURE_FILE)
        t = best["trials"]
        console.print(
            f"best val accuracy [bold]{best['val_accuracy']:.4f}[/] (trial {best['trial']}): "
            f"hidden_sizes={best['hidden_sizes']} dropout={best['dropout']} l1={best['l1']:g}; "
            f"{t['complete']} complete, {t['pruned']} pruned, {t['failed']} failed"
        )
        say(f"wrote {best_path}, {out / TRIALS_FILE}, {out / FIGURE_FILE}")


def _tune_on_cluster(client: Any, data: Any, url: str, study: str, trials: int, timeout: float | None,
                     min_epochs: int, max_epochs: int, batch_size: int, activation: str, seed: int | None,
                     threads: int | None) -> Any:
    """``tune --scheduler``: the study's trials on the Dask cluster (ClusterError when a task fails for good)."""
    from ..models.hyperband import tune_on_cluster

    def progress(done: int, total: int) -> None:
        say(f"worker task {done}/{total} done")

    return tune_on_cluster(
        client, data.train.X, data.train.surface, data.val.X, data.val.surface, url, study,
        n_trials=trials, timeout=timeout, min_epochs=min_epochs, max_epochs=max_epochs,
        batch_size=batch_size, cell_activation=activation, seed=seed, num_threads=threads,
        progress=progress,
    )


def _plot_history(study: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    from .._io import atomic_path

    fig, ax = plt.subplots(figsize=(7, 4))
    for state, colour in ((optuna.trial.TrialState.COMPLETE, "tab:blue"), (optuna.trial.TrialState.PRUNED, "tab:gray")):
        pts = [(t.number, max(t.intermediate_values.values())) for t in study.trials
               if t.state == state and t.intermediate_values]
        if pts:
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=14, color=colour,
                       label=state.name.lower())
    done = sorted((t.number, t.value) for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE)
    if done:
        best, xs, ys = -1.0, [], []
        for n, v in done:
            best = max(best, v)
            xs.append(n)
            ys.append(best)
        ax.step(xs, ys, where="post", color="tab:red", label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("validation accuracy (best epoch)")
    ax.set_title(f"Hyperband study {study.study_name!r}")
    ax.legend(loc="lower right")
    fig.tight_layout()
    with atomic_path(path, force=True) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)


def export_cmd(
    model: Path = typer.Argument(..., help="Saved LSTM model folder (written by save / roadsurface train)."),
    fmt: ExportFormat = typer.Option(ExportFormat.onnx, "--format", help="Export format."),
    out: Path = typer.Option(..., "--out", "-o", help="File to write, e.g. surface.onnx."),
    check: bool = typer.Option(True, "--check/--no-check", help="Run the export in ONNX Runtime and compare with PyTorch."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing file."),
) -> None:
    """Export a saved LSTM model to ONNX for ONNX Runtime deployment.

    The model's normaliser.json is folded into the graph: input 'raw_windows'
    float32 (batch, 10, 15), the 15 channels in run-file order and units (rpm,
    deg/s, g, Nm, deg, km/h; a model saved without a normaliser: 'windows',
    already normalised); output 'probabilities' (classifier) or 'outputs'
    (regressor); the file's metadata_props name the input, its units and
    channel order (docs/lstm.md). With --check (default) the exported graph is
    run on random windows and must match the model to 1e-5.

      roadsurface export models/lstm --format onnx --out lstm.onnx
    """
    from .._io import check_output_file
    from ..models import load_model
    from ..models.neural import LSTMClassifier, LSTMRegressor
    from ..models.onnx_export import check_onnx_export, export_onnx

    with user_errors():
        check_output_file(out, force)
        est = load_model(model)
    if not isinstance(est, LSTMClassifier | LSTMRegressor):
        fail(f"{model}: a {type(est).__name__} cannot be exported to ONNX (only the LSTM models)", EXIT_USAGE)
    with user_errors():
        path = export_onnx(est, out, force=force)
    size = path.stat().st_size
    if check:
        err = check_onnx_export(path, est)
        if err > 1e-5:
            fail(f"{path}: ONNX Runtime differs from PyTorch by {err:.2e} (> 1e-5)", EXIT_FAILED)
        console.print(f"checked in ONNX Runtime: max difference {err:.1e}")
    say(f"wrote {path} ({size / 1024:.1f} KiB)")


def register(app: typer.Typer) -> None:
    """Add ``tune`` and ``export`` to ``app``."""
    app.command("tune")(tune_cmd)
    app.command("export")(export_cmd)
