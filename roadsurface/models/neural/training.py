"""The training loop of the LSTM estimators: Adam, schedule, L1, early stopping and checkpoints.

* **"Learning rate of 1E-4"** (Sec. 5.2) is the L1 regularisation factor. The
  optimiser is Keras's default, Adam with learning rate 1e-3.
* **L1 penalty** is Keras's ``kernel_regularizer``: ``l1 * sum |W_x|`` over the
  input kernels ``W^(x*)`` of every LSTM layer, added to the mean batch loss.

:func:`train_network` is independent of the task: the estimator passes its
loss, metrics and "is this validation score better" rule as callables.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ..._io import atomic_path, write_json
from .network import LSTMNetwork
from .presets import TrainingPreset

__all__ = [
    "BatchStream", "EpochCallback", "TrainingRecord", "batched", "torch_threads", "train_network", "write_checkpoint",
]

EpochCallback = Callable[[int, dict[str, list[float]]], bool | None]
"""``callback(epoch, history)``; returning True stops training."""


Batches = Iterable[tuple[torch.Tensor, torch.Tensor]]


@dataclass
class BatchStream:
    """Training (and validation) batches produced on demand instead of indexed from tensors in memory.

    Attributes
    ----------
    n : int
        Training windows per epoch.
    epoch : callable
        ``epoch(permute)`` -> the epoch's ``(xb, yb)`` batches: exactly
        ``ceil(n / batch_size)`` of them, covering every training window
        once. ``permute(m)`` draws a permutation of ``range(m)`` (a NumPy
        array) from the loop's shuffling generator: a stream that calls it
        once with ``m = n`` and slices the result into batches sees the
        batches of the in-memory loop.
    validation : callable or None
        ``validation()`` -> ``(xv, yv)`` chunks of the validation windows in
        order (chunks of 4096 give the outputs of :func:`batched`).
    """

    n: int
    epoch: Callable[[Callable[[int], Any]], Batches]
    validation: Callable[[], Batches] | None = None


@dataclass
class TrainingRecord:
    """What :func:`train_network` reports (the estimator's ``*_`` training attributes)."""

    train_seconds: float
    history: dict[str, list[float]]
    n_epochs: int
    best_epoch: int
    best_score: dict[str, float] = field(default_factory=dict)
    stopped_early: bool = False
    training: dict[str, Any] = field(default_factory=dict)


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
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


def batched(net: nn.Module, X: torch.Tensor, batch: int = 4096) -> torch.Tensor:
    """``net(X)`` in chunks of ``batch`` windows."""
    if len(X) <= batch:
        return net(X)
    return torch.cat([net(X[s : s + batch]) for s in range(0, len(X), batch)])


def write_checkpoint(folder: Path, state: dict[str, torch.Tensor], epoch: int, score: dict[str, float]) -> None:
    """Best weights so far as safetensors plus a JSON note, each written atomically."""
    from safetensors.torch import save_file

    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "best.safetensors", force=True) as tmp:
        save_file({k: v.contiguous() for k, v in state.items()}, str(tmp))
    write_json(folder / "best.json", {"epoch": epoch, **{k: float(v) for k, v in score.items()}}, force=True)


