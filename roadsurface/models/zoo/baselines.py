"""Baselines every report shows beside the models, so that a confound shows.

* :class:`MajorityClassifier` - the most frequent training class for every
  window (``predict_proba`` = the training class shares; ``predict_mu`` = the
  training mean of mu). Any model must beat it.
* :class:`SpeedOnlyClassifier` - multinomial logistic regression on two
  numbers per window: the mean and the maximum of ``Vx_SM`` (km/h, the
  thesis's units). In the thesis catalog the ice runs stop at 120 km/h while
  wet and dry go to 200 km/h, so speed alone beats the majority class; a
  model that scores little above this baseline learnt the catalog, not the
  road (issue 14).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ...data.channels import CHANNEL_NAMES, from_si
from ..features import FeaturePipeline
from ..persistence import ModelFileError, load_npz, register_model, save_npz
from ._common import ZooClassifier
from .tabular import _StandardisedLinear

__all__ = ["MajorityClassifier", "SpeedOnlyClassifier"]

PRIOR_FILE = "majority.npz"
SPEED_CHANNEL = "Vx_SM"
_SPEED = CHANNEL_NAMES.index(SPEED_CHANNEL)


@register_model("majority_classifier")
class MajorityClassifier(ZooClassifier):
    """The most frequent training class for every window (the floor of every report).

    ``X`` is checked as by every model (windows ``(n, W, 15)``, flattened
    windows, or generic columns) but its values are not used.

    Parameters
    ----------
    normaliser : roadsurface.data.windows.Normaliser, optional
        Saved with the model, as every model's (not used).

    Attributes
    ----------
    classes_ : ndarray
        Sorted training labels.
    class_prior_ : ndarray of shape (n_classes,)
        Share of each class among the training windows (``predict_proba`` of every window).
    mu_mean_ : float
        Mean training mu (``predict_mu`` of every window; fitted with ``mu`` only).

    Examples
    --------
    >>> clf = MajorityClassifier().fit(np.zeros((4, 10, 15)), ["dry", "dry", "ice", "wet"], mu=[0.9, 0.9, 0.1, 0.5])
    >>> clf.predict(np.zeros((1, 10, 15))).tolist(), clf.predict_proba(np.zeros((1, 10, 15))).tolist()
    (['dry'], [[0.5, 0.25, 0.25]])
    >>> round(float(clf.predict_mu(np.zeros((1, 10, 15)))[0]), 6)
    0.6
    """

    _uses_features = False
    _min_classes = 1

    class_prior_: np.ndarray
    mu_mean_: float

    def __init__(self, normaliser: Any = None) -> None:
        self.normaliser = normaliser

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.classifier_tags.poor_score = True  # a baseline: as scikit-learn's DummyClassifier
        return tags

    def _transform(self, arr: np.ndarray, pipeline: FeaturePipeline | None) -> np.ndarray:
        return np.zeros((len(arr), 0))

    def _fit_core(
        self, F: np.ndarray, codes: np.ndarray, mu: np.ndarray | None,
        val: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None,
    ) -> None:
        self.class_prior_ = np.bincount(codes, minlength=len(self.classes_)) / len(codes)
        if mu is not None:
            self.mu_mean_ = float(mu.mean())

    def _proba(self, F: np.ndarray) -> np.ndarray:
        return np.tile(self.class_prior_, (len(F), 1))

    def _mu(self, F: np.ndarray) -> np.ndarray:
        return np.full(len(F), self.mu_mean_)

    def _extra_doc(self) -> dict[str, Any]:
        return {"prior": PRIOR_FILE}

    def _save_files(self, folder: Path) -> None:
        mu = np.array([self.mu_mean_ if self.fitted_with_mu_ else np.nan])
        save_npz(folder / PRIOR_FILE, class_prior=self.class_prior_, mu_mean=mu)

    def _load_files(self, folder: Path, doc: dict[str, Any]) -> None:
        a = load_npz(folder / str(doc["prior"]))
        self.class_prior_ = a["class_prior"]
        if self.class_prior_.shape != (len(self.classes_),):
            raise ModelFileError(f"{folder / PRIOR_FILE}: {self.class_prior_.shape[0]} class shares for "
                                 f"{len(self.classes_)} classes")
        if self.fitted_with_mu_:
            self.mu_mean_ = float(a["mu_mean"][0])


@register_model("speed_only_classifier")
class SpeedOnlyClassifier(_StandardisedLinear):
    """Logistic regression on the window's mean and maximum speed ``Vx_SM`` only (the speed confound).

    The two features are computed in km/h from the physical windows
    (``normaliser`` undone, :func:`~roadsurface.models.features.raw_windows`), standardised on the training windows, and fed
    to scikit-learn's multinomial ``LogisticRegression``; the mu head is a
    ridge regression on the same two numbers.

    Parameters
    ----------
    C : float, default 1.0
        Inverse L2 penalty of the logistic regression.
    normaliser : roadsurface.data.windows.Normaliser, optional
        The normalisation the windows went through (saved with the model).
        None: windows in raw thesis units.
    random_state : int, default 0

    Attributes
    ----------
    coef_, intercept_ : ndarray
        Logistic coefficients on the standardised (mean, max) speed.

    Examples
    --------
    >>> X = np.zeros((40, 10, 15))
    >>> X[:, :, 13] = np.repeat([60.0, 180.0], 20)[:, None]  # Vx_SM, km/h
    >>> y = np.repeat(["ice", "dry"], 20)
    >>> SpeedOnlyClassifier().fit(X, y).predict(X[[0, -1]]).tolist()
    ['ice', 'dry']
    """

    _uses_features = False
    _needs_windows = True

    def __init__(self, C: float = 1.0, normaliser: Any = None, random_state: int = 0) -> None:
        self.C = C
        self.normaliser = normaliser
        self.random_state = random_state

    def _transform(self, arr: np.ndarray, pipeline: FeaturePipeline | None) -> np.ndarray:
        v = from_si(self._raw(arr)[:, :, _SPEED], SPEED_CHANNEL)  # SI -> km/h
        return np.column_stack([v.mean(axis=1), v.max(axis=1)])
