"""Classifiers on window statistics: multinomial logistic regression (the floor) and LightGBM.

Both compute :meth:`roadsurface.models.features.FeaturePipeline.tabular` of
the raw windows (per channel of the feature set: mean, standard deviation,
minimum, maximum, last minus first, plus window-level derived features), then

* :class:`LogisticWindowClassifier` standardises them (training means and
  standard deviations) and fits scikit-learn's multinomial
  ``LogisticRegression`` (softmax regression; Hastie, Tibshirani and
  Friedman, *The Elements of Statistical Learning*, 2nd ed., Sec. 4.4); its mu
  head is a ridge regression on the same standardised features;
* :class:`LightGBMClassifier` fits gradient-boosted trees (Ke et al.,
  *LightGBM: A Highly Efficient Gradient Boosting Decision Tree*, NeurIPS
  2017), early stopping on validation windows; its mu head is an
  ``LGBMRegressor`` on the same features.

Saved without pickle: the logistic model's arrays in ``linear.npz``; the
boosters as LightGBM's own text format (``booster.txt``, ``mu_booster.txt``;
``Booster.model_to_string``), which is data, not code, and is read back with
``lightgbm.Booster(model_str=...)``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..._io import write_text
from ..persistence import ModelFileError, load_npz, register_model, save_npz
from ._common import (
    ZooClassifier,
    check_positive,
    fit_logistic,
    fit_ridge,
    linear_proba,
    standardiser,
    two_columns,
)

__all__ = ["LightGBMClassifier", "LogisticWindowClassifier"]

LINEAR_FILE = "linear.npz"
BOOSTER_FILE = "booster.txt"
MU_BOOSTER_FILE = "mu_booster.txt"
MU_RIDGE_ALPHA = 1.0
"""Ridge penalty of the logistic model's mu head (on standardised features)."""


class _StandardisedLinear(ZooClassifier):
    """Standardised features -> multinomial logistic regression, ridge mu head (arrays only)."""

    C: float
    random_state: int

    scaler_mean_: np.ndarray
    scaler_scale_: np.ndarray
    coef_: np.ndarray
    intercept_: np.ndarray
    mu_coef_: np.ndarray
    mu_intercept_: float
    train_seconds_: float

    def _check_params(self) -> None:
        check_positive(self.C, "C", self._name)

    def _fit_core(
        self, F: np.ndarray, codes: np.ndarray, mu: np.ndarray | None,
        val: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None,
    ) -> None:
        t0 = time.perf_counter()
        self.scaler_mean_, self.scaler_scale_ = standardiser(F)
        Z = (F - self.scaler_mean_) / self.scaler_scale_
        self.coef_, self.intercept_ = fit_logistic(Z, codes, self.C, int(self.random_state))
        if mu is not None:
            self.mu_coef_, self.mu_intercept_ = fit_ridge(Z, mu, MU_RIDGE_ALPHA)
        self.train_seconds_ = time.perf_counter() - t0

    def _z(self, F: np.ndarray) -> np.ndarray:
        return (F - self.scaler_mean_) / self.scaler_scale_

    def _proba(self, F: np.ndarray) -> np.ndarray:
        return linear_proba(self._z(F), self.coef_, self.intercept_)

    def _mu(self, F: np.ndarray) -> np.ndarray:
        return self._z(F) @ self.mu_coef_ + self.mu_intercept_

    def _extra_doc(self) -> dict[str, Any]:
        return {"linear": LINEAR_FILE, "train_seconds": float(self.train_seconds_)}

    def _save_files(self, folder: Path) -> None:
        arrays = {"scaler_mean": self.scaler_mean_, "scaler_scale": self.scaler_scale_,
                  "coef": self.coef_, "intercept": self.intercept_}
        if self.fitted_with_mu_:
            arrays |= {"mu_coef": self.mu_coef_, "mu_intercept": np.array([self.mu_intercept_])}
        save_npz(folder / LINEAR_FILE, **arrays)

    def _load_files(self, folder: Path, doc: dict[str, Any]) -> None:
        a = load_npz(folder / str(doc["linear"]))
        self.scaler_mean_, self.scaler_scale_ = a["scaler_mean"], a["scaler_scale"]
        self.coef_, self.intercept_ = a["coef"], a["intercept"]
        n_feat = self.scaler_mean_.shape[0]
        n_rows = 1 if len(self.classes_) == 2 else len(self.classes_)
        if self.coef_.shape != (n_rows, n_feat) or self.intercept_.shape != (n_rows,):
            raise ModelFileError(f"{folder / LINEAR_FILE}: coefficients of shape {self.coef_.shape} do not fit "
                                 f"{len(self.classes_)} classes and {n_feat} features")
        if self.fitted_with_mu_:
            self.mu_coef_, self.mu_intercept_ = a["mu_coef"], float(a["mu_intercept"][0])
        self.train_seconds_ = float(doc.get("train_seconds", 0.0))