def train_network(
    net: LSTMNetwork,
    train: TrainingPreset,
    Xtr: torch.Tensor,
    ytr: torch.Tensor,
    Xval: torch.Tensor | None,
    yval: torch.Tensor,
    *,
    loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    metrics_fn: Callable[[torch.Tensor, torch.Tensor], dict[str, float]],
    is_better: Callable[[dict[str, float], dict[str, float] | None], bool],
    history_keys: list[str],
    l1: float = 0.0,
    seed: int = 0,
    checkpoint_dir: str | Path | None = None,
    epoch_callback: EpochCallback | None = None,
    verbose: bool = False,
    desc: str = "LSTM",
    stream: BatchStream | None = None,
) -> TrainingRecord:
    """Train ``net`` in place; with a patience, restore the weights of the best validation score.

    ``stream``: take the training batches (and validation chunks) from a
    :class:`BatchStream` instead of ``Xtr`` / ``ytr`` (and ``Xval`` /
    ``yval``, then unused); same loop, schedule, L1, early stopping.

    Shuffling uses a generator seeded with ``seed + 1``; dropout uses torch's
    global generator (the caller seeds it). Validation windows ``Xval`` (or
    None) are scored after every epoch; ``checkpoint_dir`` receives the best
    weights at every improvement. An exception raised in ``epoch_callback``
    propagates (how :mod:`..hyperband` prunes a trial).
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    n = len(Xtr) if stream is None else int(stream.n)
    steps = math.ceil(n / train.batch_size)
    opt = torch.optim.Adam(net.parameters(), lr=train.learning_rate)
    sched = None
    if train.schedule == "onecycle":
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=train.learning_rate, total_steps=train.epochs * steps)
    elif train.schedule != "constant":
        raise ValueError(f"unknown schedule {train.schedule!r}")
    l1 = float(l1)
    kernels = net.input_kernels()
    gen = torch.Generator().manual_seed(int(seed) + 1)
    history: dict[str, list[float]] = {k: [] for k in history_keys}
    best: dict[str, float] | None = None
    best_state: dict[str, torch.Tensor] | None = None
    best_epoch = 0
    since_best = 0
    ckpt = Path(checkpoint_dir) if checkpoint_dir else None
    t0 = time.perf_counter()
    bar = Progress(TextColumn("[bold]{task.description}[/] epoch"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn(), TextColumn("{task.fields[scores]}"), disable=not verbose)
    task = bar.add_task(desc, total=train.epochs, scores="")
    bar.start()
    stopped_early = False
    epoch = 0
    try:
        for epoch in range(1, train.epochs + 1):
            net.train()
            epoch_batches: Batches
            if stream is None:
                perm = torch.randperm(n, generator=gen)
                epoch_batches = (
                    (Xtr[idx], ytr[idx])
                    for idx in (perm[s * train.batch_size : (s + 1) * train.batch_size] for s in range(steps))
                )
            else:
                epoch_batches = stream.epoch(lambda m: torch.randperm(m, generator=gen).numpy())
            tot_loss = 0.0
            tot_metric: dict[str, float] = {}
            for xb, yb in epoch_batches:
                out = net(xb)
                loss = loss_fn(out, yb)
                if l1 > 0:
                    loss = loss + l1 * sum(k.abs().sum() for k in kernels)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                if train.grad_clip is not None:
                    nn.utils.clip_grad_norm_(net.parameters(), train.grad_clip)
                opt.step()
                if sched is not None:
                    sched.step()
                w = len(yb)
                tot_loss += float(loss.detach()) * w
                for k, v in metrics_fn(out.detach(), yb).items():
                    tot_metric[k] = tot_metric.get(k, 0.0) + v * w
            history["loss"].append(tot_loss / n)
            for k, v in tot_metric.items():
                history[k].append(v / n)
            history["lr"].append(float(opt.param_groups[0]["lr"]))
            score: dict[str, float] = {}
            validation = stream.validation if stream is not None else None
            if (Xval is not None and stream is None) or validation is not None:
                net.eval()
                with torch.inference_mode():
                    if validation is None:
                        assert Xval is not None
                        vout, vy = batched(net, Xval), yval
                    else:
                        outs, ys = [], []
                        for xv, yv_chunk in validation():
                            outs.append(net(xv))
                            ys.append(yv_chunk)
                        vout, vy = torch.cat(outs), torch.cat(ys)
                    score = {"val_loss": float(loss_fn(vout, vy))}
                    score.update({f"val_{k}": v for k, v in metrics_fn(vout, vy).items()})
                for k, v in score.items():
                    history[k].append(v)
            history["seconds"].append(time.perf_counter() - t0)
            if score and is_better(score, best):
                best, best_epoch, since_best = score, epoch, 0
                if train.patience is not None or ckpt is not None:
                    best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
                if ckpt is not None:
                    write_checkpoint(ckpt, best_state or net.state_dict(), epoch, score)
            else:
                since_best += 1
            scores = " ".join(f"{k} {v[-1]:.4g}" for k, v in history.items() if v and k not in ("lr", "seconds"))
            bar.update(task, advance=1, scores=scores)
            if epoch_callback is not None and epoch_callback(epoch, history):
                stopped_early = True
                break
            if train.patience is not None and score and since_best >= train.patience:
                stopped_early = True
                break
    finally:
        bar.stop()
    if train.patience is not None and best_state is not None:
        net.load_state_dict(best_state)
    return TrainingRecord(
        train_seconds=time.perf_counter() - t0,
        history=history,
        n_epochs=epoch,
        best_epoch=best_epoch if best is not None else epoch,
        best_score=best or {},
        stopped_early=stopped_early,
        training=asdict(train),
    )
