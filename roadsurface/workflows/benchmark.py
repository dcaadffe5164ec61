"""``benchmark``: every model on the same windows and seeds; a leaderboard with intervals.

The protocol (docs/leaderboard.md):

1. **runs** - each catalog (default the thesis's and ``protocol``) is
   simulated through the run cache, or read from a given folder; only the
   runs of splits train / val / trainval are read in this phase;
2. **fit** - for each training catalog, one train/validation split by run
   (seed 0, the same for every model and seed), windows normalised on the
   training runs (z-scores; eq. 5.1 as printed for the ``(eq. 5.1)``
   variants); every model family fitted once per training seed (the
   :data:`~.zoo.FAMILIES` marked random) and calibrated on the validation
   windows (temperature scaling; a conformal mu interval where the model
   predicts mu); every model saved under ``OUT/models/`` and its storage
   measured. All choices - early stopping, Nadaraya-Watson's sigma and K,
   calibration - use the validation windows only;
3. **evaluate** - only now the test runs of every catalog are read, and every
   fitted model is scored on each catalog's test windows: accuracy with a 95 %
   bootstrap interval over test runs and seeds, per-surface recall, macro F1,
   ECE / Brier / log loss of the calibrated probabilities, mu RMSE and
   interval coverage, single and batched prediction time (same process);
4. **leaderboard** - ``leaderboard.md`` (one table per training -> test
   catalog), ``leaderboard.json`` (one entry per model and table) and
   ``leaderboard.png``; ``benchmark.json`` with the configuration, the
   protocol record (which stage first read a test run), the paired
   difference between the two best models of each table, and timings.

On a Dask cluster (``BenchmarkOptions.scheduler``): every fit of stage 2
but the ensemble's is a task (:func:`fit_task`: it reads the catalog's
non-test runs, fits, calibrates and saves its model atomically into the
staging folder of ``OUT``, which the client then loads back); the ensemble,
which votes its members' fitted models, is fitted by the client afterwards.
Stage 3's predictions are tasks as in ``evaluate``
(:func:`~roadsurface.evaluation.scoring.cluster_predictions`). Simulated
catalogs (stage 1) stay on this machine. The leaderboard's numbers equal the
local run's; the run folders and ``OUT``'s parent must be reachable by every
worker at the same path.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Console

from .._cluster import connect, n_workers, run_tasks
from .._io import atomic_dir, check_output_dir, write_json
from ..data.catalog import Catalog
from ..data.run_folders import read_runs
from ..data.runs import Run
from ..data.windows import (
    NORMALISE_METHODS,
    Normaliser,
    ProtocolData,
    WindowSet,
    make_windows,
    protocol_datasets,
)
from ..evaluation.intervals import paired_difference
from ..evaluation.leaderboard import LeaderboardEntry, score_entry, write_leaderboard
from ..evaluation.machine import machine_info, usable_cores
from ..evaluation.results import ModelEvaluation, to_jsonable
from ..evaluation.scoring import (
    TASK_WINDOWS,
    Predictions,
    PredictRequest,
    cluster_predictions,
    evaluate_model,
)
from ..models.bundle import load_bundle
from ..models.conformal import load_conformal_mu
from ..models.persistence import read_model_doc
from .cache import apply_seed, quick_catalog, simulate_cached
from .fitting import (
    DEFAULT_NORMALISATION,
    FittedModel,
    calibrate_fitted,
    common_sample_period,
    save_fitted,
)
from .zoo import FAMILIES, FitOptions, family, fit_family, resolve_features

if TYPE_CHECKING:
    from distributed import Client

BENCHMARK_FILE = "benchmark.json"
"""The benchmark's record in ``OUT`` (also the marker of a benchmark folder for ``--force``)."""

DEFAULT_MODELS: tuple[str, ...] = ("lstm", "nw", "slip_slope", "logistic", "lightgbm", "cnn", "ensemble",
                                   "majority", "speed_only")
