"""Batch planning (simulator.scheduling): the least-cost cut equals exhaustive search, every run is planned once,
and on the thesis catalog's durations two processes get a plan whose makespan is the bisection's."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from roadsurface.simulator.scheduling import (
    BATCH_RUN_COST,
    batch_cost,
    min_cost_batches,
    plan_batches,
)


def _cost(d: np.ndarray, cuts: list[tuple[int, int]]) -> float:
    return sum(batch_cost(float(d[a]), b - a) for a, b in cuts)


@pytest.mark.parametrize("seed", range(6))
def test_min_cost_cut_equals_exhaustive_search(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 9
    d = np.sort(np.concatenate([rng.uniform(1, 5, n - 2), rng.uniform(20, 300, 2)]))[::-1]
    best = min(
        _cost(d, [(a, b) for a, b in itertools.pairwise((0, *cut, n))])
        for k in range(n) for cut in itertools.combinations(range(1, n), k)
    )
    cuts = min_cost_batches(d)
    assert [a for a, _ in cuts] == sorted(a for a, _ in cuts) and cuts[0][0] == 0 and cuts[-1][1] == n
    assert _cost(d, cuts) == pytest.approx(best, rel=1e-12)


def test_the_cost_model_splits_only_when_the_short_runs_outweigh_the_long_one() -> None:
    assert min_cost_batches([50.0, 10.0, 10.0, 10.0]) == [(0, 4)]
    # a batch of m 10 s runs beside a 50 s one costs 50 * BATCH_RUN_COST * m more; alone, 10 (1 + BATCH_RUN_COST m)
    m_even = 10.0 / (BATCH_RUN_COST * 40.0)
    assert min_cost_batches([50.0] + [10.0] * int(m_even + 5)) == [(0, 1), (1, int(m_even + 6))]
    assert min_cost_batches([50.0] + [10.0] * int(m_even - 5)) == [(0, int(m_even - 4))]
    capped = min_cost_batches([10.0] * 20, max_runs=8)
    assert all(b - a <= 8 for a, b in capped) and len(capped) == 3  # the fewest batches the cap allows


def test_plans_cover_every_run_once_longest_first_and_balance_the_processes() -> None:
    rng = np.random.default_rng(1)
    d = np.concatenate([[49.9, 37.7, 34.0], rng.uniform(8, 30, 143)])  # the thesis catalog's shape
    for jobs in (1, 2, 3, 4):
        plan = plan_batches(d, jobs)
        assert len(plan) == jobs
        flat = [i for proc in plan for batch in proc for i in batch]
        assert sorted(flat) == list(range(len(d)))
        for proc in plan:
            for batch in proc:
                assert list(d[batch]) == sorted(d[batch], reverse=True)
        loads = [sum(batch_cost(float(d[b].max()), len(b)) for b in proc) for proc in plan]
        # the longest run's batch is the critical path: never worse than one batch of everything per process
        assert max(loads) <= batch_cost(49.9, -(-len(d) // jobs)) + 1e-9
        if jobs == 2:
            one_each = batch_cost(49.9, len(d) // 2)
            assert max(loads) < 0.8 * one_each  # the 49.9 s run no longer drags 72 others along
            assert min(loads) > 0.8 * max(loads)  # and the other process is kept as busy
    assert plan_batches([], 2) == [[], []]
    with pytest.raises(ValueError, match="jobs must be >= 1"):
        plan_batches([1.0], 0)
