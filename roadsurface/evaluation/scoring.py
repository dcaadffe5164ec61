"""Scoring a fitted model on windows: batched and single-query predictions, timings, run order.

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

On a Dask cluster
-----------------
:func:`cluster_predictions` computes a model's :class:`Predictions` as
tasks, one per shard of consecutive whole runs (:func:`shard_runs`, about
:data:`TASK_WINDOWS` windows each). Every task (:func:`score_shard`) loads
the saved model itself from the model folder with the one secure loader
(:func:`roadsurface.models.bundle.load_bundle`: JSON / safetensors / npz),
reads its runs from the run folder by run id (:func:`read_run_shard`), cuts
and normalises their windows with the model's own normaliser, and returns
the raw predictions with the windows' run ids, labels and a checksum
(:func:`windows_digest`). The model folder and the run folder must be at a
path every worker reaches (a shared file system; with ``local:N``, this
machine's). The client checks that each shard scored exactly its own
windows and joins the shards in run order; calibration, conformal
intervals, single-query timing and metrics stay with the caller
(:func:`evaluate_model` with ``predictions=``). The task functions live
here, not in :mod:`roadsurface.workflows`, so that a worker imports little.
"""

from __future__ import annotations

import gc
import hashlib
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from .._cluster import run_tasks
from ..data.manifest import read_manifest
from ..data.run_folders import read_runs
from ..data.runs import Run, read_run
from ..data.windows import WindowSet, make_windows
from ..models.bundle import load_bundle
from ..models.calibration import Calibration, surface_proba
from ..models.conformal import ConformalMu
from .metrics import NO_ESTIMATE
from .reference import load_reference
from .results import (
    ModelEvaluation,
    RunInfo,
)

if TYPE_CHECKING:
    from distributed import Client


class PipelineError(RuntimeError):
    """A stage of the pipeline failed (e.g. a test run could not be simulated)."""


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


def predictor(model: Any) -> Callable[[np.ndarray], Any]:
    """``model.predict``, asked to mark queries without an estimate as :data:`NO_ESTIMATE`.

    Nadaraya-Watson with a finite kernel (Algorithm 3) can have no training
    point near a query; its ``predict`` then returns a label of ``classes_``
    unless told ``no_estimate=-1``, and the evaluation must count those
    queries as "none", not as a surface.
    """
    import inspect

    try:
        params = inspect.signature(model.predict).parameters
    except (TypeError, ValueError):
        return model.predict  # type: ignore[no-any-return]
    if "no_estimate" in params:
        return partial(model.predict, no_estimate=NO_ESTIMATE)
    return model.predict  # type: ignore[no-any-return]


PREDICT_CHUNK = 8192
"""Windows per ``predict`` call when scoring a large set: memory stays bounded (a neighbour search's
distance block, a network's activations) whatever the number of test windows."""


def in_chunks(fn: Callable[[np.ndarray], Any], X: np.ndarray, size: int = PREDICT_CHUNK) -> np.ndarray:
    """``fn(X)`` computed on consecutive chunks of at most ``size`` windows, concatenated.

    Example
    -------
    >>> in_chunks(lambda x: x.sum(axis=1), np.ones((5, 2)), size=2).tolist()
    [2.0, 2.0, 2.0, 2.0, 2.0]
    """
    if len(X) <= size:
        return np.asarray(fn(X))
    return np.concatenate([np.asarray(fn(X[i:i + size])) for i in range(0, len(X), size)])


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
    y_pred, batch_seconds = batched_predict(model, X)
    query_seconds, mismatch = time_queries(model, X, y_pred, latency_sample, progress, label, warm_up=False)
    return y_pred, batch_seconds, query_seconds, mismatch


def batched_predict(model: Any, X: np.ndarray) -> tuple[np.ndarray, float]:
    """The model's labels for every window (:func:`in_chunks`) and the wall time of that call alone.

    Two untimed warm-up calls come first (one window, then up to 256): first
    calls pay one-off costs (lazy weight caches, torch kernel selection).
    """
    predict = predictor(model)
    predict(X[:1])
    predict(X[: min(len(X), 256)])
    gc.collect()
    t0 = time.perf_counter()
    y_pred = in_chunks(predict, X).astype(np.int64)
    return y_pred, time.perf_counter() - t0


