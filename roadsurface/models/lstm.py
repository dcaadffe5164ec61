"""Stacked LSTM estimators: the thesis's road-surface classifier and a regressor.

The network is Section 3.4's LSTM (eqs. 3.12-3.17) stacked as in Table 5.7
(130, 30, 125, 115 units; dropout 0.5 between LSTM layers; L1 penalty on the
LSTM kernels; a dense softmax over the 3 surfaces, categorical cross-entropy,
eqs. 5.2-5.4) or as in Table 3.4 (two 10-unit layers and a linear output, for
the pendulum's friction force).

Readings of the thesis (see ``ERRATA.md``):

* **ReLU LSTM.** "ReLU for all LSTM layers" is Keras ``LSTM(units,
  activation="relu")``: the candidate ``g_t`` (eq. 3.15) and the squashing of
  the cell in ``h_t = o_t * act(c_t)`` (eq. 3.17) use ReLU; the gates (eqs.
  3.12-3.14) stay sigmoid. ``torch.nn.LSTM`` cannot do this, so
  ``cell_activation="relu"`` uses :class:`LSTMLayer`, this module's own cell;
  ``cell_activation="tanh"`` uses the fused ``torch.nn.LSTM``.
* **"Learning rate of 1E-4"** (Sec. 5.2) is the L1 regularisation factor. The
  optimiser is Keras's default, Adam with learning rate 1e-3.
* **L1 penalty** is Keras's ``kernel_regularizer``: ``l1 * sum |W_x|`` over the
  input kernels ``W^(x*)`` of every LSTM layer, added to the mean batch loss.
* **Initialisation** follows Keras: Glorot-uniform input kernels, orthogonal
  recurrent kernels, zero biases except 1 for the forget gate.

Training presets (:data:`PRESETS`): ``"thesis"`` is the thesis's schedule (100
epochs, batch 15, Adam 1e-3, final weights); ``"fast"`` reaches the same
validation accuracy far sooner (batch 512, one-cycle learning rate peaking at
5e-3, gradient-norm clipping at 1, early stopping on validation accuracy with
patience 6 restoring the best weights); see
``docs/lstm.md`` for the measurement behind it.

Gate layout of every weight matrix is PyTorch's ``(i, f, g, o)`` stacked on
the first axis, so a tanh :class:`LSTMLayer` and ``torch.nn.LSTM`` with the
same weights compute the same function.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin
from torch import nn

from .._io import atomic_path, write_json
from ..data.channels import CHANNEL_NAMES
from ..data.surfaces import N_SURFACES
from .persistence import ModelFileError, check_channels, register_model, save_model

__all__ = [
    "PRESETS",
    "LSTMClassifier",
    "LSTMLayer",
    "LSTMNetwork",
    "LSTMRegressor",
    "TrainingPreset",
]

LSTM_FORMAT = 1
"""Version of this module's saved-model layout (``model.json['lstm_format']``)."""

WEIGHTS_FILE = "weights.safetensors"
NORMALISER_FILE = "normaliser.json"
ACTIVATIONS = ("relu", "tanh")
_SMALL_BATCH = 8
"""Without onnxruntime, batches up to this size use :func:`numpy_forward` (one Table 5.7
query 0.36 ms vs PyTorch 0.89 ms; NumPy stays faster up to 8 windows: 1.35 vs 1.65 ms)."""


# --------------------------------------------------------------------------- presets


@dataclass(frozen=True)
class TrainingPreset:
    """How a network is trained.

    Attributes
    ----------
    epochs : int
        Maximum number of passes over the training windows.
    batch_size : int
        Windows per gradient step.
    learning_rate : float
        Adam's learning rate; with ``schedule="onecycle"`` the peak rate.
    schedule : {"constant", "onecycle"}
        Learning-rate schedule (``torch.optim.lr_scheduler.OneCycleLR`` steps
        per batch over ``epochs``).
    patience : int or None
        Stop after this many epochs without a better validation score and
        restore the best weights; ``None`` trains all epochs and keeps the
        final weights (Keras's behaviour in the thesis).
    grad_clip : float or None
        Clip the global gradient norm to this value (None: no clipping, as
        Keras's default).
    """

    epochs: int
    batch_size: int
    learning_rate: float
    schedule: str = "constant"
    patience: int | None = None
    grad_clip: float | None = None


