"""Tests of roadsurface.models.neural: the cell, the networks and the estimators."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from sklearn.exceptions import NotFittedError

from roadsurface._io import OutputExistsError
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.models import ModelFileError, load_model
from roadsurface.models.neural import (
    PRESETS,
    LSTMClassifier,
    LSTMLayer,
    LSTMNetwork,
    LSTMRegressor,
    numpy_forward,
    numpy_weights,
)


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def separable_windows(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """3-class windows (n, 10, 15): a fixed random time-channel template per class plus noise."""
    rng = np.random.default_rng(seed)
    templates = np.random.default_rng(100).normal(size=(3, 10, 15))
    y = rng.integers(0, 3, n)
    X = 0.5 * templates[y] + 0.5 * rng.normal(size=(n, 10, 15))
    return X.astype(np.float32), y


@pytest.fixture(scope="module")
def fitted() -> tuple[LSTMClassifier, np.ndarray, np.ndarray]:
    torch.set_num_threads(1)
    X, y = separable_windows(900)
    clf = LSTMClassifier(hidden_sizes=(24, 12), dropout=0.1, l1=1e-5, preset="fast", epochs=12,
                         batch_size=32, learning_rate=1e-2, random_state=0)
    clf.fit(X[:600], y[:600], validation_data=(X[600:750], y[600:750]))
    return clf, X[750:], y[750:]


# ------------------------------------------------------------------ the cell


def test_custom_cell_tanh_equals_torch_lstm() -> None:
    torch.manual_seed(1)
    ref = torch.nn.LSTM(7, 9, batch_first=True)
    cell = LSTMLayer(7, 9, "tanh")
    with torch.no_grad():
        for p in ref.parameters():
            p.uniform_(-0.6, 0.6)
        cell.weight_ih.copy_(ref.weight_ih_l0)
        cell.weight_hh.copy_(ref.weight_hh_l0)
        cell.bias.copy_(ref.bias_ih_l0 + ref.bias_hh_l0)
        x = torch.randn(5, 10, 7)
        seq_ref, (h_ref, _) = ref(x)
        seq = cell(x, return_sequences=True)
        last = cell(x, return_sequences=False)
    assert torch.allclose(seq, seq_ref, atol=1e-6, rtol=0)
    assert torch.allclose(last, h_ref[0], atol=1e-6, rtol=0)


def test_relu_cell_follows_the_equations() -> None:
    """Eqs. 3.12-3.17 with ReLU for g and the cell output, evaluated by hand in float64."""
    torch.manual_seed(2)
    cell = LSTMLayer(4, 3, "relu")
    x = torch.randn(2, 6, 4)
    with torch.no_grad():
        out = cell(x).double().numpy()
    w_ih = cell.weight_ih.detach().double().numpy()
    w_hh = cell.weight_hh.detach().double().numpy()
    b = cell.bias.detach().double().numpy()
    sig = lambda z: 1.0 / (1.0 + np.exp(-z))  # noqa: E731
    for n in range(2):
        h = np.zeros(3)
        c = np.zeros(3)
        for t in range(6):
            z = w_ih @ x[n, t].double().numpy() + w_hh @ h + b
            i, f, g, o = sig(z[0:3]), sig(z[3:6]), np.maximum(z[6:9], 0), sig(z[9:12])
            c = f * c + i * g
            h = o * np.maximum(c, 0)
            np.testing.assert_allclose(out[n, t], h, atol=1e-6)


def test_tanh_network_uses_fused_lstm_and_equals_custom_cells() -> None:
    torch.manual_seed(3)
    fused = LSTMNetwork(5, (6, 4), 3, "tanh").eval()
    assert all(isinstance(m, torch.nn.LSTM) for m in fused.lstm_layers)
    custom = LSTMNetwork(5, (6, 4), 3, "relu").eval()
    with torch.no_grad():
        for lay, ref in zip(custom.lstm_layers, fused.lstm_layers, strict=True):
            lay.activation = "tanh"
            lay.weight_ih.copy_(ref.weight_ih_l0)
            lay.weight_hh.copy_(ref.weight_hh_l0)
            lay.bias.copy_(ref.bias_ih_l0 + ref.bias_hh_l0)
        custom.head.load_state_dict(fused.head.state_dict())
        x = torch.randn(8, 10, 5)
        assert torch.allclose(custom(x), fused(x), atol=1e-6, rtol=0)


def test_keras_initialisation() -> None:
    torch.manual_seed(4)
    layer = LSTMLayer(15, 20)
    hs = 20
    b = layer.bias.detach()
    assert torch.all(b[hs : 2 * hs] == 1) and torch.all(b[:hs] == 0) and torch.all(b[2 * hs :] == 0)
    w = layer.weight_hh.detach()  # (4H, H) with orthonormal columns
    assert torch.allclose(w.T @ w, torch.eye(hs), atol=1e-5)
    assert float(layer.weight_ih.detach().abs().max()) <= np.sqrt(6 / (15 + 4 * hs))


@pytest.mark.parametrize("act", ["relu", "tanh"])
def test_numpy_forward_equals_torch(act: str) -> None:
    torch.manual_seed(5)
    net = LSTMNetwork(15, (13, 7, 9), 3, act, dropout=0.5).eval()
    x = np.random.default_rng(0).normal(size=(3, 10, 15)).astype(np.float32)
    layers, head = numpy_weights(net)
    with torch.inference_mode():
        ref = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(numpy_forward(layers, head, x, act), ref, atol=1e-5)


# ------------------------------------------------------------------ classifier


def test_classifier_learns_separable_windows(fitted: tuple[LSTMClassifier, np.ndarray, np.ndarray]) -> None:
    clf, X_test, y_test = fitted
    assert clf.score(X_test, y_test) >= 0.98
    proba = clf.predict_proba(X_test)
    assert proba.shape == (len(X_test), 3)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-5)
    # predict runs ONNX Runtime; it agrees with PyTorch, and so do the fallbacks
    with torch.inference_mode():
        ref = torch.softmax(clf.network_(torch.from_numpy(X_test)), dim=1).numpy()
    np.testing.assert_allclose(proba, ref, atol=1e-5)
    np.testing.assert_allclose(clf.predict_proba(X_test[:1]), ref[:1], atol=1e-5)
    assert clf.predict(X_test[:1])[0] == clf.predict(X_test)[0]
    cache = clf._inference_cache
    session = cache.session
    cache.session = False  # as without onnxruntime: NumPy for <= 8 windows, PyTorch beyond
    try:
        np.testing.assert_allclose(clf.predict_proba(X_test[:3]), ref[:3], atol=1e-5)
        np.testing.assert_allclose(clf.predict_proba(X_test), ref, atol=1e-6)
    finally:
        cache.session = session


def test_history_and_training_record(fitted: tuple[LSTMClassifier, np.ndarray, np.ndarray]) -> None:
    clf = fitted[0]
    n = clf.n_epochs_
    for key in ("loss", "accuracy", "val_loss", "val_accuracy", "lr", "seconds"):
        assert len(clf.history_[key]) == n
    assert clf.train_seconds_ > 0
    assert clf.best_score_["val_accuracy"] == max(clf.history_["val_accuracy"])
    # one-cycle schedule: the rate rises then falls
    lr = clf.history_["lr"]
    assert max(lr) > lr[0]


def test_same_seed_same_weights_other_seed_differs() -> None:
    X, y = separable_windows(90, seed=1)
    kw = dict(hidden_sizes=(6,), dropout=0.3, epochs=2, batch_size=16, preset="thesis")
    a = LSTMClassifier(random_state=7, **kw).fit(X, y)
    b = LSTMClassifier(random_state=7, **kw).fit(X, y)
    c = LSTMClassifier(random_state=8, **kw).fit(X, y)
    sa, sb, sc = (m.network_.state_dict() for m in (a, b, c))
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)


def test_thesis_preset_is_the_papers_schedule() -> None:
    p = PRESETS["thesis"]
    assert (p.epochs, p.batch_size, p.learning_rate, p.schedule, p.patience, p.grad_clip) == (
        100, 15, 1e-3, "constant", None, None)
    clf = LSTMClassifier(preset="thesis", epochs=3)
    assert clf.resolved_training().epochs == 3 and clf.resolved_training().batch_size == 15
    with pytest.raises(ValueError, match="preset"):
        LSTMClassifier(preset="turbo").resolved_training()


def test_early_stopping_restores_best_and_checkpoints(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    X = rng.normal(size=(120, 10, 15)).astype(np.float32)
    y = rng.integers(0, 3, 120)  # random labels: validation stops improving quickly
    clf = LSTMClassifier(hidden_sizes=(8,), preset="fast", epochs=60, patience=3, batch_size=32,
                         checkpoint_dir=str(tmp_path / "ckpt"))
    clf.fit(X[:80], y[:80], validation_data=(X[80:], y[80:]))
    assert clf.stopped_early_ and clf.n_epochs_ < 60
    assert clf.n_epochs_ - clf.best_epoch_ == 3
    assert clf.score(X[80:], y[80:]) == pytest.approx(clf.best_score_["val_accuracy"])
    saved = load_file(str(tmp_path / "ckpt" / "best.safetensors"))
    state = clf.network_.state_dict()
    assert all(torch.equal(saved[k], state[k]) for k in state)
    note = json.loads((tmp_path / "ckpt" / "best.json").read_text())
    assert note["epoch"] == clf.best_epoch_


def test_bad_input_is_named() -> None:
    X, y = separable_windows(30)
    with pytest.raises(ValueError, match=r"shape \(n, W, C\) or features \(n, d\)"):
        LSTMClassifier(epochs=1).fit(X[..., None], y)
    Xn = X.copy()
    Xn[4, 2, 7] = np.nan
    with pytest.raises(ValueError, match="window 4, step 2, channel 7"):
        LSTMClassifier(epochs=1).fit(Xn, y)
    with pytest.raises(ValueError, match="dropout"):
        LSTMClassifier(dropout=1.5, epochs=1).fit(X, y)
    with pytest.raises(ValueError, match=r"y must have shape \(30,\)"):
        LSTMClassifier(epochs=1).fit(X, y[:5])
    with pytest.raises(NotFittedError, match="not fitted"):
        LSTMClassifier().predict(X)
    clf = LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None).fit(X, y)
    with pytest.raises(ValueError, match="fitted on"):
        clf.predict(X[:, :5])


# ------------------------------------------------------------------ persistence


def test_save_load_identical_predictions(tmp_path: Path, fitted: tuple[LSTMClassifier, np.ndarray, np.ndarray]) -> None:
    clf, X_test, _ = fitted
    size = clf.save(tmp_path / "m")
    assert size == sum(p.stat().st_size for p in (tmp_path / "m").iterdir())
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert doc["kind"] == "lstm_classifier" and doc["channels"] == list(CHANNEL_NAMES)
    back = load_model(tmp_path / "m")
    assert isinstance(back, LSTMClassifier)
    np.testing.assert_array_equal(back.predict_proba(X_test), clf.predict_proba(X_test))
    np.testing.assert_array_equal(back.predict(X_test[:1]), clf.predict(X_test[:1]))
    assert back.get_params() == {**clf.get_params(), "hidden_sizes": list(clf.hidden_sizes)}
    assert back.history_.keys() == clf.history_.keys()
    for key, values in clf.history_.items():
        assert back.history_[key] == pytest.approx(values)
    with pytest.raises(OutputExistsError):
        clf.save(tmp_path / "m")
    assert clf.save(tmp_path / "m", force=True) == size


@pytest.fixture()
def saved(tmp_path: Path, fitted: tuple[LSTMClassifier, np.ndarray, np.ndarray]) -> Path:
    folder = tmp_path / "model"
    fitted[0].save(folder)
    return folder


def _edit_doc(folder: Path, **changes: object) -> None:
    path = folder / "model.json"
    doc = json.loads(path.read_text())
    doc.update(changes)
    path.write_text(json.dumps(doc))


def test_truncated_weights_give_clear_error(saved: Path) -> None:
    w = saved / "weights.safetensors"
    w.write_bytes(w.read_bytes()[:100])
    with pytest.raises(ModelFileError, match="weights.safetensors: changed since the model was saved"):
        load_model(saved)


def test_unreadable_weights_give_clear_error(saved: Path) -> None:
    import hashlib

    w = saved / "weights.safetensors"
    junk = b"not a safetensors file"
    w.write_bytes(junk)
    doc = json.loads((saved / "model.json").read_text())
    sha = hashlib.sha256(junk).hexdigest()
    files = {**doc["files"], "weights.safetensors": {"sha256": sha, "bytes": len(junk)}}
    _edit_doc(saved, weights={**doc["weights"], "sha256": sha}, files=files)
    with pytest.raises(ModelFileError, match="not a readable safetensors"):
        load_model(saved)


def test_missing_weights(saved: Path) -> None:
    (saved / "weights.safetensors").unlink()
    with pytest.raises(ModelFileError, match="weights.safetensors: missing"):
        load_model(saved)


def test_mismatched_architecture(saved: Path) -> None:
    doc = json.loads((saved / "model.json").read_text())
    _edit_doc(saved, config={**doc["config"], "hidden_sizes": [24, 13]})
    with pytest.raises(ModelFileError, match="do not fit the saved architecture"):
        load_model(saved)


def test_mismatched_channels(saved: Path) -> None:
    channels = list(CHANNEL_NAMES)
    channels[0], channels[1] = channels[1], channels[0]
    _edit_doc(saved, channels=channels)
    with pytest.raises(ModelFileError, match="trained on channels"):
        load_model(saved)


def test_other_format_version_or_garbage(saved: Path) -> None:
    _edit_doc(saved, lstm_format=99)
    with pytest.raises(ModelFileError, match="LSTM format 99"):
        load_model(saved)
    (saved / "model.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(saved)


def test_unknown_config_key(saved: Path) -> None:
    doc = json.loads((saved / "model.json").read_text())
    _edit_doc(saved, config={**doc["config"], "warp_drive": True})
    with pytest.raises(ModelFileError, match="unknown config keys"):
        load_model(saved)


# ------------------------------------------------------------------ regressor


def test_regressor_fits_a_simple_target(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(600, 10, 3)).astype(np.float32)
    y = 3.0 * X[:, :, 0].mean(axis=1) - 2.0 * X[:, -1, 1] + 5.0  # depends on the whole window
    reg = LSTMRegressor(hidden_sizes=(10, 10), epochs=40, batch_size=32, preset="fast",
                        learning_rate=1e-2, patience=None, feature_names=["theta", "x", "V"])
    reg.fit(X[:500], y[:500], validation_data=(X[500:], y[500:]))
    assert reg.score(X[500:], y[500:]) > 0.95
    pred = reg.predict(X[500:])
    assert pred.shape == (100,)
    reg.save(tmp_path / "reg")
    back = load_model(tmp_path / "reg")
    assert isinstance(back, LSTMRegressor)
    np.testing.assert_array_equal(back.predict(X[500:]), pred)
    assert list(back.feature_names_in_) == ["theta", "x", "V"]
    with pytest.raises(ValueError, match="feature_names has 2 names"):
        LSTMRegressor(epochs=1, feature_names=["a", "b"]).fit(X[:20], y[:20])


def test_regressor_defaults_are_table_3_4() -> None:
    reg = LSTMRegressor()
    assert tuple(reg.hidden_sizes) == (10, 10) and reg.cell_activation == "relu"
    assert reg.dropout == 0.0 and reg.l1 == 0.0
    assert reg.resolved_training().epochs == 100 and reg.resolved_training().batch_size == 15


def test_normaliser_is_saved_with_the_model(tmp_path: Path) -> None:
    from roadsurface.data.windows import Normaliser

    X, y = separable_windows(40)
    norm = Normaliser("thesis").fit_array(np.random.default_rng(0).normal(size=(50, 15)))
    clf = LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None, normaliser=norm).fit(X, y)
    clf.save(tmp_path / "m")
    assert (tmp_path / "m" / "normaliser.json").exists()
    back = load_model(tmp_path / "m")
    np.testing.assert_array_equal(back.normaliser.offset_, norm.offset_)
    np.testing.assert_array_equal(back.normaliser.scale_, norm.scale_)


def test_thread_setting_is_restored() -> None:
    X, y = separable_windows(40)
    before = torch.get_num_threads()
    LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None, num_threads=2).fit(X, y)
    assert torch.get_num_threads() == before


# ------------------------------------------------------------------ scikit-learn input rules


def test_2d_input_is_windows_of_one_step() -> None:
    rng = np.random.default_rng(0)
    X2 = rng.normal(size=(40, 4)).astype(np.float32)
    y = np.arange(40) % 2
    clf = LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None).fit(X2, y)
    assert (clf.window_, clf.n_features_in_) == (1, 4)
    np.testing.assert_array_equal(clf.predict_proba(X2), clf.predict_proba(X2[:, None, :]))
    ref = LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None).fit(X2[:, None, :], y)
    np.testing.assert_array_equal(ref.predict_proba(X2), clf.predict_proba(X2))
    with pytest.raises(ValueError, match="X has 3 features, but LSTMClassifier is expecting 4"):
        clf.predict(X2[:, :3])
    X3, y3 = separable_windows(30)
    windowed = LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None).fit(X3, y3)
    with pytest.raises(ValueError, match=r"fitted on windows of shape \(10, 15\)"):
        windowed.predict(X3[:, 0, :])


def test_any_labels_classes_are_sorted_unique(tmp_path: Path) -> None:
    X, y = separable_windows(60)
    names = np.array(["ice", "wet", "dry"])[y]
    clf = LSTMClassifier(hidden_sizes=(6,), epochs=2, patience=None).fit(X, names)
    assert clf.classes_.tolist() == ["dry", "ice", "wet"]
    assert set(clf.predict(X)) <= {"dry", "ice", "wet"}
    clf.save(tmp_path / "m")
    back = load_model(tmp_path / "m")
    assert back.classes_.tolist() == ["dry", "ice", "wet"]
    np.testing.assert_array_equal(back.predict(X), clf.predict(X))
    two = LSTMClassifier(hidden_sizes=(6,), epochs=1, patience=None).fit(X, np.where(y == 1, 2, y))
    assert two.classes_.tolist() == [0, 2] and two.classes_.dtype == np.int64
    assert two.predict_proba(X[:3]).shape == (3, 2)
    with pytest.raises(ValueError, match="Unknown label type"):
        LSTMClassifier(epochs=1).fit(X, y + 0.5)


def test_prediction_leaves_state_unchanged_and_copies_work() -> None:
    import copy
    import pickle

    from sklearn.base import clone

    X, y = separable_windows(40)
    clf = LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None).fit(X, y)
    before = dict(clf.__dict__)
    p = clf.predict_proba(X)  # builds the ONNX Runtime session
    assert clf.__dict__ == before and clf._inference_cache.session is not None
    for other in (pickle.loads(pickle.dumps(clf)), copy.deepcopy(clf)):
        assert other._inference_cache.session is None
        np.testing.assert_array_equal(other.predict_proba(X), p)
    assert clone(clf).get_params() == clf.get_params()
    assert not hasattr(clone(clf), "network_")
