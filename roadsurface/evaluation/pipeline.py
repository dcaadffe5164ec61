"""Orchestration: ``train``, ``evaluate`` and ``reproduce`` (simulate -> windows -> fit -> score -> report).

``reproduce`` rebuilds the thesis's road-surface experiment (Chapter 5):

1. **catalog** - the thesis catalog (134 train/validation runs of Tables 5.3
   and 5.4, 12 test runs of Table 5.5) or a user's, reduced for ``--quick``;
2. **simulate** - :func:`roadsurface.simulator.simulate_catalog`, or cached
   runs (see *Run cache* below);
3. **windows** - the train/validation split by run (90 / 10, stratified by
   surface, seeded), normalisation fitted on the training runs only
   (z-scores by default, see :data:`DEFAULT_NORMALISATION`; eq. 5.1 as
   printed with ``--normalisation thesis``), 10-sample windows;
4. **train** - the LSTM (preset ``fast`` or ``thesis``) with the validation
   windows; Nadaraya-Watson with the thesis's sigma = 0.505, K = 10
   (``nadaraya_watson``) and one re-tuned on the validation windows
   (``nadaraya_watson_tuned``). Every model is fitted on the training runs'
   windows only and saved under ``DIR/models/<name>/``;
5. **evaluate** - each model on every test query: one batched ``predict``
   over all queries, and each query answered on its own (the thesis's
   per-query time, Section 5.4), all in this one process;
6. **report** - ``DIR/results.json``, ``DIR/predictions.npz``,
   ``DIR/report.md`` and ``DIR/figures/``.

Run cache
---------
Simulated runs are kept under ``CACHE/runs/<key>/`` where ``CACHE`` is
``--cache-dir``, else ``$ROADSURFACE_CACHE_DIR``, else
``$XDG_CACHE_HOME/roadsurface`` (``~/.cache/roadsurface``). ``key`` is the
SHA-256 of the catalog's content (every column of every row, after the seed
offset), :data:`roadsurface.simulator.SIMULATOR_VERSION`, a SHA-256 of the
simulator package's source files and the seed, so a changed catalog,
simulator or seed simulates afresh. A cache folder is used
only when its ``cache.json`` (written last) is present and names the same
key.

Seed
----
One ``seed`` (default 0) drives everything random: it is added to each
catalog row's simulation seed, and seeds the train/validation split and the
LSTM's initialisation. ``seed = 0`` reproduces the shipped catalog exactly.

Timings
-------
``train_seconds`` is the wall time of ``fit`` (for the re-tuned
Nadaraya-Watson the grid search is recorded separately as
``tuning_seconds``). ``mean_predict_seconds`` is the mean wall time of
``model.predict`` on a single window, over every test query (or over
``latency_sample`` queries spread evenly over them, when given);
``mean_predict_seconds_batched`` is one ``predict`` over all test windows
divided by their number; both after one untimed warm-up call of each kind.
Storage is the byte size of the saved model folder - weights or training
set, ``model.json`` and the normaliser - without ``training_run.json``, our
provenance record, which prediction does not need.
"""

from __future__ import annotations

import dataclasses
import gc
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from .._io import OutputExistsError, read_json, write_json
from ..data.catalog import Catalog, Scenario
from ..data.runs import Run, RunSet, read_runs, write_runs
from ..data.windows import NORMALISE_METHODS, Normaliser, WindowSet, make_windows, protocol_datasets
from ..models.persistence import folder_size, load_model, read_model_doc
from .machine import machine_info, usable_cores
from .reference import THESIS_MODELS, load_reference
from .report import write_report
from .results import (
    PREDICTIONS_FILE,
    RESULTS_FILE,
    ModelEvaluation,
    RunInfo,
    build_results,
    save_predictions,
    to_jsonable,
    write_results,
)

CACHE_ENV = "ROADSURFACE_CACHE_DIR"
CACHE_MARKER = "cache.json"
NORMALISER_FILE = "normaliser.json"
TRAINING_RECORD = "training_run.json"
MODELS_DIR = "models"
MODEL_NAMES: tuple[str, ...] = ("lstm", "nadaraya_watson", "nadaraya_watson_tuned")
"""Model keys of ``reproduce``: the LSTM, the thesis's NW (sigma = 0.505, K = 10), NW re-tuned."""

DEFAULT_NORMALISATION = "zscore"
"""Normalisation of ``reproduce`` and ``train`` unless ``--normalisation`` says otherwise.

Eq. 5.1 as printed (``"thesis"``, onto [-1, 0]) is available, but per-channel
z-scores fitted on the training runs classified better with both models on
the full thesis catalog (seed 0, fast preset, 2575 test queries), on two
states of the simulator: LSTM 64.0 % -> 82.6 % and 58.1 % -> 84.6 %,
Nadaraya-Watson (sigma = 0.505, K = 10) 86.3 % -> 87.7 % and 57.4 % -> 62.9 %
(docs/reproduce.md).
"""

THESIS_BANDWIDTH = 0.505
THESIS_NEIGHBORS = 10

