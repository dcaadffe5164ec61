"""Probability metrics: calibration error, Brier score, log loss, reliability, recall and macro F1.

A classifier that says "ice, 90 %" should be right nine times in ten when it
says so. These metrics score the per-window probabilities ``p`` (shape
``(n, 3)``, columns ice, wet, dry) against the true surfaces ``y``:

* **expected calibration error** (Naeini et al., AAAI 2015; Guo et al.,
  ICML 2017): the windows are put in ``M`` equal-width bins of their top
  probability ``conf_i = max_k p_ik`` (bin ``m`` holds ``(m-1)/M < conf <= m/M``),
  and ::

      ECE = sum_m |B_m| / n * |acc(B_m) - conf(B_m)|

  with ``acc(B_m)`` the share of windows in bin ``m`` whose top class is the
  true one and ``conf(B_m)`` their mean top probability;
* **Brier score** (Brier, 1950), the multi-class form ::

      BS = 1/n sum_i sum_k (p_ik - [y_i = k])^2      in [0, 2]

  This is scikit-learn's convention for more than two classes
  (``brier_score_loss(y, p, labels=[0, 1, 2])``, ``scale_by_half="auto"``
  keeps the [0, 2] range); the binary Brier score most texts quote is half of it;
* **log loss** (mean negative log-likelihood) ::

      LL = -1/n sum_i log max(p_i,y_i, eps)      eps = 2.2e-16 (float64 epsilon)

  as ``sklearn.metrics.log_loss`` clips;
* :func:`reliability_curve` - per bin the mean confidence, the accuracy and
  the count (the reliability diagram of DeGroot and Fienberg, 1983);
* :func:`per_surface_recall` and :func:`macro_f1` of the predicted labels.

Rows with a NaN probability (a model with no estimate for that window) are
left out of the probability metrics; :func:`probability_summary` says how
many were. Labels are the integer surfaces 0 ice, 1 wet, 2 dry.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..data.surfaces import N_SURFACES, SURFACE_NAMES
from ..models.calibration import LOG_CLIP, Calibration
from .metrics import NO_ESTIMATE, _labels

DEFAULT_BINS = 10
"""Bins of the reliability diagram and the ECE (Guo et al. use 15; 10 keeps bins filled on small test sets)."""


def _rows(proba: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, int]:
    """The finite rows of ``proba`` and their labels, and the number of rows dropped."""
    p = np.asarray(proba, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != N_SURFACES:
        raise ValueError(f"proba must have shape (n, {N_SURFACES}), got {p.shape}")
    t = _labels(y, "y")
    if t.shape != (len(p),):
        raise ValueError(f"y has {t.size} labels but proba has {len(p)} rows")
    ok = np.isfinite(p).all(axis=1)
    if ok.any():
        q = p[ok]
        if (q < -1e-6).any() or (q > 1 + 1e-6).any():
            raise ValueError("proba holds values outside [0, 1]")
    return p[ok], t[ok], int((~ok).sum())


def _check_bins(n_bins: int) -> int:
    if int(n_bins) != n_bins or n_bins < 1:
        raise ValueError(f"n_bins must be a positive integer, got {n_bins}")
    return int(n_bins)


@dataclass(frozen=True)
class ReliabilityCurve:
    """Per bin of the top probability: its edges, mean confidence, accuracy and window count.

    ``confidence`` and ``accuracy`` are NaN for an empty bin.
    """

    edges: npt.NDArray[np.float64]
    confidence: npt.NDArray[np.float64]
    accuracy: npt.NDArray[np.float64]
    count: npt.NDArray[np.int64]

    @property
    def ece(self) -> float:
        """Expected calibration error of the binned windows (NaN for none)."""
        n = int(self.count.sum())
        if n == 0:
            return float("nan")
        full = self.count > 0
        gap = np.abs(self.accuracy[full] - self.confidence[full])
        return float(np.sum(self.count[full] * gap) / n)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: lists, None for empty bins."""
        def nums(a: np.ndarray) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in a]

        return {"edges": [float(e) for e in self.edges], "confidence": nums(self.confidence),
                "accuracy": nums(self.accuracy), "count": [int(c) for c in self.count]}


