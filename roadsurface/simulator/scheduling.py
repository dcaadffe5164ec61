"""Which runs are simulated together: batches of runs and their assignment to processes.

The simulator steps every run of a batch together, vectorised over runs
(:func:`~.batch.simulate_plans`), until the batch's longest run ends. A time
step costs a fixed part (Python and NumPy call overhead, the same for one run
or a hundred) plus a small part per run, so a batch of ``n`` runs whose
longest lasts ``T`` costs about ``T (1 + BATCH_RUN_COST n)`` in units of the
fixed cost per simulated second. Measured on the 2-core development machine
(2026-12-23, ``n`` copies of a 5 s lane change): 0.36 ms + 0.004 ms per run
and step, so :data:`BATCH_RUN_COST` = 0.011 (after the last kernels were
compiled, 0.37 ms + 0.0036 ms: 0.010, within the spread of the measurements).

Two consequences decide the plan. Putting runs of very different lengths in
one batch wastes little (the finished runs cost only their small per-run
part), but one batch per process leaves the longest run's batch as the
critical path. So the runs are sorted longest first and cut into contiguous
batches: for one process, the cut that minimises the total cost
(:func:`min_cost_batches`, dynamic programming); for several, the smallest
makespan that a greedy fill reaches (:func:`plan_batches`, bisection on the
makespan: the first process takes the longest runs in one batch as large as
the makespan allows, then the next, ...), each process's share then cut at
minimum cost. A run's output does not depend on its batch, so the plan
changes the wall time only, never a result.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

BATCH_RUN_COST = 0.011
"""Cost of a time step per run of a batch, relative to the step's fixed cost (see the module docstring)."""

MAX_BATCH_RUNS = 512
"""Largest batch a plan makes (bounds the planning work and the batch's memory)."""


def batch_cost(longest_s: float, n_runs: int) -> float:
    """Cost of a batch of ``n_runs`` whose longest run lasts ``longest_s`` (fixed-cost seconds)."""
    return longest_s * (1.0 + BATCH_RUN_COST * n_runs)


def _order(durations: Sequence[float] | npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Indices longest first; ties keep the input order."""
    return np.argsort(-np.asarray(durations, dtype=float), kind="stable")


def min_cost_batches(durations_desc: Sequence[float] | npt.NDArray[np.float64], max_runs: int = MAX_BATCH_RUNS) -> list[tuple[int, int]]:
    """Cut runs sorted longest first into contiguous batches ``[start, stop)`` of least total cost.

    Dynamic programming over the cut points: ``best[j] = min_i best[i] + batch_cost(d[i], j - i)``
    with ``j - i <= max_runs``.

    Example
    -------
    >>> min_cost_batches([50.0, 10.0, 10.0, 10.0])  # one batch: the short runs cost little beside the long one
    [(0, 4)]
    >>> min_cost_batches([50.0] + [10.0] * 100)  # a hundred of them cost more than a batch of their own
    [(0, 1), (1, 101)]
    """
    d = np.asarray(durations_desc, dtype=float)
    n = len(d)
    if n == 0:
        return []
    if max_runs < 1:
        raise ValueError(f"max_runs must be >= 1, got {max_runs}")
    best = np.zeros(n + 1)
    start = np.zeros(n + 1, dtype=np.int64)
    for j in range(1, n + 1):
        i = np.arange(max(0, j - max_runs), j)
        cost = best[i] + d[i] * (1.0 + BATCH_RUN_COST * (j - i))
        k = int(np.argmin(cost))
        best[j], start[j] = cost[k], i[k]
    cuts: list[tuple[int, int]] = []
    j = n
    while j > 0:
        cuts.append((int(start[j]), j))
        j = int(start[j])
    return cuts[::-1]


def makespan(costs: Sequence[float], jobs: int) -> float:
    """Wall time of tasks of ``costs`` on ``jobs`` workers that each take the next task when free, longest
    first (Graham's LPT list scheduling, what a Dask scheduler does with tasks submitted in that order).

    Example
    -------
    >>> makespan([3.0, 3.0, 2.0, 2.0, 2.0], 2)
    7.0
    """
    loads = [0.0] * max(1, jobs)
    for c in sorted(costs, reverse=True):
        k = min(range(len(loads)), key=loads.__getitem__)
        loads[k] += c
    return max(loads)


def _greedy_shares(d: npt.NDArray[np.float64], jobs: int, makespan: float, max_runs: int) -> list[int] | None:
    """Where each process's share of the sorted runs ends, if a greedy fill fits in ``makespan``; else None."""
    i, n = 0, len(d)
    ends: list[int] = []
    for _ in range(jobs):
        capacity = makespan
        while i < n:
            fits = int(np.floor((capacity / d[i] - 1.0) / BATCH_RUN_COST)) if d[i] > 0 else max_runs
            m = min(fits, max_runs, n - i)
            if m < 1:
                break
            capacity -= batch_cost(float(d[i]), m)
            i += m
        ends.append(i)
    return ends if i >= n else None


def plan_batches(durations: Sequence[float] | npt.NDArray[np.float64], jobs: int = 1,
                 max_runs: int = MAX_BATCH_RUNS) -> list[list[list[int]]]:
    """Batches of run indices for each of ``jobs`` processes (see the module docstring).

    Parameters
    ----------
    durations : sequence of float
        Each run's duration (s).
    jobs : int
        Processes.
    max_runs : int
        Largest batch.

    Returns
    -------
    list
        One list per process (some may be empty) of batches, each a list of
        indices into ``durations``, longest runs first.

    Example
    -------
    >>> plan_batches([50.0, 10.0, 10.0, 10.0, 10.0], jobs=2)
    [[[0]], [[1, 2, 3, 4]]]
    """
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    order = _order(durations)
    d = np.asarray(durations, dtype=float)[order]
    if len(d) == 0:
        return [[] for _ in range(jobs)]
    if jobs == 1:
        ends = [len(d)]
    else:
        lo, hi = batch_cost(float(d[0]), 1), batch_cost(float(d[0]), min(len(d), max_runs)) * (
            1 + len(d) // max_runs)
        shares = _greedy_shares(d, jobs, hi, max_runs)
        while shares is None:  # the bound above is generous; widen it if it is not
            hi *= 2
            shares = _greedy_shares(d, jobs, hi, max_runs)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            trial = _greedy_shares(d, jobs, mid, max_runs)
            if trial is None:
                lo = mid
            else:
                hi, shares = mid, trial
        ends = shares
    plan: list[list[list[int]]] = []
    begin = 0
    for end in ends:
        part = [[int(x) for x in order[begin + a:begin + b]] for a, b in min_cost_batches(d[begin:end], max_runs)]
        plan.append(part)
        begin = end
    plan += [[] for _ in range(jobs - len(plan))]
    return plan
