"""The thesis's data protocol: normalisation (eq. 5.1), 10-sample windows, run-wise splits.

* :class:`Normaliser` - per-channel affine scaling fitted on **training runs
  only** and saved as JSON so that prediction re-applies exactly the same
  numbers. Methods:

  - ``"thesis"``: eq. 5.1 exactly as printed, ``(x - x_max) / (x_max - x_min)``,
    which maps the training range onto [-1, 0] (see ERRATA);
  - ``"minmax"``: ``(x - x_min) / (x_max - x_min)``, onto [0, 1];
  - ``"zscore"``: ``(x - mean) / std``.

  A channel that is constant over the training runs gets a scale of 1 (its
  offset is still removed) instead of a division by zero.
* :func:`make_windows` - sliding windows of ``W`` samples (default 10) x 15
  channels, stride 1, never crossing a run boundary (Figure 5.2). A run of
  ``N`` samples gives ``N - W + 1`` windows (``N - 9`` for the thesis). Each
  window is labelled with the surface and mu at its **last** sample, so a
  road whose friction changes mid-run is labelled by where the car is now.
  The samples of all runs are stored once; :attr:`WindowSet.X` is built from a
  strided view and costs one copy of ``n x W x 15`` float32 (600 MB for one
  million samples); :meth:`WindowSet.view` and :meth:`WindowSet.batches` give
  windows without that copy.
* :func:`split_runs` - train / validation split **by run** (90 / 10 by
  default, seeded), so no run has windows on both sides; the test set is the
  catalog's ``test`` split (:func:`protocol_datasets`). At most
  ``ceil(val_fraction * n)`` of ``n`` runs go to validation, at least one when
  ``val_fraction > 0`` (the caller asked for a validation set), and every
  surface keeps a training run: with 6 runs, 2 per surface, and 0.1 that is 1
  validation run, not one per surface (see :func:`split_runs` for the rule).

Windows need finite samples: a NaN or inf in a run's channels raises
``ValueError`` naming the run, the sample time and the channel (check the run
with ``roadsurface validate``).

Windows need labels only for training and scoring: ``make_windows(...,
require_labels=False)`` also cuts runs that have no ground truth (an imported
log without ``--surface`` / ``--mu``), labelling their windows
:data:`UNLABELLED` (-1) and mu NaN, for prediction.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view

from .._io import read_json, write_json
from .channels import CHANNEL_NAMES, N_CHANNELS
from .run_folders import RunSet
from .runs import Run
from .surfaces import MuToSurface

NormaliseMethod = Literal["thesis", "minmax", "zscore"]
NORMALISE_METHODS: tuple[str, ...] = ("thesis", "minmax", "zscore")
DEFAULT_WINDOW = 10
UNLABELLED = -1
"""Surface label of a window whose run has no ground truth (``make_windows(..., require_labels=False)``)."""


class Normaliser:
    """Per-channel normalisation fitted on training runs (eq. 5.1 and two alternatives).

    Parameters
    ----------
    method : {"thesis", "minmax", "zscore"}
        ``"thesis"`` is eq. 5.1 as printed: ``(x - max) / (max - min)``.

    Attributes
    ----------
    offset_ : ndarray, shape (15,)
        Subtracted from each channel (SI units).
    scale_ : ndarray, shape (15,)
        Divides each channel after the offset.
    stats_ : dict
        ``min``, ``max``, ``mean``, ``std`` per channel of the training data.

    Examples
    --------
    >>> x = np.array([[0.0] * 15, [2.0] * 15])
    >>> Normaliser("thesis").fit_array(x).transform(x)[:, 0].tolist()
    [-1.0, 0.0]
    """

    def __init__(self, method: NormaliseMethod = "thesis") -> None:
        self.method = method

    def fit_array(self, samples: npt.ArrayLike) -> Normaliser:
        """Fit on an array of samples, shape ``(n, 15)``, SI units."""
        if self.method not in NORMALISE_METHODS:
            raise ValueError(f"unknown normalisation {self.method!r}; choose one of {', '.join(NORMALISE_METHODS)}")
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] == 0:
            raise ValueError(f"need a non-empty (n, channels) array to fit, got shape {x.shape}")
        if not np.isfinite(x).all():
            i, j = (int(v) for v in np.argwhere(~np.isfinite(x))[0])
            name = CHANNEL_NAMES[j] if x.shape[1] == N_CHANNELS else f"channel {j}"
            raise ValueError(f"training samples contain NaN or inf (first: {x[i, j]} in {name} at sample {i + 1})")
        lo, hi = x.min(axis=0), x.max(axis=0)
        mean, std = x.mean(axis=0), x.std(axis=0)
        span = np.where(hi > lo, hi - lo, 1.0)
        if self.method == "thesis":
            offset, scale = hi, span
        elif self.method == "minmax":
            offset, scale = lo, span
        else:
            offset, scale = mean, np.where(std > 0, std, 1.0)
        self.offset_ = offset
        self.scale_ = scale
        self.stats_ = {"min": lo.tolist(), "max": hi.tolist(), "mean": mean.tolist(), "std": std.tolist()}
        self.n_features_in_ = x.shape[1]
        return self

    def fit(self, runs: Iterable[Run]) -> Normaliser:
        """Fit on the 15 channels (SI) of ``runs`` - pass training runs only."""
        arrays = []
        for r in runs:
            x = r.channels_si()
            check_finite(r, x, "training run")
            arrays.append(x)
        if not arrays:
            raise ValueError("no training runs to fit the normalisation on")
        return self.fit_array(np.concatenate(arrays, axis=0))

    def _check_fitted(self) -> None:
        if not hasattr(self, "offset_"):
            raise RuntimeError("Normaliser is not fitted; call fit() first")

    def transform(self, samples: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Normalise an array whose last axis is the channels (SI units)."""
        self._check_fitted()
        x = np.asarray(samples, dtype=np.float64)
        if x.shape[-1] != self.n_features_in_:
            raise ValueError(f"expected {self.n_features_in_} channels on the last axis, got shape {x.shape}")
        return ((x - self.offset_) / self.scale_).astype(np.float32)

    def inverse_transform(self, normalised: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Undo :meth:`transform`."""
        self._check_fitted()
        return np.asarray(normalised, dtype=np.float64) * self.scale_ + self.offset_

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        self._check_fitted()
        return {
            "method": self.method,
            "channels": list(CHANNEL_NAMES) if self.n_features_in_ == N_CHANNELS else None,
            "units": "SI",
            "offset": self.offset_.tolist(),
            "scale": self.scale_.tolist(),
            "stats": self.stats_,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "normaliser") -> Normaliser:
        """Inverse of :meth:`to_dict`; errors name ``where``."""
        try:
            norm = cls(d["method"])
            norm.offset_ = np.asarray(d["offset"], dtype=np.float64)
            norm.scale_ = np.asarray(d["scale"], dtype=np.float64)
            norm.stats_ = d.get("stats", {})
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{where}: not a normaliser ({exc})") from None
        if norm.method not in NORMALISE_METHODS or norm.offset_.shape != norm.scale_.shape:
            raise ValueError(f"{where}: invalid normaliser (method {norm.method!r})")
        if d.get("channels") not in (None, list(CHANNEL_NAMES)):
            raise ValueError(f"{where}: fitted on channels {d.get('channels')}, not {list(CHANNEL_NAMES)}")
        if not (norm.scale_ > 0).all():
            raise ValueError(f"{where}: scales must be positive")
        norm.n_features_in_ = norm.offset_.shape[0]
        return norm

    def save(self, path: str | Path, force: bool = False) -> Path:
        """Write as JSON (atomic)."""
        return write_json(path, self.to_dict(), force=force)

    @classmethod
    def load(cls, path: str | Path) -> Normaliser:
        """Read a JSON file written by :meth:`save`."""
        return cls.from_dict(read_json(path), str(path))


@dataclass
class WindowSet:
    """Windows over a set of runs, with their labels.

    Attributes
    ----------
    samples : ndarray, shape (n_samples_total, C), float32
        Normalised samples of all runs, concatenated.
    starts : ndarray, shape (n_windows,)
        Index in ``samples`` of each window's first sample.
    window : int
        Samples per window ``W``.
    surface : ndarray of int64, shape (n_windows,)
        Surface (Table 5.2 order) at each window's last sample
        (:data:`UNLABELLED` where unknown, only with ``require_labels=False``).
    mu : ndarray of float64, shape (n_windows,)
        Friction at each window's last sample (NaN where unknown).
    run_ids : ndarray of str, shape (n_windows,)
        The run each window comes from.
    times : ndarray of float64, shape (n_windows,)
        Time in its run of each window's last sample (s).
    """

    samples: npt.NDArray[np.float32]
    starts: npt.NDArray[np.int64]
    window: int
    surface: npt.NDArray[np.int64]
    mu: npt.NDArray[np.float64]
    run_ids: npt.NDArray[np.str_]
    times: npt.NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    def view(self) -> npt.NDArray[np.float32]:
        """Strided view of every ``W``-sample window of ``samples`` (no copy), shape ``(m, W, C)``.

        Row ``i`` starts at sample ``i``; rows that cross a run boundary exist
        in this view but are not in :attr:`starts`.
        """
        return sliding_window_view(self.samples, self.window, axis=0).transpose(0, 2, 1)

    @property
    def X(self) -> npt.NDArray[np.float32]:  # noqa: N802 - scikit-learn's name
        """Windows, shape ``(n_windows, W, C)`` (one copy, made on first use)."""
        cached = getattr(self, "_X", None)
        if cached is None:
            cached = np.ascontiguousarray(self.view()[self.starts])
            self._X = cached
        return cached

    def batches(self, batch_size: int) -> Iterator[npt.NDArray[np.float32]]:
        """Windows in consecutive batches without building :attr:`X`."""
        v = self.view()
        for i in range(0, len(self), batch_size):
            yield v[self.starts[i : i + batch_size]]

    def select(self, mask: npt.ArrayLike) -> WindowSet:
        """The windows where ``mask`` is true (or at the given indices)."""
        idx = np.asarray(mask)
        return WindowSet(
            self.samples, self.starts[idx], self.window, self.surface[idx], self.mu[idx],
            self.run_ids[idx], self.times[idx],
        )

    def for_run(self, run_id: str) -> WindowSet:
        """The windows of one run."""
        return self.select(self.run_ids == run_id)


def check_finite(
    run: Run,
    x: npt.NDArray[np.floating[Any]],
    what: str = "run",
    raw: npt.NDArray[np.floating[Any]] | None = None,
) -> None:
    """Raise ``ValueError`` naming the run, sample time and channel of the first non-finite value of ``x``.

    ``x`` is ``run``'s channels, shape ``(n_samples, C)``; ``raw``, when given,
    is what ``x`` was normalised from (the message then shows the raw value).
    """
    bad = ~np.isfinite(x)
    if not bad.any():
        return
    i, j = (int(v) for v in np.argwhere(bad)[0])
    name = CHANNEL_NAMES[j] if x.shape[1] == N_CHANNELS else f"channel {j}"
    t = run.time[i] if i < run.n_samples else float("nan")
    n_bad = int(bad.sum())
    more = f" ({n_bad} non-finite value(s) in all)" if n_bad > 1 else ""
    value = f"{x[i, j]}" if raw is None else f"{raw[i, j]:g} (SI), which becomes {x[i, j]} after normalisation,"
    raise ValueError(
        f"{what} {run.run_id}: channel {name} is {value} at time {t:g} s (sample {i + 1}){more}; "
        "windows need finite values: check the run with `roadsurface validate`"
    )


def _surface_labels(run: Run, lookup: MuToSurface | None, require: bool) -> npt.NDArray[np.int64]:
    """The run's surface per sample; without ``require``, :data:`UNLABELLED` where nothing is known."""
    if require or "surface" in run.data.columns or run.meta.surface is not None:
        return run.surface_per_sample(lookup)
    mu = run.mu_per_sample()
    known = np.isfinite(mu)
    out = np.full(run.n_samples, UNLABELLED, dtype=np.int64)
    if known.any():
        out[known] = (lookup or MuToSurface())(mu[known])
    return out


def make_windows(
    runs: Iterable[Run],
    normaliser: Normaliser,
    window: int = DEFAULT_WINDOW,
    lookup: MuToSurface | None = None,
    require_labels: bool = True,
) -> WindowSet:
    """Cut runs into labelled windows (Section 5.1, Figure 5.2).

    Parameters
    ----------
    runs : iterable of Run
        The runs; a run shorter than ``window`` gives no window.
    normaliser : Normaliser
        Fitted on the training runs.
    window : int
        Samples per window (10 in the thesis).
    lookup : MuToSurface, optional
        Table 5.8 lookup for runs that know only mu.
    require_labels : bool
        True (default): a run with neither surface nor mu raises
        :class:`~roadsurface.data.run_metadata.RunFormatError` naming it.
        False: such a run's windows (and those at samples whose mu is NaN in
        a run without a surface) get surface :data:`UNLABELLED` and mu NaN,
        for prediction on unlabelled logs. A ``surface`` column or metadata
        surface is read (and checked) as always.

    Returns
    -------
    WindowSet
        ``N - window + 1`` windows per run of ``N`` samples.

    Raises
    ------
    ValueError
        A run that gives windows has a NaN or inf in a channel (before or
        after normalisation); the message names the run, time and channel.

    Examples
    --------
    >>> import pandas as pd
    >>> from roadsurface.data.run_metadata import RunMetadata
    >>> df = pd.DataFrame({"time": np.arange(25) * 0.1, **{c: np.arange(25.0) for c in CHANNEL_NAMES}})
    >>> run = Run(RunMetadata("r", surface="wet"), df)
    >>> len(make_windows([run], Normaliser().fit([run])))
    16
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    chunks, starts, surf, mu, ids, times = [], [], [], [], [], []
    offset = 0
    for run in runs:
        n = run.n_samples
        raw = run.channels_si()
        if n >= window:
            check_finite(run, raw)
        with np.errstate(over="ignore"):  # an overflow to inf is reported just below, with its run
            x = normaliser.transform(raw)
        if n >= window:
            check_finite(run, x, raw=raw)
        chunks.append(x)
        if n >= window:
            last = np.arange(window - 1, n)
            starts.append(offset + last - (window - 1))
            surf.append(_surface_labels(run, lookup, require_labels)[last])
            mu.append(run.mu_per_sample()[last])
            ids.append(np.full(last.shape[0], run.run_id))
            times.append(run.time[last])
        offset += n
    if not chunks:  # no runs: an empty set (e.g. a validation split of zero runs)
        chunks = [np.zeros((0, normaliser.n_features_in_), dtype=np.float32)]

    def cat(parts: list[np.ndarray], dtype: Any) -> np.ndarray:
        return np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(0, dtype=dtype)

    return WindowSet(
        samples=np.concatenate(chunks, axis=0).astype(np.float32, copy=False),
        starts=cat(starts, np.int64),
        window=window,
        surface=cat(surf, np.int64),
        mu=cat(mu, np.float64),
        run_ids=cat(ids, np.str_),
        times=cat(times, np.float64),
    )


def split_runs(
    run_ids: Sequence[str],
    val_fraction: float = 0.1,
    seed: int = 0,
    strata: Sequence[str] | None = None,
) -> tuple[list[str], list[str]]:
    """Split runs into train and validation **by run** (Section 5.1: 90 / 10).

    How many runs go to validation (``n`` runs in all, ``m`` in a group):

    * each group gives ``round(val_fraction * m)``, at least 1 when
      ``val_fraction > 0`` and ``m >= 2`` (a validation set was asked for, so
      every group that can spare a run is represented), and never its last
      run (every group keeps a training run; a group of one gives none);
    * in all at most ``ceil(val_fraction * n)``: when the per-group minimum
      would exceed it, the groups whose share is most above
      ``val_fraction * m`` give one run back each (ties by a seeded draw). So
      small data sets are not halved: 6 runs, 2 per surface, at 0.1 give 1
      validation run (not 3); the thesis's 134 runs give 14, as before;
    * none when ``val_fraction == 0``; at least 1 when ``val_fraction > 0``
      and some group has two runs or more.

    Parameters
    ----------
    run_ids : sequence of str
        Runs to split (the catalog's ``trainval`` runs).
    val_fraction : float
        Share of runs for validation, in ``[0, 1)``.
    seed : int
        Seed of the draw (the result does not depend on the input order).
    strata : sequence of str, optional
        A group per run (e.g. its surface); the validation share is then drawn
        within each group so that every group is represented where the count allows.

    Returns
    -------
    train_ids, val_ids : list of str
        Disjoint; together they are ``run_ids``, each in the input order.
    """
    ids = list(run_ids)
    if len(set(ids)) != len(ids):
        raise ValueError("run ids must be unique")
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must lie in [0, 1), got {val_fraction}")
    if strata is not None and len(strata) != len(ids):
        raise ValueError(f"strata must give one group per run: {len(strata)} groups for {len(ids)} runs")
    rng = np.random.default_rng(seed)
    groups: dict[str, list[str]] = {}
    for i, rid in enumerate(ids):
        groups.setdefault(strata[i] if strata is not None else "", []).append(rid)
    keys = sorted(groups)
    take: dict[str, int] = {}
    for k in keys:
        m = len(groups[k])
        t = int(round(val_fraction * m))
        if val_fraction > 0 and m >= 2:
            t = max(1, t)
        take[k] = min(t, m - 1)
    cap = math.ceil(round(val_fraction * len(ids), 9))  # round: 0.1 * 30 is 3.0000000000000004
    # own generator for the ties, so the draw of runs within each group is the same as without the cap
    tiebreak = dict(zip(keys, np.random.default_rng([seed, 1]).permutation(len(keys)).tolist(), strict=True))
    while sum(take.values()) > cap:
        k = max((k for k in keys if take[k] > 0),
                key=lambda k: (take[k] - val_fraction * len(groups[k]), -tiebreak[k]))
        take[k] -= 1
    val: set[str] = set()
    for k in keys:
        members = sorted(groups[k])
        order = rng.permutation(len(members))
        val.update(members[j] for j in order[: take[k]])
    return [r for r in ids if r not in val], [r for r in ids if r in val]


@dataclass
class ProtocolData:
    """Train, validation and test windows of the thesis protocol, and the normaliser."""

    train: WindowSet
    val: WindowSet
    test: WindowSet
    normaliser: Normaliser
    train_ids: list[str]
    val_ids: list[str]
    test_ids: list[str]


def protocol_datasets(
    runs: RunSet | Sequence[Run],
    method: NormaliseMethod = "thesis",
    window: int = DEFAULT_WINDOW,
    val_fraction: float = 0.1,
    seed: int = 0,
) -> ProtocolData:
    """Build the thesis's three data sets from a run set with ``split`` metadata.

    Runs marked ``train`` / ``val`` keep their split; ``trainval`` runs are split
    90 / 10 by :func:`split_runs` (stratified by surface); ``test`` runs form the
    test set. The normalisation is fitted on the training runs only.
    """
    all_runs = list(runs)
    fixed_train = [r.run_id for r in all_runs if r.meta.split == "train"]
    fixed_val = [r.run_id for r in all_runs if r.meta.split == "val"]
    pool = [r for r in all_runs if r.meta.split in ("trainval", None)]
    tr, va = split_runs(
        [r.run_id for r in pool], val_fraction, seed, strata=[r.meta.surface or "" for r in pool]
    )
    train_ids, val_ids = fixed_train + tr, fixed_val + va
    test_ids = [r.run_id for r in all_runs if r.meta.split == "test"]
    by_id = {r.run_id: r for r in all_runs}
    train_runs = [by_id[i] for i in train_ids]
    if not train_runs:
        raise ValueError("no training runs (splits train/trainval) in the run set")
    norm = Normaliser(method).fit(train_runs)
    return ProtocolData(
        train=make_windows(train_runs, norm, window),
        val=make_windows([by_id[i] for i in val_ids], norm, window),
        test=make_windows([by_id[i] for i in test_ids], norm, window),
        normaliser=norm,
        train_ids=train_ids,
        val_ids=val_ids,
        test_ids=test_ids,
    )
