"""Classification metrics of Chapter 5: accuracy, confusion matrix, per-run scores.

The thesis scores each test run by the share of its queries (10-sample
windows) whose surface is classified correctly (Table 5.9), the whole test set
by the pooled share (2321 / 2575 for the LSTM), and Nadaraya-Watson also
without the two maneuvers it calls "drastically different" from the training
data, Brake In Turn and Accelerate and Brake (1979 / 2143, Table 5.10).

Labels are the integer surfaces of Table 5.2 (0 ice, 1 wet, 2 dry). A
prediction of :data:`NO_ESTIMATE` (-1) means the model gave no estimate (e.g.
Algorithm 3 with no training point inside the threshold); it counts as wrong.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..data.surfaces import N_SURFACES, SURFACE_NAMES

NO_ESTIMATE = -1
"""Label of a query the model could not answer."""

DRASTICALLY_DIFFERENT_MANEUVERS: tuple[str, ...] = ("brake_in_turn", "accelerate_and_brake")
"""Maneuvers that Table 5.10 leaves out of Nadaraya-Watson's second accuracy (Section 5.4)."""


def _labels(y: npt.ArrayLike, name: str, allow_no_estimate: bool = False) -> npt.NDArray[np.int64]:
    arr = np.asarray(y)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.equal(np.mod(arr, 1), 0)):
            raise ValueError(f"{name} must hold integer surface labels, got dtype {arr.dtype}")
    out = arr.astype(np.int64)
    lo = NO_ESTIMATE if allow_no_estimate else 0
    bad = (out < lo) | (out >= N_SURFACES)
    if bad.any():
        raise ValueError(
            f"{name} holds labels outside {lo}..{N_SURFACES - 1}: {sorted(set(out[bad].tolist()))[:5]}"
        )
    return out


def _pair(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    t = _labels(y_true, "y_true")
    p = _labels(y_pred, "y_pred", allow_no_estimate=True)
    if t.shape != p.shape:
        raise ValueError(f"y_true has {t.size} labels but y_pred has {p.size}")
    return t, p


def accuracy(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> float:
    """Share of queries classified correctly; NaN for no queries.

    Example
    -------
    >>> accuracy([0, 0, 1, 2], [0, 1, 1, 2])
    0.75
    """
    t, p = _pair(y_true, y_pred)
    return float(np.mean(t == p)) if t.size else float("nan")


def confusion_matrix(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Counts ``C[i, j]`` of queries of true surface ``i`` predicted as ``j``.

    Shape ``(3, 4)``: columns ice, wet, dry and a last column for
    :data:`NO_ESTIMATE`, so that every query is counted once.

    Example
    -------
    >>> confusion_matrix([0, 0, 2], [0, 2, 2]).tolist()
    [[1, 0, 1, 0], [0, 0, 0, 0], [0, 0, 1, 0]]
    """
    t, p = _pair(y_true, y_pred)
    cols = np.where(p == NO_ESTIMATE, N_SURFACES, p)
    cm = np.zeros((N_SURFACES, N_SURFACES + 1), dtype=np.int64)
    np.add.at(cm, (t, cols), 1)
    return cm


def prediction_counts(y_pred: npt.ArrayLike) -> dict[str, int]:
    """How often each surface was predicted (the slices of Figures 5.5-5.28).

    Returns ``{"ice": n, "wet": n, "dry": n, "none": n}``; ``none`` counts
    queries without an estimate.

    Example
    -------
    >>> prediction_counts([0, 0, 2])
    {'ice': 2, 'wet': 0, 'dry': 1, 'none': 0}
    """
    p = _labels(y_pred, "y_pred", allow_no_estimate=True)
    counts = {name: int(np.sum(p == i)) for i, name in enumerate(SURFACE_NAMES)}
    counts["none"] = int(np.sum(p == NO_ESTIMATE))
    return counts


@dataclass(frozen=True)
class RunScore:
    """Score of one model on one run (one row of Table 5.9)."""

    run_id: str
    queries: int
    correct: int
    predicted: dict[str, int]

    @property
    def accuracy(self) -> float:
        """``correct / queries`` (NaN for no queries)."""
        return self.correct / self.queries if self.queries else float("nan")


def per_run_scores(
    run_ids: npt.ArrayLike, y_true: npt.ArrayLike, y_pred: npt.ArrayLike, order: Sequence[str] | None = None
) -> list[RunScore]:
    """Queries, correct answers and predicted-surface counts per run.

    Parameters
    ----------
    run_ids : array of str, shape (n,)
        The run of each query.
    y_true, y_pred : array of int, shape (n,)
        True and predicted surfaces.
    order : sequence of str, optional
        Run order of the result (default: first appearance). Every listed run
        must have queries.

    Returns
    -------
    list of RunScore

    Example
    -------
    >>> [(s.run_id, s.correct, s.queries) for s in per_run_scores(["a", "a", "b"], [0, 0, 1], [0, 1, 1])]
    [('a', 1, 2), ('b', 1, 1)]
    """
    t, p = _pair(y_true, y_pred)
    ids = np.asarray(run_ids).astype(str)
    if ids.shape != t.shape:
        raise ValueError(f"run_ids has {ids.size} entries but y_true has {t.size}")
    if order is None:
        _, first = np.unique(ids, return_index=True)
        order = [str(ids[i]) for i in sorted(first)]
    out = []
    for rid in order:
        mask = ids == rid
        if not mask.any():
            raise ValueError(f"run {rid!r} has no queries")
        out.append(
            RunScore(
                run_id=str(rid),
                queries=int(mask.sum()),
                correct=int(np.sum(t[mask] == p[mask])),
                predicted=prediction_counts(p[mask]),
            )
        )
    return out


def pooled_accuracy(scores: Iterable[RunScore]) -> tuple[int, int, float]:
    """``(correct, queries, correct / queries)`` over runs (NaN for no queries)."""
    sc = list(scores)
    correct = sum(s.correct for s in sc)
    queries = sum(s.queries for s in sc)
    return correct, queries, (correct / queries if queries else float("nan"))


def accuracy_excluding(
    scores: Iterable[RunScore],
    maneuvers: Mapping[str, str | None],
    exclude: Iterable[str] = DRASTICALLY_DIFFERENT_MANEUVERS,
) -> tuple[int, int, float]:
    """Pooled accuracy over the runs whose maneuver is not in ``exclude`` (Table 5.10).

    Parameters
    ----------
    scores : iterable of RunScore
        Per-run scores.
    maneuvers : mapping run_id -> maneuver
        Maneuver of each run (``None`` when unknown: the run is kept).
    exclude : iterable of str
        Maneuvers to leave out; by default Brake In Turn and Accelerate and Brake.

    Returns
    -------
    (correct, queries, accuracy)

    Example
    -------
    >>> s = [RunScore("a", 10, 9, {}), RunScore("b", 10, 2, {})]
    >>> accuracy_excluding(s, {"a": "straight", "b": "brake_in_turn"})
    (9, 10, 0.9)
    """
    drop = set(exclude)
    return pooled_accuracy(s for s in scores if maneuvers.get(s.run_id) not in drop)