def time_queries(
    model: Any, X: np.ndarray, y_pred: np.ndarray, latency_sample: int | None = None, progress: bool = True,
    label: str = "model", warm_up: bool = True,
) -> tuple[np.ndarray, int]:
    """Time ``predict`` on (a sample of) the windows one at a time; compare with the batched ``y_pred``.

    Returns ``(query_seconds, mismatches)`` as :func:`time_model` does; raises
    :class:`PipelineError` when more than 1 % of the timed answers differ.
    ``warm_up``: one untimed call first (when the model has not predicted in
    this process yet, e.g. its batched predictions came from a cluster).
    """
    predict = predictor(model)
    if warm_up:
        predict(X[:1])
    idx = latency_indices(len(X), latency_sample)
    query_seconds = np.full(len(X), np.nan)
    mismatch = 0
    with _progress(progress, f"predict {label}") as bar:
        task = bar.add_task("one query at a time", total=len(idx))
        for i in idx:
            q = X[i : i + 1]
            t = time.perf_counter()
            p = predict(q)
            query_seconds[i] = time.perf_counter() - t
            if int(np.asarray(p)[0]) != int(y_pred[i]):
                mismatch += 1
            bar.advance(task)
    if len(idx) and mismatch / len(idx) > 0.01:
        raise PipelineError(f"{label}: {mismatch} of {len(idx)} single-query predictions differ from batched")
    return query_seconds, mismatch


@dataclass(frozen=True)
class Predictions:
    """A model's raw outputs on a set of windows, computed elsewhere (e.g. by cluster tasks, one per shard of runs).

    ``proba``: surface probabilities (columns ice, wet, dry) before any
    calibration; ``mu_pred``: the model's mu, None for a model that predicts
    none; ``batch_seconds``: wall time of the batched ``predict`` calls alone
    (summed over shards: the time one process would have spent).
    """

    y_pred: np.ndarray
    proba: np.ndarray | None
    mu_pred: np.ndarray | None
    batch_seconds: float

    def __len__(self) -> int:
        return len(self.y_pred)


def predict_windows(model: Any, X: np.ndarray) -> Predictions:
    """Everything :func:`evaluate_model` asks ``model`` for on ``X``, computed as it does, untimed per query.

    The labels come from :func:`batched_predict`, the probabilities and mu
    from :func:`in_chunks` as in :func:`evaluate_model`; calibration and
    conformal intervals are left to the caller (they act on the whole set).
    """
    y_pred, batch_s = batched_predict(model, X)
    proba = None if surface_proba(model, X[:1]) is None else in_chunks(partial(surface_proba, model), X)
    return Predictions(y_pred, proba, predict_mu(model, X), batch_s)


def concat_predictions(parts: Sequence[Predictions]) -> Predictions:
    """Shards' :class:`Predictions` joined in order (batch seconds summed).

    Raises
    ------
    ValueError
        When the shards disagree on whether the model gives probabilities or mu.
    """
    if not parts:
        raise ValueError("no predictions to join")

    def join(arrays: list[np.ndarray | None], what: str) -> np.ndarray | None:
        given = [a is not None for a in arrays]
        if all(given):
            return np.concatenate([np.asarray(a) for a in arrays])
        if any(given):
            raise ValueError(f"{what}: given by {sum(given)} of {len(arrays)} shards; the shards ran different models")
        return None

    return Predictions(
        np.concatenate([p.y_pred for p in parts]).astype(np.int64),
        join([p.proba for p in parts], "probabilities"),
        join([p.mu_pred for p in parts], "mu predictions"),
        float(sum(p.batch_seconds for p in parts)),
    )


