"""``train``: one model from a folder of runs, saved with its normaliser, calibration and training record.

After fitting, the model's probabilities are calibrated on the validation
windows (temperature scaling, :func:`.fitting.calibrate_fitted`) and saved
as ``calibration.json`` in the model folder; with no validation windows
there is no calibration file and the training record says so.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

from rich.console import Console

from .._io import check_output_dir, read_json
from ..data.run_folders import read_runs
from ..data.runs import Run
from ..data.window_stream import (
    DEFAULT_MEMORY_BUDGET_BYTES,
    StreamProtocol,
    StreamRun,
    folder_runs,
    stream_protocol,
)
from ..data.windows import NORMALISE_METHODS, protocol_datasets
from ..evaluation.machine import machine_info
from ..evaluation.scoring import training_coverage
from ..models.persistence import MODEL_FILE
from .fitting import (
    DEFAULT_NORMALISATION,
    THESIS_BANDWIDTH,
    THESIS_NEIGHBORS,
    TRAINING_RECORD,
    FittedModel,
    calibrate_fitted,
    calibrate_from_proba,
    common_sample_period,
    report_calibration,
    save_fitted,
)
from .zoo import FitOptions, family, fit_family, resolve_features

LSTM_PARAM_KEYS: tuple[str, ...] = ("hidden_sizes", "dropout", "l1", "cell_activation", "batch_size", "epochs")
"""LSTM hyper-parameters ``train`` takes from flags or a ``--params`` file (``tune``'s best_params.json)."""


PARAMS_FILE_KEYS: tuple[str, ...] = (*LSTM_PARAM_KEYS, "normalisation", "max_epochs")
"""Keys of a ``--params`` file that ``train`` uses; the study's tally and search space are ignored."""


PARAMS_FILE_INFO_KEYS: tuple[str, ...] = ("val_accuracy", "trial", "study", "storage", "trials", "search_space")


def read_params_file(path: str | Path) -> dict[str, Any]:
    """LSTM training arguments from a JSON file such as ``tune``'s ``best_params.json``.

    ``max_epochs`` (the epochs of a trial Hyperband never pruned) becomes
    ``epochs`` unless the file gives ``epochs``; keys that are neither
    arguments nor the study's record are refused, naming them.
    """
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: must hold a JSON object of LSTM parameters")
    unknown = sorted(set(doc) - set(PARAMS_FILE_KEYS) - set(PARAMS_FILE_INFO_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; expected some of {list(PARAMS_FILE_KEYS)}")
    out = {k: doc[k] for k in PARAMS_FILE_KEYS if doc.get(k) is not None}
    if "max_epochs" in out:
        out.setdefault("epochs", out["max_epochs"])
        del out["max_epochs"]
    return out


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
    lstm_params: Mapping[str, Any] | None = None,
    backend: str = "auto",
    features: str | None = None,
    force: bool = False,
    progress: bool = True,
    console: Console | None = None,
    stream: bool = False,
    memory_budget_bytes: int | None = None,
) -> dict[str, Any]:
    """Train ``model`` (a family of :data:`.zoo.FAMILIES`: ``"lstm"``, ``"nw"``, ``"lightgbm"``, ...) on the non-test runs of ``runs_dir``; save to ``out``.

    ``features``: the feature set (``"raw"``, ``"derived"``, ``"both"``;
    None: the family's default); a set the model does not take is refused
    naming both, before any run is read. Models that predict mu get a
    conformal mu interval calibrated on the validation windows
    (``conformal.npz``).

    ``backend`` is Nadaraya-Watson's neighbour search (one of
    ``roadsurface.models.neighbors.BACKEND_NAMES``); ``lstm_params`` more
    LSTM arguments (:data:`LSTM_PARAM_KEYS`, e.g. from ``tune``).

    The model's probabilities are calibrated on the validation windows
    (``calibration.json``; the record's ``calibration`` entry holds the
    temperature and NLL, ECE and Brier score before and after).

    Runs marked ``train`` / ``val`` keep their split; ``trainval`` runs and
    runs without a split are split by run (``val_fraction``); ``test`` runs
    are never used. ``out`` is checked before any work: an earlier model
    folder is replaced (atomically, once the new model is complete) only with
    ``force``; any other folder, and the run folder itself, never. Returns
    the training record written beside the model.

    ``stream``: read the windows lazily from the run files
    (:mod:`roadsurface.data.window_stream`, docs/streaming.md) with at most
    ``memory_budget_bytes`` of decoded samples resident (default
    :data:`~roadsurface.data.window_stream.DEFAULT_MEMORY_BUDGET_BYTES`);
    for ``lstm`` (same batches as in memory when the runs fit in half the
    budget, else a block shuffle) and ``nw`` (its training matrix built
    chunk by chunk; the same model), raw features only.
    """
    con = console or Console(stderr=True)
    if memory_budget_bytes is not None and not stream:
        raise ValueError("a memory budget applies to --stream training; add --stream")
    if stream:
        _check_stream_options(model, tune, features)
    family(model)  # a ValueError listing the models
    resolve_features("nw_tuned" if (model == "nw" and tune) else model, features)  # before any run is read
    if normalisation not in NORMALISE_METHODS:
        raise ValueError(f"normalisation must be one of {', '.join(NORMALISE_METHODS)}, got {normalisation!r}")
    params = dict(lstm_params or {})
    unknown = sorted(set(params) - set(LSTM_PARAM_KEYS))
    if unknown:
        raise ValueError(f"unknown LSTM parameters {unknown}; expected some of {list(LSTM_PARAM_KEYS)}")
    if params and model != "lstm":
        raise ValueError(f"LSTM parameters {sorted(params)} given for a {model} model")
    if model == "nw":
        from ..models.neighbors import check_backend_name

        check_backend_name(backend)  # before any run is read
    dest = Path(out)
    check_output_dir(dest, force, MODEL_FILE, inputs=(runs_dir,))
    if stream:
        opts = {"preset": preset, "epochs": epochs, "seed": seed, "normalisation": normalisation,
                "window": window, "val_fraction": val_fraction, "bandwidth": bandwidth,
                "n_neighbors": n_neighbors, "hidden_sizes": hidden_sizes, "backend": backend,
                "progress": progress}
        budget = DEFAULT_MEMORY_BUDGET_BYTES if memory_budget_bytes is None else int(memory_budget_bytes)
        return _train_streamed(model, runs_dir, dest, params, budget, opts, force, con)
    runs = [r for r in read_runs(runs_dir) if r.meta.split != "test"]
    if not runs:
        raise ValueError(f"{runs_dir}: holds no training runs (all are split 'test')")
    period = common_sample_period(runs, "training")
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
        "sample_period_s": period,
        "seed": seed,
        "training_coverage": training_coverage([by_id[i] for i in data.train_ids]),
        "machine": machine_info(),
    }
    if epochs is not None:
        params["epochs"] = epochs
    if hidden_sizes is not None:
        params["hidden_sizes"] = hidden_sizes
    family_name = "nw_tuned" if (model == "nw" and tune) else model
    options = FitOptions(seed=seed, features=features, progress=progress, preset=preset,
                         lstm_params=params, bandwidth=bandwidth, n_neighbors=n_neighbors, backend=backend)
    fm = fit_family(family_name, data.train, data.val, data.normaliser, options)
    if family_name == "nw_tuned":
        bw, k = fm.hyperparameters["bandwidth"], fm.hyperparameters["n_neighbors"]
        con.print(f"best on validation: sigma={bw:g}, K={k}")
    report_calibration(calibrate_fitted(fm, data.train, data.val, "train: validation runs"), fm, con)
    storage = save_fitted(fm, dest, data.normaliser, record, force=force, inputs=(runs_dir,))
    rec = dict(read_json(dest / TRAINING_RECORD))
    rec["storage_bytes"] = storage
    return rec


STREAM_MODELS: tuple[str, ...] = ("lstm", "nw")
"""Models ``train --stream`` fits from lazily read windows."""


def _check_stream_options(model: str, tune: bool, features: str | None) -> None:
    """Refuse, before any run is read, what the streaming path does not do."""
    if model not in STREAM_MODELS:
        raise ValueError(f"--stream trains {' and '.join(STREAM_MODELS)}, not {model!r}")
    if tune:
        raise ValueError("--stream does not tune Nadaraya-Watson; train without --tune, or without --stream")
    if features not in (None, "raw"):
        raise ValueError(f"--stream reads the raw channels; --features {features} needs the in-memory path")


def _stream_proba(model: Any, source: Any) -> Any:
    """Surface probabilities (ice, wet, dry) of every window of ``source``, chunk by chunk; None if the model gives none."""
    import numpy as np

    from ..models.calibration import surface_proba

    parts = []
    for X, _ in source.chunks():
        p = surface_proba(model, X)
        if p is None:
            return None
        parts.append(p)
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def _calibrate_streamed(fm: FittedModel, data: StreamProtocol) -> Any:
    """:func:`.fitting.calibrate_fitted` on the validation source (probabilities computed chunk by chunk)."""
    from ..models.calibration import class_prior

    val = data.val
    proba = _stream_proba(fm.model, val) if len(val) else None
    return calibrate_from_proba(fm, proba, val.labels, val.window_run_ids(), class_prior(data.train.labels),
                                "train: validation runs")


def _fit_streamed(model: str, data: StreamProtocol, params: dict[str, Any], opts: Mapping[str, Any]) -> FittedModel:
    """The LSTM (``fit_stream``) or Nadaraya-Watson (``fit_stream``) of ``data``, as :func:`.zoo.fit_family` records it."""
    from ..models.conformal import fit_conformal_mu

    if model == "lstm":
        from ..models.neural import LSTMClassifier

        p = dict(params)
        kwargs: dict[str, Any] = {"preset": opts["preset"], "random_state": opts["seed"],
                                  "epochs": p.pop("epochs", opts["epochs"]), **p}
        hidden = kwargs.pop("hidden_sizes", opts["hidden_sizes"])
        if hidden is not None:
            kwargs["hidden_sizes"] = tuple(int(h) for h in hidden)
        clf = LSTMClassifier(normaliser=data.normaliser, verbose=opts["progress"], **kwargs)
        t0 = time.perf_counter()
        clf.fit_stream(data.train, data.val if len(data.val) else None)
        seconds = time.perf_counter() - t0
        extra: dict[str, Any] = {"n_epochs": clf.n_epochs_, "best_epoch": clf.best_epoch_,
                                 "stopped_early": clf.stopped_early_, "train_seconds": clf.train_seconds_}
        if clf.best_score_:
            extra["best_validation"] = {k: float(v) for k, v in clf.best_score_.items()}
        fm = FittedModel("lstm", clf, seconds, {**kwargs, "features": "raw"}, extra)
    else:
        from ..models.neighbors.nadaraya_watson import NadarayaWatsonClassifier

        nw = NadarayaWatsonClassifier(bandwidth=float(opts["bandwidth"]), n_neighbors=int(opts["n_neighbors"]),
                                      backend=opts["backend"])
        t0 = time.perf_counter()
        nw.fit_stream(data.train)
        seconds = time.perf_counter() - t0
        hp = {"bandwidth": float(opts["bandwidth"]), "n_neighbors": int(opts["n_neighbors"])}
        hp.update({k: v for k, v in nw.get_params().items() if isinstance(v, (int, float, str, bool, type(None)))})
        fm = FittedModel("nadaraya_watson", nw, seconds, {**hp, "features": "raw"})
        if len(data.val):
            import numpy as np

            mu_val = np.concatenate([c.mu for c in data.val.labelled_chunks()])
            fm.conformal = fit_conformal_mu(nw.predict_mu_stream(data.val), mu_val)
    fm.extra["streamed"] = {"memory_budget_bytes": data.cache.budget_bytes,
                            "peak_resident_bytes": data.cache.peak_bytes, "slab_decodes": data.cache.decodes}
    return fm


def _train_streamed(
    model: str, runs_dir: str | Path, dest: Path, params: dict[str, Any], budget: int,
    opts: Mapping[str, Any], force: bool, con: Console,
) -> dict[str, Any]:
    """``train`` on windows read lazily from ``runs_dir`` (see :func:`train`)."""
    refs = [r for r in folder_runs(runs_dir) if r.meta.split != "test"]
    if not refs:
        raise ValueError(f"{runs_dir}: holds no training runs (all are split 'test')")
    # the sample period and coverage read only run metadata (``.meta``, ``.run_id``), which a StreamRun has
    as_runs = cast(Sequence[Run], refs)
    period = common_sample_period(as_runs, "training")
    data = stream_protocol(refs, opts["normalisation"], opts["window"], opts["val_fraction"], opts["seed"],
                           memory_budget_bytes=budget, include_test=False)
    con.print(f"train {len(data.train_ids)} runs / {len(data.train)} windows, validation {len(data.val_ids)} / "
              f"{len(data.val)} (streamed, memory budget {budget / 2**20:.0f} MiB)")
    by_id: dict[str, StreamRun] = {r.run_id: r for r in refs}
    record: dict[str, Any] = {
        "runs_dir": str(runs_dir),
        "train_run_ids": data.train_ids,
        "val_run_ids": data.val_ids,
        "n_train_windows": len(data.train),
        "n_val_windows": len(data.val),
        "normalisation": opts["normalisation"],
        "window": opts["window"],
        "sample_period_s": period,
        "seed": opts["seed"],
        "training_coverage": training_coverage(cast(Sequence[Run], [by_id[i] for i in data.train_ids])),
        "machine": machine_info(),
        "streamed": True,
        "memory_budget_bytes": budget,
    }
    fm = _fit_streamed(model, data, params, opts)
    report_calibration(_calibrate_streamed(fm, data), fm, con)
    storage = save_fitted(fm, dest, data.normaliser, record, force=force, inputs=(runs_dir,))
    rec = dict(read_json(dest / TRAINING_RECORD))
    rec["storage_bytes"] = storage
    return rec