QUICK_TRAINVAL_PER_GROUP = 1
"""``--quick`` keeps this many train/validation runs per (surface, maneuver), spread over its speeds."""
QUICK_TRAINVAL_DURATION_S = 8.0
"""``--quick`` cuts every train/validation run to this many seconds (None: the maneuver's own length)."""
QUICK_TEST_PER_SURFACE = 2
"""``--quick`` keeps the this many shortest test runs of each surface (None: all 12)."""
QUICK_EPOCHS = 2
"""``--quick`` trains the LSTM for this many epochs."""
QUICK_HIDDEN_SIZES: tuple[int, ...] = (32, 16)
"""``--quick`` LSTM layers (the thesis's 130-30-125-115 is too slow for a 3-minute smoke run)."""


class PipelineError(RuntimeError):
    """A stage of the pipeline failed (e.g. a test run could not be simulated)."""


# ----------------------------------------------------------------------------- catalog and cache


def apply_seed(catalog: Catalog, seed: int) -> Catalog:
    """The catalog with ``seed`` added to every row's simulation seed (``seed = 0``: unchanged)."""
    if seed == 0:
        return catalog
    return Catalog([dataclasses.replace(s, seed=s.seed + int(seed)) for s in catalog], catalog.name)


def catalog_sha256(catalog: Catalog) -> str:
    """SHA-256 of the catalog's content: every field of every row, in order."""
    rows = [s.to_dict() for s in catalog]
    text = json.dumps(rows, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def simulator_source_sha256() -> str:
    """SHA-256 over the simulator package's files (code and vehicle data), by relative path.

    Part of the run-cache key beside :data:`SIMULATOR_VERSION`, so that a
    changed simulator never serves runs cached from its earlier code, even if
    its version was not bumped.
    """
    root = Path(__file__).resolve().parent.parent / "simulator"
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".py", ".json", ".tir", ".csv", ".toml")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def run_cache_key(catalog: Catalog, simulator_version: str, seed: int, simulator_source: str = "") -> str:
    """Cache key of the simulated runs of ``catalog`` (first 20 hex digits of a SHA-256).

    Parameters
    ----------
    catalog : Catalog
        Its full content is hashed (:func:`catalog_sha256`).
    simulator_version : str
        :data:`roadsurface.simulator.SIMULATOR_VERSION`.
    seed : int
        The pipeline's seed.
    simulator_source : str
        :func:`simulator_source_sha256` (empty: not part of the key).

    Example
    -------
    >>> cat = Catalog.thesis()
    >>> run_cache_key(cat, "1", 0) == run_cache_key(cat, "1", 0) != run_cache_key(cat, "2", 0)
    True
    """
    doc = {"catalog": catalog_sha256(catalog), "simulator_version": str(simulator_version), "seed": int(seed),
           "simulator_source": simulator_source}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def default_cache_dir() -> Path:
    """``$ROADSURFACE_CACHE_DIR``, else ``$XDG_CACHE_HOME/roadsurface``, else ``~/.cache/roadsurface``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "roadsurface"


def quick_catalog(
    catalog: Catalog,
    per_group: int = QUICK_TRAINVAL_PER_GROUP,
    trainval_duration_s: float | None = QUICK_TRAINVAL_DURATION_S,
    test_per_surface: int | None = QUICK_TEST_PER_SURFACE,
) -> Catalog:
    """The reduced catalog of ``--quick``.

    Train/validation runs: per (surface, maneuver) ``per_group`` runs spread
    evenly over its target speeds (the middle one for 1), each cut to
    ``trainval_duration_s``. Test runs: the ``test_per_surface`` shortest of
    each surface at their full length (their query counts stay the thesis's),
    or all of them for ``None``.
    """
    groups: dict[tuple[str, str], list[Scenario]] = {}
    tests: dict[str, list[Scenario]] = {}
    for s in catalog:
        if s.split == "test":
            tests.setdefault(s.surface, []).append(s)
        else:
            groups.setdefault((s.surface, s.maneuver), []).append(s)
    keep: set[str] = set()
    for rows in tests.values():
        rows = sorted(rows, key=lambda s: (s.queries or 0, s.run_id))
        keep.update(s.run_id for s in (rows if test_per_surface is None else rows[:test_per_surface]))
    for rows in groups.values():
        rows = sorted(rows, key=lambda s: (s.target_speed_kmh or 0.0, s.run_id))
        if len(rows) <= per_group:
            keep.update(s.run_id for s in rows)
            continue
        if per_group == 1:
            idx = np.array([(len(rows) - 1) // 2])
        else:
            idx = np.unique(np.round(np.linspace(0, len(rows) - 1, per_group)).astype(int))
        keep.update(rows[i].run_id for i in idx)
    out = []
    for s in catalog:
        if s.run_id not in keep:
            continue
        if s.split != "test" and trainval_duration_s is not None:
            s = dataclasses.replace(s, duration_s=float(trainval_duration_s), queries=None)
        out.append(s)
    return Catalog(out, f"{catalog.name} (quick)")


@dataclass
class SimulatedRuns:
    """Runs of a catalog, from the simulator or the cache."""

    runs: RunSet
    folder: Path
    key: str
    from_cache: bool
    failures: dict[str, str]
    seconds: float


def _simulator() -> tuple[Callable[..., Any], str]:
    try:
        from ..simulator import SIMULATOR_VERSION, simulate_catalog
    except ImportError as exc:
        raise PipelineError(f"the simulator is not available ({exc})") from None
    return simulate_catalog, str(SIMULATOR_VERSION)


def simulate_cached(
    catalog: Catalog,
    seed: int = 0,
    cache_dir: Path | None = None,
    jobs: int = 1,
    progress: bool = True,
    use_cache: bool = True,
    console: Console | None = None,
) -> SimulatedRuns:
    """Simulate ``catalog`` (seed offset applied by the caller) or reuse its cached runs.

    Raises
    ------
    PipelineError
        When a test run fails to simulate (the comparison with the thesis
        needs all of them) or nothing could be simulated.
    """
    con = console or Console(stderr=True)
    simulate_catalog, version = _simulator()
    source = simulator_source_sha256()
    key = run_cache_key(catalog, version, seed, source)
    root = (cache_dir or default_cache_dir()) / "runs" / key
    marker = root / CACHE_MARKER
    t0 = time.perf_counter()
    if use_cache and marker.exists():
        doc = read_json(marker)
        if doc.get("key") == key:
            con.print(f"[bold]simulate[/]: reusing {doc.get('n_runs')} cached runs in {root}")
            runs = read_runs(root)
            return SimulatedRuns(runs, root, key, True, dict(doc.get("failures") or {}), time.perf_counter() - t0)
    con.print(f"[bold]simulate[/]: {len(catalog)} runs (simulator {version}) -> {root}")
    result = simulate_catalog(catalog, jobs=jobs, progress=progress)
    failures = {str(k): str(v) for k, v in dict(result.failures).items()}
    simulated = list(result.runs)
    test_ids = {s.run_id for s in catalog if s.split == "test"}
    failed_tests = sorted(set(failures) & test_ids)
    if failed_tests:
        raise PipelineError(
            "test run(s) failed to simulate: "
            + "; ".join(f"{rid}: {failures[rid]}" for rid in failed_tests)
        )
    if not simulated:
        raise PipelineError("no run could be simulated")
    if root.exists():  # an older or interrupted simulation under this key: start the folder afresh
        shutil.rmtree(root)
    write_runs(simulated, root)
    write_json(
        marker,
        {
            "key": key,
            "catalog": catalog.name,
            "catalog_sha256": catalog_sha256(catalog),
            "simulator_version": version,
            "simulator_source_sha256": source,
            "seed": int(seed),
            "n_runs": len(simulated),
            "failures": failures,
        },
        force=True,
    )
    return SimulatedRuns(read_runs(root), root, key, False, failures, time.perf_counter() - t0)


# ----------------------------------------------------------------------------- timing and scoring


def _progress(progress: bool, label: str) -> Progress:
    return Progress(
        TextColumn(f"[bold]{label}[/] " + "{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TimeRemainingColumn(), disable=not progress,
    )


def latency_indices(n: int, sample: int | None) -> np.ndarray:
    """Queries whose single-query time is measured: all, or ``sample`` spread evenly.

    Example
    -------
    >>> latency_indices(10, 3).tolist()
    [0, 4, 9]
    """
    if sample is None or sample >= n:
        return np.arange(n)
    if sample < 1:
        raise ValueError(f"latency sample must be >= 1, got {sample}")
    return np.unique(np.round(np.linspace(0, n - 1, sample)).astype(np.int64))


def time_model(
    model: Any, X: np.ndarray, latency_sample: int | None = None, progress: bool = True, label: str = "model"
) -> tuple[np.ndarray, float, np.ndarray, int]:
    """Predict every window once batched and (a sample of) them one at a time.

    Returns
    -------
    y_pred : ndarray of int, shape (n,)
        The batched predictions.
    batch_seconds : float
        Wall time of the one batched ``predict``.
    query_seconds : ndarray of float, shape (n,)
        Wall time of ``predict`` on each window alone; NaN for windows not timed.
    mismatches : int
        Timed windows whose single-query answer differs from the batched one
        (float32 round-off can flip a near-tie between two surfaces).

    Raises
    ------
    PipelineError
        When more than 1 % of the single-query answers differ from the
        batched ones: the two paths would not be the same model.
    """
    # warm-up, not timed: first calls pay one-off costs (lazy weight caches, torch kernel selection)
    model.predict(X[:1])
    model.predict(X[: min(len(X), 256)])
    gc.collect()
    t0 = time.perf_counter()
    y_pred = np.asarray(model.predict(X)).astype(np.int64)
    batch_seconds = time.perf_counter() - t0
    idx = latency_indices(len(X), latency_sample)
    query_seconds = np.full(len(X), np.nan)
    mismatch = 0
    with _progress(progress, f"predict {label}") as bar:
        task = bar.add_task("one query at a time", total=len(idx))
        for i in idx:
            q = X[i : i + 1]
            t = time.perf_counter()
            p = model.predict(q)
            query_seconds[i] = time.perf_counter() - t
            if int(np.asarray(p)[0]) != int(y_pred[i]):
                mismatch += 1
            bar.advance(task)
    if len(idx) and mismatch / len(idx) > 0.01:
        raise PipelineError(f"{label}: {mismatch} of {len(idx)} single-query predictions differ from batched")
    return y_pred, batch_seconds, query_seconds, mismatch


def _proba(model: Any, X: np.ndarray) -> np.ndarray | None:
    if not hasattr(model, "predict_proba"):
        return None
    try:
        p = np.asarray(model.predict_proba(X), dtype=np.float64)
    except (NotImplementedError, AttributeError):
        return None
    return p if p.ndim == 2 and p.shape == (len(X), 3) else None


def evaluate_model(
    model: Any,
    name: str,
    windows: WindowSet,
    *,
    kind: str,
    train_seconds: float | None,
    storage_bytes: int | None,
    latency_sample: int | None = None,
    progress: bool = True,
    hyperparameters: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
    model_dir: str | None = None,
) -> ModelEvaluation:
    """Score ``model`` on every window of ``windows`` and time it (see module docstring)."""
    X = windows.X
    y_pred, batch_s, query_s, mismatches = time_model(model, X, latency_sample, progress, name)
    extra = {**dict(extra or {}), "single_vs_batched_mismatches": mismatches}
    return ModelEvaluation(
        name=name, kind=kind, y_true=windows.surface, y_pred=y_pred, run_ids=windows.run_ids,
        query_seconds=query_s, batch_predict_seconds=batch_s, train_seconds=train_seconds,
        storage_bytes=storage_bytes, proba=_proba(model, X), times=windows.times,
        hyperparameters=dict(hyperparameters or {}), extra=extra, model_dir=model_dir,
    )


def peak_acceleration_g(run: Run) -> float | None:
    """Largest horizontal acceleration of ``run``, ``max sqrt(Ax_SM^2 + Ay_SM^2)``, in g.

    It bounds the friction the run called on: a tyre cannot transmit more than
    ``mu`` g, and below that it works much the same on any road. Runs whose
    peak lies under the friction of two surfaces carry little to tell those
    surfaces apart. ``None`` for a run without samples.
    """
    if run.n_samples == 0:
        return None
    a = np.hypot(run.data["Ax_SM"].to_numpy(dtype=float), run.data["Ay_SM"].to_numpy(dtype=float))
    return float(np.nanmax(a)) if np.isfinite(a).any() else None


def ordered_run_infos(runs: Sequence[Run]) -> list[RunInfo]:
    """Run descriptions in Table 5.5 order for the thesis's test runs, the others after (as given)."""
    ref = load_reference()
    infos = [RunInfo(r.run_id, r.meta.surface, r.meta.maneuver, r.meta.target_speed_kmh, peak_acceleration_g(r))
             for r in runs]

    def rank(i: int) -> tuple[int, int]:
        m = ref.match(infos[i].surface, infos[i].maneuver, infos[i].target_speed_kmh)
        return (m.index if m else len(ref.runs) + 1, i)

    return [infos[i] for i in sorted(range(len(infos)), key=rank)]


def training_coverage(runs: Sequence[Run]) -> dict[str, Any]:
    """What the training runs cover, per maneuver: surfaces and target-speed ranges (km/h).

    ``{maneuver: {"surfaces": [...], "speed_kmh": [lo, hi] | None,
    "by_surface": {surface: [lo, hi] | None}}}``; the report's closing note
    uses it to say whether a test run's maneuver, or its speed on its surface,
    was ever trained.
    """
    speeds: dict[str, dict[str, list[float]]] = {}
    for r in runs:
        by = speeds.setdefault(r.meta.maneuver or "unknown", {})
        lst = by.setdefault(r.meta.surface or "unknown", [])
        if r.meta.target_speed_kmh is not None:
            lst.append(float(r.meta.target_speed_kmh))

    def span(v: list[float]) -> list[float] | None:
        return [min(v), max(v)] if v else None

    return {
        m: {
            "surfaces": sorted(by),
            "speed_kmh": span([x for v in by.values() for x in v]),
            "by_surface": {surf: span(v) for surf, v in sorted(by.items())},
        }
        for m, by in sorted(speeds.items())
    }


# ----------------------------------------------------------------------------- model construction


def _nw_class() -> Any:
    try:
        from ..models.nadaraya_watson import NadarayaWatsonClassifier
    except ImportError as exc:
        raise PipelineError(f"the Nadaraya-Watson model is not available ({exc})") from None
    return NadarayaWatsonClassifier


def _lstm_class() -> Any:
    try:
        from ..models.lstm import LSTMClassifier
    except ImportError as exc:
        raise PipelineError(f"the LSTM model is not available ({exc})") from None
    return LSTMClassifier


def _accepts(cls: Any, param: str) -> bool:
    try:
        return param in cls().get_params()
    except TypeError:
        return False


@dataclass
class FittedModel:
    """A fitted model, its wall-clock fit time and what to record about it."""

    name: str
    model: Any
    train_seconds: float
    hyperparameters: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)


