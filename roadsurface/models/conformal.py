"""Prediction intervals for mu: split conformal regression calibrated on validation runs.

Every model that predicts the friction coefficient (``predict_mu``) gets an
interval ``[mu_hat - q, mu_hat + q]`` from *split conformal prediction*
(Vovk, Gammerman and Shafer 2005; Lei et al. 2018, "Distribution-free
predictive inference for regression", JASA 113(523)): on calibration windows
the absolute residuals ``|mu - mu_hat|`` are sorted and ``q`` is their
``ceil((n + 1) * confidence) / n`` empirical quantile, so that a new window
exchangeable with them is covered with probability at least ``confidence``.
The residuals are *Mondrian*: kept apart per surface class of the predicted
mu (Table 5.8 lookup), because an ice estimate's error is not a dry one's;
a class with fewer than :data:`MIN_BIN` calibration windows uses the pooled
residuals. The quantile is computed by ``crepes`` (Boström 2022).

Windows of one run are correlated, so the guarantee is approximate; the
coverage on the test runs is measured and reported beside it.

The fitted state is the residuals and their bins: saved as ``conformal.npz``
(``allow_pickle=False``) with a JSON entry in the model folder's records.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .._io import read_npz, write_npz
from ..data.surfaces import MuToSurface

CONFORMAL_FILE = "conformal.npz"
"""File of a model folder holding the conformal calibration of ``predict_mu``."""

MIN_BIN = 20
"""Fewest calibration windows of one predicted surface for a class-wise (Mondrian) interval."""

DEFAULT_CONFIDENCE = 0.9


@dataclass(frozen=True)
class ConformalMu:
    """Split conformal intervals around a model's ``predict_mu`` (module docstring).

    Attributes
    ----------
    residuals : ndarray
        Absolute residuals ``|mu - mu_hat|`` of the calibration windows.
    bins : ndarray of int
        Predicted surface (0 ice, 1 wet, 2 dry) of each calibration window.
    confidence : float
        Default coverage of :meth:`interval`.

    Example
    -------
    >>> import numpy as np
    >>> c = fit_conformal_mu(np.full(100, 0.5), np.full(100, 0.5) + np.linspace(-0.1, 0.1, 100))
    >>> lo, hi = c.interval(np.array([0.5]), confidence=0.9)
    >>> bool(lo[0] < 0.5 < hi[0])
    True
    """

    residuals: npt.NDArray[np.float64]
    bins: npt.NDArray[np.int64]
    confidence: float = DEFAULT_CONFIDENCE

    def interval(
        self, mu_hat: npt.ArrayLike, confidence: float | None = None
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Lower and upper ends of the interval around each ``mu_hat``, both clipped at 0 (mu >= 0)."""
        from crepes import ConformalRegressor

        conf = self.confidence if confidence is None else float(confidence)
        if not 0.0 < conf < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {conf}")
        mu_hat = np.asarray(mu_hat, dtype=np.float64).reshape(-1)
        if len(self.residuals) == 0:
            raise ValueError("the conformal calibration has no residuals")
        pred_bins = _surface_bins(mu_hat)
        width = np.empty_like(mu_hat)
        pooled = ConformalRegressor().fit(self.residuals)
        q_all = pooled.predict_int(np.zeros(1), confidence=conf)[0, 1]
        width[:] = q_all
        for b in np.unique(pred_bins):
            sel = self.bins == b
            if sel.sum() >= MIN_BIN:
                cr = ConformalRegressor().fit(self.residuals[sel])
                width[pred_bins == b] = cr.predict_int(np.zeros(1), confidence=conf)[0, 1]
        # crepes gives +inf when too few residuals for the level: keep it (honest "no bound")
        return np.maximum(mu_hat - width, 0.0), np.maximum(mu_hat + width, 0.0)

    def save(self, folder: str | Path) -> Path:
        """Write :data:`CONFORMAL_FILE` into ``folder`` (arrays only, no pickle)."""
        path = Path(folder) / CONFORMAL_FILE
        write_npz(path, {"residuals": self.residuals, "bins": self.bins,
                         "confidence": np.array([self.confidence])}, force=True)
        return path


def _surface_bins(mu: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    return np.asarray(MuToSurface()(mu), dtype=np.int64)


def fit_conformal_mu(mu_hat: npt.ArrayLike, mu_true: npt.ArrayLike,
                     confidence: float = DEFAULT_CONFIDENCE) -> ConformalMu:
    """Calibrate intervals on validation windows: their predictions ``mu_hat`` and true ``mu_true``."""
    mu_hat = np.asarray(mu_hat, dtype=np.float64).reshape(-1)
    mu_true = np.asarray(mu_true, dtype=np.float64).reshape(-1)
    if mu_hat.shape != mu_true.shape:
        raise ValueError(f"mu_hat has {mu_hat.size} values but mu_true {mu_true.size}")
    ok = np.isfinite(mu_hat) & np.isfinite(mu_true)
    if not ok.any():
        raise ValueError("no calibration window has a finite mu and mu estimate")
    return ConformalMu(np.abs(mu_true[ok] - mu_hat[ok]), _surface_bins(mu_hat[ok]), float(confidence))


def load_conformal_mu(folder: str | Path) -> ConformalMu | None:
    """The conformal calibration saved in a model folder, or None when it has none."""
    path = Path(folder) / CONFORMAL_FILE
    if not path.exists():
        return None
    arrays = read_npz(path)
    try:
        return ConformalMu(np.asarray(arrays["residuals"], dtype=np.float64),
                           np.asarray(arrays["bins"], dtype=np.int64), float(arrays["confidence"][0]))
    except KeyError as exc:
        raise ValueError(f"{path}: missing array {exc.args[0]!r}") from None