PRESETS: dict[str, TrainingPreset] = {
    # Sec. 5.2: 100 epochs, batch 15; Keras default optimiser Adam(1e-3).
    "thesis": TrainingPreset(epochs=100, batch_size=15, learning_rate=1e-3),
    # Measured in benchmarks/bench_lstm.py (docs/lstm.md): of the variants tried it reached
    # the thesis preset's validation accuracy soonest; peak 1e-2 without clipping diverged.
    "fast": TrainingPreset(
        epochs=15, batch_size=512, learning_rate=5e-3, schedule="onecycle", patience=6, grad_clip=1.0
    ),
}


# --------------------------------------------------------------------------- network


def _activation(name: str) -> Callable[[torch.Tensor], torch.Tensor]:
    if name == "relu":
        return torch.relu
    if name == "tanh":
        return torch.tanh
    raise ValueError(f"cell_activation must be one of {ACTIVATIONS}, got {name!r}")


class LSTMLayer(nn.Module):
    """One LSTM layer with a chosen cell activation (eqs. 3.12-3.17).

    ``i, f, o = sigmoid(.)``, ``g = act(W_xg x_t + W_hg h_{t-1} + b_g)``,
    ``c_t = f c_{t-1} + i g``, ``h_t = o act(c_t)``. The input projection of all
    time steps is one matrix product; the loop over time does one fused
    ``(B, H) x (H, 4H)`` product per step.

    Parameters
    ----------
    input_size, hidden_size : int
        Features in, units out.
    activation : {"relu", "tanh"}
        ``act`` above; ``"tanh"`` is the standard LSTM of ``torch.nn.LSTM``.

    Examples
    --------
    >>> layer = LSTMLayer(15, 8, "relu")
    >>> layer(torch.zeros(2, 10, 15), return_sequences=False).shape
    torch.Size([2, 8])
    """

    def __init__(self, input_size: int, hidden_size: int, activation: str = "relu") -> None:
        super().__init__()
        _activation(activation)
        self.input_size = input_size
        self.hidden_size = hidden_size
        self.activation = activation
        self.weight_ih = nn.Parameter(torch.empty(4 * hidden_size, input_size))
        self.weight_hh = nn.Parameter(torch.empty(4 * hidden_size, hidden_size))
        self.bias = nn.Parameter(torch.empty(4 * hidden_size))
        keras_init_(self.weight_ih, self.weight_hh, self.bias)

    def forward(self, x: torch.Tensor, return_sequences: bool = True) -> torch.Tensor:
        """``x`` (B, W, input_size) -> (B, W, H) or, without sequences, (B, H)."""
        act = torch.relu if self.activation == "relu" else torch.tanh
        hs = self.hidden_size
        batch, steps, _ = x.shape
        xp = torch.nn.functional.linear(x, self.weight_ih, self.bias)  # (B, W, 4H)
        w_hh_t = self.weight_hh.t()
        h = x.new_zeros(batch, hs)
        c = x.new_zeros(batch, hs)
        outs: list[torch.Tensor] = []
        # unbind / chunk (not indexing): their backward is one stack / cat, where
        # slicing would materialise a zero gradient of the whole tensor per slice.
        for xp_t in xp.unbind(1):
            i, f, g, o = torch.addmm(xp_t, h, w_hh_t).chunk(4, 1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * act(g)
            h = torch.sigmoid(o) * act(c)
            if return_sequences:
                outs.append(h)
        return torch.stack(outs, dim=1) if return_sequences else h


def keras_init_(weight_ih: torch.Tensor, weight_hh: torch.Tensor, *biases: torch.Tensor) -> None:
    """Keras's LSTM initialisation, in place, on PyTorch-layout (i, f, g, o) tensors.

    Glorot-uniform input kernel, orthogonal recurrent kernel (per gate block
    as Keras's ``(H, 4H)`` matrix), zero bias with the forget gate at 1
    (``unit_forget_bias``). With several bias tensors (``nn.LSTM`` has two)
    the first gets the forget bias and the others zero.
    """
    four_h, n_in = weight_ih.shape
    hs = four_h // 4
    with torch.no_grad():
        limit = math.sqrt(6.0 / (n_in + four_h))
        weight_ih.uniform_(-limit, limit)
        # Keras: orthogonal (H, 4H) recurrent kernel; ours is its transpose.
        q = torch.empty(four_h, hs)
        nn.init.orthogonal_(q)
        weight_hh.copy_(q)
        for k, b in enumerate(biases):
            b.zero_()
            if k == 0:
                b[hs : 2 * hs] = 1.0


def _lstm_tensors(layer: nn.Module) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(W_ih, W_hh, b)`` of an ``nn.LSTM`` (its two biases summed) or an :class:`LSTMLayer`."""
    if isinstance(layer, nn.LSTM):
        p = dict(layer.named_parameters())
        return p["weight_ih_l0"], p["weight_hh_l0"], p["bias_ih_l0"] + p["bias_hh_l0"]
    if not isinstance(layer, LSTMLayer):
        raise TypeError(f"not an LSTM layer: {type(layer).__name__}")
    return layer.weight_ih, layer.weight_hh, layer.bias


class LSTMNetwork(nn.Module):
    """Stacked LSTM layers, dropout between them, and a dense output layer.

    Parameters
    ----------
    n_features : int
        Channels per time step.
    hidden_sizes : sequence of int
        Units of each LSTM layer, first to last.
    n_outputs : int
        Width of the dense output (3 surfaces; 1 for a scalar regression).
    cell_activation : {"relu", "tanh"}
        ``"relu"``: :class:`LSTMLayer`; ``"tanh"``: fused ``torch.nn.LSTM``.
    dropout : float
        Dropout rate between consecutive LSTM layers (not after the last).

    The forward pass returns the dense layer's pre-activation (logits for the
    classifier; the softmax of eq. 5.2 is applied by the loss and by
    ``predict_proba``).
    """

    def __init__(
        self,
        n_features: int,
        hidden_sizes: Sequence[int],
        n_outputs: int,
        cell_activation: str = "relu",
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        _activation(cell_activation)
        self.cell_activation = cell_activation
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        layers: list[nn.Module] = []
        n_in = n_features
        for hs in self.hidden_sizes:
            if cell_activation == "tanh":
                lstm = nn.LSTM(n_in, hs, batch_first=True)
                p = dict(lstm.named_parameters())
                keras_init_(p["weight_ih_l0"], p["weight_hh_l0"], p["bias_ih_l0"], p["bias_hh_l0"])
                layers.append(lstm)
            else:
                layers.append(LSTMLayer(n_in, hs, cell_activation))
            n_in = hs
        self.lstm_layers = nn.ModuleList(layers)
        self.dropout = nn.Dropout(dropout)
        self.head = nn.Linear(n_in, n_outputs)
        with torch.no_grad():
            limit = math.sqrt(6.0 / (n_in + n_outputs))
            self.head.weight.uniform_(-limit, limit)
            self.head.bias.zero_()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (B, W, n_features) -> (B, n_outputs)."""
        last = len(self.lstm_layers) - 1
        for k, layer in enumerate(self.lstm_layers):
            if isinstance(layer, nn.LSTM):
                seq, (h_n, _) = layer(x)
                x = seq if k < last else h_n[0]
            else:
                x = layer(x, return_sequences=k < last)
            if k < last:
                x = self.dropout(x)
        return self.head(x)

    def input_kernels(self) -> list[torch.Tensor]:
        """The input kernels ``W^(x*)`` of every LSTM layer (what L1 penalises)."""
        return [_lstm_tensors(layer)[0] for layer in self.lstm_layers]

    def numpy_layers(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per LSTM layer ``(W_ih^T, W_hh^T, bias)`` as float32 NumPy arrays."""
        out = []
        for layer in self.lstm_layers:
            w_ih, w_hh, b = _lstm_tensors(layer)
            out.append(
                (
                    np.ascontiguousarray(w_ih.detach().numpy().T),
                    np.ascontiguousarray(w_hh.detach().numpy().T),
                    b.detach().numpy().copy(),
                )
            )
        return out


def _ifgo_to_ifog(a: np.ndarray, axis: int) -> np.ndarray:
    i, f, g, o = np.split(a, 4, axis=axis)
    return np.ascontiguousarray(np.concatenate([i, f, o, g], axis=axis))


_NumpyWeights = tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], tuple[np.ndarray, np.ndarray]]


def numpy_weights(net: LSTMNetwork) -> _NumpyWeights:
    """Weights of ``net`` for :func:`numpy_forward`: gates reordered to (i, f, o, g)."""
    layers = [
        (_ifgo_to_ifog(w_ih_t, 1), _ifgo_to_ifog(w_hh_t, 1), _ifgo_to_ifog(b, 0))
        for w_ih_t, w_hh_t, b in net.numpy_layers()
    ]
    head = net.head
    return layers, (np.ascontiguousarray(head.weight.detach().numpy().T), head.bias.detach().numpy().copy())


def numpy_forward(
    layers: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    head: tuple[np.ndarray, np.ndarray],
    x: np.ndarray,
    activation: str,
) -> np.ndarray:
    """Pure-NumPy forward pass of :class:`LSTMNetwork` (inference, no dropout).

    The small-batch fallback of ``predict`` when onnxruntime is missing: it
    avoids PyTorch's per-operation overhead (0.38 vs 0.92 ms for one Table 5.7
    window; ``benchmarks/bench_lstm.py``).
    ``layers`` and ``head`` come from :func:`numpy_weights` (gates ordered
    ``(i, f, o, g)`` so that one sigmoid covers the three gates); ``x`` is
    (B, W, C); returns the dense layer's pre-activation (B, n_out).
    """
    from scipy.special import expit

    relu = activation == "relu"
    seq = x
    n_layers = len(layers)
    batch, steps = x.shape[0], x.shape[1]
    h = np.zeros((batch, 0), dtype=np.float32)
    for k, (w_ih_t, w_hh_t, b) in enumerate(layers):
        hs = w_hh_t.shape[0]
        h3 = 3 * hs
        xp = seq @ w_ih_t
        xp += b  # (B, W, 4H): input projection of every step in one product
        h = np.zeros((batch, hs), dtype=np.float32)
        c = np.zeros((batch, hs), dtype=np.float32)
        gates = np.empty((batch, 4 * hs), dtype=np.float32)
        keep = k < n_layers - 1
        outs = np.empty((batch, steps, hs), dtype=np.float32) if keep else None
        for t in range(steps):
            np.dot(h, w_hh_t, out=gates)
            gates += xp[:, t]
            s = expit(gates[:, :h3])
            g = gates[:, h3:]
            g = np.maximum(g, 0.0) if relu else np.tanh(g)
            c *= s[:, hs : 2 * hs]
            c += s[:, :hs] * g
            h = s[:, 2 * hs : h3] * (np.maximum(c, 0.0) if relu else np.tanh(c))
            if outs is not None:
                outs[:, t] = h
        if outs is not None:
            seq = outs
    w, b_out = head
    return h @ w + b_out


# --------------------------------------------------------------------------- estimator base


def _as_windows(X: Any, what: str = "X") -> np.ndarray:
    arr = np.asarray(X, dtype=np.float32)
    if arr.ndim != 3:
        raise ValueError(f"{what} must be windows of shape (n, W, C), got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{what} holds no windows")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{what} has a non-finite value at window {bad[0]}, step {bad[1]}, channel {bad[2]}")
    return np.ascontiguousarray(arr)


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class _LSTMBase(BaseEstimator, ABC):
    """Shared training loop, inference and persistence of the LSTM estimators."""

    _n_outputs_default = 1
    _monitor_name = "val_loss"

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
    def _prepare_targets(self, y: Any, n: int, fitting: bool) -> torch.Tensor:
        ...

    @abstractmethod
    def _loss(self, out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        ...

    @abstractmethod
    def _metrics(self, out: torch.Tensor, target: torch.Tensor) -> dict[str, float]:
        ...

    @abstractmethod
    def _is_better(self, new: dict[str, float], best: dict[str, float] | None) -> bool:
        ...

    def _extra_doc(self) -> dict[str, Any]:
        return {}

    def _restore_extra(self, doc: dict[str, Any]) -> None:
        return None

    # ---- validation
    def resolved_training(self) -> TrainingPreset:
        """The preset with ``epochs``/``batch_size``/``learning_rate``/``patience`` overrides applied."""
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {self.preset!r}")
        p = PRESETS[self.preset]
        epochs = p.epochs if self.epochs is None else int(self.epochs)
        batch = p.batch_size if self.batch_size is None else int(self.batch_size)
        lr = p.learning_rate if self.learning_rate is None else float(self.learning_rate)
        patience = p.patience if self.patience == -1 else self.patience
        if epochs < 1:
            raise ValueError(f"epochs must be >= 1, got {epochs}")
        if batch < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch}")
        if not lr > 0:
            raise ValueError(f"learning_rate must be > 0, got {lr}")
        if patience is not None and patience < 1:
            raise ValueError(f"patience must be >= 1 or None, got {patience}")
        return TrainingPreset(epochs, batch, lr, p.schedule, patience, p.grad_clip)

    def _check_params(self) -> tuple[int, ...]:
        sizes = tuple(int(h) for h in self.hidden_sizes)
        if not sizes or min(sizes) < 1:
            raise ValueError(f"hidden_sizes must be one or more positive ints, got {self.hidden_sizes!r}")
        _activation(self.cell_activation)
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
        arr = _as_windows(X)
        if arr.shape[1:] != (self.window_, self.n_features_in_):
            raise ValueError(
                f"X windows have shape {arr.shape[1:]} (W, C); the model was fitted on "
                f"({self.window_}, {self.n_features_in_})"
            )
        return arr

    def _check_fitted(self) -> None:
        if not hasattr(self, "network_"):
            raise RuntimeError(f"this {type(self).__name__} is not fitted yet; call fit first")

    # ---- training
    def fit(
        self,
        X: Any,
        y: Any,
        validation_data: tuple[Any, Any] | None = None,
        epoch_callback: Callable[[int, dict[str, list[float]]], bool | None] | None = None,
    ) -> _LSTMBase:
        """Train on windows ``X`` (n, W, C) and targets ``y``.

        Parameters
        ----------
        X : array_like, shape (n, W, C)
            Normalised windows (float32).
        y : array_like, shape (n,)
            Targets.
        validation_data : (X_val, y_val), optional
            Windows scored after every epoch (early stopping and checkpoints
            use them). Without it and with a preset that stops early,
            ``validation_fraction`` of the windows is held out at random.
        epoch_callback : callable, optional
            ``callback(epoch, history)`` after every epoch; returning True
            stops training (an exception raised in it propagates, which is how
            :mod:`.hyperband` prunes a trial).

        Returns
        -------
        self
        """
        sizes = self._check_params()
        train = self.resolved_training()
        Xa = _as_windows(X)
        n, window, n_feat = Xa.shape
        feature_names = self._feature_names_for(n_feat)
        yt = self._prepare_targets(y, n, fitting=True)
        if validation_data is not None:
            Xv = _as_windows(validation_data[0], "validation X")
            if Xv.shape[1:] != (window, n_feat):
                raise ValueError(f"validation windows have shape {Xv.shape[1:]}, training {(window, n_feat)}")
            yv = self._prepare_targets(validation_data[1], len(Xv), fitting=False)
            Xtr, ytr = torch.from_numpy(Xa), yt
            Xval: torch.Tensor | None = torch.from_numpy(Xv)
        elif train.patience is not None:
            rng = np.random.default_rng(self.random_state)
            perm = rng.permutation(n)
            n_val = max(1, int(round(n * float(self.validation_fraction))))
            vi, ti = np.sort(perm[:n_val]), np.sort(perm[n_val:])
            Xtr, ytr = torch.from_numpy(Xa[ti]), yt[torch.from_numpy(ti)]
            Xval, yv = torch.from_numpy(Xa[vi]), yt[torch.from_numpy(vi)]
        else:
            Xtr, ytr, Xval, yv = torch.from_numpy(Xa), yt, None, yt[:0]

        with _torch_threads(self.num_threads), torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.random_state))
            net = LSTMNetwork(n_feat, sizes, self._n_outputs(), self.cell_activation, float(self.dropout))
            self._train(net, train, Xtr, ytr, Xval, yv, epoch_callback)
        self.network_ = net.eval()
        self.n_features_in_ = n_feat
        self.window_ = window
        self.feature_names_in_ = np.array(feature_names)
        self._np_cache: _NumpyWeights | None = None
        self._ort_cache: Any = None
        return self

    def _n_outputs(self) -> int:
        return self._n_outputs_default

    def _train(
        self,
        net: LSTMNetwork,
        train: TrainingPreset,
        Xtr: torch.Tensor,
        ytr: torch.Tensor,
        Xval: torch.Tensor | None,
        yval: torch.Tensor,
        epoch_callback: Callable[[int, dict[str, list[float]]], bool | None] | None,
    ) -> None:
        from tqdm.auto import tqdm

        n = len(Xtr)
        steps = math.ceil(n / train.batch_size)
        opt = torch.optim.Adam(net.parameters(), lr=train.learning_rate)
        sched = None
        if train.schedule == "onecycle":
            sched = torch.optim.lr_scheduler.OneCycleLR(
                opt, max_lr=train.learning_rate, total_steps=train.epochs * steps
            )
        elif train.schedule != "constant":
            raise ValueError(f"unknown schedule {train.schedule!r}")
        l1 = float(self.l1)
        kernels = net.input_kernels()
        gen = torch.Generator().manual_seed(int(self.random_state) + 1)
        history: dict[str, list[float]] = {k: [] for k in self._history_keys()}
        best: dict[str, float] | None = None
        best_state: dict[str, torch.Tensor] | None = None
        best_epoch = 0
        since_best = 0
        ckpt = Path(self.checkpoint_dir) if self.checkpoint_dir else None
        t0 = time.perf_counter()
        bar = tqdm(total=train.epochs, desc=f"{type(self).__name__} ({self.preset})", unit="epoch",
                   disable=not self.verbose, leave=True)
        stopped_early = False
        epoch = 0
        try:
            for epoch in range(1, train.epochs + 1):
                net.train()
                perm = torch.randperm(n, generator=gen)
                tot_loss = 0.0
                tot_metric: dict[str, float] = {}
                for s in range(steps):
                    idx = perm[s * train.batch_size : (s + 1) * train.batch_size]
                    xb, yb = Xtr[idx], ytr[idx]
                    out = net(xb)
                    loss = self._loss(out, yb)
                    if l1 > 0:
                        loss = loss + l1 * sum(k.abs().sum() for k in kernels)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    if train.grad_clip is not None:
                        nn.utils.clip_grad_norm_(net.parameters(), train.grad_clip)
                    opt.step()
                    if sched is not None:
                        sched.step()
                    w = len(idx)
                    tot_loss += float(loss.detach()) * w
                    for k, v in self._metrics(out.detach(), yb).items():
                        tot_metric[k] = tot_metric.get(k, 0.0) + v * w
                history["loss"].append(tot_loss / n)
                for k, v in tot_metric.items():
                    history[k].append(v / n)
                history["lr"].append(float(opt.param_groups[0]["lr"]))
                score: dict[str, float] = {}
                if Xval is not None:
                    net.eval()
                    with torch.inference_mode():
                        vout = _batched(net, Xval)
                        score = {"val_loss": float(self._loss(vout, yval))}
                        score.update({f"val_{k}": v for k, v in self._metrics(vout, yval).items()})
                    for k, v in score.items():
                        history[k].append(v)
                history["seconds"].append(time.perf_counter() - t0)
                if score and self._is_better(score, best):
                    best, best_epoch, since_best = score, epoch, 0
                    if train.patience is not None or ckpt is not None:
                        best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
                    if ckpt is not None:
                        _write_checkpoint(ckpt, best_state or net.state_dict(), epoch, score)
                else:
                    since_best += 1
                bar.set_postfix({k: f"{v[-1]:.4g}" for k, v in history.items()
                                 if v and k not in ("lr", "seconds")}, refresh=False)
                bar.update(1)
                if epoch_callback is not None and epoch_callback(epoch, history):
                    stopped_early = True
                    break
                if train.patience is not None and score and since_best >= train.patience:
                    stopped_early = True
                    break
        finally:
            bar.close()
        if train.patience is not None and best_state is not None:
            net.load_state_dict(best_state)
        self.train_seconds_ = time.perf_counter() - t0
        self.history_ = history
        self.n_epochs_ = epoch
        self.best_epoch_ = best_epoch if best is not None else epoch
        self.best_score_ = best or {}
        self.stopped_early_ = stopped_early
        self.training_ = asdict(train)

    @abstractmethod
    def _history_keys(self) -> list[str]:
        ...

    # ---- inference
    def _forward(self, X: Any) -> np.ndarray:
        """Dense-layer pre-activation of windows ``X``.

        ONNX Runtime runs the exported graph when installed (single query
        0.12-0.15 ms for Table 5.7, 1.8x PyTorch's batched throughput;
        ``benchmarks/bench_lstm.py``); without it, NumPy for up to
        :data:`_SMALL_BATCH` windows and PyTorch (``inference_mode``) beyond.
        """
        arr = self._check_X(X)
        session = self._ort()
        if session is not None:
            return np.asarray(session.run(None, {"windows": arr})[0])
        if len(arr) <= _SMALL_BATCH:
            return self._forward_numpy(arr)
        with _torch_threads(self.num_threads), torch.inference_mode():
            return _batched(self.network_, torch.from_numpy(arr)).numpy()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_ort_cache"] = None  # an ONNX Runtime session cannot be copied
        return state

    def _ort(self) -> Any:
        """The cached ONNX Runtime session of the raw network, or None without onnxruntime."""
        if self._ort_cache is None:
            try:
                from .onnx_export import build_onnx, onnx_session

                threads = 1 if self.num_threads is None else int(self.num_threads)
                self._ort_cache = onnx_session(build_onnx(self, raw=True).SerializeToString(), threads)
            except ImportError:
                self._ort_cache = False
        return self._ort_cache or None

    def _forward_numpy(self, arr: np.ndarray) -> np.ndarray:
        if self._np_cache is None:
            self._np_cache = numpy_weights(self.network_)
        layers, head_w = self._np_cache
        return numpy_forward(layers, head_w, arr, self.cell_activation)

    # ---- persistence
    def save(self, folder: str | Path, force: bool = False) -> int:
        """Save into ``folder`` (JSON + safetensors); return its size in bytes.

        Refuses to overwrite an existing folder unless ``force``.
        """
        self._check_fitted()
        return save_model(self, folder, force=force)

    def _config(self) -> dict[str, Any]:
        params = self.get_params()
        params.pop("normaliser")
        params["hidden_sizes"] = [int(h) for h in self.hidden_sizes]
        if params["feature_names"] is not None:
            params["feature_names"] = [str(s) for s in params["feature_names"]]
        return params

    def _model_doc(self) -> dict[str, Any]:
        self._check_fitted()
        return {
            "channels": [str(s) for s in self.feature_names_in_],
            "lstm_format": LSTM_FORMAT,
            "config": self._config(),
            "n_features_in": int(self.n_features_in_),
            "window": int(self.window_),
            "weights": {"file": WEIGHTS_FILE, "sha256": _sha256_bytes(self._weights_bytes())},
            "normaliser": NORMALISER_FILE if self.normaliser is not None else None,
            "training": {
                "train_seconds": float(self.train_seconds_),
                "n_epochs": int(self.n_epochs_),
                "best_epoch": int(self.best_epoch_),
                "best_score": {k: float(v) for k, v in self.best_score_.items()},
                "stopped_early": bool(self.stopped_early_),
                "preset": dict(self.training_),
                "history": {k: [float(x) for x in v] for k, v in self.history_.items()},
            },
            "torch_version": torch.__version__,
            **self._extra_doc(),
        }

    def _weights_bytes(self) -> bytes:
        from safetensors.torch import save

        state = {k: v.detach().contiguous() for k, v in self.network_.state_dict().items()}
        return save(state)

    def _save_arrays(self, folder: Path) -> None:
        (folder / WEIGHTS_FILE).write_bytes(self._weights_bytes())
        if self.normaliser is not None:
            self.normaliser.save(folder / NORMALISER_FILE)

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> _LSTMBase:
        from safetensors import SafetensorError
        from safetensors.torch import load

        where = folder / "model.json"
        if doc.get("lstm_format") != LSTM_FORMAT:
            raise ModelFileError(
                f"{where}: LSTM format {doc.get('lstm_format')!r}, this software reads {LSTM_FORMAT}"
            )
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
        if _sha256_bytes(raw) != doc["weights"].get("sha256"):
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
        model._np_cache = None
        model._ort_cache = None
        model._restore_extra(doc)
        if doc.get("normaliser"):
            from ..data.windows import Normaliser

            model.normaliser = Normaliser.load(folder / str(doc["normaliser"]))
        return model

    def _n_outputs_from_doc(self, doc: dict[str, Any]) -> int:
        return self._n_outputs_default

    def export_onnx(self, path: str | Path, force: bool = False) -> Path:
        """Write the fitted network as an ONNX model (see :mod:`.onnx_export`)."""
        from .onnx_export import export_onnx

        return export_onnx(self, path, force=force)


@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """Run torch with ``n`` intra-op threads (None: unchanged), restoring the setting after."""
    if n is None:
        yield
        return
    if int(n) < 1:
        raise ValueError(f"num_threads must be >= 1 or None, got {n}")
    before = torch.get_num_threads()
    if before != int(n):
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _batched(net: nn.Module, X: torch.Tensor, batch: int = 4096) -> torch.Tensor:
    if len(X) <= batch:
        return net(X)
    return torch.cat([net(X[s : s + batch]) for s in range(0, len(X), batch)])


def _write_checkpoint(folder: Path, state: dict[str, torch.Tensor], epoch: int, score: dict[str, float]) -> None:
    """Best weights so far as safetensors plus a JSON note, each written atomically."""
    from safetensors.torch import save_file

    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "best.safetensors", force=True) as tmp:
        save_file({k: v.contiguous() for k, v in state.items()}, str(tmp))
    write_json(folder / "best.json", {"epoch": epoch, **{k: float(v) for k, v in score.items()}}, force=True)


# --------------------------------------------------------------------------- public estimators


@register_model("lstm_classifier")
class LSTMClassifier(ClassifierMixin, _LSTMBase):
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
        Training schedule, see :data:`PRESETS`.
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

    Attributes
    ----------
    network_ : LSTMNetwork
    classes_ : ndarray of int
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

    # __init__ is _LSTMBase's: its defaults are this classifier's (Table 5.7).

    def _n_outputs(self) -> int:
        return len(self.classes_)

    def _n_outputs_from_doc(self, doc: dict[str, Any]) -> int:
        return len(doc["classes"])

    def _prepare_targets(self, y: Any, n: int, fitting: bool) -> torch.Tensor:
        arr = np.asarray(y)
        if arr.shape != (n,):
            raise ValueError(f"y must have shape ({n},) to match X, got {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            if np.issubdtype(arr.dtype, np.floating) and np.all(arr == np.round(arr)):
                arr = arr.astype(np.int64)
            else:
                raise ValueError(f"y must hold integer class labels, got dtype {arr.dtype}")
        if fitting:
            default = np.arange(N_SURFACES)
            self.classes_ = default if np.isin(arr, default).all() else np.unique(arr)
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
        return {"classes": [int(c) for c in self.classes_]}

    def _restore_extra(self, doc: dict[str, Any]) -> None:
        self.classes_ = np.array([int(c) for c in doc["classes"]], dtype=np.int64)

    def predict_proba(self, X: Any) -> npt.NDArray[np.float32]:
        """Softmax probabilities (eq. 5.2), shape (n, n_classes)."""
        logits = self._forward(X)
        z = logits - logits.max(axis=1, keepdims=True)
        e = np.exp(z)
        return (e / e.sum(axis=1, keepdims=True)).astype(np.float32)

    def predict(self, X: Any) -> npt.NDArray[np.int64]:
        """Most probable class label of each window."""
        logits = self._forward(X)
        return self.classes_[np.argmax(logits, axis=1)]


@register_model("lstm_regressor")
class LSTMRegressor(RegressorMixin, _LSTMBase):
    """Stacked LSTM regressor with a linear output (Table 3.4; mu estimation).

    Same parameters as :class:`LSTMClassifier`, with Table 3.4's defaults
    (two 10-unit ReLU LSTM layers, no dropout, no L1) and mean squared error.
    Targets are standardised inside (``target_scaling="standard"``: fitted
    mean and standard deviation, undone in ``predict``), which the thesis did
    not state; ``"none"`` trains on the raw targets.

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
            raise ValueError(f"y has a non-finite value at index {np.argwhere(~np.isfinite(arr2))[0][0]}")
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

    def predict(self, X: Any) -> npt.NDArray[np.float64]:
        """Predicted targets, shape (n,) (or (n, k) when fitted on 2-D y)."""
        out = self._forward(X).astype(np.float64) * self.target_scale_ + self.target_mean_
        return out[:, 0] if self.y_ndim_ == 1 else out
