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

On a Dask cluster (:func:`tune_on_cluster`, ``roadsurface tune --scheduler``)
one task per worker runs its share of the trials, all in one study held by
the scheduler through :class:`optuna_integration.DaskStorage`; see that
function for what is shared, what is seeded and what equals a local run.
"""

from __future__ import annotations

import os
import socket
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import optuna
from optuna.pruners import HyperbandPruner
from optuna.samplers import TPESampler

from .neural.estimators import LSTMClassifier

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "L1_CHOICES",
    "SEARCH_SPACE",
    "HyperbandObjective",
    "best_params",
    "default_storage",
    "make_study",
    "suggest_params",
    "trial_shares",
    "tune",
    "tune_on_cluster",
    "worker_seeds",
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


def suggest_params(trial: optuna.Trial, search_space: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Sample one configuration of Table 5.6 and return LSTMClassifier arguments.

    ``search_space`` replaces :data:`SEARCH_SPACE` (same keys and layout), e.g.
    a smaller space for a quick study; default: Table 5.6.
    """
    space = SEARCH_SPACE if search_space is None else search_space
    lo, hi = space["n_layers"]
    n_layers = trial.suggest_int("n_layers", lo, hi)
    u_lo, u_hi, u_step = space["units"]
    hidden = tuple(trial.suggest_int(f"units_{k}", u_lo, u_hi, step=u_step) for k in range(n_layers))
    d_lo, d_hi, d_step = space["dropout"]
    dropout = round(trial.suggest_float("dropout", d_lo, d_hi, step=d_step), 10)
    l1 = float(trial.suggest_categorical("l1", list(space["l1"])))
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
    storage: str | optuna.storages.BaseStorage,
    study_name: str = "lstm",
    min_epochs: int = 1,
    max_epochs: int = 30,
    reduction_factor: int = 3,
    seed: int | None = None,
) -> optuna.Study:
    """Create or load (``load_if_exists``) a maximising study with the Hyperband pruner.

    Parameters
    ----------
    storage : str or optuna.storages.BaseStorage
        Optuna storage URL, e.g. ``default_storage("tune/")``, or a storage
        object (an ``InMemoryStorage``, the cluster's ``DaskStorage``).
    study_name : str
        Workers that pass the same storage and name share the study.
    min_epochs, max_epochs, reduction_factor : int
        Hyperband's minimum and maximum resource (epochs) and its eta.
    seed : int, optional
        Seed of the TPE sampler; give each worker a different one (or None).
    """
    pruner = _pruner(min_epochs, max_epochs, reduction_factor)
    return optuna.create_study(
        storage=_storage(storage) if isinstance(storage, str) else storage, study_name=study_name,
        direction="maximize", pruner=pruner, sampler=TPESampler(seed=seed), load_if_exists=True,
    )


def _pruner(min_epochs: int, max_epochs: int, reduction_factor: int) -> HyperbandPruner:
    if not 1 <= min_epochs <= max_epochs:
        raise ValueError(f"need 1 <= min_epochs <= max_epochs, got {min_epochs}, {max_epochs}")
    return HyperbandPruner(min_resource=min_epochs, max_resource=max_epochs, reduction_factor=reduction_factor)