@register_model("logistic_window_classifier")
class LogisticWindowClassifier(_StandardisedLinear):
    """Multinomial logistic regression on standardised window statistics: the zoo's floor.

    Parameters
    ----------
    features : {"raw", "derived", "both"}, default "raw"
        Feature set of :class:`~roadsurface.models.features.FeaturePipeline`
        whose window statistics (``tabular``) are the inputs.
    C : float, default 1.0
        Inverse L2 penalty of scikit-learn's ``LogisticRegression``.
    normaliser : roadsurface.data.windows.Normaliser, optional
        The normalisation the windows went through (undone to compute the
        features; saved with the model). None: windows in raw thesis units.
    random_state : int, default 0
        Passed to ``LogisticRegression`` (lbfgs is deterministic).

    Attributes
    ----------
    classes_ : ndarray
        Sorted training labels.
    pipeline_ : FeaturePipeline or None
        The fitted feature pipeline (None for generic columns).
    scaler_mean_, scaler_scale_ : ndarray of shape (n_features,)
        Standardisation of the features.
    coef_, intercept_ : ndarray
        Logistic-regression coefficients (one row for two classes).
    mu_coef_, mu_intercept_ : ndarray, float
        Ridge mu head (fitted with ``mu`` only).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(60, 10, 15))
    >>> y = (X[:, :, 0].mean(axis=1) > 0).astype(int)
    >>> clf = LogisticWindowClassifier().fit(X, y, mu=0.1 + 0.8 * y)
    >>> bool(clf.score(X, y) > 0.9), clf.predict_mu(X[:2]).shape
    (True, (2,))
    """

    def __init__(self, features: str = "raw", C: float = 1.0, normaliser: Any = None, random_state: int = 0) -> None:
        self.features = features
        self.C = C
        self.normaliser = normaliser
        self.random_state = random_state


def _lightgbm() -> Any:
    import lightgbm

    return lightgbm


