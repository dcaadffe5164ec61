"""The public LSTM estimators: the thesis's road-surface classifier and the pendulum's regressor.

The network is Section 3.4's LSTM (eqs. 3.12-3.17) stacked as in Table 5.7
(130, 30, 125, 115 units; dropout 0.5 between LSTM layers; L1 penalty on the
LSTM kernels; a dense softmax over the classes, categorical cross-entropy,
eqs. 5.2-5.4) or as in Table 3.4 (two 10-unit layers and a linear output, for
the pendulum's friction force). Both are registered with
:mod:`roadsurface.models.persistence` as ``lstm_classifier`` and
``lstm_regressor``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any, Self

import numpy as np
import numpy.typing as npt
import torch
from sklearn.base import ClassifierMixin, RegressorMixin

from ..persistence import labels_from_json, labels_to_json, register_model
from .base import LSTMBase
from .inputs import class_labels
from .network import LSTMNetwork
from .training import BatchStream, EpochCallback, torch_threads, train_network

if TYPE_CHECKING:
    from ...data.window_stream import WindowSource

__all__ = ["LSTMClassifier", "LSTMRegressor"]


@register_model("lstm_classifier")
class LSTMClassifier(ClassifierMixin, LSTMBase):
    """Stacked LSTM road-surface classifier (Sec. 5.2, Table 5.7).

    Parameters
    ----------
    hidden_sizes : sequence of int, default (130, 30, 125, 115)
        Units of each LSTM layer (Table 5.7).
    cell_activation : {"relu", "tanh"}, default "relu"
        Cell activation; ``"relu"`` is the thesis's Keras ``activation="relu"``
        (own cell), ``"tanh"`` the standard fused ``torch.nn.LSTM``.
    dropout : float, default 0.5
        Dropout between consecutive LSTM layers.
    l1 : float, default 1e-4
        L1 factor on the LSTM input kernels (the thesis's "learning rate 1E-4").
    preset : {"fast", "thesis"}, default "fast"
        Training schedule, see :data:`~.presets.PRESETS`.
    epochs, batch_size, learning_rate : optional
        Override the preset's values.
    patience : int or None, default -1
        Early-stopping patience in epochs; -1 keeps the preset's, None disables.
    validation_fraction : float, default 0.1
        Share of windows held out when ``fit`` gets no ``validation_data`` and
        the schedule stops early (random windows; pass run-wise validation
        windows from :func:`roadsurface.data.windows.split_runs` instead).
    checkpoint_dir : str, optional
        Folder receiving ``best.safetensors`` and ``best.json`` at every
        improvement of the validation score (atomic writes).
    feature_names : sequence of str, optional
        Channel names of the last axis of X; default the 15 channels of
        Table 5.1 when C == 15, else ``x0, x1, ...``. Saved and checked on load.
    normaliser : roadsurface.data.windows.Normaliser, optional
        The normalisation the windows went through; saved beside the model
        (``normaliser.json``) and restored on load. Not applied by ``predict``.
    random_state : int, default 0
        Seed of initialisation, dropout and shuffling; the same seed gives the
        same weights on CPU.
    num_threads : int or None, default 1
        Torch intra-op threads in ``fit`` and batched ``predict``; None keeps
        torch's setting. One thread is the default because on a shared,
        loaded machine torch's OpenMP threads spin against each other: a
        training step (batch 256, a (64, 32) network) took 13 ms with 1 thread
        and 840 ms with 2 on the project's 2-core machine under load.
    verbose : bool, default False
        Show a progress bar.

    ``X`` is windows ``(n, W, C)``; 2-D ``(n, d)`` is read as ``n`` windows of
    one time step (``X[:, None, :]``). ``y`` holds any class labels
    scikit-learn classifiers take (the surfaces 0 = ice, 1 = wet, 2 = dry;
    strings; booleans).

    Attributes
    ----------
    network_ : LSTMNetwork
    classes_ : ndarray
        The sorted unique training labels (``[0, 1, 2]`` for the surfaces).
    history_ : dict of lists
        Per epoch ``loss``, ``accuracy``, ``lr``, ``seconds`` and, with validation
        windows, ``val_loss``, ``val_accuracy``.
    train_seconds_ : float
    n_epochs_, best_epoch_ : int
    best_score_ : dict

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(60, 10, 15)).astype("float32")
    >>> y = np.arange(60) % 3
    >>> clf = LSTMClassifier(hidden_sizes=(8,), epochs=2, batch_size=20).fit(X, y)
    >>> clf.predict(X[:2]).shape
    (2,)
    """

    _monitor_name = "val_accuracy"
    _task = "classification"
    classes_: np.ndarray

    # __init__ is LSTMBase's: its defaults are this classifier's (Table 5.7).

    def _n_outputs(self) -> int:
        return len(self.classes_)

    def _n_outputs_from_doc(self, doc: dict[str, Any]) -> int:
        return len(doc["classes"])

    def _prepare_targets(self, y: Any, n: int, fitting: bool) -> torch.Tensor:
        arr = class_labels(y, n)
        if fitting:
            self.classes_ = np.unique(arr)
        bad = ~np.isin(arr, self.classes_)
        if bad.any():
            raise ValueError(f"y has label {arr[bad][0]} outside the classes {self.classes_.tolist()}")
        return torch.from_numpy(np.searchsorted(self.classes_, arr).astype(np.int64))

    def _loss(self, out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.cross_entropy(out, target)

    def _metrics(self, out: torch.Tensor, target: torch.Tensor) -> dict[str, float]:
        return {"accuracy": float((out.argmax(1) == target).float().mean())}

    def _history_keys(self) -> list[str]:
        return ["loss", "accuracy", "lr", "seconds", "val_loss", "val_accuracy"]

    def _is_better(self, new: dict[str, float], best: dict[str, float] | None) -> bool:
        if best is None:
            return True
        return (new["val_accuracy"], -new["val_loss"]) > (best["val_accuracy"], -best["val_loss"])

    def _extra_doc(self) -> dict[str, Any]:
        return {"classes": labels_to_json(self.classes_)}

    def _restore_extra(self, doc: dict[str, Any]) -> None:
        self.classes_ = labels_from_json(list(doc["classes"]))

    def _spec_extra(self) -> dict[str, Any]:
        return {"classes": tuple(str(c) for c in self.classes_)}

    def predict_proba(self, X: Any) -> npt.NDArray[np.float32]:
        """Softmax probabilities (eq. 5.2), shape (n, n_classes), columns in ``classes_`` order."""
        logits = self._forward(X)
        z = logits - logits.max(axis=1, keepdims=True)
        e = np.exp(z)
        return (e / e.sum(axis=1, keepdims=True)).astype(np.float32)

    def predict(self, X: Any) -> np.ndarray:
        """Most probable class label of each window."""
        logits = self._forward(X)
        return self.classes_[np.argmax(logits, axis=1)]

    def fit_stream(
        self,
        source: WindowSource,
        validation: WindowSource | None = None,
        epoch_callback: EpochCallback | None = None,
    ) -> Self:
        """Train on the windows of a :class:`~roadsurface.data.window_stream.WindowSource`, read lazily.

        The loop of :meth:`fit` (:func:`.training.train_network`), with its
        batches gathered from the source's decoded slabs, so memory holds the
        source's budget of samples instead of every window. The labels are
        the source's surfaces. When all runs fit in half the budget, the
        batches are those :meth:`fit` draws on the same windows (same seed:
        the same weights); otherwise a block shuffle (every window once per
        epoch; :meth:`WindowSource.plan`).

        Parameters
        ----------
        source : WindowSource
            Training windows.
        validation : WindowSource, optional
            Validation windows (run-wise, e.g. ``stream_protocol(...).val``),
            scored after every epoch in chunks of 4096. Without it (or with
            none in it) and a preset that stops early, ``validation_fraction``
            of the windows is held out at random, as :meth:`fit` does.
        epoch_callback : callable, optional
            As :meth:`fit`.

        Returns
        -------
        self
        """
        sizes = self._check_params()
        train = self.resolved_training()
        n, window, n_feat = len(source), int(source.window), int(source.n_channels)
        if n == 0:
            raise ValueError("the training source has no windows")
        feature_names = self._feature_names_for(n_feat)
        yt = self._prepare_targets(source.labels, n, fitting=True)
        val_src: WindowSource | None
        if validation is not None and len(validation) > 0:
            if (int(validation.window), int(validation.n_channels)) != (window, n_feat):
                raise ValueError(f"validation windows have shape {(validation.window, validation.n_channels)}, "
                                 f"training {(window, n_feat)}")
            tr_src, ytr, val_src = source, yt, validation
            yv = self._prepare_targets(validation.labels, len(validation), fitting=False)
        elif train.patience is not None:
            perm = np.random.default_rng(self.random_state).permutation(n)
            n_val = max(1, int(round(n * float(self.validation_fraction))))
            if n_val >= n:
                raise ValueError(f"the source has {n} window(s): too few to hold out validation_fraction="
                                 f"{self.validation_fraction} of them for early stopping; pass "
                                 "validation or patience=None")
            vi, ti = np.sort(perm[:n_val]), np.sort(perm[n_val:])
            tr_src, ytr = source.select(ti), yt[torch.from_numpy(ti)]
            val_src, yv = source.select(vi), yt[torch.from_numpy(vi)]
        else:
            tr_src, ytr, val_src, yv = source, yt, None, yt[:0]
        stream = _batch_stream(tr_src, ytr, val_src, yv, train.batch_size)
        empty = torch.zeros((0, window, n_feat))
        with torch_threads(self.num_threads), torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.random_state))
            net = LSTMNetwork(n_feat, sizes, self._n_outputs(), self.cell_activation, float(self.dropout))
            record = train_network(
                net, train, empty, ytr[:0], None, yv[:0], loss_fn=self._loss, metrics_fn=self._metrics,
                is_better=self._is_better, history_keys=self._history_keys(), l1=float(self.l1),
                seed=int(self.random_state), checkpoint_dir=self.checkpoint_dir,
                epoch_callback=epoch_callback, verbose=self.verbose,
                desc=f"{type(self).__name__} ({self.preset}, streamed)", stream=stream,
            )
        return self._fitted(net, record, n_feat, window, feature_names)

    def predict_proba_stream(self, source: WindowSource, chunk: int = 4096) -> npt.NDArray[np.float32]:
        """:meth:`predict_proba` of every window of ``source``, in order, ``chunk`` windows at a time."""
        parts = [self.predict_proba(X) for X, _ in source.chunks(chunk)]
        return np.concatenate(parts) if parts else np.zeros((0, len(self.classes_)), dtype=np.float32)


def _batch_stream(
    train: WindowSource, ytr: torch.Tensor, val: WindowSource | None, yv: torch.Tensor, batch_size: int
) -> BatchStream:
    """The :class:`BatchStream` of a training source (targets ``ytr``) and a validation source."""

    def epoch(permute: Any) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        for X, pos in train.epoch_batches(batch_size, permute):
            yield torch.from_numpy(X), ytr[torch.from_numpy(pos)]

    def validation() -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        assert val is not None
        for X, pos in val.chunks():
            yield torch.from_numpy(X), yv[torch.from_numpy(pos)]

    return BatchStream(len(train), epoch, validation if val is not None else None)


@register_model("lstm_regressor")
class LSTMRegressor(RegressorMixin, LSTMBase):
    """Stacked LSTM regressor with a linear output (Table 3.4; mu estimation).

    Same parameters as :class:`LSTMClassifier`, with Table 3.4's defaults
    (two 10-unit ReLU LSTM layers, no dropout, no L1) and mean squared error.
    Targets are standardised inside (``target_scaling="standard"``: fitted
    mean and standard deviation, undone in ``predict``), which the thesis did
    not state; ``"none"`` trains on the raw targets. ``y`` may be ``(n,)`` or
    ``(n, k)`` (k outputs).

    Parameters
    ----------
    target_scaling : {"standard", "none"}, default "standard"
    (others as :class:`LSTMClassifier`; ``preset`` defaults to ``"thesis"``:
    100 epochs, batch 15 as Sec. 3.5.)

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(40, 10, 3)).astype("float32")
    >>> reg = LSTMRegressor(epochs=2).fit(X, X[:, -1, 0])
    >>> reg.predict(X[:3]).shape
    (3,)
    """

    n_outputs_: int
    y_ndim_: int
    target_mean_: np.ndarray
    target_scale_: np.ndarray

    def __init__(
        self,
        hidden_sizes: Sequence[int] = (10, 10),
        cell_activation: str = "relu",
        dropout: float = 0.0,
        l1: float = 0.0,
        preset: str = "thesis",
        epochs: int | None = None,
        batch_size: int | None = None,
        learning_rate: float | None = None,
        patience: int | None = -1,
        validation_fraction: float = 0.1,
        checkpoint_dir: str | None = None,
        feature_names: Sequence[str] | None = None,
        normaliser: Any = None,
        target_scaling: str = "standard",
        random_state: int = 0,
        num_threads: int | None = 1,
        verbose: bool = False,
    ) -> None:
        super().__init__(
            hidden_sizes=hidden_sizes, cell_activation=cell_activation, dropout=dropout, l1=l1,
            preset=preset, epochs=epochs, batch_size=batch_size, learning_rate=learning_rate,
            patience=patience, validation_fraction=validation_fraction, checkpoint_dir=checkpoint_dir,
            feature_names=feature_names, normaliser=normaliser, random_state=random_state,
            num_threads=num_threads, verbose=verbose,
        )
        self.target_scaling = target_scaling

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    def _n_outputs(self) -> int:
        return int(self.n_outputs_)

    def _n_outputs_from_doc(self, doc: dict[str, Any]) -> int:
        return len(doc["target_mean"])

    def _prepare_targets(self, y: Any, n: int, fitting: bool) -> torch.Tensor:
        arr = np.asarray(y, dtype=np.float64)
        if arr.ndim == 1:
            arr2 = arr[:, None]
        elif arr.ndim == 2:
            arr2 = arr
        else:
            raise ValueError(f"y must have shape (n,) or (n, k), got {arr.shape}")
        if len(arr2) != n:
            raise ValueError(f"y has {len(arr2)} targets but X has {n} windows")
        if not np.all(np.isfinite(arr2)):
            raise ValueError(f"y has a non-finite value (NaN or inf) at index "
                             f"{np.argwhere(~np.isfinite(arr2))[0][0]}")
        if fitting:
            if self.target_scaling not in ("standard", "none"):
                raise ValueError(f"target_scaling must be 'standard' or 'none', got {self.target_scaling!r}")
            self.n_outputs_ = arr2.shape[1]
            self.y_ndim_ = arr.ndim
            if self.target_scaling == "standard":
                self.target_mean_ = arr2.mean(axis=0)
                sd = arr2.std(axis=0)
                self.target_scale_ = np.where(sd > 0, sd, 1.0)
            else:
                self.target_mean_ = np.zeros(arr2.shape[1])
                self.target_scale_ = np.ones(arr2.shape[1])
        elif arr2.shape[1] != self.n_outputs_:
            raise ValueError(f"y has {arr2.shape[1]} outputs, training had {self.n_outputs_}")
        return torch.from_numpy(((arr2 - self.target_mean_) / self.target_scale_).astype(np.float32))

    def _loss(self, out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.mse_loss(out, target)

    def _metrics(self, out: torch.Tensor, target: torch.Tensor) -> dict[str, float]:
        return {}

    def _history_keys(self) -> list[str]:
        return ["loss", "lr", "seconds", "val_loss"]

    def _is_better(self, new: dict[str, float], best: dict[str, float] | None) -> bool:
        return best is None or new["val_loss"] < best["val_loss"]

    def _extra_doc(self) -> dict[str, Any]:
        return {
            "target_mean": [float(v) for v in self.target_mean_],
            "target_scale": [float(v) for v in self.target_scale_],
            "y_ndim": int(self.y_ndim_),
        }

    def _restore_extra(self, doc: dict[str, Any]) -> None:
        self.target_mean_ = np.array(doc["target_mean"], dtype=np.float64)
        self.target_scale_ = np.array(doc["target_scale"], dtype=np.float64)
        self.n_outputs_ = len(self.target_mean_)
        self.y_ndim_ = int(doc["y_ndim"])

    def _spec_extra(self) -> dict[str, Any]:
        return {"target_mean": np.array(self.target_mean_), "target_scale": np.array(self.target_scale_)}

    def predict(self, X: Any) -> npt.NDArray[np.float64]:
        """Predicted targets, shape (n,) (or (n, k) when fitted on 2-D y)."""
        out = self._forward(X).astype(np.float64) * self.target_scale_ + self.target_mean_
        return out[:, 0] if self.y_ndim_ == 1 else out
