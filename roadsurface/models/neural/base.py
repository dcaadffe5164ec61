"""The LSTM estimators' shared scikit-learn base: parameters, checks, ``fit``, inference dispatch.

Subclasses (:mod:`.estimators`) supply the task: targets, loss, metrics, the
"better validation score" rule and the extras they save. Training runs in
:func:`.training.train_network`, inference in :func:`.inference.forward`,
saving and loading in :mod:`.saving`. Inputs are checked by
:func:`.inputs.as_windows` (windows ``(n, W, C)``; 2-D ``(n, d)`` is ``n``
windows of one step).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np
import torch
from sklearn.base import BaseEstimator
from sklearn.exceptions import NotFittedError

from ...data.channels import CHANNEL_NAMES
from ..persistence import save_model
from . import saving
from .inference import InferenceCache, forward
from .inputs import as_windows, require_y
from .network import LSTMNetwork, check_activation
from .presets import TrainingPreset, resolve_preset
from .spec import LSTMSpec, network_spec
from .training import EpochCallback, TrainingRecord, torch_threads, train_network

__all__ = ["LSTMBase"]


class LSTMBase(BaseEstimator, ABC):
    """Shared training loop, inference and persistence of the LSTM estimators."""

    _config_excluded: tuple[str, ...] = ("normaliser",)
    """Parameters saved outside ``model.json``'s config (the normaliser is its own file)."""

    _n_outputs_default = 1
    _monitor_name = "val_loss"
    _task = "regression"

    # fitted state (set by fit or on load)
    network_: LSTMNetwork
    n_features_in_: int
    window_: int
    feature_names_in_: np.ndarray
    train_seconds_: float
    history_: dict[str, list[float]]
    n_epochs_: int
    best_epoch_: int
    best_score_: dict[str, float]
    stopped_early_: bool
    training_: dict[str, Any]
    _inference_cache: InferenceCache

    def __init__(
        self,
        hidden_sizes: Sequence[int] = (130, 30, 125, 115),
        cell_activation: str = "relu",
        dropout: float = 0.5,
        l1: float = 1e-4,
        preset: str = "fast",
        epochs: int | None = None,
        batch_size: int | None = None,
        learning_rate: float | None = None,
        patience: int | None = -1,
        validation_fraction: float = 0.1,
        checkpoint_dir: str | None = None,
        feature_names: Sequence[str] | None = None,
        normaliser: Any = None,
        random_state: int = 0,
        num_threads: int | None = 1,
        verbose: bool = False,
    ) -> None:
        self.hidden_sizes = hidden_sizes
        self.cell_activation = cell_activation
        self.dropout = dropout
        self.l1 = l1
        self.preset = preset
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.patience = patience
        self.validation_fraction = validation_fraction
        self.checkpoint_dir = checkpoint_dir
        self.feature_names = feature_names
        self.normaliser = normaliser
        self.random_state = random_state
        self.num_threads = num_threads
        self.verbose = verbose

    # ---- subclass hooks
    @abstractmethod
    def _prepare_targets(self, y: Any, n: int, fitting: bool) -> torch.Tensor: ...

    @abstractmethod
    def _loss(self, out: torch.Tensor, target: torch.Tensor) -> torch.Tensor: ...

    @abstractmethod
    def _metrics(self, out: torch.Tensor, target: torch.Tensor) -> dict[str, float]: ...

    @abstractmethod
    def _is_better(self, new: dict[str, float], best: dict[str, float] | None) -> bool: ...

    @abstractmethod
    def _history_keys(self) -> list[str]: ...

    def _n_outputs(self) -> int:
        return self._n_outputs_default

    def _n_outputs_from_doc(self, doc: dict[str, Any]) -> int:
        return self._n_outputs_default

    def _extra_doc(self) -> dict[str, Any]:
        return {}

    def _restore_extra(self, doc: dict[str, Any]) -> None:
        return None

    def _spec_extra(self) -> dict[str, Any]:
        return {}

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags

    # ---- validation
    def resolved_training(self) -> TrainingPreset:
        """The preset with ``epochs``/``batch_size``/``learning_rate``/``patience`` overrides applied."""
        return resolve_preset(self.preset, self.epochs, self.batch_size, self.learning_rate, self.patience)

    def _check_params(self) -> tuple[int, ...]:
        sizes = tuple(int(h) for h in self.hidden_sizes)
        if not sizes or min(sizes) < 1:
            raise ValueError(f"hidden_sizes must be one or more positive ints, got {self.hidden_sizes!r}")
        check_activation(self.cell_activation)
        if not 0.0 <= float(self.dropout) < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if float(self.l1) < 0:
            raise ValueError(f"l1 must be >= 0, got {self.l1}")
        if not 0.0 < float(self.validation_fraction) < 1.0:
            raise ValueError(f"validation_fraction must be in (0, 1), got {self.validation_fraction}")
        return sizes

    def _feature_names_for(self, n_features: int) -> list[str]:
        if self.feature_names is None:
            if n_features == len(CHANNEL_NAMES):
                return list(CHANNEL_NAMES)
            return [f"x{k}" for k in range(n_features)]
        names = [str(s) for s in self.feature_names]
        if len(names) != n_features:
            raise ValueError(f"feature_names has {len(names)} names but X has {n_features} channels")
        return names

    def _check_X(self, X: Any) -> np.ndarray:
        self._check_fitted()
        arr = as_windows(X)
        fitted = f"the model was fitted on windows of shape ({self.window_}, {self.n_features_in_}) (W, C)"
        if arr.shape[2] != self.n_features_in_:
            raise ValueError(f"X has {arr.shape[2]} features, but {type(self).__name__} is expecting "
                             f"{self.n_features_in_} features as input: X windows have shape {arr.shape[1:]} "
                             f"(W, C); {fitted}")
        if arr.shape[1] != self.window_:
            raise ValueError(f"X windows have shape {arr.shape[1:]} (W, C; 2-D X is windows of 1 step); {fitted}")
        return arr

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "network_")

    def _check_fitted(self) -> None:
        if not hasattr(self, "network_"):
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet; call fit first")

    # ---- training
    def fit(
        self,
        X: Any,
        y: Any,
        validation_data: tuple[Any, Any] | None = None,
        epoch_callback: EpochCallback | None = None,
    ) -> Self:
        """Train on windows ``X`` (n, W, C) and targets ``y``.

        Parameters
        ----------
        X : array_like, shape (n, W, C) or (n, d)
            Normalised windows (float32); 2-D ``X`` is ``n`` windows of one
            time step, ``X[:, None, :]``.
        y : array_like, shape (n,)
            Targets.
        validation_data : (X_val, y_val), optional
            Windows scored after every epoch (early stopping and checkpoints
            use them). Without it and with a preset that stops early,
            ``validation_fraction`` of the windows is held out at random.
        epoch_callback : callable, optional
            ``callback(epoch, history)`` after every epoch; returning True
            stops training (an exception raised in it propagates, which is how
            :mod:`roadsurface.models.hyperband` prunes a trial).

        Returns
        -------
        self
        """
        sizes = self._check_params()
        train = self.resolved_training()
        Xa = as_windows(X)
        n, window, n_feat = Xa.shape
        feature_names = self._feature_names_for(n_feat)
        require_y(y, type(self).__name__)
        yt = self._prepare_targets(y, n, fitting=True)
        if validation_data is not None:
            Xv = as_windows(validation_data[0], "validation X")
            if Xv.shape[1:] != (window, n_feat):
                raise ValueError(f"validation windows have shape {Xv.shape[1:]}, training {(window, n_feat)}")
            yv = self._prepare_targets(validation_data[1], len(Xv), fitting=False)
            Xtr, ytr = torch.from_numpy(Xa), yt
            Xval: torch.Tensor | None = torch.from_numpy(Xv)
        elif train.patience is not None:
            rng = np.random.default_rng(self.random_state)
            perm = rng.permutation(n)
            n_val = max(1, int(round(n * float(self.validation_fraction))))
            if n_val >= n:
                raise ValueError(f"X has {n} sample(s): too few to hold out validation_fraction="
                                 f"{self.validation_fraction} of them for early stopping; pass "
                                 "validation_data or patience=None")
            vi, ti = np.sort(perm[:n_val]), np.sort(perm[n_val:])
            Xtr, ytr = torch.from_numpy(Xa[ti]), yt[torch.from_numpy(ti)]
            Xval, yv = torch.from_numpy(Xa[vi]), yt[torch.from_numpy(vi)]
        else:
            Xtr, ytr, Xval, yv = torch.from_numpy(Xa), yt, None, yt[:0]

        with torch_threads(self.num_threads), torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.random_state))
            net = LSTMNetwork(n_feat, sizes, self._n_outputs(), self.cell_activation, float(self.dropout))
            record = train_network(
                net, train, Xtr, ytr, Xval, yv, loss_fn=self._loss, metrics_fn=self._metrics,
                is_better=self._is_better, history_keys=self._history_keys(), l1=float(self.l1),
                seed=int(self.random_state), checkpoint_dir=self.checkpoint_dir,
                epoch_callback=epoch_callback, verbose=self.verbose,
                desc=f"{type(self).__name__} ({self.preset})",
            )
        return self._fitted(net, record, n_feat, window, feature_names)

    def _fitted(self, net: Any, record: TrainingRecord, n_feat: int, window: int, feature_names: Any) -> Any:
        """Store the fitted state (``network_``, ``n_features_in_``, ``window_``, ``feature_names_in_``); ``self``."""
        self._set_record(record)
        self.network_ = net.eval()
        self.n_features_in_ = n_feat
        self.window_ = window
        self.feature_names_in_ = np.array(feature_names)
        self._inference_cache = InferenceCache()
        return self

    def _set_record(self, record: TrainingRecord) -> None:
        self.train_seconds_ = record.train_seconds
        self.history_ = record.history
        self.n_epochs_ = record.n_epochs
        self.best_epoch_ = record.best_epoch
        self.best_score_ = record.best_score
        self.stopped_early_ = record.stopped_early
        self.training_ = record.training

    # ---- inference
    def _forward(self, X: Any) -> np.ndarray:
        """Dense-layer pre-activation of windows ``X`` (see :mod:`.inference` for the backends)."""
        arr = self._check_X(X)
        return forward(self.network_, arr, self._inference_cache, self.lstm_spec, self.num_threads)

    def lstm_spec(self) -> LSTMSpec:
        """The fitted network as plain arrays and sizes (what :mod:`roadsurface.models.onnx_export` reads)."""
        self._check_fitted()
        return network_spec(
            self.network_, name=type(self).__name__, task=self._task, window=int(self.window_),
            n_features=int(self.n_features_in_), channels=tuple(str(s) for s in self.feature_names_in_),
            **self._spec_extra(),
        )

    def export_onnx(self, path: str | Path, force: bool = False) -> Path:
        """Write the fitted network as an ONNX model (see :mod:`roadsurface.models.onnx_export`)."""
        from ..onnx_export import export_onnx

        return export_onnx(self, path, force=force)

    # ---- persistence (see .saving)
    def save(self, folder: str | Path, force: bool = False) -> int:
        """Save into ``folder`` (JSON + safetensors); return its size in bytes.

        Refuses to overwrite an existing folder unless ``force``.
        """
        self._check_fitted()
        return save_model(self, folder, force=force)

    def _model_doc(self) -> dict[str, Any]:
        return saving.model_doc(self)

    def _save_arrays(self, folder: Path) -> None:
        saving.save_arrays(self, folder)

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> Self:
        return saving.from_saved(cls, folder, doc)
