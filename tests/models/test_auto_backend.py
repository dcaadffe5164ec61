"""``backend="auto"``: the ivf index is kept only where it prunes; else brute force.

On windows without structure (independent uniform or normal values) the
lower bounds of ``ivf`` skip almost nothing and it was about 20x slower than
brute force per query; ``auto`` chose it anyway above the size rule. Now it
predicts ivf's cost from its work counts on held-out training rows and falls
back to ``brute`` (neighbors.build_backend, docs/nw.md).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from roadsurface.models.neighbors import (
    AUTO_MAX_COST,
    AUTO_MIN_VALUES,
    BruteBackend,
    IVFBackend,
    TrainingStore,
    build_backend,
    choose_backend,
)
from roadsurface.models.neighbors.knn import KNNClassifier
from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier, nominal_mu
from roadsurface.models.persistence import load_model


def _random_windows(kind: str, n: int = 3000, seed: int = 0) -> np.ndarray:
    """Windows (n, 10, 15) of independent values: no cluster or low-dimensional structure."""
    rng = np.random.default_rng(seed)
    size = (n, 10, 15)
    return rng.uniform(size=size) if kind == "uniform" else rng.normal(size=size)


def _walk_windows(n_runs: int = 30, length: int = 300, seed: int = 1) -> np.ndarray:
    """Sliding 10-sample windows of smooth random-walk runs (15 channels), like sensor windows."""
    rng = np.random.default_rng(seed)
    runs = [np.cumsum(rng.normal(size=(length, 15)) * rng.uniform(0.02, 0.1, 15), axis=0)
            for _ in range(n_runs)]
    return np.concatenate([np.lib.stride_tricks.sliding_window_view(r, (10, 15))[:, 0] for r in runs])


def _clusters(n: int = 20000, d: int = 30, n_clusters: int = 200, seed: int = 2) -> np.ndarray:
    """Well-separated Gaussian clusters (centre spread 10, unit noise)."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(n_clusters, d)) * 10.0
    return centres[rng.integers(0, n_clusters, n)] + rng.normal(size=(n, d))


def _labels(n: int) -> np.ndarray:
    return np.arange(n) % 3


def _mu(n: int) -> np.ndarray:
    """The nominal mu of :func:`_labels` (the NW classifier regresses mu, Sec. 5.3)."""
    return nominal_mu(_labels(n))


@pytest.mark.parametrize("kind", ["uniform", "normal"])
def test_auto_falls_back_to_brute_on_random_windows(kind):
    X = _random_windows(kind)
    assert X.shape[0] * 150 >= AUTO_MIN_VALUES and choose_backend(X.shape[0], 150) == "ivf"  # the size rule's pick
    clf = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10).fit(X, _labels(len(X)), mu=_mu(len(X)))
    assert clf.backend_.name == "brute"
    choice = clf.backend_.auto_choice
    assert choice["name"] == "brute" and "prunes too little" in choice["reason"]
    assert choice["ivf_cost"] > 5 * AUTO_MAX_COST  # ~20 brute-force queries per query
    # every exact backend gives the same answer: auto's choice changes speed only
    Q = _random_windows(kind, n=20, seed=9)
    ivf = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10, backend="ivf").fit(X, _labels(len(X)), mu=_mu(len(X)))
    np.testing.assert_array_equal(clf.predict_mu(Q), ivf.predict_mu(Q))
    np.testing.assert_array_equal(clf.explain(Q)["train_index"], ivf.explain(Q)["train_index"])


def test_auto_keeps_ivf_on_sensor_like_windows():
    X = _walk_windows()
    clf = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10).fit(X, _labels(len(X)), mu=_mu(len(X)))
    assert clf.backend_.name == "ivf"
    assert clf.backend_.auto_choice["ivf_cost"] < AUTO_MAX_COST
    assert "ivf prunes" in clf.backend_.auto_choice["reason"]
    Q = _walk_windows(n_runs=2, length=60, seed=5)
    brute = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10, backend="brute").fit(X, _labels(len(X)), mu=_mu(len(X)))
    np.testing.assert_array_equal(clf.predict_mu(Q), brute.predict_mu(Q))
    np.testing.assert_array_equal(clf.explain(Q)["train_index"], brute.explain(Q)["train_index"])


