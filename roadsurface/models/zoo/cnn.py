"""A small 1-D temporal convolutional network (PyTorch) over the window's channels.

Architecture (a temporal CNN in the sense of Bai, Kolter and Koltun, *An
Empirical Evaluation of Generic Convolutional and Recurrent Networks for
Sequence Modeling*, 2018, without dilation or residuals at this window size):
the window's sequence channels (:meth:`~roadsurface.models.features.FeaturePipeline.sequence`,
standardised by the training means and standard deviations of each channel)
go through ``len(channels)`` blocks of ``Conv1d(kernel_size)`` (no padding:
no invented samples at the window's edges) -> ReLU -> dropout, then global
average pooling over time and two linear heads: the class logits (softmax,
cross-entropy) and, when ``fit`` gets ``mu``, the standardised friction
coefficient (squared error). The loss is their sum (multi-task learning;
Caruana, *Multitask Learning*, 1997).

A window must be at least ``1 + len(channels) * (kernel_size - 1)`` samples
long (the receptive field); the length is otherwise free (1-5 s windows at
0.1 s are ``W = 10..50``).

Training: Adam, mini-batches shuffled by a generator seeded with
``random_state``, early stopping on ``validation_data`` (the epoch with the
best validation accuracy, ties to the lower validation loss, restored at the
end; stop after ``patience`` epochs without a better one). Determinism:
``torch.manual_seed`` and ``torch.use_deterministic_algorithms`` inside
``fit``; the same seed gives the same weights on CPU.

Saved without pickle: ``weights.safetensors`` (the state dict), the
standardisation and training record in ``model.json``.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from torch import nn

from ..features import FeaturePipeline
from ..neural.training import torch_threads
from ..persistence import ModelFileError, register_model
from ._common import ZooClassifier, check_int_tuple, check_positive

__all__ = ["CNN1DClassifier", "TemporalCNN"]

WEIGHTS_FILE = "weights.safetensors"
MU_LOSS_WEIGHT = 1.0
"""Weight of the (standardised) mu squared error beside the cross-entropy."""
_PREDICT_BATCH = 4096


class TemporalCNN(nn.Module):
    """Conv1d blocks, global average pooling, a class head and an optional mu head.

    Parameters
    ----------
    n_inputs : int
        Channels per time step.
    channels : sequence of int
        Output channels of each convolution block.
    kernel_size : int
        Temporal kernel of every convolution (no padding).
    dropout : float
        Dropout after every block's ReLU.
    n_classes : int
        Width of the class head.
    with_mu : bool
        Add the mu head.

    Examples
    --------
    >>> net = TemporalCNN(15, (8, 8), 3, 0.0, 3, True)
    >>> logits, mu = net(torch.zeros(2, 10, 15))
    >>> tuple(logits.shape), tuple(mu.shape)
    ((2, 3), (2,))
    """

    def __init__(self, n_inputs: int, channels: Sequence[int], kernel_size: int, dropout: float,
                 n_classes: int, with_mu: bool) -> None:
        super().__init__()
        blocks: list[nn.Module] = []
        n_in = n_inputs
        for c in channels:
            blocks += [nn.Conv1d(n_in, int(c), int(kernel_size)), nn.ReLU(), nn.Dropout(dropout)]
            n_in = int(c)
        self.blocks = nn.Sequential(*blocks)
        self.head = nn.Linear(n_in, n_classes)
        self.mu_head = nn.Linear(n_in, 1) if with_mu else None

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``x`` (B, W, C) -> (class logits (B, n_classes), standardised mu (B,) or None)."""
        h = self.blocks(x.transpose(1, 2)).mean(dim=2)
        mu = None if self.mu_head is None else self.mu_head(h)[:, 0]
        return self.head(h), mu


@contextlib.contextmanager
def _deterministic() -> Iterator[None]:
    """``torch.use_deterministic_algorithms(True)`` for the block, the previous setting restored."""
    before = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(before)


