"""The model zoo (roadsurface.models.zoo): learning, mu, saving, labels, bad input.

Synthetic windows in thesis units where the surface is a function of the
signals: the driven front wheels spin faster than the free-rolling rear ones
by ``60 (1 - mu)`` rpm (wheel slip grows as friction falls), mu drawn in
disjoint ranges per surface (ice 0.05-0.3, wet 0.45-0.6, dry 0.75-1.0), speed
independent of the surface. Each model is fitted once per labelling (module
fixtures) to keep the suite fast.
"""

from __future__ import annotations

import importlib
import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.linear_model import LogisticRegression, Ridge
from sklearn.preprocessing import StandardScaler

from roadsurface.data.channels import CHANNEL_NAMES, to_si
from roadsurface.data.windows import Normaliser
from roadsurface.models.calibration import surface_proba
from roadsurface.models.persistence import _REGISTRY, KIND_MODULES, load_model
from roadsurface.models.zoo import (
    CNN1DClassifier,
    EnsembleClassifier,
    LightGBMClassifier,
    LogisticWindowClassifier,
    MajorityClassifier,
    SpeedOnlyClassifier,
)

IDX = {c: i for i, c in enumerate(CHANNEL_NAMES)}
R = 0.308  # m, rolling radius of the default car
NAMES = np.array(["ice", "wet", "dry"])
pytestmark = pytest.mark.filterwarnings("ignore::roadsurface._warn.RoadsurfaceWarning")


