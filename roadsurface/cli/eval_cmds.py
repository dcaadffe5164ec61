"""Evaluation subcommands: ``train``, ``calibrate``, ``evaluate`` and ``reproduce`` (the thesis's Chapter 5)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from ._common import (
    EXIT_FAILED,
    SCHEDULER_HELP,
    err_console,
    fail,
    say,
    scheduler_spec,
    show_table,
    user_errors,
)


def _command_line() -> str:
    return "roadsurface " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _floats(text: str | None, what: str) -> list[float] | None:
    if not text:
        return None
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"{what}: expected comma-separated numbers, got {text!r}")


def _ints(text: str | None, what: str) -> list[int] | None:
    if not text:
        return None
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"{what}: expected comma-separated integers, got {text!r}")


def _summary_table(doc: dict) -> None:  # type: ignore[type-arg]
    from rich.table import Table

    from ..evaluation.formatting import fmt_duration, fmt_kb, fmt_pct, fmt_seconds, model_label

    cols = ("model", "accuracy", "without BIT/A&B", "training", "storage", "predict / query", "batched")
    t = Table(title="Table 5.10: ours (thesis)")
    for col in cols:
        t.add_column(col, no_wrap=True)
    for name, s in doc["summary"].items():
        th = s.get("thesis") or {}

        def both(ours: str, theirs: str | None) -> str:
            return ours + (f" ({theirs})" if theirs else "")

        row = (
            model_label(name, doc["models"][name]),
            both(fmt_pct(s["accuracy"]), fmt_pct(th.get("accuracy")) if th else None),
            both(fmt_pct(s["accuracy_excluding"]), fmt_pct(th.get("accuracy_excluding")) if th else None),
            both(fmt_duration(s["train_seconds"]), fmt_duration(th.get("train_seconds")) if th else None),
            both(fmt_kb(s["storage_bytes"]), fmt_kb(th.get("storage_bytes")) if th else None),
            both(fmt_seconds(s["mean_predict_seconds"]), fmt_seconds(th.get("mean_predict_seconds")) if th else None),
            fmt_seconds(s["mean_predict_seconds_batched"]),
        )
        t.add_row(*row)
    show_table(t)
    groups = doc.get("groups") or {}
    if groups:
        g = Table(title="accuracy per group (95 % CI over the group's runs)")
        names = list(doc["summary"])
        for col in ("group", "runs", *names):
            g.add_column(col, no_wrap=True)
        for name, entry in groups.items():
            cells = []
            for n in names:
                m = entry["models"].get(n) or {}
                ci = m.get("accuracy_interval") or {}
                cells.append(fmt_pct(m.get("accuracy")) + (f" ({fmt_pct(ci['low'])}-{fmt_pct(ci['high'])})"
                                                             if ci.get("low") is not None else ""))
            g.add_row(name, str(entry["runs"]), *cells)
        show_table(g)


def _calibration_table(res: dict) -> None:  # type: ignore[type-arg]
    from rich.table import Table

    def num(x: object, fmt: str = ".4f") -> str:
        return "-" if x is None else format(float(x), fmt)  # type: ignore[arg-type]

    prev = res.get("previous")
    t = Table(title=f"calibration on {res['n_windows']} windows of {len(res['run_ids'])} runs")
    for col in ("", "model's own", *(["previous calibration"] if prev else []), "new calibration"):
        t.add_column(col, no_wrap=True)
    rows = [("temperature", "1", num(res.get("previous_temperature"), ".4g"), num(res["temperature"], ".4g")),
            ("NLL", num(res["nll_before"]), num((prev or {}).get("nll")), num(res["nll_after"])),
            ("ECE", num(res["ece_before"]), num((prev or {}).get("ece")), num(res["ece_after"])),
            ("Brier", num(res["brier_before"]), num((prev or {}).get("brier")), num(res["brier_after"]))]
    for row in rows:
        t.add_row(*(row if prev else (row[0], row[1], row[3])))
    show_table(t)


def register(app: typer.Typer) -> None:
    """Add ``train``, ``calibrate``, ``evaluate`` and ``reproduce`` to ``app``."""

    @app.command("reproduce")
    def reproduce_cmd(
        out: Path = typer.Option(..., "--out", "-o", help="Folder for results.json, report.md, figures/ and models/."),
        preset: str = typer.Option("fast", help="LSTM training: 'fast' (early stopping, ~minutes) or 'thesis' (100 epochs, batch 15)."),
        quick: bool = typer.Option(False, "--quick", help="Smoke run: 1 train/validation run per surface and maneuver (the middle speed, cut to 8 s), "
                                   "the 2 shortest test runs per surface (6 of the 12), a small LSTM (32-16) for 2 epochs."),
        catalog: str = typer.Option("thesis", help="'thesis' (Tables 5.3-5.5) or a catalog CSV/TOML file."),
        seed: int = typer.Option(0, help="Added to every run's simulation seed; seeds the train/validation split and the LSTM."),
        normalisation: str = typer.Option("zscore", help="'zscore' (default: classifies best, docs/reproduce.md), 'thesis' (eq. 5.1 as printed) or 'minmax'; fitted on the training runs only."),
        epochs: int | None = typer.Option(None, help="Override the LSTM preset's number of epochs."),
        latency_sample: int | None = typer.Option(None, help="Time the single-query path on this many test queries spread evenly (default: all)."),
        cache_dir: Path | None = typer.Option(None, help="Run cache folder (default $ROADSURFACE_CACHE_DIR or ~/.cache/roadsurface)."),
        no_cache: bool = typer.Option(False, "--no-cache", help="Simulate even if cached runs exist (and refresh the cache)."),
        jobs: int | None = typer.Option(None, help="Parallel simulation processes (default: one per usable core)."),
        tune_bandwidths: str | None = typer.Option(None, help="Comma-separated sigma grid for the re-tuned Nadaraya-Watson."),
        tune_neighbors: str | None = typer.Option(None, help="Comma-separated K grid for the re-tuned Nadaraya-Watson."),
        friction_law: str | None = typer.Option(None, "--friction-law", help="Simulate every run under this "
                                                "friction law: similarity, burckhardt or power (default: each "
                                                "row's own, else the simulator's default; docs/friction.md)."),
        force: bool = typer.Option(False, "--force", help="Overwrite the results and models of an earlier run in OUT."),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    ) -> None:
        """Rebuild the thesis's road-surface experiment end to end and compare with it.

        Simulates the thesis catalog (or reuses cached runs keyed by catalog,
        simulator version and seed), builds 10-sample windows, trains the LSTM,
        fits Nadaraya-Watson with sigma=0.505, K=10 and a variant re-tuned on
        the validation runs, evaluates all three on the 12 test runs (2575
        queries) and writes Tables 5.9 and 5.10 side by side with the thesis,
        confusion matrices, a pie chart per run and model (Figures 5.5-5.28),
        the Appendix B measurement plots and a per-run accuracy chart.

        Example: roadsurface reproduce --out results/fast
        """
        from ..evaluation.scoring import PipelineError
        from ..workflows.reproduce import ReproduceOptions, reproduce

        opts = ReproduceOptions(
            out=out, preset=preset, quick=quick, catalog=catalog, seed=seed, normalisation=normalisation,
            epochs=epochs, latency_sample=latency_sample, cache_dir=cache_dir, use_cache=not no_cache,
            jobs=jobs, force=force, progress=progress, friction_law=friction_law,
            tune_bandwidths=_floats(tune_bandwidths, "--tune-bandwidths"),
            tune_neighbors=_ints(tune_neighbors, "--tune-neighbors"), command=_command_line(),
        )
        try:
            with user_errors():
                doc = reproduce(opts, console=err_console)
        except PipelineError as exc:
            fail(str(exc), EXIT_FAILED)
        _summary_table(doc)
        say(f"report: {out / 'report.md'}  results: {out / 'results.json'}  total {doc['timings']['total']:.0f} s")

    @app.command("train")
    def train_cmd(
        model: str = typer.Option(..., "--model", "-m", help="lstm, nw (Nadaraya-Watson), slip_slope, logistic, "
                                  "lightgbm, cnn, ensemble, or the baselines majority and speed_only "
                                  "(docs/leaderboard.md compares them)."),
        runs: Path = typer.Option(..., "--runs", help="Run folder (or one .parquet); runs of split 'test' are not used."),
        features: str | None = typer.Option(None, "--features", help="Inputs of the model: 'raw' (the 15 channels), "
                                            "'derived' (wheel slips, Fx/Fz per axle, lateral utilisation, yaw-rate "
                                            "error, excitation: docs/features.md) or 'both'. Default: the model's "
                                            "own (lstm, nw: raw; logistic, lightgbm, cnn: both)."),
        out: Path = typer.Option(..., "--out", "-o", help="Folder to save the model in."),
        preset: str = typer.Option("fast", help="LSTM training preset: 'fast' or 'thesis'."),
        epochs: int | None = typer.Option(None, help="Override the LSTM preset's epochs."),
        hidden_sizes: str | None = typer.Option(None, help="LSTM layer sizes, comma-separated (default 130,30,125,115)."),
        params: Path | None = typer.Option(None, "--params", help="LSTM parameters from a JSON file, e.g. the "
                                           "best_params.json of `roadsurface tune` (flags given here win)."),
        dropout: float | None = typer.Option(None, help="LSTM dropout (default 0.5)."),
        l1: float | None = typer.Option(None, "--l1", help="LSTM L1 weight penalty (default 1e-4)."),
        cell_activation: str | None = typer.Option(None, "--cell-activation", help="LSTM cell activation: relu (the thesis's, default) or tanh."),
        batch_size: int | None = typer.Option(None, "--batch-size", min=1, help="LSTM batch size (default: the preset's)."),
        bandwidth: float = typer.Option(0.505, help="Nadaraya-Watson sigma (Sec. 5.3)."),
        neighbors: int = typer.Option(10, help="Nadaraya-Watson K (Algorithm 4)."),
        tune: bool = typer.Option(False, "--tune", help="Nadaraya-Watson: choose sigma and K on the validation runs."),
        backend: str = typer.Option("auto", help="Nadaraya-Watson neighbour search: 'auto' (brute on small sets, "
                                    "else ivf), the exact 'ivf', 'pca', 'brute', 'faiss', 'sklearn', 'heap' "
                                    "(literal Algorithm 4, slow), or the approximate 'hnsw'. Exact ones give "
                                    "identical predictions (docs/nw.md)."),
        seed: int = typer.Option(0, help="Seed of the train/validation split and the LSTM."),
        normalisation: str | None = typer.Option(None, help="'zscore' (default), 'thesis' (eq. 5.1 as printed) or 'minmax'; fitted on the training runs (a --params file may set it)."),
        window: int = typer.Option(10, help="Samples per window."),
        val_fraction: float = typer.Option(0.1, help="Share of runs held out for validation (by run)."),
        force: bool = typer.Option(False, "--force", help="Overwrite an existing model folder."),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
        stream: bool = typer.Option(False, "--stream", help="lstm, nw: read the windows lazily from the run "
                                    "files instead of loading them all, so memory stays within --memory-budget "
                                    "whatever the catalog size (docs/streaming.md)."),
        memory_budget: float | None = typer.Option(None, "--memory-budget", min=0.001, help="With --stream: MiB "
                                                   "of decoded samples held at once (default 512)."),
    ) -> None:
        """Train one model on a folder of runs and save it (normaliser included).

        Runs marked 'train'/'val' keep their split; 'trainval' runs and runs
        with no split are split 90/10 by run. Training time is recorded in the
        model folder for `roadsurface evaluate`.

        --force replaces only an earlier model folder (one holding model.json),
        once the new model is complete; never another folder, nor the runs.

        Models that predict mu (all but lstm and the majority baseline) also
        get a 90 % conformal mu interval calibrated on the validation runs.

        \b
        Examples:
          roadsurface train --model nw --runs runs/ --out models/nw
          roadsurface train --model lightgbm --features both --runs runs/ --out models/gbm
          roadsurface train --model lstm --runs runs/ --out models/lstm --params tune/best_params.json
          roadsurface train --model lstm --stream --memory-budget 256 --runs sweep/ --out models/lstm
        """
        from ..evaluation.scoring import PipelineError
        from ..workflows.fitting import DEFAULT_NORMALISATION
        from ..workflows.train import read_params_file, train

        lstm_params: dict[str, object] = {}
        if params is not None:
            with user_errors():
                lstm_params = read_params_file(params)
        flags = {"dropout": dropout, "l1": l1, "cell_activation": cell_activation, "batch_size": batch_size,
                 "hidden_sizes": _ints(hidden_sizes, "--hidden-sizes"), "epochs": epochs}
        lstm_params.update({k: v for k, v in flags.items() if v is not None})
        norm = normalisation or str(lstm_params.pop("normalisation", DEFAULT_NORMALISATION))
        lstm_params.pop("normalisation", None)
        if model != "lstm" and lstm_params:
            fail(f"--model {model}: LSTM options given ({', '.join(sorted(lstm_params))}); they apply to --model lstm")
        try:
            with user_errors():
                rec = train(
                    model, runs, out, preset=preset, seed=seed, normalisation=norm,
                    window=window, val_fraction=val_fraction, bandwidth=bandwidth, n_neighbors=neighbors,
                    tune=tune, lstm_params=lstm_params, backend=backend, features=features, force=force,
                    progress=progress, console=err_console, stream=stream,
                    memory_budget_bytes=None if memory_budget is None else int(memory_budget * 2**20),
                )
        except PipelineError as exc:
            fail(str(exc), EXIT_FAILED)
        say(f"saved {out} ({rec['storage_bytes']} bytes, fit {rec['train_seconds']:.2f} s)")

    @app.command("calibrate")
    def calibrate_cmd(
        model: Path = typer.Option(..., "--model", "-m", help="A saved model folder (from `train` or `reproduce`)."),
        runs: Path = typer.Option(..., "--runs", help="Run folder (or one .parquet) holding the runs to calibrate on."),
        split: str | None = typer.Option(None, help="Runs to calibrate on: the model's validation runs (default: "
                                         "the val_run_ids of its training record), 'all', or a split name such as "
                                         "'val'. Runs the model was trained on are refused."),
    ) -> None:
        """Fit a saved model's probability calibration (temperature scaling) on runs it was not trained on.

        Replaces calibration.json in the model folder atomically (model.json
        re-checksummed; an interrupted write leaves the old folder) and prints
        the temperature, NLL, ECE and Brier score before and after.
        `train` and `reproduce` already calibrate on the validation runs;
        use this to calibrate on other held-out runs (docs/calibration.md).

        \b
        Examples:
          roadsurface calibrate --model models/lstm --runs runs/
          roadsurface calibrate --model models/nw --runs held_out/ --split all
        """
        from ..workflows.calibrate import calibrate

        with user_errors():
            res = calibrate(model, runs, split=split, console=err_console)
        _calibration_table(res)
        say(f"wrote {model / 'calibration.json'} (temperature {res['temperature']:.4g})")

    @app.command("evaluate")
    def evaluate_cmd(
        model: Path = typer.Option(..., "--model", "-m", help="A saved model folder (from `train` or `reproduce`)."),
        runs: Path = typer.Option(..., "--runs", help="Run folder (or one .parquet): simulated or imported logs with surface or mu."),
        out: Path = typer.Option(..., "--out", "-o", help="Folder for results.json, predictions.npz, report.md, figures/."),
        split: str = typer.Option("auto", help="Runs to evaluate: 'auto' (the 'test' runs; if none, the runs the model was not trained on), 'all', or a split name."),
        allow_train_runs: bool = typer.Option(False, "--allow-train-runs", help="Score runs the model was trained or validated on (refused otherwise: it overstates accuracy)."),
        name: str | None = typer.Option(None, help="Model name in the results (default: from the model folder)."),
        latency_sample: int | None = typer.Option(None, help="Time the single-query path on this many queries (default: all)."),
        measurement_plots: bool = typer.Option(True, "--measurement-plots/--no-measurement-plots", help="Draw each run's 15 channels (Appendix B) in the report."),
        force: bool = typer.Option(False, "--force", help="Overwrite earlier results in OUT."),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
        scheduler: str | None = typer.Option(
            None, "--scheduler", help=SCHEDULER_HELP + " Every worker must reach --model and --runs."),
    ) -> None:
        """Evaluate a saved model on runs: accuracy per run, confusion matrix, timings, report.

        Runs that match a thesis test run (surface, maneuver, target speed) are
        shown beside the thesis's figures. Runs must have the sample period the
        model was trained on; runs it was trained on are refused. OUT is
        written whole once complete; --force replaces an earlier result folder.

        With --scheduler the model's predictions are computed on a Dask
        cluster, one task per shard of runs (each task loads the model folder
        and reads its runs itself); the numbers equal a run without it, only
        the timings differ.

        Example: roadsurface evaluate --model out/models/lstm --runs my_logs/ --out eval/
        """
        from .._cluster import ClusterError
        from ..evaluation.scoring import PipelineError
        from ..workflows.evaluate import evaluate

        scheduler_spec(scheduler)
        try:
            with user_errors():
                doc = evaluate(
                    model, runs, out, split=None if split == "all" else split, name=name,
                    latency_sample=latency_sample, allow_train_runs=allow_train_runs, force=force,
                    progress=progress, console=err_console, command=_command_line(),
                    measurement_plots=measurement_plots, scheduler=scheduler,
                )
        except (PipelineError, ClusterError) as exc:
            fail(str(exc), EXIT_FAILED)
        _summary_table(doc)
        say(f"report: {out / 'report.md'}")