def reliability_curve(proba: npt.ArrayLike, y: npt.ArrayLike, n_bins: int = DEFAULT_BINS) -> ReliabilityCurve:
    """Bin the windows by top probability (module docstring); NaN rows dropped.

    Parameters
    ----------
    proba : array of shape (n, 3)
        Probabilities.
    y : array of int, shape (n,)
        True surfaces.
    n_bins : int
        Equal-width bins over [0, 1]; bin ``m`` is ``((m-1)/M, m/M]`` (the first also holds 0).

    Returns
    -------
    ReliabilityCurve

    Examples
    --------
    >>> c = reliability_curve([[0.9, 0.05, 0.05], [0.6, 0.3, 0.1]], [0, 1], n_bins=5)
    >>> c.count.tolist(), c.accuracy[[2, 4]].tolist()
    ([0, 0, 1, 0, 1], [0.0, 1.0])
    """
    m = _check_bins(n_bins)
    p, t, _ = _rows(proba, y)
    edges = np.linspace(0.0, 1.0, m + 1)
    conf = p.max(axis=1) if len(p) else np.zeros(0)
    right = (p.argmax(axis=1) == t) if len(p) else np.zeros(0, dtype=bool)
    idx = np.clip(np.searchsorted(edges, conf, side="left") - 1, 0, m - 1)
    count = np.bincount(idx, minlength=m).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_conf = np.bincount(idx, weights=conf, minlength=m) / count
        acc = np.bincount(idx, weights=right.astype(np.float64), minlength=m) / count
    mean_conf[count == 0] = np.nan
    acc[count == 0] = np.nan
    return ReliabilityCurve(edges, mean_conf, acc, count)


def expected_calibration_error(proba: npt.ArrayLike, y: npt.ArrayLike, n_bins: int = DEFAULT_BINS) -> float:
    """ECE (module docstring) of ``proba`` against ``y``; NaN rows dropped, NaN when none is left.

    Examples
    --------
    >>> round(expected_calibration_error([[0.9, 0.05, 0.05], [0.6, 0.3, 0.1]], [0, 1]), 4)  # (|1 - 0.9| + |0 - 0.6|) / 2
    0.35
    """
    return reliability_curve(proba, y, n_bins).ece


