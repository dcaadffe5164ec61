"""95 % intervals that resample whole runs: run-level, seed-and-run and paired bootstraps.

The windows of one run are strongly correlated (the same maneuver, speed and
surface, overlapping in time), so an interval that resamples windows is far
too narrow. Every interval here resamples **runs**: a resample draws ``R``
runs with replacement from the ``R`` evaluated runs, keeps all the windows of
each drawn run together (a run drawn twice counts twice), and recomputes the
metric on the concatenation. With ``B`` resamples (default 2000) the interval
is the **percentile bootstrap** (Efron & Tibshirani, *An Introduction to the
Bootstrap*, Chapman & Hall 1993, ch. 13) ::

    [ q_{(1-level)/2}(theta*_1..B),  q_{(1+level)/2}(theta*_1..B) ]

with ``q`` NumPy's linear-interpolated quantile and ``theta*_b`` the metric
of resample ``b``; the point ``estimate`` is the metric on all the windows.

Training seeds add a second source of spread. :func:`bootstrap_runs_and_seeds`
is a two-level (hierarchical) bootstrap (Saravanan, Berman & Sober,
"Application of the hierarchical bootstrap to multi-level data in
neuroscience", *NBDT* 3, 2020): each resample draws the ``S`` seeds with
replacement, then the ``R`` runs with replacement, and averages the metric of
each drawn seed on the drawn runs. (Seeds and runs are crossed, not nested:
every seed's model is scored on the same runs, so one run draw serves all the
drawn seeds of a resample.) Its estimate is the mean over seeds of each
seed's metric on all windows; the seed minimum and maximum are reported too.

:func:`paired_difference` scores two models on the **same** resampled runs
and takes the percentile interval of ``metric(A) - metric(B)``: an interval
above 0 says A beats B on runs like these, which two overlapping separate
intervals cannot say.

Metrics are a name of :data:`METRICS` or any callable ``metric(y_true, pred)
-> float``. Every named metric is a function of per-run sums (correct counts
and window counts for accuracy, the confusion matrix for macro F1, per-bin
counts, confidence and correct sums for the ECE, sums of squared errors for
mu RMSE, ...), so its resamples are one matrix product of the ``(B, R)``
count matrix with the ``(R, k)`` per-run sums (the **fast path**); the
**generic path** (``fast=False`` or a callable) concatenates the drawn runs'
windows and calls the metric ``B`` times. Both draw the same runs from the
same seeded generator (``numpy.random.default_rng(seed)``: first the seed
draws, shape ``(B, S)``, where there are seeds, then the run draws, shape
``(B, R)``), so they agree to rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .._warn import warn
from ..data.surfaces import N_SURFACES
from .metrics import NO_ESTIMATE, _pair, accuracy
from .probability import (
    DEFAULT_BINS,
    brier_score,
    expected_calibration_error,
    log_loss,
    macro_f1,
    reliability_curve,
)

DEFAULT_N_BOOT = 2000
"""Resamples of every interval (the percentile's Monte-Carlo error is then about 0.5 % of the interval's width)."""

DEFAULT_LEVEL = 0.95
"""Coverage the intervals aim at."""

MetricFn = Callable[[np.ndarray, np.ndarray], float]
"""A metric of the windows: ``metric(y_true, pred) -> float``."""


# ---------------------------------------------------------------------------------------- Interval


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap interval.

    Attributes
    ----------
    estimate : float
        The metric on all windows (for several seeds: the mean over seeds of each seed's metric).
    low, high : float
        Percentile bounds at ``level``; NaN when no resample gave a value.
    level : float
        Coverage aimed at (0.95).
    n_runs : int
        Runs resampled.
    n_boot : int
        Resamples drawn.
    method : str
        ``"run_bootstrap"``, ``"seed_run_bootstrap"`` or ``"paired_run_bootstrap"``
        (all percentile intervals; module docstring).
    n_seeds : int
        Training seeds pooled (1 for one model).
    seed_mean, seed_min, seed_max : float or None
        Mean, lowest and highest of the per-seed metrics (only from
        :func:`bootstrap_runs_and_seeds`).

    Examples
    --------
    >>> Interval(0.951, 0.930, 0.968, 0.95, 12, 2000, "run_bootstrap").format()
    '95.1 % (93.0-96.8)'
    """

    estimate: float
    low: float
    high: float
    level: float
    n_runs: int
    n_boot: int
    method: str
    n_seeds: int = 1
    seed_mean: float | None = None
    seed_min: float | None = None
    seed_max: float | None = None

    @property
    def half_width(self) -> float:
        """``(high - low) / 2``."""
        return (self.high - self.low) / 2.0

    def contains(self, value: float) -> bool:
        """Whether ``low <= value <= high``."""
        return bool(self.low <= value <= self.high)

    def format(self, percent: bool = True, digits: int = 1) -> str:
        """``"95.1 % (93.0-96.8)"`` (``percent``) or ``"0.051 (0.032-0.070)"``; ``"-"`` for a NaN estimate."""
        if not math.isfinite(self.estimate):
            return "-"
        scale, unit = (100.0, " %") if percent else (1.0, "")

        def f(x: float) -> str:
            return f"{scale * x:.{digits}f}" if math.isfinite(x) else "?"

        return f"{f(self.estimate)}{unit} ({f(self.low)}-{f(self.high)})"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (NaN becomes None)."""
        out: dict[str, Any] = {}
        for k, v in asdict(self).items():
            out[k] = None if isinstance(v, float) and not math.isfinite(v) else v
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "interval") -> Interval:
        """Inverse of :meth:`to_dict`; a ValueError names ``where`` and the key."""
        if not isinstance(d, Mapping):
            raise ValueError(f"{where}: expected an object, got {type(d).__name__}")
        need = ("estimate", "low", "high", "level", "n_runs", "n_boot", "method")
        miss = [k for k in need if k not in d]
        if miss:
            raise ValueError(f"{where}: missing key(s) {', '.join(miss)}")

        def num(key: str) -> float:
            v = d[key]
            if v is None:
                return float("nan")
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"{where}: {key} must be a number, got {v!r}")
            return float(v)

        def opt(key: str) -> float | None:
            return None if d.get(key) is None else num(key)

        for key in ("n_runs", "n_boot", "n_seeds"):
            v = d.get(key, 1)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{where}: {key} must be a non-negative integer, got {v!r}")
        return cls(
            estimate=num("estimate"), low=num("low"), high=num("high"), level=num("level"),
            n_runs=int(d["n_runs"]), n_boot=int(d["n_boot"]), method=str(d["method"]),
            n_seeds=int(d.get("n_seeds", 1)), seed_mean=opt("seed_mean"), seed_min=opt("seed_min"),
            seed_max=opt("seed_max"),
        )


# ------------------------------------------------------------------------------------- mu metrics


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def mu_metrics(
    mu_true: npt.ArrayLike,
    mu_pred: npt.ArrayLike,
    lower: npt.ArrayLike | None = None,
    upper: npt.ArrayLike | None = None,
) -> dict[str, Any]:
    """Errors of a friction-coefficient estimate and the coverage of its prediction interval.

    ``rmse = sqrt(mean (mu_pred - mu_true)^2)``, ``mae = mean |mu_pred - mu_true|``,
    ``bias = mean (mu_pred - mu_true)``; with an interval, ``coverage`` is the
    share of windows with ``lower <= mu_true <= upper`` and ``mean_width`` the
    mean of ``upper - lower`` (a conformal 90 % interval should cover about
    90 %). Windows whose prediction (or bound) is NaN have no estimate: they
    are left out and counted in ``no_estimate``.

    Parameters
    ----------
    mu_true : array of float, shape (n,)
        True friction coefficient of each window (finite).
    mu_pred : array of float, shape (n,)
        Predicted friction coefficient.
    lower, upper : array of float, shape (n,), optional
        Prediction interval; both or neither.

    Returns
    -------
    dict
        ``{"n", "no_estimate", "rmse", "mae", "bias", "coverage", "mean_width"}``;
        None where there is nothing to compute (no interval, no window).

    Examples
    --------
    >>> m = mu_metrics([0.1, 0.5, 0.9], [0.2, 0.5, 0.6], lower=[0.0, 0.4, 0.5], upper=[0.3, 0.6, 0.8])
    >>> round(m["rmse"], 4), round(m["mae"], 4), round(m["coverage"], 4), round(m["mean_width"], 4)
    (0.1826, 0.1333, 0.6667, 0.2667)
    """
    t = np.asarray(mu_true, dtype=np.float64)
    p = np.asarray(mu_pred, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"mu_true must be one-dimensional, got shape {t.shape}")
    if p.shape != t.shape:
        raise ValueError(f"mu_pred has shape {p.shape} but mu_true has {t.shape}")
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"mu_true holds a non-finite value at window {i}: {t[i]}")
    if (lower is None) != (upper is None):
        raise ValueError("give both lower and upper bounds of the mu interval, or neither")
    ok = np.isfinite(p)
    lo = hi = None
    if lower is not None and upper is not None:
        lo = np.asarray(lower, dtype=np.float64)
        hi = np.asarray(upper, dtype=np.float64)
        for name, a in (("lower", lo), ("upper", hi)):
            if a.shape != t.shape:
                raise ValueError(f"{name} has shape {a.shape} but mu_true has {t.shape}")
        ok &= np.isfinite(lo) & np.isfinite(hi)
        bad = ok & (lo > hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"mu interval has lower > upper at window {i}: {lo[i]} > {hi[i]}")
    n = int(ok.sum())
    err = p[ok] - t[ok]
    out: dict[str, Any] = {
        "n": n, "no_estimate": int(t.size - n),
        "rmse": float(np.sqrt(np.mean(err**2))) if n else None,
        "mae": float(np.mean(np.abs(err))) if n else None,
        "bias": float(np.mean(err)) + 0.0 if n else None,
        "coverage": None, "mean_width": None,
    }
    if lo is not None and hi is not None and n:
        inside = (lo[ok] <= t[ok]) & (t[ok] <= hi[ok])
        out["coverage"] = float(np.mean(inside))
        out["mean_width"] = float(np.mean(hi[ok] - lo[ok]))
    return out


def _mu_value(key: str) -> MetricFn:
    def f(y: np.ndarray, pred: np.ndarray) -> float:
        p = np.asarray(pred, dtype=np.float64)
        if key in ("coverage", "mean_width"):
            if p.ndim != 2 or p.shape[1] != 2:
                raise ValueError(f"mu_{key}: pred must have shape (n, 2) (lower, upper), got {p.shape}")
            m = mu_metrics(y, np.zeros(len(y)), p[:, 0], p[:, 1])
        else:
            m = mu_metrics(y, p)
        v = m[key]
        return float("nan") if v is None else float(v)

    f.__name__ = f"mu_{key}"
    return f


# ----------------------------------------------------------------------------------- named metrics


@dataclass(frozen=True)
class _Fast:
    """A metric as a function of per-run sums: ``finish(sum over drawn runs of stats(run))``.

    The sums come from ``per_window(y, pred) -> (n, k)`` (added up per run) or,
    where the existing metric functions are reused, ``per_run(y_run, pred_run) -> (k,)``.
    """

    finish: Callable[[np.ndarray], np.ndarray]
    per_window: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    per_run: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None


def _ratio(s: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(s[..., 0] / s[..., 1])


def _sqrt_ratio(s: np.ndarray) -> np.ndarray:
    return np.sqrt(_ratio(s))


def _accuracy_windows(y: np.ndarray, p: np.ndarray) -> np.ndarray:
    t, q = _pair(y, p)
    return np.column_stack([(t == q).astype(np.float64), np.ones(t.size)])


def _confusion_windows(y: np.ndarray, p: np.ndarray) -> np.ndarray:
    """One-hot cell of :func:`~roadsurface.evaluation.metrics.confusion_matrix` (3 x 4, raveled) per window."""
    t, q = _pair(y, p)
    cols = np.where(q == NO_ESTIMATE, N_SURFACES, q)
    return np.eye(N_SURFACES * (N_SURFACES + 1))[t * (N_SURFACES + 1) + cols]


def _f1_finish(s: np.ndarray) -> np.ndarray:
    cm = s.reshape(*s.shape[:-1], N_SURFACES, N_SURFACES + 1)
    tp = np.diagonal(cm[..., :N_SURFACES], axis1=-2, axis2=-1)
    fp = cm[..., :N_SURFACES].sum(axis=-2) - tp
    support = cm.sum(axis=-1)
    fn = support - tp
    present = support > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        f1 = np.where(tp > 0, 2 * tp / (2 * tp + fp + fn), 0.0)
        return np.asarray((f1 * present).sum(axis=-1) / present.sum(axis=-1))


def _ece_run(y: np.ndarray, p: np.ndarray) -> np.ndarray:
    c = reliability_curve(p, y, DEFAULT_BINS)
    n = c.count.astype(np.float64)
    return np.concatenate([n, np.nan_to_num(c.confidence * n), np.nan_to_num(c.accuracy * n)])


def _ece_finish(s: np.ndarray) -> np.ndarray:
    m = DEFAULT_BINS
    n, conf, right = s[..., :m], s[..., m:2 * m], s[..., 2 * m:]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.abs(right - conf).sum(axis=-1) / n.sum(axis=-1))


def _proba_mean_run(fn: Callable[[np.ndarray, np.ndarray], float]) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    def stats(y: np.ndarray, p: np.ndarray) -> np.ndarray:
        pp = np.asarray(p, dtype=np.float64)
        n = int(np.isfinite(pp).all(axis=1).sum()) if pp.ndim == 2 else 0
        v = fn(pp, y)
        return np.array([v * n if n else 0.0, float(n)])

    return stats


def _mu_windows(kind: str) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    def stats(y: np.ndarray, p: np.ndarray) -> np.ndarray:
        t = np.asarray(y, dtype=np.float64)
        q = np.asarray(p, dtype=np.float64)
        if kind in ("coverage", "width"):
            if q.ndim != 2 or q.shape[1] != 2:
                raise ValueError(f"mu_{kind}: pred must have shape (n, 2) (lower, upper), got {q.shape}")
            ok = np.isfinite(q).all(axis=1)
            lo, hi = np.where(ok, q[:, 0], 0.0), np.where(ok, q[:, 1], 0.0)
            v = ((lo <= t) & (t <= hi)).astype(np.float64) if kind == "coverage" else hi - lo
        else:
            ok = np.isfinite(q)
            e = np.where(ok, q - t, 0.0)
            v = e**2 if kind == "se" else np.abs(e)
        return np.column_stack([np.where(ok, v, 0.0), ok.astype(np.float64)])

    return stats


METRICS: dict[str, MetricFn] = {
    "accuracy": accuracy,
    "macro_f1": macro_f1,
    "ece": lambda y, p: expected_calibration_error(p, y, DEFAULT_BINS),
    "brier": lambda y, p: brier_score(p, y),
    "log_loss": lambda y, p: log_loss(p, y),
    "mu_rmse": _mu_value("rmse"),
    "mu_mae": _mu_value("mae"),
    "mu_coverage": _mu_value("coverage"),
    "mu_width": _mu_value("mean_width"),
}
"""Named metrics ``metric(y_true, pred)``. ``pred`` is the predicted labels
(accuracy, macro F1), the ``(n, 3)`` probabilities (ECE with
:data:`~roadsurface.evaluation.probability.DEFAULT_BINS` bins, Brier, log
loss), the predicted mu (mu RMSE / MAE; ``y_true`` is then the true mu) or
the ``(n, 2)`` mu interval ``(lower, upper)`` (coverage, mean width). Labels
are the integer surfaces 0 ice, 1 wet, 2 dry (and -1, no estimate, which
counts as wrong); for other labels pass a callable, e.g. ``lambda y, p: np.mean(y == p)``."""

_FAST: dict[str, _Fast] = {
    "accuracy": _Fast(_ratio, per_window=_accuracy_windows),
    "macro_f1": _Fast(_f1_finish, per_window=_confusion_windows),
    "ece": _Fast(_ece_finish, per_run=_ece_run),
    "brier": _Fast(_ratio, per_run=_proba_mean_run(brier_score)),
    "log_loss": _Fast(_ratio, per_run=_proba_mean_run(log_loss)),
    "mu_rmse": _Fast(_sqrt_ratio, per_window=_mu_windows("se")),
    "mu_mae": _Fast(_ratio, per_window=_mu_windows("ae")),
    "mu_coverage": _Fast(_ratio, per_window=_mu_windows("coverage")),
    "mu_width": _Fast(_ratio, per_window=_mu_windows("width")),
}


def _resolve(metric: str | MetricFn, fast: bool) -> tuple[MetricFn, _Fast | None, str]:
    if isinstance(metric, str):
        if metric not in METRICS:
            raise ValueError(f"unknown metric {metric!r}; the named metrics are {', '.join(METRICS)}")
        return METRICS[metric], (_FAST[metric] if fast else None), metric
    if not callable(metric):
        raise ValueError(f"metric must be a name of METRICS or a callable, got {metric!r}")
    return metric, None, getattr(metric, "__name__", "metric")


# ----------------------------------------------------------------------------------- resampling


@dataclass(frozen=True)
class _Runs:
    """The windows grouped by run: row order, start and length of each run's block."""

    order: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    names: tuple[str, ...]

    @property
    def n(self) -> int:
        return len(self.names)

    def rows(self, r: int) -> np.ndarray:
        return self.order[self.starts[r]:self.starts[r] + self.lengths[r]]

    def concat(self, choice: np.ndarray) -> np.ndarray:
        """Rows of the drawn runs ``choice`` (shape ``(R,)``), concatenated, without a Python loop."""
        lengths = self.lengths[choice]
        ends = np.cumsum(lengths)
        total = int(ends[-1]) if ends.size else 0
        pos = np.arange(total) - np.repeat(ends - lengths, lengths) + np.repeat(self.starts[choice], lengths)
        return self.order[pos]


