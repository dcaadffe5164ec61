"""Saving and loading the LSTM estimators: ``model.json`` plus ``weights.safetensors`` (no pickle).

The estimators' persistence hooks (``_model_doc``, ``_save_arrays``,
``_from_saved``; see :mod:`roadsurface.models.persistence`) call these
functions. ``model.json`` holds the ``__init__`` config, the input shape and
channel names, the training record and history, the SHA-256 of the weights
and each estimator's extras (classes, or target scaling); loading checks the
LSTM format version, the config, the channels, the checksum and that every
tensor fits the saved architecture, raising :class:`ModelFileError` naming
the file and the problem.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import torch

from ..persistence import ModelFileError, check_channels
from .inference import InferenceCache
from .network import LSTMNetwork

if TYPE_CHECKING:
    from .base import LSTMBase

__all__ = ["LSTM_FORMAT", "NORMALISER_FILE", "WEIGHTS_FILE", "from_saved", "model_doc", "save_arrays"]

LSTM_FORMAT = 1
"""Version of the saved-model layout (``model.json['lstm_format']``)."""

WEIGHTS_FILE = "weights.safetensors"
NORMALISER_FILE = "normaliser.json"

M = TypeVar("M", bound="LSTMBase")


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _config(model: LSTMBase) -> dict[str, Any]:
    params = model.get_params()
    params.pop("normaliser")
    params["hidden_sizes"] = [int(h) for h in model.hidden_sizes]
    if params["feature_names"] is not None:
        params["feature_names"] = [str(s) for s in params["feature_names"]]
    return params


def weights_bytes(model: LSTMBase) -> bytes:
    """The network's state dict as safetensors bytes."""
    from safetensors.torch import save

    state = {k: v.detach().contiguous() for k, v in model.network_.state_dict().items()}
    return save(state)


def model_doc(model: LSTMBase) -> dict[str, Any]:
    """``model.json``'s LSTM entries of a fitted estimator."""
    model._check_fitted()
    return {
        "channels": [str(s) for s in model.feature_names_in_],
        "lstm_format": LSTM_FORMAT,
        "config": _config(model),
        "n_features_in": int(model.n_features_in_),
        "window": int(model.window_),
        "weights": {"file": WEIGHTS_FILE, "sha256": _sha256_bytes(weights_bytes(model))},
        "normaliser": NORMALISER_FILE if model.normaliser is not None else None,
        "training": {
            "train_seconds": float(model.train_seconds_),
            "n_epochs": int(model.n_epochs_),
            "best_epoch": int(model.best_epoch_),
            "best_score": {k: float(v) for k, v in model.best_score_.items()},
            "stopped_early": bool(model.stopped_early_),
            "preset": dict(model.training_),
            "history": {k: [float(x) for x in v] for k, v in model.history_.items()},
        },
        "torch_version": torch.__version__,
        **model._extra_doc(),
    }


def save_arrays(model: LSTMBase, folder: Path) -> None:
    """Write the weights (and the normaliser, if any) into ``folder``."""
    (folder / WEIGHTS_FILE).write_bytes(weights_bytes(model))
    if model.normaliser is not None:
        model.normaliser.save(folder / NORMALISER_FILE)


def from_saved(cls: type[M], folder: Path, doc: dict[str, Any]) -> M:
    """Rebuild a fitted ``cls`` from ``folder`` and its checked ``model.json`` ``doc``."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    where = folder / "model.json"
    if doc.get("lstm_format") != LSTM_FORMAT:
        raise ModelFileError(f"{where}: LSTM format {doc.get('lstm_format')!r}, this software reads {LSTM_FORMAT}")
    for key in ("config", "n_features_in", "window", "weights", "training", "channels"):
        if key not in doc:
            raise ModelFileError(f"{where}: missing {key!r}")
    config = dict(doc["config"])
    known = set(cls().get_params())
    unknown = set(config) - known
    if unknown:
        raise ModelFileError(f"{where}: unknown config keys {sorted(unknown)}")
    try:
        model = cls(**config)
        sizes = model._check_params()
        n_feat = int(doc["n_features_in"])
        expected = model._feature_names_for(n_feat)
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{where}: invalid config ({exc})") from None
    check_channels(doc, expected, where)
    wpath = folder / str(doc["weights"].get("file", WEIGHTS_FILE))
    if not wpath.exists():
        raise ModelFileError(f"{wpath}: weights file missing")
    raw = wpath.read_bytes()
    # format 2 folders are verified file by file by persistence.read_model_doc; only format 1
    # (before model.json's "files") relies on the weights' own checksum
    if "files" not in doc and _sha256_bytes(raw) != doc["weights"].get("sha256"):
        raise ModelFileError(f"{wpath}: checksum does not match model.json (corrupt or replaced file)")
    try:
        state = load(raw)
    except (SafetensorError, ValueError, RuntimeError) as exc:
        raise ModelFileError(f"{wpath}: not a readable safetensors file ({exc})") from None
    with torch.random.fork_rng(devices=[]):
        net = LSTMNetwork(n_feat, sizes, model._n_outputs_from_doc(doc), model.cell_activation,
                          float(model.dropout))
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        msg = str(exc).replace("\n", " ")
        raise ModelFileError(f"{wpath}: weights do not fit the saved architecture ({msg})") from None
    model.network_ = net.eval()
    model.n_features_in_ = n_feat
    model.window_ = int(doc["window"])
    model.feature_names_in_ = np.array(expected)
    tr = doc["training"]
    model.train_seconds_ = float(tr["train_seconds"])
    model.n_epochs_ = int(tr["n_epochs"])
    model.best_epoch_ = int(tr["best_epoch"])
    model.best_score_ = dict(tr["best_score"])
    model.stopped_early_ = bool(tr["stopped_early"])
    model.training_ = dict(tr["preset"])
    model.history_ = {k: list(v) for k, v in tr["history"].items()}
    model._inference_cache = InferenceCache()
    model._restore_extra(doc)
    if doc.get("normaliser"):
        from ...data.windows import Normaliser

        model.normaliser = Normaliser.load(folder / str(doc["normaliser"]))
    return model