def brier_score(proba: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """Multi-class Brier score ``mean_i sum_k (p_ik - onehot_ik)^2`` in [0, 2] (scikit-learn's convention).

    Examples
    --------
    >>> round(brier_score([[0.5, 0.25, 0.25]], [0]), 4)   # 0.25 + 0.0625 + 0.0625
    0.375
    """
    p, t, _ = _rows(proba, y)
    if len(p) == 0:
        return float("nan")
    onehot = np.eye(N_SURFACES)[t]
    return float(np.mean(np.sum((p - onehot) ** 2, axis=1)))


def log_loss(proba: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """Mean ``-log p_y`` with ``p_y`` floored at the float64 epsilon (scikit-learn's clip).

    Examples
    --------
    >>> round(log_loss([[0.5, 0.25, 0.25]], [1]), 4)   # ln 4
    1.3863
    """
    p, t, _ = _rows(proba, y)
    if len(p) == 0:
        return float("nan")
    return float(-np.mean(np.log(np.clip(p[np.arange(len(t)), t], LOG_CLIP, 1.0)))) + 0.0  # no -0.0


def per_surface_recall(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> dict[str, float | None]:
    """Share of each surface's windows classified as that surface; None for a surface with no windows.

    A prediction of :data:`~roadsurface.evaluation.metrics.NO_ESTIMATE` counts as wrong.

    Examples
    --------
    >>> per_surface_recall([0, 0, 1, 1], [0, 1, 1, -1])
    {'ice': 0.5, 'wet': 0.5, 'dry': None}
    """
    t = _labels(y_true, "y_true")
    p = _labels(y_pred, "y_pred", allow_no_estimate=True)
    if t.shape != p.shape:
        raise ValueError(f"y_true has {t.size} labels but y_pred has {p.size}")
    out: dict[str, float | None] = {}
    for k, name in enumerate(SURFACE_NAMES):
        mask = t == k
        out[name] = float(np.mean(p[mask] == k)) if mask.any() else None
    return out


def macro_f1(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> float:
    """Mean over the surfaces present in ``y_true`` of ``F1 = 2 P R / (P + R)``; NaN for no windows.

    Precision of a surface never predicted is 0 (scikit-learn's
    ``zero_division=0``); :data:`~roadsurface.evaluation.metrics.NO_ESTIMATE`
    predictions count as misses. Equals
    ``sklearn.metrics.f1_score(y_true, y_pred, labels=present, average="macro", zero_division=0)``.

    Examples
    --------
    >>> round(macro_f1([0, 0, 1, 1], [0, 1, 1, 1]), 4)   # ice F1 2/3, wet F1 0.8
    0.7333
    """
    t = _labels(y_true, "y_true")
    p = _labels(y_pred, "y_pred", allow_no_estimate=True)
    if t.shape != p.shape:
        raise ValueError(f"y_true has {t.size} labels but y_pred has {p.size}")
    present = [k for k in range(N_SURFACES) if (t == k).any()]
    if not present:
        return float("nan")
    scores = []
    for k in present:
        tp = float(np.sum((t == k) & (p == k)))
        fp = float(np.sum((t != k) & (p == k)))
        fn = float(np.sum((t == k) & (p != k)))
        scores.append(0.0 if tp == 0 else 2 * tp / (2 * tp + fp + fn))
    return float(np.mean(scores))


def probability_scores(proba: npt.ArrayLike, y: npt.ArrayLike, n_bins: int = DEFAULT_BINS) -> dict[str, Any]:
    """ECE, Brier score, log loss, mean confidence and top-class accuracy of the finite rows.

    Returns
    -------
    dict
        ``{"windows", "no_estimate", "ece", "brier", "log_loss", "mean_confidence",
        "accuracy", "reliability": ReliabilityCurve.to_dict()}``; NaN metrics become None.
    """
    p, t, dropped = _rows(proba, y)
    curve = reliability_curve(p, t, n_bins)

    def num(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    return {
        "windows": int(len(p)),
        "no_estimate": dropped,
        "ece": num(curve.ece),
        "brier": num(brier_score(p, t)),
        "log_loss": num(log_loss(p, t)),
        "mean_confidence": num(float(p.max(axis=1).mean())) if len(p) else None,
        "accuracy": num(float(np.mean(p.argmax(axis=1) == t))) if len(p) else None,
        "reliability": curve.to_dict(),
    }


def probability_summary(
    y: npt.ArrayLike,
    proba: npt.ArrayLike,
    calibrated: npt.ArrayLike | None = None,
    calibration: Calibration | Mapping[str, Any] | None = None,
    n_bins: int = DEFAULT_BINS,
) -> dict[str, Any]:
    """The ``probability`` section of a model in ``results.json``.

    Parameters
    ----------
    y : array of int, shape (n,)
        True surfaces.
    proba : array of shape (n, 3)
        The model's own probabilities.
    calibrated : array of shape (n, 3), optional
        The same after the model folder's calibration.
    calibration : Calibration or its dict, optional
        That calibration (recorded: method, temperature, the runs it was fitted on).
    n_bins : int
        Bins of the ECE and the reliability curves.

    Returns
    -------
    dict
        ``{"n_bins", "raw": probability_scores, "calibrated": probability_scores | None,
        "calibration": Calibration.to_dict() | None}``.

    Examples
    --------
    >>> s = probability_summary([0, 1], [[0.9, 0.05, 0.05], [0.6, 0.3, 0.1]])
    >>> s["raw"]["ece"], s["calibrated"]
    (0.35, None)
    """
    cal = calibration.to_dict() if isinstance(calibration, Calibration) else (
        dict(calibration) if calibration is not None else None)
    return {
        "n_bins": _check_bins(n_bins),
        "raw": probability_scores(proba, y, n_bins),
        "calibrated": None if calibrated is None else probability_scores(calibrated, y, n_bins),
        "calibration": cal,
    }


def classification_scores(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> dict[str, Any]:
    """``{"recall": per_surface_recall, "macro_f1": macro_f1 | None}`` for ``results.json``'s summary."""
    f1 = macro_f1(y_true, y_pred)
    return {"recall": per_surface_recall(y_true, y_pred), "macro_f1": float(f1) if np.isfinite(f1) else None}


__all__ = [
    "DEFAULT_BINS", "NO_ESTIMATE", "ReliabilityCurve", "brier_score", "classification_scores",
    "expected_calibration_error", "log_loss", "macro_f1", "per_surface_recall", "probability_scores",
    "probability_summary", "reliability_curve",
]
