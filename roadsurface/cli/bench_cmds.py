"""Comparison subcommands: ``benchmark`` (the leaderboard), ``study features`` (which channels matter) and
``study friction-law`` (how much the accuracy depends on the simulator's friction law)."""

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
    user_errors,
)

study_app = typer.Typer(
    name="study",
    help=(
        "Studies that explain the estimators.\n\n"
        "  roadsurface study features --runs runs/ --out study/   # eq. 6.1, mutual information, permutation importance"
    ),
    no_args_is_help=True,
)


def _command_line() -> str:
    return "roadsurface " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _names(text: str | None, what: str) -> tuple[str, ...] | None:
    if text is None:
        return None
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    if not names:
        fail(f"{what}: expected comma-separated names, got {text!r}")
    return names


def _seeds(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        fail(f"--seeds: expected comma-separated integers, got {text!r}")


def _run_folders(items: list[str]) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for item in items:
        name, sep, folder = item.partition("=")
        if not sep or not name or not folder:
            fail(f"--runs: expected CATALOG=FOLDER (e.g. thesis=runs/thesis), got {item!r}")
        out[name.strip()] = Path(folder)
    return out


def benchmark_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Folder for leaderboard.md / .json / .png, benchmark.json and models/."),
    catalog: list[str] = typer.Option(["thesis", "protocol"], "--catalog", help="Catalogs whose runs train and test "
                                      "the models (repeat the option); each model is trained on each catalog and "
                                      "scored on every catalog's test runs."),
    runs: list[str] = typer.Option([], "--runs", help="CATALOG=FOLDER: already simulated runs of a catalog "
                                   "(otherwise it is simulated through the run cache)."),
    models: str | None = typer.Option(None, "--models", help="Comma-separated model families (default: lstm, nw, "
                                      "slip_slope, logistic, lightgbm, cnn, ensemble, majority, speed_only)."),
    seeds: str = typer.Option("0,1,2", "--seeds", help="Training seeds of the models whose training is random."),
    thesis_normalisation: str = typer.Option("lstm,nw", "--thesis-normalisation", help="Models also fitted with "
                                             "eq. 5.1 as printed, labelled '(eq. 5.1)' (empty: none)."),
    window: int = typer.Option(10, "--window", min=2, help="Samples per window (10 = 1 s at the thesis's 10 Hz; "
                               "up to 50 = 5 s for the sequence models)."),
    quick: bool = typer.Option(False, "--quick", help="Smoke run: reduced catalogs, few epochs and trees."),
    epochs: int | None = typer.Option(None, help="Override the LSTM / CNN epochs."),
    latency_sample: int = typer.Option(200, help="Windows timed one at a time per model."),
    n_boot: int = typer.Option(2000, "--n-boot", min=100, help="Bootstrap resamples of every interval."),
    jobs: int | None = typer.Option(None, help="Parallel simulation processes (default: one per usable core)."),
    force: bool = typer.Option(False, "--force", help="Replace an earlier benchmark folder OUT."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help=SCHEDULER_HELP + " Every worker must reach the run folders and OUT's parent."),
) -> None:
    """Benchmark every model on the same windows and seeds; write the leaderboard.

    Each model is trained on each catalog's train/validation runs (one split
    by run, the same for all), calibrated on its validation runs, saved, and
    only then scored on the test runs of every catalog. Accuracy comes with a
    95 % bootstrap interval over the test runs and the training seeds, beside
    per-surface recall, macro F1, ECE, mu RMSE and interval coverage, training
    and prediction time and storage. The speed-only and majority baselines
    show how much a catalog gives away without physics.

    With --scheduler every fit (family x catalog x seed; the ensemble, which
    votes its fitted members, excepted) and the scoring of the test runs are
    tasks on a Dask cluster; the leaderboard's numbers equal a run without
    it, only the timings differ. Catalogs to simulate are simulated here.

    \b
    Examples:
      roadsurface benchmark --out bench/                      # thesis + protocol catalogs, 3 seeds
      roadsurface benchmark --out bench/ --runs thesis=runs/ --catalog thesis --models nw,lightgbm,majority
      roadsurface benchmark --out bench/ --scheduler local:2 --models nw,logistic,majority,speed_only
    """
    from .._cluster import ClusterError
    from ..evaluation.scoring import PipelineError
    from ..workflows.benchmark import DEFAULT_MODELS, BenchmarkOptions, benchmark

    scheduler_spec(scheduler)
    opts = BenchmarkOptions(
        out=out, catalogs=tuple(catalog), runs=_run_folders(runs), models=_names(models, "--models") or DEFAULT_MODELS,
        seeds=_seeds(seeds), thesis_normalisation=_names(thesis_normalisation, "--thesis-normalisation") or (),
        window=window, quick=quick, epochs=epochs, latency_sample=latency_sample, n_boot=n_boot, jobs=jobs, force=force,
        progress=progress, command=_command_line(), scheduler=scheduler)
    try:
        with user_errors():
            doc = benchmark(opts, console=err_console)
    except (PipelineError, ClusterError) as exc:
        fail(str(exc), EXIT_FAILED)
    best: dict[str, tuple[str, float]] = {}
    for e in doc["entries"]:
        if e["accuracy"] is not None and (e["catalog"] not in best or e["accuracy"] > best[e["catalog"]][1]):
            best[e["catalog"]] = (e["name"], e["accuracy"])
    for table, (name, acc) in best.items():
        say(f"{table}: best {name} {acc:.1%}")
    say(f"leaderboard: {out / 'leaderboard.md'}  ({doc['timings']['total']:.0f} s)")


