"""scikit-learn conformance of LSTMClassifier and LSTMRegressor (``check_estimator``'s checks).

Check counts (scikit-learn 1.9.1; "passed of all checks"):

* before (``roadsurface/models/lstm.py``, 3-D windows only, integer labels
  only, ``RuntimeError`` when unfitted, ONNX session cached on first predict):
  LSTMClassifier 16 of 55 (38 failed, 1 skipped), LSTMRegressor 14 of 52
  (37 failed, 1 skipped).
* after, with the instances below: LSTMClassifier 54 of 55, LSTMRegressor 52
  of 53 (the regressor's multi-output tag adds one check); the one not passed
  is ``check_array_api_input``, which scikit-learn itself skips unless
  ``SCIPY_ARRAY_API=1`` is set (it passes when set).
* after, with default parameters: LSTMClassifier 51 of 55 - the three
  ``check_classifiers_train`` runs miss their 0.83 training accuracy because
  the ``"fast"`` preset does 15 steps of batch 512 on 200 samples, a training
  budget and not a conformance matter - and LSTMRegressor 52 of 53 (but two
  minutes: 100 epochs of batch 15 per fit).

Hence the check-specific parameters: the thesis preset's constant-rate Adam
with a higher rate for 10 epochs of batch 32, a small network, no dropout and
no L1 (training accuracy about 0.92 and R^2 about 0.81 on the checks' data
against the required 0.83 and 0.5). No check needs to be excused: the
``EXPECTED_FAILED`` table is empty and stays the place to list one, with its
reason, should a check not apply.
"""

from __future__ import annotations

from typing import Any

from sklearn.utils.estimator_checks import parametrize_with_checks

from roadsurface.models.neural import LSTMClassifier, LSTMRegressor

CHECK_PARAMS: dict[str, Any] = dict(preset="thesis", epochs=10, batch_size=32, learning_rate=1e-2)

ESTIMATORS = [
    LSTMClassifier(hidden_sizes=(16,), dropout=0.0, l1=0.0, **CHECK_PARAMS),
    LSTMRegressor(**CHECK_PARAMS),
]

EXPECTED_FAILED: dict[str, dict[str, str]] = {
    "LSTMClassifier": {},
    "LSTMRegressor": {},
}
"""Per estimator class, ``{check name: why it cannot apply}``."""


def expected_failed_checks(estimator: Any) -> dict[str, str]:
    return EXPECTED_FAILED.get(type(estimator).__name__, {})


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=expected_failed_checks)
def test_sklearn_conformance(estimator: Any, check: Any) -> None:
    check(estimator)
