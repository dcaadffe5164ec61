"""``benchmark`` and ``train`` with the model families: the leaderboard a user reads, on tiny synthetic runs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.run_folders import write_runs
from roadsurface.workflows.benchmark import BENCHMARK_FILE, BenchmarkOptions, benchmark
from roadsurface.workflows.zoo import FAMILIES, resolve_features


@pytest.fixture
def run_dir(tmp_path, tiny_runs):  # type: ignore[no-untyped-def]
    folder = tmp_path / "runs"
    write_runs(tiny_runs, folder)
    return folder


def test_benchmark_writes_a_leaderboard_with_intervals_and_baselines(tmp_path, run_dir) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "bench"
    doc = benchmark(BenchmarkOptions(
        out=out, catalogs=("tiny",), runs={"tiny": run_dir}, models=("nw", "logistic", "majority", "speed_only"),
        seeds=(0, 1), thesis_normalisation=("nw",), latency_sample=5, n_boot=200, progress=False))
    names = {e["name"] for e in doc["entries"]}
    assert names == {"nw", "logistic", "majority", "speed_only", "nw (eq. 5.1)"}
    by = {e["name"]: e for e in doc["entries"]}
    # the synthetic surfaces differ by a level on every channel: a real model finds it, the majority cannot
    assert by["logistic"]["accuracy"] == pytest.approx(1.0)
    assert by["majority"]["accuracy"] == pytest.approx(1 / 3, abs=0.01)
    lo, hi = by["majority"]["accuracy_interval"]["low"], by["majority"]["accuracy_interval"]["high"]
    assert lo <= 1 / 3 + 1e-9 <= hi and hi > lo  # resampled over the 3 test runs: a wide interval
    assert by["logistic"]["mu_rmse"] is not None and by["logistic"]["mu_coverage"] is not None
    assert doc["protocol"]["test_windows_built_before_evaluation"] == 0
    assert doc["paired_differences"] and doc["paired_differences"][0]["table"] == "tiny test runs, trained on tiny"
    board = json.loads((out / "leaderboard.json").read_text())
    assert all("name" in e and "accuracy" in e for e in board)
    md = (out / "leaderboard.md").read_text()
    assert "tiny test runs, trained on tiny" in md and "eq. 5.1" in md
    assert (out / "leaderboard.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / BENCHMARK_FILE).exists()
    saved = list((out / "models" / "tiny").glob("*/seed0/model.json"))
    assert len(saved) == 5
    assert (out / "models" / "tiny" / "logistic" / "seed0" / "conformal.npz").exists()
    # an earlier benchmark is never replaced silently
    with pytest.raises(OSError, match="--force"):
        benchmark(BenchmarkOptions(out=out, catalogs=("tiny",), runs={"tiny": run_dir}, models=("majority",),
                                   seeds=(0,), progress=False))


def test_bad_options_are_refused_before_any_work(tmp_path, run_dir) -> None:  # type: ignore[no-untyped-def]
    runner = CliRunner()
    res = runner.invoke(app, ["benchmark", "--out", str(tmp_path / "b"), "--catalog", "tiny", "--runs",
                              f"tiny={run_dir}", "--models", "nw,gpt"])
    assert res.exit_code == 2 and "unknown model 'gpt'" in res.output
    res = runner.invoke(app, ["benchmark", "--out", str(tmp_path / "b"), "--catalog", "tiny", "--runs", "tiny"])
    assert res.exit_code == 2 and "CATALOG=FOLDER" in res.output
    assert not (tmp_path / "b").exists()


def test_a_feature_set_a_model_does_not_take_is_refused_naming_both(tmp_path, run_dir) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=r"lstm.*derived|derived.*lstm"):
        resolve_features("lstm", "derived")
    res = CliRunner().invoke(app, ["train", "--model", "nw", "--features", "both", "--runs", str(run_dir),
                                   "--out", str(tmp_path / "m")])
    assert res.exit_code == 2 and "nw" in res.output and "both" in res.output
    assert not (tmp_path / "m").exists()


def test_train_saves_a_zoo_model_with_its_mu_interval(tmp_path, run_dir) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "m"
    res = CliRunner().invoke(app, ["train", "--model", "logistic", "--features", "raw", "--runs", str(run_dir),
                                   "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    rec = json.loads((out / "training_run.json").read_text())
    assert rec["hyperparameters"]["features"] == "raw"
    from roadsurface.models.bundle import load_bundle
    from roadsurface.models.conformal import load_conformal_mu

    bundle = load_bundle(out)
    assert type(bundle.model).__name__ == "LogisticWindowClassifier"
    assert load_conformal_mu(out) is not None
    res = CliRunner().invoke(app, ["evaluate", "--model", str(out), "--runs", str(run_dir), "--out",
                                   str(tmp_path / "ev"), "--no-progress", "--no-measurement-plots"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "ev" / "results.json").read_text())
    summary = doc["summary"]["logistic"]
    assert summary["accuracy"] == pytest.approx(1.0)
    assert summary["mu"]["rmse"] < 0.2 and 0.0 <= summary["mu"]["coverage"] <= 1.0
    lo, hi = summary["accuracy_interval"]["low"], summary["accuracy_interval"]["high"]
    assert lo <= summary["accuracy"] <= hi


def test_every_family_has_a_default_feature_set_it_supports() -> None:
    for name, fam in FAMILIES.items():
        assert fam.default_features in fam.feature_sets, name
        assert resolve_features(name, None) == fam.default_features
    assert np.all([FAMILIES[b].baseline for b in ("majority", "speed_only")])


def test_study_features_writes_its_table_and_figure(tmp_path, run_dir) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "study"
    res = CliRunner().invoke(app, ["study", "features", "--runs", str(run_dir), "--out", str(out), "--models",
                                   "logistic", "--max-steps", "2", "--repeats", "2", "--no-progress"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "feature_study.json").read_text())
    # every channel of the synthetic runs carries the surface level: eq. 6.1 is strongly positive for each
    assert all(doc["pearson_mu"][c] > 0.8 for c in ("AVz", "Ax_SM", "Vx_SM"))
    assert doc["meta"]["scored_on"].startswith("validation runs")
    assert len(doc["subset_search"]["path"]) == 3
    assert (out / "feature_study.png").read_bytes()[:4] == b"\x89PNG"
    assert "strongest eq. 6.1 correlation" in res.output


def test_large_window_sets_are_predicted_in_bounded_chunks() -> None:
    from roadsurface.evaluation.scoring import in_chunks

    sizes: list[int] = []

    def model(x: np.ndarray) -> np.ndarray:
        sizes.append(len(x))
        return x[:, 0] * 2

    X = np.arange(25, dtype=float).reshape(25, 1)
    np.testing.assert_array_equal(in_chunks(model, X, size=10), X[:, 0] * 2)
    assert sizes == [10, 10, 5]  # memory is bounded by the chunk, whatever the number of windows
