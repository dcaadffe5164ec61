"""Exact search with scikit-learn's neighbour structures (ball tree, k-d tree, brute).

``sklearn.neighbors.NearestNeighbors`` finds ``m = k + max(k, 16)`` candidates
in float64; their distances are recomputed exactly and sorted by
``(sqdist, index)`` (the heap's tie rule). The candidates are certified as in
:mod:`.brute`: every other point is at least as far as the m-th candidate
(up to a 1e-9 relative allowance for scikit-learn's own arithmetic), and a
query whose k-th exact distance reaches that bound is rescanned exactly.

Trees do not grow; after :meth:`add` the structure is rebuilt lazily at the
next query.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._base import F64, I64, NeighborBackend, Neighbourhoods

_REL = 1e-9


class SklearnBackend(NeighborBackend):
    """scikit-learn ``NearestNeighbors`` backend.

    Parameters
    ----------
    algorithm : {"ball_tree", "kd_tree", "brute", "auto"}
        scikit-learn's search structure.
    leaf_size : int
        Tree leaf size.
    """

    name = "sklearn"
    exact = True

    def __init__(self, algorithm: str = "ball_tree", leaf_size: int = 40, **options: Any) -> None:
        super().__init__(algorithm=algorithm, leaf_size=leaf_size, **options)
        self.algorithm = algorithm
        self.leaf_size = int(leaf_size)
        self._nn: Any = None
        self.n_fallbacks = 0

    def _build(self) -> None:
        from sklearn.neighbors import NearestNeighbors

        X = np.asarray(self._require().data, dtype=np.float64)
        self._nn = NearestNeighbors(algorithm=self.algorithm, leaf_size=self.leaf_size).fit(X)
        self._built_n = X.shape[0]

    def _on_add(self, start: int, stop: int) -> None:
        self._nn = None  # rebuilt at the next query

    def _ensure(self) -> Any:
        if self._nn is None or self._built_n != self._require().n:
            self._build()
        return self._nn

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        nn = self._ensure()
        n = self._require().n
        m = min(n, k + max(k, 16))
        dist, cand = nn.kneighbors(Q, n_neighbors=m)
        if m < n:
            lower = (dist[:, -1] ** 2) * (1.0 - _REL) - 1e-300
        else:
            lower = np.full(len(Q), np.inf)
        return self._refine_certified(Q, k, cand.astype(np.int64), lower)

    def _radius_neighbors(self, Q: F64, threshold: float) -> Neighbourhoods:
        nn = self._ensure()
        r = np.sqrt(threshold) * (1.0 + _REL)
        _, cands = nn.radius_neighbors(Q, radius=r)
        return self._exact_radius(
            zip(Q, (np.asarray(c, dtype=np.int64) for c in cands), strict=True), threshold
        )
