"""The online metrics against hand-computed numbers on constructed timelines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roadsurface.evaluation import online_metrics as om

ICE, WET, DRY, UNK = 0, 1, 2, -1


def timeline():
    """30 s at 0.1 s: ice [0, 10), dry [10, 20), wet [20, 30) with a reported surface that

    * warms up until 1.0 s, then reports ice;
    * keeps ice until 10.5 s, is unknown until 11.0 s, reports dry at 11.0 s (delay 1.0 s);
    * switches to wet at 14.0 s (a false change), back to dry at 14.5 s;
    * reports dry until 20.3 s, then wet (delay 0.3 s).

    Excitation is 1 g everywhere but 0.05 g during [20, 22): the second change is not excited.
    """
    t = np.round(np.arange(300) * 0.1, 10)
    y = np.where(t < 10, ICE, np.where(t < 20, DRY, WET))
    r = np.full(t.size, UNK)
    r[(t >= 1.0) & (t < 10.5)] = ICE
    r[(t >= 11.0) & (t < 14.0)] = DRY
    r[(t >= 14.0) & (t < 14.5)] = WET
    r[(t >= 14.5) & (t < 20.3)] = DRY
    r[t >= 20.3] = WET
    e = np.where((t >= 20) & (t < 22), 0.05, 1.0)
    return t, y, r, e


def test_detection_delays_of_two_changes_by_hand():
    t, y, r, e = timeline()
    assert om.surface_changes(t, y).tolist() == [100, 200]
    cs = om.detection_delays(t, y, r, e, excitation_threshold=0.1)
    assert [(c.time_s, c.before, c.after) for c in cs] == [(10.0, "ice", "dry"), (20.0, "dry", "wet")]
    assert [c.delay_s for c in cs] == [1.0, 0.3]
    assert [c.excited for c in cs] == [True, False]
    s = om.summarise_delays(cs)
    assert s["changes"] == 2 and s["detected"] == 2 and s["share_undetected"] == 0.0
    assert s["median_s"] == pytest.approx(0.65)
    assert s["p90_s"] == pytest.approx(0.3 + 0.9 * 0.7)  # numpy's linear interpolation between 0.3 and 1.0
    assert s["excited"] == {"changes": 1, "detected": 1, "median_s": 1.0, "p90_s": 1.0, "share_undetected": 0.0}


def test_a_change_not_detected_before_the_next_one_counts_as_never_detected():
    t = np.arange(100) * 0.1
    y = np.where(t < 3, ICE, np.where(t < 6.5, DRY, WET))
    r = np.where(t < 7.0, ICE, WET)  # dry is never reported; wet 0.5 s late
    cs = om.detection_delays(t, y, r)
    assert [c.detected for c in cs] == [False, True]
    assert math.isnan(cs[0].delay_s) and cs[1].delay_s == pytest.approx(0.5)
    assert cs[0].to_dict()["delay_s"] is None
    s = om.summarise_delays(cs)
    assert s["share_undetected"] == 0.5 and s["median_s"] == pytest.approx(0.5)
    assert s["excited"]["changes"] == 0 and s["excited"]["median_s"] is None  # no excitation given


def test_a_short_stretch_is_no_change_of_its_own():
    t = np.arange(100) * 0.1
    y = np.where((t >= 4) & (t < 5), DRY, ICE)  # 1 s of dry inside ice
    assert om.surface_changes(t, y, min_dwell_s=3.0).tolist() == []  # ice, a blip, ice again: no change
    assert om.surface_changes(t, y, min_dwell_s=0.5).tolist() == [40, 50]
    assert om.surface_changes(t, y, min_dwell_s=6.0).tolist() == []


def test_the_ticks_of_a_crossing_belong_to_the_change():
    """Dry to ice: for two ticks the four wheels' mean friction reads wet; the change is dry -> ice from the first."""
    t = np.arange(100) * 0.1
    y = np.where(t < 4, DRY, np.where(t < 4.2, WET, ICE))
    assert om.surface_changes(t, y, min_dwell_s=3.0).tolist() == [40]
    reported = np.where(t < 5, DRY, ICE)
    (c,) = om.detection_delays(t, y, reported, min_dwell_s=3.0)
    assert (c.before, c.after, c.time_s) == ("dry", "ice", 4.0) and c.delay_s == pytest.approx(1.0)


def test_false_changes_per_hour_by_hand():
    t, y, r, _ = timeline()
    fc = om.false_changes(t, y, r, settle_s=5.0)
    # one false change (wet at 14.0 s); every reported change: ice at 1.0, dry at 11.0, wet at 14.0,
    # dry at 14.5, wet at 20.3
    assert fc.count == 1 and fc.changes == 5 and fc.times_s == (14.0,)
    # evaluated time: (10.0 - 0 - 1.0) + (20.0 - 10.0 - 1.0) + (29.9 - 20.0 - 0.3) = 27.6 s
    assert fc.hours * 3600 == pytest.approx(27.6)
    assert fc.per_hour == pytest.approx(3600 / 27.6)
    assert fc.to_dict()["per_hour"] == pytest.approx(130.4347826)


