"""scikit-learn conformance of the zoo's classifiers (``parametrize_with_checks``).

Every check of the installed scikit-learn (1.9.1) runs on the instances
below; none is expected to fail (the ``EXPECTED_FAILED`` table is empty and
is the place to list one, with its reason). ``check_array_api_input`` is
skipped by scikit-learn itself unless ``SCIPY_ARRAY_API=1`` is set (the
models compute in NumPy / PyTorch / LightGBM).

The checks pass generic 2-D data (``(n, d)``, ``d`` mostly not a multiple of
15), which the zoo reads as plain feature columns (``features="raw"``; see
:mod:`roadsurface.models.zoo._common`):

* :class:`LogisticWindowClassifier` and :class:`MajorityClassifier` with
  their defaults; :class:`MajorityClassifier` carries the ``poor_score`` tag
  (as scikit-learn's ``DummyClassifier``), so ``check_classifiers_train``
  does not ask it for 83 % training accuracy;
* :class:`LightGBMClassifier` with ``features="raw"`` (its default ``"both"``
  needs the 15 named channels: on generic columns it raises a ``ValueError``
  naming the model and the feature set, tested in test_zoo.py),
  ``min_child_samples=5`` (the checks fit as few as 15 samples) and 20
  rounds for speed;
* :class:`CNN1DClassifier` with ``features="raw"`` (as LightGBM) reads
  ``(n, d)`` as windows of one step of ``d`` channels, so ``kernel_size=1``; a small, fast schedule (8 filters, 8
  full-batch epochs at a step of 0.1) keeps the whole check set to a few
  seconds while ``check_classifiers_train`` still gets its 83 %;
* :class:`EnsembleClassifier` over a small LightGBM and the majority class
  (weights 4 : 1), the cheapest members that reach the training accuracy.

Not run: :class:`SpeedOnlyClassifier`, whose only input is the ``Vx_SM``
channel of a window: on the checks' generic columns it can only refuse
(``ValueError``: "X has 4 columns, not windows of the 15 channels"), so
scikit-learn cannot form its input. Its API (NotFittedError, clone,
string labels, saving) is tested in test_zoo.py.
"""

from __future__ import annotations

from typing import Any

import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from roadsurface.models.zoo import (
    CNN1DClassifier,
    EnsembleClassifier,
    LightGBMClassifier,
    LogisticWindowClassifier,
    MajorityClassifier,
)

ESTIMATORS = [
    LogisticWindowClassifier(),
    LightGBMClassifier(features="raw", n_estimators=20, min_child_samples=5),
    CNN1DClassifier(features="raw", channels=(8,), kernel_size=1, epochs=8, batch_size=512, learning_rate=0.1, dropout=0.0),
    EnsembleClassifier([LightGBMClassifier(features="raw", n_estimators=20, min_child_samples=5),
                        MajorityClassifier()], weights=[4.0, 1.0]),
    MajorityClassifier(),
]

EXPECTED_FAILED: dict[str, dict[str, str]] = {}
"""Per estimator class, ``{check name: why it cannot apply}`` (none)."""


def expected_failed_checks(estimator: Any) -> dict[str, str]:
    return EXPECTED_FAILED.get(type(estimator).__name__, {})


@pytest.mark.filterwarnings("ignore::roadsurface._warn.RoadsurfaceWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")  # the checks' own inf/NaN data
@parametrize_with_checks(ESTIMATORS, expected_failed_checks=expected_failed_checks)
def test_sklearn_conformance(estimator: Any, check: Any) -> None:
    check(estimator)
