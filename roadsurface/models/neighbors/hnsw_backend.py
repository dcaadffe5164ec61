"""Approximate search with an HNSW graph (hnswlib), for very large training sets.

Hierarchical navigable small-world graphs answer a query in roughly
logarithmic time but may miss some true neighbours. The graph is built on the
PCA projection of :mod:`.projected` (``project=True``, default; 29 of 150
dimensions keep 99.5 % of the variance of road-like windows), which makes it
smaller and faster at the same recall. The ``m = k + max(k, 32)``
candidates the graph returns (search breadth ``ef``) get exact float64
distances in the full space and are sorted by ``(sqdist, index)``, so every
*returned* distance is exact; only membership can differ from the exact K
nearest. The agreement
rate with the exact backends is measured in ``benchmarks/bench_nw.py``.
New points are inserted into the graph incrementally (no rebuild). Radius
neighbourhoods are not supported (use an exact backend).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._base import (
    F64,
    I64,
    SMALL_BATCH,
    NeighborBackend,
    candidate_sqdist,
    centred_float32,
)


class HNSWBackend(NeighborBackend):
    """hnswlib backend (approximate).

    Parameters
    ----------
    M : int
        Graph degree.
    ef_construction : int
        Build-time search breadth.
    ef : int
        Query-time search breadth (at least the number of candidates).
    seed : int
        Graph construction seed.
    project : bool
        Build the graph on the PCA projection (see module docstring).
    """

    name = "hnsw"
    exact = False

    def __init__(
        self, M: int = 24, ef_construction: int = 200, ef: int = 256, seed: int = 0,
        project: bool = True, **options: Any,
    ) -> None:
        super().__init__(M=M, ef_construction=ef_construction, ef=ef, seed=seed, project=project,
                         **options)
        self.M, self.ef_construction, self.ef, self.seed = int(M), int(ef_construction), int(ef), int(seed)
        self.project = bool(project)

    def _build(self) -> None:
        import hnswlib

        from .projected import pca_basis

        X = self._require().data
        if self.project:
            self._centre, self._P = pca_basis(X, seed=self.seed)
        else:
            self._centre, self._P = X.mean(axis=0, dtype=np.float64), None
        dim = X.shape[1] if self._P is None else self._P.shape[1]
        self.n_components_ = int(dim)
        self._index = hnswlib.Index(space="l2", dim=int(dim))
        self._index.init_index(
            max_elements=max(16, X.shape[0]), ef_construction=self.ef_construction,
            M=self.M, random_seed=self.seed,
        )
        self._count = 0
        self._append(X)

    def _append(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        need = self._count + len(rows)
        if need > self._index.get_max_elements():
            self._index.resize_index(max(need, 2 * self._index.get_max_elements()))
        c = centred_float32(rows, self._centre, self._P)
        self._index.add_items(c, np.arange(self._count, need))
        self._count = need

    def _on_add(self, start: int, stop: int) -> None:
        self._append(self._require().data[start:stop])

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        X = self._require().data
        n = X.shape[0]
        m = min(n, k + max(k, 32))
        self._index.set_ef(max(self.ef, m))
        qs = centred_float32(Q, self._centre, self._P)
        nq = len(Q)
        cand, _ = self._index.knn_query(qs, k=m, num_threads=1 if nq <= SMALL_BATCH else -1)
        cand = cand.astype(np.int64)
        return candidate_sqdist(X, Q, cand, k)
