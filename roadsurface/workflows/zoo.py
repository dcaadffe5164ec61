"""The model families ``train`` and ``benchmark`` fit: one table from a name to how it is built.

Each :class:`Family` says which feature sets its model takes
(:data:`roadsurface.models.features.FEATURE_SETS`), whether its training is
random (then ``benchmark`` repeats it over seeds) and how to fit it on the
protocol's training windows with the validation windows for early stopping.
Every family is fitted with the training windows' mu too where its model
predicts mu (``predict_mu``); :func:`fit_family` then calibrates a conformal
interval for it on the validation windows
(:mod:`roadsurface.models.conformal`).

========================  =========================================================
family                    model
========================  =========================================================
``lstm``                  stacked LSTM, Table 5.7 (:mod:`roadsurface.models.neural`)
``nw``                    Nadaraya-Watson, sigma 0.505, K 10 (Sec. 5.3)
``nw_tuned``              Nadaraya-Watson with sigma and K chosen on validation runs
``slip_slope``            model-based slip-slope estimator (Gustafsson 1997)
``logistic``              logistic regression on window statistics (the floor)
``lightgbm``              gradient-boosted trees on window statistics (LightGBM)
``cnn``                   1-D temporal convolutional network (PyTorch)
``ensemble``              soft vote of ``lightgbm`` and ``cnn``
``majority``              the most frequent training surface (baseline)
``speed_only``            logistic regression on the window's speed only (baseline)
========================  =========================================================
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..data.windows import Normaliser, WindowSet
from ..evaluation.results import BASELINE_SUFFIX, to_jsonable
from ..models.conformal import ConformalMu, fit_conformal_mu
from ..models.features import FEATURE_SETS, check_feature_set
from .fitting import (
    THESIS_BANDWIDTH,
    THESIS_NEIGHBORS,
    FittedModel,
    best_of_tuning,
    fit_lstm,
    fit_nw,
    tune_nw,
)


@dataclass(frozen=True)
class FitOptions:
    """How to fit a family: seed, feature set and the LSTM's / NW's own settings.

    ``features=None`` is the family's default. ``quick`` shrinks the
    iterative models (fewer epochs and trees) for smoke runs and tests.
    """

    seed: int = 0
    features: str | None = None
    progress: bool = True
    quick: bool = False
    preset: str = "fast"
    epochs: int | None = None
    hidden_sizes: Sequence[int] | None = None
    lstm_params: Mapping[str, Any] = field(default_factory=dict)
    bandwidth: float = THESIS_BANDWIDTH
    n_neighbors: int = THESIS_NEIGHBORS
    backend: str = "auto"
    tune_bandwidths: Sequence[float] | None = None
    tune_neighbors: Sequence[int] | None = None


Builder = Callable[[WindowSet, WindowSet, Normaliser, FitOptions, str], FittedModel]


@dataclass(frozen=True)
class Family:
    """One model family of :data:`FAMILIES`."""

    name: str
    summary: str
    feature_sets: tuple[str, ...]
    default_features: str
    randomised: bool
    build: Builder
    baseline: bool = False


def _lstm(train: WindowSet, val: WindowSet, norm: Normaliser, opt: FitOptions, features: str) -> FittedModel:
    params = dict(opt.lstm_params)
    epochs = params.pop("epochs", opt.epochs)
    hidden = params.pop("hidden_sizes", opt.hidden_sizes)
    if opt.quick:  # reproduce --quick's small LSTM
        from .cache import QUICK_EPOCHS, QUICK_HIDDEN_SIZES

        epochs = QUICK_EPOCHS if epochs is None else epochs
        hidden = QUICK_HIDDEN_SIZES if hidden is None else hidden
    return fit_lstm(train, val, norm, opt.preset, opt.seed, epochs, hidden, opt.progress, params=params)


def _nw(train: WindowSet, val: WindowSet, norm: Normaliser, opt: FitOptions, features: str) -> FittedModel:
    return fit_nw(train, norm, opt.bandwidth, opt.n_neighbors, backend=opt.backend)


def _nw_tuned(train: WindowSet, val: WindowSet, norm: Normaliser, opt: FitOptions, features: str) -> FittedModel:
    tuning = tune_nw(train, val, opt.tune_bandwidths, opt.tune_neighbors)
    bw, k = best_of_tuning(tuning)
    return fit_nw(train, norm, bw, k, "nadaraya_watson_tuned",
                  {"tuning": to_jsonable(tuning), "tuning_seconds": tuning["tuning_seconds"]}, opt.backend)


def _estimator(name: str, module: str, cls_name: str, quick_params: Mapping[str, Any] | None = None) -> Builder:
    """Builder of family ``name``: ``roadsurface.models.<module>.<cls_name>``, which takes ``normaliser``."""

    def build(train: WindowSet, val: WindowSet, norm: Normaliser, opt: FitOptions, features: str) -> FittedModel:
        cls = getattr(importlib.import_module(f"roadsurface.models.{module}"), cls_name)
        params = set(cls().get_params())
        kwargs: dict[str, Any] = {"normaliser": norm}
        if "features" in params:
            kwargs["features"] = features
        if "random_state" in params:
            kwargs["random_state"] = opt.seed
        if "verbose" in params:
            kwargs["verbose"] = opt.progress
        if opt.quick:
            kwargs.update({k: v for k, v in (quick_params or {}).items() if k in params})
        model = cls(**kwargs)
        t0 = time.perf_counter()
        model.fit(train.X, train.surface, mu=train.mu,
                  validation_data=(val.X, val.surface, val.mu) if len(val) else None)
        seconds = time.perf_counter() - t0
        hp = {k: v for k, v in model.get_params().items()
              if k not in ("normaliser", "verbose", "members") and isinstance(v, (int, float, str, bool, type(None), tuple, list))}
        return FittedModel(name, model, seconds, hp, {})

    return build


def ensemble_of(members: Sequence[FittedModel], train: WindowSet) -> FittedModel:
    """The soft-vote ensemble of fitted ``members`` (kept as they are); its fit time includes theirs."""
    from ..models.zoo import EnsembleClassifier

    model = EnsembleClassifier(members=[m.model for m in members])
    t0 = time.perf_counter()
    model.fit(train.X, train.surface, mu=train.mu)
    seconds = time.perf_counter() - t0 + sum(m.train_seconds for m in members)
    return FittedModel("ensemble", model, seconds, {"members": [m.name for m in members]},
                       {"member_train_seconds": {m.name: m.train_seconds for m in members}})


def _ensemble(train: WindowSet, val: WindowSet, norm: Normaliser, opt: FitOptions, features: str) -> FittedModel:
    members = [fit_family(name, train, val, norm, FitOptions(**{**opt.__dict__, "features": None}))
               for name in ENSEMBLE_MEMBERS]
    return ensemble_of(members, train)


ENSEMBLE_MEMBERS: tuple[str, ...] = ("lightgbm", "cnn")
"""Members of the ``ensemble`` family: the two best single models on the thesis catalog's validation runs
(seed 0: LightGBM 0.998, CNN 0.974; the LSTM and Nadaraya-Watson were lower), not chosen on test runs."""

_QUICK_TREES = {"n_estimators": 40}
_QUICK_CNN = {"epochs": 3}

FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("lstm", "stacked LSTM, Table 5.7", ("raw",), "raw", True, _lstm),
    Family("nw", "Nadaraya-Watson, sigma 0.505, K 10 (Sec. 5.3)", ("raw",), "raw", False, _nw),
    Family("nw_tuned", "Nadaraya-Watson tuned on validation runs", ("raw",), "raw", False, _nw_tuned),
    Family("slip_slope", "slip-slope estimator, recursive least squares", ("derived",), "derived", False,
           _estimator("slip_slope", "slip_slope", "SlipSlopeClassifier")),
    Family("logistic", "logistic regression on window statistics", FEATURE_SETS,
           "raw", False, _estimator("logistic", "zoo", "LogisticWindowClassifier")),
    Family("lightgbm", "gradient boosting on window statistics", FEATURE_SETS, "both",
           True, _estimator("lightgbm", "zoo", "LightGBMClassifier", _QUICK_TREES)),
    Family("cnn", "1-D temporal CNN", FEATURE_SETS, "both", True,
           _estimator("cnn", "zoo", "CNN1DClassifier", _QUICK_CNN)),
    Family("ensemble", "soft vote of lightgbm and cnn", ("both",), "both", True, _ensemble),
    Family("majority", "most frequent training surface", ("raw",), "raw", False,
           _estimator("majority", "zoo", "MajorityClassifier"), baseline=True),
    Family("speed_only", "logistic regression on speed only", ("raw",), "raw", False,
           _estimator("speed_only", "zoo", "SpeedOnlyClassifier"), baseline=True),
)}
"""Every model family, by name."""

BASELINES: tuple[str, ...] = tuple(n for n, f in FAMILIES.items() if f.baseline)
"""The families every report shows beside the models, so a confound in the data shows."""


def family(name: str) -> Family:
    """The family called ``name``; a ``ValueError`` listing the families otherwise."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; the models are {', '.join(FAMILIES)}") from None


