"""scikit-learn conformance of the K-NN and Nadaraya-Watson estimators (``parametrize_with_checks``).

Every check of the installed scikit-learn (1.9.1) runs on the default
estimators; the only one expected to fail is listed in
:func:`expected_failed_checks` with its reason.

Check counts, ``check_estimator(est, on_fail=None)`` with scikit-learn 1.9.1
(passed / failed / skipped of all checks, a check run with several data
variants counted once per variant):

===========================  =====  ===============  ===========================
estimator                    total  before           after
===========================  =====  ===============  ===========================
KNNClassifier                55     39 / 15 / 1      51 / 3 (expected) / 1
KNNRegressor                 52     40 / 11 / 1      51 / 0 / 1
NadarayaWatsonClassifier     55     38 / 16 / 1      54 / 0 / 1
NadarayaWatsonRegressor      52     40 / 11 / 1      51 / 0 / 1
===========================  =====  ===============  ===========================

Before: 3-D-window validation with messages of its own (n_features, complex,
object, sparse, empty, 1-D and 1-sample inputs; a column-vector or missing
``y``; continuous targets taken as classes) and, for the Nadaraya-Watson
classifier, labels limited to the surfaces 0, 1, 2, ``classes_`` always
``[0, 1, 2]`` and ``predict`` by Table 5.8 rather than the probabilities.

Skipped (all four): ``check_array_api_input`` - scikit-learn runs it only with
``SCIPY_ARRAY_API=1`` and an array-API library; the estimators compute in NumPy.

The Nadaraya-Watson classifier's Sec. 5.3 mode needs ``mu`` in ``fit``, which
the checks cannot pass: fitted without ``mu`` it is the kernel-weighted vote
over any labels (``classes_`` = the sorted labels, ``predict`` = the most
probable class), and the checks test that mode. The ``mu`` mode is tested in
tests/models/test_nadaraya_watson.py.
"""

from __future__ import annotations

from typing import Any

from sklearn.utils.estimator_checks import check_classifiers_train, parametrize_with_checks

from roadsurface.models.neighbors.knn import KNNClassifier, KNNRegressor
from roadsurface.models.neighbors.nadaraya_watson import (
    NadarayaWatsonClassifier,
    NadarayaWatsonRegressor,
)

ESTIMATORS = [KNNClassifier(), KNNRegressor(), NadarayaWatsonClassifier(), NadarayaWatsonRegressor()]

#: checks that cannot apply, with the reason, per estimator class
EXPECTED_FAILED: dict[type, dict[str, str]] = {
    KNNClassifier: {
        "check_classifiers_train": (
            "asserts predict == argmax(predict_proba) on every sample; predict_proba is the vote share "
            "and a vote tie goes to the tied class whose nearest member is closest (documented rule, "
            "tests/models/test_knn.py), while argmax takes the first tied class: 1 of the check's 300 "
            "samples is such a tie (K = 5, 3 classes). The rest of the check passes with K = 1 "
            "(no ties), see test_knn_classifier_passes_the_train_check_without_vote_ties."
        ),
    },
}


def expected_failed_checks(estimator: Any) -> dict[str, str]:
    """``{check name: reason}`` of the checks that cannot apply to ``estimator``."""
    return EXPECTED_FAILED.get(type(estimator), {})


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=expected_failed_checks)
def test_sklearn_compatible_estimator(estimator, check):
    check(estimator)


def test_knn_classifier_passes_the_train_check_without_vote_ties():
    check_classifiers_train("KNNClassifier", KNNClassifier(n_neighbors=1))
    check_classifiers_train("KNNClassifier", KNNClassifier(n_neighbors=1), readonly_memmap=True)