DEFAULT_SEEDS: tuple[int, ...] = (0, 1, 2)
DEFAULT_CATALOGS: tuple[str, ...] = ("thesis", "protocol")
THESIS_NORMALISATION_MODELS: tuple[str, ...] = ("lstm", "nw")
"""Families also fitted with eq. 5.1 as printed, so the thesis protocol is reported beside the default."""

NON_TEST_SPLITS: tuple[str | None, ...] = ("train", "val", "trainval", None)


@dataclass
class BenchmarkOptions:
    """Options of :func:`benchmark` (the CLI's flags).

    ``runs`` maps a catalog name to a folder of already simulated (or
    imported) runs; other catalogs of ``catalogs`` are simulated through the
    run cache. ``quick`` reduces every catalog (:func:`.cache.quick_catalog`)
    and the iterative models (fewer epochs / trees). ``scheduler``
    (``local:N`` or a Dask scheduler address) runs the fits and the scoring
    on that cluster (module docstring), ``task_windows`` windows of whole
    runs per scoring task.
    """

    out: Path
    catalogs: tuple[str, ...] = DEFAULT_CATALOGS
    runs: Mapping[str, Path] = field(default_factory=dict)
    models: tuple[str, ...] = DEFAULT_MODELS
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    normalisation: str = DEFAULT_NORMALISATION
    thesis_normalisation: tuple[str, ...] = THESIS_NORMALISATION_MODELS
    window: int = 10
    val_fraction: float = 0.1
    quick: bool = False
    epochs: int | None = None
    latency_sample: int = 200
    n_boot: int = 2000
    jobs: int | None = None
    cache_dir: Path | None = None
    use_cache: bool = True
    force: bool = False
    progress: bool = True
    command: str | None = None
    scheduler: str | None = None
    task_windows: int = TASK_WINDOWS


@dataclass
class _Fitted:
    """One fitted model of the benchmark: its training catalog, variant label, seed and normaliser."""

    catalog: str
    label: str
    family: str
    features: str
    seed: int
    normaliser: Normaliser
    fitted: FittedModel
    folder: Path
    storage: int


@dataclass
class _Scored:
    """Predictions of one model label (all seeds) on one test catalog."""

    y_true: np.ndarray
    run_ids: np.ndarray
    y_pred: dict[int, np.ndarray] = field(default_factory=dict)
    proba: dict[int, np.ndarray] = field(default_factory=dict)
    mu_true: np.ndarray | None = None
    mu_pred: dict[int, np.ndarray] = field(default_factory=dict)
    mu_interval: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    train_seconds: list[float] = field(default_factory=list)
    single_ms: float | None = None
    batched_ms: float | None = None
    storage: int | None = None


def check_options(opts: BenchmarkOptions) -> None:
    """Refuse bad options before any work, naming the option and value."""
    for name in opts.models:
        family(name)
    for name in opts.thesis_normalisation:
        family(name)
    if not opts.models:
        raise ValueError("--models: no model to benchmark")
    if not opts.seeds or len(set(opts.seeds)) != len(opts.seeds):
        raise ValueError(f"--seeds: give distinct training seeds, got {list(opts.seeds)}")
    if opts.normalisation not in NORMALISE_METHODS:
        raise ValueError(f"normalisation must be one of {', '.join(NORMALISE_METHODS)}, got {opts.normalisation!r}")
    unknown = sorted(set(opts.runs) - set(opts.catalogs))
    if unknown:
        raise ValueError(f"--runs names catalog(s) {unknown} that are not benchmarked ({list(opts.catalogs)})")
    for name, folder in opts.runs.items():
        if not Path(folder).exists():
            raise FileNotFoundError(f"--runs {name}={folder}: no such run folder")
    for name in opts.catalogs:
        if name not in opts.runs:
            Catalog.load(name)  # an unknown catalog fails here, naming it


def _run_folder(name: str, opts: BenchmarkOptions, con: Console) -> Path:
    if name in opts.runs:
        return Path(opts.runs[name])
    catalog = Catalog.load(name)
    if opts.quick:
        catalog = quick_catalog(catalog)
    sim = simulate_cached(apply_seed(catalog, 0), 0, opts.cache_dir, opts.jobs or usable_cores(), opts.progress,
                          opts.use_cache, con)
    return sim.folder


