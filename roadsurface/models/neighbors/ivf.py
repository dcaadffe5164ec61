"""Exact search over k-means cells of the PCA projection, pruned by lower bounds.

An inverted file (FAISS's name for it: the training points grouped by their
nearest k-means centre) over the PCA projection of :mod:`.projected`, searched
by a compiled kernel (:mod:`._ivf_kernels`, numba) that is *exact*: it skips a
cell or a point only when a lower bound proves it cannot be among the nearest.

Build
    ``P`` = the principal directions keeping ``variance`` of the training
    variance (:func:`.projected.pca_basis`, ordered by decreasing variance);
    k-means (FAISS) with ``n_cells`` centres on the projections; every point
    stored with its cell, grouped cell by cell, and its distance to its centre.

Query (per query, in parallel over a batch of more than 8 queries)
    Visit the ``n_first`` nearest cells first, then the others, keeping a
    max-heap of the ``m = k + extra`` best full float64 squared distances.
    A cell, a point, or a point after each block of principal directions is
    skipped when its lower bound (triangle inequality to the centre, or the
    partial projected distance) minus the float32 error allowance exceeds the
    heap's maximum. Road windows have most of their variance in the first few
    directions, so on the thesis-sized set only a few dozen points per query
    get a full distance (``benchmarks/bench_nw.py``).

Exactness
    The ``m`` candidates get their distances recomputed by
    :func:`._base.exact_sqdist` (the same arithmetic as every backend and the
    heap reference) and sorted by ``(sqdist, index)``. The kernel's distances
    differ from those by rounding only (relative ``4 d eps``); when the m-th
    candidate is farther than the k-th by more than that, no point outside the
    candidates can be among the k nearest and the answer is certified.
    Otherwise (exact ties at the k-th distance) the query is rescanned exactly.

Does it prune?
    The bounds skip most points only on data with structure (smooth windows,
    clusters). On independent random values in 150 dimensions every point
    survives the cell and point bounds and most of its projected terms are
    summed: about 20x brute force's cost per batched query. The kernel counts
    its work per query (:attr:`IVFBackend.work_`), and
    :meth:`IVFBackend.predicted_cost` turns the counts of held-out training
    rows into a cost relative to brute force; ``backend="auto"`` keeps the
    index only where that is low (:func:`roadsurface.models.neighbors.build_backend`).

Points given to :meth:`add` are assigned to their nearest centre and searched
as a tail (no cell bound, only the point bounds) until the tail grows past a
quarter of the grouped points; then the grouping is rebuilt with the same
centres. Radius neighbourhoods use the FAISS range search of
:class:`.projected.ProjectedBackend`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from ._base import (
    F64,
    I64,
    SMALL_BATCH,
    TrainingStore,
    screening_bound,
)
from .projected import ProjectedBackend

EPS64 = float(np.finfo(np.float64).eps)

#: Cost model of :meth:`IVFBackend.work_cost`, in units of one batched
#: brute-force query (``n * d`` float32 BLAS terms), fitted to batched timings
#: of ``ivf`` and ``brute`` on random, clustered and road-like windows with and
#: without noise (docs/nw.md): one partial-distance term of the kernel
#: (blocked, a branch per block) costs as much as ``PARTIAL_TERM_COST`` BLAS
#: terms, a contiguous term (query projection, centre and full distances)
#: ``CONTIGUOUS_TERM_COST``, a point tested against the bounds ``VISIT_COST * d``.
PARTIAL_TERM_COST = 25.0
CONTIGUOUS_TERM_COST = 15.0
VISIT_COST = 1.5


@contextlib.contextmanager
def _one_numba_thread(active: bool) -> Iterator[None]:
    """Run numba's parallel kernels on one thread inside the block (when ``active``).

    A batch of up to :data:`._base.SMALL_BATCH` queries is too little work to
    share, and waking the other threads on a busy machine cost more than the
    search: one query took 16-20 ms with two threads and 0.36 ms with one on
    the simulated runs while other processes kept both cores busy
    (``benchmarks/bench_nw.py --auto``).
    """
    if not active:
        yield
        return
    import numba

    prev = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(prev)


def default_cells(n: int) -> int:
    """Number of k-means cells for ``n`` points: ``5 sqrt(n)``, at most ``n / 40`` and 4096.

    Measured on the thesis-sized set (36,046 windows, ``benchmarks/bench_nw.py``):
    700, 1024 and 1400 cells gave 0.051, 0.046 and 0.046 ms per batched query.
    The cap keeps k-means under about 10 s at 100x that size.
    """
    return int(max(1, min(n // 40, 4096, round(5.0 * np.sqrt(n)))))


class IVFBackend(ProjectedBackend):
    """Exact K nearest by pruned search of k-means cells of the PCA projection.

    Parameters
    ----------
    n_cells : int or None
        Number of k-means cells; None: :func:`default_cells`.
    n_first : int
        Nearest cells visited first.
    extra : int
        Candidates kept beyond ``k`` for the exactness certificate.
    kmeans_iter : int
        k-means iterations.
    n_components, variance, fit_rows, seed
        The projection, as in :class:`.projected.ProjectedBackend` (here the
        projection is always used: even at full size it orders the directions
        by variance, which is what the partial-distance test needs).

    Attributes
    ----------
    n_cells_ : int
        Cells of the k-means grouping.
    full_distances_ : ndarray of int64
        For each query of the last :meth:`kneighbors` call, how many training
        points survived the lower bounds and needed their full distance.
    n_fallbacks : int
        Queries rescanned exactly because the certificate failed (ties).
    work_ : ndarray of int64, shape (n_queries, 3)
        For each query of the last :meth:`kneighbors` call: full distances,
        points tested against the bounds, projected terms summed (see
        :func:`._ivf_kernels.knn_cells`).

    Examples
    --------
    >>> import numpy as np
    >>> from roadsurface.models.neighbors import TrainingStore, make_backend
    >>> X = np.random.default_rng(0).normal(size=(2000, 20))
    >>> b = make_backend("ivf", *X.shape).build(TrainingStore(X))
    >>> d, i = b.kneighbors(X[:3] + 0.01, 5)
    >>> i[:, 0].tolist()
    [0, 1, 2]
    """

    name = "ivf"
    exact = True
    # The kernel brings its own threads and projects the queries itself (no
    # BLAS); not entering the single-thread limits saves ~0.1 ms per query.
    uses_blas = False
    uses_faiss = False
    blas_single_always = False

    def __init__(
        self, n_cells: int | None = None, n_first: int = 8, extra: int = 2, kmeans_iter: int = 10,
        n_components: int | None = None, variance: float = 0.995, fit_rows: int = 50_000,
        seed: int = 0, **options: Any,
    ) -> None:
        super().__init__(n_components=n_components, variance=variance, max_fraction=1.0,
                         fit_rows=fit_rows, seed=seed, n_cells=n_cells, n_first=n_first,
                         extra=extra, kmeans_iter=kmeans_iter, **options)
        self.n_cells = n_cells
        self.n_first = int(n_first)
        self.extra = int(extra)
        self.kmeans_iter = int(kmeans_iter)
        if self.n_first < 1 or self.extra < 1 or self.kmeans_iter < 1:
            raise ValueError(f"ivf: n_first, extra and kmeans_iter must be >= 1, got "
                             f"{n_first}, {extra}, {kmeans_iter}")
        if n_cells is not None and int(n_cells) < 1:
            raise ValueError(f"ivf: n_cells must be >= 1 or None, got {n_cells}")

    # -- build -------------------------------------------------------------
    def _build(self) -> None:
        import faiss

        super()._build()
        assert self._proj is not None
        proj = self._proj.data
        n, p = proj.shape
        cells = default_cells(n) if self.n_cells is None else min(int(self.n_cells), max(1, n))
        if cells > 1:
            km = faiss.Kmeans(p, cells, niter=self.kmeans_iter, seed=self.seed,
                              max_points_per_centroid=64, verbose=False)
            km.train(np.ascontiguousarray(proj))
            centres = np.ascontiguousarray(km.centroids, dtype=np.float32)
        else:
            centres = proj.mean(axis=0, dtype=np.float64).astype(np.float32)[None, :]
        self._centres = centres
        self._assigner = faiss.IndexFlatL2(p)
        self._assigner.add(centres)
        self.n_cells_ = int(len(centres))
        self._cell_of_row = self._assign(proj)
        self._layout()

    def _assign(self, proj: np.ndarray) -> I64:
        if len(self._centres) == 1:
            return np.zeros(len(proj), dtype=np.int64)
        _, cell = self._assigner.search(np.ascontiguousarray(proj), 1)
        return cell[:, 0].astype(np.int64)

    def _layout(self) -> None:
        """Group every point by cell (no tail)."""
        from ._ivf_kernels import centre_distances

        assert self._proj is not None
        proj = self._proj.data
        rows = np.argsort(self._cell_of_row, kind="stable").astype(np.int64)
        cell_of = self._cell_of_row[rows]
        self._xp = TrainingStore(proj[rows])
        self._rows = rows
        self._point_dist = centre_distances(self._xp.data, self._centres, cell_of)
        self._offsets = np.searchsorted(cell_of, np.arange(self.n_cells_ + 1)).astype(np.int64)
        radius = np.zeros(self.n_cells_)
        np.maximum.at(radius, cell_of, self._point_dist)
        self._radius = radius
        self._n_clustered = len(rows)

    def _on_add(self, start: int, stop: int) -> None:
        from ._ivf_kernels import centre_distances

        super()._on_add(start, stop)  # projection, FAISS range-search index
        assert self._proj is not None
        pr = self._proj.data[start:stop]
        cell = self._assign(pr)
        self._cell_of_row = np.concatenate([self._cell_of_row, cell])
        if self._xp.n + len(pr) - self._n_clustered > max(1024, self._n_clustered // 4):
            self._layout()
            return
        self._xp.append(pr)
        self._rows = np.concatenate([self._rows, np.arange(start, stop, dtype=np.int64)])
        self._point_dist = np.concatenate([self._point_dist, centre_distances(pr, self._centres, cell)])

    # -- queries -----------------------------------------------------------
    def _prep(self, Q: F64) -> tuple[np.ndarray, F64]:
        from ._ivf_kernels import project_queries

        assert self._P is not None  # max_fraction=1: always a projection
        qs, qq = project_queries(Q, self._centre, self._P)
        return qs, screening_bound(qq, qs.shape[1], self._pp_max, factor=4.0)

    def _kernel(self, Q: F64, m: int, skip: I64 | None = None,
                parallel: bool | None = None) -> tuple[F64, I64, I64]:
        """The kernel's ``m`` best candidates per query: ``(kernel sqdist, rows, work)``.

        ``parallel``: share the queries among numba's threads (None: unless
        the batch is small, at most :data:`._base.SMALL_BATCH` queries).
        """
        from ._ivf_kernels import knn_cells

        X = self._require().data
        nq = len(Q)
        cand_d = np.empty((nq, m))
        cand = np.empty((nq, m), dtype=np.int64)
        work = np.zeros((nq, 3), dtype=np.int64)
        if skip is None:
            skip = np.zeros((nq, 2), dtype=np.int64)
        with _one_numba_thread(nq <= SMALL_BATCH if parallel is None else not parallel):
            qs, slack = self._prep(Q)
            knn_cells(qs, Q, slack, self._xp.data, X, self._rows, self._offsets, self._centres,
                      self._radius, self._point_dist, self._cell_of_row, self._n_clustered,
                      self.n_first, np.ascontiguousarray(skip, dtype=np.int64), cand_d, cand, work)
        return cand_d, cand, work

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        X = self._require().data
        n, dim = X.shape
        m = min(n, k + self.extra)
        cand_d, cand, self.work_ = self._kernel(Q, m)
        self.full_distances_ = self.work_[:, 0]
        # Outside the m candidates every point is at least the m-th kernel
        # distance away (pruned ones strictly more); the kernel's sums and
        # exact_sqdist's differ by rounding only, at most 2 d eps64 relative.
        lower = cand_d[:, m - 1] * (1.0 - 4.0 * dim * EPS64) if m < n else np.full(len(Q), np.inf)
        return self._refine_certified(Q, k, cand, lower)

    # -- does it prune? ----------------------------------------------------
    def work_cost(self, work: np.ndarray) -> F64:
        """Predicted cost of each query from its kernel counts, in batched brute-force queries.

        ``work`` is a :attr:`work_` array. The model (constants above) is
        ``(25 partial + 15 contiguous terms + 1.5 d tested points) / (n d)``,
        the contiguous terms being the query's projection (``d p``), its
        distances to the ``C`` centres (``C p``) and the full distances
        (``d`` each): 1 means as slow as brute force on a batch of queries.
        Road windows cost 0.1-0.5; random data without structure, where the
        bounds skip almost nothing, about 20.
        """
        n, d = self._require().data.shape
        p = self._xp.data.shape[1]
        centre = self.n_cells_ * p
        partial = work[:, 2] - centre
        contiguous = d * p + centre + work[:, 0] * d  # projection, centre and full distances
        units = PARTIAL_TERM_COST * partial + CONTIGUOUS_TERM_COST * contiguous + VISIT_COST * d * work[:, 1]
        return np.asarray(units / float(n * d), dtype=np.float64)

    def predicted_cost(self, k: int, n_sample: int = 32, holdout: float = 1 / 64,
                       first: int = 8, clear: float = 4.0) -> float:
        """Mean predicted cost of a K-nearest query relative to brute force (:meth:`work_cost`).

        Counts the kernel's work (deterministic, no timing) for ``n_sample``
        evenly spaced training rows used as queries, each searched *without*
        the block of ``holdout * n`` rows centred on it. Training sets are
        usually stored run by run (sliding windows in time order), so the
        block holds the query's own run and the query looks like a window of
        an unseen run, which is farther from its neighbours than a training
        row from its own (3x the K-th distance on the benchmark's windows) and
        costs the search more; on data without that order it only drops a
        few rows. The first ``first`` queries decide alone when their mean
        cost is ``clear`` times above or below 1 (random data: one batch of 8).
        Fewer than ``4 (k + extra)`` rows: ``inf``.
        """
        X = self._require().data
        n = X.shape[0]
        m = k + self.extra
        if n < 4 * m:  # too few rows to hold any out: brute force suits such a set anyway
            return float("inf")
        h = int(min(max(1, round(holdout * n)), n - m))
        rows = np.unique(np.linspace(0, n - 1, min(n, n_sample)).round().astype(np.int64))
        step = max(1, len(rows) // max(1, first))
        early = np.zeros(len(rows), dtype=bool)
        early[::step] = True  # the first batch spread over the whole set
        costs: list[F64] = []
        mean = 0.0
        for part in (rows[early], rows[~early]):
            if not part.size:
                continue
            lo = np.clip(part - h // 2, 0, n - h)
            _, _, work = self._kernel(np.ascontiguousarray(X[part], dtype=np.float64), m,
                                      np.stack([lo, lo + h], axis=1), parallel=True)
            costs.append(self.work_cost(work))
            mean = float(np.mean(np.concatenate(costs)))
            if mean > clear or mean < 1.0 / clear:
                break
        return mean


__all__ = ["IVFBackend", "default_cells"]
