"""Models fitted from lazily read windows equal (or, with a block shuffle, match) the in-memory fits."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.run_folders import read_runs, write_runs
from roadsurface.data.run_metadata import RunMetadata
from roadsurface.data.runs import Run
from roadsurface.data.window_stream import WindowSource, stream_protocol
from roadsurface.data.windows import protocol_datasets
from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier
from roadsurface.models.neural import LSTMClassifier

SURFACES = ("ice", "wet", "dry")
SMALL: dict[str, Any] = {"hidden_sizes": (8,), "batch_size": 32, "random_state": 1, "preset": "fast"}


def _run(run_id: str, n: int, surface: str, seed: int) -> Run:
    """Random-walk channels whose level tells the surface (offset 0, 3, 6): a learnable toy problem."""
    rng = np.random.default_rng(seed)
    level = 3.0 * SURFACES.index(surface)
    data = {"time": np.arange(n) * 0.1}
    for i, c in enumerate(CHANNEL_NAMES):
        data[c] = level + np.cumsum(rng.normal(0, 0.3, n)) + i
    return Run(RunMetadata(run_id, surface=surface, split="trainval", source="test"), pd.DataFrame(data))


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("fit") / "runs"
    write_runs([_run(f"r{i:02d}", 30 + 4 * i, SURFACES[i % 3], i) for i in range(12)], root)
    return root


@pytest.fixture(scope="module")
def mem(folder):
    return protocol_datasets(read_runs(folder), "minmax", 10, 0.25, 3)


def _weights(clf: LSTMClassifier) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy() for k, v in clf.network_.state_dict().items()}


def test_streamed_lstm_equals_in_memory_fit_with_the_same_seed(folder, mem):
    st = stream_protocol(folder, "minmax", 10, 0.25, 3)  # minmax: bit-identical windows
    a = LSTMClassifier(epochs=3, **SMALL).fit(mem.train.X, mem.train.surface,
                                              validation_data=(mem.val.X, mem.val.surface))
    b = LSTMClassifier(epochs=3, **SMALL).fit_stream(st.train, st.val)
    wa, wb = _weights(a), _weights(b)
    for k in wa:
        np.testing.assert_allclose(wb[k], wa[k], rtol=0, atol=1e-6)
    for key in ("loss", "accuracy", "val_loss", "val_accuracy"):
        np.testing.assert_allclose(b.history_[key], a.history_[key], rtol=1e-6)
    np.testing.assert_allclose(b.predict_proba_stream(st.val), a.predict_proba(mem.val.X), atol=1e-6)
    assert st.cache.decodes == 2  # one slab of training, one of validation runs, for all epochs


def test_streamed_lstm_holds_out_the_same_windows_without_validation(folder, mem):
    st = stream_protocol(folder, "minmax", 10, 0.25, 3)
    a = LSTMClassifier(epochs=2, **SMALL).fit(mem.train.X, mem.train.surface)
    b = LSTMClassifier(epochs=2, **SMALL).fit_stream(st.train)
    np.testing.assert_allclose(b.history_["val_loss"], a.history_["val_loss"], rtol=1e-6)


def test_block_shuffle_sees_every_window_once_per_epoch_and_learns_as_well(folder, mem, monkeypatch):
    budget = 2 * 260 * 60  # half holds 260 samples: the training runs (about 470 samples) span two slabs
    st = stream_protocol(folder, "minmax", 10, 0.25, 3, memory_budget_bytes=budget)
    assert len(st.train.plan(np.random.default_rng(0).permutation).groups) == 2
    seen: list[np.ndarray] = []
    original = WindowSource.epoch_batches

    def recording(self, batch_size, permute=None):  # type: ignore[no-untyped-def]
        for X, pos in original(self, batch_size, permute):
            if self is st.train:
                seen.append(pos)
            yield X, pos

    monkeypatch.setattr(WindowSource, "epoch_batches", recording)
    epochs = 8
    b = LSTMClassifier(epochs=epochs, **SMALL).fit_stream(st.train, st.val)
    a = LSTMClassifier(epochs=epochs, **SMALL).fit(mem.train.X, mem.train.surface,
                                                   validation_data=(mem.val.X, mem.val.surface))
    steps = -(-len(mem.train) // SMALL["batch_size"])
    assert len(seen) == epochs * steps
    for e in range(epochs):
        epoch_pos = np.concatenate(seen[e * steps : (e + 1) * steps])
        np.testing.assert_array_equal(np.sort(epoch_pos), np.arange(len(mem.train)))  # the window set, once
    assert st.cache.peak_bytes <= budget
    # the toy problem is separable by level: both orders learn it (chance is 1/3), to a like loss
    for clf in (a, b):
        assert clf.history_["loss"][-1] < 0.5 * clf.history_["loss"][0]
        assert clf.history_["val_accuracy"][-1] >= 0.7
    assert b.history_["loss"][-1] == pytest.approx(a.history_["loss"][-1], abs=0.1)


@pytest.mark.parametrize("use_mu", [True, False])
def test_nadaraya_watson_built_in_chunks_equals_in_memory(folder, use_mu):
    mem = protocol_datasets(read_runs(folder), "zscore", 10, 0.25, 3)
    st = stream_protocol(folder, "zscore", 10, 0.25, 3, normaliser=mem.normaliser)
    mu = {"mu": mem.train.mu} if use_mu else {}
    a = NadarayaWatsonClassifier(backend="brute").fit(
        mem.train.X, mem.train.surface, run_ids=mem.train.run_ids, times=mem.train.times, **mu)
    b = NadarayaWatsonClassifier(backend="brute").fit_stream(st.train, use_mu=use_mu, chunk_windows=60)
    assert b.X_train_.dtype == np.float32
    np.testing.assert_array_equal(b.X_train_, a.X_train_)
    np.testing.assert_array_equal(b.run_ids_, a.run_ids_)
    np.testing.assert_array_equal(b.times_, a.times_)
    np.testing.assert_array_equal(b.predict(mem.val.X), a.predict(mem.val.X))
    np.testing.assert_array_equal(b.predict_proba_stream(st.val), a.predict_proba(mem.val.X))
    if use_mu:
        np.testing.assert_array_equal(b.predict_mu_stream(st.val), a.predict_mu(mem.val.X))


def test_train_cli_stream_saves_the_in_memory_model(folder, tmp_path):
    args = ["train", "--model", "lstm", "--runs", str(folder), "--hidden-sizes", "8", "--epochs", "2",
            "--batch-size", "32", "--normalisation", "minmax", "--val-fraction", "0.25", "--no-progress"]
    env = {"COLUMNS": "200", "NO_COLOR": "1"}
    res_mem = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "mem")], env=env)
    res_st = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "st"), "--stream", "--memory-budget", "1"],
                                env=env)
    assert res_mem.exit_code == 0, res_mem.output
    assert res_st.exit_code == 0, res_st.output
    from roadsurface.workflows.fitting import load_saved

    m_mem, _, _, rec_mem = load_saved(tmp_path / "mem")
    m_st, _, _, rec_st = load_saved(tmp_path / "st")
    X = protocol_datasets(read_runs(folder), "minmax", 10, 0.25, 3).val.X
    np.testing.assert_allclose(m_st.predict_proba(X), m_mem.predict_proba(X), atol=1e-6)
    assert rec_st["streamed"] is True and rec_st["memory_budget_bytes"] == 2**20
    assert rec_st["n_train_windows"] == rec_mem["n_train_windows"]
    assert rec_st["calibration"]["temperature"] == pytest.approx(rec_mem["calibration"]["temperature"], rel=1e-6)


@pytest.mark.parametrize(("extra", "message"), [
    (["--model", "lightgbm", "--stream"], "--stream trains lstm and nw"),
    (["--model", "lstm", "--memory-budget", "64"], "add --stream"),
])
def test_train_cli_refuses_stream_options_it_cannot_honour(tmp_path, extra, message):
    res = CliRunner().invoke(app, ["train", "--runs", str(tmp_path), "--out", str(tmp_path / "m"), *extra],
                             env={"COLUMNS": "200", "NO_COLOR": "1"})
    assert res.exit_code == 2 and message in res.output