@register_model("cnn1d_classifier")
class CNN1DClassifier(ZooClassifier):
    """1-D temporal CNN over the window's sequence channels, with a mu head (PyTorch).

    Parameters
    ----------
    features : {"raw", "derived", "both"}, default "both"
        Sequence channels of :class:`~roadsurface.models.features.FeaturePipeline`
        ("both" scored 0.974 validation accuracy on the thesis catalog, "raw" 0.933).
    channels : sequence of int, default (32, 32)
        Output channels of each convolution block.
    kernel_size : int, default 3
        Temporal kernel (samples) of every convolution.
    dropout : float, default 0.2
        Dropout after every block.
    epochs : int, default 30
        Most training epochs.
    batch_size : int, default 256
    learning_rate : float, default 1e-3
        Adam's step size.
    patience : int or None, default 10
        Epochs without a better validation score before stopping (with
        ``validation_data``); None trains every epoch. (Patience 5 stopped
        the "both" network at epoch 10 with 0.955 validation accuracy.)
    normaliser : roadsurface.data.windows.Normaliser, optional
        The normalisation the windows went through (undone to compute the
        features; saved with the model). None: windows in raw thesis units.
    random_state : int, default 0
        Seed of initialisation, dropout and shuffling.
    num_threads : int or None, default 1
        Torch intra-op threads in ``fit`` and ``predict`` (None: torch's setting).
    verbose : bool, default False
        Show a progress bar with the epoch's scores.

    Attributes
    ----------
    network_ : TemporalCNN
    channel_mean_, channel_std_ : ndarray of shape (n_channels,)
        Standardisation of the sequence channels.
    mu_mean_, mu_std_ : float
        Standardisation of mu (fitted with ``mu`` only).
    history_ : dict of lists
        Per epoch ``loss`` and, with validation windows, ``val_loss``, ``val_accuracy``.
    n_epochs_, best_epoch_ : int
    train_seconds_ : float

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(200, 10, 15)).astype("float32")
    >>> y = (X[:, :, 0].mean(axis=1) > 0).astype(int)
    >>> clf = CNN1DClassifier(channels=(8,), epochs=30, batch_size=32, learning_rate=1e-2).fit(X, y)
    >>> bool(clf.score(X, y) > 0.9)
    True
    """

    _uses_validation = True
    _tuple_params = ("channels",)

    network_: TemporalCNN
    channel_mean_: np.ndarray
    channel_std_: np.ndarray
    mu_mean_: float
    mu_std_: float
    history_: dict[str, list[float]]
    n_epochs_: int
    best_epoch_: int
    train_seconds_: float

    def __init__(
        self,
        features: str = "both",
        channels: Sequence[int] = (32, 32),
        kernel_size: int = 3,
        dropout: float = 0.2,
        epochs: int = 30,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        patience: int | None = 10,
        normaliser: Any = None,
        random_state: int = 0,
        num_threads: int | None = 1,
        verbose: bool = False,
    ) -> None:
        self.features = features
        self.channels = channels
        self.kernel_size = kernel_size
        self.dropout = dropout
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.patience = patience
        self.normaliser = normaliser
        self.random_state = random_state
        self.num_threads = num_threads
        self.verbose = verbose

    # ---- checks
    def _check_params(self) -> None:
        name = self._name
        check_int_tuple(self.channels, "channels", name)
        for p in ("kernel_size", "epochs", "batch_size"):
            check_positive(getattr(self, p), p, name, integer=True)
        check_positive(self.patience, "patience", name, integer=True, allow_none=True)
        check_positive(self.num_threads, "num_threads", name, integer=True, allow_none=True)
        check_positive(self.learning_rate, "learning_rate", name)
        d = self.dropout
        if isinstance(d, bool) or not isinstance(d, (int, float, np.floating)) or not 0.0 <= float(d) < 1.0:
            raise ValueError(f"{name}: dropout must be in [0, 1), got {d!r}")

    def min_window(self) -> int:
        """Shortest window (samples) the network takes: its receptive field ``1 + L (k - 1)``."""
        return 1 + len(tuple(self.channels)) * (int(self.kernel_size) - 1)

    def _check_window(self, window: int) -> None:
        need = self.min_window()
        if window < need:
            raise ValueError(
                f"{self._name}: windows of length {window} are shorter than the network's receptive field "
                f"of {need} samples (kernel_size {self.kernel_size}, {len(tuple(self.channels))} convolution "
                f"blocks); use windows of at least {need} samples or a smaller kernel_size"
            )

    # ---- features
    def _transform(self, arr: np.ndarray, pipeline: FeaturePipeline | None) -> np.ndarray:
        """Sequence channels ``(n, W, C')`` (generic columns: ``(n, 1, d)``, windows of one step)."""
        if pipeline is None:
            return arr[:, None, :].astype(np.float32)
        return np.asarray(pipeline.sequence(self._raw(arr)), dtype=np.float32)

    def _standardised(self, S: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray((S - self.channel_mean_) / self.channel_std_, dtype=np.float32))

    # ---- training
    def _fit_core(
        self, F: np.ndarray, codes: np.ndarray, mu: np.ndarray | None,
        val: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None,
    ) -> None:
        t0 = time.perf_counter()
        flat = F.reshape(-1, F.shape[2]).astype(np.float64)
        self.channel_mean_ = flat.mean(axis=0).astype(np.float32)
        std = flat.std(axis=0)
        self.channel_std_ = np.where(std > 1e-12, std, 1.0).astype(np.float32)
        with_mu = mu is not None
        if mu is not None:
            self.mu_mean_ = float(mu.mean())
            self.mu_std_ = float(mu.std()) if mu.std() > 1e-12 else 1.0
        X = self._standardised(F)
        yt = torch.from_numpy(codes)
        mt = torch.from_numpy(((mu - self.mu_mean_) / self.mu_std_).astype(np.float32)) if mu is not None else None
        Xv = yv = mv = None
        if val is not None:
            Xv, yv = self._standardised(val[0]), torch.from_numpy(val[1])
            if with_mu and val[2] is not None:
                mv = torch.from_numpy(((val[2] - self.mu_mean_) / self.mu_std_).astype(np.float32))
        bs = int(self.batch_size)
        history: dict[str, list[float]] = {"loss": [], "val_loss": [], "val_accuracy": []}
        with torch_threads(self.num_threads), torch.random.fork_rng(devices=[]), _deterministic():
            torch.manual_seed(int(self.random_state))
            net = TemporalCNN(F.shape[2], tuple(int(c) for c in self.channels), int(self.kernel_size),
                              float(self.dropout), len(self.classes_), with_mu)
            opt = torch.optim.Adam(net.parameters(), lr=float(self.learning_rate))
            gen = torch.Generator().manual_seed(int(self.random_state))
            best: tuple[float, float] | None = None
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            best_epoch, since_best, epoch = 0, 0, 0
            bar = Progress(TextColumn(f"[bold]{self._name}[/] epoch"), BarColumn(), MofNCompleteColumn(),
                           TimeElapsedColumn(), TextColumn("{task.fields[scores]}"), disable=not self.verbose)
            task = bar.add_task("fit", total=int(self.epochs), scores="")
            with bar:
                for epoch in range(1, int(self.epochs) + 1):
                    history["loss"].append(self._epoch(net, opt, X, yt, mt, gen, bs))
                    scores = f"loss {history['loss'][-1]:.4f}"
                    if Xv is not None and yv is not None:
                        v_loss, v_acc = self._evaluate(net, Xv, yv, mv)
                        history["val_loss"].append(v_loss)
                        history["val_accuracy"].append(v_acc)
                        scores += f" val_loss {v_loss:.4f} val_accuracy {v_acc:.4f}"
                        score = (v_acc, -v_loss)
                        if best is None or score > best:
                            best, best_epoch, since_best = score, epoch, 0
                            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
                        else:
                            since_best += 1
                    bar.update(task, advance=1, scores=scores)
                    if self.patience is not None and since_best >= int(self.patience):
                        break
            if Xv is not None:
                net.load_state_dict(best_state)
            else:
                best_epoch = epoch
        self.network_ = net.eval()
        self.history_ = {k: v for k, v in history.items() if v}
        self.n_epochs_ = epoch
        self.best_epoch_ = best_epoch
        self.train_seconds_ = time.perf_counter() - t0

    def _epoch(self, net: TemporalCNN, opt: torch.optim.Optimizer, X: torch.Tensor, y: torch.Tensor,
               mu: torch.Tensor | None, gen: torch.Generator, batch_size: int) -> float:
        """One pass over shuffled mini-batches; the mean training loss."""
        net.train()
        n = len(X)
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for s in range(0, n, batch_size):
            idx = perm[s : s + batch_size]
            logits, mu_out = net(X[idx])
            loss = self._loss(logits, mu_out, y[idx], None if mu is None else mu[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        return total / n

    @staticmethod
    def _loss(logits: torch.Tensor, mu_out: torch.Tensor | None, y: torch.Tensor,
              mu: torch.Tensor | None) -> torch.Tensor:
        loss = nn.functional.cross_entropy(logits, y)
        if mu_out is not None and mu is not None:
            loss = loss + MU_LOSS_WEIGHT * nn.functional.mse_loss(mu_out, mu)
        return loss

    def _evaluate(self, net: TemporalCNN, X: torch.Tensor, y: torch.Tensor,
                  mu: torch.Tensor | None) -> tuple[float, float]:
        net.eval()
        with torch.no_grad():
            logits, mu_out = self._batched(net, X)
            loss = float(self._loss(logits, mu_out, y, mu))
            acc = float((logits.argmax(1) == y).double().mean())
        return loss, acc

    @staticmethod
    def _batched(net: TemporalCNN, X: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        outs = [net(X[s : s + _PREDICT_BATCH]) for s in range(0, len(X), _PREDICT_BATCH)]
        logits = torch.cat([o[0] for o in outs])
        mus = [o[1] for o in outs]
        return logits, None if any(m is None for m in mus) else torch.cat([m for m in mus if m is not None])

    # ---- inference
    def _outputs(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        X = self._standardised(F)
        with torch_threads(self.num_threads), torch.no_grad():
            logits, mu = self._batched(self.network_, X)
        return logits.double().numpy(), None if mu is None else mu.double().numpy()

    def _proba(self, F: np.ndarray) -> np.ndarray:
        logits, _ = self._outputs(F)
        z = logits - logits.max(axis=1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=1, keepdims=True)

    def _mu(self, F: np.ndarray) -> np.ndarray:
        _, mu = self._outputs(F)
        if mu is None:  # pragma: no cover - fitted_with_mu_ guards this
            raise ValueError(f"{self._name} has no mu head")
        return mu * self.mu_std_ + self.mu_mean_

    # ---- persistence
    def _weights(self) -> bytes:
        from safetensors.torch import save

        return save({k: v.detach().contiguous() for k, v in self.network_.state_dict().items()})

    def _extra_doc(self) -> dict[str, Any]:
        return {
            "weights": WEIGHTS_FILE,
            "n_inputs": int(self.channel_mean_.shape[0]),
            "channel_mean": [float(v) for v in self.channel_mean_],
            "channel_std": [float(v) for v in self.channel_std_],
            "mu_scaling": [self.mu_mean_, self.mu_std_] if self.fitted_with_mu_ else None,
            "training": {"n_epochs": int(self.n_epochs_), "best_epoch": int(self.best_epoch_),
                         "train_seconds": float(self.train_seconds_),
                         "history": {k: [float(x) for x in v] for k, v in self.history_.items()}},
            "torch_version": torch.__version__,
        }

    def _save_files(self, folder: Path) -> None:
        (folder / WEIGHTS_FILE).write_bytes(self._weights())

    def _load_files(self, folder: Path, doc: dict[str, Any]) -> None:
        from safetensors import SafetensorError
        from safetensors.torch import load

        self._check_params()
        path = folder / str(doc["weights"])
        try:
            state = load(path.read_bytes())
        except (SafetensorError, ValueError, RuntimeError) as exc:
            raise ModelFileError(f"{path}: not a readable safetensors file ({exc})") from None
        n_in = int(doc["n_inputs"])
        self.channel_mean_ = np.asarray(doc["channel_mean"], dtype=np.float32)
        self.channel_std_ = np.asarray(doc["channel_std"], dtype=np.float32)
        if self.channel_mean_.shape != (n_in,) or self.channel_std_.shape != (n_in,):
            raise ModelFileError(f"{folder / 'model.json'}: channel scaling does not have {n_in} entries")
        if self.fitted_with_mu_:
            self.mu_mean_, self.mu_std_ = (float(v) for v in doc["mu_scaling"])
        with torch.random.fork_rng(devices=[]):
            net = TemporalCNN(n_in, tuple(int(c) for c in self.channels), int(self.kernel_size),
                              float(self.dropout), len(self.classes_), self.fitted_with_mu_)
        try:
            net.load_state_dict(state, strict=True)
        except RuntimeError as exc:
            msg = str(exc).replace("\n", " ")
            raise ModelFileError(f"{path}: weights do not fit the saved architecture ({msg})") from None
        self.network_ = net.eval()
        tr = doc["training"]
        self.n_epochs_, self.best_epoch_ = int(tr["n_epochs"]), int(tr["best_epoch"])
        self.train_seconds_ = float(tr["train_seconds"])
        self.history_ = {k: [float(x) for x in v] for k, v in tr["history"].items()}
        if not math.isfinite(self.train_seconds_):
            raise ModelFileError(f"{folder / 'model.json'}: train_seconds is not finite")
