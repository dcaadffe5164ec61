"""Models: K-NN, Nadaraya-Watson kernel regression and the stacked LSTM.

Every estimator follows scikit-learn's API (hyper-parameters in ``__init__``,
validation in ``fit``, fitted state in attributes ending in ``_``) and saves
to a folder of JSON and plain arrays (:mod:`.persistence`), never pickle.
Inputs are windows of shape ``(n, W, 15)`` (see :mod:`roadsurface.data.windows`).
"""

from .persistence import ModelFileError, load_model, save_model

__all__ = ["ModelFileError", "load_model", "save_model"]