def fit_lstm(
    train: WindowSet,
    val: WindowSet,
    normaliser: Normaliser,
    preset: str = "fast",
    seed: int = 0,
    epochs: int | None = None,
    hidden_sizes: Sequence[int] | None = None,
    progress: bool = True,
    name: str = "lstm",
) -> FittedModel:
    """Train the LSTM classifier (Table 5.7) on ``train`` with ``val`` as validation windows."""
    cls = _lstm_class()
    kwargs: dict[str, Any] = {"preset": preset, "random_state": seed, "epochs": epochs}
    if hidden_sizes is not None:
        kwargs["hidden_sizes"] = tuple(int(h) for h in hidden_sizes)
    if _accepts(cls, "normaliser"):
        kwargs["normaliser"] = normaliser
    if _accepts(cls, "verbose"):
        kwargs["verbose"] = progress
    model = cls(**kwargs)
    validation = (val.X, val.surface) if len(val) else None
    t0 = time.perf_counter()
    model.fit(train.X, train.surface, validation_data=validation)
    seconds = time.perf_counter() - t0
    hp = {k: v for k, v in kwargs.items() if k not in ("normaliser", "verbose")}
    extra: dict[str, Any] = {}
    for attr in ("n_epochs_", "best_epoch_", "stopped_early_", "train_seconds_"):
        if hasattr(model, attr):
            v = getattr(model, attr)
            extra[attr.rstrip("_")] = v.item() if hasattr(v, "item") else v
    if getattr(model, "best_score_", None):
        extra["best_validation"] = {k: float(v) for k, v in model.best_score_.items()}
    return FittedModel(name, model, seconds, hp, extra)