def _variants(opts: BenchmarkOptions) -> list[tuple[str, str, str]]:
    """(label, family, normalisation) of every model to fit, in leaderboard order."""
    out = [(name, name, opts.normalisation) for name in opts.models]
    if opts.normalisation != "thesis":
        out += [(f"{name} (eq. 5.1)", name, "thesis") for name in opts.thesis_normalisation if name in opts.models]
    return out


@dataclass
class _FitJob:
    """One fit of the benchmark: a model variant on a training catalog with a seed, and where it is saved."""

    catalog: str
    label: str
    family: str
    normalisation: str
    seed: int
    data: ProtocolData
    folder: Path
    record: dict[str, Any]


def _model_folder(stage: Path, catalog: str, label: str, seed: int) -> Path:
    return stage / "models" / catalog / label.replace(" ", "_").replace("(", "").replace(")", "").replace(".", "") / f"seed{seed}"


def _fit_jobs(opts: BenchmarkOptions, folders: Mapping[str, Path], stage: Path, record: dict[str, Any],
              periods: dict[str, float]) -> Iterator[_FitJob]:
    """Every fit in leaderboard order (catalog, variant, seed); reads each catalog's non-test runs when reached."""
    for cat in opts.catalogs:
        runs = list(read_runs(folders[cat], splits=NON_TEST_SPLITS))
        if not runs:
            raise ValueError(f"{folders[cat]}: no train/validation runs for catalog {cat}")
        periods[cat] = common_sample_period(runs, f"{cat} training")
        datasets = {}
        for label, fam_name, norm in _variants(opts):
            if norm not in datasets:
                datasets[norm] = protocol_datasets(runs, norm, opts.window, opts.val_fraction, 0)  # type: ignore[arg-type]
            data = datasets[norm]
            record.setdefault("catalogs", {})[cat] = {
                "runs_dir": str(folders[cat]), "n_train_runs": len(data.train_ids), "n_val_runs": len(data.val_ids),
                "n_train_windows": len(data.train), "n_val_windows": len(data.val), "train_run_ids": data.train_ids,
                "val_run_ids": data.val_ids}
            fam = FAMILIES[fam_name]
            seeds = opts.seeds if fam.randomised else opts.seeds[:1]
            for seed in seeds:
                rec = {"train_run_ids": data.train_ids, "val_run_ids": data.val_ids, "normalisation": norm,
                       "window": opts.window, "sample_period_s": periods[cat], "seed": seed, "catalog": cat}
                yield _FitJob(cat, label, fam_name, norm, seed, data, _model_folder(stage, cat, label, seed), rec)


def _fit_ensemble(job: _FitJob, fitted: Sequence[_Fitted]) -> FittedModel:
    from .zoo import ENSEMBLE_MEMBERS, conformal_for, ensemble_of

    members = [f.fitted for f in fitted if f.catalog == job.catalog and f.seed == job.seed
               and f.family in ENSEMBLE_MEMBERS and f.label == f.family]
    if len(members) != len(ENSEMBLE_MEMBERS):
        raise ValueError(f"the ensemble needs its members {list(ENSEMBLE_MEMBERS)} in --models")
    fm = ensemble_of(members, job.data.train)
    fm.hyperparameters["features"] = "both"
    fm.conformal = conformal_for(fm.model, job.data.val)
    return fm


def _saved(job: _FitJob, fm: FittedModel, con: Console) -> _Fitted:
    """Calibrate ``fm`` (fitted here), save it into the staging folder, describe it."""
    calibrate_fitted(fm, job.data.train, job.data.val, "benchmark: validation runs")
    storage = save_fitted(fm, job.folder, job.data.normaliser, job.record, force=True)
    con.print(f"{job.label} seed {job.seed}: fitted in {fm.train_seconds:.1f} s, {storage / 1024:.0f} KB",
              highlight=False)
    return _Fitted(job.catalog, job.label, job.family, str(fm.hyperparameters.get("features", "-")), job.seed,
                   job.data.normaliser, fm, job.folder, storage)