@register_model("lightgbm_classifier")
class LightGBMClassifier(ZooClassifier):
    """Gradient-boosted trees (LightGBM) on window statistics, early stopping on validation windows.

    Parameters
    ----------
    features : {"raw", "derived", "both"}, default "both"
        Feature set whose window statistics are the inputs.
    n_estimators : int, default 300
        Most boosting rounds.
    learning_rate : float, default 0.05
    num_leaves : int, default 31
    min_child_samples : int, default 20
    subsample : float, default 0.8
        Row share bagged per round (every round).
    colsample_bytree : float, default 0.8
        Feature share per tree.
    normaliser : roadsurface.data.windows.Normaliser, optional
        As :class:`LogisticWindowClassifier`.
    random_state : int, default 0
        LightGBM's seed (``deterministic=True``: the same seed gives the same trees).
    n_jobs : int, default 1
        LightGBM threads in ``fit`` and ``predict``.
    early_stopping_rounds : int or None, default 30
        Stop when the validation log-loss has not improved for this many
        rounds and keep the best round (only with ``validation_data``; the mu
        head stops early on ``mu_val`` when ``validation_data`` has it).

    Attributes
    ----------
    booster_ : lightgbm.Booster
        The classifier's trees (cut at the best round).
    mu_booster_ : lightgbm.Booster
        The mu head's trees (fitted with ``mu`` only).
    best_iteration_ : int
        Rounds kept.
    feature_names_ : list of str
        Names of the tabular features.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(200, 10, 15))
    >>> y = (X[:, :, 0].mean(axis=1) > 0).astype(int)
    >>> clf = LightGBMClassifier(features="raw", n_estimators=50).fit(X, y)
    >>> bool(clf.score(X, y) > 0.9)
    True
    """

    _uses_validation = True

    booster_: Any
    mu_booster_: Any
    best_iteration_: int
    mu_best_iteration_: int
    feature_names_: list[str]
    train_seconds_: float

    def __init__(
        self,
        features: str = "both",
        n_estimators: int = 300,
        learning_rate: float = 0.05,
        num_leaves: int = 31,
        min_child_samples: int = 20,
        subsample: float = 0.8,
        colsample_bytree: float = 0.8,
        normaliser: Any = None,
        random_state: int = 0,
        n_jobs: int = 1,
        early_stopping_rounds: int | None = 30,
    ) -> None:
        self.features = features
        self.n_estimators = n_estimators
        self.learning_rate = learning_rate
        self.num_leaves = num_leaves
        self.min_child_samples = min_child_samples
        self.subsample = subsample
        self.colsample_bytree = colsample_bytree
        self.normaliser = normaliser
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.early_stopping_rounds = early_stopping_rounds

    def _check_params(self) -> None:
        name = self._name
        for p in ("n_estimators", "num_leaves", "min_child_samples", "n_jobs"):
            check_positive(getattr(self, p), p, name, integer=True)
        check_positive(self.early_stopping_rounds, "early_stopping_rounds", name, integer=True, allow_none=True)
        check_positive(self.learning_rate, "learning_rate", name)
        for p in ("subsample", "colsample_bytree"):
            v = getattr(self, p)
            check_positive(v, p, name)
            if float(v) > 1.0:
                raise ValueError(f"{name}: {p} must be in (0, 1], got {v!r}")

    def _params(self, objective: str, n_classes: int = 1) -> dict[str, Any]:
        """``lightgbm.train`` parameters (the scikit-learn wrapper's names in comments)."""
        params: dict[str, Any] = dict(
            objective=objective,
            learning_rate=float(self.learning_rate),
            num_leaves=int(self.num_leaves),
            min_data_in_leaf=int(self.min_child_samples),  # min_child_samples
            bagging_fraction=float(self.subsample),  # subsample
            bagging_freq=1 if float(self.subsample) < 1.0 else 0,  # subsample_freq
            feature_fraction=float(self.colsample_bytree),  # colsample_bytree
            seed=int(self.random_state),
            num_threads=int(self.n_jobs),
            deterministic=True,
            force_row_wise=True,
            verbose=-1,
        )
        if objective == "multiclass":
            params["num_class"] = n_classes
        return params

    def _train(self, objective: str, F: np.ndarray, target: np.ndarray, n_classes: int,
               val: tuple[np.ndarray, np.ndarray] | None) -> tuple[Any, int]:
        """One booster (cut at its best round when ``val`` stops it early) and its number of rounds."""
        lgb = _lightgbm()
        names = [f"f{k}" for k in range(F.shape[1])]  # LightGBM refuses some characters in names
        train = lgb.Dataset(F, label=target, feature_name=names, free_raw_data=True)
        kw: dict[str, Any] = {}
        rounds = self.early_stopping_rounds
        stop = val is not None and rounds is not None
        if val is not None and rounds is not None:
            kw["valid_sets"] = [lgb.Dataset(val[0], label=val[1], reference=train)]
            kw["callbacks"] = [lgb.early_stopping(int(rounds), verbose=False)]
        booster = lgb.train(self._params(objective, n_classes), train, num_boost_round=int(self.n_estimators), **kw)
        best = int(booster.best_iteration) if stop and booster.best_iteration > 0 else int(booster.current_iteration())
        # re-read from its text: exactly the model a saved folder loads
        return lgb.Booster(model_str=booster.model_to_string(num_iteration=best)), best

    def _names(self, n: int) -> list[str]:
        names = getattr(self.pipeline_, "tabular_names", None) if self.pipeline_ is not None else None
        if names is not None and len(names) == n:
            return [str(s) for s in names]
        return [f"f{k}" for k in range(n)]

    def _fit_core(
        self, F: np.ndarray, codes: np.ndarray, mu: np.ndarray | None,
        val: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None,
    ) -> None:
        t0 = time.perf_counter()
        k = len(self.classes_)
        self.feature_names_ = self._names(F.shape[1])
        self.booster_, self.best_iteration_ = self._train(
            "binary" if k == 2 else "multiclass", F, codes, k, None if val is None else (val[0], val[1]))
        if mu is not None:
            mu_val = None if val is None or val[2] is None else (val[0], val[2])
            self.mu_booster_, self.mu_best_iteration_ = self._train("regression", F, mu, 1, mu_val)
        self.train_seconds_ = time.perf_counter() - t0

    def _proba(self, F: np.ndarray) -> np.ndarray:
        p = self.booster_.predict(F, num_threads=int(self.n_jobs))
        return two_columns(p, len(self.classes_))

    def _mu(self, F: np.ndarray) -> np.ndarray:
        return np.asarray(self.mu_booster_.predict(F, num_threads=int(self.n_jobs)), dtype=np.float64)

    def _extra_doc(self) -> dict[str, Any]:
        return {
            "booster": BOOSTER_FILE,
            "mu_booster": MU_BOOSTER_FILE if self.fitted_with_mu_ else None,
            "best_iteration": int(self.best_iteration_),
            "mu_best_iteration": int(self.mu_best_iteration_) if self.fitted_with_mu_ else None,
            "feature_names": list(self.feature_names_),
            "train_seconds": float(self.train_seconds_),
            "lightgbm_version": str(_lightgbm().__version__),
        }

    def _save_files(self, folder: Path) -> None:
        write_text(folder / BOOSTER_FILE, self.booster_.model_to_string(), force=True)
        if self.fitted_with_mu_:
            write_text(folder / MU_BOOSTER_FILE, self.mu_booster_.model_to_string(), force=True)

    def _load_files(self, folder: Path, doc: dict[str, Any]) -> None:
        self.booster_ = _read_booster(folder / str(doc["booster"]))
        if self.booster_.num_model_per_iteration() != (1 if len(self.classes_) == 2 else len(self.classes_)):
            raise ModelFileError(f"{folder / BOOSTER_FILE}: {self.booster_.num_model_per_iteration()} trees per "
                                 f"round do not fit {len(self.classes_)} classes")
        self.best_iteration_ = int(doc["best_iteration"])
        if self.fitted_with_mu_:
            self.mu_booster_ = _read_booster(folder / str(doc["mu_booster"]))
            self.mu_best_iteration_ = int(doc["mu_best_iteration"])
        self.feature_names_ = [str(s) for s in doc["feature_names"]]
        self.train_seconds_ = float(doc["train_seconds"])


def _read_booster(path: Path) -> Any:
    """A LightGBM text model (never pickle); ``ModelFileError`` naming the file if unreadable."""
    lgb = _lightgbm()
    try:
        text = path.read_text(encoding="utf-8")
        return lgb.Booster(model_str=text)
    except (OSError, UnicodeDecodeError, lgb.basic.LightGBMError) as exc:
        raise ModelFileError(f"{path}: not a readable LightGBM text model ({exc})") from None

