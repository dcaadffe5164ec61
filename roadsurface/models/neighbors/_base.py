"""Shared pieces of the neighbour-search backends: the training store, results, exact distances.

Every backend answers the same three questions about a growing set of training
points ``X`` (rows of a :class:`TrainingStore`):

* :meth:`NeighborBackend.kneighbors` - the ``k`` nearest points by squared
  Euclidean distance (Algorithm 4 of the thesis);
* :meth:`NeighborBackend.radius_neighbors` - every point whose squared distance
  is below a threshold ``T`` (Algorithm 3);
* :meth:`NeighborBackend.all_sqdist` - the squared distance to every point
  (eq. 4.9 with all points as the neighbourhood).

Distances that a backend returns are always *exact*: recomputed in float64 as
``sum_j (x_j - z_j)^2`` by :func:`exact_sqdist` (the formula of Algorithms 3
and 4), whatever approximate arithmetic (float32 BLAS, FAISS, a tree, a graph)
found the candidates.

Order and ties
--------------
Neighbours are sorted by ``(squared distance, training index)``: among points
at exactly the same squared distance the one added earlier comes first, and a
K-neighbourhood keeps the earlier one. This is what the literal max-heap of
Algorithm 4 does when a new point replaces the heap's maximum only if it is
*strictly* closer (:mod:`.heap`). Points whose distances differ only by
floating-point rounding of different summation orders (about 1e-16 relative)
are not ties; the exact backends use the same summation, so they agree with the
heap reference bit for bit whenever the screening finds the same candidates.
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

# Float32 round-off allowance used by screening backends: a float32 estimate
# ``a`` of the squared distance ``d`` between centred points satisfies
# ``|a - d| <= gamma * (|x|^2 + |z|^2)`` with ``gamma = (dim + 8) * eps32``
# (a standard worst-case bound for a dot product of length ``dim`` plus the
# rounding of the inputs to float32). It is pessimistic by design: screening
# with it can only add candidates, never lose a true neighbour.
EPS32 = float(np.finfo(np.float32).eps)


#: Query batches up to this size run single-threaded (BLAS and FAISS/OpenMP):
#: one query is too little work to share, and on a busy machine thread
#: hand-offs cost more than the whole scan.
SMALL_BATCH = 8


@lru_cache(maxsize=1)
def _blas_controller() -> Any:
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@contextlib.contextmanager
def single_threaded(blas: bool, faiss_omp: bool) -> Iterator[None]:
    """Run the block with one BLAS thread and/or one FAISS OpenMP thread."""
    with contextlib.ExitStack() as stack:
        if blas:
            stack.enter_context(_blas_controller().limit(limits=1, user_api="blas"))
        if faiss_omp:
            import faiss

            prev = faiss.omp_get_max_threads()
            faiss.omp_set_num_threads(1)
            stack.callback(faiss.omp_set_num_threads, prev)
        yield


def screening_slack(dim: int) -> float:
    """Relative worst-case float32 error ``gamma`` of a screened squared distance."""
    return (dim + 8) * EPS32


def screening_bound(qq: F64, dim: int, xx_max: float, factor: float = 2.0) -> F64:
    """Error bound ``delta`` of float32-screened squared distances of queries with ``|z - c|^2 = qq``.

    ``factor * gamma * (max_i |x_i - c|^2 + |z - c|^2)`` (plus a tiny floor),
    with ``gamma`` from :func:`screening_slack` for ``dim`` features and
    ``xx_max`` the largest centred training norm ``max_i |x_i - c|^2``.
    """
    return factor * screening_slack(dim) * (xx_max + qq) + 1e-30


def centred_float32(rows: npt.NDArray[Any], centre: F64, P: F64 | None = None,
                    block: int = 65536) -> npt.NDArray[np.float32]:
    """``(rows - centre) [@ P]`` as float32, computed in float64 blocks (bounded memory)."""
    n = rows.shape[0]
    width = rows.shape[1] if P is None else P.shape[1]
    out = np.empty((n, width), dtype=np.float32)
    for s in range(0, n, block):
        c = np.asarray(rows[s : s + block], dtype=np.float64) - centre
        out[s : s + block] = c if P is None else c @ P
    return out


def exact_sqdist(rows: npt.NDArray[Any], z: F64) -> F64:
    """Exact squared Euclidean distances ``sum_j (x_j - z_j)^2`` in float64.

    ``rows`` is ``(m, d)`` (any float dtype, converted to float64), ``z`` is
    ``(d,)``. Every backend (and the heap reference, one row at a time) uses
    this function, so their distances agree to the last bit.
    """
    return rowwise_sqnorm(np.asarray(rows, dtype=np.float64) - z)


def rowwise_sqnorm(diff: F64) -> F64:
    """``sum_j diff[i, j]^2`` for each row of a float64 ``(m, d)`` array."""
    return np.einsum("ij,ij->i", diff, diff)


def candidate_sqdist(X: npt.NDArray[Any], Q: F64, cand: npt.NDArray[np.integer[Any]],
                     k: int | None = None) -> tuple[F64, I64]:
    """Exact squared distances of each query's candidate rows, sorted by ``(sqdist, index)``.

    ``cand`` is ``(nq, m)`` rows of ``X`` per query of ``Q``; the result is the
    first ``k`` (all if None) of each row, as :func:`exact_sqdist` computes them.
    """
    nq, m = cand.shape
    rows: I64 = cand.astype(np.int64, copy=False)
    diff = X[rows.ravel()].astype(np.float64).reshape(nq, m, -1) - Q[:, None, :]
    d = rowwise_sqnorm(diff.reshape(nq * m, -1)).reshape(nq, m)
    d, idx = sort_pairs(d, rows)
    return (d, idx) if k is None else (d[:, :k], idx[:, :k])


@dataclass
class Neighbourhoods:
    """Ragged neighbour lists in compressed-row form.

    Query ``q`` has neighbours ``indices[indptr[q]:indptr[q + 1]]`` (training
    row numbers) at squared distances ``sqdist[...]``, sorted by
    ``(sqdist, index)``.
    """

    indptr: I64
    indices: I64
    sqdist: F64

    @property
    def n_queries(self) -> int:
        """Number of queries."""
        return int(self.indptr.size - 1)

    def counts(self) -> I64:
        """Neighbours per query."""
        return np.diff(self.indptr)

    def query_of(self) -> I64:
        """For every neighbour entry, the query it belongs to."""
        return np.repeat(np.arange(self.n_queries, dtype=np.int64), self.counts())

    @classmethod
    def from_dense(cls, sqdist: F64, indices: I64) -> Neighbourhoods:
        """From ``(n_queries, k)`` arrays (every query has ``k`` neighbours)."""
        nq, k = indices.shape
        return cls(
            indptr=np.arange(0, nq * k + 1, k, dtype=np.int64) if k else np.zeros(nq + 1, np.int64),
            indices=np.ascontiguousarray(indices, dtype=np.int64).ravel(),
            sqdist=np.ascontiguousarray(sqdist, dtype=np.float64).ravel(),
        )

    @classmethod
    def from_lists(cls, dists: list[F64], idxs: list[I64]) -> Neighbourhoods:
        """From one pair of arrays per query."""
        counts = np.array([len(i) for i in idxs], dtype=np.int64)
        indptr = np.zeros(len(idxs) + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        return cls(
            indptr=indptr,
            indices=np.concatenate(idxs).astype(np.int64) if idxs else np.zeros(0, np.int64),
            sqdist=np.concatenate(dists).astype(np.float64) if dists else np.zeros(0),
        )

    @classmethod
    def concat(cls, parts: list[Neighbourhoods]) -> Neighbourhoods:
        """Stack the queries of several blocks."""
        if not parts:
            return cls(np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0))
        indptr = [np.zeros(1, np.int64)]
        offset = 0
        for p in parts:
            indptr.append(p.indptr[1:] + offset)
            offset += int(p.indptr[-1])
        return cls(
            indptr=np.concatenate(indptr),
            indices=np.concatenate([p.indices for p in parts]),
            sqdist=np.concatenate([p.sqdist for p in parts]),
        )

    def dense(self) -> tuple[F64, I64]:
        """``(sqdist, indices)`` as ``(n_queries, k)`` arrays; all counts must be equal."""
        counts = self.counts()
        k = int(counts[0]) if counts.size else 0
        if np.any(counts != k):
            raise ValueError("neighbourhoods have different sizes; use the ragged form")
        return self.sqdist.reshape(-1, k), self.indices.reshape(-1, k)


def sort_pairs(sqdist: F64, idx: I64) -> tuple[F64, I64]:
    """Sort each row of ``(m, c)`` arrays by ``(sqdist, index)``."""
    order = np.lexsort((idx, sqdist), axis=-1) if sqdist.ndim == 1 else None
    if order is not None:
        return sqdist[order], idx[order]
    # Row-wise lexsort: sort by index first, then a stable sort by distance.
    o1 = np.argsort(idx, axis=1, kind="stable")
    d1 = np.take_along_axis(sqdist, o1, axis=1)
    i1 = np.take_along_axis(idx, o1, axis=1)
    o2 = np.argsort(d1, axis=1, kind="stable")
    return np.take_along_axis(d1, o2, axis=1), np.take_along_axis(i1, o2, axis=1)


class TrainingStore:
    """A growable array of training points (rows), amortised O(1) append.

    ``data`` is a view of the filled rows. Points keep the dtype they were
    given (float32 or float64); distances are always accumulated in float64.
    """

    def __init__(self, X: npt.NDArray[np.floating[Any]]) -> None:
        X = np.ascontiguousarray(X)
        self._buf = X.copy()
        self._n = X.shape[0]

    @property
    def data(self) -> npt.NDArray[np.floating[Any]]:
        """The ``(n, d)`` filled rows."""
        return self._buf[: self._n]

    @property
    def n(self) -> int:
        """Number of rows."""
        return self._n

    @property
    def dim(self) -> int:
        """Row length."""
        return int(self._buf.shape[1])

    @property
    def dtype(self) -> np.dtype[Any]:
        """Element type of the stored rows."""
        return self._buf.dtype

    def append(self, X: npt.NDArray[np.floating[Any]]) -> tuple[int, int]:
        """Append rows; return the ``(start, stop)`` row numbers they got."""
        m = X.shape[0]
        need = self._n + m
        if need > self._buf.shape[0]:
            cap = max(need, 2 * self._buf.shape[0], 16)
            new = np.empty((cap, self.dim), dtype=self._buf.dtype)
            new[: self._n] = self._buf[: self._n]
            self._buf = new
        self._buf[self._n : need] = X
        start, self._n = self._n, need
        return start, need


class NeighborBackend(ABC):
    """Nearest-neighbour search over a :class:`TrainingStore`.

    Subclasses implement :meth:`_build`, :meth:`_kneighbors` and optionally
    :meth:`_radius_neighbors`, :meth:`_on_add`. Results follow the order and
    tie rule of the module docstring.
    """

    #: registered name (``backend=`` value)
    name: str = ""
    #: True when results are the exact K nearest (False: approximate index)
    exact: bool = True
    #: what to limit to one thread for small query batches (:data:`SMALL_BATCH`)
    uses_blas: bool = False
    uses_faiss: bool = False
    #: limit BLAS to one thread for every batch (FAISS nests its bundled BLAS
    #: inside its own OpenMP loop; two levels of threads on two cores thrash)
    blas_single_always: bool = False
    #: how ``backend="auto"`` chose this backend: ``{"name", "reason",
    #: "ivf_cost"}`` (set by :func:`roadsurface.models.neighbors.build_backend`;
    #: None for a backend asked for by name)
    auto_choice: dict[str, Any] | None = None

    def __init__(self, **options: Any) -> None:
        self.options = dict(options)
        self.store: TrainingStore | None = None

    # -- life cycle -----------------------------------------------------
    def build(self, store: TrainingStore) -> NeighborBackend:
        """Index the rows of ``store``."""
        self.store = store
        self._build()
        return self

    def on_add(self, start: int, stop: int) -> None:
        """Rows ``start:stop`` were appended to the store; make them searchable."""
        self._on_add(start, stop)

    def _on_add(self, start: int, stop: int) -> None:
        self._build()

    @abstractmethod
    def _build(self) -> None: ...

    def _require(self) -> TrainingStore:
        if self.store is None:
            raise RuntimeError(f"{type(self).__name__}: build() has not been called")
        return self.store

    # -- queries ---------------------------------------------------------
    def kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]:
        """The ``k`` nearest rows of each query: ``(sqdist, indices)``, ``(nq, k)``."""
        store = self._require()
        if not 1 <= k <= store.n:
            raise ValueError(f"k={k} must be between 1 and the {store.n} training points")
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        with self._threads(len(Q)):
            return self._kneighbors(Q, k)

    def _threads(self, nq: int) -> contextlib.AbstractContextManager[None]:
        small = nq <= SMALL_BATCH
        blas = self.uses_blas and (small or self.blas_single_always)
        omp = self.uses_faiss and small
        if blas or omp:
            return single_threaded(blas, omp)
        return contextlib.nullcontext()

    def radius_neighbors(self, Q: F64, threshold: float) -> Neighbourhoods:
        """Rows whose squared distance is strictly below ``threshold`` (Algorithm 3)."""
        self._require()
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        with self._threads(len(Q)):
            return self._radius_neighbors(Q, float(threshold))

    def all_sqdist(self, Q: F64) -> F64:
        """Exact squared distances from each query to every row, ``(nq, n)``."""
        store = self._require()
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        X = store.data
        return np.stack([exact_sqdist(X, q) for q in Q]) if len(Q) else np.zeros((0, store.n))

    @abstractmethod
    def _kneighbors(self, Q: F64, k: int) -> tuple[F64, I64]: ...

    def _radius_neighbors(self, Q: F64, threshold: float) -> Neighbourhoods:
        raise ValueError(f"backend {self.name!r} does not support a radius neighbourhood")

    # -- helpers for screening backends -----------------------------------
    def _exact_within(self, z: F64, cand: I64, threshold: float) -> tuple[F64, I64]:
        """Of the candidate rows ``cand``, those with exact squared distance to ``z`` below ``threshold``.

        Returns their ``(sqdist, indices)`` sorted by ``(sqdist, index)``.
        """
        d = exact_sqdist(self._require().data[cand], z)
        keep = d < threshold
        d, cand = d[keep], cand[keep]
        order = np.lexsort((cand, d))
        return d[order], cand[order]

    def _exact_radius(self, candidates: Iterable[tuple[F64, I64]], threshold: float) -> Neighbourhoods:
        """Radius neighbourhoods from ``(query, candidate rows)`` pairs, one per query, in order.

        Every candidate list must hold all rows that can lie within the
        threshold (a screening superset); the exact test is
        :meth:`_exact_within`.
        """
        dists: list[F64] = []
        idxs: list[I64] = []
        for z, cand in candidates:
            d, i = self._exact_within(z, cand, threshold)
            dists.append(d)
            idxs.append(i)
        return Neighbourhoods.from_lists(dists, idxs)

    def _exact_topk(self, q: F64, k: int, cand: I64 | None = None) -> tuple[F64, I64]:
        """Exact top ``k`` of query ``q`` among ``cand`` (all rows if None)."""
        X = self._require().data
        idx = np.arange(X.shape[0], dtype=np.int64) if cand is None else cand.astype(np.int64)
        d = exact_sqdist(X[idx], q)
        order = np.lexsort((idx, d))[:k]
        return d[order], idx[order]

    def _refine_certified(
        self, Q: F64, k: int, cand: I64, lower_bound: F64
    ) -> tuple[F64, I64]:
        """Exact ``k`` nearest from screened candidates, with a certificate.

        ``cand`` is ``(nq, m)`` candidate rows per query and ``lower_bound[q]``
        a lower bound on the exact squared distance of every row *not* among
        the candidates. Where the bound does not exceed the k-th exact
        distance the candidates might miss a neighbour, and that query falls
        back to an exact scan of all rows.
        """
        X = self._require().data
        m = cand.shape[1]
        d, idx = candidate_sqdist(X, Q, cand, k)
        bad = np.flatnonzero(~(lower_bound > d[:, -1]))
        if m < X.shape[0]:
            for q in bad:
                d[q], idx[q] = self._exact_topk(Q[q], k)
        self.n_fallbacks = getattr(self, "n_fallbacks", 0) + (len(bad) if m < X.shape[0] else 0)
        return d, idx