def test_auto_keeps_ivf_on_separated_clusters_and_knn_agrees():
    X = _clusters()
    y = _labels(len(X))
    knn = KNNClassifier(n_neighbors=5).fit(X, y)
    assert knn.backend_.name == "ivf" and knn.backend_.auto_choice["ivf_cost"] < AUTO_MAX_COST
    Q = _clusters(n=30, seed=2) + 0.1  # same centres (same seed), new noise
    brute = KNNClassifier(n_neighbors=5, backend="brute").fit(X, y)
    np.testing.assert_array_equal(knn.predict(Q), brute.predict(Q))


def test_the_check_is_deterministic_and_the_size_rule_stays():
    X = _random_windows("uniform").reshape(3000, -1)
    store = TrainingStore(X)
    a, b = build_backend("auto", store), build_backend("auto", store)
    assert a.auto_choice == b.auto_choice  # work counts, not timings
    small = build_backend("auto", TrainingStore(X[:1000, :150]))  # 150,000 values: below the size
    assert isinstance(small, BruteBackend) and "stored values" in small.auto_choice["reason"]
    assert small.auto_choice["ivf_cost"] is None
    named = build_backend("ivf", store)
    assert named.name == "ivf" and named.auto_choice is None  # asked for by name: no check


def test_saved_model_reloads_the_choice_without_measuring(tmp_path, monkeypatch):
    X = _random_windows("uniform")
    y = _labels(len(X))
    clf = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10).fit(X, y, mu=_mu(len(X)))
    clf.save(tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert doc["config"]["backend"] == "auto"  # the setting is kept as given
    assert doc["backend_choice"] == clf.backend_.auto_choice
    Q = _random_windows("uniform", n=10, seed=4)
    with monkeypatch.context() as mp:  # loading must neither fit k-means nor measure
        mp.setattr(IVFBackend, "_build", lambda self: pytest.fail("ivf built at load"))
        loaded = load_model(tmp_path / "m")
    assert loaded.backend_.name == "brute" and loaded.backend_.auto_choice == clf.backend_.auto_choice
    np.testing.assert_array_equal(loaded.predict_mu(Q), clf.predict_mu(Q))
    # a file without the record (older versions) or with an unusable one: measured again, same data
    for record in (None, {"name": "hnsw", "reason": "approximate"}):
        if record is None:
            doc.pop("backend_choice")
        else:
            doc["backend_choice"] = record
        (tmp_path / "m" / "model.json").write_text(json.dumps(doc))
        again = load_model(tmp_path / "m")
        assert again.backend_.auto_choice == clf.backend_.auto_choice


def test_held_out_block_is_left_out_of_the_kernel_search():
    X = _walk_windows(n_runs=8, length=200).reshape(-1, 150)
    b = IVFBackend().build(TrainingStore(X))
    Q = X[[100, 900]].astype(np.float64)
    skip = np.array([[50, 250], [800, 1000]], dtype=np.int64)
    _, rows, work = b._kernel(Q, 12, skip)
    for q in range(2):
        assert not np.any((rows[q] >= skip[q, 0]) & (rows[q] < skip[q, 1]))
        keep = np.setdiff1d(np.arange(len(X)), np.arange(*skip[q]))
        d = ((X[keep] - Q[q]) ** 2).sum(axis=1)
        np.testing.assert_array_equal(np.sort(rows[q]), np.sort(keep[np.argsort(d, kind="stable")[:12]]))
    assert work.shape == (2, 3) and np.all(work[:, 0] >= 12)
