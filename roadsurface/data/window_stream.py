"""Windows read lazily from the run files of a folder, with a bounded memory budget.

The in-memory protocol (:func:`~roadsurface.data.windows.protocol_datasets`)
holds every run as a pandas frame and every window as a copy: ``W x C``
float32 per window (600 bytes for the thesis's 10 x 15), ten times the
samples. For catalogs of thousands of runs that outgrows one machine's
memory. This module gives the same windows and labels without holding them:

* :class:`WindowSource` enumerates windows by index arrays only, ``run`` and
  ``start`` (int32 each) and the surface label (int8): 9 bytes per window.
* The samples are read from the Parquet run files with pyarrow (the 15
  channel columns only, converted to SI and normalised exactly as
  :func:`~roadsurface.data.windows.make_windows` does, then float32) when a
  batch needs them, into *slabs*: the concatenated samples of a group of
  runs. A :class:`SlabCache` (least recently used first out) holds the
  slabs; the sum of their sizes never exceeds ``memory_budget_bytes``
  (:data:`DEFAULT_MEMORY_BUDGET_BYTES`, 512 MiB), and a group never exceeds
  half of it, so that a batch that spans two groups finds both resident.
* :meth:`WindowSource.epoch_batches` gives the windows of one epoch in a
  shuffled order: when all runs fit in half the budget, a permutation of
  all windows (what the in-memory training loop draws, so a streamed fit
  equals the in-memory one); otherwise the runs in a random order that
  spreads each surface evenly (stratified), packed into groups that fit,
  and a permutation of the windows within each group (a block shuffle:
  every window exactly once per epoch; a batch mixes the runs of one
  group, about half the budget's worth of runs, each surface in its share).
* The normalisation of the training runs is fitted in one streaming pass
  (:func:`index_runs`): per run, min, max, mean and the sum of squared
  deviations in float64, merged with Chan, Golub & LeVeque's pairwise
  update (Chan et al., "Algorithms for computing the sample variance",
  The American Statistician 37(3), 1983, eq. 1.5b). Min and max are exact
  (``"thesis"``, ``"minmax"``: bit-identical windows); mean and standard
  deviation agree with :meth:`Normaliser.fit_array` to rounding (about
  1e-15 relative; tested at 1e-9).
* :func:`stream_protocol` splits a run folder into train / validation /
  test sources by the same rule as
  :func:`~roadsurface.data.windows.protocol_datasets`, from the manifest
  alone (no run file is opened to split).

What the budget bounds: the decoded samples held at once (slabs). Outside
it are the index arrays (9 bytes per window, plus the caller's targets),
one batch under assembly, one run's Parquet decode at a time, and whatever
the caller holds (a model, torch's own memory).

Every run file is read once to index it (labels, lengths, finite samples;
its SHA-256 checked against the manifest as :func:`read_runs` does);
later reads check that its size and modification time have not changed.
"""

from __future__ import annotations

import itertools
import os
from collections import OrderedDict
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow.parquet as pq

from .channels import CHANNEL_NAMES, N_CHANNELS, to_si
from .manifest import MANIFEST_NAME
from .run_folders import listed_entries, unlisted_run_files
from .run_metadata import RunFormatError, RunMetadata
from .runs import Run, _read_run_file, read_run_metadata
from .surfaces import MuToSurface
from .windows import (
    DEFAULT_WINDOW,
    NORMALISE_METHODS,
    NormaliseMethod,
    Normaliser,
    WindowSet,
    _surface_labels,
    check_finite,
    make_windows,
    split_runs,
)

__all__ = [
    "DEFAULT_MEMORY_BUDGET_BYTES",
    "VALIDATION_CHUNK",
    "SlabCache",
    "StreamProtocol",
    "StreamRun",
    "WindowChunk",
    "WindowSource",
    "folder_runs",
    "index_runs",
    "stream_protocol",
]

