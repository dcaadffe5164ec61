"""The slip-slope baseline (roadsurface.models.slip_slope) on windows from a known linear tyre."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

from roadsurface.data.channels import CHANNEL_NAMES, G_STANDARD
from roadsurface.data.windows import Normaliser
from roadsurface.models.features import raw_windows, thesis_units
from roadsurface.models.persistence import load_model
from roadsurface.models.slip_slope import SlipSlopeClassifier, best_thresholds, rls_slope

IDX = {c: i for i, c in enumerate(CHANNEL_NAMES)}
R = 0.308
FZ_FRONT = 1420.0 * G_STANDARD * 1.607 / 2.637  # static front-axle load of the default car (N)
SLOPES = {"ice": 4.0, "wet": 10.0, "dry": 25.0}  # Fx / Fz per unit slip, per class
UTIL_CAP = {"ice": 0.1, "wet": 0.45, "dry": 0.85}  # largest |A| / g a class's windows reach


def linear_tyre_windows(
    n_per: int, seed: int, w: int = 10, noise: float = 0.002, offset: float = 0.01,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SI windows of a front-wheel-drive car on a linear tyre ``Fx / Fz = C kappa + offset + noise``.

    Returns windows, labels and mu (0.1, 0.5, 0.9).
    """
    rng = np.random.default_rng(seed)
    names = list(SLOPES)
    n = n_per * len(names)
    labels = np.repeat(names, n_per)
    c = np.array([SLOPES[s] for s in labels])[:, None]
    x = np.zeros((n, w, 15))
    vx = rng.uniform(10.0, 30.0, (n, 1)) + np.linspace(0.0, 0.5, w)[None, :]
    x[..., IDX["Vx_SM"]] = vx
    x[..., IDX["AVy_L2"]] = x[..., IDX["AVy_R2"]] = vx / R  # free-rolling rear wheels
    kappa = np.clip(rng.uniform(0.004, 0.01, (n, 1)) + np.cumsum(rng.normal(0, 0.0015, (n, w)), axis=1),
                    0.003, 0.012)
    x[..., IDX["AVy_L1"]] = x[..., IDX["AVy_R1"]] = vx * (1.0 + kappa) / R
    force = c * kappa + offset + rng.normal(0.0, noise, (n, w))
    x[..., IDX["My_WC_L1"]] = x[..., IDX["My_WC_R1"]] = force * FZ_FRONT * R / 2.0
    cap = np.array([UTIL_CAP[s] for s in labels])[:, None]
    x[..., IDX["Ay_SM"]] = rng.uniform(0.0, 1.0, (n, 1)) * cap * G_STANDARD * np.ones((1, w))
    mu = np.array([{"ice": 0.1, "wet": 0.5, "dry": 0.9}[s] for s in labels])
    return x, labels, mu


@pytest.fixture(scope="module")
def data() -> dict[str, np.ndarray]:
    xtr, ytr, mutr = linear_tyre_windows(100, 0)
    xte, yte, mute = linear_tyre_windows(60, 1)
    return {"Xtr": thesis_units(xtr), "ytr": ytr, "mutr": mutr, "Xte": thesis_units(xte), "yte": yte, "mute": mute,
            "xte_si": xte}


@pytest.fixture(scope="module")
def fitted(data: dict[str, np.ndarray]) -> SlipSlopeClassifier:
    return SlipSlopeClassifier().fit(data["Xtr"], data["ytr"], mu=data["mutr"])


def test_rls_equals_weighted_least_squares() -> None:
    rng = np.random.default_rng(3)
    k = rng.uniform(0.0, 0.02, (5, 12))
    y = 7.0 * k + 0.02 + rng.normal(0, 0.003, k.shape)
    # forgetting 1 and a flat prior: ordinary least squares of each row
    theta = rls_slope(k, y, forgetting=1.0, prior=(0.0, 0.0), prior_var=(1e12, 1e12))
    ols = np.array([np.polyfit(k[i], y[i], 1) for i in range(5)])
    np.testing.assert_allclose(theta, ols, rtol=1e-5, atol=1e-7)
    # forgetting 0.9: least squares with weights 0.9 ** (W - 1 - t)
    theta = rls_slope(k, y, forgetting=0.9, prior=(0.0, 0.0), prior_var=(1e12, 1e12))
    wts = 0.9 ** np.arange(11, -1, -1)
    wls = np.array([np.polyfit(k[i], y[i], 1, w=np.sqrt(wts)) for i in range(5)])
    np.testing.assert_allclose(theta, wls, rtol=1e-5, atol=1e-7)
    # samples that do not update leave the estimate as it was
    upd = np.ones_like(k, dtype=bool)
    upd[:, 6:] = False
    theta = rls_slope(k, y, upd, forgetting=1.0, prior=(0.0, 0.0), prior_var=(1e12, 1e12))
    np.testing.assert_allclose(theta, [np.polyfit(k[i, :6], y[i, :6], 1) for i in range(5)], rtol=1e-5, atol=1e-7)


