"""K-NN (Algorithm 2): Table 4.1, scikit-learn agreement, vote ties, add, save/load."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.neighbors import KNeighborsClassifier, KNeighborsRegressor

from roadsurface.models.examples import KNN_QUERY, TABLE_4_1
from roadsurface.models.neighbors import BACKENDS
from roadsurface.models.neighbors.knn import KNNClassifier, KNNRegressor
from roadsurface.models.persistence import load_model


@pytest.mark.parametrize("backend", ["heap", "brute", "faiss", "sklearn", "hnsw"])
def test_table_4_1_k5_query_is_blue(backend):
    X, labels = TABLE_4_1
    clf = KNNClassifier(n_neighbors=5, backend=backend).fit(X, labels)
    assert clf.predict([KNN_QUERY]).tolist() == ["Blue"]
    np.testing.assert_allclose(clf.predict_proba([KNN_QUERY])[0], [3 / 5, 1 / 5, 1 / 5])  # Blue, Green, Red
    ex = clf.explain([KNN_QUERY])
    d = np.hypot(X[:, 0] - 240, X[:, 1] - 250)
    assert ex["y"].tolist() == labels[np.argsort(d)[:5]].tolist()
    assert sorted(ex["y"]) == ["Blue", "Blue", "Blue", "Green", "Red"]
    np.testing.assert_allclose(ex["distance"], np.sort(d)[:5])


def test_matches_scikit_learn_without_ties():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(500, 6))
    y_cls = (X[:, 0] + X[:, 1] > 0).astype(int) + (X[:, 2] > 1)
    y_reg = X[:, 0] ** 2 + X[:, 3]
    Q = rng.normal(size=(60, 6))
    for k in (1, 4, 9):  # odd and even K; sklearn breaks vote ties differently, so exclude them
        ours = KNNClassifier(n_neighbors=k).fit(X, y_cls)
        theirs = KNeighborsClassifier(n_neighbors=k, algorithm="brute").fit(X, y_cls)
        proba = ours.predict_proba(Q)
        np.testing.assert_allclose(proba, theirs.predict_proba(Q))
        no_tie = np.sort(proba, axis=1)[:, -1] > np.sort(proba, axis=1)[:, -2]
        np.testing.assert_array_equal(ours.predict(Q)[no_tie], theirs.predict(Q)[no_tie])
        np.testing.assert_allclose(
            KNNRegressor(n_neighbors=k).fit(X, y_reg).predict(Q),
            KNeighborsRegressor(n_neighbors=k, algorithm="brute").fit(X, y_reg).predict(Q), rtol=1e-12,
        )


def test_vote_tie_goes_to_the_class_with_the_nearest_member():
    X = np.array([[0.0], [1.5], [2.0], [-3.0]])
    clf = KNNClassifier(n_neighbors=4).fit(X, ["b", "a", "b", "a"])  # 2 votes each
    assert clf.predict([[0.1]]).tolist() == ["b"]  # b's nearest member (0.0) is closest
    assert clf.predict([[1.6]]).tolist() == ["a"]  # a's nearest member (1.5) is closest


@pytest.mark.parametrize("name", [n for n, c in BACKENDS.items() if c.exact])
def test_every_exact_backend_gives_the_same_predictions(name):
    rng = np.random.default_rng(1)
    X = rng.normal(size=(300, 20, 3)).astype(np.float32)
    y = rng.normal(size=300)
    Q = rng.normal(size=(10, 20, 3))
    ref = KNNRegressor(n_neighbors=7, backend="heap").fit(X, y).predict(Q)
    np.testing.assert_array_equal(KNNRegressor(n_neighbors=7, backend=name).fit(X, y).predict(Q), ref)


def test_add_and_save_load_with_string_labels(tmp_path):
    X, labels = TABLE_4_1
    clf = KNNClassifier(n_neighbors=1, feature_names=["X", "Y"]).fit(X, labels)
    assert clf.predict([[600, 600]]).tolist() == ["Green"]
    clf.add([[600, 600]], ["Purple"], run_ids=["new"], times=[1.5])
    assert clf.predict([[600, 601]]).tolist() == ["Purple"]
    assert clf.classes_.tolist() == ["Blue", "Green", "Purple", "Red"]
    size = clf.save(tmp_path / "knn")
    assert size > 0
    back = load_model(tmp_path / "knn")
    Q = np.array([[600, 601], list(KNN_QUERY), [0, 0]])
    assert back.predict(Q).tolist() == clf.predict(Q).tolist() == ["Purple", "Green", "Red"]  # K = 1: (281, 282) is nearest
    row = back.explain([[600, 601]]).iloc[0]
    assert (row.run_id, row.time, row.y) == ("new", 1.5, "Purple")

    reg = KNNRegressor(n_neighbors=2).fit(X, X[:, 0])
    reg.save(tmp_path / "reg")
    np.testing.assert_array_equal(load_model(tmp_path / "reg").predict(Q), reg.predict(Q))


def test_knn_bad_input():
    X, labels = TABLE_4_1
    with pytest.raises(ValueError, match="n_neighbors=19 is larger than the 18"):
        KNNClassifier(n_neighbors=19).fit(X, labels)
    with pytest.raises(ValueError, match="n_neighbors must be a positive integer"):
        KNNClassifier(n_neighbors=None).fit(X, labels)
    with pytest.raises(ValueError, match=r"y must have shape \(18,\)"):
        KNNClassifier().fit(X, labels[:3])
    clf = KNNClassifier().fit(X, labels)
    with pytest.raises(ValueError, match="NaN"):
        clf.predict([[np.nan, 1.0]])