def _nw_fit_kwargs(cls: Any, windows: WindowSet) -> dict[str, Any]:
    import inspect

    params = inspect.signature(cls.fit).parameters
    kw: dict[str, Any] = {}
    if "mu" in params:
        kw["mu"] = windows.mu
    if "run_ids" in params:
        kw["run_ids"] = windows.run_ids
    if "times" in params:
        kw["times"] = windows.times
    return kw


def fit_nw(
    train: WindowSet,
    normaliser: Normaliser,
    bandwidth: float = THESIS_BANDWIDTH,
    n_neighbors: int = THESIS_NEIGHBORS,
    name: str = "nadaraya_watson",
    extra: Mapping[str, Any] | None = None,
    backend: str = "auto",
) -> FittedModel:
    """Fit Nadaraya-Watson (Algorithm 4 + eq. 4.9, Table 5.8 lookup) on the training windows.

    ``backend`` is the neighbour search (``roadsurface.models.neighbors``);
    every exact one gives the same predictions.
    """
    cls = _nw_class()
    kwargs: dict[str, Any] = {"bandwidth": float(bandwidth), "n_neighbors": int(n_neighbors),
                              "backend": backend}
    if _accepts(cls, "normaliser"):
        kwargs["normaliser"] = normaliser
    model = cls(**kwargs)
    t0 = time.perf_counter()
    model.fit(train.X, train.surface, **_nw_fit_kwargs(cls, train))
    seconds = time.perf_counter() - t0
    hp = {"bandwidth": float(bandwidth), "n_neighbors": int(n_neighbors)}
    if hasattr(model, "get_params"):
        hp.update({k: v for k, v in model.get_params().items()
                   if k not in ("normaliser",) and isinstance(v, (int, float, str, bool, type(None)))})
    return FittedModel(name, model, seconds, hp, dict(extra or {}))


