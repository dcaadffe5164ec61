"""``train``: one model from a folder of runs, saved with its normaliser, calibration and training record.

After fitting, the model's probabilities are calibrated on the validation
windows (temperature scaling, :func:`.fitting.calibrate_fitted`) and saved
as ``calibration.json`` in the model folder; with no validation windows
there is no calibration file and the training record says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console

from .._io import check_output_dir, read_json
from ..data.run_folders import read_runs
from ..data.windows import NORMALISE_METHODS, protocol_datasets
from ..evaluation.machine import machine_info
from ..evaluation.scoring import training_coverage
from ..models.persistence import MODEL_FILE
from .fitting import (
    DEFAULT_NORMALISATION,
    THESIS_BANDWIDTH,
    THESIS_NEIGHBORS,
    TRAINING_RECORD,
    calibrate_fitted,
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
    """
    con = console or Console(stderr=True)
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