_proba = surface_proba
"""Probabilities with columns ice, wet, dry (:func:`roadsurface.models.calibration.surface_proba`)."""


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
    calibration: Calibration | None = None,
    conformal: ConformalMu | None = None,
    predictions: Predictions | None = None,
) -> ModelEvaluation:
    """Score ``model`` on every window of ``windows`` and time it (see module docstring).

    ``calibration`` (the model folder's ``calibration.json``, loaded by the
    caller: scoring reads no files) is applied to the model's probabilities;
    both the raw and the calibrated ones are kept (``results.json``'s
    ``probability`` section). The predicted labels are the model's own
    (temperature scaling never changes the top surface). A model with
    ``predict_mu`` (fitted with mu) is scored on mu too, with ``conformal``'s
    intervals when given.

    ``predictions``: the model's outputs on ``windows`` already computed
    (:func:`predict_windows` per shard of runs on a cluster, joined by
    :func:`concat_predictions`); then only the single-query timing runs here,
    on this machine, and the batched time is the shards' summed
    ``batch_seconds``. Everything else is computed as without it.
    """
    X = windows.X
    if predictions is None:
        y_pred, batch_s, query_s, mismatches = time_model(model, X, latency_sample, progress, name)
        proba = None if surface_proba(model, X[:1]) is None else in_chunks(partial(surface_proba, model), X)
        mu_pred = predict_mu(model, X)
    else:
        if len(predictions) != len(windows):
            raise ValueError(f"{name}: {len(predictions)} predictions for {len(windows)} windows")
        y_pred, batch_s = predictions.y_pred, predictions.batch_seconds
        proba, mu_pred = predictions.proba, predictions.mu_pred
        query_s, mismatches = time_queries(model, X, y_pred, latency_sample, progress, name)
    extra = {**dict(extra or {}), "single_vs_batched_mismatches": mismatches}
    calibrated = calibration.transform(proba) if calibration is not None and proba is not None else None
    mu_low = mu_high = None
    if mu_pred is not None and conformal is not None:
        mu_low, mu_high = conformal.interval(mu_pred)
    return ModelEvaluation(
        name=name, kind=kind, y_true=windows.surface, y_pred=y_pred, run_ids=windows.run_ids,
        query_seconds=query_s, batch_predict_seconds=batch_s, train_seconds=train_seconds,
        storage_bytes=storage_bytes, proba=proba, times=windows.times,
        hyperparameters=dict(hyperparameters or {}), extra=extra, model_dir=model_dir,
        proba_calibrated=calibrated, calibration=calibration if calibrated is not None else None,
        mu_true=windows.mu if mu_pred is not None else None, mu_pred=mu_pred, mu_low=mu_low, mu_high=mu_high,
    )


def predict_mu(model: Any, X: np.ndarray) -> np.ndarray | None:
    """``model.predict_mu(X)``, or None for a model that predicts no mu (or was fitted without it)."""
    if not hasattr(model, "predict_mu"):
        return None
    try:
        return in_chunks(model.predict_mu, X).astype(np.float64).reshape(-1)
    except (ValueError, AttributeError, RuntimeError):
        return None


TASK_WINDOWS = 32_768
"""Windows per scoring task on a cluster (runs are never split: a shard is whole consecutive runs). Four
predict chunks of :data:`~roadsurface.evaluation.scoring.PREDICT_CHUNK`: a task's memory stays bounded and
its result (labels, 3 probabilities and mu per window, about 40 bytes a window) small."""


def run_windows(run: Run, window: int) -> int:
    """Windows :func:`~roadsurface.data.windows.make_windows` cuts from ``run``: ``N - W + 1``, or 0."""
    return max(0, int(run.n_samples) - int(window) + 1)


def shard_runs(runs: Sequence[Run], window: int, task_windows: int = TASK_WINDOWS) -> list[tuple[str, ...]]:
    """Run ids in consecutive groups of about ``task_windows`` windows (in the order given; runs without a
    window left out, as they give none).

    Example
    -------
    A group is closed once it holds ``task_windows`` windows or more, so a
    run longer than ``task_windows`` is a group of its own.
    """
    if task_windows < 1:
        raise ValueError(f"task_windows must be >= 1, got {task_windows}")
    groups: list[tuple[str, ...]] = []
    current: list[str] = []
    count = 0
    for r in runs:
        n = run_windows(r, window)
        if n == 0:
            continue
        current.append(r.run_id)
        count += n
        if count >= task_windows:
            groups.append(tuple(current))
            current, count = [], 0
    if current:
        groups.append(tuple(current))
    return groups


def read_run_shard(runs_dir: str | Path, run_ids: Sequence[str]) -> list[Run]:
    """The runs ``run_ids`` of a run folder, in that order, opening only their files.

    Through the folder's manifest (each file checked against its recorded
    SHA-256 by :func:`~roadsurface.data.runs.read_run`); a folder without a
    manifest, or a single run file, is read whole and filtered.

    Raises
    ------
    LookupError
        A run id the folder does not hold, naming it and the folder.
    """
    root = Path(runs_dir)
    files = ({str(e["run_id"]): str(e["file"]) for e in read_manifest(root) if e.get("run_id") is not None}
             if root.is_dir() else {})
    if all(i in files for i in run_ids):
        return [read_run(root / files[i]) for i in run_ids]
    by_id = {r.run_id: r for r in read_runs(root)}
    missing = [i for i in run_ids if i not in by_id]
    if missing:
        raise LookupError(f"{root}: holds no run {missing[0]!r} ({len(missing)} of the shard's runs missing)")
    return [by_id[i] for i in run_ids]


