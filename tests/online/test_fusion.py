"""The HMM forward filter of the online estimator against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roadsurface.online.fusion import (
    change_probability,
    has_evidence,
    log_likelihood,
    predict,
    step,
    transition_matrix,
    update,
)

PRIOR = np.array([0.2, 0.3, 0.5])


def test_change_probability_and_transition_matrix():
    # lambda = 0.5 / s, dt = 0.2 s: p_c = 1 - e^-0.1 = 0.0951625819640404, half of it to each other surface
    p = change_probability(0.5, 0.2)
    assert p == pytest.approx(0.0951625819640404, rel=1e-14)
    A = transition_matrix(0.5, 0.2)
    assert A[0, 0] == pytest.approx(0.9048374180359595, rel=1e-14)
    assert A[0, 1] == A[0, 2] == A[2, 1] == pytest.approx(0.0475812909820202, rel=1e-14)
    np.testing.assert_allclose(A.sum(axis=0), 1.0)
    np.testing.assert_allclose(A.sum(axis=1), 1.0)
    assert change_probability(0.0, 0.1) == 0.0 and change_probability(1e9, 1.0) == 1.0
    for bad in ((-1.0, 0.1), (math.nan, 0.1), (1.0, -0.1), (1.0, math.inf)):
        with pytest.raises(ValueError, match="must be a number >= 0"):
            change_probability(*bad)


def test_two_steps_by_hand():
    """pi = (0.2, 0.3, 0.5), lambda = 0.5 / s, dt = 0.2 s, then q1 at w = 0.5 and q2 at w = 1.

    Step 1: b_pred = 0.904837 * pi + 0.047581 * (1 - pi) = (0.219033, 0.304758, 0.476209);
    l = q1 / pi = (0.6 / 0.2, 0.3 / 0.3, 0.1 / 0.5) = (3, 1, 0.2); b1 ∝ b_pred * l ** 0.5
    = (0.379376, 0.304758, 0.212967) / 0.897101 = (0.422891, 0.339714, 0.237395).
    Step 2: b_pred = (0.410107, 0.338804, 0.251090); l = (0.2 / 0.2, 0.2 / 0.3, 0.6 / 0.5) = (1, 2/3, 1.2);
    b2 ∝ (0.410107, 0.225869, 0.301308) = (0.437548, 0.240983, 0.321469): q2 favours dry, but dry
    is the commonest training surface, so divided by the prior it still says little.
    """
    A = transition_matrix(0.5, 0.2)
    b_pred = predict(PRIOR, A)
    np.testing.assert_allclose(b_pred, [0.21903251639280813, 0.30475812909820205, 0.4762093545089899], rtol=1e-12)
    b1 = step(PRIOR, [0.6, 0.3, 0.1], PRIOR, 0.5, A)
    np.testing.assert_allclose(b1, [0.4228905110328447, 0.33971444912470067, 0.23739503984245458], rtol=1e-12)
    b2 = step(b1, [0.2, 0.2, 0.6], PRIOR, 1.0, A)
    np.testing.assert_allclose(b2, [0.4375483149817464, 0.2409826694813669, 0.3214690155368868], rtol=1e-12)
    assert b2.sum() == pytest.approx(1.0, abs=1e-15)


def test_a_window_equal_to_the_prior_is_no_evidence():
    A = transition_matrix(0.1, 0.1)
    b = np.array([0.7, 0.2, 0.1])
    np.testing.assert_allclose(step(b, PRIOR, PRIOR, 1.0, A), predict(b, A), rtol=1e-14)
    # the same q is evidence for ice under a uniform prior and against it under a prior of 0.9 ice
    q = np.array([0.5, 0.25, 0.25])
    assert step(b, q, [1 / 3] * 3, 1.0, A)[0] > predict(b, A)[0] > step(b, q, [0.9, 0.05, 0.05], 1.0, A)[0]


def test_zero_weight_never_flips_the_answer_nor_raises_confidence():
    rng = np.random.default_rng(0)
    A = transition_matrix(1 / 30, 0.1)
    for _ in range(200):
        b = rng.dirichlet(np.ones(3))
        q = rng.dirichlet(np.ones(3))
        out = step(b, q, PRIOR, 0.0, A)
        np.testing.assert_allclose(out, predict(b, A), rtol=1e-14)
        assert np.argmax(out) == np.argmax(b) and out.max() <= b.max() + 1e-15


def test_prediction_decays_to_uniform_at_the_change_rate():
    # A has eigenvalues 1 and 1 - 3 p_c / 2: from (1, 0, 0), b_ice(n) = 1/3 + 2/3 (1 - 1.5 p_c) ** n
    A = transition_matrix(1 / 30, 0.1)
    p = change_probability(1 / 30, 0.1)
    b = np.array([1.0, 0.0, 0.0])
    for _ in range(50):
        b = step(b, None, PRIOR, 0.3, A)
    assert b[0] == pytest.approx(1 / 3 + 2 / 3 * (1 - 1.5 * p) ** 50, rel=1e-12)
    assert b[1] == pytest.approx(b[2], rel=1e-12)


def test_no_log_of_zero_and_nan_windows_add_nothing():
    A = transition_matrix(0.0, 0.1)  # no change: a belief of exactly 0 stays 0
    out = step([0.0, 0.5, 0.5], [0.0, 1.0, 0.0], [0.0, 0.5, 0.5], 1.0, A)
    assert np.isfinite(out).all() and out.sum() == pytest.approx(1.0)
    assert out[0] < 1e-290 and out[1] == pytest.approx(1.0, abs=1e-5)  # dry floored at 1e-6: 1e-6 / 0.5 vs 1 / 0.5
    np.testing.assert_allclose(log_likelihood([0.0, 1.0, 0.0], [0.5, 0.5, 0.0]),
                               [math.log(1e-6 / 0.5), math.log(1 / 0.5), 0.0])
    b = np.array([0.6, 0.3, 0.1])
    A = transition_matrix(0.2, 0.1)
    np.testing.assert_allclose(step(b, [np.nan] * 3, PRIOR, 1.0, A), predict(b, A), rtol=1e-14)
    assert not has_evidence(None) and not has_evidence([0.2, np.nan, 0.8]) and has_evidence([0.2, 0.0, 0.8])
    # huge evidence does not overflow: the log-sum is shifted by its maximum
    np.testing.assert_allclose(update([0.5, 0.5, 0.0], [800.0, 0.0, 0.0], 1.0), [1.0, 0.0, 0.0])