DEFAULT_MEMORY_BUDGET_BYTES = 512 * 2**20
"""Default bound on the decoded samples a :class:`SlabCache` holds: 512 MiB (8.9 million samples of 15 float32)."""

VALIDATION_CHUNK = 4096
"""Windows per chunk of :meth:`WindowSource.chunks` (the LSTM's validation forward pass uses the same)."""

_SAMPLE_BYTES = N_CHANNELS * np.dtype(np.float32).itemsize


@dataclass(frozen=True)
class StreamRun:
    """A run file known by its manifest entry (or schema metadata), not yet read.

    Attributes
    ----------
    path : Path
        The ``.parquet`` file.
    meta : RunMetadata
        The run's metadata (from the manifest entry, else the file's schema).
    sha256 : str or None
        Checksum the manifest records for the file (checked on indexing).
    """

    path: Path
    meta: RunMetadata
    sha256: str | None = None

    @property
    def run_id(self) -> str:
        """The run id."""
        return self.meta.run_id


def folder_runs(folder: str | Path, splits: Collection[str | None] | None = None) -> list[StreamRun]:
    """The runs of a folder as :class:`StreamRun`, in the order :func:`~roadsurface.data.run_folders.read_runs` reads them.

    Opens no run file when the folder has a manifest (the metadata is the
    manifest's); without one, reads each file's schema metadata only.
    ``splits`` keeps the runs whose split is one of these (as ``read_runs``).
    Files the manifest does not list are ignored with the same warning.
    """
    root = Path(folder)
    if root.is_file():
        return [StreamRun(root, read_run_metadata(root))]
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such run folder or file")
    entries = listed_entries(root, splits)
    if entries is None:
        return [StreamRun(f, read_run_metadata(f)) for f in unlisted_run_files(root)]
    out: list[StreamRun] = []
    for k, e in enumerate(entries, start=1):
        f = root / e["file"]
        if not f.is_file():
            raise RunFormatError(f"{root / MANIFEST_NAME}: lists {e['file']}, which is missing")
        meta_keys = {k2: v for k2, v in e.items() if k2 not in ("file", "n_samples", "duration_s", "sha256")}
        meta = RunMetadata.from_dict(meta_keys, where=f"{root / MANIFEST_NAME}: entry {k}")
        out.append(StreamRun(f, meta, e.get("sha256")))
    return out


# ----------------------------------------------------------------------------- moments


@dataclass
class _Moments:
    """Per-channel count, min, max, mean and sum of squared deviations, merged run by run (float64)."""

    n: int = 0
    lo: npt.NDArray[np.float64] | None = None
    hi: npt.NDArray[np.float64] | None = None
    mean: npt.NDArray[np.float64] | None = None
    m2: npt.NDArray[np.float64] | None = None

    def add(self, x: npt.NDArray[np.float64]) -> None:
        """Merge the samples ``x`` (n, C) (Chan et al. 1983, eq. 1.5b)."""
        m = int(x.shape[0])
        if m == 0:
            return
        lo, hi, mean = x.min(axis=0), x.max(axis=0), x.mean(axis=0)
        m2 = ((x - mean) ** 2).sum(axis=0)
        if self.n == 0 or self.lo is None or self.hi is None or self.mean is None or self.m2 is None:
            self.n, self.lo, self.hi, self.mean, self.m2 = m, lo, hi, mean, m2
            return
        total = self.n + m
        delta = mean - self.mean
        self.mean = self.mean + delta * (m / total)
        self.m2 = self.m2 + m2 + delta**2 * (self.n * m / total)
        self.lo = np.minimum(self.lo, lo)
        self.hi = np.maximum(self.hi, hi)
        self.n = total

    def normaliser(self, method: NormaliseMethod) -> Normaliser:
        """The :class:`Normaliser` that :meth:`Normaliser.fit_array` would fit on the merged samples."""
        if method not in NORMALISE_METHODS:
            raise ValueError(f"unknown normalisation {method!r}; choose one of {', '.join(NORMALISE_METHODS)}")
        if self.n == 0 or self.lo is None or self.hi is None or self.mean is None or self.m2 is None:
            raise ValueError("no training samples to fit the normalisation on")
        lo, hi, mean = self.lo, self.hi, self.mean
        std = np.sqrt(np.maximum(self.m2, 0.0) / self.n)
        span = np.where(hi > lo, hi - lo, 1.0)
        if method == "thesis":
            offset, scale = hi, span
        elif method == "minmax":
            offset, scale = lo, span
        else:
            offset, scale = mean, np.where(std > 0, std, 1.0)
        norm = Normaliser(method)
        norm.offset_ = offset
        norm.scale_ = scale
        norm.stats_ = {"min": lo.tolist(), "max": hi.tolist(), "mean": mean.tolist(), "std": std.tolist()}
        norm.n_features_in_ = int(lo.shape[0])
        return norm