def _group_runs(run_ids: npt.ArrayLike, n: int) -> _Runs:
    ids = np.asarray(run_ids)
    if ids.ndim != 1:
        raise ValueError(f"run_ids must be one-dimensional, got shape {ids.shape}")
    if ids.size != n:
        raise ValueError(f"run_ids has {ids.size} entries but y_true has {n}")
    if n == 0:
        raise ValueError("no windows to bootstrap")
    names, codes = np.unique(ids.astype(str), return_inverse=True)
    order = np.argsort(codes, kind="stable")
    lengths = np.bincount(codes, minlength=len(names)).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return _Runs(order, starts, lengths, tuple(str(s) for s in names))


def _check_args(n_boot: int, level: float) -> tuple[int, float]:
    if isinstance(n_boot, bool) or int(n_boot) != n_boot or n_boot < 1:
        raise ValueError(f"n_boot must be a positive integer, got {n_boot!r}")
    if not 0.0 < float(level) < 1.0:
        raise ValueError(f"level must be between 0 and 1 (e.g. 0.95), got {level!r}")
    return int(n_boot), float(level)


def _check_pred(pred: npt.ArrayLike, n: int, name: str) -> np.ndarray:
    p = np.asarray(pred)
    if p.ndim == 0 or len(p) != n:
        raise ValueError(f"{name} has {p.shape[0] if p.ndim else 0} rows but y_true has {n}")
    return p


