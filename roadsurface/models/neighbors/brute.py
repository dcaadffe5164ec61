"""Exact brute force with BLAS: float32 screening, float64 certified refinement.

For a block of queries the squared distances to every training point are
estimated with one float32 matrix product on *centred* data,
``|x - c|^2 + |z - c|^2 - 2 (x - c).(z - c)``, whose error is bounded by
``delta(z) = 2 gamma (max_i |x_i - c|^2 + |z - c|^2)`` (see
:func:`._base.screening_slack`). The ``m = k + max(k, 16)`` smallest estimates
are candidates; their exact float64 distances are computed and sorted by
``(sqdist, index)``. The result is *certified*: every other point has an
estimate at least the m-th smallest, so its exact distance is at least that
minus ``delta``; when this lower bound does not exceed the k-th exact distance
(practically never) the query is rescanned exactly. The answer is therefore
the exact K nearest, equal to the heap reference's.

Radius queries keep the points with estimate ``< T + delta`` and then test the
exact distance ``< T``.

Queries are processed in blocks so that the ``(block, n)`` distance matrix
stays near ``block_bytes`` (64 MB by default).
"""

from __future__ import annotations

from collections.abc import Iterator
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


class BruteBackend(NeighborBackend):
    """Blocked NumPy/BLAS exact search (see module docstring).

    Parameters
    ----------
    block_bytes : int
        Target size of one block's float32 distance matrix.
    """

    name = "brute"
    exact = True
    uses_blas = True

    def __init__(self, block_bytes: int = 64 * 2**20, **options: Any) -> None:
        super().__init__(block_bytes=block_bytes, **options)
        self.block_bytes = int(block_bytes)
        self.n_fallbacks = 0

    def _build(self) -> None:
        X = self._require().data
        self._centre = X.mean(axis=0, dtype=np.float64) if len(X) else np.zeros(X.shape[1])
        n = X.shape[0]
        self._xs = np.empty((max(n, 16), X.shape[1]), dtype=np.float32)
        self._xx = np.empty(max(n, 16), dtype=np.float64)
        self._n = 0
        self._append(X)

    def _append(self, rows: np.ndarray) -> None:
        m = rows.shape[0]
        need = self._n + m
        if need > self._xs.shape[0]:
            cap = max(need, 2 * self._xs.shape[0])
            xs = np.empty((cap, self._xs.shape[1]), dtype=np.float32)
            xs[: self._n] = self._xs[: self._n]
            xx = np.empty(cap, dtype=np.float64)
            xx[: self._n] = self._xx[: self._n]
            self._xs, self._xx = xs, xx
        c = centred_float32(rows, self._centre)
        self._xs[self._n : need] = c
        self._xx[self._n : need] = np.einsum("ij,ij->i", c, c, dtype=np.float64)
        self._n = need
        self._xx_max = float(self._xx[: self._n].max()) if self._n else 0.0

    def _on_add(self, start: int, stop: int) -> None:
        self._append(self._require().data[start:stop])

    def _screen(self, Qb: F64) -> tuple[np.ndarray, F64]:
        """Float32 distance estimates ``(b, n)`` and their error bounds ``(b,)``."""
        n = self._n
        xs, xx = self._xs[:n], self._xx[:n].astype(np.float32)
        qs = (Qb - self._centre).astype(np.float32)
        qq = np.einsum("ij,ij->i", qs, qs, dtype=np.float64)
        a = qs @ xs.T
        a *= -2.0
        a += xx[None, :]
        a += qq.astype(np.float32)[:, None]
        return a, screening_bound(qq, xs.shape[1], self._xx_max)

    def _blocks(self, nq: int) -> range:
        b = max(1, self.block_bytes // (4 * max(self._n, 1)))
        return range(0, nq, b)

    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        n = self._n
        m = min(n, k + max(k, 16))
        out_d = np.empty((len(Q), k))
        out_i = np.empty((len(Q), k), dtype=np.int64)
        step = self._blocks(len(Q)).step
        for s in self._blocks(len(Q)):
            Qb = Q[s : s + step]
            a, delta = self._screen(Qb)
            if m < n:
                cand = np.argpartition(a, m - 1, axis=1)[:, :m]
                a_m = np.take_along_axis(a, cand, axis=1).max(axis=1).astype(np.float64)
                lower = a_m - delta
            else:
                cand = np.broadcast_to(np.arange(n), (len(Qb), n))
                lower = np.full(len(Qb), np.inf)
            out_d[s : s + step], out_i[s : s + step] = self._refine_certified(Qb, k, cand, lower)
        return out_d, out_i

    def _radius_neighbors(self, Q: F64, threshold: float) -> Neighbourhoods:
        return self._exact_radius(self._radius_candidates(Q, threshold), threshold)

    def _radius_candidates(self, Q: F64, threshold: float) -> Iterator[tuple[F64, I64]]:
        """Per query, the rows whose float32 estimate is below ``threshold`` plus its error bound."""
        step = self._blocks(len(Q)).step
        for s in self._blocks(len(Q)):
            Qb = Q[s : s + step]
            a, delta = self._screen(Qb)
            for j, z in enumerate(Qb):
                yield z, np.flatnonzero(a[j] < threshold + delta[j]).astype(np.int64)
