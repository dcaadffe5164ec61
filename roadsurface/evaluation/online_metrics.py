"""Metrics of an online (streaming) surface estimate: delays, false changes, calibration, selectivity.

Every function takes plain arrays of one run's ticks (or pooled ticks) and
never imports :mod:`roadsurface.online`, so the definitions below are the whole
story. Surfaces are the integer labels of Table 5.2 (0 ice, 1 wet, 2 dry) and
:data:`UNKNOWN` (-1) for "no surface reported" (the estimator was not confident
enough, or warming up, or reset); a true surface of -1 means the tick has no
ground truth and is left out of every score.

Definitions (``t_i`` tick times, ``y_i`` true surface, ``r_i`` reported
surface, ``p_i`` probabilities over the three surfaces):

* **Surface change** (:func:`surface_changes`): a tick ``c`` with
  ``y_c != y_{c-1}`` after which the new surface holds for at least
  ``min_dwell_s`` (the next change of ``y``, or the last tick, comes at least
  ``min_dwell_s`` after ``t_c``). Shorter stretches are not changes of their
  own (their ticks still count everywhere else).
* **Detection delay** (:func:`detection_delays`): for a change at ``t_c`` to
  surface ``s``, ``d = t_j - t_c`` with ``j`` the first tick ``t_j >= t_c``
  whose reported surface is ``s``, searched until the next change of ``y``
  (of any length) or the end of the run. None found: the change is never
  detected (``d = NaN``). A change is **excited** when the excitation of some
  tick in ``[t_c, t_c + excited_within_s)`` is at least the estimator's
  excitation threshold: the car then asked enough of the tyres to be seen.
  :func:`summarise_delays` reports the median and the 90th percentile
  (``numpy.percentile``, linear interpolation) of the detected delays and the
  share of changes never detected, for all changes and for the excited ones.
* **False changes per hour** (:func:`false_changes`): the true surface is cut
  into maximal stretches of constant ``y``. In each stretch ``[t_a, t_b)`` the
  first ``m = min(d_a, settle_s)`` seconds are a settling margin (``d_a`` the
  time from ``t_a`` to the first tick reporting ``y``; the first stretch of a
  run starts at its first tick, so warm-up is a margin too). After it, the
  reported *known* surface (unknown ticks skipped: an unknown gap is no change)
  is followed tick by tick; a **change** is a known ``r_i`` different from the
  last known reported value before it (the first known value of a run is a
  change from nothing); it is **false** when ``r_i != y_i``. The rate is the
  number of false changes over the hours of the evaluated stretches,
  ``sum (t_b - t_a - m)`` with ``t_b`` the next stretch's first tick (the last
  tick for the run's last stretch).
* **Expected calibration error** (:func:`reliability`): the top probability
  ``c_i = max_k p_ik`` and the prediction ``argmax_k p_ik``; ten equal-width
  bins ``B_b = ((b-1)/10, b/10]`` (the first also holds 0);
  ``ECE = sum_b (|B_b| / n) |acc(B_b) - conf(B_b)|`` with ``acc`` the share of
  correct predictions and ``conf`` the mean top probability in the bin (Guo et
  al., *On Calibration of Modern Neural Networks*, ICML 2017, eq. 3; Naeini et
  al., AAAI 2015). The binning is
  :func:`roadsurface.evaluation.probability.reliability_curve`'s, so the
  numbers match ``roadsurface evaluate``'s; rows with a NaN probability or no
  truth are left out.
* **Selective scores** (:func:`selective_scores`): coverage
  ``= #{r_i != -1} / n``; selective accuracy ``= #{r_i = y_i} / #{r_i != -1}``
  (the accuracy of the confident estimates); ``accuracy_all = #{r_i = y_i} / n``
  (every tick counted, unknown as wrong).
* **Risk-coverage curve** (:func:`risk_coverage`; Geifman & El-Yaniv,
  *Selective Classification for Deep Neural Networks*, NeurIPS 2017): for each
  threshold ``tau`` among the distinct confidences, the accepted ticks are
  those with a finite probability and ``c_i >= tau``; coverage is their share
  of all ``n`` ticks and risk the share of them whose ``argmax p_i`` is wrong.
  ``aurc`` is the area under the step curve from coverage 0 to the largest
  coverage, ``sum_g (cov_g - cov_{g-1}) risk_g``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..data.surfaces import N_SURFACES, SURFACE_NAMES
from .probability import reliability_curve

UNKNOWN = -1
"""Label of a tick with no surface (reported: not confident / warming up / reset; true: no ground truth)."""

DEFAULT_MIN_DWELL_S = 3.0
"""A new true surface must hold this long to count as a surface change."""
DEFAULT_SETTLE_S = 5.0
"""Longest settling margin after a true change before reported changes count as false."""
DEFAULT_EXCITED_WITHIN_S = 2.0
"""A change is excited when the excitation crosses the threshold within this time after it."""
DEFAULT_BINS = 10
"""Equal-width bins of the top probability for the ECE and the reliability diagram."""


# ----------------------------------------------------------------------------- inputs


def surface_codes(labels: Iterable[Any]) -> npt.NDArray[np.int64]:
    """Surface names (``"ice"``, ``"wet"``, ``"dry"``, ``"unknown"``) or integer labels as 0/1/2/-1.

    Examples
    --------
    >>> surface_codes(["ice", "unknown", "dry", 1]).tolist()
    [0, -1, 2, 1]
    """
    index = {name: i for i, name in enumerate(SURFACE_NAMES)}
    out = []
    for x in labels:
        if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
            v = int(x)
            if not UNKNOWN <= v < N_SURFACES:
                raise ValueError(f"surface label {v} is not one of -1, 0, 1, 2")
            out.append(v)
            continue
        word = str(x).strip().lower()
        if word in index:
            out.append(index[word])
        elif word in ("unknown", "", "nan", "none"):
            out.append(UNKNOWN)
        else:
            raise ValueError(f"unknown surface {x!r}; expected ice, wet, dry or unknown")
    return np.asarray(out, dtype=np.int64)


def _times(times: npt.ArrayLike) -> npt.NDArray[np.float64]:
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"times must be one-dimensional, got shape {t.shape}")
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"times must be finite; tick {i} is {t[i]}")
    if t.size > 1 and (np.diff(t) <= 0).any():
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"times must increase; tick {i + 1} at {t[i + 1]:g} s follows {t[i]:g} s")
    return t


def _labels(y: npt.ArrayLike, n: int, name: str) -> npt.NDArray[np.int64]:
    a = np.asarray(y)
    if a.shape != (n,):
        raise ValueError(f"{name} must have one label per tick ({n}), got shape {a.shape}")
    out = a.astype(np.int64)
    bad = (out < UNKNOWN) | (out >= N_SURFACES)
    if bad.any():
        raise ValueError(f"{name} holds labels outside -1..{N_SURFACES - 1}: {sorted(set(out[bad].tolist()))[:5]}")
    return out


def _proba(p: npt.ArrayLike, n: int) -> npt.NDArray[np.float64]:
    a = np.asarray(p, dtype=np.float64)
    if a.shape != (n, N_SURFACES):
        raise ValueError(f"probabilities must have shape ({n}, {N_SURFACES}), got {a.shape}")
    return a


def _pair_proba(y_true: npt.ArrayLike, proba: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    y = np.asarray(y_true)
    if y.ndim != 1:
        raise ValueError(f"y_true must be one-dimensional, got shape {y.shape}")
    return _labels(y, y.size, "y_true"), _proba(proba, y.size)


def _num(x: float) -> float | None:
    """JSON-friendly float: None for NaN."""
    return None if not math.isfinite(x) else float(x)


# ----------------------------------------------------------------------------- changes and delays


def surface_changes(
    times: npt.ArrayLike, true_surface: npt.ArrayLike, min_dwell_s: float = DEFAULT_MIN_DWELL_S
) -> npt.NDArray[np.int64]:
    """Indices of the ticks where the true surface changes and then holds for ``min_dwell_s``.

    Parameters
    ----------
    times : array of float, shape (n,)
        Tick times (s), increasing.
    true_surface : array of int, shape (n,)
        True surface per tick (0/1/2; -1 no truth: a change to or from -1 is no change).
    min_dwell_s : float
        The next change of the true surface (or the last tick) must come at
        least this long after the change.

    Returns
    -------
    ndarray of int64
        The first tick off the old surface of each change between two
        stretches that hold (short stretches in between, such as the ticks
        of a crossing where the wheels straddle two surfaces, are part of the
        change; a short excursion that returns to the same surface is none).

    Examples
    --------
    >>> surface_changes([0, 1, 2, 3, 4, 5], [0, 0, 2, 2, 2, 2], min_dwell_s=3).tolist()
    [2]
    """
    t = _times(times)
    y = _labels(true_surface, t.size, "true_surface")
    return np.asarray([c for c, _, _ in _stable_changes(t, y, min_dwell_s)], dtype=np.int64)


def _stable_changes(t: np.ndarray, y: np.ndarray, min_dwell_s: float) -> list[tuple[int, int, int]]:
    """``(first tick off the old surface, old surface, new surface)`` of each change between stable stretches.

    A stretch is stable when it holds for ``min_dwell_s`` (the last one: to
    the end). The few ticks in between - a car crossing from dry to ice has
    its four wheels on both for a moment, and their mean friction reads
    "wet" - belong to the change, which starts where the old surface ends.
    """
    if t.size < 2:
        return []
    starts = np.concatenate([[0], np.flatnonzero(y[1:] != y[:-1]) + 1])
    ends = np.append(t[starts[1:]], t[-1])
    out: list[tuple[int, int, int]] = []
    stable = int(y[0])
    pending: int | None = None
    for k, (c, end) in enumerate(zip(starts, ends, strict=True)):
        if k == 0:
            continue
        label = int(y[c])
        if label == UNKNOWN or end - t[c] < min_dwell_s - 1e-9:
            pending = int(c) if pending is None else pending
            continue
        if label != stable and stable != UNKNOWN:
            out.append((int(c) if pending is None else pending, stable, label))
        stable, pending = label, None
    return out


@dataclass(frozen=True)
class SurfaceChange:
    """One true surface change and how fast the estimate followed it.

    Attributes
    ----------
    time_s : float
        Time of the change (the first tick on the new surface).
    before, after : str
        The surfaces before and after.
    delay_s : float
        Time to the first tick reporting ``after``; NaN when never detected
        before the next change or the end.
    excited : bool
        The excitation reached the threshold within ``excited_within_s`` after the change.
    """

    time_s: float
    before: str
    after: str
    delay_s: float
    excited: bool

    @property
    def detected(self) -> bool:
        """Whether the new surface was reported before the next change."""
        return math.isfinite(self.delay_s)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``delay_s`` None when never detected)."""
        d = asdict(self)
        d["delay_s"] = _num(self.delay_s)
        return d


