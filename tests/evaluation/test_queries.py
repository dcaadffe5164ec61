"""Each thesis test run, at its catalog duration, gives the thesis's number of queries."""

from __future__ import annotations

from roadsurface.data.catalog import Catalog
from roadsurface.data.windows import Normaliser, make_windows
from roadsurface.evaluation.metrics import per_run_scores
from roadsurface.evaluation.scoring import ordered_run_infos

THESIS_QUERIES = [321, 241, 491, 191, 131, 121, 61, 291, 106, 191, 61, 369]


def test_windows_of_catalog_durations_give_the_thesis_query_counts(synth):
    tests = list(Catalog.thesis().filter(split="test"))
    runs = [synth.scenario_run(s) for s in tests]  # N = duration_s / 0.1 + 1 samples
    assert [r.n_samples for r in runs] == [q + 9 for q in THESIS_QUERIES]
    ws = make_windows(runs, Normaliser().fit(runs[:1]), window=10)
    assert len(ws) == 2575
    scores = per_run_scores(ws.run_ids, ws.surface, ws.surface, order=[s.run_id for s in tests])
    assert [s.queries for s in scores] == THESIS_QUERIES
    assert all(s.correct == s.queries for s in scores)


def test_runs_are_reported_in_table_5_5_order_whatever_the_folder_order(synth):
    tests = list(Catalog.thesis().filter(split="test"))
    runs = sorted((synth.scenario_run(s, n=12) for s in tests), key=lambda r: r.run_id)  # manifest order
    assert [i.run_id for i in ordered_run_infos(runs)] == [i.run_id for i in synth.thesis_test_infos()]


def test_queries_without_an_estimate_are_counted_as_none():
    """Nadaraya-Watson with a radius (Algorithm 3) can have no neighbour: the evaluation must see -1, not a surface."""
    import numpy as np

    from roadsurface.evaluation.metrics import NO_ESTIMATE
    from roadsurface.evaluation.scoring import time_model
    from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier

    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 10, 15))
    y = rng.integers(0, 3, 60)
    model = NadarayaWatsonClassifier(radius=3.0, n_neighbors=None, on_empty="nan").fit(
        X, y, mu=np.array([0.1, 0.5, 0.9])[y])
    far = X[:5] + 100.0  # no training window within the radius
    Q = np.concatenate([X[:5], far])
    y_pred, _, _, mismatches = time_model(model, Q, progress=False)
    assert (y_pred[5:] == NO_ESTIMATE).all() and (y_pred[:5] == y[:5]).all() and mismatches == 0
