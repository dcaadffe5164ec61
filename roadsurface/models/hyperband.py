"""Hyperband search of the LSTM architecture (Sec. 5.2, Table 5.6) with Optuna.

The thesis tuned its network with KerasTuner's Hyperband [22] on validation
accuracy. Here Optuna samples a configuration from Table 5.6's space,

* number of LSTM layers: 1, 2, ..., 10;
* units of each layer: 5, 10, ..., 150 (one choice per layer);
* dropout between LSTM layers: 0.1, 0.2, ..., 0.8;
* L1 factor on the LSTM kernels: 1e-6, 1e-5, ..., 1e-1,

trains it epoch by epoch, reports the validation accuracy after every epoch
and lets :class:`optuna.pruners.HyperbandPruner` stop unpromising trials
(the resource is the epoch; ``min_epochs`` .. ``max_epochs``, reduction factor
3 as in Hyperband). A trial's value is its best validation accuracy.

Studies live in an Optuna storage: by default an SQLite file (resumable: run
the same command again and it continues the study); any Optuna storage URL
(``sqlite:///...``, ``postgresql://...``, ``mysql://...``) lets several worker
processes or machines share one study. Every trial records the worker
(``host:pid``) that ran it.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.pruners import HyperbandPruner
from optuna.samplers import TPESampler

from .neural.estimators import LSTMClassifier

__all__ = [
    "L1_CHOICES",
    "SEARCH_SPACE",
    "HyperbandObjective",
    "best_params",
    "default_storage",
    "make_study",
    "suggest_params",
    "tune",
]

L1_CHOICES: tuple[float, ...] = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
SEARCH_SPACE: dict[str, Any] = {
    "n_layers": (1, 10),
    "units": (5, 150, 5),
    "dropout": (0.1, 0.8, 0.1),
    "l1": L1_CHOICES,
}
"""Table 5.6: (low, high) or (low, high, step), and the L1 choices."""

STUDY_FILE = "study.db"


def suggest_params(trial: optuna.Trial) -> dict[str, Any]:
    """Sample one configuration of Table 5.6 and return LSTMClassifier arguments."""
    lo, hi = SEARCH_SPACE["n_layers"]
    n_layers = trial.suggest_int("n_layers", lo, hi)
    u_lo, u_hi, u_step = SEARCH_SPACE["units"]
    hidden = tuple(trial.suggest_int(f"units_{k}", u_lo, u_hi, step=u_step) for k in range(n_layers))
    d_lo, d_hi, d_step = SEARCH_SPACE["dropout"]
    dropout = round(trial.suggest_float("dropout", d_lo, d_hi, step=d_step), 10)
    l1 = float(trial.suggest_categorical("l1", list(L1_CHOICES)))
    return {"hidden_sizes": hidden, "dropout": dropout, "l1": l1}


def params_from_trial(params: dict[str, Any]) -> dict[str, Any]:
    """LSTMClassifier arguments from a finished trial's ``params``."""
    n = int(params["n_layers"])
    return {
        "hidden_sizes": [int(params[f"units_{k}"]) for k in range(n)],
        "dropout": round(float(params["dropout"]), 10),
        "l1": float(params["l1"]),
    }


def default_storage(out_dir: str | Path) -> str:
    """SQLite URL of the study file in ``out_dir`` (created if needed)."""
    folder = Path(out_dir).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{folder / STUDY_FILE}"


def _storage(url: str) -> optuna.storages.BaseStorage | str:
    if url.startswith("sqlite"):
        # Several processes write one SQLite file: wait for the lock instead of failing.
        return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}})
    return url


def make_study(
    storage: str,
    study_name: str = "lstm",
    min_epochs: int = 1,
    max_epochs: int = 30,
    reduction_factor: int = 3,
    seed: int | None = None,
) -> optuna.Study:
    """Create or load (``load_if_exists``) a maximising study with the Hyperband pruner.

    Parameters
    ----------
    storage : str
        Optuna storage URL, e.g. ``default_storage("tune/")``.
    study_name : str
        Workers that pass the same storage and name share the study.
    min_epochs, max_epochs, reduction_factor : int
        Hyperband's minimum and maximum resource (epochs) and its eta.
    seed : int, optional
        Seed of the TPE sampler; give each worker a different one (or None).
    """
    if not 1 <= min_epochs <= max_epochs:
        raise ValueError(f"need 1 <= min_epochs <= max_epochs, got {min_epochs}, {max_epochs}")
    pruner = HyperbandPruner(min_resource=min_epochs, max_resource=max_epochs,
                             reduction_factor=reduction_factor)
    return optuna.create_study(
        storage=_storage(storage), study_name=study_name, direction="maximize",
        pruner=pruner, sampler=TPESampler(seed=seed), load_if_exists=True,
    )