def _counts(choices: np.ndarray, r: int) -> np.ndarray:
    """``(B, R)`` draws of indices in ``0..r-1`` -> ``(B, r)`` how often each was drawn."""
    b = choices.shape[0]
    flat = (np.arange(b)[:, None] * r + choices).ravel()
    return np.bincount(flat, minlength=b * r).reshape(b, r).astype(np.float64)


def _run_stats(fast: _Fast, y: np.ndarray, p: np.ndarray, runs: _Runs) -> np.ndarray:
    """``(R, k)`` sums of each run's statistics."""
    if fast.per_window is not None:
        w = fast.per_window(y, p)[runs.order]
        return np.add.reduceat(w, runs.starts, axis=0)  # every run has a window: no empty block
    assert fast.per_run is not None
    return np.stack([fast.per_run(y[rows], p[rows]) for rows in (runs.rows(r) for r in range(runs.n))])


def _values(
    fn: MetricFn, fast: _Fast | None, y: np.ndarray, p: np.ndarray, runs: _Runs, choices: np.ndarray
) -> np.ndarray:
    """The metric of each resample (rows of ``choices``: drawn run indices)."""
    if fast is not None:
        return fast.finish(_counts(choices, runs.n) @ _run_stats(fast, y, p, runs))
    out = np.empty(len(choices))
    for b, choice in enumerate(choices):
        rows = runs.concat(choice)
        out[b] = fn(y[rows], p[rows])
    return out