def windows_digest(X: Any) -> str:
    """SHA-256 of a window array's bytes (float32, C order): the shard's and the client's windows are the same."""
    return hashlib.sha256(np.ascontiguousarray(X).data).hexdigest()


@dataclass(frozen=True)
class ScoreShard:
    """One scoring task: the saved model at ``model_dir`` on the runs ``run_ids`` of ``runs_dir``."""

    model_dir: str
    runs_dir: str
    run_ids: tuple[str, ...]
    window: int


def score_shard(shard: ScoreShard) -> dict[str, Any]:
    """The task of a cluster evaluation: load the model, read the shard's runs, predict their windows.

    The model folder is loaded by :func:`~roadsurface.models.bundle.load_bundle`
    (JSON / safetensors / npz, checksums checked), its own normaliser cuts the
    windows. Idempotent: it writes nothing.

    Returns
    -------
    dict
        ``run_ids``, ``y_true`` (the windows' labels, for the client's check),
        ``digest`` (:func:`windows_digest`), ``y_pred``, ``proba`` (None
        without probabilities), ``mu_pred`` (None without mu) and
        ``batch_seconds`` (:class:`~roadsurface.evaluation.scoring.Predictions`).
    """
    bundle = load_bundle(shard.model_dir, calibration=False)
    w = make_windows(read_run_shard(shard.runs_dir, shard.run_ids), bundle.normaliser, shard.window)
    p = predict_windows(bundle.model, w.X)
    return {"run_ids": w.run_ids, "y_true": w.surface, "digest": windows_digest(w.X), "y_pred": p.y_pred,
            "proba": p.proba, "mu_pred": p.mu_pred, "batch_seconds": p.batch_seconds}


@dataclass(frozen=True)
class PredictRequest:
    """What :func:`cluster_predictions` computes: ``model_dir``'s predictions on ``windows`` (cut from
    ``runs``, read from ``runs_dir``), named ``label`` in task keys and errors."""

    model_dir: str | Path
    runs_dir: str | Path
    runs: Sequence[Run]
    windows: WindowSet
    label: str


def _key(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.]+", "_", text).strip("_") or "model"


def cluster_predictions(client: Client, requests: Sequence[PredictRequest],
                        task_windows: int = TASK_WINDOWS) -> list[Predictions]:
    """Every request's predictions, computed by :func:`score_shard` tasks on the cluster (all at once).

    Raises
    ------
    ValueError
        When a shard scored other windows than the client's (another run
        folder or model folder at the same path on a worker), naming the
        model and the shard's first run.
    roadsurface._cluster.ClusterError
        When a task fails for good.
    """
    items: list[ScoreShard] = []
    owners: list[int] = []
    for k, req in enumerate(requests):
        for ids in shard_runs(req.runs, req.windows.window, task_windows):
            items.append(ScoreShard(str(req.model_dir), str(req.runs_dir), ids, int(req.windows.window)))
            owners.append(k)
    keys = [f"score-{_key(requests[k].label)}-{_key(item.run_ids[0])}" for k, item in zip(owners, items, strict=True)]
    results = run_tasks(client, score_shard, items, keys=keys)
    out: list[Predictions] = []
    for k, req in enumerate(requests):
        parts = [(item, res) for item, res, o in zip(items, results, owners, strict=True) if o == k]
        start = 0
        for item, res in parts:
            stop = start + len(res["y_pred"])
            mine = req.windows.select(np.arange(start, min(stop, len(req.windows))))
            if (stop > len(req.windows) or not np.array_equal(mine.run_ids, res["run_ids"])
                    or not np.array_equal(mine.surface, res["y_true"]) or windows_digest(mine.X) != res["digest"]):
                raise ValueError(f"{req.label}: the cluster task of runs {item.run_ids[0]}.. scored other windows "
                                 f"than this machine's (do the workers see the same {req.runs_dir} and "
                                 f"{req.model_dir}?)")
            start = stop
        if start != len(req.windows):
            raise ValueError(f"{req.label}: the cluster tasks scored {start} of {len(req.windows)} windows")
        out.append(concat_predictions([Predictions(np.asarray(res["y_pred"]), res["proba"], res["mu_pred"],
                                                   float(res["batch_seconds"])) for _, res in parts]))
    return out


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
    infos = [RunInfo(r.run_id, r.meta.surface, r.meta.maneuver, r.meta.target_speed_kmh, peak_acceleration_g(r),
                     group=str(r.meta.extra["group"]) if r.meta.extra.get("group") else None)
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