def test_the_settling_margin_hides_early_flicker_but_not_late_errors():
    t = np.arange(200) * 0.1
    y = np.where(t < 5, ICE, DRY)
    r = np.where(t < 5.5, ICE, np.where(t < 6.0, WET, DRY))  # wet flicker before dry is found at 6.0
    assert om.false_changes(t, y, r, settle_s=5.0).count == 0  # margin = 1.0 s (first detection)
    assert om.false_changes(t, y, r, settle_s=0.2).count == 1  # margin 0.2 s: the wet at 5.5 counts
    # an unknown gap is no change: ice, unknown, ice again counts nothing
    r2 = np.where((t > 2) & (t < 3), UNK, ICE)
    assert om.false_changes(t, np.full(t.size, ICE), r2).count == 0
    # a never-detected surface: its first wrong report after the margin is a false change
    r3 = np.where(t < 12, ICE, WET)
    fc = om.false_changes(t, y, r3, settle_s=5.0)
    assert fc.count == 1 and fc.times_s == (12.0,)
    # evaluated: ice (5.0 - 0.0 - 0.0) + dry (19.9 - 5.0 - 5.0)
    assert fc.hours * 3600 == pytest.approx(5.0 + 9.9)


def reference_ece(y, p, n_bins=10):
    """The textbook loop: bins ((b-1)/M, b/M], the first also holding 0."""
    conf = p.max(axis=1)
    pred = p.argmax(axis=1)
    total = 0.0
    for b in range(n_bins):
        lo, hi = b / n_bins, (b + 1) / n_bins
        inside = (conf > lo) & (conf <= hi) if b else (conf <= hi)
        if inside.any():
            total += inside.sum() / len(y) * abs(np.mean(pred[inside] == y[inside]) - conf[inside].mean())
    return total


def test_ece_by_hand_and_against_a_reference_loop():
    y = np.array([ICE, ICE, WET, DRY, UNK])
    p = np.array([[0.95, 0.03, 0.02],   # bin (0.9, 1]: right
                  [0.55, 0.45, 0.0],    # bin (0.5, 0.6]: right
                  [0.52, 0.40, 0.08],   # bin (0.5, 0.6]: wrong (ice for wet)
                  [np.nan, np.nan, np.nan],  # left out: no probability
                  [0.9, 0.05, 0.05]])   # left out: no truth
    rel = om.reliability(y, p)
    # bin (0.5, 0.6]: accuracy 1/2, mean confidence 0.535; bin (0.9, 1]: 1 vs 0.95
    hand = (2 / 3) * abs(0.5 - 0.535) + (1 / 3) * abs(1.0 - 0.95)
    assert rel.n == 3 and rel.ece == pytest.approx(hand)
    assert rel.counts.tolist() == [0, 0, 0, 0, 0, 2, 0, 0, 0, 1]
    assert rel.accuracy[5] == 0.5 and rel.confidence[9] == pytest.approx(0.95)
    assert rel.to_dict()["accuracy"][0] is None
    assert om.expected_calibration_error(y, p) == pytest.approx(hand)

    rng = np.random.default_rng(3)
    logits = rng.normal(0, 2, (500, 3))
    q = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    truth = rng.integers(0, 3, 500)
    assert om.expected_calibration_error(truth, q) == pytest.approx(reference_ece(truth, q), abs=1e-12)
    perfect = np.eye(3)[truth]
    assert om.expected_calibration_error(truth, perfect) == 0.0


def test_risk_coverage_endpoints_and_area():
    y = np.array([ICE, WET, DRY, ICE, DRY])
    p = np.array([[0.9, 0.05, 0.05],    # right, 0.9
                  [0.2, 0.7, 0.1],      # right, 0.7
                  [0.6, 0.2, 0.2],      # wrong, 0.6
                  [0.3, 0.6, 0.1],      # wrong, 0.6 (tie with the one above)
                  [np.nan] * 3])        # never accepted
    rc = om.risk_coverage(y, p)
    assert rc.thresholds.tolist() == [0.9, 0.7, 0.6]
    assert rc.coverage.tolist() == [0.2, 0.4, 0.8]  # the tie is accepted as a group
    assert rc.risk.tolist() == [0.0, 0.0, 0.5]
    assert rc.aurc == pytest.approx(0.2 * 0 + 0.2 * 0 + 0.4 * 0.5)
    assert rc.at(0.75) == (0.2, 0.0) and rc.at(0.0) == (0.8, 0.5)
    cov, risk = rc.at(0.95)
    assert cov == 0.0 and math.isnan(risk)
    assert om.risk_coverage([ICE], [[np.nan] * 3]).coverage.size == 0


def test_selective_scores_and_accuracy_of_every_tick():
    t, y, r, _ = timeline()
    s = om.selective_scores(y, r)
    unknown = int((r == UNK).sum())          # 10 warm-up + 5 gap ticks
    right = int((r == y).sum())
    assert unknown == 15 and s["confident"] == 285 and s["coverage"] == pytest.approx(285 / 300)
    # wrong while confident: ice at 10.0-10.4 (5), wet at 14.0-14.4 (5), dry at 20.0-20.2 (3)
    assert right == 285 - 13
    assert s["selective_accuracy"] == pytest.approx(272 / 285) and s["accuracy_all"] == pytest.approx(272 / 300)
    assert om.selective_scores([UNK, UNK], [ICE, UNK])["coverage"] is None


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="times must increase; tick 2 at 0.1 s follows 0.2 s"):
        om.surface_changes([0.0, 0.2, 0.1], [0, 0, 0])
    with pytest.raises(ValueError, match="outside -1..2"):
        om.false_changes([0.0, 0.1], [0, 3], [0, 0])
    with pytest.raises(ValueError, match="shape"):
        om.reliability([0, 1], [[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="unknown surface 'snow'"):
        om.surface_codes(["ice", "snow"])
    assert om.surface_codes(["ice", "unknown", "dry", 1]).tolist() == [0, -1, 2, 1]
    assert om.mu_abs_error([0.1, 0.9, np.nan], [0.2, 0.6, 0.5]) == pytest.approx(0.2)
    assert om.mu_abs_error([np.nan], [0.5]) is None
