"""`roadsurface train` and `roadsurface evaluate` on a tiny synthetic run folder."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.run_folders import write_runs
from roadsurface.evaluation.results import read_results

runner = CliRunner()
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def run_dir(tmp_path, tiny_runs):
    write_runs(tiny_runs, tmp_path / "runs")
    return tmp_path / "runs"


def invoke(*args: str):
    result = runner.invoke(app, list(args))
    return result


def test_train_and_evaluate_nadaraya_watson(tmp_path, run_dir):
    model_dir = tmp_path / "nw"
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(model_dir), "--no-progress")
    assert r.exit_code == 0, r.output
    assert {"model.json", "normaliser.json", "training_run.json"} <= {p.name for p in model_dir.iterdir()}
    rec = json.loads((model_dir / "training_run.json").read_text())
    assert len(rec["train_run_ids"]) + len(rec["val_run_ids"]) == 9  # the 3 test runs are never used
    assert not set(rec["train_run_ids"]) & set(rec["val_run_ids"])
    # refused without --force, exit code 2, nothing changed
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(model_dir), "--no-progress")
    assert r.exit_code == 2 and "--force" in r.output

    out = tmp_path / "eval"
    r = invoke("evaluate", "--model", str(model_dir), "--runs", str(run_dir), "--out", str(out), "--no-progress")
    assert r.exit_code == 0, r.output
    doc = read_results(out / "results.json")
    assert [run["queries"] for run in doc["runs"]] == [21, 21, 21]  # the test runs only, N - 9 each
    # thesis order: Brake In Turn (4th), Side Drift wet (7th), Increasing Speed (10th)
    assert [run["thesis"]["index"] for run in doc["runs"]] == [4, 7, 10]
    s = doc["summary"]["nadaraya_watson"]
    assert s["accuracy"] == 1.0  # the synthetic surfaces are far apart
    assert s["thesis"]["correct"] == 2149 and s["timed_queries"] == 63
    # the thesis on the same three runs: 76/191 + 44/61 + 133/191 (Section 5.3)
    assert (s["thesis_same_runs"]["correct"], s["thesis_same_runs"]["queries"]) == (76 + 44 + 133, 443)
    assert "on the same 3 test runs" in (out / "report.md").read_text()
    assert s["storage_bytes"] > 0 and s["train_seconds"] is not None
    assert (out / "report.md").exists() and (out / "figures" / "accuracy_per_run.png").read_bytes()[:8] == PNG
    assert len(list((out / "figures").glob("measurements_*.png"))) == 3
    r = invoke("evaluate", "--model", str(model_dir), "--runs", str(run_dir), "--out", str(out), "--no-progress")
    assert r.exit_code == 2 and "exists" in r.output
    tuned = tmp_path / "nw_tuned"
    r = invoke("train", "--model", "nw", "--tune", "--runs", str(run_dir), "--out", str(tuned), "--no-progress")
    assert r.exit_code == 0, r.output
    rec = json.loads((tuned / "training_run.json").read_text())
    assert rec["name"] == "nadaraya_watson_tuned"
    assert rec["hyperparameters"]["bandwidth"] == rec["extra"]["tuning"]["bandwidth"]
    assert json.loads((tuned / "model.json").read_text())["config"]["bandwidth"] == rec["hyperparameters"]["bandwidth"]
    r = invoke("evaluate", "--model", str(tmp_path / "missing"), "--runs", str(run_dir), "--out", str(tmp_path / "e2"))
    assert r.exit_code == 2 and "not a saved model" in r.output


def test_train_nadaraya_watson_with_a_chosen_backend(tmp_path, run_dir):
    from roadsurface.models import load_model

    default = tmp_path / "nw"
    ivf = tmp_path / "nw_ivf"
    assert invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(default), "--no-progress").exit_code == 0
    r = invoke("train", "--model", "nw", "--backend", "ivf", "--runs", str(run_dir), "--out", str(ivf), "--no-progress")
    assert r.exit_code == 0, r.output
    rec = json.loads((ivf / "training_run.json").read_text())
    assert rec["hyperparameters"]["backend"] == "ivf"
    a, b = load_model(default), load_model(ivf)
    assert b.backend_.name == "ivf" and a.backend_.name == "brute"  # the tiny set is below auto's threshold
    X = np.random.default_rng(0).normal(size=(20, *a.input_shape_))
    np.testing.assert_array_equal(a.predict_mu(X), b.predict_mu(X))  # exact backends: same predictions
    r = invoke("train", "--model", "nw", "--backend", "kdtree", "--runs", str(run_dir), "--out", str(tmp_path / "m"))
    assert r.exit_code == 2 and "unknown backend 'kdtree'; expected one of" in r.output and "ivf" in r.output


def test_train_and_evaluate_lstm(tmp_path, run_dir):
    torch.set_num_threads(1)
    model_dir = tmp_path / "lstm"
    r = invoke("train", "--model", "lstm", "--runs", str(run_dir), "--out", str(model_dir), "--epochs", "3",
               "--hidden-sizes", "8", "--no-progress")
    assert r.exit_code == 0, r.output
    out = tmp_path / "eval"
    r = invoke("evaluate", "--model", str(model_dir), "--runs", str(run_dir), "--out", str(out), "--split", "test",
               "--latency-sample", "10", "--no-measurement-plots", "--no-progress")
    assert r.exit_code == 0, r.output
    doc = read_results(out / "results.json")
    assert len(doc["runs"]) == 3 and doc["models"]["lstm"]["kind"] == "lstm_classifier"
    s = doc["summary"]["lstm"]
    assert s["timed_queries"] == 10 and s["queries"] == 3 * 21
    assert s["thesis"]["accuracy"] == 0.9014
    assert not list((out / "figures").glob("measurements_*.png"))
    assert len(list((out / "figures").glob("pie_lstm_*.png"))) == 3
    pred = np.load(out / "predictions.npz", allow_pickle=False)
    assert pred["lstm/y_pred"].shape == (s["queries"],)


def test_bad_options_exit_2(tmp_path, run_dir):
    r = invoke("train", "--model", "svm", "--runs", str(run_dir), "--out", str(tmp_path / "m"))
    assert r.exit_code == 2 and "unknown model 'svm'" in r.output and "lightgbm" in r.output
    r = invoke("train", "--model", "nw", "--runs", str(tmp_path / "nope"), "--out", str(tmp_path / "m"))
    assert r.exit_code == 2 and "nope" in r.output
