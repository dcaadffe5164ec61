"""Data protocol of the pendulum study: initial states, normalisation (eqs. 3.28-3.30), noise, windows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roadsurface.pendulum.datasets import (
    INITIAL_STATE_BOX,
    TEST_INITIAL_STATE,
    DataConfig,
    MeasurementNormaliser,
    build_datasets,
    initial_states,
    make_windows,
)
from roadsurface.pendulum.dynamics import STATE_NAMES
from roadsurface.pendulum.study import StudyConfig, rmse


def test_windows_are_labelled_with_the_next_step() -> None:
    series = np.arange(500 * 3, dtype=float).reshape(500, 3)
    labels = np.arange(500, dtype=float) * 10
    times = np.arange(1, 501) * 1e-3
    X, y, t = make_windows(series, labels, times, 10)
    assert X.shape == (490, 10, 3) and y.shape == (490,)
    np.testing.assert_array_equal(X[0], series[0:10])
    np.testing.assert_array_equal(X[-1], series[489:499])
    assert y[0] == labels[10] and y[-1] == labels[499]  # sample i+1 after the window ending at i
    assert t[0] == pytest.approx(0.011) and t[-1] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="no window"):
        make_windows(series[:10], labels[:10], times[:10], 10)
    with pytest.raises(ValueError, match="one entry per sample"):
        make_windows(series, labels[:-1], times, 10)


def test_normaliser_is_the_printed_formula() -> None:
    train = np.array([[-0.1, -0.2, -10.0], [0.3, 0.2, 30.0], [0.1, 0.0, 10.0]])
    norm = MeasurementNormaliser().fit(train)
    out = norm.transform(train)
    # (y - max) / (max - min): the maximum maps to 0, the minimum to -1
    np.testing.assert_allclose(out, [[-1.0, -1.0, -1.0], [0.0, 0.0, 0.0], [-0.5, -0.5, -0.5]])
    # a test value outside the training range is not clipped
    assert norm.transform(np.array([[0.7, 0.2, 30.0]]))[0, 0] == pytest.approx(1.0)
    const = MeasurementNormaliser().fit(np.array([[1.0, 2.0, 3.0], [1.0, 5.0, 3.0]]))
    np.testing.assert_allclose(const.transform(np.array([[1.0, 5.0, 4.0]])), [[0.0, 0.0, 1.0]])
    with pytest.raises(RuntimeError, match="not fitted"):
        MeasurementNormaliser().transform(train)
    with pytest.raises(ValueError, match="3 channels"):
        norm.transform(np.zeros((2, 4)))


def test_initial_states_are_seeded_stratified_and_in_the_box() -> None:
    a = initial_states(12, seed=0)
    np.testing.assert_array_equal(a, initial_states(12, seed=0))
    assert not np.array_equal(a, initial_states(12, seed=1))
    for j, name in enumerate(STATE_NAMES):
        lo, hi = INITIAL_STATE_BOX[name]
        assert np.all((a[:, j] >= lo) & (a[:, j] <= hi))
        if hi > lo:  # Latin hypercube: one point in each of 12 equal strata
            strata = np.floor((a[:, j] - lo) / (hi - lo) * 12).astype(int)
            assert sorted(strata.tolist()) == list(range(12))
    assert not np.any(np.all(np.isclose(a, np.array(TEST_INITIAL_STATE)), axis=1))


def test_small_build_aligns_windows_labels_noise_and_statistics() -> None:
    data = build_datasets(DataConfig(n_constant=1, n_time_varying=1, seed=3))
    assert data.train_raw.shape == (2, 500, 3) and data.X_train.shape == (980, 10, 3)
    assert data.X_test.shape == (490, 10, 3) and data.t_test[0] == pytest.approx(0.011)
    assert [r.schedule for r in data.train_runs] == ["constant", "time_varying"]
    # windows are the noisy normalised measurements; labels the noise-free friction one step later
    np.testing.assert_array_equal(data.X_train[0], data.train_measured[0, :10])
    np.testing.assert_array_equal(data.X_train[490], data.train_measured[1, :10])
    assert data.y_train[0] == data.train_runs[0].friction[10]
    assert data.y_test[-1] == data.test_run.friction[-1]
    # statistics come from the training measurements only
    np.testing.assert_array_equal(data.normaliser.max_, data.train_raw.reshape(-1, 3).max(axis=0))
    np.testing.assert_array_equal(data.normaliser.min_, data.train_raw.reshape(-1, 3).min(axis=0))
    # noise: variance 0.02, i.e. std sqrt(0.02) = 0.1414
    noise = data.train_measured - data.normaliser.transform(data.train_raw)
    assert noise.std() == pytest.approx(math.sqrt(0.02), rel=0.03)
    assert abs(noise.mean()) < 0.01
    # the time-varying run switches its coefficients at 0.125 s and 0.3755 s
    tv = data.train_runs[1]
    assert tv.mu_s[tv.t < 0.125].max() == 0.011 and tv.mu_s[tv.t >= 0.3755].min() == 0.05


def test_config_validation_and_threshold_readings() -> None:
    with pytest.raises(ValueError, match="test_schedule"):
        DataConfig(test_schedule="icy")
    with pytest.raises(ValueError, match="at least one"):
        DataConfig(n_constant=0, n_time_varying=0)
    with pytest.raises(ValueError, match="nw_reading"):
        StudyConfig(nw_reading="cubed")
    cfg = StudyConfig()
    assert cfg.radius_for("squared") == pytest.approx(math.sqrt(0.63))  # Algorithm 3: T on squared distance
    assert cfg.radius_for("distance") == pytest.approx(0.63)  # 3 sigma
    assert StudyConfig.quick_config().lstm_epochs < cfg.lstm_epochs == 100
    assert rmse([1.0, 3.0], [0.0, 0.0]) == pytest.approx(math.sqrt(5.0))