def resolve_features(name: str, features: str | None) -> str:
    """The feature set ``name`` is fitted with: ``features`` checked against what it supports."""
    fam = family(name)
    if features is None:
        return fam.default_features
    return check_feature_set(features, name, fam.feature_sets)


def fit_family(
    name: str, train: WindowSet, val: WindowSet, normaliser: Normaliser, options: FitOptions | None = None
) -> FittedModel:
    """Fit family ``name`` on ``train`` (``val``: early stopping / tuning) and calibrate its mu interval.

    Returns a :class:`~.fitting.FittedModel` named ``name`` (the thesis's
names ``nadaraya_watson`` / ``nadaraya_watson_tuned`` for ``nw`` /
``nw_tuned``) whose
    ``hyperparameters`` include the feature set and whose ``conformal`` is
    the mu interval calibrated on ``val`` (None when the model predicts no
    mu or there are no validation windows).
    """
    opt = options or FitOptions()
    fam = family(name)
    features = resolve_features(name, opt.features)
    fm = fam.build(train, val, normaliser, opt, features)
    fm.hyperparameters = {**fm.hyperparameters, "features": features}
    fm.conformal = conformal_for(fm.model, val)
    return fm


def conformal_for(model: Any, val: WindowSet) -> ConformalMu | None:
    """Split-conformal mu intervals of ``model`` calibrated on ``val``, or None without ``predict_mu``."""
    if len(val) == 0 or not hasattr(model, "predict_mu"):
        return None
    try:
        mu_hat = model.predict_mu(val.X)
    except (ValueError, AttributeError):  # fitted without mu
        return None
    return fit_conformal_mu(mu_hat, val.mu)


def fit_baselines(train: WindowSet, val: WindowSet, normaliser: Normaliser) -> list[FittedModel]:
    """The :data:`BASELINES` fitted on ``train``, named ``"<family> (baseline)"`` and calibrated on ``val``.

    Every report shows them beside the models: a model that does not beat
    the speed-only baseline has learnt the catalog's speed ranges, not the
    road (the thesis catalog's ice runs stop at 120 km/h, wet and dry go on to 200).
    """
    from .fitting import calibrate_fitted

    out = []
    for name in BASELINES:
        fm = fit_family(name, train, val, normaliser, FitOptions(progress=False))
        fm.name = f"{name}{BASELINE_SUFFIX}"
        calibrate_fitted(fm, train, val, "validation runs")
        out.append(fm)
    return out