def tune_nw(
    train: WindowSet,
    val: WindowSet,
    bandwidths: Sequence[float] | None = None,
    ks: Sequence[int] | None = None,
) -> dict[str, Any]:
    """Grid search of sigma and K on the validation windows (the thesis's "trial and error").

    ``None`` grids are those of :func:`roadsurface.models.tuning_nw.tune_nadaraya_watson`
    (21 log-spaced bandwidths 0.05-5 plus 0.505; K in 1-50); K values above the
    number of training windows are dropped.
    """
    try:
        from ..models.tuning_nw import tune_nadaraya_watson
    except ImportError as exc:
        raise PipelineError(f"Nadaraya-Watson tuning is not available ({exc})") from None
    if len(val) == 0:
        raise PipelineError("no validation windows to tune Nadaraya-Watson on")
    if ks is not None:
        ks = [k for k in ks if k <= len(train)] or [len(train)]
    elif len(train) < 50:
        ks = sorted({1, 2, 3, 5, 7, 10, len(train)} & set(range(1, len(train) + 1)))
    t0 = time.perf_counter()
    out = dict(
        tune_nadaraya_watson(
            train.X, train.surface, val.X, val.surface, mu_tr=train.mu,
            bandwidths=None if bandwidths is None else list(bandwidths), ks=None if ks is None else list(ks),
        )
    )
    out["tuning_seconds"] = time.perf_counter() - t0
    return out


def _best(tuning: Mapping[str, Any]) -> tuple[float, int]:
    for bkey, kkey in (("bandwidth", "n_neighbors"), ("best_bandwidth", "best_n_neighbors"), ("sigma", "k")):
        if bkey in tuning and kkey in tuning:
            return float(tuning[bkey]), int(tuning[kkey])
    if "best" in tuning and isinstance(tuning["best"], Mapping):
        return _best(tuning["best"])
    raise PipelineError(f"tuning result has no best bandwidth / n_neighbors: keys {sorted(tuning)}")


def model_storage_bytes(folder: str | Path) -> int:
    """Bytes a saved model needs to predict: its folder without :data:`TRAINING_RECORD`."""
    path = Path(folder)
    record = path / TRAINING_RECORD
    return folder_size(path) - (record.stat().st_size if record.exists() else 0)


def save_fitted(fitted: FittedModel, folder: Path, normaliser: Normaliser, record: Mapping[str, Any], force: bool) -> int:
    """Save the model, its normaliser (if the model did not) and a training record.

    Returns
    -------
    int
        :func:`model_storage_bytes` of the folder.
    """
    fitted.model.save(folder, force=force)
    if not (folder / NORMALISER_FILE).exists():
        normaliser.save(folder / NORMALISER_FILE)
    write_json(folder / TRAINING_RECORD, to_jsonable({
        "name": fitted.name,
        "train_seconds": fitted.train_seconds,
        "hyperparameters": fitted.hyperparameters,
        "extra": fitted.extra,
        **record,
    }), force=True)
    return model_storage_bytes(folder)


