"""The reference backend: literal Algorithms 3 and 4 of the thesis, one point at a time.

Algorithm 4 (Sec. 5.3) keeps a bounded max-heap of the ``K`` closest points
seen so far: while the heap holds fewer than ``K`` points every point is
pushed; afterwards a point replaces the heap's maximum only if its squared
distance is *strictly* smaller. Python's :mod:`heapq` is a min-heap, so the
heap stores ``(-sqdist, -index)``: its top is the farthest point and, among
points equally far, the latest added - the one Algorithm 4 pops first. The
result is therefore the K nearest by ``(sqdist, index)``: ties in distance keep
the earlier training point (see :mod:`._base`).

Algorithm 3 (Sec. 4.3) appends every point whose squared distance is strictly
below the threshold ``T``.

This backend is deliberately slow (a Python loop over the training set, like
the thesis's 0.218 s per query); the fast backends are tested against it.
"""

from __future__ import annotations

import heapq

import numpy as np

from ._base import F64, I64, NeighborBackend, Neighbourhoods, exact_sqdist


class HeapBackend(NeighborBackend):
    """Literal max-heap K nearest (Algorithm 4) and threshold scan (Algorithm 3)."""

    name = "heap"
    exact = True

    def _build(self) -> None:
        pass

    def _on_add(self, start: int, stop: int) -> None:
        pass

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        X = self._require().data
        out_d = np.empty((len(Q), k))
        out_i = np.empty((len(Q), k), dtype=np.int64)
        for q, z in enumerate(Q):
            heap: list[tuple[float, int]] = []  # (-distance, -index): a max-heap
            for i in range(X.shape[0]):
                distance = float(exact_sqdist(X[i : i + 1], z)[0])
                if len(heap) < k:
                    heapq.heappush(heap, (-distance, -i))
                elif distance < -heap[0][0]:
                    heapq.heapreplace(heap, (-distance, -i))  # pop the largest, push the new
            pairs = sorted((-nd, -ni) for nd, ni in heap)
            out_d[q] = [p[0] for p in pairs]
            out_i[q] = [p[1] for p in pairs]
        return out_d, out_i

    def _radius_neighbors(self, Q: F64, threshold: float) -> Neighbourhoods:
        X = self._require().data
        dists: list[F64] = []
        idxs: list[I64] = []
        for z in Q:
            closest_points: list[tuple[float, int]] = []
            for i in range(X.shape[0]):
                distance = float(exact_sqdist(X[i : i + 1], z)[0])
                if distance < threshold:
                    closest_points.append((distance, i))
            closest_points.sort()
            dists.append(np.array([p[0] for p in closest_points], dtype=np.float64))
            idxs.append(np.array([p[1] for p in closest_points], dtype=np.int64))
        return Neighbourhoods.from_lists(dists, idxs)

    def all_sqdist(self, Q: F64) -> F64:
        """Squared distance to every point, computed one point at a time."""
        X = self._require().data
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        out = np.empty((len(Q), X.shape[0]))
        for q, z in enumerate(Q):
            for i in range(X.shape[0]):
                out[q, i] = exact_sqdist(X[i : i + 1], z)[0]
        return out