def detection_delays(
    times: npt.ArrayLike,
    true_surface: npt.ArrayLike,
    reported: npt.ArrayLike,
    excitation: npt.ArrayLike | None = None,
    excitation_threshold: float = math.nan,
    min_dwell_s: float = DEFAULT_MIN_DWELL_S,
    excited_within_s: float = DEFAULT_EXCITED_WITHIN_S,
) -> list[SurfaceChange]:
    """The detection delay of every surface change of one run (module docstring).

    Parameters
    ----------
    times : array of float, shape (n,)
        Tick times (s).
    true_surface, reported : array of int, shape (n,)
        True and reported surface per tick (-1 unknown).
    excitation : array of float, shape (n,), optional
        Excitation per tick (NaN where none); without it no change is excited.
    excitation_threshold : float
        The estimator's excitation threshold.
    min_dwell_s : float
        See :func:`surface_changes`.
    excited_within_s : float
        Window after a change in which the excitation must reach the threshold.

    Returns
    -------
    list of SurfaceChange

    Examples
    --------
    >>> t = [0, 1, 2, 3, 4, 5, 6]
    >>> [c.delay_s for c in detection_delays(t, [0, 0, 2, 2, 2, 2, 2], [0, 0, 0, -1, 2, 2, 2])]
    [2.0]
    """
    t = _times(times)
    y = _labels(true_surface, t.size, "true_surface")
    r = _labels(reported, t.size, "reported")
    e = np.full(t.size, np.nan) if excitation is None else np.asarray(excitation, dtype=np.float64)
    if e.shape != t.shape:
        raise ValueError(f"excitation must have one value per tick ({t.size}), got shape {e.shape}")
    changes = _stable_changes(t, y, min_dwell_s)
    out = []
    for j, (c, before, after) in enumerate(changes):
        stop = changes[j + 1][0] if j + 1 < len(changes) else t.size
        hits = np.flatnonzero(r[c:stop] == after)
        delay = round(float(t[c + hits[0]] - t[c]), 9) if hits.size else math.nan  # 0.3, not 0.30000000000000071
        near = (t >= t[c]) & (t < t[c] + excited_within_s)
        with np.errstate(invalid="ignore"):
            excited = bool(math.isfinite(excitation_threshold) and np.any(e[near] >= excitation_threshold))
        out.append(SurfaceChange(float(t[c]), SURFACE_NAMES[before], SURFACE_NAMES[after], delay, excited))
    return out