def load_saved(folder: str | Path) -> tuple[Any, Normaliser, dict[str, Any], dict[str, Any]]:
    """Load a model folder: (model, normaliser, model.json, training record or {})."""
    path = Path(folder)
    doc = read_model_doc(path)
    model = load_model(path)
    norm = getattr(model, "normaliser", None)
    if not isinstance(norm, Normaliser):
        npath = path / NORMALISER_FILE
        if not npath.exists():
            raise FileNotFoundError(f"{path}: no {NORMALISER_FILE}; the windows' normalisation is unknown")
        norm = Normaliser.load(npath)
    rec_path = path / TRAINING_RECORD
    record = dict(read_json(rec_path)) if rec_path.exists() else {}
    return model, norm, doc, record


# ----------------------------------------------------------------------------- stages


class StageTimer:
    """Wall time of each named stage; a numbered header as it starts, its time as it ends.

    (Stages show their own Rich / tqdm progress bars; a live overall bar
    around them would clash with those, so the overall count is in the header.)
    """

    def __init__(self, console: Console, total: int | None = None) -> None:
        self.console = console
        self.total = total
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str, what: str = "") -> Iterator[None]:
        """Time the enclosed block as stage ``name``."""
        count = f"[{len(self.seconds) + 1}/{self.total}] " if self.total else ""
        self.console.rule(f"{count}[bold]{name}[/] {what}".strip())
        t0 = time.perf_counter()
        yield
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0
        self.console.print(f"[green]{name}[/] done in {self.seconds[name]:.1f} s")


def _check_out_dir(out: Path, force: bool, model_names: Sequence[str]) -> None:
    """Refuse (before any work) to overwrite an earlier run's results or models without ``force``."""
    clash = [out / n for n in (RESULTS_FILE, PREDICTIONS_FILE, "report.md") if (out / n).exists()]
    clash += [out / MODELS_DIR / n for n in model_names if (out / MODELS_DIR / n).exists()]
    if clash and not force:
        raise OutputExistsError(f"{clash[0]} exists (results of an earlier run); pass --force to overwrite")


@dataclass
class ReproduceOptions:
    """Options of :func:`reproduce` (the CLI's flags)."""

    out: Path
    preset: str = "fast"
    quick: bool = False
    catalog: str = "thesis"
    seed: int = 0
    normalisation: str = DEFAULT_NORMALISATION
    window: int = 10
    val_fraction: float = 0.1
    epochs: int | None = None
    hidden_sizes: Sequence[int] | None = None
    latency_sample: int | None = None
    cache_dir: Path | None = None
    use_cache: bool = True
    jobs: int | None = None
    force: bool = False
    progress: bool = True
    tune_bandwidths: Sequence[float] | None = None
    tune_neighbors: Sequence[int] | None = None
    command: str | None = None


