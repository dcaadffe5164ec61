"""Nearest-neighbour search backends for the K-NN and Nadaraya-Watson estimators.

=========  =====  =====================================================
backend    exact  how
=========  =====  =====================================================
heap       yes    literal Algorithms 3/4 (Python loop, max-heap): the reference
brute      yes    blocked float32 BLAS screening + certified float64 refinement
faiss      yes    FAISS flat L2 scan + the same certified refinement
pca        yes    FAISS scan of a PCA projection (a lower bound) + certified refinement
ivf        yes    k-means cells of the PCA projection, pruned by lower bounds (numba kernel)
sklearn    yes    scikit-learn ball tree / k-d tree + certified refinement
hnsw       no     FAISS HNSW graph (IndexHNSWFlat); exact distances of the returned candidates
=========  =====  =====================================================

All backends return neighbours sorted by ``(squared distance, training
index)`` with exact float64 distances; an exact backend returns the same
neighbours as the heap (ties: the earlier training point wins, see
:mod:`._base`). ``backend="auto"`` resolves with :func:`build_backend`: the
size rule of :func:`choose_backend`, then a check that the ``ivf`` index
prunes on the data (``benchmarks/bench_nw.py --auto``, docs/nw.md).

The estimators built on these backends live beside them:
:mod:`.knn` (Algorithm 2) and :mod:`.nadaraya_watson` (eq. 4.9, Sec. 5.3),
sharing :mod:`._estimator`. They are not imported here (``from
roadsurface.models.neighbors.knn import KNNClassifier``, or lazily from
:mod:`roadsurface.models`), so importing a backend loads no estimator.
"""

from __future__ import annotations

from typing import Any

from ._base import (
    NeighborBackend,
    Neighbourhoods,
    TrainingStore,
    exact_sqdist,
    screening_slack,
    sort_pairs,
)
from .brute import BruteBackend
from .faiss_backend import FaissBackend
from .heap import HeapBackend
from .hnsw_backend import HNSWBackend
from .ivf import IVFBackend
from .projected import ProjectedBackend
from .tree import SklearnBackend

BACKENDS: dict[str, type[NeighborBackend]] = {
    b.name: b
    for b in (
        HeapBackend, BruteBackend, FaissBackend, ProjectedBackend, IVFBackend, SklearnBackend,
        HNSWBackend,
    )
}
BACKEND_NAMES: tuple[str, ...] = ("auto", *BACKENDS)


#: ``auto``: brute force below this many stored values ``n_train * dim``
AUTO_MIN_VALUES = 200_000
#: ``auto``: above the size, ``ivf`` is kept only if its predicted cost per
#: query is at most this fraction of brute force's (else brute force)
AUTO_MAX_COST = 0.8
#: ``auto``: the K of the pruning check when the estimator has no ``n_neighbors``
AUTO_CHECK_K = 10


def choose_backend(n_train: int, dim: int, n_queries: int | None = None) -> str:
    """The size rule of ``backend="auto"``, before looking at the data.

    Below ``n_train * dim = 200_000`` stored values (:data:`AUTO_MIN_VALUES`)
    the NumPy brute force has the least overhead (and needs no compiled
    kernel): ``"brute"``. Above it the pruned k-means cell search
    (``"ivf"``) is the candidate - on windows of road signals the fastest
    exact backend (docs/nw.md) - but only a candidate: on data without
    structure its lower bounds skip almost nothing and it is about 20x slower
    than brute force, so :func:`build_backend` builds it, predicts its cost
    and falls back to ``"brute"`` when it does not prune. All exact backends
    return the same neighbours, so the choice changes speed only.
    """
    if n_train * dim < AUTO_MIN_VALUES:
        return "brute"
    return "ivf"


def check_backend_name(name: Any) -> str:
    """``name`` if it is a backend name or ``"auto"``, else a ``ValueError`` listing them."""
    if name not in BACKEND_NAMES:
        raise ValueError(f"unknown backend {name!r}; expected one of {', '.join(BACKEND_NAMES)}")
    return str(name)


