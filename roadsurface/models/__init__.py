"""Models: K-NN, Nadaraya-Watson kernel regression and the stacked LSTM.

Every estimator follows scikit-learn's API (hyper-parameters in ``__init__``,
validation in ``fit``, fitted state in attributes ending in ``_``) and saves
to a folder of JSON and plain arrays (:mod:`.persistence`), never pickle.
Inputs are windows of shape ``(n, W, 15)`` (see :mod:`roadsurface.data.windows`).

The estimators are imported lazily (``roadsurface.models.LSTMClassifier``
imports PyTorch only when first used).
"""

from __future__ import annotations

import importlib
from typing import Any

from .persistence import ModelFileError, load_model, save_model

_LAZY = {
    "KNNClassifier": "neighbors.knn",
    "KNNRegressor": "neighbors.knn",
    "NadarayaWatsonClassifier": "neighbors.nadaraya_watson",
    "NadarayaWatsonRegressor": "neighbors.nadaraya_watson",
    "tune_nadaraya_watson": "tuning_nw",
    "tune_nadaraya_watson_regressor": "tuning_nw",
    "LSTMClassifier": "neural.estimators",
    "LSTMRegressor": "neural.estimators",
    "LogisticWindowClassifier": "zoo.tabular",
    "LightGBMClassifier": "zoo.tabular",
    "CNN1DClassifier": "zoo.cnn",
    "EnsembleClassifier": "zoo.ensemble",
    "MajorityClassifier": "zoo.baselines",
    "SpeedOnlyClassifier": "zoo.baselines",
}

__all__ = ["ModelFileError", "load_model", "save_model", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'roadsurface.models' has no attribute {name!r}")
    return getattr(importlib.import_module(f"roadsurface.models.{module}"), name)