def _open_shared_study(storage: optuna.storages.BaseStorage, study_name: str, min_epochs: int,
                       max_epochs: int, reduction_factor: int = 3, seed: int | None = None) -> optuna.Study:
    """:func:`make_study` on the scheduler's storage, without a failed create (logged there as an error)."""
    pruner = _pruner(min_epochs, max_epochs, reduction_factor)
    if study_name in {s.study_name for s in storage.get_all_studies()}:
        return optuna.load_study(study_name=study_name, storage=storage, pruner=pruner, sampler=TPESampler(seed=seed))
    return optuna.create_study(storage=storage, study_name=study_name, direction="maximize", pruner=pruner,
                               sampler=TPESampler(seed=seed))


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
        Seed of every trial's network (weights, dropout, shuffling): the same
        for every trial, so a trial's value depends on its parameters only and
        the same parameters give the same value in any process (with the same
        number of torch threads: floating-point sums depend on it).
    num_threads : int, optional
        Torch threads per worker.
    search_space : mapping, optional
        Replaces :data:`SEARCH_SPACE` (:func:`suggest_params`).
    trial_attrs : mapping, optional
        User attributes set on every trial (e.g. the cluster task that ran it).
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
        search_space: Mapping[str, Any] | None = None,
        trial_attrs: Mapping[str, Any] | None = None,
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
        self.search_space = search_space
        self.trial_attrs = dict(trial_attrs or {})

    def __call__(self, trial: optuna.Trial) -> float:
        params = suggest_params(trial, self.search_space)
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        for key, value in self.trial_attrs.items():
            trial.set_user_attr(key, value)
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
    storage: str | optuna.storages.BaseStorage,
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
    search_space: Mapping[str, Any] | None = None,
    gc_after_trial: bool = True,
) -> optuna.Study:
    """Run (or continue) a Hyperband study; return it.

    ``n_trials`` and ``timeout`` bound this worker's share; start the same call
    in several processes with one ``storage`` and ``study_name`` to share the
    work (or use :func:`tune_on_cluster`). ``search_space`` replaces Table
    5.6's (:func:`suggest_params`). ``gc_after_trial``: a full garbage
    collection after every trial (Optuna's option; it bounds the memory of
    long studies and costs about 0.5 s a trial with torch loaded, which only
    matters for tiny test studies).

    Examples
    --------
    >>> study = tune(Xtr, ytr, Xva, yva, default_storage("tune"), n_trials=50)  # doctest: +SKIP
    >>> best_params(study)["hidden_sizes"]  # doctest: +SKIP
    [130, 30, 125, 115]
    """
    study = make_study(storage, study_name, min_epochs, max_epochs, seed=seed)
    objective = HyperbandObjective(X_train, y_train, X_val, y_val, max_epochs, batch_size,
                                   learning_rate, cell_activation,
                                   random_state=0 if seed is None else seed, num_threads=num_threads,
                                   search_space=search_space)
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

        study.optimize(objective, n_trials=n_trials, timeout=timeout, callbacks=[advance],
                       gc_after_trial=gc_after_trial)
    return study


def trial_shares(n_trials: int | None, n_tasks: int) -> list[int | None]:
    """Split ``n_trials`` over ``n_tasks`` tasks as evenly as possible (the first get one more).

    Tasks with no trial are left out; ``n_trials=None`` (bounded by a timeout
    only) gives every task ``None``.

    >>> trial_shares(5, 2)
    [3, 2]
    >>> trial_shares(1, 3)
    [1]
    """
    if n_tasks < 1:
        raise ValueError(f"n_tasks must be >= 1, got {n_tasks}")
    if n_trials is None:
        return [None] * n_tasks
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1 or None, got {n_trials}")
    base, extra = divmod(int(n_trials), n_tasks)
    return [base + (k < extra) for k in range(n_tasks) if base + (k < extra) > 0]


SEED_MODULUS = 2**32
"""TPE sampler seeds are taken modulo 2**32 (NumPy's ``RandomState`` range)."""


def worker_seeds(seed: int | None, n_tasks: int) -> list[int | None]:
    """The sampler seed of each cluster task: ``(seed + index) mod 2**32``.

    Task 0 gets ``seed`` itself, so a one-task study is the local
    :func:`tune` with the same seed; the others get distinct seeds, so the
    workers do not propose the same configurations. ``seed=None``: every task
    draws its own random seed (as ``tune`` without a seed).

    >>> worker_seeds(7, 3)
    [7, 8, 9]
    """
    if seed is None:
        return [None] * n_tasks
    return [(int(seed) + index) % SEED_MODULUS for index in range(n_tasks)]


def _tune_share(task: dict[str, Any]) -> dict[str, Any]:
    """One cluster task: run this worker's share of the trials in the shared study.

    Runs on a Dask worker. The study is reached through the scheduler
    (``DaskStorage`` named ``task["storage_name"]``); the windows arrive as
    the scattered arrays. A task that is sent again (its worker died) stops
    as soon as the study holds ``task["target"]`` finished trials, so a retry
    does not run the whole share twice.
    """
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState
    from optuna_integration.dask import DaskStorage

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        storage = DaskStorage(None, name=task["storage_name"], register=False)
    study = _open_shared_study(storage, task["study_name"], task["min_epochs"], task["max_epochs"],
                               task["reduction_factor"], seed=task["sampler_seed"])
    X_train, y_train, X_val, y_val = task["data"]
    objective = HyperbandObjective(
        X_train, y_train, X_val, y_val, task["max_epochs"], task["batch_size"], task["learning_rate"],
        task["cell_activation"], random_state=task["random_state"], num_threads=task["num_threads"],
        search_space=task["search_space"],
        trial_attrs={"cluster_task": task["index"], "sampler_seed": task["sampler_seed"]},
    )
    finished = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    target = task["target"]
    callbacks: list[Callable[[optuna.Study, optuna.trial.FrozenTrial], None]] = []
    if target is not None:
        if len(study.get_trials(deepcopy=False, states=finished)) >= target:
            return {"task": task["index"], "worker": f"{socket.gethostname()}:{os.getpid()}", "trials": 0}
        callbacks.append(MaxTrialsCallback(target, states=finished))
    before = len(study.trials)
    study.optimize(objective, n_trials=task["share"], timeout=task["timeout"], callbacks=callbacks,
                   gc_after_trial=task["gc_after_trial"])
    return {"task": task["index"], "worker": f"{socket.gethostname()}:{os.getpid()}",
            "trials": len(study.trials) - before}