def make_backend(name: str, n_train: int, dim: int, **options: Any) -> NeighborBackend:
    """Instantiate backend ``name``, not yet built.

    ``"auto"`` here is the size rule alone (:func:`choose_backend`, no data
    to check); estimators resolve it with :func:`build_backend`, which also
    checks that ``ivf`` prunes.
    """
    if check_backend_name(name) == "auto":
        name = choose_backend(n_train, dim)
    return BACKENDS[name](**options)


def _saved_choice(choice: Any) -> dict[str, Any] | None:
    """A previous ``auto_choice`` if it names an exact backend, else None (measure again)."""
    if not isinstance(choice, dict):
        return None
    name = choice.get("name")
    if name not in BACKENDS or name == "heap" or not BACKENDS[name].exact:
        return None
    cost = choice.get("ivf_cost")
    return {"name": str(name), "reason": str(choice.get("reason", "")),
            "ivf_cost": float(cost) if isinstance(cost, (int, float)) else None}


def build_backend(name: str, store: TrainingStore, n_neighbors: int | None = None,
                  choice: dict[str, Any] | None = None, **options: Any) -> NeighborBackend:
    """Backend ``name`` built on ``store``; ``"auto"`` resolved with the data.

    ``"auto"``:

    1. below :data:`AUTO_MIN_VALUES` stored values, ``"brute"``;
    2. above it, ``"ivf"`` is built and :meth:`.IVFBackend.predicted_cost`
       counts its work on 8 to 32 training rows searched as unseen
       queries (their own block of rows held out), with ``K = n_neighbors``
       (:data:`AUTO_CHECK_K` if None), in units of one brute-force query;
    3. if that cost exceeds :data:`AUTO_MAX_COST` the index does not prune
       enough to beat brute force and ``"brute"`` is built instead.

    The check is deterministic (work counts, no timing) and cheap: 0.15-0.25 s
    at 36,000 x 150 on random data, 0.01-0.05 s on road windows, after the
    k-means fit of ``ivf`` (2-7 s on random data, which the fall-back discards). ``choice`` is a previous result
    (the ``auto_choice`` of a saved model): its backend is built without
    measuring again. The returned backend's ``auto_choice`` is
    ``{"name", "reason", "ivf_cost"}`` (None for a named backend); ``options``
    go to whichever backend is built.
    """
    if check_backend_name(name) != "auto":
        return BACKENDS[name](**options).build(store)
    saved = _saved_choice(choice)
    if saved is not None:
        backend = BACKENDS[saved["name"]](**options).build(store)
        backend.auto_choice = saved
        return backend
    n, dim = store.n, store.dim
    cost: float | None = None
    if choose_backend(n, dim) == "brute":
        reason = (f"{n:,} x {dim} = {n * dim:,} stored values < {AUTO_MIN_VALUES:,}: "
                  "brute force has the least overhead")
        backend = BruteBackend(**options).build(store)
    else:
        ivf = IVFBackend(**options)
        ivf.build(store)
        k = AUTO_CHECK_K if n_neighbors is None else int(n_neighbors)
        cost = ivf.predicted_cost(max(1, min(k, n - 1)))
        if cost <= AUTO_MAX_COST:
            reason = (f"ivf prunes: predicted cost {cost:.3g} of a brute-force query "
                      f"(<= {AUTO_MAX_COST}, K = {k})")
            backend = ivf
        else:
            reason = (f"ivf prunes too little: predicted cost {cost:.3g} of a brute-force query "
                      f"(> {AUTO_MAX_COST}, K = {k}); brute force")
            del ivf
            backend = BruteBackend(**options).build(store)
    backend.auto_choice = {"name": backend.name, "reason": reason, "ivf_cost": cost}
    return backend


__all__ = [
    "AUTO_CHECK_K", "AUTO_MAX_COST", "AUTO_MIN_VALUES", "BACKENDS", "BACKEND_NAMES", "BruteBackend", "FaissBackend",
    "HNSWBackend", "HeapBackend", "IVFBackend", "NeighborBackend", "Neighbourhoods", "ProjectedBackend",
    "SklearnBackend", "TrainingStore", "build_backend", "check_backend_name", "choose_backend", "exact_sqdist",
    "make_backend", "screening_slack", "sort_pairs",
]
