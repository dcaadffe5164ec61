"""The model zoo: classifiers beside the thesis's two, under one scikit-learn API.

This package owns

* :mod:`.tabular` - :class:`LogisticWindowClassifier` (the floor: multinomial
  logistic regression on window statistics) and :class:`LightGBMClassifier`
  (gradient boosting on the same statistics);
* :mod:`.cnn` - :class:`CNN1DClassifier`, a small 1-D temporal convolutional
  network (PyTorch) over the window's channels;
* :mod:`.ensemble` - :class:`EnsembleClassifier`, soft voting over fitted or
  unfitted members;
* :mod:`.baselines` - :class:`MajorityClassifier` and
  :class:`SpeedOnlyClassifier` (speed alone: the catalog's confound);
* :mod:`._common` - what they share: input layouts, label encoding, the mu
  targets, the linear heads and the saved feature pipeline.

Every model takes windows ``(n, W, 15)`` (normalised, with ``normaliser=`` the
fitted :class:`~roadsurface.data.windows.Normaliser`), computes its features
with :class:`roadsurface.models.features.FeaturePipeline` (``features="raw" |
"derived" | "both"``), predicts a surface (``predict``/``predict_proba``) and,
when fitted with ``mu=``, the friction coefficient (``predict_mu``). Each is
saved without pickle (JSON, ``.npz`` read with ``allow_pickle=False``,
safetensors, LightGBM's text model) through :mod:`roadsurface.models.persistence`.

The classes are imported lazily, so ``roadsurface.models.zoo.MajorityClassifier``
imports neither LightGBM nor PyTorch.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "LogisticWindowClassifier": "tabular",
    "LightGBMClassifier": "tabular",
    "CNN1DClassifier": "cnn",
    "EnsembleClassifier": "ensemble",
    "MajorityClassifier": "baselines",
    "SpeedOnlyClassifier": "baselines",
}

__all__ = list(_LAZY)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'roadsurface.models.zoo' has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