def _percentile(values: np.ndarray, level: float, what: str) -> tuple[float, float]:
    ok = np.isfinite(values)
    if not ok.all():
        warn(f"{what}: {int((~ok).sum())} of {values.size} bootstrap resamples gave no value and were left out")
    if not ok.any():
        return float("nan"), float("nan")
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(values[ok], [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def _prepare(
    metric: str | MetricFn, y_true: npt.ArrayLike, run_ids: npt.ArrayLike, n_boot: int, level: float, fast: bool
) -> tuple[MetricFn, _Fast | None, str, np.ndarray, _Runs, int, float]:
    fn, fst, name = _resolve(metric, fast)
    n_boot, level = _check_args(n_boot, level)
    y = np.asarray(y_true)
    if y.ndim != 1:
        raise ValueError(f"y_true must be one-dimensional, got shape {y.shape}")
    runs = _group_runs(run_ids, len(y))
    if runs.n == 1:
        warn(f"{name}: only one run ({runs.names[0]!r}); a run bootstrap cannot show any spread")
    return fn, fst, name, y, runs, n_boot, level


def bootstrap_distribution(
    metric: str | MetricFn,
    y_true: npt.ArrayLike,
    y_pred_or_proba: npt.ArrayLike,
    run_ids: npt.ArrayLike,
    n_boot: int = DEFAULT_N_BOOT,
    seed: int = 0,
    fast: bool = True,
) -> np.ndarray:
    """The metric of each of ``n_boot`` run resamples (what :func:`bootstrap_runs` takes percentiles of).

    Parameters are those of :func:`bootstrap_runs`.

    Returns
    -------
    array of float, shape (n_boot,)

    Examples
    --------
    >>> v = bootstrap_distribution("accuracy", [0, 0, 1, 1], [0, 0, 1, 0], ["a", "a", "b", "b"], n_boot=400)
    >>> sorted(set(v.tolist()))   # runs aa, ab/ba, bb
    [0.5, 0.75, 1.0]
    """
    fn, fst, _, y, runs, n_boot, _ = _prepare(metric, y_true, run_ids, n_boot, 0.5, fast)
    p = _check_pred(y_pred_or_proba, len(y), "y_pred_or_proba")
    choices = np.random.default_rng(seed).integers(0, runs.n, size=(n_boot, runs.n))
    return _values(fn, fst, y, p, runs, choices)


def bootstrap_runs(
    metric: str | MetricFn,
    y_true: npt.ArrayLike,
    y_pred_or_proba: npt.ArrayLike,
    run_ids: npt.ArrayLike,
    n_boot: int = DEFAULT_N_BOOT,
    level: float = DEFAULT_LEVEL,
    seed: int = 0,
    fast: bool = True,
) -> Interval:
    """Percentile interval of a metric over resampled runs (module docstring).

    Parameters
    ----------
    metric : str or callable
        A name of :data:`METRICS` (``"accuracy"``, ``"macro_f1"``, ``"ece"``,
        ``"brier"``, ``"log_loss"``, ``"mu_rmse"``, ``"mu_mae"``,
        ``"mu_coverage"``, ``"mu_width"``) or ``metric(y_true, pred) -> float``.
    y_true : array, shape (n,)
        True labels (or true mu for the mu metrics) of every window.
    y_pred_or_proba : array, shape (n,) or (n, k)
        What the metric scores: labels, probabilities, mu or the mu interval.
    run_ids : array, shape (n,)
        The run of each window; the resampling unit.
    n_boot : int
        Resamples (default 2000).
    level : float
        Coverage of the interval (default 0.95).
    seed : int
        Seed of ``numpy.random.default_rng``.
    fast : bool
        Use the per-run-sum path of a named metric (default); False recomputes
        the metric on each resample's windows (same draws, same result to rounding).

    Returns
    -------
    Interval
        ``method="run_bootstrap"``.

    Examples
    --------
    >>> iv = bootstrap_runs("accuracy", [0, 0, 1, 1, 2, 2], [0, 0, 1, 0, 2, 2], ["a", "a", "b", "b", "c", "c"])
    >>> round(iv.estimate, 4), iv.n_runs, iv.low <= iv.estimate <= iv.high
    (0.8333, 3, True)
    """
    fn, fst, name, y, runs, n_boot, level = _prepare(metric, y_true, run_ids, n_boot, level, fast)
    p = _check_pred(y_pred_or_proba, len(y), "y_pred_or_proba")
    estimate = float(fn(y, p))
    choices = np.random.default_rng(seed).integers(0, runs.n, size=(n_boot, runs.n))
    lo, hi = _percentile(_values(fn, fst, y, p, runs, choices), level, name)
    return Interval(estimate, lo, hi, level, runs.n, n_boot, "run_bootstrap")


def bootstrap_runs_and_seeds(
    metric: str | MetricFn,
    y_true: npt.ArrayLike,
    per_seed: Mapping[int, npt.ArrayLike],
    run_ids: npt.ArrayLike,
    n_boot: int = DEFAULT_N_BOOT,
    level: float = DEFAULT_LEVEL,
    seed: int = 0,
    fast: bool = True,
) -> Interval:
    """Two-level percentile interval over training seeds and runs (module docstring).

    Each resample draws the seeds with replacement, then the runs with
    replacement, and takes the mean over the drawn seeds (with multiplicity)
    of each one's metric on the drawn runs' windows.

    Parameters
    ----------
    metric, y_true, run_ids, n_boot, level, seed, fast
        As in :func:`bootstrap_runs`.
    per_seed : mapping training seed -> array, shape (n,) or (n, k)
        Each seed's model's predictions on the same windows, in the order of ``y_true``.

    Returns
    -------
    Interval
        ``method="seed_run_bootstrap"``, ``estimate`` = ``seed_mean`` (mean of the
        per-seed metrics on all windows), ``seed_min``/``seed_max``, ``n_seeds``.

    Examples
    --------
    >>> y, runs = [0, 0, 1, 1], ["a", "a", "b", "b"]
    >>> iv = bootstrap_runs_and_seeds("accuracy", y, {1: [0, 0, 1, 1], 2: [0, 1, 1, 1]}, runs, n_boot=200)
    >>> iv.estimate, iv.seed_min, iv.seed_max, iv.n_seeds
    (0.875, 0.75, 1.0, 2)
    """
    fn, fst, name, y, runs, n_boot, level = _prepare(metric, y_true, run_ids, n_boot, level, fast)
    if not isinstance(per_seed, Mapping) or not per_seed:
        raise ValueError("per_seed must be a non-empty mapping of training seed -> predictions")
    seeds = list(per_seed)
    preds = [_check_pred(per_seed[s], len(y), f"predictions of seed {s}") for s in seeds]
    shapes = {p.shape for p in preds}
    if len(shapes) > 1:
        raise ValueError(f"the seeds' predictions differ in shape: {sorted(shapes)}")
    per_seed_value = np.array([float(fn(y, p)) for p in preds])
    n_seeds = len(seeds)
    rng = np.random.default_rng(seed)
    seed_choices = rng.integers(0, n_seeds, size=(n_boot, n_seeds))
    run_choices = rng.integers(0, runs.n, size=(n_boot, runs.n))
    seed_counts = _counts(seed_choices, n_seeds)  # (B, S)
    values = np.zeros((n_boot, n_seeds))  # metric of seed s on resample b's runs (where drawn)
    if fst is not None:
        run_counts = _counts(run_choices, runs.n)
        for s, p in enumerate(preds):
            values[:, s] = fst.finish(run_counts @ _run_stats(fst, y, p, runs))
    else:
        for b in range(n_boot):
            rows = runs.concat(run_choices[b])
            for k in np.flatnonzero(seed_counts[b]).tolist():
                values[b, k] = fn(y[rows], preds[k][rows])
    drawn = np.where(seed_counts > 0, values, 0.0)  # a NaN of a drawn seed stays NaN
    boot = (drawn * seed_counts).sum(axis=1) / n_seeds
    lo, hi = _percentile(boot, level, name)
    mean = float(np.mean(per_seed_value))
    return Interval(
        mean, lo, hi, level, runs.n, n_boot, "seed_run_bootstrap", n_seeds=n_seeds, seed_mean=mean,
        seed_min=float(np.min(per_seed_value)), seed_max=float(np.max(per_seed_value)),
    )


def paired_difference(
    metric: str | MetricFn,
    y_true: npt.ArrayLike,
    pred_a: npt.ArrayLike,
    pred_b: npt.ArrayLike,
    run_ids: npt.ArrayLike,
    n_boot: int = DEFAULT_N_BOOT,
    level: float = DEFAULT_LEVEL,
    seed: int = 0,
    fast: bool = True,
) -> Interval:
    """Percentile interval of ``metric(A) - metric(B)`` with both models scored on the same resampled runs.

    Parameters
    ----------
    metric, y_true, run_ids, n_boot, level, seed, fast
        As in :func:`bootstrap_runs`.
    pred_a, pred_b : array, shape (n,) or (n, k)
        The two models' predictions on the same windows.

    Returns
    -------
    Interval
        ``method="paired_run_bootstrap"``; an interval wholly above 0 says A scores higher.

    Examples
    --------
    >>> y, runs = [0, 0, 1, 1, 2, 2], ["a", "a", "b", "b", "c", "c"]
    >>> d = paired_difference("accuracy", y, [0, 0, 1, 1, 2, 2], [0, 0, 1, 0, 2, 0], runs)
    >>> round(d.estimate, 4), d.low >= 0.0
    (0.3333, True)
    """
    fn, fst, name, y, runs, n_boot, level = _prepare(metric, y_true, run_ids, n_boot, level, fast)
    pa = _check_pred(pred_a, len(y), "pred_a")
    pb = _check_pred(pred_b, len(y), "pred_b")
    estimate = float(fn(y, pa)) - float(fn(y, pb))
    choices = np.random.default_rng(seed).integers(0, runs.n, size=(n_boot, runs.n))
    diff = _values(fn, fst, y, pa, runs, choices) - _values(fn, fst, y, pb, runs, choices)
    lo, hi = _percentile(diff, level, f"{name} difference")
    return Interval(estimate, lo, hi, level, runs.n, n_boot, "paired_run_bootstrap")


def run_names(run_ids: npt.ArrayLike) -> Sequence[str]:
    """The distinct runs in the order the bootstrap indexes them (sorted as strings)."""
    ids = np.asarray(run_ids)
    return _group_runs(ids, ids.size).names


__all__ = [
    "DEFAULT_LEVEL", "DEFAULT_N_BOOT", "METRICS", "Interval", "MetricFn", "bootstrap_distribution",
    "bootstrap_runs", "bootstrap_runs_and_seeds", "mu_metrics", "paired_difference", "run_names",
]