class HyperbandObjective:
    """Objective: train one sampled network, report val accuracy each epoch, return the best.

    Parameters
    ----------
    X_train, y_train, X_val, y_val : array_like
        Normalised windows (n, W, C) and surface labels.
    max_epochs : int
        Epochs of a trial that is never pruned.
    batch_size : int
        Batch size of the search (a large batch keeps trials short).
    learning_rate : float
        Adam's constant learning rate.
    cell_activation : {"relu", "tanh"}
    random_state : int
        Seed of every trial's network.
    num_threads : int, optional
        Torch threads per worker.
    """

    def __init__(
        self,
        X_train: Any,
        y_train: Any,
        X_val: Any,
        y_val: Any,
        max_epochs: int = 30,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        cell_activation: str = "relu",
        random_state: int = 0,
        num_threads: int | None = None,
    ) -> None:
        self.X_train = np.asarray(X_train, dtype=np.float32)
        self.y_train = np.asarray(y_train)
        self.X_val = np.asarray(X_val, dtype=np.float32)
        self.y_val = np.asarray(y_val)
        if len(self.X_val) == 0:
            raise ValueError("Hyperband needs validation windows (its objective is validation accuracy)")
        self.max_epochs = max_epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.cell_activation = cell_activation
        self.random_state = random_state
        self.num_threads = num_threads

    def __call__(self, trial: optuna.Trial) -> float:
        params = suggest_params(trial)
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        clf = LSTMClassifier(
            **params, cell_activation=self.cell_activation, preset="thesis", epochs=self.max_epochs,
            batch_size=self.batch_size, learning_rate=self.learning_rate, patience=None,
            random_state=self.random_state, num_threads=self.num_threads,
        )

        def report(epoch: int, history: dict[str, list[float]]) -> bool:
            trial.report(history["val_accuracy"][-1], epoch)
            if trial.should_prune():
                trial.set_user_attr("epochs", epoch)
                raise optuna.TrialPruned()
            return False

        clf.fit(self.X_train, self.y_train, validation_data=(self.X_val, self.y_val), epoch_callback=report)
        trial.set_user_attr("epochs", clf.n_epochs_)
        trial.set_user_attr("train_seconds", clf.train_seconds_)
        return float(max(clf.history_["val_accuracy"]))


def tune(
    X_train: Any,
    y_train: Any,
    X_val: Any,
    y_val: Any,
    storage: str,
    study_name: str = "lstm",
    n_trials: int | None = 20,
    timeout: float | None = None,
    min_epochs: int = 1,
    max_epochs: int = 30,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    cell_activation: str = "relu",
    seed: int | None = None,
    num_threads: int | None = None,
    show_progress_bar: bool = False,
) -> optuna.Study:
    """Run (or continue) a Hyperband study; return it.

    ``n_trials`` and ``timeout`` bound this worker's share; start the same call
    in several processes with one ``storage`` and ``study_name`` to share the
    work.

    Examples
    --------
    >>> study = tune(Xtr, ytr, Xva, yva, default_storage("tune"), n_trials=50)  # doctest: +SKIP
    >>> best_params(study)["hidden_sizes"]  # doctest: +SKIP
    [130, 30, 125, 115]
    """
    study = make_study(storage, study_name, min_epochs, max_epochs, seed=seed)
    objective = HyperbandObjective(X_train, y_train, X_val, y_val, max_epochs, batch_size,
                                   learning_rate, cell_activation,
                                   random_state=0 if seed is None else seed, num_threads=num_threads)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    # one progress-bar library in the project: a Rich bar fed by Optuna's trial callback (not its tqdm bar)
    with Progress(TextColumn("[bold]tune[/] trials"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.fields[best]}"), disable=not show_progress_bar) as bar:
        task = bar.add_task("trials", total=n_trials, best="")

        def advance(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
            values = [t.value for t in study.trials
                      if t.state == optuna.trial.TrialState.COMPLETE and t.value is not None]
            best = f"best {max(values):.4f}" if values else ""
            bar.update(task, advance=1, best=best)

        study.optimize(objective, n_trials=n_trials, timeout=timeout, callbacks=[advance], gc_after_trial=True)
    return study


def _redact(url: str) -> str:
    """Storage URL without a password."""
    if "://" in url and "@" in url.split("://", 1)[1]:
        scheme, rest = url.split("://", 1)
        cred, host = rest.rsplit("@", 1)
        user = cred.split(":", 1)[0]
        return f"{scheme}://{user}:***@{host}"
    return url


def best_params(study: optuna.Study, storage: str | None = None) -> dict[str, Any]:
    """The best configuration as JSON-ready LSTMClassifier arguments, with the study's tally."""
    states = [t.state for t in study.trials]
    tally = {
        "complete": sum(s == optuna.trial.TrialState.COMPLETE for s in states),
        "pruned": sum(s == optuna.trial.TrialState.PRUNED for s in states),
        "failed": sum(s == optuna.trial.TrialState.FAIL for s in states),
    }
    if tally["complete"] == 0:
        raise ValueError(f"study {study.study_name!r} has no completed trial yet ({tally})")
    best = study.best_trial
    return {
        **params_from_trial(best.params),
        "val_accuracy": float(best.value) if best.value is not None else None,
        "trial": best.number,
        "epochs": best.user_attrs.get("epochs"),
        "study": study.study_name,
        "storage": _redact(storage) if storage else None,
        "trials": tally,
        "search_space": {k: list(v) for k, v in SEARCH_SPACE.items()},
    }