def _delay_stats(changes: Sequence[SurfaceChange]) -> dict[str, Any]:
    d = np.array([c.delay_s for c in changes if c.detected], dtype=np.float64)
    n = len(changes)
    return {
        "changes": n,
        "detected": int(d.size),
        "median_s": _num(float(np.median(d))) if d.size else None,
        "p90_s": _num(float(np.percentile(d, 90))) if d.size else None,
        "share_undetected": _num((n - d.size) / n) if n else None,
    }


def summarise_delays(changes: Iterable[SurfaceChange]) -> dict[str, Any]:
    """Median and 90th percentile of the detected delays, share never detected; all and excited changes.

    Returns
    -------
    dict
        ``changes``, ``detected``, ``median_s``, ``p90_s``, ``share_undetected``
        (None where undefined) and ``excited`` with the same keys over the
        excited changes.

    Examples
    --------
    >>> cs = [SurfaceChange(0.0, "ice", "dry", d, True) for d in (1.0, 3.0, math.nan)]
    >>> s = summarise_delays(cs)
    >>> s["median_s"], round(s["share_undetected"], 3)
    (2.0, 0.333)
    """
    cs = list(changes)
    out = _delay_stats(cs)
    out["excited"] = _delay_stats([c for c in cs if c.excited])
    return out