def register(app: typer.Typer) -> None:
    """Add ``benchmark`` and the ``study`` sub-app to ``app``."""
    app.command("benchmark")(benchmark_cmd)
    app.add_typer(study_app, name="study")


@study_app.command("features")
def study_features_cmd(
    runs: Path = typer.Option(..., "--runs", help="Run folder; only its train / val / trainval runs are read."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for feature_study.md / .json / .png."),
    models: str = typer.Option("lightgbm,nw", "--models", help="Models whose permutation importance is measured."),
    subset_model: str = typer.Option("logistic", "--subset-model", help="Model refitted on each channel subset "
                                     "(backward elimination; 'none' to skip)."),
    max_steps: int | None = typer.Option(None, "--max-steps", min=1, help="Channels to drop at most in the subset search."),
    repeats: int = typer.Option(3, "--repeats", min=1, help="Shuffles per channel for permutation importance."),
    seed: int = typer.Option(0, help="Seed of the train/validation split, the models and the shuffles."),
    quick: bool = typer.Option(False, "--quick", help="Fewer trees / epochs in the models."),
    force: bool = typer.Option(False, "--force", help="Replace an earlier feature study in OUT."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
) -> None:
    """Which channels carry the road: eq. 6.1, mutual information, permutation importance, channel subsets.

    Pearson correlation with mu (thesis eq. 6.1) and mutual information with
    the surface of each channel and derived signal, on the training windows;
    the validation accuracy each model loses when a channel is shuffled; and
    the smallest channel subset that keeps the validation accuracy within 1 %.
    No test run is read.

    Example: roadsurface study features --runs runs/ --out study/ --models lightgbm,lstm
    """
    from ..workflows.feature_study import feature_study

    with user_errors():
        doc = feature_study(runs, out, models=_names(models, "--models") or (),
                            subset_model=None if subset_model == "none" else subset_model, max_steps=max_steps,
                            n_repeats=repeats, seed=seed, quick=quick, force=force, progress=progress,
                            console=err_console)
    top = sorted(((abs(v), k) for k, v in doc["pearson_mu"].items() if v is not None), reverse=True)[:3]
    say("strongest eq. 6.1 correlation with mu: " + ", ".join(f"{k} ({v:.2f})" for v, k in top))
    keep = (doc.get("subset_search") or {}).get("smallest_keeping")
    if keep:
        say(f"{len(keep['channels'])} channels keep the validation accuracy: {', '.join(keep['channels'])}")
    say(f"study: {out / 'feature_study.md'}")


@study_app.command("friction-law")
def study_friction_law_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Folder for friction_law_study.md / .json, figures/ and "
                             "one reproduce result per law."),
    laws: str = typer.Option("similarity,burckhardt,power", "--laws", help="Friction laws to compare, comma-separated."),
    preset: str = typer.Option("fast", help="LSTM training preset: 'fast' or 'thesis'."),
    quick: bool = typer.Option(False, "--quick", help="Smoke run: the reduced catalog and small models of "
                               "`reproduce --quick`, once per law."),
    catalog: str = typer.Option("thesis", help="'thesis' or a catalog CSV/TOML file."),
    seed: int = typer.Option(0, help="Seed of the simulation, the split and the models (the same for every law)."),
    jobs: int | None = typer.Option(None, help="Parallel simulation processes (default: one per usable core)."),
    cache_dir: Path | None = typer.Option(None, help="Run cache folder (default $ROADSURFACE_CACHE_DIR or ~/.cache/roadsurface)."),
    force: bool = typer.Option(False, "--force", help="Replace an earlier friction-law study in OUT."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
) -> None:
    """How much the headline accuracy depends on the simulator's friction law.

    Runs the thesis protocol (`reproduce`: simulate, fit the LSTM and
    Nadaraya-Watson on the training runs, select on the validation runs, score
    the test runs) once per friction law with everything else equal, and
    writes one table and one figure (docs/friction.md explains the laws).

    Example: roadsurface study friction-law --out study/friction
    """
    from ..evaluation.scoring import PipelineError
    from ..workflows.friction_study import friction_law_study
    from ..workflows.reproduce import ReproduceOptions

    base = ReproduceOptions(out=out, preset=preset, quick=quick, catalog=catalog, seed=seed, jobs=jobs,
                            cache_dir=cache_dir, progress=progress, latency_sample=200)
    try:
        with user_errors():
            doc = friction_law_study(out, _names(laws, "--laws") or (), base=base, force=force, console=err_console)
    except PipelineError as exc:
        fail(str(exc), EXIT_FAILED)
    for r in doc["rows"]:
        acc = "-" if r["accuracy"] is None else f"{r['accuracy']:.1%}"
        say(f"{r['law']}: {r['model']} {acc}")
    say(f"study: {out / 'friction_law_study.md'}")
