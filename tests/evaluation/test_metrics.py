"""Metrics on known arrays and on the thesis's own per-run counts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roadsurface.evaluation.metrics import (
    NO_ESTIMATE,
    RunScore,
    accuracy,
    accuracy_excluding,
    confusion_matrix,
    per_run_scores,
    pooled_accuracy,
    prediction_counts,
)
from roadsurface.evaluation.reference import load_reference


def test_accuracy_and_confusion_matrix_on_known_arrays():
    y_true = np.array([0, 0, 0, 1, 1, 2, 2, 2])
    y_pred = np.array([0, 1, 0, 1, 2, 2, 2, NO_ESTIMATE])
    assert accuracy(y_true, y_pred) == pytest.approx(5 / 8)
    cm = confusion_matrix(y_true, y_pred)
    assert cm.tolist() == [[2, 1, 0, 0], [0, 1, 1, 0], [0, 0, 2, 1]]
    assert cm.sum() == 8 and np.trace(cm[:, :3]) == 5
    assert prediction_counts(y_pred) == {"ice": 2, "wet": 2, "dry": 3, "none": 1}
    assert math.isnan(accuracy([], []))


def test_bad_labels_are_refused_with_their_values():
    with pytest.raises(ValueError, match="outside 0..2"):
        accuracy([0, 3], [0, 0])
    with pytest.raises(ValueError, match="y_pred has 1"):
        accuracy([0, 1], [0])
    with pytest.raises(ValueError, match="integer"):
        accuracy([0.5], [0])


def test_per_run_scores_in_given_order():
    ids = np.array(["b", "a", "a", "b", "b"])
    scores = per_run_scores(ids, [1, 0, 0, 1, 1], [1, 0, 2, 0, 1], order=["a", "b"])
    assert [(s.run_id, s.correct, s.queries) for s in scores] == [("a", 1, 2), ("b", 2, 3)]
    assert scores[1].accuracy == pytest.approx(2 / 3)
    assert scores[0].predicted == {"ice": 1, "wet": 0, "dry": 1, "none": 0}
    with pytest.raises(ValueError, match="'c' has no queries"):
        per_run_scores(ids, [1] * 5, [1] * 5, order=["c"])


def test_thesis_counts_give_table_5_10_figures():
    """Pooled over the thesis's per-run counts: 2321/2575 (LSTM), 2149/2575 and 1979/2143 (NW)."""
    ref = load_reference()
    maneuvers = {str(r.index): r.maneuver for r in ref.runs}
    lstm = [RunScore(str(r.index), r.queries, r.lstm_correct, {}) for r in ref.runs]
    nw = [RunScore(str(r.index), r.queries, r.nw_correct, {}) for r in ref.runs]
    assert pooled_accuracy(lstm)[:2] == (2321, 2575)
    assert round(pooled_accuracy(lstm)[2], 4) == 0.9014
    assert pooled_accuracy(nw)[:2] == (2149, 2575)
    c, q, acc = accuracy_excluding(nw, maneuvers)
    assert (c, q) == (1979, 2143)
    assert acc == pytest.approx(0.9234, abs=1e-4)  # 0.92347; the thesis prints 92.34 % (truncated)