# ----------------------------------------------------------------------------- false changes


@dataclass(frozen=True)
class FalseChanges:
    """False reported changes on stretches of constant true surface.

    Attributes
    ----------
    count : int
        False changes.
    changes : int
        All reported changes counted in the evaluated time (true and false).
    hours : float
        Evaluated time (the stretches less their settling margins), hours.
    times_s : tuple of float
        Tick time of each false change.
    """

    count: int
    changes: int
    hours: float
    times_s: tuple[float, ...] = ()

    @property
    def per_hour(self) -> float:
        """``count / hours``; NaN for no evaluated time."""
        return self.count / self.hours if self.hours > 0 else math.nan

    def __add__(self, other: FalseChanges) -> FalseChanges:
        return FalseChanges(self.count + other.count, self.changes + other.changes, self.hours + other.hours,
                            self.times_s + other.times_s)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"count": self.count, "reported_changes": self.changes, "hours": self.hours,
                "per_hour": _num(self.per_hour)}


def false_changes(
    times: npt.ArrayLike,
    true_surface: npt.ArrayLike,
    reported: npt.ArrayLike,
    settle_s: float = DEFAULT_SETTLE_S,
) -> FalseChanges:
    """Count the false reported changes of one run (module docstring for the definition).

    Parameters
    ----------
    times : array of float, shape (n,)
        Tick times (s).
    true_surface, reported : array of int, shape (n,)
        True and reported surface per tick (-1 unknown). Stretches without
        truth are not evaluated.
    settle_s : float
        Longest settling margin after the start of a stretch.

    Returns
    -------
    FalseChanges

    Examples
    --------
    >>> t = np.arange(10.0)
    >>> fc = false_changes(t, [0] * 10, [0, 0, 0, 2, 2, -1, 0, 0, 0, 0], settle_s=1.0)
    >>> fc.count, fc.changes, round(fc.hours * 3600, 6)
    (1, 3, 9.0)
    """
    t = _times(times)
    y = _labels(true_surface, t.size, "true_surface")
    r = _labels(reported, t.size, "reported")
    if t.size == 0:
        return FalseChanges(0, 0, 0.0)
    starts = np.concatenate([[0], np.flatnonzero(y[1:] != y[:-1]) + 1])
    stops = np.append(starts[1:], t.size)
    count = changes = 0
    seconds = 0.0
    when: list[float] = []
    last_known = UNKNOWN
    for a, b in zip(starts, stops, strict=True):
        t_end = t[b] if b < t.size else t[-1]
        truth = y[a]
        hits = np.flatnonzero(r[a:b] == truth)
        margin = min(float(t[a + hits[0]] - t[a]) if hits.size else math.inf, settle_s)
        for i in range(a, b):
            if r[i] == UNKNOWN:
                continue
            new = r[i] != last_known
            last_known = int(r[i])
            if truth == UNKNOWN or t[i] < t[a] + margin - 1e-9 or not new:
                continue
            changes += 1
            if r[i] != truth:
                count += 1
                when.append(float(t[i]))
        if truth != UNKNOWN:
            seconds += max(0.0, float(t_end - t[a]) - margin)
    return FalseChanges(count, changes, seconds / 3600.0, tuple(when))


