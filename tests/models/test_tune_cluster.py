"""Hyperband tuning on a Dask LocalCluster: one shared study, pruning intact, results equal to local runs.

What "equal to the local run" means (roadsurface.models.hyperband.tune_on_cluster):

* one task: the study equals ``tune`` with the same seed, trial for trial
  (parameters, per-epoch validation accuracies, states);
* two tasks: task k's trials are the configurations a ``TPESampler(seed + k)``
  proposes (TPE samples at random for its first 10 trials, whatever the other
  worker does), every trial's per-epoch accuracies equal the objective run on
  this process with the same parameters, and best_params picks the best of them.
"""

from __future__ import annotations

import functools
import importlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest
from optuna.trial import TrialState

from roadsurface import _cluster
from roadsurface.models.hyperband import (
    HyperbandObjective,
    best_params,
    default_storage,
    suggest_params,
    trial_shares,
    tune,
    tune_on_cluster,
    worker_seeds,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)

SPACE: dict[str, Any] = {"n_layers": (1, 1), "units": (4, 16, 4), "dropout": (0.1, 0.8, 0.1),
                         "l1": (1e-6, 1e-4, 1e-2, 1e-1)}
"""A tiny corner of Table 5.6 (one layer of 4-16 units) so that a trial trains in a fraction of a second."""
SEED = 3
N_TRIALS = 4
MAX_EPOCHS = 3
BATCH = 64
HYPERBAND_RUNGS = {1, 3}
"""Rungs of Hyperband with min 1, max 3 epochs and eta 3 (Li et al. 2018): 1 * 3**k <= 3."""
COMMON: dict[str, Any] = {"max_epochs": MAX_EPOCHS, "batch_size": BATCH, "num_threads": 1, "search_space": SPACE,
                         "gc_after_trial": False}  # a full gc.collect costs ~0.5 s a trial with torch loaded