def reproduce(opts: ReproduceOptions, console: Console | None = None) -> dict[str, Any]:
    """Run the whole thesis experiment into ``opts.out``; return the results document."""
    con = console or Console(stderr=True)
    t_start = time.perf_counter()
    out = Path(opts.out)
    if opts.preset not in ("fast", "thesis"):
        raise ValueError(f"preset must be 'fast' or 'thesis', got {opts.preset!r}")
    if opts.normalisation not in NORMALISE_METHODS:
        raise ValueError(f"normalisation must be one of {', '.join(NORMALISE_METHODS)}, got {opts.normalisation!r}")
    _check_out_dir(out, opts.force, MODEL_NAMES)
    timer = StageTimer(con, total=8)

    with timer.stage("catalog"):
        catalog = Catalog.load(opts.catalog)
        if opts.quick:
            catalog = quick_catalog(catalog)
        catalog = apply_seed(catalog, opts.seed)
        n_test = sum(1 for s in catalog if s.split == "test")
        if n_test == 0:
            raise ValueError(f"catalog {catalog.name} has no test runs")
        con.print(f"{catalog.name}: {len(catalog)} runs ({len(catalog) - n_test} train/validation, {n_test} test)")

    with timer.stage("simulate"):
        jobs = opts.jobs if opts.jobs is not None else usable_cores()
        sim = simulate_cached(catalog, opts.seed, opts.cache_dir, jobs, opts.progress, opts.use_cache, con)
        if sim.failures:
            con.print(f"[yellow]{len(sim.failures)} training run(s) failed to simulate and are left out[/]")

    with timer.stage("windows", f"(normalisation {opts.normalisation}, window {opts.window})"):
        runs = list(sim.runs)
        data = protocol_datasets(runs, opts.normalisation, opts.window, opts.val_fraction, opts.seed)  # type: ignore[arg-type]
        by_id = {r.run_id: r for r in runs}
        test_runs = [by_id[i] for i in data.test_ids]
        train_runs = [by_id[i] for i in data.train_ids]
        con.print(
            f"train {len(data.train_ids)} runs / {len(data.train)} windows, "
            f"validation {len(data.val_ids)} / {len(data.val)}, test {len(data.test_ids)} / {len(data.test)}"
        )

    record = {
        "train_run_ids": data.train_ids,
        "val_run_ids": data.val_ids,
        "n_train_windows": len(data.train),
        "n_val_windows": len(data.val),
        "normalisation": opts.normalisation,
        "window": opts.window,
        "seed": opts.seed,
        "training_coverage": training_coverage(train_runs),
        "machine": machine_info(),
    }
    models_dir = out / MODELS_DIR
    fitted: list[FittedModel] = []
    with timer.stage("train lstm", f"(preset {opts.preset}{', quick' if opts.quick else ''})"):
        epochs = opts.epochs if opts.epochs is not None else (QUICK_EPOCHS if opts.quick else None)
        fitted.append(fit_lstm(data.train, data.val, data.normaliser, opts.preset, opts.seed, epochs,
                               opts.hidden_sizes or (QUICK_HIDDEN_SIZES if opts.quick else None), opts.progress))
    with timer.stage("fit nadaraya_watson", f"(sigma={THESIS_BANDWIDTH}, K={THESIS_NEIGHBORS})"):
        fitted.append(fit_nw(data.train, data.normaliser))
    with timer.stage("tune nadaraya_watson", "(grid search on the validation windows)"):
        tuning = tune_nw(data.train, data.val, opts.tune_bandwidths, opts.tune_neighbors)
        bw, k = _best(tuning)
        con.print(f"best on validation: sigma={bw:g}, K={k}")
        fitted.append(fit_nw(data.train, data.normaliser, bw, k, "nadaraya_watson_tuned",
                             {"tuning": to_jsonable(tuning), "tuning_seconds": tuning["tuning_seconds"]}))

    evaluations: list[ModelEvaluation] = []
    with timer.stage("evaluate", f"({len(data.test)} test queries, one at a time and batched)"):
        for fm in fitted:
            folder = models_dir / fm.name
            storage = save_fitted(fm, folder, data.normaliser, record, opts.force)
            kind = str(read_model_doc(folder)["kind"])
            evaluations.append(evaluate_model(
                fm.model, fm.name, data.test, kind=kind, train_seconds=fm.train_seconds, storage_bytes=storage,
                latency_sample=opts.latency_sample, progress=opts.progress, hyperparameters=fm.hyperparameters,
                extra=fm.extra, model_dir=str(folder),
            ))
            s = evaluations[-1]
            con.print(f"{fm.name}: accuracy {np.mean(s.y_pred == s.y_true):.4f}")

    with timer.stage("report"):
        config = {
            "command": opts.command,
            "preset": opts.preset,
            "quick": opts.quick,
            "seed": opts.seed,
            "catalog": catalog.name,
            "catalog_sha256": catalog_sha256(catalog),
            "simulator_version": _simulator()[1],
            "simulator_source_sha256": simulator_source_sha256(),
            "run_cache": str(sim.folder),
            "run_cache_key": sim.key,
            "sensor_noise": next((r.meta.extra.get("sensor_noise") for r in runs if "sensor_noise" in r.meta.extra), None),
            "runs_from_cache": sim.from_cache,
            "normalisation": opts.normalisation,
            "window": opts.window,
            "val_fraction": opts.val_fraction,
            "n_train_runs": len(data.train_ids),
            "n_val_runs": len(data.val_ids),
            "n_test_runs": len(data.test_ids),
            "n_train_windows": len(data.train),
            "n_val_windows": len(data.val),
            "n_test_windows": len(data.test),
            "latency_sample": opts.latency_sample,
            "training_coverage": record["training_coverage"],
            "thesis_models": list(THESIS_MODELS),
        }
        timings = dict(timer.seconds)
        timings["total"] = time.perf_counter() - t_start
        doc = build_results(evaluations, ordered_run_infos(test_runs), machine_info(), config,
                            failures=sim.failures, timings=timings)
        write_results(out / RESULTS_FILE, doc, force=opts.force)
        save_predictions(out / PREDICTIONS_FILE, evaluations, force=opts.force)
        write_report(out, doc, {r.run_id: r for r in test_runs}, force=opts.force, progress=opts.progress)
    # the report stage's own time is known only now: record it and the final total
    doc["timings"] = {**doc["timings"], "report": timer.seconds["report"], "total": time.perf_counter() - t_start}
    write_results(out / RESULTS_FILE, doc, force=True)
    return doc


# ----------------------------------------------------------------------------- train / evaluate


