"""Exact search in a PCA subspace with FAISS, certified by a lower bound.

For any orthonormal ``P`` (``d x p``) the projected distance is a lower bound
of the full one: ``|P^T (x - z)|^2 <= |x - z|^2``. Road windows (10 samples x
15 channels of smooth signals) have most of their variance in a few dozen
principal directions, so the ``m`` nearest points *in the projection* almost
always contain the true ``k`` nearest. The search:

1. ``P`` = the principal directions of the centred training data that explain
   ``variance`` (default 99.5 %) of it, from the ``d x d`` covariance (eigh);
   if that needs more than ``max_fraction * d`` directions the projection is
   the identity (a plain FAISS scan).
2. A flat scan over the ``p``-dimensional projections returns the
   ``m = max(4k, k + 32)`` smallest projected distances: FAISS's flat index
   for single queries and small batches (lowest latency), scikit-learn's
   chunked brute-force ``kneighbors`` for larger batches (measured about 2x
   faster than FAISS there, ``benchmarks/bench_nw.py``).
3. The candidates' exact float64 distances are sorted by ``(sqdist, index)``.
   Every other point's exact distance is at least the m-th projected distance
   minus the float32 error bound (:func:`._base.screening_slack`); if that
   bound exceeds the k-th exact distance ``t`` the answer is certified exact.
4. Otherwise (rare) a FAISS range search in the projection with radius
   ``t + slack`` returns every point that could be closer than ``t``; their
   exact distances give the exact answer.

The result equals the heap reference's (same distances, same tie rule). New
points are projected with the same ``P`` (the bound holds for any orthonormal
``P``), so :meth:`add` needs no refit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._base import (
    F64,
    I64,
    SMALL_BATCH,
    NeighborBackend,
    Neighbourhoods,
    TrainingStore,
    candidate_sqdist,
    centred_float32,
    exact_sqdist,
    screening_bound,
)


def pca_basis(
    X: np.ndarray, n_components: int | None = None, variance: float = 0.995,
    max_fraction: float = 0.5, fit_rows: int = 50_000, seed: int = 0,
) -> tuple[F64, F64 | None]:
    """Centre and orthonormal principal directions ``P`` (``d x p``) of ``X``.

    ``p`` is ``n_components`` or the fewest directions keeping ``variance`` of
    the variance; ``P`` is None (identity) when ``p > max_fraction * d``. The
    covariance comes from at most ``fit_rows`` rows (seeded random subset).
    """
    n, d = X.shape
    centre = X.mean(axis=0, dtype=np.float64) if n else np.zeros(d)
    rows = X
    if n > fit_rows:
        rows = X[np.sort(np.random.default_rng(seed).choice(n, fit_rows, replace=False))]
    Xc = np.asarray(rows, dtype=np.float64) - centre
    evals, evecs = np.linalg.eigh(Xc.T @ Xc)
    order = np.argsort(evals)[::-1]
    evals, evecs = np.clip(evals[order], 0.0, None), evecs[:, order]
    if n_components is not None:
        p = int(min(max(1, n_components), d))
    else:
        total = evals.sum()
        frac = np.cumsum(evals) / total if total > 0 else np.ones(d)
        p = int(min(d, np.searchsorted(frac, variance) + 1))
    if p > max_fraction * d:
        return centre, None
    return centre, np.ascontiguousarray(evecs[:, :p])


class ProjectedBackend(NeighborBackend):
    """PCA-projected FAISS scan with certified exact refinement.

    Parameters
    ----------
    n_components : int or None
        Fixed projection size ``p``; None chooses it from ``variance``.
    variance : float
        Fraction of the training variance the projection keeps.
    max_fraction : float
        Use the identity projection when ``p > max_fraction * d``.
    fit_rows : int
        Rows (a seeded random subset) used to estimate the covariance.
    seed : int
        Seed of that subset.
    """

    name = "pca"
    exact = True
    uses_faiss = True
    uses_blas = True
    blas_single_always = True

    def __init__(
        self, n_components: int | None = None, variance: float = 0.995, max_fraction: float = 0.5,
        fit_rows: int = 50_000, seed: int = 0, **options: Any,
    ) -> None:
        super().__init__(n_components=n_components, variance=variance, max_fraction=max_fraction,
                         fit_rows=fit_rows, seed=seed, **options)
        self.n_components = n_components
        self.variance = float(variance)
        self.max_fraction = float(max_fraction)
        self.fit_rows = int(fit_rows)
        self.seed = int(seed)
        self.n_fallbacks = 0

    def _build(self) -> None:
        import faiss

        X = self._require().data
        self._centre, self._P = pca_basis(
            X, self.n_components, self.variance, self.max_fraction, self.fit_rows, self.seed
        )
        p = X.shape[1] if self._P is None else self._P.shape[1]
        self.n_components_ = p
        self._index = faiss.IndexFlatL2(int(p))
        self._pp_max = 0.0
        self._proj: TrainingStore | None = None
        self._nn: Any = None
        self._append(X)

    def _project(self, rows: np.ndarray) -> np.ndarray:
        return centred_float32(rows, self._centre, self._P)

    def _append(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        pr = self._project(rows)
        self._index.add(pr)
        if self._proj is None:
            self._proj = TrainingStore(pr)
        else:
            self._proj.append(pr)
        self._nn = None  # the batch searcher is refitted lazily
        self._pp_max = max(self._pp_max, float(np.einsum("ij,ij->i", pr, pr, dtype=np.float64).max()))

    def _on_add(self, start: int, stop: int) -> None:
        self._append(self._require().data[start:stop])

    def _prep(self, Q: F64) -> tuple[np.ndarray, F64]:
        qs = self._project(Q)
        qq = np.einsum("ij,ij->i", qs, qs, dtype=np.float64)
        # float32 projection + FAISS arithmetic; 4x the dot-product bound for the casts
        return qs, screening_bound(qq, qs.shape[1], self._pp_max, factor=4.0)

    def _search(self, qs: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``m`` smallest projected squared distances and their rows."""
        if len(qs) <= SMALL_BATCH:
            return self._index.search(qs, m)  # type: ignore[no-any-return]
        if self._nn is None:
            from sklearn.neighbors import NearestNeighbors

            assert self._proj is not None
            self._nn = NearestNeighbors(algorithm="brute").fit(self._proj.data)
        dist, idx = self._nn.kneighbors(qs, n_neighbors=m)
        return dist.astype(np.float64) ** 2, idx

    def _exact_among(self, z: F64, cand: I64, k: int | None) -> tuple[F64, I64]:
        X = self._require().data
        d = exact_sqdist(X[cand], z)
        order = np.lexsort((cand, d))
        if k is not None:
            order = order[:k]
        return d[order], cand[order]

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        X = self._require().data
        n = X.shape[0]
        m = min(n, max(4 * k, k + 32))
        qs, slack = self._prep(Q)
        a, cand = self._search(qs, m)
        cand = cand.astype(np.int64)
        d, idx = candidate_sqdist(X, Q, cand, k)
        if m < n:
            lower = a[:, -1].astype(np.float64) - slack
            bad = np.flatnonzero(~(lower > d[:, -1]))
            if bad.size:
                self.n_fallbacks += int(bad.size)
                radius = (d[bad, -1] + slack[bad]).astype(np.float32)
                for j, q in enumerate(bad):
                    lims, _, labels = self._index.range_search(qs[q : q + 1], float(radius[j]) * (1 + 1e-6))
                    pool = np.union1d(labels[lims[0] : lims[1]].astype(np.int64), idx[q])
                    d[q], idx[q] = self._exact_among(Q[q], pool, k)
        return d, idx

    def _radius_neighbors(self, Q: F64, threshold: float) -> Neighbourhoods:
        qs, slack = self._prep(Q)
        lims, _, labels = self._index.range_search(qs, float(threshold + slack.max()) * (1 + 1e-6))
        cands = (labels[lims[j] : lims[j + 1]].astype(np.int64) for j in range(len(Q)))
        return self._exact_radius(zip(Q, cands, strict=True), threshold)