# ----------------------------------------------------------------------------- indexing


@dataclass
class _Index:
    runs: list[StreamRun]
    n_samples: npt.NDArray[np.int64]
    stamps: list[tuple[int, int]]
    run_of: npt.NDArray[np.int32]
    start: npt.NDArray[np.int32]
    surface: npt.NDArray[np.int8]


def _channels_si(run: Run) -> npt.NDArray[np.float64]:
    """``run.channels_si()`` column by column (the same values, without pandas' 2-D ``.loc``)."""
    cols = [run.data[c].to_numpy(dtype=np.float64) for c in CHANNEL_NAMES]
    return to_si(np.column_stack(cols) if cols else np.zeros((run.n_samples, 0)))


def _stamp(path: Path) -> tuple[int, int]:
    st = path.stat()
    return int(st.st_size), int(st.st_mtime_ns)


def index_runs(
    runs: Sequence[StreamRun],
    window: int = DEFAULT_WINDOW,
    lookup: MuToSurface | None = None,
    require_labels: bool = True,
    fit_method: NormaliseMethod | None = None,
) -> tuple[_Index, Normaliser | None]:
    """Read every run once: its windows' (run, start) and surface label, and (``fit_method``) the normalisation.

    Each file is read whole, one at a time, and checked against the
    manifest's SHA-256 (as :func:`~roadsurface.data.run_folders.read_runs`).
    The labels are those of :func:`~roadsurface.data.windows.make_windows`
    (the surface at each window's last sample); a run shorter than
    ``window`` gives no window. Non-finite samples raise ``ValueError``
    naming the run, time and channel, as the in-memory path does.

    Returns
    -------
    index, normaliser
        The normaliser is fitted on all of ``runs`` (pass training runs only)
        when ``fit_method`` is given, else None.
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    moments = _Moments() if fit_method is not None else None
    lengths: list[int] = []
    stamps: list[tuple[int, int]] = []
    run_parts: list[np.ndarray] = []
    start_parts: list[np.ndarray] = []
    surf_parts: list[np.ndarray] = []
    for i, ref in enumerate(runs):
        stamps.append(_stamp(ref.path))
        run = _read_run_file(ref.path, ref.sha256)
        if run.run_id != ref.run_id:
            raise RunFormatError(f"{ref.path}: holds run {run.run_id!r}, its manifest entry says {ref.run_id!r}")
        n = run.n_samples
        lengths.append(n)
        if moments is not None or n >= window:
            raw = _channels_si(run)
            check_finite(run, raw, "training run" if moments is not None else "run")
            if moments is not None:
                moments.add(raw)
            del raw
        if n >= window:
            last = np.arange(window - 1, n)
            run_parts.append(np.full(last.shape[0], i, dtype=np.int32))
            start_parts.append((last - (window - 1)).astype(np.int32))
            surf_parts.append(_surface_labels(run, lookup, require_labels)[last].astype(np.int8))
        del run

    def cat(parts: list[np.ndarray], dtype: Any) -> np.ndarray:
        return np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(0, dtype=dtype)

    index = _Index(
        list(runs), np.asarray(lengths, dtype=np.int64), stamps,
        cat(run_parts, np.int32), cat(start_parts, np.int32), cat(surf_parts, np.int8),
    )
    if moments is None:
        return index, None
    if not runs:
        raise ValueError("no training runs to fit the normalisation on")
    assert fit_method is not None
    return index, moments.normaliser(fit_method)


# ----------------------------------------------------------------------------- cache


class SlabCache:
    """Decoded slabs (float32 samples of a group of runs), least recently used evicted first.

    The sum of the resident slabs' ``nbytes`` never exceeds ``budget_bytes``;
    :attr:`peak_bytes` records the most ever resident and :attr:`decodes`
    how many slabs were built. Sources built by :func:`stream_protocol`
    share one cache, so the budget bounds all of them together.
    """

    def __init__(self, budget_bytes: int = DEFAULT_MEMORY_BUDGET_BYTES) -> None:
        if isinstance(budget_bytes, bool) or int(budget_bytes) < 2 * _SAMPLE_BYTES:
            raise ValueError(f"memory_budget_bytes must be at least {2 * _SAMPLE_BYTES} bytes, got {budget_bytes!r}")
        self.budget_bytes = int(budget_bytes)
        self._slabs: OrderedDict[Any, np.ndarray] = OrderedDict()
        self.resident_bytes = 0
        self.peak_bytes = 0
        self.decodes = 0

    def get(self, key: Any, nbytes: int, build: Callable[[], np.ndarray]) -> np.ndarray:
        """The slab ``key``, built with ``build()`` (``nbytes`` of it) after evicting what it needs."""
        slab = self._slabs.get(key)
        if slab is not None:
            self._slabs.move_to_end(key)
            return slab
        if nbytes > self.budget_bytes:
            raise ValueError(f"a slab of {nbytes} bytes exceeds memory_budget_bytes={self.budget_bytes}")
        while self._slabs and self.resident_bytes + nbytes > self.budget_bytes:
            _, old = self._slabs.popitem(last=False)
            self.resident_bytes -= int(old.nbytes)
        slab = build()
        self._slabs[key] = slab
        self.resident_bytes += int(slab.nbytes)
        self.peak_bytes = max(self.peak_bytes, self.resident_bytes)
        self.decodes += 1
        return slab

    def clear(self) -> None:
        """Drop every slab."""
        self._slabs.clear()
        self.resident_bytes = 0


# ----------------------------------------------------------------------------- source


@dataclass
class WindowChunk:
    """Consecutive windows with every label :func:`make_windows` gives (for index builds such as Nadaraya-Watson)."""

    X: npt.NDArray[np.float32]
    surface: npt.NDArray[np.int64]
    mu: npt.NDArray[np.float64]
    run_ids: npt.NDArray[np.str_]
    times: npt.NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.X.shape[0])


@dataclass
class _Plan:
    """One epoch's order and the group (slab) of every run."""

    order: npt.NDArray[np.int64]
    groups: list[tuple[int, ...]]
    group_of_run: npt.NDArray[np.int32]
    run_offset: npt.NDArray[np.int64]


