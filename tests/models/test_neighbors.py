"""Neighbour-search backends against the literal max-heap of Algorithm 4."""

from __future__ import annotations

import numpy as np
import pytest

from roadsurface.models.neighbors import (
    BACKENDS,
    HeapBackend,
    Neighbourhoods,
    TrainingStore,
    choose_backend,
    exact_sqdist,
    make_backend,
)

EXACT = [name for name, cls in BACKENDS.items() if cls.exact and name != "heap"]


def _data(n: int = 400, d: int = 12, nq: int = 12, seed: int = 0, dtype: type = np.float64):
    rng = np.random.default_rng(seed)
    # random-walk rows, offset far from the origin (exercises the centring)
    X = (np.cumsum(rng.normal(size=(n, d)), axis=1) + 50.0).astype(dtype)
    Q = X[rng.integers(0, n, nq)].astype(np.float64) + rng.normal(scale=0.3, size=(nq, d))
    return X, Q


@pytest.fixture(scope="module")
def reference():
    X, Q = _data()
    heap = HeapBackend().build(TrainingStore(X))
    return X, Q, heap, {k: heap.kneighbors(Q, k) for k in (1, 5, 10)}


@pytest.mark.parametrize("name", EXACT)
@pytest.mark.parametrize("k", [1, 5, 10])
def test_exact_backends_equal_heap_neighbours(reference, name, k):
    X, Q, _, ref = reference
    d_ref, i_ref = ref[k]
    d, i = make_backend(name, *X.shape).build(TrainingStore(X)).kneighbors(Q, k)
    np.testing.assert_array_equal(i, i_ref)
    np.testing.assert_allclose(d, d_ref, rtol=1e-13, atol=0)


def test_heap_distances_are_the_squared_euclidean_formula(reference):
    X, Q, _, ref = reference
    d_ref, i_ref = ref[10]
    brute_force = ((X[None, :, :] - Q[:, None, :]) ** 2).sum(axis=2)
    expected = np.sort(brute_force, axis=1)[:, :10]
    np.testing.assert_allclose(d_ref, expected, rtol=1e-12)
    np.testing.assert_array_equal(i_ref, np.argsort(brute_force, axis=1, kind="stable")[:, :10])


@pytest.mark.parametrize("name", [n for n in EXACT])
def test_radius_neighbourhoods_equal_heap(reference, name):
    X, Q, heap, _ = reference
    threshold = float(np.median(heap.kneighbors(Q, 20)[0][:, -1]))  # ~half the queries get ~20
    ref = heap.radius_neighbors(Q, threshold)
    got = make_backend(name, *X.shape).build(TrainingStore(X)).radius_neighbors(Q, threshold)
    np.testing.assert_array_equal(got.indptr, ref.indptr)
    np.testing.assert_array_equal(got.indices, ref.indices)
    np.testing.assert_array_equal(got.sqdist, ref.sqdist)
    assert np.all(ref.sqdist < threshold)
    assert ref.counts().min() >= 0 and ref.counts().max() > 0


def test_ties_keep_the_earlier_training_point():
    # Integer coordinates: squared distances are exact, so ties are real ties.
    X = np.array([[2, 0], [0, 2], [-2, 0], [0, -2], [1, 1], [0, 2], [3, 3]], dtype=np.float64)
    q = np.array([[0.0, 0.0]])
    # distances^2: 4, 4, 4, 4, 2, 4, 18 -> nearest is 4, then the 4's in training order
    expected = {1: [4], 2: [4, 0], 3: [4, 0, 1], 5: [4, 0, 1, 2, 3], 6: [4, 0, 1, 2, 3, 5]}
    for name in ["heap", *EXACT]:
        b = make_backend(name, *X.shape).build(TrainingStore(X))
        for k, idx in expected.items():
            d, i = b.kneighbors(q, k)
            assert i[0].tolist() == idx, (name, k)
            assert d[0].tolist() == [2.0] + [4.0] * (k - 1)


@pytest.mark.parametrize("name", ["heap", *EXACT, "hnsw"])
def test_added_points_are_found_at_the_next_query(name):
    X, Q = _data(n=200, d=6, nq=5, seed=1)
    store = TrainingStore(X)
    b = make_backend(name, *X.shape).build(store)
    b.kneighbors(Q, 3)
    start, stop = store.append(Q + 1e-3)  # new points right next to the queries
    b.on_add(start, stop)
    _, i = b.kneighbors(Q, 1)
    assert i[:, 0].tolist() == list(range(200, 205))


def test_float32_training_points_use_float64_distances():
    X, Q = _data(dtype=np.float32)
    ref = HeapBackend().build(TrainingStore(X)).kneighbors(Q, 5)
    for name in EXACT:
        d, i = make_backend(name, *X.shape).build(TrainingStore(X)).kneighbors(Q, 5)
        np.testing.assert_array_equal(i, ref[1])
        np.testing.assert_array_equal(d, ref[0])
    z = Q[0]
    np.testing.assert_allclose(
        exact_sqdist(X[:3], z), ((X[:3].astype(np.float64) - z) ** 2).sum(axis=1), rtol=1e-14
    )


