"""End to end: ``roadsurface pendulum --quick`` (Tables 3.5 and 4.3), one run shared by the tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.models import load_model
from roadsurface.pendulum.datasets import TEST_INITIAL_STATE, load_saved_arrays, make_windows
from roadsurface.pendulum.report import (
    ESTIMATE_FIGURES,
    MEASUREMENT_FIGURES,
    TRAINING_FRICTION_FIGURE,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("pendulum") / "study"
    result = CliRunner().invoke(app, ["pendulum", "--quick", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "RMSE" in result.output
    return out, json.loads((out / "results.json").read_text())


def test_results_json_has_the_metrics_of_both_models(quick_run: tuple[Path, dict[str, Any]]) -> None:
    _, res = quick_run
    assert res["quick"] is True and res["rmse_units"].startswith("N")
    for name in ("lstm", "nadaraya_watson", "nadaraya_watson_alternative"):
        r = res[name]
        for key in ("rmse", "train_seconds", "storage_bytes", "mean_predict_seconds"):
            assert isinstance(r[key], int | float) and r[key] >= 0, (name, key)
        assert r["n_queries"] == 490 and r["n_answered"] + r["n_no_neighbour"] == 490
        assert r["storage_bytes"] > 1000
    assert res["lstm"]["n_no_neighbour"] == 0
    assert res["thesis"]["lstm"]["rmse"] == 5.623 and res["thesis"]["nadaraya_watson"]["rmse"] == 3.794
    assert res["thesis"]["nadaraya_watson"]["storage_bytes"] == 312_000
    assert res["nadaraya_watson"]["threshold_reading"] == "squared"
    assert res["nadaraya_watson_alternative"]["radius"] == pytest.approx(0.63)


def test_both_estimators_beat_the_training_mean_baseline(quick_run: tuple[Path, dict[str, Any]]) -> None:
    _, res = quick_run
    base = res["baseline_mean_rmse"]
    assert res["lstm"]["rmse"] < 0.9 * base
    assert res["nadaraya_watson"]["rmse"] < 0.9 * base
    assert res["nadaraya_watson"]["rmse_answered"] < 0.9 * base


def test_datasets_are_24_by_500_and_the_baseline_is_recomputable(quick_run: tuple[Path, dict[str, Any]]) -> None:
    out, res = quick_run
    d = load_saved_arrays(out / "datasets.npz")
    assert d["train_raw"].shape == (24, 500, 3) and d["train_friction"].shape == (24, 500)
    assert d["train_states"].shape == (24, 500, 4) and d["test_raw"].shape == (500, 3)
    np.testing.assert_allclose(d["train_t"][0, [0, -1]], [0.001, 0.5])
    assert d["train_schedule"].tolist() == ["constant"] * 12 + ["time_varying"] * 12
    assert len({tuple(s) for s in d["train_initial_states"].round(12)}) == 24
    np.testing.assert_array_equal(d["test_initial_state"], np.array(TEST_INITIAL_STATE))
    np.testing.assert_array_equal(d["normaliser_max"], d["train_raw"].reshape(-1, 3).max(axis=0))
    # baseline = mean of the 11,760 next-step labels, scored on the 490 test labels
    y_train = d["train_friction"][:, 10:].ravel()
    y_test = d["test_friction"][10:]
    assert y_train.size == 11760 and y_test.size == 490
    base = float(np.sqrt(np.mean((y_test - y_train.mean()) ** 2)))
    assert base == pytest.approx(res["baseline_mean_rmse"], rel=1e-12)


def test_saved_models_reproduce_the_reported_rmse(quick_run: tuple[Path, dict[str, Any]]) -> None:
    out, res = quick_run
    z = load_saved_arrays(out / "datasets.npz")
    X, y, _ = make_windows(z["test_measured"], z["test_friction"], z["test_t"], 10)
    fallback = float(z["train_friction"][:, 10:].mean())
    lstm = load_model(out / "models" / "lstm")
    pred = lstm.predict(X.astype(np.float32))
    assert float(np.sqrt(np.mean((pred - y) ** 2))) == pytest.approx(res["lstm"]["rmse"], rel=1e-5)
    nw = load_model(out / "models" / "nadaraya_watson")
    raw = nw.predict(X.astype(np.float32))
    assert int(np.isnan(raw).sum()) == res["nadaraya_watson"]["n_no_neighbour"]
    filled = np.where(np.isnan(raw), fallback, raw)
    assert float(np.sqrt(np.mean((filled - y) ** 2))) == pytest.approx(res["nadaraya_watson"]["rmse"], rel=1e-6)


def test_report_has_both_tables_and_the_figures(quick_run: tuple[Path, dict[str, Any]]) -> None:
    out, res = quick_run
    report = (out / "report.md").read_text()
    assert "Table 3.5" in report and "Table 4.3" in report
    assert "5.623" in report and "3.794" in report and f"{res['lstm']['rmse']:.3f}" in report
    figures = [*MEASUREMENT_FIGURES.values(), *ESTIMATE_FIGURES.values(), TRAINING_FRICTION_FIGURE]
    for name in figures:
        path = out / name
        assert path.read_bytes()[:8] == PNG_MAGIC, name
        assert path.stat().st_size > 10_000, name  # a drawn figure, not an empty canvas
        assert f"({name})" in report


def test_existing_results_are_not_overwritten_without_force(quick_run: tuple[Path, dict[str, Any]]) -> None:
    out, _ = quick_run
    before = (out / "results.json").read_bytes()
    result = CliRunner().invoke(app, ["pendulum", "--quick", "--out", str(out)])
    assert result.exit_code == 2
    assert "--force" in result.output
    assert (out / "results.json").read_bytes() == before