def test_best_thresholds_maximise_accuracy() -> None:
    rng = np.random.default_rng(4)
    z = np.concatenate([rng.normal(0, 0.3, 200), rng.normal(2, 0.3, 200), rng.normal(4, 0.3, 50)])
    codes = np.repeat([0, 1, 2], [200, 200, 50])
    t = best_thresholds(z, codes, np.array([0, 1, 2]))
    assert t[0] == pytest.approx(1.0, abs=0.2) and t[1] == pytest.approx(3.0, abs=0.35)
    pred = np.searchsorted(t, z)
    acc = np.mean(pred == codes)
    for shift in (-0.2, 0.2):  # moving either threshold does not help
        for i in range(2):
            tt = t.copy()
            tt[i] += shift
            assert np.mean(np.searchsorted(tt, z) == codes) <= acc
    # separable classes: each threshold in the middle of its gap, not at a class's edge
    toy = best_thresholds(np.array([0.0, 0.1, 1.0, 1.1, 2.0, 2.1]), np.array([0, 0, 1, 1, 2, 2]), np.array([0, 1, 2]))
    np.testing.assert_allclose(toy, [0.55, 1.55], atol=0.02)


def test_rls_slope_recovers_the_tyre_slope(data: dict[str, np.ndarray], fitted: SlipSlopeClassifier) -> None:
    s = fitted.window_slopes(data["Xte"])
    assert s["informative"].all()
    for name, c in SLOPES.items():
        est = s["slope"][data["yte"] == name]
        assert np.median(est) == pytest.approx(c, rel=0.03), name
    assert s["offset"] == pytest.approx(0.01, abs=1e-3)
    assert fitted.pipeline_.wheel_radius_ == pytest.approx(R, rel=1e-9)


def test_separates_three_surfaces_and_learns_nothing_from_shuffled_labels(
    data: dict[str, np.ndarray], fitted: SlipSlopeClassifier,
) -> None:
    assert fitted.classes_.tolist() == ["dry", "ice", "wet"]
    assert [fitted.classes_[i] for i in fitted.order_] == ["ice", "wet", "dry"]  # by increasing slope
    assert fitted.score(data["Xte"], data["yte"]) > 0.9
    rng = np.random.default_rng(5)
    chance = [SlipSlopeClassifier().fit(data["Xtr"], rng.permutation(data["ytr"])).score(data["Xte"], data["yte"])
              for _ in range(8)]
    assert np.mean(chance) < 0.45
    # the thresholds lie between the classes' slopes (log space)
    assert np.log(4.0) < fitted.thresholds_[0] < np.log(10.0) < fitted.thresholds_[1] < np.log(25.0)