def test_certificate_falls_back_to_an_exact_scan():
    X, Q = _data(n=300, d=8, nq=4, seed=2)
    b = make_backend("brute", *X.shape).build(TrainingStore(X))
    ref = HeapBackend().build(TrainingStore(X)).kneighbors(Q, 4)
    wrong = np.tile(np.arange(40), (len(Q), 1))  # candidates that miss the true neighbours
    d, i = b._refine_certified(Q, 4, wrong, np.full(len(Q), -np.inf))
    np.testing.assert_array_equal(i, ref[1])
    assert b.n_fallbacks == len(Q)


def test_hnsw_agrees_with_exact_on_a_small_set():
    X, Q = _data(n=2000, d=16, nq=50, seed=3)
    exact = make_backend("brute", *X.shape).build(TrainingStore(X)).kneighbors(Q, 10)[1]
    approx = make_backend("hnsw", *X.shape, ef=100).build(TrainingStore(X)).kneighbors(Q, 10)[1]
    recall = np.mean([len(set(a) & set(e)) / 10 for a, e in zip(approx, exact, strict=True)])
    assert recall >= 0.95
    assert BACKENDS["hnsw"].exact is False


def test_hnsw_is_a_faiss_graph_with_the_options_mapped():
    import sys

    import faiss

    X, Q = _data(n=500, d=10, nq=20, seed=4)
    b = make_backend("hnsw", *X.shape, M=12, ef_construction=64, ef_search=48, seed=3,
                     project=False).build(TrainingStore(X))
    assert isinstance(b._index, faiss.IndexHNSWFlat) and b._index.ntotal == len(X)
    assert b._index.hnsw.efConstruction == 64 and b.ef == 48 and b.M == 12
    assert b.n_components_ == 10  # project=False: the graph is on the centred rows
    d, i = b.kneighbors(Q, 5)
    # every returned distance is exact (float64), sorted by (distance, index)
    np.testing.assert_array_equal(d, np.stack([exact_sqdist(X[r], q) for r, q in zip(i, Q, strict=True)]))
    assert np.all(np.diff(d, axis=1) >= 0)
    assert "hnswlib" not in sys.modules  # no C++ extension of its own (FAISS ships wheels)
    assert make_backend("hnsw", *X.shape, ef=48, ef_search=48).ef == 48
    with pytest.raises(ValueError, match="ef=10 and its alias ef_search=20 differ"):
        make_backend("hnsw", *X.shape, ef=10, ef_search=20)


def test_bad_k_and_unknown_backend():
    X, Q = _data(n=20, d=3, nq=2)
    b = make_backend("brute", *X.shape).build(TrainingStore(X))
    with pytest.raises(ValueError, match="between 1 and the 20"):
        b.kneighbors(Q, 21)
    with pytest.raises(ValueError, match="between 1"):
        b.kneighbors(Q, 0)
    with pytest.raises(ValueError, match="unknown backend 'kdtree'"):
        make_backend("kdtree", 20, 3)
    with pytest.raises(ValueError, match="does not support a radius"):
        make_backend("hnsw", 20, 3).build(TrainingStore(X)).radius_neighbors(Q, 1.0)


def test_auto_rule_and_neighbourhood_container():
    assert choose_backend(1000, 15) == "brute"
    assert choose_backend(36000, 150) == "ivf"  # the size rule's candidate; build_backend checks it prunes
    tiny = make_backend("ivf", 30, 3).build(TrainingStore(np.arange(90.0).reshape(30, 3)))
    assert tiny.predicted_cost(10) == np.inf  # too few rows to judge
    nb = Neighbourhoods.from_lists([np.array([1.0, 2.0]), np.array([]), np.array([0.5])],
                                   [np.array([3, 1]), np.array([], dtype=np.int64), np.array([7])])
    assert nb.counts().tolist() == [2, 0, 1]
    assert nb.query_of().tolist() == [0, 0, 2]
    both = Neighbourhoods.concat([nb, nb])
    assert both.counts().tolist() == [2, 0, 1, 2, 0, 1]
    assert both.indices.tolist() == [3, 1, 7, 3, 1, 7]


@pytest.mark.parametrize("options", [dict(variance=0.9), dict(n_components=1), dict(n_components=6)])
def test_pca_projection_bound_is_exact_even_when_the_certificate_fails(options):
    rng = np.random.default_rng(5)
    scales = 0.7 ** np.arange(40)  # decaying spectrum: a few directions carry most variance
    X = rng.normal(size=(1500, 40)) * scales
    Q = rng.normal(size=(30, 40)) * scales
    ref_d, ref_i = HeapBackend().build(TrainingStore(X)).kneighbors(Q, 10)
    b = make_backend("pca", *X.shape, **options).build(TrainingStore(X))
    assert b.n_components_ < 20
    d, i = b.kneighbors(Q, 10)
    np.testing.assert_array_equal(i, ref_i)
    np.testing.assert_array_equal(d, ref_d)
    for j in range(0, len(Q), 7):  # single queries take the FAISS path, batches scikit-learn's
        dj, ij = b.kneighbors(Q[j : j + 1], 10)
        np.testing.assert_array_equal(ij[0], ref_i[j])
        np.testing.assert_array_equal(dj[0], ref_d[j])
    if options.get("n_components") == 1:
        assert b.n_fallbacks > 0  # the range-search path ran and stayed exact
    thr = float(np.median(ref_d[:, -1]))
    ref_r = HeapBackend().build(TrainingStore(X)).radius_neighbors(Q, thr)
    got_r = b.radius_neighbors(Q, thr)
    np.testing.assert_array_equal(got_r.indices, ref_r.indices)
    np.testing.assert_array_equal(got_r.indptr, ref_r.indptr)


