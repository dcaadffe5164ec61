"""Numba kernels of the ``ivf`` backend (:mod:`.ivf`): pruned exact K-nearest search.

One query at a time (the queries of a batch shared among numba's threads),
the kernel keeps a max-heap of the ``m`` best ``(squared distance, training
index)`` pairs and visits the training points cell by cell, nearest cells
first. A point is skipped as soon as one of three lower bounds on its squared
distance, each reduced by the query's float32 error allowance ``slack``,
exceeds the heap's current maximum ``bound``:

1. the cell bound ``(|q - c| - r_c)^2`` for every point of cell ``c`` with
   centre ``c`` and radius ``r_c`` (triangle inequality);
2. the point bound ``(|q - c| - |x - c|)^2`` (triangle inequality again);
3. the partial distance over the first principal directions, in blocks of
   :data:`BLOCK` (each term is non-negative and the projection is
   orthonormal, so every partial sum is below the full squared distance).

All three are computed in the PCA projection; a projected distance is a lower
bound of the full one (see :mod:`.projected`). A point that survives them gets
its full float64 squared distance and may enter the heap. The heap orders
pairs lexicographically, so among equal distances the earlier training point
wins, as in the reference (:mod:`.heap`).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

#: principal directions summed between two partial-distance tests
BLOCK = 4


@numba.njit(inline="always")
def _greater(da: float, ia: int, db: float, ib: int) -> bool:
    """Lexicographic ``(da, ia) > (db, ib)``."""
    return da > db or (da == db and ia > ib)


@numba.njit(inline="always")
def _heap_replace_root(hd: Any, hi: Any, d: float, i: int) -> None:
    """Replace the maximum of the max-heap ``(hd, hi)`` by ``(d, i)`` and restore the heap."""
    m = hd.shape[0]
    pos = 0
    while True:
        child = 2 * pos + 1
        if child >= m:
            break
        right = child + 1
        if right < m and _greater(hd[right], hi[right], hd[child], hi[child]):
            child = right
        if _greater(hd[child], hi[child], d, i):
            hd[pos] = hd[child]
            hi[pos] = hi[child]
            pos = child
        else:
            break
    hd[pos] = d
    hi[pos] = i


@numba.njit(inline="always")
def _visit(q: int, i: int, row: int, centre_dist: float, point_dist: float, bound: float,
           slack: float, qp: Any, Xp: Any, qfull: Any, Xfull: Any, hd: Any, hi: Any,
           work: Any) -> float:
    """Test training point ``row`` (projected row ``i``) against the heap; return the new bound.

    Counts into ``work[q]`` (see :func:`knn_cells`): a tested point, the
    projected terms summed, and a full distance when it gets one.
    """
    work[q, 1] += 1
    gap = centre_dist - point_dist
    if gap * gap - slack > bound:
        return bound
    p = Xp.shape[1]
    s = 0.0
    j = 0
    while j < p:
        stop = min(j + BLOCK, p)
        for jj in range(j, stop):
            t = np.float64(qp[q, jj]) - np.float64(Xp[i, jj])
            s += t * t
        if s - slack > bound:
            work[q, 2] += stop
            return bound
        j = stop
    work[q, 2] += p
    work[q, 0] += 1
    e = 0.0
    for jj in range(Xfull.shape[1]):
        t = np.float64(Xfull[row, jj]) - qfull[q, jj]
        e += t * t
    if _greater(hd[0], hi[0], e, row):
        _heap_replace_root(hd, hi, e, row)
    return float(hd[0])


@numba.njit(cache=True, nogil=True, parallel=True)
def knn_cells(qp: Any, qfull: Any, slack: Any, Xp: Any, Xfull: Any, rows: Any, offsets: Any,
              centres: Any, radius: Any, point_dist: Any, cell_of_row: Any, n_clustered: int,
              n_first: int, skip: Any, out_d: Any, out_i: Any, work: Any) -> None:
    """The ``m = out_d.shape[1]`` nearest training rows of every query, sorted by (distance, row).

    Parameters (all C-contiguous)
    ------------------------------
    qp : (nq, p) float32, projected centred queries; qfull : (nq, d) float64 queries
    slack : (nq,) float64, float32 error allowance of each query's projected distances
    Xp : (n, p) float32, projected training points, grouped by cell for the
        first ``n_clustered`` positions (cell ``c`` at ``offsets[c]:offsets[c+1]``),
        then the points added since (the tail, any cell)
    Xfull : (n_rows, d) training points in their original order; rows : (n,) int64,
        the original row of each position
    centres : (C, p) float32; radius : (C,) float64, largest ``|x - c|`` of the
        clustered points of each cell
    point_dist : (n,) float64, ``|x - c|`` to the point's own centre
    cell_of_row : (n_rows,) int64, the cell of each original row (used for the tail)
    n_first : number of nearest cells visited first (they set a tight bound early)
    skip : (nq, 2) int64, original rows ``skip[q, 0] <= row < skip[q, 1]`` are left out
        of query ``q``'s search (a held-out block; ``[0, 0]``: none). Used by
        ``IVFBackend.predicted_cost`` to query training rows as if unseen.
    out_d, out_i : (nq, m) results, exact float64 squared distances and rows
    work : (nq, 3) int64, zeros; per query the kernel adds up its work: ``[:, 0]`` full
        distances computed, ``[:, 1]`` points tested against the bounds (the points
        of the cells that were not skipped, and the tail), ``[:, 2]`` projected
        coordinate terms summed (partial distances and the ``C * p`` of the
        centre distances). ``IVFBackend.work_cost`` converts them to a cost.
    """
    # One loop body for every query, shared among numba's threads. (Keep it in
    # one function: measured 3.5x slower when the body was a separate jitted
    # function, and 7x slower compiled without parallel=True.)
    for q in numba.prange(qp.shape[0]):
        sl = slack[q]
        n_cells, p = centres.shape
        m = out_d.shape[1]
        n = Xp.shape[0]
        cdist = np.empty(n_cells)
        for c in range(n_cells):
            s = 0.0
            for j in range(p):
                t = np.float64(qp[q, j]) - np.float64(centres[c, j])
                s += t * t
            cdist[c] = np.sqrt(s)
        work[q, 2] += n_cells * p
        # the n_first nearest cells, by insertion into a short sorted list
        nf = min(n_first, n_cells)
        first = np.full(nf, -1, dtype=np.int64)
        first_d = np.full(nf, np.inf)
        for c in range(n_cells):
            if cdist[c] < first_d[nf - 1]:
                pos = nf - 1
                while pos > 0 and first_d[pos - 1] > cdist[c]:
                    first_d[pos] = first_d[pos - 1]
                    first[pos] = first[pos - 1]
                    pos -= 1
                first_d[pos] = cdist[c]
                first[pos] = c
        is_first = np.zeros(n_cells, dtype=np.bool_)
        for r in range(nf):
            is_first[first[r]] = True
        hd = np.full(m, np.inf)
        hi = np.full(m, np.int64(Xfull.shape[0]), dtype=np.int64)
        bound = np.inf
        lo, hi_row = skip[q, 0], skip[q, 1]
        for r in range(nf + n_cells):
            if r < nf:
                c = first[r]
            else:
                c = r - nf
                if is_first[c]:
                    continue
            gap = cdist[c] - radius[c]
            if gap > 0.0 and gap * gap - sl > bound:
                continue
            for i in range(offsets[c], offsets[c + 1]):
                row = rows[i]
                if lo <= row < hi_row:
                    continue
                bound = _visit(q, i, row, cdist[c], point_dist[i], bound, sl, qp, Xp, qfull,
                               Xfull, hd, hi, work)
        for i in range(n_clustered, n):
            row = rows[i]
            if lo <= row < hi_row:
                continue
            bound = _visit(q, i, row, cdist[cell_of_row[row]], point_dist[i], bound, sl, qp, Xp,
                           qfull, Xfull, hd, hi, work)
        # heap -> sorted by (distance, row): m is small, insertion sort
        for a in range(1, m):
            da, ia = hd[a], hi[a]
            b = a - 1
            while b >= 0 and _greater(hd[b], hi[b], da, ia):
                hd[b + 1] = hd[b]
                hi[b + 1] = hi[b]
                b -= 1
            hd[b + 1] = da
            hi[b + 1] = ia
        for a in range(m):
            out_d[q, a] = hd[a]
            out_i[q, a] = hi[a]


@numba.njit(cache=True)
def centre_distances(Xp: Any, centres: Any, cell_of: Any) -> Any:
    """``|x - c|`` (float64) of every projected point to the centre of its cell."""
    n, p = Xp.shape
    out = np.empty(n)
    for i in range(n):
        c = cell_of[i]
        s = 0.0
        for j in range(p):
            t = np.float64(Xp[i, j]) - np.float64(centres[c, j])
            s += t * t
        out[i] = np.sqrt(s)
    return out


@numba.njit(cache=True, nogil=True, parallel=True)
def project_queries(Q: Any, centre: Any, P: Any) -> Any:
    """``float32((Q - centre) @ P)`` and the float64 squared norms of the projections.

    Computed here rather than by BLAS: a BLAS call leaves its threads spinning
    for a while, and they slowed the kernel that follows by up to 2x on two
    cores (measured with ``benchmarks/bench_nw.py``).
    """
    nq, d = Q.shape
    p = P.shape[1]
    out = np.empty((nq, p), dtype=np.float32)
    norms = np.empty(nq)
    for q in numba.prange(nq):
        acc = np.zeros(p)
        for j in range(d):
            c = Q[q, j] - centre[j]
            for k in range(p):
                acc[k] += c * P[j, k]
        s = 0.0
        for k in range(p):
            v = np.float32(acc[k])
            out[q, k] = v
            s += np.float64(v) * np.float64(v)
        norms[q] = s
    return out, norms
