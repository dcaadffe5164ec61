"""Training presets of the LSTM estimators and the rule that applies overrides to them.

``"thesis"`` is the thesis's schedule (Sec. 5.2: 100 epochs, batch 15, Adam
1e-3, final weights); ``"fast"`` reaches the same validation accuracy far
sooner (batch 512, one-cycle learning rate peaking at 5e-3, gradient-norm
clipping at 1, early stopping on validation accuracy with patience 6 restoring
the best weights); see ``docs/lstm.md`` for the measurement behind it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PRESETS", "TrainingPreset", "resolve_preset"]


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


def resolve_preset(
    preset: str,
    epochs: int | None = None,
    batch_size: int | None = None,
    learning_rate: float | None = None,
    patience: int | None = -1,
) -> TrainingPreset:
    """``PRESETS[preset]`` with the given overrides (None: the preset's; ``patience=-1``: the preset's).

    Raises ``ValueError`` for an unknown preset or an out-of-range value.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    p = PRESETS[preset]
    n_epochs = p.epochs if epochs is None else int(epochs)
    batch = p.batch_size if batch_size is None else int(batch_size)
    lr = p.learning_rate if learning_rate is None else float(learning_rate)
    wait = p.patience if patience == -1 else patience
    if n_epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {n_epochs}")
    if batch < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch}")
    if not lr > 0:
        raise ValueError(f"learning_rate must be > 0, got {lr}")
    if wait is not None and wait < 1:
        raise ValueError(f"patience must be >= 1 or None, got {wait}")
    return TrainingPreset(n_epochs, batch, lr, p.schedule, wait, p.grad_clip)