def test_probabilities_follow_the_adjacent_category_model(data: dict[str, np.ndarray]) -> None:
    clf = SlipSlopeClassifier(utilisation_bound=False).fit(data["Xtr"], data["ytr"])
    p = clf.predict_proba(data["Xte"])
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    z = clf.window_slopes(data["Xte"])["z"]
    o = clf.order_
    for k in (1, 2):  # log p_k - log p_{k-1} = s_k (z - t_k)
        ok = (p[:, o[k]] > 1e-200) & (p[:, o[k - 1]] > 1e-200)
        assert ok.sum() > 20
        np.testing.assert_allclose(np.log(p[ok, o[k]] / p[ok, o[k - 1]]),
                                   clf.scales_[k - 1] * (z[ok] - clf.thresholds_[k - 1]), rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(clf.predict(data["Xte"]), clf.classes_[np.argmax(p, axis=1)])


def test_friction_circle_bound_rules_out_slippery_surfaces(
    data: dict[str, np.ndarray], fitted: SlipSlopeClassifier,
) -> None:
    x = data["xte_si"][data["yte"] == "ice"][:20].copy()  # ice-like slope
    assert (fitted.predict(thesis_units(x)) == "ice").mean() > 0.8
    x[..., IDX["Ay_SM"]] = 0.6 * G_STANDARD  # but 0.6 g used: not ice, not wet
    assert (fitted.predict(thesis_units(x)) == "dry").all()
    assert (fitted.predict_mu(thesis_units(x)) >= 0.6).all()


def test_windows_without_excitation_get_the_class_prior(data: dict[str, np.ndarray]) -> None:
    keep = np.concatenate([np.arange(0, 60), np.arange(100, 130), np.arange(200, 210)])  # 60 / 30 / 10
    clf = SlipSlopeClassifier().fit(data["Xtr"][keep], data["ytr"][keep])
    np.testing.assert_allclose(clf.prior_, [0.1, 0.6, 0.3])  # dry, ice, wet
    x = data["xte_si"][:5].copy()
    x[..., [IDX["My_WC_L1"], IDX["My_WC_R1"]]] = 0.0  # coasting: no force, no slope information
    x[..., IDX["Ay_SM"]] = 0.0
    s = clf.window_slopes(thesis_units(x))
    assert not s["informative"].any()
    np.testing.assert_allclose(clf.predict_proba(thesis_units(x)), np.tile([0.1, 0.6, 0.3], (5, 1)), atol=1e-6)
    assert (clf.predict(thesis_units(x)) == "ice").all()


def test_predict_mu_is_monotone_in_the_slope(data: dict[str, np.ndarray], fitted: SlipSlopeClassifier) -> None:
    mu = fitted.predict_mu(data["Xte"])
    assert np.sqrt(np.mean((mu - data["mute"]) ** 2)) < 0.1
    z = fitted.window_slopes(data["Xte"])["z"]
    util = fitted.window_slopes(data["Xte"])["utilisation"]
    order = np.argsort(z)
    assert np.all(np.diff(np.maximum(np.interp(z, fitted.mu_z_, fitted.mu_values_), 0.0)[order]) >= 0)
    assert np.all(mu >= util - 1e-12)
    with pytest.raises(ValueError, match="fitted without mu"):
        SlipSlopeClassifier().fit(data["Xtr"], data["ytr"]).predict_mu(data["Xte"])


def test_save_load_round_trip_with_normaliser(tmp_path, data: dict[str, np.ndarray]) -> None:
    si = raw_windows(data["Xtr"])  # thesis units -> SI, what a Normaliser is fitted on
    norm = Normaliser("zscore").fit_array(si.reshape(-1, 15))
    xn = norm.transform(si)
    xn_te = norm.transform(raw_windows(data["Xte"]))
    clf = SlipSlopeClassifier(normaliser=norm, vehicle={"mass_kg": 1420.0}).fit(xn, data["ytr"], mu=data["mutr"])
    assert clf.score(xn_te, data["yte"]) > 0.9
    clf.save(tmp_path / "m")
    back = load_model(tmp_path / "m")
    assert isinstance(back, SlipSlopeClassifier) and back.normaliser is not None
    np.testing.assert_array_equal(back.predict(xn_te), clf.predict(xn_te))
    np.testing.assert_allclose(back.predict_proba(xn_te), clf.predict_proba(xn_te), rtol=1e-12)
    np.testing.assert_allclose(back.predict_mu(xn_te), clf.predict_mu(xn_te), rtol=1e-12)
    assert back.get_params()["forgetting"] == clf.forgetting
    with pytest.raises(FileExistsError):
        clf.save(tmp_path / "m")
    assert not list((tmp_path / "m").glob("*.pkl"))


def test_sklearn_api_and_bad_input(data: dict[str, np.ndarray], fitted: SlipSlopeClassifier) -> None:
    with pytest.raises(NotFittedError):
        SlipSlopeClassifier().predict(data["Xte"])
    flat = data["Xte"].reshape(len(data["Xte"]), -1)
    np.testing.assert_array_equal(fitted.predict(flat), fitted.predict(data["Xte"]))
    assert fitted.n_features_in_ == 15
    assert clone(fitted).get_params() == SlipSlopeClassifier().get_params()
    with pytest.raises(ValueError, match=r"SlipSlopeClassifier.*features='raw'"):
        SlipSlopeClassifier(features="raw").fit(data["Xtr"], data["ytr"])
    with pytest.raises(ValueError, match="SlipSlopeClassifier: windows of 1 sample"):
        fitted.predict(data["Xte"][:, :1])
    with pytest.raises(ValueError, match=r"SlipSlopeClassifier: needs windows .* got shape \(4, 7\)"):
        fitted.predict(np.zeros((4, 7)))
    with pytest.raises(ValueError, match="forgetting"):
        SlipSlopeClassifier(forgetting=1.5).fit(data["Xtr"], data["ytr"])
    bad = data["Xte"][:3].copy()
    bad[1, 4, IDX["Vx_SM"]] = np.nan
    with pytest.raises(ValueError, match="window 1 has a NaN or inf in Vx_SM at sample 4"):
        fitted.predict(bad)
    with pytest.raises(ValueError, match="at least 2 classes"):
        SlipSlopeClassifier().fit(data["Xtr"][:10], data["ytr"][:10])