Permute = Callable[[int], npt.NDArray[np.integer[Any]]]
"""``permute(m)``: a permutation of ``range(m)`` (the caller's random generator)."""

_token = itertools.count()


class WindowSource:
    """The windows of a set of runs, read lazily from their files (see the module docstring).

    Build one with :func:`stream_protocol` (a run folder's train / validation /
    test sources) or :meth:`from_runs`.

    Attributes
    ----------
    normaliser : Normaliser
    window : int
        Samples per window.
    cache : SlabCache
        Holds the decoded samples (shared between sources of one protocol).
    surface : ndarray of int8, shape (n_windows,)
        Surface label of each window (:attr:`labels` as int64).
    """

    def __init__(self, index: _Index, normaliser: Normaliser, window: int, cache: SlabCache,
                 lookup: MuToSurface | None = None, require_labels: bool = True,
                 select: npt.NDArray[np.int64] | None = None) -> None:
        self._index = index
        self.normaliser = normaliser
        self.window = int(window)
        self.cache = cache
        self.lookup = lookup
        self.require_labels = require_labels
        sel = np.arange(index.run_of.shape[0], dtype=np.int64) if select is None else np.asarray(select, np.int64)
        self._sel = sel
        self.run_of = index.run_of[sel]
        self.start = index.start[sel]
        self.surface = index.surface[sel]
        self._token = next(_token)
        nbytes = index.n_samples * _SAMPLE_BYTES
        half = cache.budget_bytes // 2
        big = np.flatnonzero(nbytes > half)
        if big.size:
            i = int(big[0])
            raise ValueError(
                f"run {index.runs[i].run_id} needs {int(nbytes[i])} bytes decoded, more than half of "
                f"memory_budget_bytes={cache.budget_bytes}; raise the budget"
            )
        self._run_bytes = nbytes

    @classmethod
    def from_runs(
        cls, runs: Sequence[StreamRun], normaliser: Normaliser | None = None, window: int = DEFAULT_WINDOW,
        memory_budget_bytes: int = DEFAULT_MEMORY_BUDGET_BYTES, method: NormaliseMethod = "thesis",
        cache: SlabCache | None = None, lookup: MuToSurface | None = None, require_labels: bool = True,
    ) -> WindowSource:
        """Index ``runs``; without ``normaliser``, fit one (``method``) on them in the same pass."""
        index, fitted = index_runs(runs, window, lookup, require_labels, None if normaliser is not None else method)
        norm = normaliser if normaliser is not None else fitted
        assert norm is not None
        return cls(index, norm, window, cache or SlabCache(memory_budget_bytes), lookup, require_labels)

    # ---- description
    def __len__(self) -> int:
        return int(self.run_of.shape[0])

    @property
    def n_channels(self) -> int:
        """Channels per sample."""
        return int(self.normaliser.n_features_in_)

    @property
    def runs(self) -> list[StreamRun]:
        """The indexed runs, in order."""
        return list(self._index.runs)

    @property
    def run_ids(self) -> list[str]:
        """Run ids, in order."""
        return [r.run_id for r in self._index.runs]

    @property
    def labels(self) -> npt.NDArray[np.int64]:
        """Surface label of every window (as :attr:`WindowSet.surface`)."""
        return self.surface.astype(np.int64)

    def window_run_ids(self) -> npt.NDArray[np.str_]:
        """The run of every window (as :attr:`WindowSet.run_ids`)."""
        ids = np.asarray(self.run_ids, dtype=np.str_)
        return ids[self.run_of] if len(ids) else np.zeros(0, dtype=np.str_)

    def select(self, indices: npt.ArrayLike) -> WindowSource:
        """The windows at ``indices`` (in that order), sharing the files, normaliser and cache."""
        idx = np.asarray(indices, dtype=np.int64)
        return WindowSource(self._index, self.normaliser, self.window, self.cache, self.lookup,
                            self.require_labels, self._sel[idx])

    # ---- decoding
    def _decode(self, i: int) -> npt.NDArray[np.float32]:
        """Run ``i``'s 15 channels, SI, normalised, float32: :func:`make_windows`'s samples of that run."""
        ref = self._index.runs[i]
        if _stamp(ref.path) != self._index.stamps[i]:
            raise RunFormatError(f"{ref.path}: changed since its windows were indexed; build the source again")
        table = pq.read_table(ref.path, columns=list(CHANNEL_NAMES))
        raw = to_si(np.column_stack([table.column(c).to_numpy() for c in CHANNEL_NAMES]).astype(np.float64))
        del table
        with np.errstate(over="ignore"):  # an overflow to inf is reported just below, with its run
            x = self.normaliser.transform(raw)
        if not np.isfinite(x).all() and raw.shape[0] >= self.window:
            check_finite(_read_run_file(ref.path, None), x, raw=raw)
        return x

    def _build_slab(self, group: tuple[int, ...]) -> npt.NDArray[np.float32]:
        total = int(self._index.n_samples[list(group)].sum())
        slab = np.empty((total, self.n_channels), dtype=np.float32)
        pos = 0
        for i in group:
            x = self._decode(i)
            slab[pos : pos + x.shape[0]] = x
            pos += x.shape[0]
        return slab

    def _slab(self, group: tuple[int, ...]) -> npt.NDArray[np.float32]:
        nbytes = int(self._run_bytes[list(group)].sum())
        return self.cache.get((self._token, group), nbytes, lambda: self._build_slab(group))

    # ---- planning
    def _runs_used(self) -> npt.NDArray[np.int64]:
        return np.unique(self.run_of).astype(np.int64)

    def _pack(self, run_order: npt.NDArray[np.integer[Any]]) -> list[tuple[int, ...]]:
        """Consecutive runs of ``run_order`` grouped so that each group fits half the budget."""
        half = self.cache.budget_bytes // 2
        groups: list[tuple[int, ...]] = []
        cur: list[int] = []
        size = 0
        for i in (int(v) for v in run_order):
            b = int(self._run_bytes[i])
            if cur and size + b > half:
                groups.append(tuple(cur))
                cur, size = [], 0
            cur.append(i)
            size += b
        if cur:
            groups.append(tuple(cur))
        return groups

    def _plan_for(self, groups: list[tuple[int, ...]], order: npt.NDArray[np.int64]) -> _Plan:
        n_runs = len(self._index.runs)
        group_of_run = np.full(n_runs, -1, dtype=np.int32)
        run_offset = np.zeros(n_runs, dtype=np.int64)
        for g, members in enumerate(groups):
            m = np.asarray(members, dtype=np.int64)
            group_of_run[m] = g
            run_offset[m] = np.concatenate([[0], np.cumsum(self._index.n_samples[m])[:-1]])
        return _Plan(order, groups, group_of_run, run_offset)

    def _stratified_run_order(self, used: npt.NDArray[np.int64], permute: Permute) -> npt.NDArray[np.int64]:
        """``used`` runs shuffled within each surface and spread evenly, so every group mixes the surfaces.

        A run's surface is that of its first window. Each surface's runs, in
        a random order, take the fractional positions ``(k + 0.5) / n_s``;
        sorting by them interleaves the surfaces in proportion (ties: by
        surface), so consecutive runs, and hence each slab, hold about the
        catalog's share of each surface.
        """
        first = np.searchsorted(self.run_of, used) if _is_sorted(self.run_of) else np.array(
            [int(np.flatnonzero(self.run_of == r)[0]) for r in used], dtype=np.int64)
        label = self.surface[first].astype(np.int64)
        keys: list[np.ndarray] = []
        runs: list[np.ndarray] = []
        for lab in np.unique(label):
            members = used[label == lab]
            members = members[np.asarray(permute(members.shape[0]), dtype=np.int64)]
            runs.append(members)
            keys.append((np.arange(members.shape[0]) + 0.5) / members.shape[0] + lab * 1e-9)
        if not runs:
            return used
        order = np.argsort(np.concatenate(keys), kind="stable")
        return np.concatenate(runs)[order]

    def plan(self, permute: Permute | None = None) -> _Plan:
        """One epoch's order: shuffled with ``permute`` (see the module docstring), or as stored (None)."""
        used = self._runs_used()
        n = len(self)
        if permute is None or int(self._run_bytes[used].sum()) <= self.cache.budget_bytes // 2:
            groups = self._pack(used)
            order = (np.arange(n, dtype=np.int64) if permute is None
                     else np.asarray(permute(n), dtype=np.int64))
            return self._plan_for(groups, order)
        groups = self._pack(self._stratified_run_order(used, permute))
        plan = self._plan_for(groups, np.zeros(0, dtype=np.int64))
        by_group = plan.group_of_run[self.run_of]
        # window positions grouped by slab (stable: ascending within a group), each group shuffled
        grouped = np.argsort(by_group, kind="stable")
        bounds = np.searchsorted(by_group[grouped], np.arange(len(groups) + 1))
        parts = []
        for g in range(len(groups)):
            members = grouped[bounds[g] : bounds[g + 1]]
            parts.append(members[np.asarray(permute(members.shape[0]), dtype=np.int64)])
        plan.order = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
        return plan

    # ---- gathering
    def gather(self, positions: npt.NDArray[np.int64], plan: _Plan) -> npt.NDArray[np.float32]:
        """Windows at ``positions`` (of this source), shape ``(b, W, C)`` float32, from their slabs."""
        runs = self.run_of[positions]
        groups = plan.group_of_run[runs]
        out = np.empty((positions.shape[0], self.window, self.n_channels), dtype=np.float32)
        steps = np.arange(self.window, dtype=np.int64)
        for g in dict.fromkeys(groups.tolist()):
            sel = np.flatnonzero(groups == g)
            slab = self._slab(plan.groups[g])
            rows = plan.run_offset[runs[sel]] + self.start[positions[sel]]
            out[sel] = slab[rows[:, None] + steps]
            del slab
        return out

    def epoch_batches(
        self, batch_size: int, permute: Permute | None = None
    ) -> Iterator[tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]]:
        """``(X, positions)`` per batch of one epoch: ``ceil(n / batch_size)`` batches covering every window once."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        plan = self.plan(permute)
        for s in range(0, len(self), batch_size):
            pos = plan.order[s : s + batch_size]
            yield self.gather(pos, plan), pos

    def batches(
        self, batch_size: int, seed: int = 0, epoch: int = 0
    ) -> Iterator[tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]]:
        """``(X, y)`` batches of one epoch in the order drawn by ``numpy.random.default_rng([seed, epoch])``.

        ``X`` is ``(b, W, C)`` float32, ``y`` the surface labels (int64).
        """
        rng = np.random.default_rng([int(seed), int(epoch)])
        for X, pos in self.epoch_batches(batch_size, rng.permutation):
            yield X, self.labels[pos]

    def chunks(self, chunk: int = VALIDATION_CHUNK) -> Iterator[tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]]:
        """``(X, positions)`` of consecutive windows in stored order (prediction, validation)."""
        yield from self.epoch_batches(chunk, None)

    def labelled_chunks(self, chunk: int = 65536) -> Iterator[WindowChunk]:
        """Consecutive windows with surface, mu, run ids and times, exactly as :func:`make_windows` gives them.

        Reads one run file at a time (whole, for mu and time); holds at most
        ``chunk`` windows plus one run's. Only for sources that were not
        :meth:`select`-ed.
        """
        if self._sel.shape[0] != self._index.run_of.shape[0]:
            raise ValueError("labelled_chunks needs the whole source, not a selection")
        buf: list[WindowSet] = []
        held = 0
        for i, ref in enumerate(self._index.runs):
            if self._index.n_samples[i] < self.window:
                continue
            if _stamp(ref.path) != self._index.stamps[i]:
                raise RunFormatError(f"{ref.path}: changed since its windows were indexed; build the source again")
            ws = make_windows([_read_run_file(ref.path, None)], self.normaliser, self.window,
                              self.lookup, self.require_labels)
            buf.append(ws)
            held += len(ws)
            if held >= chunk:
                yield _chunk_of(buf)
                buf, held = [], 0
        if buf:
            yield _chunk_of(buf)


def _is_sorted(a: np.ndarray) -> bool:
    return bool(a.shape[0] < 2 or np.all(a[1:] >= a[:-1]))


def _chunk_of(sets: list[WindowSet]) -> WindowChunk:
    return WindowChunk(
        X=np.concatenate([s.X for s in sets]),
        surface=np.concatenate([s.surface for s in sets]),
        mu=np.concatenate([s.mu for s in sets]),
        run_ids=np.concatenate([s.run_ids for s in sets]),
        times=np.concatenate([s.times for s in sets]),
    )


# ----------------------------------------------------------------------------- protocol


@dataclass
class StreamProtocol:
    """Train, validation and test sources of a run folder (the streaming :class:`~roadsurface.data.windows.ProtocolData`)."""

    train: WindowSource
    val: WindowSource
    test: WindowSource
    normaliser: Normaliser
    train_ids: list[str]
    val_ids: list[str]
    test_ids: list[str]
    cache: SlabCache


def _protocol_split(runs: Sequence[StreamRun], val_fraction: float, seed: int) -> tuple[list[str], list[str], list[str]]:
    """The run ids of :func:`protocol_datasets`' three sets, from the metadata alone."""
    fixed_train = [r.run_id for r in runs if r.meta.split == "train"]
    fixed_val = [r.run_id for r in runs if r.meta.split == "val"]
    pool = [r for r in runs if r.meta.split in ("trainval", None)]
    tr, va = split_runs([r.run_id for r in pool], val_fraction, seed, strata=[r.meta.surface or "" for r in pool])
    test = [r.run_id for r in runs if r.meta.split == "test"]
    return fixed_train + tr, fixed_val + va, test


