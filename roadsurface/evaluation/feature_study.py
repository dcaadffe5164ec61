"""Which channels matter: Pearson correlation with mu, mutual information, permutation importance, subsets.

The thesis's Future Work (Section 6.2) asks which of the 15 channels carry
the surface, proposing the Pearson correlation of each with the friction
coefficient (eq. 6.1) ::

    r = sum (x_i - x_bar)(y_i - y_bar) / sqrt( sum (x_i - x_bar)^2 * sum (y_i - y_bar)^2 )

and noting it sees only linear dependence. This module computes, per channel:

* :func:`pearson_channels` - eq. 6.1 between each channel's **window mean**
  and the window's mu;
* :func:`mutual_information` - the mutual information (nats) between each
  feature and the surface label, scikit-learn's k-nearest-neighbour estimator
  ``mutual_info_classif`` (Kraskov, Stoegbauer & Grassberger 2004; Ross 2014),
  which also sees non-linear dependence;
* :func:`permutation_importance_windows` - the accuracy a fitted model loses
  when one channel (or a group of channels, permuted together) is shuffled
  across windows, the whole window at once (Breiman 2001; Fisher, Rudin &
  Dominici 2019): the model's own use of the channel;
* :func:`channel_subset_search` - greedy backward elimination: from all
  channels, repeatedly drop the channel whose removal keeps the highest
  validation score, recording the path; :func:`smallest_keeping` picks the
  smallest subset within a tolerance of the full set's score.

:func:`write_feature_study` writes ``feature_study.md`` (a table),
``feature_study.json`` and ``feature_study.png`` (bars of ``|r|``, mutual
information and permutation importance per channel) into a result folder,
atomically. Channels are named in
:data:`~roadsurface.data.channels.CHANNEL_NAMES` order.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from .._io import atomic_dir, write_json, write_text  # noqa: E402
from .._warn import warn  # noqa: E402
from ..data.channels import CHANNEL_NAMES  # noqa: E402

MARKDOWN_FILE = "feature_study.md"
JSON_FILE = "feature_study.json"
FIGURE_FILE = "feature_study.png"


class Predictor(Protocol):
    """Anything with ``predict(X) -> labels`` on windows ``(n, W, C)``."""

    def predict(self, X: np.ndarray) -> Any:  # pragma: no cover - protocol
        ...


def _names(names: Sequence[str] | None, n: int, what: str) -> tuple[str, ...]:
    if names is None:
        return tuple(CHANNEL_NAMES) if n == len(CHANNEL_NAMES) else tuple(f"channel_{i}" for i in range(n))
    out = tuple(str(s) for s in names)
    if len(out) != n:
        raise ValueError(f"{what}: {len(out)} names for {n} channels")
    if len(set(out)) != len(out):
        raise ValueError(f"{what}: channel names repeat: {sorted({s for s in out if out.count(s) > 1})}")
    return out


def _window_means(X: npt.ArrayLike, what: str) -> np.ndarray:
    """``(n, W, C)`` windows -> ``(n, C)`` window means; ``(n, F)`` passes through."""
    a = np.asarray(X, dtype=np.float64)
    if a.ndim == 3:
        a = a.mean(axis=1)
    elif a.ndim != 2:
        raise ValueError(f"{what}: expected windows (n, W, C) or features (n, F), got shape {a.shape}")
    if not np.isfinite(a).all():
        row, col = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{what}: non-finite value in window {row}, channel {col}")
    return a


def pearson_channels(
    windows_X_raw: npt.ArrayLike, mu: npt.ArrayLike, names: Sequence[str] | None = None
) -> dict[str, float]:
    """Pearson correlation (thesis eq. 6.1) of each channel's window mean with the window's mu.

    Parameters
    ----------
    windows_X_raw : array, shape (n, W, C) or (n, C)
        Windows in thesis units (the correlation does not depend on the unit
        or on a z-score, so normalised windows give the same r).
    mu : array of float, shape (n,)
        Friction coefficient of each window.
    names : sequence of str, optional
        Channel names (default :data:`CHANNEL_NAMES` for 15 channels).

    Returns
    -------
    dict
        Channel name -> r in [-1, 1]; NaN (with a warning) for a channel that is
        constant over the windows.

    Examples
    --------
    >>> X = np.array([[[1.0, 5.0]], [[2.0, 4.0]], [[3.0, 4.5]]])   # 3 windows of 1 sample, 2 channels
    >>> {k: round(v, 4) for k, v in pearson_channels(X, [0.1, 0.5, 0.9], ["a", "b"]).items()}
    {'a': 1.0, 'b': -0.5}
    """
    x = _window_means(windows_X_raw, "pearson_channels")
    y = np.asarray(mu, dtype=np.float64)
    if y.shape != (len(x),):
        raise ValueError(f"pearson_channels: mu has shape {y.shape} but there are {len(x)} windows")
    if not np.isfinite(y).all():
        raise ValueError(f"pearson_channels: mu is not finite at window {int(np.flatnonzero(~np.isfinite(y))[0])}")
    if len(x) < 2:
        raise ValueError(f"pearson_channels: need at least 2 windows, got {len(x)}")
    names_ = _names(names, x.shape[1], "pearson_channels")
    dy = y - y.mean()
    syy = float(dy @ dy)
    if syy == 0.0:
        raise ValueError(f"pearson_channels: mu is constant ({y[0]}) over the windows; no correlation exists")
    dx = x - x.mean(axis=0)
    sxx = np.einsum("ij,ij->j", dx, dx)
    sxy = dx.T @ dy
    out: dict[str, float] = {}
    for j, name in enumerate(names_):
        if sxx[j] <= 1e-24 * max(1.0, float(np.abs(x[:, j]).max()) ** 2):
            warn(f"pearson_channels: channel {name} is constant over the windows; its r is undefined (NaN)")
            out[name] = float("nan")
        else:
            out[name] = float(np.clip(sxy[j] / math.sqrt(float(sxx[j]) * syy), -1.0, 1.0))
    return out


def mutual_information(
    features: npt.ArrayLike,
    labels: npt.ArrayLike,
    names: Sequence[str] | None = None,
    seed: int = 0,
    n_neighbors: int = 3,
) -> dict[str, float]:
    """Mutual information (nats) of each feature with the label: ``sklearn.feature_selection.mutual_info_classif``.

    Parameters
    ----------
    features : array, shape (n, F) or (n, W, C)
        Tabular features, or windows (each channel's window mean is used).
    labels : array, shape (n,)
        Surface labels (any type).
    names : sequence of str, optional
        Feature names (default :data:`CHANNEL_NAMES` for 15 columns).
    seed : int
        ``random_state`` of the estimator (it adds a little noise to break ties).
    n_neighbors : int
        Neighbours of the k-NN estimator (scikit-learn's default 3).

    Returns
    -------
    dict
        Feature name -> mutual information >= 0 (0: independent of the label).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> y = np.repeat([0, 1], 100)
    >>> X = np.column_stack([y + 0.1 * rng.normal(size=200), rng.normal(size=200)])
    >>> mi = mutual_information(X, y, ["signal", "noise"])
    >>> mi["signal"] > 0.5 > mi["noise"]
    True
    """
    from sklearn.feature_selection import mutual_info_classif

    x = _window_means(features, "mutual_information")
    y = np.asarray(labels)
    if y.shape != (len(x),):
        raise ValueError(f"mutual_information: labels have shape {y.shape} but there are {len(x)} windows")
    if len(np.unique(y)) < 2:
        raise ValueError("mutual_information: the labels hold one class only; nothing to inform about")
    names_ = _names(names, x.shape[1], "mutual_information")
    mi = mutual_info_classif(x, y, discrete_features=False, n_neighbors=n_neighbors, random_state=seed)
    return {n: float(v) for n, v in zip(names_, mi, strict=True)}


@dataclass(frozen=True)
class PermutationImportance:
    """Accuracy lost when each channel group is shuffled across windows.

    Attributes
    ----------
    names : tuple of str
        The groups (one channel each by default).
    channels : tuple of tuple of int
        Channel indices of each group.
    baseline : float
        Accuracy on the unshuffled windows.
    drops : array, shape (n_groups, n_repeats)
        ``baseline - accuracy`` of each shuffle.
    """

    names: tuple[str, ...]
    channels: tuple[tuple[int, ...], ...]
    baseline: float
    drops: np.ndarray

    @property
    def mean(self) -> dict[str, float]:
        """Mean accuracy drop of each group."""
        return {n: float(v) for n, v in zip(self.names, self.drops.mean(axis=1), strict=True)}

    @property
    def std(self) -> dict[str, float]:
        """Standard deviation of the drop over the repeats (``ddof=0``)."""
        return {n: float(v) for n, v in zip(self.names, self.drops.std(axis=1), strict=True)}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "baseline_accuracy": self.baseline,
            "groups": [
                {"name": n, "channels": list(c), "mean_drop": float(d.mean()), "std_drop": float(d.std()),
                 "drops": [float(v) for v in d]}
                for n, c, d in zip(self.names, self.channels, self.drops, strict=True)
            ],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "permutation importance") -> PermutationImportance:
        """Inverse of :meth:`to_dict`."""
        try:
            groups = d["groups"]
            drops = np.array([[float(v) for v in g["drops"]] for g in groups], dtype=np.float64)
            return cls(tuple(str(g["name"]) for g in groups), tuple(tuple(int(c) for c in g["channels"]) for g in groups),
                       float(d["baseline_accuracy"]), drops.reshape(len(groups), -1))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{where}: malformed ({type(exc).__name__}: {exc})") from None


def _groups(
    channel_groups: Mapping[str, Sequence[int]] | Sequence[int | Sequence[int]] | None,
    n_channels: int, names: Sequence[str] | None,
) -> tuple[tuple[str, ...], tuple[tuple[int, ...], ...]]:
    ch_names = _names(names, n_channels, "permutation_importance_windows")
    if channel_groups is None:
        return ch_names, tuple((i,) for i in range(n_channels))
    if isinstance(channel_groups, Mapping):
        items = [(str(k), tuple(int(i) for i in v)) for k, v in channel_groups.items()]
    else:
        items = []
        for g in channel_groups:
            idx = (int(g),) if isinstance(g, int | np.integer) else tuple(int(i) for i in g)
            items.append(("+".join(ch_names[i] if 0 <= i < n_channels else str(i) for i in idx), idx))
    for name, idx in items:
        if not idx:
            raise ValueError(f"permutation_importance_windows: channel group {name!r} is empty")
        bad = [i for i in idx if not 0 <= i < n_channels]
        if bad:
            raise ValueError(
                f"permutation_importance_windows: channel group {name!r} names channel(s) {bad}, "
                f"outside 0..{n_channels - 1}")
    return tuple(n for n, _ in items), tuple(i for _, i in items)


def permutation_importance_windows(
    model: Predictor,
    X: npt.ArrayLike,
    y: npt.ArrayLike,
    channel_groups: Mapping[str, Sequence[int]] | Sequence[int | Sequence[int]] | None = None,
    n_repeats: int = 5,
    seed: int = 0,
    names: Sequence[str] | None = None,
) -> PermutationImportance:
    """Accuracy drop of a fitted model when a channel is shuffled across windows.

    For each group and repeat, one permutation ``pi`` of the windows is drawn
    and ``X[:, :, g] <- X[pi, :, g]`` for every channel ``g`` of the group
    (the whole window of the channel moves together, the channels of a group
    keep their relation); the importance is ``accuracy(X) - accuracy(X_pi)``.

    Parameters
    ----------
    model : object with ``predict``
        A fitted model taking windows of shape ``(n, W, C)``.
    X : array, shape (n, W, C)
        Windows, in the form the model takes (e.g. normalised).
    y : array, shape (n,)
        True labels, comparable to the model's predictions.
    channel_groups : mapping name -> channel indices, or sequence of indices / index tuples, optional
        Groups shuffled together; default each channel alone.
    n_repeats : int
        Shuffles per group.
    seed : int
        Seed of ``numpy.random.default_rng`` drawing the permutations.
    names : sequence of str, optional
        Channel names (default :data:`CHANNEL_NAMES` for 15 channels).

    Returns
    -------
    PermutationImportance

    Examples
    --------
    >>> class Sign:
    ...     def predict(self, X):
    ...         return (X[:, :, 1].mean(axis=1) > 0).astype(int)
    >>> X = np.random.default_rng(0).normal(size=(200, 4, 2))
    >>> y = Sign().predict(X)
    >>> imp = permutation_importance_windows(Sign(), X, y, names=["a", "b"])
    >>> imp.mean["a"], imp.mean["b"] > 0.3
    (0.0, True)
    """
    x = np.array(X, copy=True)
    if not np.issubdtype(x.dtype, np.number):
        raise ValueError(f"permutation_importance_windows: X must be numeric, got dtype {x.dtype}")
    if x.ndim != 3:
        raise ValueError(f"permutation_importance_windows: X must be windows (n, W, C), got shape {x.shape}")
    t = np.asarray(y)
    if t.shape != (len(x),):
        raise ValueError(f"permutation_importance_windows: y has shape {t.shape} but X has {len(x)} windows")
    if isinstance(n_repeats, bool) or int(n_repeats) != n_repeats or n_repeats < 1:
        raise ValueError(f"permutation_importance_windows: n_repeats must be a positive integer, got {n_repeats!r}")
    g_names, g_idx = _groups(channel_groups, x.shape[2], names)

    def acc(a: np.ndarray) -> float:
        p = np.asarray(model.predict(a))
        if p.shape != t.shape:
            raise ValueError(f"permutation_importance_windows: predict returned shape {p.shape}, expected {t.shape}")
        return float(np.mean(p == t))

    base = acc(x)
    rng = np.random.default_rng(seed)
    drops = np.zeros((len(g_idx), int(n_repeats)))
    for gi, idx in enumerate(g_idx):
        cols = list(idx)
        keep = x[:, :, cols].copy()
        for r in range(int(n_repeats)):
            x[:, :, cols] = keep[rng.permutation(len(x))]
            drops[gi, r] = base - acc(x)
        x[:, :, cols] = keep
    return PermutationImportance(g_names, g_idx, base, drops)


SubsetPath = list[tuple[tuple[int, ...], float]]
"""Greedy path: ``(channels kept, score)`` from all channels down."""


def channel_subset_search(
    fit_score: Callable[[tuple[int, ...]], float],
    n_channels: int,
    max_steps: int | None = None,
    min_channels: int = 1,
) -> SubsetPath:
    """Greedy backward elimination of channels by a validation score.

    Starting from all ``n_channels``, each step scores every subset with one
    channel fewer (``fit_score(subset)``: train on those channels, score on
    validation runs) and keeps the best (ties: the subset that drops the
    lowest-numbered channel). Each subset is scored once.

    Parameters
    ----------
    fit_score : callable tuple of int -> float
        Score of a sorted tuple of channel indices (higher is better).
    n_channels : int
        Channels to start from (``0..n_channels-1``).
    max_steps : int, optional
        Channels to drop at most (default: down to ``min_channels``).
    min_channels : int
        Smallest subset to reach.

    Returns
    -------
    list of (tuple of int, float)
        The path, first the full set and its score, then one entry per step.

    Examples
    --------
    >>> useful = {0: 5, 2: 3}   # channels 1 and 3 only cost
    >>> path = channel_subset_search(lambda s: sum(useful.get(c, -1) for c in s), 4, max_steps=2)
    >>> [p[0] for p in path]
    [(0, 1, 2, 3), (0, 2, 3), (0, 2)]
    """
    if isinstance(n_channels, bool) or int(n_channels) != n_channels or n_channels < 1:
        raise ValueError(f"channel_subset_search: n_channels must be a positive integer, got {n_channels!r}")
    if not 1 <= min_channels <= n_channels:
        raise ValueError(f"channel_subset_search: min_channels must be in 1..{n_channels}, got {min_channels}")
    if max_steps is not None and max_steps < 0:
        raise ValueError(f"channel_subset_search: max_steps must be >= 0, got {max_steps}")
    cache: dict[tuple[int, ...], float] = {}

    def score(s: tuple[int, ...]) -> float:
        if s not in cache:
            v = float(fit_score(s))
            if not math.isfinite(v):
                raise ValueError(f"channel_subset_search: fit_score returned {v} for channels {s}")
            cache[s] = v
        return cache[s]

    current = tuple(range(int(n_channels)))
    path: SubsetPath = [(current, score(current))]
    steps = n_channels - min_channels if max_steps is None else min(max_steps, n_channels - min_channels)
    for _ in range(steps):
        candidates = [tuple(c for c in current if c != drop) for drop in current]
        scores = [score(c) for c in candidates]
        best = int(np.argmax(scores))  # first maximum: drops the lowest-numbered channel on a tie
        current = candidates[best]
        path.append((current, scores[best]))
    return path


def smallest_keeping(path: SubsetPath, tolerance: float = 0.01) -> tuple[tuple[int, ...], float]:
    """The smallest subset on ``path`` whose score is at least the full set's minus ``tolerance``.

    Examples
    --------
    >>> smallest_keeping([((0, 1, 2), 0.90), ((0, 2), 0.895), ((0,), 0.70)], tolerance=0.01)
    ((0, 2), 0.895)
    """
    if not path:
        raise ValueError("smallest_keeping: empty path")
    floor = path[0][1] - tolerance
    ok = [p for p in path if p[1] >= floor]
    return min(ok, key=lambda p: (len(p[0]), -p[1]))


# ------------------------------------------------------------------------------------ the study


@dataclass(frozen=True)
class FeatureStudy:
    """Everything the feature study found, ready to write.

    Attributes
    ----------
    channels : tuple of str
        Channel names in the order of the study.
    pearson : mapping channel -> r
        Eq. 6.1 with mu (NaN: constant channel).
    mutual_info : mapping channel -> nats
        Mutual information with the surface.
    permutation : mapping model name -> PermutationImportance
        Per model.
    subset_path : list of (tuple of int, float)
        Backward elimination path (may be empty).
    subset_model : str or None
        The model the subset search trained.
    tolerance : float
        Score loss allowed by the "keeps the accuracy" subset.
    meta : mapping
        Free JSON-safe provenance (runs, windows, seeds, normalisation, ...).
    """

    channels: tuple[str, ...]
    pearson: Mapping[str, float]
    mutual_info: Mapping[str, float]
    permutation: Mapping[str, PermutationImportance] = field(default_factory=dict)
    subset_path: SubsetPath = field(default_factory=list)
    subset_model: str | None = None
    tolerance: float = 0.01
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for what, d in (("pearson", self.pearson), ("mutual_info", self.mutual_info)):
            unknown = [k for k in d if k not in self.channels]
            if unknown:
                raise ValueError(f"feature study: {what} names unknown channel(s) {unknown}")
        for step in self.subset_path:
            bad = [c for c in step[0] if not 0 <= c < len(self.channels)]
            if bad:
                raise ValueError(f"feature study: subset path names channel index(es) {bad} outside 0..{len(self.channels) - 1}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form (NaN as null)."""
        def num(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        out: dict[str, Any] = {
            "schema": "roadsurface.feature_study", "schema_version": 1,
            "channels": list(self.channels),
            "pearson_mu": {c: num(self.pearson.get(c)) for c in self.channels},
            "mutual_info_nats": {c: num(self.mutual_info.get(c)) for c in self.channels},
            "permutation_importance": {k: v.to_dict() for k, v in self.permutation.items()},
            "subset_search": None,
            "meta": dict(self.meta),
        }
        if self.subset_path:
            keep, score = smallest_keeping(self.subset_path, self.tolerance)
            out["subset_search"] = {
                "model": self.subset_model, "tolerance": self.tolerance,
                "path": [{"channels": [self.channels[c] for c in s], "indices": list(s), "score": sc}
                         for s, sc in self.subset_path],
                "smallest_keeping": {"channels": [self.channels[c] for c in keep], "indices": list(keep), "score": score},
            }
        return out


def _fmt(v: float | None, spec: str = "{:+.3f}") -> str:
    return "-" if v is None or not math.isfinite(v) else spec.format(v)


def feature_study_markdown(result: FeatureStudy) -> str:
    """The Markdown of :data:`MARKDOWN_FILE`."""
    per_channel: dict[str, dict[str, str]] = {m: {} for m in result.permutation}
    models = [m for m, imp in result.permutation.items() if set(imp.names) & set(result.channels)]
    for m, imp in result.permutation.items():
        for name, mean, sd in zip(imp.names, imp.mean.values(), imp.std.values(), strict=True):
            per_channel[m][name] = f"{100 * mean:+.1f} ± {100 * sd:.1f}"
    abs_r = {c: abs(v) for c, v in result.pearson.items() if math.isfinite(v)}
    rank = {c: i + 1 for i, c in enumerate(sorted(abs_r, key=lambda c: -abs_r[c]))}
    lines = [
        "# Feature study", "",
        "Pearson r of each channel's window mean with mu (thesis eq. 6.1; linear dependence only), "
        "mutual information with the surface (nats; k-NN estimator of scikit-learn's "
        "`mutual_info_classif`), and permutation importance: the accuracy lost (percentage points, "
        "mean ± std over repeats) when the channel is shuffled across windows.", "",
        "| Channel | Pearson r | rank of abs(r) | MI (nats) | " + " | ".join(f"perm. {m} (pp)" for m in models)
        + (" |" if models else "|"),
        "|" + "|".join(["---"] * (4 + len(models))) + "|",
    ]
    for c in result.channels:
        cells = [c, _fmt(result.pearson.get(c)), str(rank.get(c, "-")), _fmt(result.mutual_info.get(c), "{:.3f}")]
        cells += [per_channel[m].get(c, "-") for m in models]
        lines.append("| " + " | ".join(cells) + " |")
    for m, imp in result.permutation.items():
        extra = [(n, c) for n, c in zip(imp.names, imp.channels, strict=True) if n not in result.channels]
        lines.append("")
        lines.append(f"Model {m}: accuracy {100 * imp.baseline:.1f} % unshuffled, {imp.drops.shape[1]} shuffles per group.")
        if extra:
            lines += ["", f"| Channel group ({m}) | Channels | perm. (pp) |", "|---|---|---|"]
            lines += [f"| {n} | {', '.join(result.channels[i] if i < len(result.channels) else str(i) for i in c)} "
                      f"| {per_channel[m][n]} |" for n, c in extra]
    if result.subset_path:
        keep, score = smallest_keeping(result.subset_path, result.tolerance)
        lines += [
            "", "## Which channels keep the accuracy", "",
            f"Greedy backward elimination{f' with {result.subset_model}' if result.subset_model else ''}, "
            "scored on validation runs.", "",
            "| Step | Channels | Dropped | Score |", "|---|---|---|---|",
        ]
        prev = result.subset_path[0][0]
        for i, (s, sc) in enumerate(result.subset_path):
            dropped = ", ".join(result.channels[c] for c in prev if c not in s) or "-"
            lines.append(f"| {i} | {len(s)} | {dropped} | {sc:.4f} |")
            prev = s
        lines += [
            "", f"Smallest subset within {result.tolerance:g} of the full set's score ({result.subset_path[0][1]:.4f}): "
            f"{len(keep)} channels, {', '.join(result.channels[c] for c in keep)} (score {score:.4f}).",
        ]
    lines.append("")
    return "\n".join(lines)


def plot_feature_study(result: FeatureStudy, path: str | os.PathLike[str]) -> Path:
    """Bars per channel of ``|r|``, mutual information and permutation importance (one bar per model)."""
    chans = list(result.channels)
    y = np.arange(len(chans))
    models = list(result.permutation)
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 1.5 + 0.32 * len(chans)), sharey=False)
    try:
        r = np.array([abs(result.pearson.get(c, np.nan)) for c in chans], dtype=float)
        axes[0].barh(y, np.nan_to_num(r), color="#3182bd")
        axes[0].set_xlabel("|Pearson r| with mu (eq. 6.1)")
        mi = np.array([result.mutual_info.get(c, np.nan) for c in chans], dtype=float)
        axes[1].barh(y, np.nan_to_num(mi), color="#d8b365")
        axes[1].set_xlabel("mutual information with surface (nats)")
        for ax in axes[:2]:
            ax.set_yticks(y, chans)
            ax.invert_yaxis()
            ax.grid(axis="x", alpha=0.3)
        ax = axes[2]
        if models:
            groups: list[str] = []
            for imp in result.permutation.values():
                groups += [n for n in imp.names if n not in groups]
            gy = np.arange(len(groups))
            h = 0.8 / len(models)
            cmap = plt.get_cmap("tab10")
            for j, (m, imp) in enumerate(result.permutation.items()):
                mean, sd = imp.mean, imp.std
                vals = np.array([100 * mean.get(g, np.nan) for g in groups])
                err = np.array([100 * sd.get(g, 0.0) for g in groups])
                ok = np.isfinite(vals)
                ax.barh(gy[ok] - 0.4 + h * (j + 0.5), vals[ok], height=h, xerr=err[ok], color=cmap(j), label=m)
            ax.set_yticks(gy, groups)
            ax.invert_yaxis()
            ax.axvline(0.0, color="black", lw=0.8)
            ax.legend(fontsize=8, loc="lower right")
        else:
            ax.text(0.5, 0.5, "no model", ha="center", va="center", transform=ax.transAxes)
            ax.set_yticks([])
        ax.set_xlabel("permutation importance (accuracy drop, pp)")
        ax.grid(axis="x", alpha=0.3)
        fig.suptitle("Feature study: which channels matter")
        fig.subplots_adjust(left=0.11, right=0.98, bottom=0.8 / fig.get_figheight(), top=1 - 0.6 / fig.get_figheight(),
                            wspace=0.45)  # fixed margins: one draw, not tight_layout's two
        fig.savefig(path, format="png", dpi=100)
    finally:
        plt.close(fig)
    return Path(path)


def write_feature_study(result: FeatureStudy, out_dir: str | os.PathLike[str], force: bool = False) -> dict[str, Path]:
    """Write ``feature_study.md``, ``feature_study.json`` and ``feature_study.png`` as one result folder.

    The folder is staged beside ``out_dir`` and renamed into place
    (:func:`roadsurface._io.atomic_dir`, marker ``feature_study.json``): an
    earlier study is replaced only with ``force``; a folder holding other files
    is never replaced.

    Parameters
    ----------
    result : FeatureStudy
        What to write.
    out_dir : path
        The result folder.
    force : bool
        Replace an earlier feature study there.

    Returns
    -------
    dict
        ``{"markdown": path, "json": path, "figure": path}`` (their final places).
    """
    if not isinstance(result, FeatureStudy):
        raise ValueError(f"write_feature_study: expected a FeatureStudy, got {type(result).__name__}")
    doc = result.to_dict()
    text = feature_study_markdown(result)
    dest = Path(out_dir)
    with atomic_dir(dest, force=force, marker=JSON_FILE) as tmp:
        write_text(tmp / MARKDOWN_FILE, text)
        plot_feature_study(result, tmp / FIGURE_FILE)
        write_json(tmp / JSON_FILE, doc)
    return {"markdown": dest / MARKDOWN_FILE, "json": dest / JSON_FILE, "figure": dest / FIGURE_FILE}


__all__ = [
    "FIGURE_FILE", "JSON_FILE", "MARKDOWN_FILE", "FeatureStudy", "PermutationImportance", "Predictor",
    "SubsetPath", "channel_subset_search", "feature_study_markdown", "mutual_information",
    "pearson_channels", "permutation_importance_windows", "plot_feature_study", "smallest_keeping",
    "write_feature_study",
]