def _fit_all(
    opts: BenchmarkOptions, folders: Mapping[str, Path], stage: Path, con: Console, record: dict[str, Any],
    client: Client | None = None,
) -> tuple[list[_Fitted], dict[str, float]]:
    fitted: list[_Fitted] = []
    periods: dict[str, float] = {}
    if client is not None:
        return _fit_all_on_cluster(opts, folders, stage, con, record, periods, client), periods
    for job in _fit_jobs(opts, folders, stage, record, periods):
        con.rule(f"[bold]fit[/] {job.label} on {job.catalog} (seed {job.seed})")
        if job.family == "ensemble":
            fm = _fit_ensemble(job, fitted)
        else:
            fm = fit_family(job.family, job.data.train, job.data.val, job.data.normaliser,
                            FitOptions(seed=job.seed, progress=opts.progress, quick=opts.quick, epochs=opts.epochs))
        fitted.append(_saved(job, fm, con))
    return fitted, periods


@dataclass(frozen=True)
class FitTask:
    """One fit on the cluster (:func:`fit_task`): what a worker needs to fit, calibrate and save a model.

    ``folder`` is inside the benchmark's staging folder (beside ``OUT``), so
    it must be a path the workers reach (a shared file system).
    """

    family: str
    normalisation: str
    seed: int
    runs_dir: str
    window: int
    val_fraction: float
    quick: bool
    epochs: int | None
    folder: str
    record: dict[str, Any]


def fit_task(task: FitTask) -> dict[str, Any]:
    """Fit one benchmark model on a worker, as the local benchmark does, and save it atomically.

    Reads only the non-test runs of ``task.runs_dir`` (the protocol: no test
    run before every model is saved), builds the same train/validation split
    (seed 0) and normalisation, fits, calibrates on the validation windows and
    saves into ``task.folder`` (:func:`~.fitting.save_fitted`: a staging folder
    renamed into place, so a retried task replaces a half-finished attempt).

    Returns
    -------
    dict
        ``train_seconds``, ``storage`` (bytes) and the ``train_run_ids`` /
        ``val_run_ids`` the worker used (the client checks them).
    """
    runs = list(read_runs(task.runs_dir, splits=NON_TEST_SPLITS))
    data = protocol_datasets(runs, task.normalisation, task.window, task.val_fraction, 0)  # type: ignore[arg-type]
    fm = fit_family(task.family, data.train, data.val, data.normaliser,
                    FitOptions(seed=task.seed, progress=False, quick=task.quick, epochs=task.epochs))
    calibrate_fitted(fm, data.train, data.val, "benchmark: validation runs")
    storage = save_fitted(fm, Path(task.folder), data.normaliser, task.record, force=True)
    return {"train_seconds": fm.train_seconds, "storage": storage, "train_run_ids": list(data.train_ids),
            "val_run_ids": list(data.val_ids)}


def _loaded(job: _FitJob, result: Mapping[str, Any]) -> _Fitted:
    """A model fitted on the cluster, loaded from its saved folder (the secure loader)."""
    if (list(result["train_run_ids"]) != list(job.data.train_ids)
            or list(result["val_run_ids"]) != list(job.data.val_ids)):
        raise ValueError(f"{job.label} on {job.catalog} (seed {job.seed}): the worker split other runs than this "
                         f"machine (does it see the same {job.record.get('catalog')} run folder?)")
    bundle = load_bundle(job.folder)
    rec = bundle.record
    fm = FittedModel(str(rec.get("name") or job.family), bundle.model, float(result["train_seconds"]),
                     dict(rec.get("hyperparameters") or {}), dict(rec.get("extra") or {}),
                     calibration=bundle.calibration, calibration_record=dict(rec.get("calibration") or {}),
                     conformal=load_conformal_mu(job.folder))
    return _Fitted(job.catalog, job.label, job.family, str(fm.hyperparameters.get("features", "-")), job.seed,
                   job.data.normaliser, fm, job.folder, int(result["storage"]))