def _scheduler_in_this_process(client: Client) -> bool:
    """Whether the scheduler runs in this process (a ``local:N`` cluster): then it sees our files."""
    return bool(client.run_on_scheduler(os.getpid) == os.getpid()
                and client.run_on_scheduler(socket.gethostname) == socket.gethostname())


def tune_on_cluster(
    client: Client,
    X_train: Any,
    y_train: Any,
    X_val: Any,
    y_val: Any,
    storage: str | None,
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
    search_space: Mapping[str, Any] | None = None,
    gc_after_trial: bool = True,
    n_tasks: int | None = None,
    storage_on_scheduler: bool | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> optuna.Study:
    """Run (or continue) a Hyperband study on a Dask cluster; return it.

    One task per worker (``n_tasks``, default: the workers the scheduler
    knows) runs its share of ``n_trials`` (:func:`trial_shares`) with its own
    TPE seed (:func:`worker_seeds`), all in one study held by the scheduler in
    an :class:`optuna_integration.DaskStorage`: every ask, report (one per
    epoch), ``should_prune`` and tell of every worker goes through it, so the
    Hyperband pruner of each worker compares a trial with all the trials of
    its bracket, on every worker (Li et al. 2018, Hyperband; Optuna's
    :class:`~optuna.pruners.HyperbandPruner` puts trial ``n`` of study ``s``
    in a bracket chosen from ``s`` and ``n`` alone, the same on every worker).
    The windows go to every worker once (``client.scatter(broadcast=True)``),
    not with every trial.

    Where the study is stored:

    * ``storage`` an Optuna URL and the scheduler in this process (``local:N``):
      the scheduler's ``DaskStorage`` wraps that storage itself, so every
      trial is in the SQLite file (or database) as soon as it finishes, and
      the study resumes as with :func:`tune`;
    * ``storage`` a URL and a remote scheduler (which may not see this
      machine's files): the scheduler holds an in-memory copy of the stored
      study; the trials run there are appended to ``storage`` when the tasks
      end (also when they fail or are interrupted);
    * ``storage=None``: an in-memory study on the scheduler, returned as an
      in-memory study here.

    ``storage_on_scheduler`` forces the first (True) or second (False) way.

    What equals a local run: every trial's network is seeded with ``seed``
    (not the task's seed), so its reported accuracies depend on its
    parameters only and equal :class:`HyperbandObjective` run on this machine
    with the same parameters. With one task the study equals :func:`tune`
    with the same ``seed`` trial for trial (parameters, per-epoch values,
    states). With several tasks, while the study has fewer than TPE's 10
    startup trials finished, task ``k``'s proposals are exactly those of a
    ``TPESampler(seed + k)`` (random sampling does not look at the other
    trials); after that, and for the pruning decisions, they depend on the
    order in which the workers finish, as in any parallel Optuna study.

    Parameters
    ----------
    client : distributed.Client
        From :func:`roadsurface._cluster.connect`.
    X_train, y_train, X_val, y_val, study_name, n_trials, timeout, min_epochs, max_epochs,
    batch_size, learning_rate, cell_activation, seed, num_threads, search_space, gc_after_trial
        As in :func:`tune`; ``n_trials`` is the total of all tasks,
        ``timeout`` bounds each task, ``num_threads`` is the torch threads
        of each task (None: the worker's setting, one thread under Dask's
        default ``OMP_NUM_THREADS=1``; compare with a local run of as many threads).
    storage : str or None
        Optuna storage URL (e.g. :func:`default_storage`) or None (in memory).
    n_tasks : int, optional
        Tasks to run; default one per worker.
    storage_on_scheduler : bool, optional
        See above; default: True exactly when the scheduler runs in this process.
    progress : callable, optional
        ``progress(done, total)`` after every finished task.

    Raises
    ------
    roadsurface._cluster.ClusterError
        When a task fails for good (after its retries), naming it.

    Examples
    --------
    >>> from roadsurface._cluster import connect
    >>> with connect("local:2") as client:  # doctest: +SKIP
    ...     study = tune_on_cluster(client, Xtr, ytr, Xva, yva, default_storage("tune"), n_trials=50, seed=0)
    """
    from optuna_integration.dask import DaskStorage

    from .._cluster import n_workers, run_tasks

    arrays = [np.asarray(X_train, dtype=np.float32), np.asarray(y_train),
              np.asarray(X_val, dtype=np.float32), np.asarray(y_val)]
    if len(arrays[2]) == 0:
        raise ValueError("Hyperband needs validation windows (its objective is validation accuracy)")
    tasks = n_workers(client) if n_tasks is None else int(n_tasks)
    shares = trial_shares(n_trials, tasks)
    seeds = worker_seeds(seed, len(shares))
    stored = make_study(storage, study_name, min_epochs, max_epochs, seed=seed) if storage is not None else None
    wrap = storage is not None and (_scheduler_in_this_process(client) if storage_on_scheduler is None
                                    else bool(storage_on_scheduler))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        shared = DaskStorage(storage if wrap else None, client=client)
    study = _open_shared_study(shared, study_name, min_epochs, max_epochs, seed=seed)
    if stored is not None and not wrap:
        study.add_trials(stored.get_trials(deepcopy=False))
    n_before = len(study.trials)
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED, optuna.trial.TrialState.FAIL)
    n_finished = len(study.get_trials(deepcopy=False, states=finished))
    data = client.scatter(arrays, broadcast=True, hash=False)
    config = {
        "storage_name": shared.name, "study_name": study_name, "data": data,
        "min_epochs": min_epochs, "max_epochs": max_epochs, "reduction_factor": 3,
        "batch_size": batch_size, "learning_rate": learning_rate, "cell_activation": cell_activation,
        "random_state": 0 if seed is None else int(seed), "num_threads": num_threads,
        "search_space": None if search_space is None else dict(search_space),
        "timeout": timeout, "gc_after_trial": gc_after_trial,
        "target": None if n_trials is None else n_finished + int(n_trials),
    }
    items = [{**config, "index": k, "share": share, "sampler_seed": seeds[k]} for k, share in enumerate(shares)]
    try:
        run_tasks(client, _tune_share, items, keys=[f"tune-{study_name}-task{k}" for k in range(len(items))],
                  progress=progress)
    finally:
        client.cancel(data)
        if not wrap:
            stored = _copy_back(study, n_before, stored, min_epochs, max_epochs, seed)
            shared.delete_study(shared.get_study_id_from_name(study_name))  # free the scheduler's copy
    if stored is None:  # unreachable: a storage gives a study, and _copy_back always returns one
        raise RuntimeError(f"study {study_name!r}: no local copy of the cluster's study")
    return stored  # wrapped: the scheduler wrote the trials to the storage that `stored` reads


def _copy_back(study: optuna.Study, n_before: int, stored: optuna.Study | None, min_epochs: int,
               max_epochs: int, seed: int | None) -> optuna.Study:
    """Append the trials run on the scheduler's copy to the stored study (a new in-memory one if None)."""
    if stored is None:
        stored = make_study(optuna.storages.InMemoryStorage(), study.study_name, min_epochs, max_epochs, seed=seed)
        n_before = 0
    stored.add_trials(study.get_trials(deepcopy=False)[n_before:])
    return stored


def _redact(url: str) -> str:
    """Storage URL without a password."""
    if "://" in url and "@" in url.split("://", 1)[1]:
        scheme, rest = url.split("://", 1)
        cred, host = rest.rsplit("@", 1)
        user = cred.split(":", 1)[0]
        return f"{scheme}://{user}:***@{host}"
    return url


def best_params(study: optuna.Study, storage: str | None = None,
                search_space: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The best configuration as JSON-ready LSTMClassifier arguments, with the study's tally.

    ``search_space`` is the space the study searched (default: Table 5.6's).
    """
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
        "search_space": {k: list(v) for k, v in (SEARCH_SPACE if search_space is None else search_space).items()},
    }
