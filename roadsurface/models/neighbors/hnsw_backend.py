"""Approximate search with an HNSW graph (FAISS ``IndexHNSWFlat``), for very large training sets.

Hierarchical navigable small-world graphs answer a query in roughly
logarithmic time but may miss some true neighbours. The graph is FAISS's
``IndexHNSWFlat`` (FAISS is already needed by the ``faiss``, ``pca`` and
``ivf`` backends, and ships as a wheel: nothing is compiled at install). It
is built on the PCA projection of :mod:`.projected` (``project=True``,
default; 29 of 150 dimensions keep 99.5 % of the variance of road-like
windows), which makes it smaller and faster at the same recall. The
``m = k + max(k, 32)`` candidates the graph returns (search breadth ``ef``)
get exact float64 distances in the full space and are sorted by
``(sqdist, index)``, so every *returned* distance is exact; only membership
can differ from the exact K nearest. The agreement rate with the exact
backends is measured in ``benchmarks/bench_nw.py`` (``--backends hnsw``).
New points are inserted into the graph incrementally (no rebuild). Radius
neighbourhoods are not supported (use an exact backend).

Options map onto FAISS as ``M`` -> ``IndexHNSWFlat(d, M)``,
``ef_construction`` -> ``hnsw.efConstruction``, ``ef`` (alias
``ef_search``) -> ``efSearch`` of each search (at least ``m``) and ``seed``
-> the graph's level generator ``hnsw.rng`` and the PCA basis. FAISS inserts
large batches with several OpenMP threads, so the graph (not the exactness
of the returned distances) can differ slightly between runs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._base import (
    F64,
    I64,
    NeighborBackend,
    candidate_sqdist,
    centred_float32,
)

#: default query-time search breadth ``ef``
DEFAULT_EF = 256


class HNSWBackend(NeighborBackend):
    """FAISS ``IndexHNSWFlat`` backend (approximate).

    Parameters
    ----------
    M : int
        Graph degree (FAISS ``M``; level 0 has ``2 M`` links).
    ef_construction : int
        Build-time search breadth (``efConstruction``).
    ef : int, default 256
        Query-time search breadth (``efSearch``; at least the number of candidates).
    seed : int
        Seed of the graph's level assignment and of the PCA basis.
    project : bool
        Build the graph on the PCA projection (see module docstring).
    ef_search : int, optional
        Alias of ``ef`` (FAISS's name).
    """

    name = "hnsw"
    exact = False
    uses_faiss = True

    def __init__(
        self, M: int = 24, ef_construction: int = 200, ef: int | None = None, seed: int = 0,
        project: bool = True, ef_search: int | None = None, **options: Any,
    ) -> None:
        if ef_search is not None:
            if ef is not None and int(ef) != int(ef_search):
                raise ValueError(f"hnsw: ef={ef} and its alias ef_search={ef_search} differ; give one")
            ef = ef_search
        ef = DEFAULT_EF if ef is None else int(ef)
        super().__init__(M=M, ef_construction=ef_construction, ef=ef, seed=seed, project=project,
                         **options)
        self.M, self.ef_construction, self.ef, self.seed = int(M), int(ef_construction), int(ef), int(seed)
        self.project = bool(project)
        if self.M < 2 or self.ef_construction < 1 or self.ef < 1:
            raise ValueError(f"hnsw needs M >= 2, ef_construction >= 1 and ef >= 1, got M={M}, "
                             f"ef_construction={ef_construction}, ef={ef}")

    def _build(self) -> None:
        import faiss

        from .projected import pca_basis

        X = self._require().data
        if self.project:
            self._centre, self._P = pca_basis(X, seed=self.seed)
        else:
            self._centre, self._P = X.mean(axis=0, dtype=np.float64), None
        dim = X.shape[1] if self._P is None else self._P.shape[1]
        self.n_components_ = int(dim)
        self._index = faiss.IndexHNSWFlat(int(dim), self.M)
        self._index.hnsw.efConstruction = self.ef_construction
        self._index.hnsw.rng = faiss.RandomGenerator(self.seed)  # type: ignore[attr-defined]
        self._append(X)

    def _append(self, rows: np.ndarray) -> None:
        if len(rows):
            self._index.add(centred_float32(rows, self._centre, self._P))

    def _on_add(self, start: int, stop: int) -> None:
        self._append(self._require().data[start:stop])

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        import faiss

        X = self._require().data
        n = X.shape[0]
        m = min(n, k + max(k, 32))
        qs = centred_float32(Q, self._centre, self._P)
        params = faiss.SearchParametersHNSW(efSearch=max(self.ef, m))  # type: ignore[attr-defined]
        _, cand = self._index.search(qs, m, params=params)
        cand = cand.astype(np.int64)
        missing = np.flatnonzero((cand < 0).any(axis=1))  # the graph found fewer than m points
        if missing.size:
            cand[missing] = np.where(cand[missing] < 0, cand[missing, :1], cand[missing])
        d, idx = candidate_sqdist(X, Q, cand, None)
        for q in missing:  # rare: complete those queries exactly
            d_q, i_q = self._exact_topk(Q[q], m)
            d[q], idx[q] = d_q, i_q
        return d[:, :k], idx[:, :k]