def _fit_all_on_cluster(
    opts: BenchmarkOptions, folders: Mapping[str, Path], stage: Path, con: Console, record: dict[str, Any],
    periods: dict[str, float], client: Client,
) -> list[_Fitted]:
    """The fit stage with every fit but the ensemble's a task on the cluster.

    The fits are independent (one per family, catalog, normalisation and
    seed): each :func:`fit_task` saves its model into the staging folder and
    the client loads it back from there. The ensemble soft-votes its members'
    fitted models, so it is fitted here afterwards, on the members loaded from
    their folders, and saved as in the local benchmark.
    """
    jobs = list(_fit_jobs(opts, folders, stage, record, periods))
    remote = [j for j in jobs if j.family != "ensemble"]
    tasks = [FitTask(j.family, j.normalisation, j.seed, str(folders[j.catalog]), opts.window, opts.val_fraction,
                     opts.quick, opts.epochs, str(j.folder), j.record) for j in remote]
    con.rule(f"[bold]fit[/] {len(tasks)} models on {n_workers(client)} worker(s) ({opts.scheduler})")

    def said(done: int, total: int) -> None:
        con.print(f"fitted {done} of {total}", highlight=False)

    keys = [f"fit-{j.catalog}-{j.label}-seed{j.seed}".replace(" ", "_") for j in remote]
    done = run_tasks(client, fit_task, tasks, keys=keys, progress=said if opts.progress else None)
    results = {id(j): r for j, r in zip(remote, done, strict=True)}
    fitted: list[_Fitted] = []
    for job in jobs:
        if job.family == "ensemble":
            con.rule(f"[bold]fit[/] {job.label} on {job.catalog} (seed {job.seed})")
            fitted.append(_saved(job, _fit_ensemble(job, fitted), con))
            continue
        f = _loaded(job, results[id(job)])
        con.print(f"{job.label} seed {job.seed} ({job.catalog}): fitted in {f.fitted.train_seconds:.1f} s, "
                  f"{f.storage / 1024:.0f} KB", highlight=False)
        fitted.append(f)
    return fitted


def _score_all(
    opts: BenchmarkOptions, folders: Mapping[str, Path], fitted: Sequence[_Fitted], periods: Mapping[str, float],
    con: Console, client: Client | None = None,
) -> dict[tuple[str, str, str], _Scored]:
    """Score every fitted model on every catalog's test windows.

    With ``client`` the predictions are computed by cluster tasks (all
    models of a test catalog at once, each task loading its model from the
    staging folder: :func:`.evaluate.cluster_predictions`); the single-query
    timing, calibration, intervals and metrics run here as without it.
    """
    scored: dict[tuple[str, str, str], _Scored] = {}
    for test_cat in opts.catalogs:
        test_runs: list[Run] = list(read_runs(folders[test_cat], splits=("test",)))
        if not test_runs:
            raise ValueError(f"{folders[test_cat]}: no test runs for catalog {test_cat}")
        windows_by_norm: dict[int, WindowSet] = {}
        todo: list[tuple[_Fitted, WindowSet]] = []
        for f in fitted:
            if periods[f.catalog] != common_sample_period(test_runs, f"{test_cat} test"):
                continue  # a model is never applied to another sample period
            key = id(f.normaliser)
            if key not in windows_by_norm:
                windows_by_norm[key] = make_windows(test_runs, f.normaliser, opts.window)
            todo.append((f, windows_by_norm[key]))
        predictions: list[Predictions | None] = [None] * len(todo)
        if client is not None and todo:
            predictions = list(cluster_predictions(
                client, [PredictRequest(f.folder, folders[test_cat], test_runs, w, f"{f.label} {f.catalog} seed{f.seed}")
                         for f, w in todo], opts.task_windows))
        for (f, w), pred in zip(todo, predictions, strict=True):
            first = f.seed == min(g.seed for g in fitted if g.label == f.label and g.catalog == f.catalog)
            ev: ModelEvaluation = evaluate_model(
                f.fitted.model, f.label, w, kind=str(read_model_doc(f.folder)["kind"]),
                train_seconds=f.fitted.train_seconds, storage_bytes=f.storage,
                latency_sample=opts.latency_sample if first else 1, progress=False,
                calibration=f.fitted.calibration, conformal=f.fitted.conformal, predictions=pred)
            sc = scored.setdefault((f.catalog, test_cat, f.label), _Scored(w.surface, w.run_ids))
            sc.y_pred[f.seed] = ev.y_pred
            if ev.proba is not None:
                sc.proba[f.seed] = ev.proba_calibrated if ev.proba_calibrated is not None else ev.proba
            if ev.mu_pred is not None:
                sc.mu_true = ev.mu_true
                sc.mu_pred[f.seed] = ev.mu_pred
                if ev.mu_low is not None and ev.mu_high is not None:
                    sc.mu_interval[f.seed] = (ev.mu_low, ev.mu_high)
            sc.train_seconds.append(f.fitted.train_seconds)
            if first:
                ok = np.isfinite(ev.query_seconds)
                sc.single_ms = float(ev.query_seconds[ok].mean() * 1e3) if ok.any() else None
                sc.batched_ms = float(ev.batch_predict_seconds / max(len(w), 1) * 1e3)
                sc.storage = f.storage
            con.print(f"{f.label} ({f.catalog} seed {f.seed}) on {test_cat} test: accuracy "
                      f"{np.mean(ev.y_pred == ev.y_true):.1%}", highlight=False)
    return scored