# ----------------------------------------------------------------------------- calibration


@dataclass(frozen=True)
class Reliability:
    """A reliability diagram's bins and the expected calibration error.

    Attributes
    ----------
    edges : ndarray, shape (n_bins + 1,)
        Bin edges of the top probability.
    counts : ndarray of int, shape (n_bins,)
        Rows per bin.
    confidence : ndarray, shape (n_bins,)
        Mean top probability per bin (NaN for an empty bin).
    accuracy : ndarray, shape (n_bins,)
        Share of correct predictions per bin (NaN for an empty bin).
    ece : float
        Expected calibration error; NaN for no rows.
    n : int
        Rows scored.
    """

    edges: npt.NDArray[np.float64]
    counts: npt.NDArray[np.int64]
    confidence: npt.NDArray[np.float64]
    accuracy: npt.NDArray[np.float64]
    ece: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (None for empty bins)."""
        return {
            "ece": _num(self.ece),
            "n": self.n,
            "edges": self.edges.tolist(),
            "counts": self.counts.tolist(),
            "confidence": [_num(float(x)) for x in self.confidence],
            "accuracy": [_num(float(x)) for x in self.accuracy],
        }


def reliability(y_true: npt.ArrayLike, proba: npt.ArrayLike, n_bins: int = DEFAULT_BINS) -> Reliability:
    """Bin the top probability into ``n_bins`` equal-width bins; compute the ECE (module docstring).

    Parameters
    ----------
    y_true : array of int, shape (n,)
        True surfaces (-1 rows are left out).
    proba : array of float, shape (n, 3)
        Probabilities per surface (rows with a NaN are left out).
    n_bins : int
        Number of bins on [0, 1].

    Returns
    -------
    Reliability

    Examples
    --------
    >>> r = reliability([0, 0, -1], [[0.9, 0.05, 0.05], [0.65, 0.35, 0.0], [0.5, 0.5, 0.0]])
    >>> round(r.ece, 3), r.n  # bins (0.6, 0.7] and (0.8, 0.9]: (|1 - 0.65| + |1 - 0.9|) / 2
    (0.225, 2)
    """
    y, p = _pair_proba(y_true, proba)
    keep = y != UNKNOWN
    curve = reliability_curve(p[keep], y[keep], n_bins)
    return Reliability(curve.edges, curve.count, curve.confidence, curve.accuracy, curve.ece, int(curve.count.sum()))


def expected_calibration_error(y_true: npt.ArrayLike, proba: npt.ArrayLike, n_bins: int = DEFAULT_BINS) -> float:
    """The ECE of :func:`reliability` alone.

    Examples
    --------
    >>> expected_calibration_error([1], [[0.0, 1.0, 0.0]])
    0.0
    """
    return reliability(y_true, proba, n_bins).ece


# ----------------------------------------------------------------------------- selective prediction


def selective_scores(y_true: npt.ArrayLike, reported: npt.ArrayLike) -> dict[str, Any]:
    """Coverage and accuracy of the confident estimates, and the accuracy of every tick.

    Ticks without truth (-1) are left out.

    Returns
    -------
    dict
        ``ticks``, ``confident``, ``coverage``, ``selective_accuracy``,
        ``accuracy_all`` (None where undefined).

    Examples
    --------
    >>> s = selective_scores([0, 0, 1, 2], [0, -1, 1, 0])
    >>> s["coverage"], round(s["selective_accuracy"], 3), s["accuracy_all"]
    (0.75, 0.667, 0.5)
    """
    y = np.asarray(y_true)
    if y.ndim != 1:
        raise ValueError(f"y_true must be one-dimensional, got shape {y.shape}")
    y = _labels(y, y.size, "y_true")
    r = _labels(reported, y.size, "reported")
    keep = y != UNKNOWN
    y, r = y[keep], r[keep]
    n = int(y.size)
    confident = r != UNKNOWN
    n_conf = int(confident.sum())
    n_right = int((r == y).sum())
    return {
        "ticks": n,
        "confident": n_conf,
        "coverage": n_conf / n if n else None,
        "selective_accuracy": n_right / n_conf if n_conf else None,
        "accuracy_all": n_right / n if n else None,
    }


@dataclass(frozen=True)
class RiskCoverage:
    """The risk-coverage curve of a confidence threshold swept over its values.

    Attributes
    ----------
    thresholds : ndarray
        Distinct confidences, decreasing.
    coverage : ndarray
        Share of all ticks accepted at each threshold (``c >= tau``).
    risk : ndarray
        Share of the accepted ticks classified wrongly.
    aurc : float
        Area under the step curve (NaN for no accepted tick).
    """

    thresholds: npt.NDArray[np.float64]
    coverage: npt.NDArray[np.float64]
    risk: npt.NDArray[np.float64]
    aurc: float

    def at(self, threshold: float) -> tuple[float, float]:
        """(coverage, risk) of accepting ``confidence >= threshold`` (coverage 0, risk NaN when none)."""
        ok = self.thresholds >= threshold
        if not ok.any():
            return 0.0, math.nan
        i = int(np.flatnonzero(ok)[-1])
        return float(self.coverage[i]), float(self.risk[i])

    def to_dict(self, max_points: int = 200) -> dict[str, Any]:
        """JSON-ready form, thinned to at most ``max_points`` points (the endpoints kept)."""
        n = self.thresholds.size
        idx = np.unique(np.linspace(0, n - 1, min(n, max_points)).round().astype(np.int64)) if n else np.zeros(0, int)
        return {"aurc": _num(self.aurc), "thresholds": self.thresholds[idx].tolist(),
                "coverage": self.coverage[idx].tolist(), "risk": self.risk[idx].tolist()}


def risk_coverage(y_true: npt.ArrayLike, proba: npt.ArrayLike) -> RiskCoverage:
    """Sweep the confidence threshold over the top probability (module docstring).

    Parameters
    ----------
    y_true : array of int, shape (n,)
        True surfaces (-1 rows are left out of ``n``).
    proba : array of float, shape (n, 3)
        Probabilities; a row with a NaN is never accepted but counts in ``n``.

    Returns
    -------
    RiskCoverage

    Examples
    --------
    >>> rc = risk_coverage([0, 1, 2, 0], [[.9, .05, .05], [.2, .7, .1], [.6, .2, .2], [np.nan] * 3])
    >>> rc.coverage.tolist(), rc.risk.round(3).tolist()
    ([0.25, 0.5, 0.75], [0.0, 0.0, 0.333])
    """
    y, p = _pair_proba(y_true, proba)
    keep = y != UNKNOWN
    p, y = p[keep], y[keep]
    n = int(y.size)
    ok = np.isfinite(p).all(axis=1)
    conf = p[ok].max(axis=1) if ok.any() else np.zeros(0)
    wrong = (p[ok].argmax(axis=1) != y[ok]) if ok.any() else np.zeros(0, dtype=bool)
    order = np.argsort(-conf, kind="stable")
    conf, wrong = conf[order], wrong[order]
    if conf.size == 0:
        empty = np.zeros(0)
        return RiskCoverage(empty, empty, empty, math.nan)
    # the last index of each group of equal confidence: a threshold accepts whole groups
    last = np.append(np.flatnonzero(conf[1:] != conf[:-1]), conf.size - 1)
    accepted = last + 1
    errors = np.cumsum(wrong)[last]
    coverage = accepted / n
    risk = errors / accepted
    widths = np.diff(np.concatenate([[0.0], coverage]))
    return RiskCoverage(conf[last].astype(np.float64), coverage.astype(np.float64), risk.astype(np.float64),
                        float(np.sum(widths * risk)))


def mu_abs_error(mu_true: npt.ArrayLike, mu_est: npt.ArrayLike) -> float | None:
    """Mean absolute error of the friction estimate over the ticks where both are finite (None if none).

    Examples
    --------
    >>> round(mu_abs_error([0.1, 0.9, np.nan], [0.2, 0.6, 0.5]), 6)
    0.2
    """
    a = np.asarray(mu_true, dtype=np.float64)
    b = np.asarray(mu_est, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"mu_true has shape {a.shape} but mu_est {b.shape}")
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.mean(np.abs(a[ok] - b[ok]))) if ok.any() else None
