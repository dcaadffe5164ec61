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
hnsw       no     hnswlib graph; exact distances of the returned candidates
=========  =====  =====================================================

All backends return neighbours sorted by ``(squared distance, training
index)`` with exact float64 distances; an exact backend returns the same
neighbours as the heap (ties: the earlier training point wins, see
:mod:`._base`). ``backend="auto"`` resolves with :func:`choose_backend`,
a rule set from measurements (``benchmarks/bench_nw.py``, docs/nw.md).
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


def choose_backend(n_train: int, dim: int, n_queries: int | None = None) -> str:
    """The exact backend that measured fastest for this problem size.

    Rule from ``benchmarks/bench_nw.py`` (docs/nw.md has the numbers): below
    ``n_train * dim = 200_000`` stored values the NumPy brute force has the
    least overhead (and needs no compiled kernel); above it the pruned k-means
    cell search (``"ivf"``) was the fastest exact backend, single and
    batched: on 1,000 to 36,000 windows of 150 values it took 0.018-0.052 ms
    per batched query against 0.046-0.17 ms for ``"pca"``, the runner-up. All
    exact backends return the same neighbours, so the choice changes speed
    only, never results.
    """
    if n_train * dim < 200_000:
        return "brute"
    return "ivf"


def check_backend_name(name: Any) -> str:
    """``name`` if it is a backend name or ``"auto"``, else a ``ValueError`` listing them."""
    if name not in BACKEND_NAMES:
        raise ValueError(f"unknown backend {name!r}; expected one of {', '.join(BACKEND_NAMES)}")
    return str(name)


def make_backend(name: str, n_train: int, dim: int, **options: Any) -> NeighborBackend:
    """Instantiate backend ``name`` (``"auto"`` resolved by :func:`choose_backend`)."""
    if check_backend_name(name) == "auto":
        name = choose_backend(n_train, dim)
    return BACKENDS[name](**options)


__all__ = [
    "BACKENDS", "BACKEND_NAMES", "BruteBackend", "FaissBackend", "HNSWBackend", "HeapBackend", "IVFBackend",
    "NeighborBackend", "Neighbourhoods", "ProjectedBackend", "SklearnBackend", "TrainingStore", "check_backend_name",
    "choose_backend",
    "exact_sqdist", "make_backend", "screening_slack", "sort_pairs",
]
