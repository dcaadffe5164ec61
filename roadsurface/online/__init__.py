"""Online estimation: a saved window classifier applied to a live stream of measurements.

This package owns everything between asynchronous channel messages and a
fused surface estimate: the fixed tick clock and zero-order hold of the
channels with fault detection (:mod:`.clock`), the excitation of a window
(:mod:`.excitation`), the recursive Bayesian (HMM) fusion of the calibrated
window probabilities (:mod:`.fusion`) and the estimator itself
(:mod:`.estimator`). It uses the models and data layers only (see
docs/online.md).

Examples
--------
>>> from roadsurface.online import OnlineEstimator
>>> est = OnlineEstimator.load("models/nw")                  # doctest: +SKIP
>>> est.update(0.0, {"Ax_SM": 0.05, "Ay_SM": 0.3}).state     # doctest: +SKIP
'warming_up'
"""

from __future__ import annotations

from .estimator import (
    DETAIL_COLUMNS,
    ESTIMATE_COLUMNS,
    STATES,
    Estimate,
    OnlineEstimator,
    OnlineOptions,
    model_proba,
)
from .excitation import excitation_gain, excitation_series, window_excitation

__all__ = [
    "DETAIL_COLUMNS",
    "ESTIMATE_COLUMNS",
    "STATES",
    "Estimate",
    "OnlineEstimator",
    "OnlineOptions",
    "excitation_gain",
    "excitation_series",
    "model_proba",
    "window_excitation",
]
