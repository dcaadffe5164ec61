"""Split conformal mu intervals: coverage against theory, Mondrian bins, saving without pickle."""

from __future__ import annotations

import numpy as np
import pytest

from roadsurface.models.conformal import (
    CONFORMAL_FILE,
    MIN_BIN,
    fit_conformal_mu,
    load_conformal_mu,
)


def test_coverage_matches_the_level_on_exchangeable_data() -> None:
    rng = np.random.default_rng(0)
    mu = rng.uniform(0.05, 1.0, 6000)
    hat = mu + rng.normal(0.0, 0.05, mu.size)
    cal = fit_conformal_mu(hat[:3000], mu[:3000], confidence=0.9)
    lo, hi = cal.interval(hat[3000:])
    covered = np.mean((mu[3000:] >= lo) & (mu[3000:] <= hi))
    assert 0.88 <= covered <= 0.92
    # Gaussian errors: the 90 % half-width is 1.645 sigma
    assert np.median(hi - lo) / 2 == pytest.approx(1.645 * 0.05, rel=0.08)


def test_intervals_are_kept_apart_per_predicted_surface() -> None:
    rng = np.random.default_rng(1)
    ice = np.full(400, 0.2)
    dry = np.full(400, 0.9)
    hat = np.concatenate([ice, dry])
    truth = np.concatenate([ice + rng.normal(0, 0.01, 400), dry + rng.normal(0, 0.1, 400)])
    cal = fit_conformal_mu(hat, truth, confidence=0.9)
    lo, hi = cal.interval(np.array([0.2, 0.9]))
    assert (hi[0] - lo[0]) < 0.25 * (hi[1] - lo[1])  # an ice estimate is not as uncertain as a dry one


def test_a_sparse_surface_uses_the_pooled_residuals() -> None:
    hat = np.concatenate([np.full(200, 0.9), np.full(MIN_BIN - 1, 0.2)])
    truth = hat + np.linspace(-0.1, 0.1, hat.size)
    cal = fit_conformal_mu(hat, truth)
    lo, hi = cal.interval(np.array([0.2, 0.9]))
    assert hi[0] - lo[0] == pytest.approx(hi[1] - lo[1], rel=0.1)
    assert lo[0] >= 0.0


def test_save_and_load_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(2)
    hat = rng.uniform(0, 1, 300)
    cal = fit_conformal_mu(hat, hat + rng.normal(0, 0.05, 300), confidence=0.8)
    cal.save(tmp_path)
    back = load_conformal_mu(tmp_path)
    assert back is not None and back.confidence == 0.8
    np.testing.assert_array_equal(back.interval(hat)[1], cal.interval(hat)[1])
    with np.load(tmp_path / CONFORMAL_FILE, allow_pickle=False) as z:
        assert set(z.files) == {"residuals", "bins", "confidence"}
    assert load_conformal_mu(tmp_path / "none") is None


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="3 values but mu_true 2"):
        fit_conformal_mu([0.1, 0.2, 0.3], [0.1, 0.2])
    with pytest.raises(ValueError, match="no calibration window"):
        fit_conformal_mu([np.nan], [0.5])
    cal = fit_conformal_mu([0.5] * 30, [0.5] * 30)
    with pytest.raises(ValueError, match="confidence"):
        cal.interval([0.5], confidence=1.5)