def table_name(train_catalog: str, test_catalog: str) -> str:
    """The leaderboard table of models trained on ``train_catalog`` scored on ``test_catalog``'s test runs."""
    return f"{test_catalog} test runs, trained on {train_catalog}"


def _entries(opts: BenchmarkOptions, scored: Mapping[tuple[str, str, str], _Scored],
             fitted: Sequence[_Fitted]) -> list[LeaderboardEntry]:
    features = {(f.catalog, f.label): f.features for f in fitted}
    families = {f.label: f.family for f in fitted}
    entries = []
    for (train_cat, test_cat, label), sc in scored.items():
        multi = len(sc.y_pred) > 1

        def pick(d: Mapping[int, Any], multi: bool = multi) -> Any:
            """All seeds' predictions, or the one model's."""
            return d if multi else next(iter(d.values()))

        fam = FAMILIES[families[label]]
        notes = "baseline" if fam.baseline else ""
        if label.endswith("(eq. 5.1)"):
            notes = "thesis protocol: eq. 5.1 normalisation as printed"
        entries.append(score_entry(
            label, family=families[label], features=features[(train_cat, label)],
            catalog=table_name(train_cat, test_cat), y_true=sc.y_true, run_ids=sc.run_ids,
            y_pred=pick(sc.y_pred), proba=pick(sc.proba) if sc.proba else None,
            mu_true=sc.mu_true if sc.mu_pred else None, mu_pred=pick(sc.mu_pred) if sc.mu_pred else None,
            mu_interval=pick(sc.mu_interval) if sc.mu_interval else None, n_boot=opts.n_boot,
            train_seconds=float(np.mean(sc.train_seconds)), predict_ms_single=sc.single_ms,
            predict_ms_batched=sc.batched_ms, storage_bytes=sc.storage, notes=notes))
    return entries


