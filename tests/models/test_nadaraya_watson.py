"""Nadaraya-Watson regressor and surface classifier: numbers, backends, add, save/load, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from statsmodels.nonparametric.kernel_regression import KernelReg

from roadsurface._io import OutputExistsError
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.models.neighbors import BACKENDS
from roadsurface.models.neighbors.nadaraya_watson import (
    KERNELS,
    NadarayaWatsonClassifier,
    NadarayaWatsonRegressor,
    nominal_mu,
)
from roadsurface.models.persistence import ModelFileError, load_model, load_npz
from roadsurface.models.tuning_nw import (
    plot_tuning,
    tune_nadaraya_watson,
    tune_nadaraya_watson_regressor,
)

EXACT_FAST = [n for n, c in BACKENDS.items() if c.exact and n != "heap"]


def _regression_data(n: int = 80, d: int = 3, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, d))
    y = np.sin(2 * X[:, 0]) + X[:, 1] ** 2 + 0.1 * rng.normal(size=n)
    Q = rng.uniform(-1, 1, size=(15, d))
    return X, y, Q


def _windows(n_runs: int = 6, per_run: int = 40, seed: int = 0, channels: int = 15):
    """Windows (n, 10, C) of smooth runs; surface by run, mu near its nominal value."""
    rng = np.random.default_rng(seed)
    X, s, mu, ids, t = [], [], [], [], []
    for r in range(n_runs):
        surface = r % 3
        walk = np.cumsum(rng.normal(scale=0.05, size=(per_run + 9, channels)), axis=0) + surface
        for j in range(per_run):
            X.append(walk[j : j + 10])
            s.append(surface)
            mu.append([0.1, 0.5, 0.9][surface] + 0.02 * rng.normal())
            ids.append(f"run{r}")
            t.append(0.1 * (j + 9))
    return (np.array(X, dtype=np.float32), np.array(s), np.array(mu), np.array(ids), np.array(t))


# ----------------------------------------------------------------- eq. 4.9 numbers
@pytest.mark.filterwarnings("ignore::FutureWarning")
@pytest.mark.parametrize("sigma", [0.15, 0.4, 1.0])
def test_all_points_equals_statsmodels_kernelreg(sigma):
    X, y, Q = _regression_data()
    ours = NadarayaWatsonRegressor(bandwidth=sigma, n_neighbors=None).fit(X, y).predict(Q)
    kr = KernelReg(endog=y, exog=X, var_type="c" * X.shape[1], reg_type="lc", bw=[sigma] * X.shape[1])
    theirs = kr.fit(Q)[0]
    np.testing.assert_allclose(ours, theirs, rtol=1e-8, atol=0)


@pytest.mark.parametrize("kernel", sorted(KERNELS))
def test_every_kernel_of_table_4_2_matches_a_direct_sum(kernel):
    X, y, Q = _regression_data(n=60, d=2)
    sigma = 0.9
    formulas = {  # Table 4.2 with its normalising constants (they cancel in eq. 4.9)
        "uniform": lambda u: 0.5 * (u <= 1),
        "triangular": lambda u: (1 - u) * (u <= 1),
        "epanechnikov": lambda u: 0.75 * (1 - u**2) * (u <= 1),
        "quartic": lambda u: 15 / 16 * (1 - u**2) ** 2 * (u <= 1),
        "triweight": lambda u: 35 / 32 * (1 - u**2) ** 3 * (u <= 1),
        "gaussian": lambda u: math.exp(-0.5 * u * u) / math.sqrt(2 * math.pi),
        "cosine": lambda u: math.pi / 4 * math.cos(math.pi / 2 * u) * (u <= 1),
        "logistic": lambda u: 1 / (math.exp(u) + 2 + math.exp(-u)),
    }
    expected = []
    for z in Q:
        w = [formulas[kernel](math.dist(x, z) / sigma) for x in X]
        expected.append(sum(wi * yi for wi, yi in zip(w, y, strict=True)) / sum(w))
    reg = NadarayaWatsonRegressor(bandwidth=sigma, n_neighbors=None, kernel=kernel, on_empty="nan")
    np.testing.assert_allclose(reg.fit(X, y).predict(Q), expected, rtol=1e-10)


def test_gaussian_weights_do_not_underflow_far_from_the_data():
    X = np.array([[0.0], [1.0]])
    reg = NadarayaWatsonRegressor(bandwidth=1.0, n_neighbors=None).fit(X, [0.0, 1.0])
    # naive exp(-1000^2 / 2) underflows to 0/0; relative weights are e^-999.5 : 1
    assert reg.predict([[1000.0]])[0] == 1.0
    assert reg.predict([[0.5]])[0] == pytest.approx(0.5)


@pytest.mark.parametrize("name", EXACT_FAST)
@pytest.mark.parametrize("setting", [dict(n_neighbors=10), dict(n_neighbors=None, radius=1.2),
                                     dict(n_neighbors=10, radius=0.9)])
def test_fast_backends_equal_the_heap_reference(name, setting):
    X, y, Q = _regression_data(n=300, d=4)
    ref = NadarayaWatsonRegressor(bandwidth=0.3, backend="heap", on_empty="nan", **setting).fit(X, y)
    fast = NadarayaWatsonRegressor(bandwidth=0.3, backend=name, on_empty="nan", **setting).fit(X, y)
    np.testing.assert_allclose(fast.predict(Q), ref.predict(Q), rtol=1e-12, equal_nan=True)
    a, b = fast.explain(Q), ref.explain(Q)
    assert a["train_index"].tolist() == b["train_index"].tolist()


def test_k_nearest_is_eq_4_9_over_the_k_closest():
    X, y, Q = _regression_data(n=100, d=3)
    k, sigma = 7, 0.4
    pred = NadarayaWatsonRegressor(bandwidth=sigma, n_neighbors=k).fit(X, y).predict(Q)
    for z, p in zip(Q, pred, strict=True):
        d2 = ((X - z) ** 2).sum(axis=1)
        nn = np.argsort(d2)[:k]
        w = np.exp(-d2[nn] / (2 * sigma**2))
        assert p == pytest.approx(float(w @ y[nn] / w.sum()), rel=1e-12)


def test_k_nearest_within_a_radius_is_their_intersection():
    X, y, Q = _regression_data(n=200, d=3, seed=7)
    k, sigma, r = 10, 0.3, 0.45
    reg = NadarayaWatsonRegressor(bandwidth=sigma, n_neighbors=k, radius=r, on_empty="nan").fit(X, y)
    pred = reg.predict(Q)
    counts = reg.explain(Q).groupby("query").size().reindex(range(len(Q)), fill_value=0)
    assert 0 < counts.min() < k  # some neighbourhoods are cut by the radius
    for j, z in enumerate(Q):
        d2 = ((X - z) ** 2).sum(axis=1)
        nn = np.argsort(d2)[:k]
        nn = nn[d2[nn] < r**2]
        assert counts[j] == len(nn)
        w = np.exp(-d2[nn] / (2 * sigma**2))
        assert pred[j] == pytest.approx(float(w @ y[nn] / w.sum()), rel=1e-12)


def test_radius_is_a_distance_three_sigma_for_the_pendulum_setting():
    # Sec. 4.4: sigma = 0.21, threshold 0.63 = 3 sigma, read as a Euclidean distance
    X = np.array([[0.62], [0.64], [-0.5]])
    y = np.array([1.0, 100.0, 3.0])
    reg = NadarayaWatsonRegressor(bandwidth=0.21, radius=0.63, n_neighbors=None).fit(X, y)
    w_in = np.exp(-np.array([0.62, 0.5]) ** 2 / (2 * 0.21**2))
    assert reg.predict([[0.0]])[0] == pytest.approx((w_in @ [1.0, 3.0]) / w_in.sum(), rel=1e-12)
    ex = reg.explain([[0.0]])
    assert sorted(ex["train_index"].tolist()) == [0, 2]
    assert ex["distance"].max() < 0.63
    # the literal squared-distance reading T = 0.63 is radius = sqrt(0.63) = 0.794: all three
    lit = NadarayaWatsonRegressor(bandwidth=0.21, radius=math.sqrt(0.63), n_neighbors=None).fit(X, y)
    assert len(lit.explain([[0.0]])) == 3


def test_pendulum_three_channel_windows_save_with_their_names(tmp_path):
    rng = np.random.default_rng(4)
    X = rng.normal(scale=0.2, size=(120, 10, 3))
    y = rng.normal(size=120)
    names = ["x_cart", "theta", "u"]
    reg = NadarayaWatsonRegressor(bandwidth=0.21, radius=0.63, n_neighbors=None, feature_names=names,
                                  on_empty="nan").fit(X, y)
    size = reg.save(tmp_path / "pend")
    doc = json.loads((tmp_path / "pend" / "model.json").read_text())
    assert doc["channels"] == names and doc["input_shape"] == [10, 3]
    assert size == sum(p.stat().st_size for p in (tmp_path / "pend").iterdir())
    back = load_model(tmp_path / "pend")
    Q = X[:20] + 0.01
    np.testing.assert_array_equal(back.predict(Q), reg.predict(Q))
    doc["channels"] = list(CHANNEL_NAMES[:3])
    (tmp_path / "pend" / "model.json").write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match="channels"):
        load_model(tmp_path / "pend")


# ----------------------------------------------------------------- classifier
def test_classifier_contract_table_5_8_proba_explain(tmp_path):
    X, s, mu, ids, t = _windows()
    clf = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10, mu_boundaries=(0.4, 0.7))
    clf.fit(X, s, mu=mu, run_ids=ids, times=t)
    Q = X[::7] + np.float32(0.01)
    mu_hat = clf.predict_mu(Q)
    np.testing.assert_array_equal(clf.predict(Q), np.searchsorted([0.4, 0.7], mu_hat, side="right"))
    proba = clf.predict_proba(Q)
    assert proba.shape == (len(Q), 3)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert clf.score(Q, s[::7]) > 0.95
    ex = clf.explain(Q)
    assert list(ex.columns) == ["query", "rank", "train_index", "run_id", "time", "surface", "mu",
                                "distance", "weight"]
    assert (ex.groupby("query").size() == 10).all()
    by_q = ex.assign(wm=ex.weight * ex.mu).groupby("query")
    np.testing.assert_allclose(by_q["wm"].sum().to_numpy(), mu_hat, rtol=1e-12)
    np.testing.assert_allclose(by_q["weight"].sum().to_numpy(), 1.0)
    share = ex.assign(ice=ex.weight * (ex.surface == 0)).groupby("query")["ice"].sum()
    np.testing.assert_allclose(share.to_numpy(), proba[:, 0], atol=1e-12)
    first = ex[ex["rank"] == 0].iloc[0]
    i = int(first.train_index)
    assert first.run_id == ids[i] and first.time == pytest.approx(t[i])
    assert first.distance == pytest.approx(float(np.linalg.norm(X[i].astype(float) - Q[0].astype(float))))

    size = clf.save(tmp_path / "nw")
    assert size == sum(p.stat().st_size for p in (tmp_path / "nw").iterdir())
    back = load_model(tmp_path / "nw")
    assert isinstance(back, NadarayaWatsonClassifier)
    np.testing.assert_array_equal(back.predict_mu(Q), mu_hat)
    np.testing.assert_array_equal(back.predict_proba(Q), proba)
    assert back.explain(Q[:2]).equals(clf.explain(Q[:2]))
    arrays = load_npz(tmp_path / "nw" / "train.npz")  # plain arrays, no pickle
    assert arrays["X"].dtype == np.float32 and arrays["run_ids"].dtype.kind == "U"
    with pytest.raises(OutputExistsError):
        clf.save(tmp_path / "nw")
    assert clf.save(tmp_path / "nw", force=True) == size


def test_nominal_mu_follows_table_5_8_and_proba_can_differ_from_it():
    X = np.array([[0.0], [0.0001], [2.0]])
    s = np.array([0, 2, 1])
    np.testing.assert_array_equal(nominal_mu(s), [0.1, 0.9, 0.5])
    clf = NadarayaWatsonClassifier(bandwidth=1.0, n_neighbors=2).fit(X, s, mu=nominal_mu(s))
    assert clf.predict_mu([[0.00005]])[0] == pytest.approx(0.5, abs=1e-6)  # (0.1 + 0.9) / 2
    assert clf.predict([[0.00005]]).tolist() == [1]  # Table 5.8: wet
    assert clf.predict_proba([[0.00005]])[0, 1] == 0.0  # no wet neighbour
    assert clf.classes_.tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="row 1 is 3"):
        clf.fit(X, [0, 3, 1], mu=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="row 1 is 3"):
        nominal_mu([0, 3, 1])


def test_without_mu_the_classifier_is_the_kernel_weighted_vote(tmp_path):
    X = np.array([[0.0], [0.0001], [2.0], [2.1]])
    clf = NadarayaWatsonClassifier(bandwidth=1.0, n_neighbors=2).fit(X, [0, 2, 1, 1])
    proba = clf.predict_proba([[0.00005], [2.05]])
    np.testing.assert_allclose(proba, [[0.5, 0.0, 0.5], [0.0, 1.0, 0.0]], atol=1e-9)
    assert clf.predict([[0.00005], [2.05]]).tolist() == [0, 1]  # tie: the first class; no Table 5.8
    with pytest.raises(ValueError, match="fitted without mu"):
        clf.predict_mu([[0.0]])
    # any labels scikit-learn accepts; classes_ are the sorted distinct labels
    names = np.array(["ice", "dry", "wet", "wet"])
    clf.fit(X, names, run_ids=["a", "a", "b", "b"])
    assert clf.classes_.tolist() == ["dry", "ice", "wet"]
    assert clf.predict([[2.05]]).tolist() == ["wet"]
    assert clf.explain([[2.05]])["y"].tolist() == ["wet", "wet"]
    clf.add([[9.0]], ["slush"])
    assert clf.classes_.tolist() == ["dry", "ice", "slush", "wet"]
    assert clf.predict([[9.1]]).tolist() == ["slush"]
    with pytest.raises(ValueError, match="fitted without mu"):
        clf.add([[9.0]], ["ice"], mu=[0.1])
    clf.save(tmp_path / "vote")
    back = load_model(tmp_path / "vote")
    assert back.classes_.tolist() == clf.classes_.tolist()
    Q = [[0.0], [2.0], [9.0]]
    np.testing.assert_array_equal(back.predict(Q), clf.predict(Q))
    np.testing.assert_array_equal(back.predict_proba(Q), clf.predict_proba(Q))
    with pytest.raises(ValueError, match="Unknown label type: continuous"):
        clf.fit(X, [0.1, 0.5, 0.7, 0.9])


def test_add_counts_at_the_next_query_without_refit():
    X, s, mu, ids, t = _windows(n_runs=3)
    ice = s == 0
    clf = NadarayaWatsonClassifier(n_neighbors=5).fit(X[ice], s[ice], mu=mu[ice])
    dry_q = X[s == 2][:10]
    assert (clf.predict(dry_q) == 0).all()
    backend = clf.backend_
    clf.add(X[s == 2], s[s == 2], mu=mu[s == 2], run_ids=ids[s == 2], times=t[s == 2])
    assert clf.backend_ is backend  # no refit
    assert (clf.predict(dry_q) == 2).all()
    assert set(clf.explain(dry_q).run_id) == {"run2"}
    full = NadarayaWatsonClassifier(n_neighbors=5).fit(np.concatenate([X[ice], X[s == 2]]),
                                                       np.r_[s[ice], s[s == 2]], mu=np.r_[mu[ice], mu[s == 2]])
    Q = X[::5] + np.float32(0.02)
    np.testing.assert_array_equal(clf.predict_mu(Q), full.predict_mu(Q))

    Xr, y, Qr = _regression_data()
    reg = NadarayaWatsonRegressor(bandwidth=0.3, n_neighbors=3).fit(Xr, y)
    before = reg.predict(Qr)
    reg.add(Qr, before + 10.0)
    assert np.all(reg.predict(Qr) > before + 1.0)
    ex = reg.explain(Qr)
    first = ex[ex["rank"] == 0]
    assert (first.train_index >= len(Xr)).all() and (first.distance == 0).all()
    assert reg.n_train_ == len(Xr) + len(Qr)


# ----------------------------------------------------------------- bad input
def test_bad_input_gives_clear_errors():
    X, y, Q = _regression_data(n=20)
    reg = NadarayaWatsonRegressor(n_neighbors=5)
    with pytest.raises(ValueError, match=r"windows \(n, W, C\) or features \(n, d\)"):
        reg.fit(X[:, 0], y)
    Xn = X.copy()
    Xn[3, 1] = np.nan
    with pytest.raises(ValueError, match="row 3, feature 1"):
        reg.fit(Xn, y)
    with pytest.raises(ValueError, match=r"y must have shape \(20,\)"):
        reg.fit(X, y[:5])
    with pytest.raises(ValueError, match="n_neighbors=21 is larger than the 20"):
        NadarayaWatsonRegressor(n_neighbors=21).fit(X, y)
    for bw in (0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="bandwidth must be a positive"):
            NadarayaWatsonRegressor(bandwidth=bw).fit(X, y)
    with pytest.raises(ValueError, match="radius must be a positive"):
        NadarayaWatsonRegressor(radius=0.0).fit(X, y)
    with pytest.raises(ValueError, match="unknown kernel 'gauss'"):
        NadarayaWatsonRegressor(kernel="gauss").fit(X, y)
    with pytest.raises(ValueError, match="unknown backend"):
        NadarayaWatsonRegressor(backend="gpu").fit(X, y)
    with pytest.raises(ValueError, match="n_neighbors must be a positive integer"):
        NadarayaWatsonRegressor(n_neighbors=0).fit(X, y)
    reg.fit(X, y)
    with pytest.raises(ValueError, match=r"shape \(4,\) but the model was fitted on \(3,\)"):
        reg.predict(np.zeros((2, 4)))
    Qn = Q.copy()
    Qn[0, 0] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        reg.predict(Qn)
    with pytest.raises(NotFittedError, match="not fitted"):
        NadarayaWatsonRegressor().predict(Q)
    Xw = np.zeros((5, 10, 15))
    clf = NadarayaWatsonClassifier(n_neighbors=2).fit(Xw, [0, 1, 2, 0, 1])
    with pytest.raises(ValueError, match=r"\(10, 3\) but the model was fitted on \(10, 15\)"):
        clf.predict(np.zeros((1, 10, 3)))
    assert clf.predict(np.zeros((1, 150))).shape == (1,)  # flattened windows are accepted
    with pytest.raises(ValueError, match="feature_names has 3 names"):
        NadarayaWatsonClassifier(n_neighbors=2, feature_names=["a", "b", "c"]).fit(Xw, [0, 1, 2, 0, 1])


def test_empty_neighbourhood_is_an_error_or_nan():
    X = np.array([[0.0], [1.0]])
    reg = NadarayaWatsonRegressor(bandwidth=0.21, radius=0.63, n_neighbors=None).fit(X, [1.0, 2.0])
    with pytest.raises(ValueError, match=r"1 of 2 queries .*within radius 0.63.*queries 1"):
        reg.predict([[0.1], [5.0]])
    reg.set_params(on_empty="nan")
    out = reg.predict([[0.1], [5.0]])
    assert out[0] == 1.0  # the point at 1.0 is 0.9 > 0.63 away: outside
    assert math.isnan(out[1])
    compact = NadarayaWatsonRegressor(bandwidth=0.5, n_neighbors=2, kernel="epanechnikov").fit(X, [1.0, 2.0])
    with pytest.raises(ValueError, match="zero epanechnikov kernel weight"):
        compact.predict([[3.0]])
    # the classifier: no estimate at 9.0 (Algorithm 3), yet predict stays in classes_
    for fit_mu in (None, [0.1, 0.9]):
        clf = NadarayaWatsonClassifier(bandwidth=0.2, radius=0.5, n_neighbors=None, on_empty="nan")
        clf.fit(X, [0, 2], mu=fit_mu)
        Q = [[0.1], [9.0], [1.1]]
        assert clf.has_estimate(Q).tolist() == [True, False, True]
        assert clf.predict(Q).tolist() == [0, 0, 2]  # no estimate: the most frequent label (tie: first)
        assert clf.predict(Q, no_estimate=-1).tolist() == [0, -1, 2]  # the evaluation's NO_ESTIMATE
        assert np.isnan(clf.predict_proba(Q)[1]).all()
        with pytest.raises(ValueError, match="1 of 3 queries"):
            clf.set_params(on_empty="raise").predict(Q)
    labels = NadarayaWatsonClassifier(bandwidth=0.2, radius=0.5, n_neighbors=None, on_empty="nan")
    labels.fit(X, ["a", "b"])
    assert labels.predict([[9.0]], no_estimate="none").tolist() == ["none"]
    assert labels.predict([[9.0]], no_estimate=-1).tolist() == [-1]
    assert reg.has_estimate([[0.1], [5.0]]).tolist() == [True, False]


# ----------------------------------------------------------------- tuning
def test_tuning_grid_equals_scoring_each_pair():
    X, s, mu, _, _ = _windows(n_runs=6, per_run=30, seed=2)
    rng = np.random.default_rng(0)
    val = rng.random(len(X)) < 0.3
    Xv = X[val] + rng.normal(scale=0.08, size=X[val].shape).astype(np.float32)
    bws, ks = [0.05, 0.2, 0.505, 2.0], [1, 3, 10]
    res = tune_nadaraya_watson(X[~val], s[~val], Xv, s[val], mu_tr=mu[~val], bandwidths=bws, ks=ks)
    grid = np.array(res["accuracy_grid"])
    for a, k in enumerate(ks):
        for b, bw in enumerate(bws):
            clf = NadarayaWatsonClassifier(bandwidth=bw, n_neighbors=k, on_empty="nan")
            acc = clf.fit(X[~val], s[~val], mu=mu[~val]).score(Xv, s[val])
            assert grid[a, b] == pytest.approx(acc)
    assert res["accuracy"] == grid.max()
    assert grid[ks.index(res["n_neighbors"]), bws.index(res["bandwidth"])] == grid.max()
    assert len(res["table"]) == len(bws) * len(ks)


def test_regressor_tuning_finds_the_rmse_minimum(tmp_path):
    X, y, _ = _regression_data(n=300, d=2, seed=5)
    res = tune_nadaraya_watson_regressor(X[:200], y[:200], X[200:], y[200:], bandwidths=[0.02, 0.2, 2.0],
                                         ks=[5, 30], radius_factor=3.0)
    assert res["bandwidth"] == 0.2
    best = NadarayaWatsonRegressor(bandwidth=0.2, n_neighbors=res["n_neighbors"], radius=0.6,
                                   on_empty="nan").fit(X[:200], y[:200]).predict(X[200:])
    assert res["rmse"] == pytest.approx(float(np.sqrt(np.mean((best - y[200:]) ** 2))))
    png = plot_tuning(res, tmp_path / "grid.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