def stream_protocol(
    runs: str | Path | Sequence[StreamRun],
    method: NormaliseMethod = "thesis",
    window: int = DEFAULT_WINDOW,
    val_fraction: float = 0.1,
    seed: int = 0,
    memory_budget_bytes: int = DEFAULT_MEMORY_BUDGET_BYTES,
    include_test: bool = True,
    normaliser: Normaliser | None = None,
) -> StreamProtocol:
    """The streaming counterpart of :func:`~roadsurface.data.windows.protocol_datasets`.

    Same split rule (runs marked ``train`` / ``val`` keep it, ``trainval``
    runs are split by :func:`split_runs`, stratified by surface; ``test``
    runs form the test set), the normalisation fitted on the training runs
    in one streaming pass (or ``normaliser``, already fitted), the same
    windows and labels in the same order. ``include_test=False`` neither
    reads nor indexes the test runs (``train`` does not use them). The
    three sources share one :class:`SlabCache` of ``memory_budget_bytes``.
    """
    refs = folder_runs(runs) if isinstance(runs, (str, os.PathLike)) else list(runs)
    ids = [r.run_id for r in refs]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise RunFormatError(f"a run set cannot hold two runs with the same id ({', '.join(dup)})")
    by_id = {r.run_id: r for r in refs}
    train_ids, val_ids, test_ids = _protocol_split(refs, val_fraction, seed)
    if not train_ids:
        raise ValueError("no training runs (splits train/trainval) in the run set")
    cache = SlabCache(memory_budget_bytes)
    if normaliser is None:
        tr_index, fitted = index_runs([by_id[i] for i in train_ids], window, fit_method=method)
        assert fitted is not None
        norm = fitted
    else:
        tr_index, _ = index_runs([by_id[i] for i in train_ids], window)
        norm = normaliser
    va_index, _ = index_runs([by_id[i] for i in val_ids], window)
    te_index, _ = index_runs([by_id[i] for i in test_ids] if include_test else [], window)
    return StreamProtocol(
        train=WindowSource(tr_index, norm, window, cache),
        val=WindowSource(va_index, norm, window, cache),
        test=WindowSource(te_index, norm, window, cache),
        normaliser=norm,
        train_ids=train_ids,
        val_ids=val_ids,
        test_ids=test_ids if include_test else [],
        cache=cache,
    )