def _paired(opts: BenchmarkOptions, scored: Mapping[tuple[str, str, str], _Scored],
            entries: Sequence[LeaderboardEntry]) -> list[dict[str, Any]]:
    """Accuracy difference of the two best models of each table, on the same resampled runs (seed 0 of each)."""
    out = []
    by_table: dict[str, list[LeaderboardEntry]] = {}
    for e in entries:
        by_table.setdefault(e.catalog, []).append(e)
    for table, es in by_table.items():
        es = sorted(es, key=lambda e: -e.accuracy.estimate)
        if len(es) < 2:
            continue
        a, b = es[0], es[1]
        key_a = next(k for k in scored if table_name(k[0], k[1]) == table and k[2] == a.name)
        key_b = next(k for k in scored if table_name(k[0], k[1]) == table and k[2] == b.name)
        sa, sb = scored[key_a], scored[key_b]
        pa, pb = sa.y_pred[min(sa.y_pred)], sb.y_pred[min(sb.y_pred)]
        diff = paired_difference("accuracy", sa.y_true, pa, pb, sa.run_ids, n_boot=opts.n_boot)
        out.append({"table": table, "a": a.name, "b": b.name, "accuracy_difference": diff.to_dict()})
    return out


def benchmark(opts: BenchmarkOptions, console: Console | None = None) -> dict[str, Any]:
    """Run the benchmark of the module docstring into ``opts.out``; return ``benchmark.json``'s document."""
    con = console or Console(stderr=True)
    t_start = time.perf_counter()
    out = Path(opts.out)
    check_options(opts)
    check_output_dir(out, opts.force, BENCHMARK_FILE, inputs=tuple(opts.runs.values()))
    for _label, fam_name, _norm in _variants(opts):
        resolve_features(fam_name, None)
    timings: dict[str, float] = {}
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(connect(opts.scheduler)) if opts.scheduler is not None else None
        return _benchmark(opts, con, out, t_start, timings, client)
    raise AssertionError("unreachable")  # pragma: no cover


def _benchmark(opts: BenchmarkOptions, con: Console, out: Path, t_start: float, timings: dict[str, float],
               client: Client | None) -> dict[str, Any]:
    t0 = time.perf_counter()
    folders = {cat: _run_folder(cat, opts, con) for cat in opts.catalogs}
    timings["runs"] = time.perf_counter() - t0
    record: dict[str, Any] = {}
    with atomic_dir(out, force=opts.force, marker=BENCHMARK_FILE, inputs=tuple(opts.runs.values())) as stage:
        t0 = time.perf_counter()
        fitted, periods = _fit_all(opts, folders, stage, con, record, client)
        timings["fit"] = time.perf_counter() - t0
        # only now is a test run read: every model is fitted, calibrated and saved
        t0 = time.perf_counter()
        scored = _score_all(opts, folders, fitted, periods, con, client)
        timings["evaluate"] = time.perf_counter() - t0
        entries = _entries(opts, scored, fitted)
        write_leaderboard(entries, stage, force=True, title="roadsurface benchmark")
        timings["total"] = time.perf_counter() - t_start
        doc = to_jsonable({
            "command": opts.command,
            "config": {"catalogs": list(opts.catalogs), "runs": {k: str(v) for k, v in opts.runs.items()},
                       "models": list(opts.models), "seeds": list(opts.seeds), "normalisation": opts.normalisation,
                       "thesis_normalisation": list(opts.thesis_normalisation), "window": opts.window,
                       "val_fraction": opts.val_fraction, "split_seed": 0, "quick": opts.quick,
                       "latency_sample": opts.latency_sample, "n_boot": opts.n_boot,
                       **({"scheduler": opts.scheduler, "workers": n_workers(client),
                           "task_windows": opts.task_windows} if client is not None else {})},
            "protocol": {
                "selection": "validation runs only (early stopping, Nadaraya-Watson tuning, calibration, "
                             "conformal intervals)",
                "test_runs_first_read": "evaluate stage, after every model was fitted, calibrated and saved "
                                        "(the fit stage reads only the runs of splits train, val and trainval; "
                                        "simulated catalogs are written whole by the simulator first)",
                "test_windows_built_before_evaluation": 0,
            },
            "training": record.get("catalogs", {}),
            "entries": [e.to_dict() for e in entries],
            "paired_differences": _paired(opts, scored, entries),
            "machine": machine_info(),
            "timings": timings,
        })
        write_json(stage / BENCHMARK_FILE, doc, force=True)
    return doc