def windows(n: int, W: int = 10, seed: int = 0, speed_by_class: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(X, surface, mu)``: thesis-unit windows (n, W, 15) whose surface shows in the wheel slip."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, n)
    lo, hi = np.array([0.05, 0.45, 0.75]), np.array([0.3, 0.6, 1.0])
    mu = rng.uniform(lo[y], hi[y])
    X = np.zeros((n, W, 15))
    v0 = np.array([45.0, 95.0, 145.0])[y] if speed_by_class else rng.uniform(80, 100, n)
    v_kmh = v0[:, None] + rng.uniform(-10, 10, n)[:, None] * speed_by_class + np.cumsum(rng.normal(0, 0.2, (n, W)), 1)
    rpm_free = v_kmh / 3.6 / R * 60 / (2 * np.pi)
    slip_rpm = 0.0 if speed_by_class else 60.0 * (1.0 - mu[:, None])
    delta = slip_rpm + rng.normal(0, 1.0, (n, W))
    for c, extra in (("AVy_L2", 0), ("AVy_R2", 0), ("AVy_L1", 1), ("AVy_R1", 1)):
        X[:, :, IDX[c]] = rpm_free + extra * delta + rng.normal(0, 0.5, (n, W))
    torque = rng.uniform(200, 400, n)[:, None] + rng.normal(0, 10, (n, W))
    X[:, :, IDX["My_WC_L1"]] = X[:, :, IDX["My_WC_R1"]] = torque
    for c, s in (("Ax_SM", 0.01), ("Ay_SM", 0.02), ("AVz", 0.5), ("Steer_SW", 2.0), ("My_SW", 1.0), ("Vy_SM", 0.3)):
        X[:, :, IDX[c]] = rng.normal(0, s, (n, W))
    X[:, :, IDX["Vx_SM"]] = v_kmh
    return X.astype(np.float32), y, mu


TRAIN, VAL, TEST = windows(300, seed=0), windows(100, seed=1), windows(150, seed=2)
SHUFFLED = np.random.default_rng(7).permutation(TRAIN[1])

FACTORIES: dict[str, Callable[[], Any]] = {
    "logistic": lambda: LogisticWindowClassifier(),
    "lightgbm": lambda: LightGBMClassifier(n_estimators=100),
    "cnn": lambda: CNN1DClassifier(channels=(8,), epochs=15, batch_size=64, learning_rate=1e-2),
    "ensemble": lambda: EnsembleClassifier([LogisticWindowClassifier(), LightGBMClassifier(n_estimators=100)],
                                           weights=[1.0, 2.0]),
}
LEARNERS = list(FACTORIES)


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


@pytest.fixture(scope="module")
def fitted() -> dict[str, Any]:
    """Each learner fitted on integer surfaces with mu and validation windows."""
    X, y, mu = TRAIN
    return {k: f().fit(X, y, mu=mu, validation_data=VAL) for k, f in FACTORIES.items()}


@pytest.fixture(scope="module")
def fitted_strings() -> dict[str, Any]:
    """Each learner fitted on surface names (no mu)."""
    X, y, _ = TRAIN
    return {k: f().fit(X, NAMES[y], validation_data=(VAL[0], NAMES[VAL[1]])) for k, f in FACTORIES.items()}


# ---------------------------------------------------------------- (a) learning
@pytest.mark.parametrize("name", LEARNERS)
def test_learns_the_surface_from_the_wheel_slip(fitted: dict[str, Any], name: str) -> None:
    X, y, _ = TEST
    assert fitted[name].score(X, y) > 0.9


@pytest.mark.parametrize("name", LEARNERS)
def test_shuffled_labels_give_chance_accuracy(name: str) -> None:
    clf = FACTORIES[name]().fit(TRAIN[0], SHUFFLED, validation_data=(VAL[0], VAL[1]))
    assert clf.score(TEST[0], TEST[1]) < 0.5  # 3 classes: chance is about 1/3


@pytest.mark.parametrize("name", LEARNERS)
def test_string_labels_learn_and_map_to_surfaces(fitted: dict[str, Any], fitted_strings: dict[str, Any],
                                                   name: str) -> None:
    X, y, _ = TEST
    clf = fitted_strings[name]
    assert clf.classes_.tolist() == ["dry", "ice", "wet"]
    pred = clf.predict(X)
    assert set(pred.tolist()) <= {"dry", "ice", "wet"} and np.mean(pred == NAMES[y]) > 0.9
    # calibration.surface_proba maps the columns by name: ice, wet, dry order whatever the labels
    p_names, p_ints = surface_proba(clf, X), surface_proba(fitted[name], X)
    assert p_names is not None and p_ints is not None
    assert np.mean(p_names.argmax(1) == y) > 0.9 and np.mean(p_ints.argmax(1) == y) > 0.9


def test_string_labels_give_the_same_logistic_model_as_integers(fitted: dict[str, Any],
                                                                fitted_strings: dict[str, Any]) -> None:
    # convex problem: the same solution whatever the label names (columns reordered dry, ice, wet)
    X = TEST[0]
    np.testing.assert_allclose(fitted_strings["logistic"].predict_proba(X),
                               fitted["logistic"].predict_proba(X)[:, [2, 0, 1]], atol=1e-4)


# ---------------------------------------------------------------- (d) mu
@pytest.mark.parametrize("name", LEARNERS)
def test_predict_mu_well_below_the_spread(fitted: dict[str, Any], name: str) -> None:
    X, _, mu = TEST
    assert rmse(fitted[name].predict_mu(X), mu) < 0.3 * mu.std()


@pytest.mark.parametrize("name", LEARNERS)
def test_predict_mu_without_mu_is_refused(fitted_strings: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match="without mu|do not predict mu"):
        fitted_strings[name].predict_mu(TEST[0])


# ---------------------------------------------------------------- (b) saving
@pytest.mark.parametrize("name", LEARNERS)
def test_save_load_round_trip_gives_equal_predictions(fitted: dict[str, Any], fitted_strings: dict[str, Any],
                                                      tmp_path: Path, name: str) -> None:
    X = TEST[0]
    for k, clf in enumerate((fitted[name], fitted_strings[name])):
        clf.save(tmp_path / f"m{k}")
        back = load_model(tmp_path / f"m{k}")
        assert type(back) is type(clf) and back.classes_.tolist() == clf.classes_.tolist()
        np.testing.assert_array_equal(back.predict_proba(X), clf.predict_proba(X))
        np.testing.assert_array_equal(back.predict(X), clf.predict(X))
        if k == 0:
            np.testing.assert_array_equal(back.predict_mu(X), clf.predict_mu(X))
        assert back.n_features_in_ == clf.n_features_in_
    files = {p.name for p in (tmp_path / "m0").rglob("*") if p.is_file()}
    assert not {f for f in files if f.endswith((".pkl", ".pickle", ".joblib"))}
    with pytest.raises(FileExistsError):
        fitted[name].save(tmp_path / "m0")  # never overwritten silently


def test_lightgbm_is_saved_as_text_and_refuses_an_edited_file(fitted: dict[str, Any], tmp_path: Path) -> None:
    clf = fitted["lightgbm"]
    clf.save(tmp_path / "m")
    text = (tmp_path / "m" / "booster.txt").read_text()
    assert text.startswith("tree") and "Tree=0" in text
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert doc["kind"] == "lightgbm_classifier" and doc["feature_pipeline"]["features"] == "both"
    (tmp_path / "m" / "booster.txt").write_text(text.replace("Tree=0", "Tree=9", 1))
    with pytest.raises(ValueError, match="booster.txt: changed since the model was saved"):
        load_model(tmp_path / "m")


def test_lightgbm_stops_early_on_validation_windows() -> None:
    X, y, mu = TRAIN
    clf = LightGBMClassifier(n_estimators=400, learning_rate=0.3, early_stopping_rounds=5).fit(
        X, y, mu=mu, validation_data=VAL)
    assert clf.best_iteration_ < 400 and clf.booster_.current_iteration() == clf.best_iteration_
    assert clf.mu_best_iteration_ < 400
    full = LightGBMClassifier(n_estimators=20).fit(X, y)  # no validation: every round
    assert full.best_iteration_ == 20 == full.booster_.current_iteration()


def test_ensemble_folder_holds_one_saved_model_per_member(fitted: dict[str, Any], tmp_path: Path) -> None:
    fitted["ensemble"].save(tmp_path / "e")
    doc = json.loads((tmp_path / "e" / "model.json").read_text())
    assert [m["kind"] for m in doc["members"]] == ["logistic_window_classifier", "lightgbm_classifier"]
    for m in doc["members"]:
        assert (tmp_path / "e" / m["folder"] / "model.json").is_file()
    assert "members/01/booster.txt" in doc["files"]  # checksummed by the ensemble's model.json too


def test_ensemble_of_normalised_members_loads_as_a_bundle(tmp_path: Path) -> None:
    from roadsurface.models.bundle import load_bundle

    X, y, mu = TRAIN
    norm = Normaliser("zscore").fit_array(to_si(X.reshape(-1, 15).astype(np.float64)))
    Xn = norm.transform(to_si(X.astype(np.float64)))
    ens = EnsembleClassifier([LogisticWindowClassifier(normaliser=norm), MajorityClassifier(normaliser=norm)])
    ens.fit(Xn, y)
    ens.save(tmp_path / "e")
    b = load_bundle(tmp_path / "e")
    assert isinstance(b.model, EnsembleClassifier) and b.normaliser is b.model.members_[0].normaliser
    np.testing.assert_array_equal(b.normaliser.scale_, norm.scale_)
    np.testing.assert_array_equal(b.model.predict_proba(Xn[:5]), ens.predict_proba(Xn[:5]))


def test_kind_modules_register_every_zoo_kind() -> None:
    kinds = {k: v for k, v in KIND_MODULES.items() if v.startswith("zoo.")}
    assert len(kinds) == 6
    for kind, module in kinds.items():
        importlib.import_module(f"roadsurface.models.{module}")
        assert getattr(_REGISTRY[kind], "_model_kind", None) == kind


# ---------------------------------------------------------------- numerics against scikit-learn
def test_logistic_equals_scaler_plus_sklearn_logistic_regression_and_ridge(fitted: dict[str, Any]) -> None:
    clf = fitted["logistic"]
    X, y, mu = TRAIN
    assert clf.pipeline_ is not None
    F = clf.pipeline_.tabular(to_si(X.astype(np.float64))).astype(np.float64)
    sc = StandardScaler().fit(F)
    ref = LogisticRegression(max_iter=2000).fit(sc.transform(F), y)
    Ft = clf.pipeline_.tabular(to_si(TEST[0].astype(np.float64))).astype(np.float64)
    # equal to lbfgs's tolerance (the scalers differ in the last bits, so the iterates do)
    np.testing.assert_allclose(clf.predict_proba(TEST[0]), ref.predict_proba(sc.transform(Ft)), atol=1e-4)
    ridge = Ridge(alpha=1.0).fit(sc.transform(F), mu)
    np.testing.assert_allclose(clf.predict_mu(TEST[0]), ridge.predict(sc.transform(Ft)), atol=1e-6)


def test_a_normaliser_is_undone_and_saved(tmp_path: Path) -> None:
    X, y, mu = TRAIN
    norm = Normaliser("zscore").fit_array(to_si(X.reshape(-1, 15).astype(np.float64)))
    Xn = norm.transform(to_si(X.astype(np.float64)))
    raw = LogisticWindowClassifier().fit(X, y, mu=mu)
    normed = LogisticWindowClassifier(normaliser=norm).fit(Xn, y, mu=mu)
    Xt = norm.transform(to_si(TEST[0].astype(np.float64)))
    np.testing.assert_allclose(normed.predict_proba(Xt), raw.predict_proba(TEST[0]), atol=1e-3)
    normed.save(tmp_path / "m")
    back = load_model(tmp_path / "m")
    assert isinstance(back.normaliser, Normaliser)
    np.testing.assert_array_equal(back.normaliser.offset_, norm.offset_)
    np.testing.assert_array_equal(back.predict_proba(Xt), normed.predict_proba(Xt))


def test_flattened_windows_equal_3d_windows(fitted: dict[str, Any]) -> None:
    X = TEST[0]
    for name in ("logistic", "cnn"):
        clf = fitted[name]
        np.testing.assert_array_equal(clf.predict_proba(X.reshape(len(X), -1)), clf.predict_proba(X))
        assert clf.n_features_in_ == 15 and clf.window_ == 10


# ---------------------------------------------------------------- ensemble
def test_ensemble_is_the_weighted_mean_of_its_members(fitted: dict[str, Any]) -> None:
    ens = fitted["ensemble"]
    X = TEST[0]
    a, b = ens.members_
    np.testing.assert_allclose(ens.predict_proba(X), (a.predict_proba(X) + 2 * b.predict_proba(X)) / 3, atol=1e-12)
    np.testing.assert_allclose(ens.predict_mu(X), (a.predict_mu(X) + 2 * b.predict_mu(X)) / 3, atol=1e-12)
    assert not hasattr(ens.members[0], "classes_")  # the unfitted parameters were cloned, not fitted


def test_ensemble_keeps_fitted_members_and_checks_their_classes(fitted: dict[str, Any],
                                                                fitted_strings: dict[str, Any]) -> None:
    X, y, _ = TRAIN
    lr = fitted["logistic"]
    ens = EnsembleClassifier([lr, MajorityClassifier()]).fit(X, y)
    assert ens.members_[0] is lr
    with pytest.raises(ValueError, match=r"member 1 \(LogisticWindowClassifier\) has classes \['dry', 'ice', 'wet'\]"):
        EnsembleClassifier([lr, fitted_strings["logistic"]]).fit(X, y)
    with pytest.raises(ValueError, match=r"members 1 \(MajorityClassifier\) do not predict mu"):
        ens.predict_mu(X)
    with pytest.raises(ValueError, match="2 weights for 1 members"):
        EnsembleClassifier([lr], weights=[1, 2]).fit(X, y)


# ---------------------------------------------------------------- CNN
def test_cnn_is_deterministic_and_window_length_is_free() -> None:
    X, y, mu = windows(60, W=30, seed=3)
    kw: dict[str, Any] = dict(channels=(4, 4), kernel_size=5, epochs=2, batch_size=32)
    a, b = CNN1DClassifier(**kw).fit(X, y, mu=mu), CNN1DClassifier(**kw).fit(X, y, mu=mu)
    c = CNN1DClassifier(random_state=1, **kw).fit(X, y, mu=mu)
    for k, v in a.network_.state_dict().items():
        assert np.array_equal(v.numpy(), b.network_.state_dict()[k].numpy())
    assert not np.array_equal(a.predict_proba(X), c.predict_proba(X))
    assert a.window_ == 30 and a.min_window() == 9 and a.predict_mu(X).shape == (60,)


def test_cnn_restores_the_best_validation_epoch(fitted: dict[str, Any]) -> None:
    clf = fitted["cnn"]
    h = clf.history_
    assert len(h["val_accuracy"]) == clf.n_epochs_
    best = max(range(clf.n_epochs_), key=lambda i: (h["val_accuracy"][i], -h["val_loss"][i]))
    assert clf.best_epoch_ == best + 1
    assert clf.score(VAL[0], VAL[1]) == pytest.approx(h["val_accuracy"][best])


# ---------------------------------------------------------------- baselines
def test_majority_predicts_the_training_shares_and_mean_mu(tmp_path: Path) -> None:
    X, y, mu = TRAIN
    clf = MajorityClassifier().fit(X, y, mu=mu)
    shares = np.bincount(y) / len(y)
    np.testing.assert_allclose(clf.predict_proba(TEST[0]), np.tile(shares, (len(TEST[0]), 1)))
    assert (clf.predict(TEST[0]) == np.argmax(shares)).all()
    np.testing.assert_allclose(clf.predict_mu(TEST[0]), mu.mean())
    clf.save(tmp_path / "m")
    back = load_model(tmp_path / "m")
    np.testing.assert_array_equal(back.predict_proba(TEST[0]), clf.predict_proba(TEST[0]))
    assert back.predict_mu(TEST[0][:1])[0] == clf.predict_mu(TEST[0][:1])[0]


def test_speed_only_sees_speed_and_nothing_else(tmp_path: Path) -> None:
    Xs, ys, mus = windows(300, seed=4, speed_by_class=True)
    Xst, yst, must = windows(150, seed=5, speed_by_class=True)
    clf = SpeedOnlyClassifier().fit(Xs, NAMES[ys], mu=mus)
    assert np.mean(clf.predict(Xst) == NAMES[yst]) > 0.9
    assert rmse(clf.predict_mu(Xst), must) < 0.3 * must.std()
    # the coefficients are on (mean, max) Vx_SM in km/h: undo the standardisation by hand
    v = Xst[:, :, IDX["Vx_SM"]].astype(np.float64)
    Z = (np.column_stack([v.mean(1), v.max(1)]) - clf.scaler_mean_) / clf.scaler_scale_
    np.testing.assert_allclose(clf.scaler_mean_, [Xs[:, :, 13].mean(), Xs[:, :, 13].max(1).mean()], rtol=1e-5)
    z = Z @ clf.coef_.T + clf.intercept_
    assert (clf.classes_[z.argmax(1)] == clf.predict(Xst)).all()
    clf.save(tmp_path / "m")
    np.testing.assert_array_equal(load_model(tmp_path / "m").predict_proba(Xst), clf.predict_proba(Xst))
    # on the slip data speed says nothing
    blind = SpeedOnlyClassifier().fit(TRAIN[0], TRAIN[1])
    assert blind.score(TEST[0], TEST[1]) < 0.5


def test_speed_only_needs_named_channels() -> None:
    with pytest.raises(ValueError, match="SpeedOnlyClassifier: X has 4 columns, not windows of the 15 channels"):
        SpeedOnlyClassifier().fit(np.zeros((6, 4)), [0, 1, 2, 0, 1, 2])


# ---------------------------------------------------------------- (e) bad input and API
ALL = [LogisticWindowClassifier, LightGBMClassifier, CNN1DClassifier, MajorityClassifier, SpeedOnlyClassifier]


@pytest.mark.parametrize("cls", [LogisticWindowClassifier, LightGBMClassifier, CNN1DClassifier])
def test_unsupported_feature_set_names_model_and_feature(cls: type) -> None:
    X, y, _ = windows(12, seed=6)
    with pytest.raises(ValueError, match=rf"{cls.__name__}.*features='slips'"):
        cls(features="slips").fit(X, y)
    with pytest.raises(ValueError, match=rf"{cls.__name__}\(features='derived'\): derived features need windows"):
        cls(features="derived").fit(np.zeros((12, 4)), y)


@pytest.mark.parametrize("cls", ALL)
def test_wrong_channel_count_names_the_model_and_channels(cls: type) -> None:
    X, y, _ = windows(12, seed=6)
    with pytest.raises(ValueError, match=rf"{cls.__name__}: X windows have 14 channels"):
        cls().fit(X[:, :, :14], y)
    clf = MajorityClassifier().fit(X, y) if cls is MajorityClassifier else None
    if clf is not None:
        with pytest.raises(ValueError, match="X has 14 features, but MajorityClassifier is expecting 15"):
            clf.predict(X[:, 0, :14])


@pytest.mark.parametrize("cls", ALL)
def test_unfitted_models_raise_not_fitted(cls: type) -> None:
    with pytest.raises(NotFittedError, match=f"this {cls.__name__} is not fitted yet"):
        cls().predict_proba(TEST[0])
    with pytest.raises(NotFittedError):
        cls().predict_mu(TEST[0])


def test_cnn_refuses_windows_shorter_than_its_receptive_field(fitted: dict[str, Any]) -> None:
    X, y, _ = windows(12, W=2, seed=6)
    with pytest.raises(ValueError, match="CNN1DClassifier: windows of length 2 are shorter than the network's "
                                         "receptive field of 5 samples"):
        CNN1DClassifier().fit(X, y)
    with pytest.raises(ValueError, match="X has 15 features, but CNN1DClassifier is expecting 15 features as "
                                         r"input: X has shape \(12, 2, 15\), the model was fitted on windows of 10"):
        fitted["cnn"].predict(X)


def test_bad_mu_and_validation_data_are_named() -> None:
    X, y, mu = windows(12, seed=6)
    bad = mu.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match=r"LogisticWindowClassifier: mu\[3\] is nan"):
        LogisticWindowClassifier().fit(X, y, mu=bad)
    with pytest.raises(ValueError, match=r"LightGBMClassifier: validation y has label 7"):
        LightGBMClassifier().fit(X, y, validation_data=(X, np.full(12, 7)))
    with pytest.raises(ValueError, match=r"CNN1DClassifier: validation X has samples of shape \(5, 15\)"):
        CNN1DClassifier().fit(X, y, validation_data=(X[:, :5], y))


@pytest.mark.parametrize("name", LEARNERS)
def test_clone_and_no_inference_state(fitted: dict[str, Any], name: str) -> None:
    clf = fitted[name]
    twin = clone(clf)
    assert not hasattr(twin, "classes_")
    assert repr(twin.get_params(deep=False)) == repr(clf.get_params(deep=False)) or name == "ensemble"
    before = set(vars(clf))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        clf.predict_proba(TEST[0][:3])
    assert set(vars(clf)) == before
    assert all(k.endswith("_") or k in clf.get_params(deep=False) for k in vars(clf))
