"""Run-level bootstrap intervals: hand-enumerated cases, fast path = generic path, coverage, paired differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.metrics import mean_absolute_error, mean_squared_error

from roadsurface._warn import RoadsurfaceWarning
from roadsurface.evaluation import metrics
from roadsurface.evaluation.intervals import (
    METRICS,
    Interval,
    bootstrap_distribution,
    bootstrap_runs,
    bootstrap_runs_and_seeds,
    mu_metrics,
    paired_difference,
)


def synth(n_runs: int = 10, seed: int = 0, per_run: int = 15) -> dict[str, np.ndarray]:
    """Runs of unequal length with per-run accuracy varying, probabilities and mu predictions."""
    rng = np.random.default_rng(seed)
    lengths = rng.integers(per_run // 2, per_run * 2, n_runs)
    run_ids = np.repeat([f"run{i:02d}" for i in range(n_runs)], lengths)
    n = run_ids.size
    y = np.repeat(rng.integers(0, 3, n_runs), lengths)
    p_right = np.repeat(rng.uniform(0.4, 1.0, n_runs), lengths)
    right = rng.random(n) < p_right
    pred = np.where(right, y, (y + rng.integers(1, 3, n)) % 3)
    proba = rng.dirichlet([1.0, 1.0, 1.0], n)
    proba[np.arange(n), pred] += 1.0
    proba /= proba.sum(axis=1, keepdims=True)
    proba[3] = np.nan  # a window without probabilities is left out of the probability metrics
    mu = rng.uniform(0.05, 1.0, n)
    mu_hat = mu + rng.normal(0, 0.1, n)
    lo, hi = mu_hat - 0.15, mu_hat + 0.15
    return {"runs": run_ids, "y": y, "pred": pred, "proba": proba, "mu": mu, "mu_hat": mu_hat,
            "band": np.column_stack([lo, hi])}


def test_equal_run_accuracies_collapse_the_interval() -> None:
    # three runs of 10, 5 and 20 windows, each 80 % right: every resample is 80 % right
    y = np.zeros(35, dtype=int)
    pred = np.concatenate([[0] * 8 + [1] * 2, [0] * 4 + [2], [0] * 16 + [1] * 4])
    runs = np.repeat(["a", "b", "c"], [10, 5, 20])
    iv = bootstrap_runs("accuracy", y, pred, runs, n_boot=500, seed=3)
    assert iv.estimate == pytest.approx(0.8)
    assert iv.low == pytest.approx(0.8, abs=1e-12) and iv.high == pytest.approx(0.8, abs=1e-12)
    assert (iv.n_runs, iv.n_boot, iv.level, iv.method) == (3, 500, 0.95, "run_bootstrap")


def test_two_runs_enumerated_by_hand() -> None:
    # run A: 4 windows all right; run B: 1 window wrong. Resamples AA, AB, BA, BB (1/4 each) give
    # 8/8 = 1, 4/5 = 0.8 (twice), 0/2 = 0: the windows are pooled, not the runs' accuracies averaged.
    y = np.zeros(5, dtype=int)
    pred = np.array([0, 0, 0, 0, 1])
    runs = np.array(["A", "A", "A", "A", "B"])
    v = bootstrap_distribution("accuracy", y, pred, runs, n_boot=4000, seed=1)
    values, counts = np.unique(np.round(v, 12), return_counts=True)
    assert values.tolist() == [0.0, 0.8, 1.0]
    assert counts / v.size == pytest.approx([0.25, 0.5, 0.25], abs=0.03)
    iv = bootstrap_runs("accuracy", y, pred, runs, n_boot=4000, seed=1)
    assert (iv.estimate, iv.low, iv.high) == (pytest.approx(0.8), 0.0, 1.0)
    # a 40 % interval lies inside the 0.8 mass (cdf 0.25 at 0, 0.75 at 0.8)
    mid = bootstrap_runs("accuracy", y, pred, runs, n_boot=4000, level=0.4, seed=1)
    assert (mid.low, mid.high) == (pytest.approx(0.8), pytest.approx(0.8))


@pytest.mark.parametrize("name, field", [
    ("accuracy", "pred"), ("macro_f1", "pred"), ("ece", "proba"), ("brier", "proba"), ("log_loss", "proba"),
])
def test_fast_path_equals_generic_path(name: str, field: str) -> None:
    d = synth()
    fast = bootstrap_distribution(name, d["y"], d[field], d["runs"], n_boot=300, seed=7)
    slow = bootstrap_distribution(METRICS[name], d["y"], d[field], d["runs"], n_boot=300, seed=7)
    assert np.unique(fast).size > 10  # the runs differ, so the resamples do
    np.testing.assert_allclose(fast, slow, rtol=1e-10, atol=1e-12)
    a = bootstrap_runs(name, d["y"], d[field], d["runs"], n_boot=300, seed=7)
    b = bootstrap_runs(name, d["y"], d[field], d["runs"], n_boot=300, seed=7, fast=False)
    assert (a.low, a.high) == (pytest.approx(b.low, rel=1e-10), pytest.approx(b.high, rel=1e-10))
    assert a.estimate == b.estimate


def test_accuracy_fast_path_equals_plain_callable() -> None:
    d = synth(seed=4)
    a = bootstrap_runs("accuracy", d["y"], d["pred"], d["runs"], n_boot=400, seed=11)
    b = bootstrap_runs(metrics.accuracy, d["y"], d["pred"], d["runs"], n_boot=400, seed=11)
    assert a.estimate == pytest.approx(metrics.accuracy(d["y"], d["pred"]))
    assert (a.low, a.high) == (pytest.approx(b.low, abs=1e-12), pytest.approx(b.high, abs=1e-12))
    assert a.low < a.estimate < a.high


@pytest.mark.parametrize("name, field", [("mu_rmse", "mu_hat"), ("mu_mae", "mu_hat"),
                                         ("mu_coverage", "band"), ("mu_width", "band")])
def test_mu_metrics_fast_equals_generic(name: str, field: str) -> None:
    d = synth(seed=2)
    fast = bootstrap_distribution(name, d["mu"], d[field], d["runs"], n_boot=200, seed=5)
    slow = bootstrap_distribution(name, d["mu"], d[field], d["runs"], n_boot=200, seed=5, fast=False)
    np.testing.assert_allclose(fast, slow, rtol=1e-10)


def test_percentile_interval_covers_about_95_percent_on_binomial_runs() -> None:
    # 20 runs of 30 windows; each run's accuracy is drawn from Beta(8, 2) (mean 0.8, runs differ),
    # windows Bernoulli within a run. The pooled accuracy's expectation is 0.8.
    rng = np.random.default_rng(2024)
    n_runs, per_run, reps = 20, 30, 300
    runs = np.repeat(np.arange(n_runs), per_run)
    y = np.zeros(n_runs * per_run, dtype=int)
    hit = 0
    for r in range(reps):
        p = np.repeat(rng.beta(8, 2, n_runs), per_run)
        pred = (rng.random(y.size) >= p).astype(int)  # 0 = right
        iv = bootstrap_runs("accuracy", y, pred, runs, n_boot=400, seed=r)
        hit += iv.low <= 0.8 <= iv.high
    coverage = hit / reps
    assert 0.88 <= coverage <= 0.99, coverage
    # resampling windows instead of runs ignores the between-run spread and covers far less
    win = 0
    for r in range(40):
        pred = (rng.random(y.size) >= np.repeat(rng.beta(8, 2, n_runs), per_run)).astype(int)
        win += bootstrap_runs("accuracy", y, pred, np.arange(y.size), n_boot=200, seed=r).contains(0.8)
    assert win / 40 < coverage - 0.1  # about 0.7


def test_paired_difference_of_a_model_with_itself_is_zero() -> None:
    d = synth()
    for name, field in (("accuracy", "pred"), ("ece", "proba")):
        iv = paired_difference(name, d["y"], d[field], d[field], d["runs"], n_boot=300)
        assert (iv.estimate, iv.low, iv.high) == (0.0, 0.0, 0.0)
        assert iv.method == "paired_run_bootstrap"


def test_paired_difference_uses_the_same_resamples() -> None:
    d = synth(seed=9)
    better = d["pred"].copy()  # B with a tenth of its wrong windows put right
    wrong = np.flatnonzero(better != d["y"])
    better[wrong[::10]] = d["y"][wrong[::10]]
    iv = paired_difference("accuracy", d["y"], better, d["pred"], d["runs"], n_boot=500, seed=2)
    da = bootstrap_distribution("accuracy", d["y"], better, d["runs"], n_boot=500, seed=2)
    db = bootstrap_distribution("accuracy", d["y"], d["pred"], d["runs"], n_boot=500, seed=2)
    assert (iv.low, iv.high) == tuple(pytest.approx(q) for q in np.quantile(da - db, [0.025, 0.975]))
    assert iv.estimate == pytest.approx(metrics.accuracy(d["y"], better) - metrics.accuracy(d["y"], d["pred"]))
    assert iv.low > 0  # the better model is told apart although the separate intervals overlap
    a = bootstrap_runs("accuracy", d["y"], better, d["runs"], n_boot=500, seed=2)
    b = bootstrap_runs("accuracy", d["y"], d["pred"], d["runs"], n_boot=500, seed=2)
    assert a.low < b.high


def test_seed_bootstrap_enumerated_by_hand() -> None:
    # one run (no run spread), two seeds right 50 % and 100 %: seed resamples aa, ab, ba, bb
    # give means 0.5, 0.75, 0.75, 1.0
    y = np.zeros(4, dtype=int)
    runs = np.array(["r"] * 4)
    per_seed = {10: np.array([0, 0, 1, 1]), 20: np.zeros(4, dtype=int)}
    with pytest.warns(RoadsurfaceWarning, match="only one run"):
        iv = bootstrap_runs_and_seeds("accuracy", y, per_seed, runs, n_boot=2000, seed=0)
    assert (iv.estimate, iv.seed_mean, iv.seed_min, iv.seed_max, iv.n_seeds) == (0.75, 0.75, 0.5, 1.0, 2)
    assert (iv.low, iv.high) == (0.5, 1.0)
    assert iv.method == "seed_run_bootstrap"


def test_seed_bootstrap_fast_equals_generic_and_is_wider_than_one_seed() -> None:
    d = synth(seed=5)
    rng = np.random.default_rng(0)
    per_seed = {}
    for s in range(3):
        p = d["pred"].copy()
        flip = rng.random(p.size) < 0.1 * s
        p[flip] = (p[flip] + 1) % 3
        per_seed[s] = p
    a = bootstrap_runs_and_seeds("accuracy", d["y"], per_seed, d["runs"], n_boot=300, seed=3)
    b = bootstrap_runs_and_seeds(metrics.accuracy, d["y"], per_seed, d["runs"], n_boot=300, seed=3)
    assert (a.low, a.high, a.estimate) == (pytest.approx(b.low), pytest.approx(b.high), pytest.approx(b.estimate))
    accs = [metrics.accuracy(d["y"], p) for p in per_seed.values()]
    assert a.estimate == pytest.approx(np.mean(accs))
    assert (a.seed_min, a.seed_max) == (pytest.approx(min(accs)), pytest.approx(max(accs)))
    single = bootstrap_runs("accuracy", d["y"], per_seed[1], d["runs"], n_boot=300, seed=3)
    assert a.high - a.low > single.high - single.low


def test_mu_metrics_against_sklearn_and_by_hand() -> None:
    rng = np.random.default_rng(1)
    t = rng.uniform(0.1, 0.9, 50)
    p = t + rng.normal(0, 0.05, 50)
    m = mu_metrics(t, p)
    assert m["rmse"] == pytest.approx(math.sqrt(mean_squared_error(t, p)))
    assert m["mae"] == pytest.approx(mean_absolute_error(t, p))
    assert m["coverage"] is None and m["mean_width"] is None and m["no_estimate"] == 0
    p[0] = np.nan
    m = mu_metrics(t, p, p - 0.05, p + 0.05)
    inside = np.abs(p[1:] - t[1:]) <= 0.05
    assert (m["n"], m["no_estimate"]) == (49, 1)
    assert m["coverage"] == pytest.approx(inside.mean())
    assert m["mean_width"] == pytest.approx(0.1)


def test_bad_input_is_named() -> None:
    y, pred, runs = [0, 1, 2], [0, 1, 2], ["a", "b", "c"]
    with pytest.raises(ValueError, match="unknown metric 'acc'"):
        bootstrap_runs("acc", y, pred, runs)
    with pytest.raises(ValueError, match="run_ids has 2 entries but y_true has 3"):
        bootstrap_runs("accuracy", y, pred, runs[:2])
    with pytest.raises(ValueError, match="level must be between 0 and 1"):
        bootstrap_runs("accuracy", y, pred, runs, level=95)
    with pytest.raises(ValueError, match="n_boot must be a positive integer"):
        bootstrap_runs("accuracy", y, pred, runs, n_boot=0)
    with pytest.raises(ValueError, match="predictions of seed 2 has 2 rows"):
        bootstrap_runs_and_seeds("accuracy", y, {1: pred, 2: pred[:2]}, runs)
    with pytest.raises(ValueError, match="lower > upper at window 1"):
        mu_metrics([0.1, 0.5], [0.1, 0.5], [0.0, 0.6], [0.2, 0.4])
    with pytest.raises(ValueError, match="both lower and upper"):
        mu_metrics([0.1], [0.1], lower=[0.0])
    with pytest.raises(ValueError, match="mu_true holds a non-finite value at window 0"):
        mu_metrics([np.nan], [0.1])


def test_interval_format_and_round_trip() -> None:
    iv = Interval(0.951, 0.93, 0.968, 0.95, 12, 2000, "run_bootstrap")
    assert iv.format() == "95.1 % (93.0-96.8)"
    assert iv.format(percent=False, digits=3) == "0.951 (0.930-0.968)"
    assert Interval.from_dict(iv.to_dict()) == iv
    nan = Interval(0.5, float("nan"), float("nan"), 0.95, 3, 10, "run_bootstrap")
    assert nan.to_dict()["low"] is None
    back = Interval.from_dict(nan.to_dict())
    assert math.isnan(back.low) and back.estimate == 0.5
    with pytest.raises(ValueError, match="accuracy_interval: missing key"):
        Interval.from_dict({"estimate": 0.5}, "accuracy_interval")