def windows(n: int = 300, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Three noisy window templates (n, 10, 15): a task an LSTM learns partly in 3 epochs."""
    rng = np.random.default_rng(seed)
    templates = np.random.default_rng(100).normal(size=(3, 10, 15))
    y = rng.integers(0, 3, n)
    X = (0.3 * templates[y] + rng.normal(size=(n, 10, 15))).astype(np.float32)
    n_train = int(0.7 * n)
    return X[:n_train], y[:n_train], X[n_train:], y[n_train:]


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    with _cluster.connect("local:2") as c:
        c.run(importlib.import_module, "roadsurface.models.hyperband")  # torch on both workers at once
        yield c


def summary(study: optuna.Study) -> list[tuple[Any, ...]]:
    return [(t.number, t.state, t.params, t.intermediate_values, t.value) for t in study.trials]


def test_shares_and_seeds() -> None:
    assert trial_shares(5, 2) == [3, 2] and trial_shares(1, 3) == [1] and trial_shares(None, 2) == [None, None]
    assert worker_seeds(SEED, 2) == [SEED, SEED + 1] and worker_seeds(2**32 - 1, 2) == [2**32 - 1, 0]
    assert worker_seeds(None, 2) == [None, None]


def test_one_task_equals_local_tune_and_data_is_sent_once(client: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    Xtr, ytr, Xva, yva = windows()
    local = tune(Xtr, ytr, Xva, yva, optuna.storages.InMemoryStorage(), "s", n_trials=N_TRIALS, seed=SEED, **COMMON)
    scattered: list[tuple[list[Any], dict[str, Any]]] = []
    submitted: list[Any] = []
    real_scatter, real_submit = client.scatter, client.submit

    def scatter(data: list[Any], **kw: Any) -> Any:
        scattered.append((data, kw))
        return real_scatter(data, **kw)

    def submit(fn: Any, item: Any, **kw: Any) -> Any:
        submitted.append(item)
        return real_submit(fn, item, **kw)

    monkeypatch.setattr(client, "scatter", scatter)
    monkeypatch.setattr(client, "submit", submit)
    remote = tune_on_cluster(client, Xtr, ytr, Xva, yva, None, "s", n_trials=N_TRIALS, seed=SEED, n_tasks=1, **COMMON)
    assert summary(remote) == summary(local)
    states = [t.state for t in local.trials]
    assert TrialState.PRUNED in states and TrialState.COMPLETE in states  # the pruner acted on the worker
    assert best_params(remote, search_space=SPACE)["trial"] == best_params(local, search_space=SPACE)["trial"]
    # the windows went out once, to every worker; the task carries references, not arrays
    assert len(scattered) == 1 and scattered[0][1]["broadcast"] is True
    assert [a.shape for a in scattered[0][0]] == [Xtr.shape, ytr.shape, Xva.shape, yva.shape]
    assert len(submitted) == 1
    assert not any(isinstance(v, np.ndarray) for v in submitted[0].values())
    assert all(type(f).__name__ == "Future" for f in submitted[0]["data"])


def test_two_workers_share_one_study_equal_to_local_evaluation(client: Any, tmp_path: Path) -> None:
    Xtr, ytr, Xva, yva = windows()
    url = default_storage(tmp_path)
    study = tune_on_cluster(client, Xtr, ytr, Xva, yva, url, "two", n_trials=N_TRIALS, seed=SEED, **COMMON)
    first = summary(study)
    stored = optuna.load_study(study_name="two", storage=url)  # every trial is in the SQLite file
    assert summary(stored) == summary(study) and len(study.trials) == N_TRIALS
    assert len({t.user_attrs["worker"] for t in study.trials}) == 2  # two worker processes ran them
    for task, seed in enumerate(worker_seeds(SEED, 2)):
        ran = [t for t in study.trials if t.user_attrs["cluster_task"] == task]
        proposer = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
        proposed = []
        for _ in ran:
            trial = proposer.ask()
            suggest_params(trial, SPACE)
            proposed.append(trial.params)
            proposer.tell(trial, state=TrialState.PRUNED)
        assert [t.params for t in ran] == proposed
    # the objective is deterministic given the parameters: rerun every configuration here, unpruned
    reference = optuna.create_study(direction="maximize", pruner=optuna.pruners.NopPruner())
    for t in study.trials:
        reference.enqueue_trial(t.params)
    reference.optimize(HyperbandObjective(Xtr, ytr, Xva, yva, MAX_EPOCHS, BATCH, random_state=SEED, num_threads=1,
                                          search_space=SPACE), n_trials=N_TRIALS)
    for t, ref in zip(study.trials, reference.trials, strict=True):
        assert t.params == ref.params
        epochs = sorted(t.intermediate_values)
        assert epochs == list(range(1, len(epochs) + 1))  # reported after every epoch, on the worker
        assert t.intermediate_values == {e: ref.intermediate_values[e] for e in epochs}
        if t.state == TrialState.COMPLETE:
            assert epochs[-1] == MAX_EPOCHS and t.value == ref.value
        else:
            assert t.state == TrialState.PRUNED and epochs[-1] in HYPERBAND_RUNGS
    complete = [t for t in study.trials if t.state == TrialState.COMPLETE]
    best = best_params(study, url, search_space=SPACE)
    assert best["val_accuracy"] == max(float(t.value or 0.0) for t in complete)
    assert best["trials"]["complete"] == len(complete)
    assert best["trials"]["complete"] + best["trials"]["pruned"] == N_TRIALS

    # a scheduler that cannot see this machine's file: its in-memory copy's new trials are appended to the file
    more = tune_on_cluster(client, Xtr, ytr, Xva, yva, url, "two", n_trials=2, seed=SEED + 10,
                           storage_on_scheduler=False, **COMMON)
    stored = optuna.load_study(study_name="two", storage=url)
    assert len(stored.trials) == N_TRIALS + 2 and summary(stored) == summary(more)
    assert summary(stored)[:N_TRIALS] == first
    assert {t.user_attrs["sampler_seed"] for t in stored.trials[N_TRIALS:]} == {SEED + 10, SEED + 11}


def _write_runs(folder: Path) -> None:
    import pandas as pd

    from roadsurface.data.channels import CHANNEL_NAMES
    from roadsurface.data.run_folders import write_runs
    from roadsurface.data.run_metadata import RunMetadata
    from roadsurface.data.runs import Run

    rng = np.random.default_rng(0)
    runs = []
    for k in range(9):
        surface = ("ice", "wet", "dry")[k % 3]
        level = {"ice": 0.0, "wet": 5.0, "dry": 10.0}[surface]
        data = {"time": np.arange(25) * 0.1}
        data.update({c: level + rng.normal(size=25) for c in CHANNEL_NAMES})
        runs.append(Run(RunMetadata(f"run{k}", surface=surface, split="trainval"), pd.DataFrame(data)))
    write_runs(runs, folder)


def test_tune_command_on_the_cluster(client: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from roadsurface.cli import app

    _write_runs(tmp_path / "runs")
    out = tmp_path / "tune"
    args = ["tune", "--runs", str(tmp_path / "runs"), "--out", str(out), "--trials", "2", "--max-epochs", "1",
            "--batch-size", "64", "--val-fraction", "0.34", "--seed", "0", "--threads", "1"]
    res = CliRunner().invoke(app, [*args, "--scheduler", client.scheduler.address])
    assert res.exit_code == 0, res.output
    best = json.loads((out / "best_params.json").read_text())
    assert best["trials"]["complete"] + best["trials"]["pruned"] == 2
    assert best["storage"] == default_storage(out)  # the SQLite default in --out, unchanged
    trials = optuna.load_study(study_name="lstm", storage=default_storage(out)).trials
    assert sorted(t.user_attrs["cluster_task"] for t in trials) == [0, 1]
    assert (out / "trials.csv").exists() and (out / "tuning_history.png").exists()

    res = CliRunner().invoke(app, [*args, "--scheduler", "local:two"])
    assert res.exit_code == 2 and "local:two" in " ".join(res.output.split())
    monkeypatch.setattr(_cluster, "connect", functools.partial(_cluster.connect, timeout_s=1))
    res = CliRunner().invoke(app, [*args, "--scheduler", "tcp://127.0.0.1:9"])
    errors = [line for line in res.output.splitlines() if line.startswith("error:")]
    assert res.exit_code == 1 and len(errors) == 1, res.output  # one line, exit 1 (the work failed)
    assert "no Dask scheduler answered at tcp://127.0.0.1:9" in errors[0]