def _decaying(n: int, nq: int, d: int = 40, seed: int = 7):
    """Rows with a decaying spectrum and some structure (random-walk runs)."""
    rng = np.random.default_rng(seed)
    scales = 0.8 ** np.arange(d)
    X = np.cumsum(rng.normal(size=(n, d)) * scales * 0.2, axis=0) + rng.normal(size=d)
    Q = X[rng.integers(0, n, nq)] + rng.normal(size=(nq, d)) * scales * 0.3
    return X, Q


def test_ivf_is_exact_and_prunes_most_points():
    X, Q = _decaying(6000, 40)
    ref_d, ref_i = make_backend("brute", *X.shape).build(TrainingStore(X)).kneighbors(Q, 10)
    b = make_backend("ivf", *X.shape).build(TrainingStore(X))
    assert b.n_cells_ == 150  # min(6000 // 40, 5 sqrt(6000) = 387)
    d, i = b.kneighbors(Q, 10)
    np.testing.assert_array_equal(i, ref_i)
    np.testing.assert_array_equal(d, ref_d)
    # the lower bounds leave only a small share of the points for a full distance
    assert b.full_distances_.shape == (len(Q),)
    assert np.median(b.full_distances_) < 0.05 * len(X)
    assert b.full_distances_.min() >= 10
    # the work counts behind auto's check: full distances <= tested points <= all points
    assert np.array_equal(b.work_[:, 0], b.full_distances_)
    assert np.all(b.work_[:, 0] <= b.work_[:, 1]) and np.all(b.work_[:, 1] <= len(X))
    assert np.all(b.work_[:, 2] >= b.n_cells_ * b.n_components_)  # the centre distances at least
    for j in (0, 17):  # single queries: the same answers
        dj, ij = b.kneighbors(Q[j : j + 1], 10)
        np.testing.assert_array_equal(ij[0], ref_i[j])


@pytest.mark.parametrize("options", [dict(n_cells=1), dict(n_cells=97, n_first=1, extra=1),
                                     dict(n_components=2), dict(variance=0.5, n_cells=300)])
def test_ivf_options_never_change_the_answer(options):
    X, Q = _decaying(3000, 25, seed=8)
    ref_d, ref_i = HeapBackend().build(TrainingStore(X)).kneighbors(Q, 7)
    b = make_backend("ivf", *X.shape, **options).build(TrainingStore(X))
    d, i = b.kneighbors(Q, 7)
    np.testing.assert_array_equal(i, ref_i)
    np.testing.assert_array_equal(d, ref_d)


def test_ivf_added_points_tail_then_regrouped():
    X, Q = _decaying(4000, 30, seed=9)
    store = TrainingStore(X[:2500])
    b = make_backend("ivf", 2500, X.shape[1]).build(store)
    cells = b.n_cells_
    for start, stop in ((2500, 2600), (2600, 4000)):  # a tail, then past the regrouping size
        a, z = store.append(X[start:stop])
        b.on_add(a, z)
        ref_d, ref_i = make_backend("brute", *store.data.shape).build(TrainingStore(store.data)).kneighbors(Q, 5)
        d, i = b.kneighbors(Q, 5)
        np.testing.assert_array_equal(i, ref_i)
        np.testing.assert_array_equal(d, ref_d)
    assert b._n_clustered == 4000 and b.n_cells_ == cells  # regrouped, same centres
    assert np.isin(np.arange(2500, 4000), ref_i).any()


def test_ivf_exact_ties_fall_back_to_the_exact_scan():
    rng = np.random.default_rng(10)
    X = rng.normal(size=(2000, 12))
    X[100:160] = X[100]  # 60 identical rows: the 10 nearest of a query there are all ties
    Q = np.vstack([X[100] + 1e-3, rng.normal(size=(3, 12))])
    ref_d, ref_i = HeapBackend().build(TrainingStore(X)).kneighbors(Q, 10)
    b = make_backend("ivf", *X.shape).build(TrainingStore(X))
    d, i = b.kneighbors(Q, 10)
    assert i[0].tolist() == list(range(100, 110))  # the earlier training points win the ties
    np.testing.assert_array_equal(i, ref_i)
    np.testing.assert_array_equal(d, ref_d)
    assert b.n_fallbacks == 1


def test_ivf_bad_options():
    with pytest.raises(ValueError, match="n_cells must be >= 1"):
        make_backend("ivf", 100, 3, n_cells=0)
    with pytest.raises(ValueError, match="n_first, extra and kmeans_iter must be >= 1"):
        make_backend("ivf", 100, 3, extra=0)