def train(
    model: str,
    runs_dir: str | Path,
    out: str | Path,
    *,
    preset: str = "fast",
    epochs: int | None = None,
    seed: int = 0,
    normalisation: str = DEFAULT_NORMALISATION,
    window: int = 10,
    val_fraction: float = 0.1,
    bandwidth: float = THESIS_BANDWIDTH,
    n_neighbors: int = THESIS_NEIGHBORS,
    tune: bool = False,
    hidden_sizes: Sequence[int] | None = None,
    backend: str = "auto",
    force: bool = False,
    progress: bool = True,
    console: Console | None = None,
) -> dict[str, Any]:
    """Train ``model`` (``"lstm"`` or ``"nw"``) on the non-test runs of ``runs_dir``; save to ``out``.

    ``backend`` is Nadaraya-Watson's neighbour search (one of
    ``roadsurface.models.neighbors.BACKEND_NAMES``).

    Runs marked ``train`` / ``val`` keep their split; ``trainval`` runs and
    runs without a split are split by run (``val_fraction``); ``test`` runs
    are never used. Returns the training record written beside the model.
    """
    con = console or Console(stderr=True)
    if model not in ("lstm", "nw"):
        raise ValueError(f"model must be 'lstm' or 'nw', got {model!r}")
    if normalisation not in NORMALISE_METHODS:
        raise ValueError(f"normalisation must be one of {', '.join(NORMALISE_METHODS)}, got {normalisation!r}")
    if model == "nw":
        from ..models.neighbors import check_backend_name

        check_backend_name(backend)  # before any run is read
    dest = Path(out)
    if dest.exists() and not force:
        raise OutputExistsError(f"{dest} exists; pass --force to overwrite it")
    runs = [r for r in read_runs(runs_dir) if r.meta.split != "test"]
    if not runs:
        raise ValueError(f"{runs_dir}: holds no training runs (all are split 'test')")
    data = protocol_datasets(runs, normalisation, window, val_fraction, seed)  # type: ignore[arg-type]
    con.print(f"train {len(data.train_ids)} runs / {len(data.train)} windows, validation {len(data.val_ids)} / {len(data.val)}")
    by_id = {r.run_id: r for r in runs}
    record: dict[str, Any] = {
        "runs_dir": str(runs_dir),
        "train_run_ids": data.train_ids,
        "val_run_ids": data.val_ids,
        "n_train_windows": len(data.train),
        "n_val_windows": len(data.val),
        "normalisation": normalisation,
        "window": window,
        "seed": seed,
        "training_coverage": training_coverage([by_id[i] for i in data.train_ids]),
        "machine": machine_info(),
    }
    if model == "lstm":
        fm = fit_lstm(data.train, data.val, data.normaliser, preset, seed, epochs, hidden_sizes, progress)
    else:
        extra: dict[str, Any] = {}
        if tune:
            tuning = tune_nw(data.train, data.val)
            bandwidth, n_neighbors = _best(tuning)
            extra = {"tuning": to_jsonable(tuning), "tuning_seconds": tuning["tuning_seconds"]}
            con.print(f"best on validation: sigma={bandwidth:g}, K={n_neighbors}")
        fm = fit_nw(data.train, data.normaliser, bandwidth, n_neighbors,
                    "nadaraya_watson_tuned" if tune else "nadaraya_watson", extra, backend)
    if dest.exists():
        shutil.rmtree(dest)
    storage = save_fitted(fm, dest, data.normaliser, record, force=True)
    con.print(f"saved {fm.name} to {dest} ({storage} bytes), fit {fm.train_seconds:.2f} s")
    rec = dict(read_json(dest / TRAINING_RECORD))
    rec["storage_bytes"] = storage
    return rec


def evaluate(
    model_dir: str | Path,
    runs_dir: str | Path,
    out: str | Path,
    *,
    split: str | None = "auto",
    name: str | None = None,
    latency_sample: int | None = None,
    force: bool = False,
    progress: bool = True,
    console: Console | None = None,
    command: str | None = None,
    measurement_plots: bool = True,
) -> dict[str, Any]:
    """Evaluate a saved model on runs; write ``results.json``, ``predictions.npz`` and the report.

    ``split="auto"`` evaluates the runs marked ``test`` when there are any,
    else every run; ``None`` every run; another value the runs of that split.
    ``measurement_plots=False`` leaves the Appendix B plots out of the report
    (about a second per run).
    """
    con = console or Console(stderr=True)
    t_start = time.perf_counter()
    dest = Path(out)
    _check_out_dir(dest, force, ())
    model, norm, doc, record = load_saved(model_dir)
    all_runs = list(read_runs(runs_dir))
    if split == "auto":
        chosen = [r for r in all_runs if r.meta.split == "test"] or all_runs
    elif split is None:
        chosen = all_runs
    else:
        chosen = [r for r in all_runs if r.meta.split == split]
    if not chosen:
        raise ValueError(f"{runs_dir}: no runs of split {split!r}")
    window = int(doc.get("window") or record.get("window") or 10)
    windows = make_windows(chosen, norm, window)
    if len(windows) == 0:
        raise ValueError(f"{runs_dir}: the runs are shorter than one {window}-sample window")
    mname = name or record.get("name") or Path(model_dir).name
    storage = model_storage_bytes(model_dir)
    train_s = record.get("train_seconds", (doc.get("training") or {}).get("train_seconds"))
    ev = evaluate_model(
        model, str(mname), windows, kind=str(doc["kind"]), train_seconds=train_s, storage_bytes=storage,
        latency_sample=latency_sample, progress=progress,
        hyperparameters=record.get("hyperparameters") or dict(doc.get("config") or {}),
        extra=record.get("extra") or {}, model_dir=str(model_dir),
    )
    con.print(f"{mname}: accuracy {np.mean(ev.y_pred == ev.y_true):.4f} on {len(windows)} queries")
    config = {
        "command": command,
        "model_dir": str(model_dir),
        "runs_dir": str(runs_dir),
        "split": split,
        "normalisation": norm.method,
        "window": window,
        "n_test_runs": len(chosen),
        "n_test_windows": len(windows),
        "latency_sample": latency_sample,
        "training_coverage": record.get("training_coverage"),
    }
    res = build_results([ev], ordered_run_infos(chosen), machine_info(), config,
                        timings={"total": time.perf_counter() - t_start})
    write_results(dest / RESULTS_FILE, res, force=force)
    save_predictions(dest / PREDICTIONS_FILE, [ev], force=force)
    write_report(dest, res, {r.run_id: r for r in chosen} if measurement_plots else None, force=force,
                 progress=progress)
    return res
