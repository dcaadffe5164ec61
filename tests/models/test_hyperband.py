"""Hyperband tuning: Table 5.6's search space, pruning, shared and resumable studies."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

from roadsurface.models.hyperband import (
    L1_CHOICES,
    best_params,
    default_storage,
    make_study,
    suggest_params,
    tune,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)


def tiny_data(seed: int = 0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    templates = np.random.default_rng(100).normal(size=(3, 10, 15))
    y = rng.integers(0, 3, 90)
    X = (0.5 * templates[y] + 0.5 * rng.normal(size=(90, 10, 15))).astype(np.float32)
    return X[:60], y[:60], X[60:], y[60:]


def test_search_space_is_table_5_6() -> None:
    fixed = {"n_layers": 10, **{f"units_{k}": 5 * (k + 1) for k in range(10)}, "dropout": 0.5, "l1": 1e-4}
    trial = optuna.trial.FixedTrial(fixed)
    params = suggest_params(trial)
    assert params == {"hidden_sizes": tuple(range(5, 55, 5)), "dropout": 0.5, "l1": 1e-4}
    d = trial.distributions
    assert d["units_0"] == IntDistribution(5, 150, step=5)
    assert d["dropout"] == FloatDistribution(0.1, 0.8, step=0.1)
    assert d["l1"] == CategoricalDistribution(list(L1_CHOICES))
    assert L1_CHOICES == (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
    fresh = optuna.create_study().ask()
    suggest_params(fresh)
    assert fresh.distributions["n_layers"] == IntDistribution(1, 10)


def test_pruner_is_hyperband(tmp_path: Path) -> None:
    study = make_study(default_storage(tmp_path), "s", min_epochs=1, max_epochs=9)
    assert isinstance(study.pruner, optuna.pruners.HyperbandPruner)
    assert study.direction == optuna.study.StudyDirection.MAXIMIZE
    with pytest.raises(ValueError, match="min_epochs"):
        make_study(default_storage(tmp_path), "s", min_epochs=5, max_epochs=2)


def test_study_resumes_and_reports_best(tmp_path: Path) -> None:
    storage = default_storage(tmp_path)
    Xtr, ytr, Xva, yva = tiny_data()
    tune(Xtr, ytr, Xva, yva, storage, "resume", n_trials=2, max_epochs=2, batch_size=64, seed=1)
    study = tune(Xtr, ytr, Xva, yva, storage, "resume", n_trials=1, max_epochs=2, batch_size=64, seed=2)
    assert len(study.trials) == 3  # the second call continued the stored study
    for t in study.trials:
        if t.state == optuna.trial.TrialState.COMPLETE:
            assert t.value == max(t.intermediate_values.values())
    best = best_params(study, storage)
    assert 1 <= len(best["hidden_sizes"]) <= 10
    assert best["val_accuracy"] == study.best_value
    assert best["trials"]["complete"] + best["trials"]["pruned"] == 3


def test_objective_prunes_when_the_pruner_says_so() -> None:
    from roadsurface.models.hyperband import HyperbandObjective

    Xtr, ytr, Xva, yva = tiny_data()
    study = optuna.create_study(direction="maximize", pruner=optuna.pruners.ThresholdPruner(lower=1.01))
    study.optimize(HyperbandObjective(Xtr, ytr, Xva, yva, max_epochs=5, batch_size=64), n_trials=1)
    trial = study.trials[0]
    assert trial.state == optuna.trial.TrialState.PRUNED
    assert trial.user_attrs["epochs"] == 1 and list(trial.intermediate_values) == [1]


WORKER = textwrap.dedent(
    """
    import sys, numpy as np, optuna, torch
    torch.set_num_threads(1)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sys.path.insert(0, {tests!r})
    from test_hyperband import tiny_data
    from roadsurface.models.hyperband import tune
    Xtr, ytr, Xva, yva = tiny_data()
    tune(Xtr, ytr, Xva, yva, {storage!r}, "shared", n_trials=2, max_epochs=2, batch_size=64,
         seed=int(sys.argv[1]))
    """
)


def test_two_worker_processes_share_one_study(tmp_path: Path) -> None:
    storage = default_storage(tmp_path)
    make_study(storage, "shared", max_epochs=2)  # create it once, as `roadsurface tune` does
    code = WORKER.format(tests=str(Path(__file__).parent), storage=storage)
    procs = [subprocess.Popen([sys.executable, "-c", code, str(seed)], stderr=subprocess.PIPE, text=True)
             for seed in (11, 12)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    study = optuna.load_study(study_name="shared", storage=storage)
    assert len(study.trials) == 4
    workers = {t.user_attrs["worker"].split(":")[-1] for t in study.trials}
    assert workers == {str(p.pid) for p in procs}


def _write_tiny_runs(folder: Path) -> None:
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


def test_tune_command_writes_best_params(tmp_path: Path) -> None:
    import json

    from typer.testing import CliRunner

    from roadsurface.cli import app

    _write_tiny_runs(tmp_path / "runs")
    args = ["tune", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "tune"), "--trials", "1",
            "--max-epochs", "2", "--batch-size", "64", "--val-fraction", "0.34", "--seed", "0"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    best = json.loads((tmp_path / "tune" / "best_params.json").read_text())
    assert best["study"] == "lstm" and best["trials"]["complete"] == 1
    assert best["storage"].startswith("sqlite:///") and (tmp_path / "tune" / "study.db").exists()
    assert (tmp_path / "tune" / "tuning_history.png").stat().st_size > 1000
    res = CliRunner().invoke(app, args)  # resumes the same study
    assert res.exit_code == 0, res.output
    best = json.loads((tmp_path / "tune" / "best_params.json").read_text())
    assert best["trials"]["complete"] + best["trials"]["pruned"] == 2
    res = CliRunner().invoke(app, [*args, "--study", "other"])
    assert res.exit_code == 2 and "--force" in " ".join(res.output.split())
    res = CliRunner().invoke(app, ["tune", "--runs", str(tmp_path / "nowhere"), "--out", str(tmp_path / "t2")])
    assert res.exit_code == 2 and "nowhere" in " ".join(res.output.split())
