"""Exact search with FAISS's flat (brute-force) L2 index, certified in float64.

FAISS scans the training set with SIMD float32 arithmetic on centred data and
returns the ``m = k + max(k, 16)`` smallest estimates. As in :mod:`.brute`
the candidates' exact distances are recomputed, sorted by ``(sqdist, index)``
and certified against the float32 error bound; a query that fails the
certificate is rescanned exactly. Radius queries use FAISS's range search
with the threshold widened by the error bound, then the exact test.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._base import (
    F64,
    I64,
    NeighborBackend,
    Neighbourhoods,
    centred_float32,
    screening_bound,
)


class FaissBackend(NeighborBackend):
    """FAISS ``IndexFlatL2`` backend (exact after certification)."""

    name = "faiss"
    exact = True
    uses_faiss = True
    uses_blas = True
    blas_single_always = True

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self.n_fallbacks = 0

    def _build(self) -> None:
        import faiss

        X = self._require().data
        self._centre = X.mean(axis=0, dtype=np.float64) if len(X) else np.zeros(X.shape[1])
        self._index = faiss.IndexFlatL2(int(X.shape[1]))
        self._xx_max = 0.0
        self._append(X)

    def _append(self, rows: np.ndarray) -> None:
        c = centred_float32(rows, self._centre)
        if len(c):
            self._index.add(c)
            xx = np.einsum("ij,ij->i", c, c, dtype=np.float64)
            self._xx_max = max(self._xx_max, float(xx.max()))

    def _on_add(self, start: int, stop: int) -> None:
        self._append(self._require().data[start:stop])

    def _prep(self, Q: F64) -> tuple[np.ndarray, F64]:
        qs = centred_float32(Q, self._centre)
        qq = np.einsum("ij,ij->i", qs, qs, dtype=np.float64)
        return qs, screening_bound(qq, qs.shape[1], self._xx_max)

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        n = self._require().n
        m = min(n, k + max(k, 16))
        qs, delta = self._prep(Q)
        a, cand = self._index.search(qs, m)
        lower = a[:, -1].astype(np.float64) - delta if m < n else np.full(len(Q), np.inf)
        return self._refine_certified(Q, k, cand.astype(np.int64), lower)

    def _radius_neighbors(self, Q: F64, threshold: float) -> Neighbourhoods:
        qs, delta = self._prep(Q)
        lims, _, labels = self._index.range_search(qs, float(threshold + delta.max()))
        cands = (labels[lims[j] : lims[j + 1]].astype(np.int64) for j in range(len(Q)))
        return self._exact_radius(zip(Q, cands, strict=True), threshold)
