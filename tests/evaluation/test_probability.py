"""Probability metrics against scikit-learn and hand computations; the results / report probability section."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import brier_score_loss, f1_score, recall_score
from sklearn.metrics import log_loss as sk_log_loss

from roadsurface.evaluation.probability import (
    brier_score,
    expected_calibration_error,
    log_loss,
    macro_f1,
    per_surface_recall,
    probability_scores,
    reliability_curve,
)
from roadsurface.evaluation.results import (
    ModelEvaluation,
    ResultsSchemaError,
    RunInfo,
    build_results,
    validate_results,
)
from roadsurface.models.calibration import Calibration


def _random_proba(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = rng.dirichlet([0.7, 0.7, 0.7], size=n)
    return p, rng.integers(0, 3, n)


def test_ece_and_reliability_by_hand():
    # bins of width 0.1, right-closed: 0.95 and 0.92 in (0.9, 1], 0.6 in (0.5, 0.6], 0.4 in (0.3, 0.4]
    p = np.array([[0.95, 0.03, 0.02], [0.92, 0.04, 0.04], [0.6, 0.3, 0.1], [0.3, 0.3, 0.4], [0.3, 0.3, 0.4]])
    y = np.array([0, 1, 0, 2, 1])  # right, wrong, right, right, wrong
    c = reliability_curve(p, y)
    assert c.count.tolist() == [0, 0, 0, 2, 0, 1, 0, 0, 0, 2]
    assert c.confidence[9] == pytest.approx(0.935) and c.accuracy[9] == 0.5
    assert c.confidence[3] == pytest.approx(0.4) and c.accuracy[3] == 0.5
    assert np.isnan(c.confidence[0]) and c.to_dict()["confidence"][0] is None
    ece = (2 * abs(0.5 - 0.935) + 1 * abs(1 - 0.6) + 2 * abs(0.5 - 0.4)) / 5
    assert expected_calibration_error(p, y) == pytest.approx(ece)
    # edges: 0.3 exactly goes to (0.2, 0.3], 1.0 to the last bin
    edge = reliability_curve([[0.3, 0.3, 0.4], [1.0, 0.0, 0.0]], [2, 0], n_bins=10)
    assert edge.count.tolist() == [0, 0, 0, 1, 0, 0, 0, 0, 0, 1]
    assert reliability_curve([[0.3, 0.35, 0.35]], [0], n_bins=10).count.tolist()[3] == 1
    with pytest.raises(ValueError, match="n_bins"):
        reliability_curve(p, y, n_bins=0)


def test_ece_of_calibrated_and_over_confident_models():
    rng = np.random.default_rng(3)
    p, _ = _random_proba(20000, seed=3)
    y = (rng.random(20000)[:, None] > np.cumsum(p, axis=1)).sum(axis=1)  # labels drawn from p itself
    assert expected_calibration_error(p, y) < 0.02
    sure = np.tile([0.9, 0.05, 0.05], (1000, 1))
    y = np.where(np.arange(1000) < 600, 0, 1)  # 90 % sure, right 60 % of the time
    assert expected_calibration_error(sure, y) == pytest.approx(0.3)


def test_brier_and_log_loss_match_scikit_learn():
    p, y = _random_proba(500)
    assert brier_score(p, y) == pytest.approx(brier_score_loss(y, p, labels=[0, 1, 2]), rel=1e-12)
    assert log_loss(p, y) == pytest.approx(sk_log_loss(y, p, labels=[0, 1, 2]), rel=1e-12)
    # zero probability of the true class: both clip at the float64 epsilon
    hard = np.eye(3)[[0, 1, 2, 0]]
    yh = np.array([0, 1, 2, 1])
    assert log_loss(hard, yh) == pytest.approx(sk_log_loss(yh, hard, labels=[0, 1, 2]), rel=1e-9)
    assert log_loss(hard, yh) == pytest.approx(-np.log(np.finfo(float).eps) / 4)
    # two classes only: the multi-class Brier score is twice scikit-learn's binary one
    a = np.random.default_rng(1).random(50)
    yb = (np.random.default_rng(2).random(50) < 0.5).astype(int)
    two = np.column_stack([1 - a, a, np.zeros(50)])
    assert brier_score(two, yb) == pytest.approx(2 * brier_score_loss(yb, a))
    assert brier_score([[1.0, 0.0, 0.0]], [1]) == 2.0  # the worst case


def test_nan_rows_are_dropped_and_counted():
    p, y = _random_proba(40)
    with_nan = np.vstack([p, np.full((3, 3), np.nan)])
    y_all = np.concatenate([y, [0, 1, 2]])
    for f in (expected_calibration_error, brier_score, log_loss):
        assert f(with_nan, y_all) == pytest.approx(f(p, y))
    s = probability_scores(with_nan, y_all)
    assert (s["windows"], s["no_estimate"]) == (40, 3) and sum(s["reliability"]["count"]) == 40
    assert s["accuracy"] == pytest.approx(np.mean(p.argmax(axis=1) == y))
    empty = probability_scores(np.full((2, 3), np.nan), [0, 1])
    assert empty["ece"] is None and empty["brier"] is None and empty["windows"] == 0
    with pytest.raises(ValueError, match="outside"):
        brier_score([[1.5, -0.5, 0.0]], [0])
    with pytest.raises(ValueError, match="y has 1 labels but proba has 2 rows"):
        log_loss(p[:2], [0])


def test_recall_and_macro_f1_match_scikit_learn():
    rng = np.random.default_rng(5)
    y = rng.integers(0, 3, 300)
    pred = np.where(rng.random(300) < 0.7, y, rng.integers(-1, 3, 300))  # -1: no estimate
    rec = per_surface_recall(y, pred)
    sk = recall_score(y, pred, labels=[0, 1, 2], average=None, zero_division=0)
    assert [rec["ice"], rec["wet"], rec["dry"]] == pytest.approx(sk.tolist())
    assert macro_f1(y, pred) == pytest.approx(f1_score(y, pred, labels=[0, 1, 2], average="macro", zero_division=0))
    # a surface absent from y_true is left out of the mean (and has recall None)
    y2, p2 = np.array([0, 0, 2, 2]), np.array([0, 1, 2, 2])
    assert per_surface_recall(y2, p2)["wet"] is None
    assert macro_f1(y2, p2) == pytest.approx(f1_score(y2, p2, labels=[0, 2], average="macro", zero_division=0))


class _Fixed:
    """A stand-in classifier: predicts a fixed over-confident probability per window."""

    classes_ = np.array([0, 1, 2])

    def __init__(self, proba: np.ndarray) -> None:
        self.proba = proba

    def predict_proba(self, X):
        return self.proba[X[:, 0, 0].astype(int)]

    def predict(self, X):
        return self.predict_proba(X).argmax(axis=1)


def test_results_and_report_carry_raw_and_calibrated_probabilities(tmp_path):
    from roadsurface.data.windows import WindowSet
    from roadsurface.evaluation.figures import has_calibrated_probabilities, plot_reliability
    from roadsurface.evaluation.report import render_markdown
    from roadsurface.evaluation.scoring import evaluate_model

    n = 60
    rng = np.random.default_rng(0)
    y = rng.integers(0, 3, n)
    proba = np.full((n, 3), 0.02)
    pred = np.where(rng.random(n) < 0.7, y, (y + 1) % 3)
    proba[np.arange(n), pred] = 0.96
    samples = np.zeros((n, 15), dtype=np.float32)
    samples[:, 0] = np.arange(n)
    windows = WindowSet(samples, np.arange(n), 1, y, np.zeros(n), np.full(n, "r"), np.arange(n) * 0.1)
    cal = Calibration(temperature=3.0, n_windows=10, run_ids=("v",), source="test")
    ev = evaluate_model(_Fixed(proba), "lstm", windows, kind="lstm_classifier", train_seconds=1.0,
                        storage_bytes=1, progress=False, calibration=cal)
    np.testing.assert_allclose(ev.proba_calibrated, cal.transform(proba))
    doc = build_results([ev], [RunInfo("r", "ice", "straight", 100.0)], {"cpu_model": "x"})
    sec = doc["summary"]["lstm"]["probability"]
    assert sec["raw"]["ece"] == pytest.approx(expected_calibration_error(proba, y))
    assert sec["calibrated"]["ece"] == pytest.approx(expected_calibration_error(cal.transform(proba), y))
    assert sec["calibrated"]["ece"] < sec["raw"]["ece"]  # softened towards its 70 % accuracy
    assert sec["raw"]["brier"] == pytest.approx(brier_score_loss(y, proba, labels=[0, 1, 2]))
    assert sec["calibration"]["temperature"] == 3.0 and sec["calibration"]["run_ids"] == ["v"]
    assert doc["summary"]["lstm"]["macro_f1"] == pytest.approx(f1_score(y, pred, average="macro"))
    validate_results(doc)
    bad = {**doc, "summary": {"lstm": {**doc["summary"]["lstm"], "probability": {**sec, "raw": {**sec["raw"], "windows": 5}}}}}
    with pytest.raises(ResultsSchemaError, match=r"summary\.lstm\.probability\.raw: windows 5"):
        validate_results(bad)
    fig = plot_reliability(doc, tmp_path / "reliability.png")
    assert fig.read_bytes()[:4] == b"\x89PNG" and fig.stat().st_size > 10_000
    text = render_markdown(doc, (), reliability_figure=has_calibrated_probabilities(doc))
    assert "## Probabilities and calibration" in text and "figures/reliability.png" in text
    assert f"{sec['raw']['ece']:.3f} -> {sec['calibrated']['ece']:.3f}" in text
    # without a calibration: raw scores only, no reliability figure
    plain = ModelEvaluation("nw", "nadaraya_watson", y, pred, np.full(n, "r"), np.full(n, np.nan), 0.1, proba=proba)
    doc2 = build_results([plain], [RunInfo("r", "ice", "straight", 100.0)], {"cpu_model": "x"})
    assert doc2["summary"]["nw"]["probability"]["calibrated"] is None
    assert not has_calibrated_probabilities(doc2)  # write_report draws no reliability.png for it
    assert "figures/reliability.png" not in render_markdown(doc2, (), has_calibrated_probabilities(doc2))
