"""The online estimator: tick clock, states, faults, asynchronous channels, run == feed, model kinds."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from roadsurface._warn import RoadsurfaceWarning
from roadsurface.data.channels import CHANNEL_NAMES, G_STANDARD, to_si
from roadsurface.data.windows import Normaliser
from roadsurface.models.bundle import NORMALISER_FILE, load_bundle
from roadsurface.models.calibration import Calibration, apply_temperature, save_calibration
from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier, nominal_mu
from roadsurface.models.persistence import save_model
from roadsurface.online import (
    DETAIL_COLUMNS,
    ESTIMATE_COLUMNS,
    STATES,
    OnlineEstimator,
    OnlineOptions,
    excitation_gain,
    excitation_series,
    model_proba,
    window_excitation,
)
from roadsurface.online.excitation import AX, AY
from roadsurface.online.fusion import transition_matrix

W = 10
PERIOD = 0.1
LEVEL = {0: -2.0, 1: 0.0, 2: 2.0}
ACC = ("Ax_SM", "Ay_SM")
CAL = Calibration("temperature", 3.0, (0.3, 0.3, 0.4), 100)


def make_frame(segments: list[tuple[int, int, bool]], seed: int = 0, t0: float = 0.0,
               dt: float = PERIOD, jitter: float = 0.0) -> pd.DataFrame:
    """Rows in thesis units: per segment (surface, rows, excited).

    The 13 channels other than the accelerations carry a level per surface;
    excited segments have accelerations of 0.4 g amplitude, unexcited ones 0.01 g.
    """
    rng = np.random.default_rng(seed)
    surf = np.concatenate([np.full(n, s) for s, n, _ in segments])
    excited = np.concatenate([np.full(n, e) for _, n, e in segments])
    n = len(surf)
    steps = dt + (rng.uniform(-jitter, jitter, n) if jitter else np.zeros(n))
    t = t0 + np.concatenate([[0.0], np.cumsum(steps[1:])])
    data: dict[str, Any] = {"time": t}
    for i, c in enumerate(CHANNEL_NAMES):
        if c in ACC:
            data[c] = np.where(excited, 0.4, 0.01) * np.sin(1.3 * t + i)
        else:
            data[c] = 50.0 * (np.vectorize(LEVEL.get)(surf) + 0.3 * np.sin(0.7 * t + i) + rng.normal(0, 0.1, n))
    data["surface"] = surf
    return pd.DataFrame(data)


def rows(frame: pd.DataFrame) -> list[tuple[float, dict[str, float]]]:
    vals = frame[list(CHANNEL_NAMES)].to_numpy(dtype=float).tolist()
    return [(float(t), dict(zip(CHANNEL_NAMES, v, strict=True))) for t, v in zip(frame["time"], vals, strict=True)]


def feed_all(est: OnlineEstimator, frame: pd.DataFrame) -> pd.DataFrame:
    out = []
    for t, v in rows(frame):
        out += est.feed(t, v)
    out += est.finish()
    return pd.DataFrame([e.to_row() for e in out], columns=list(ESTIMATE_COLUMNS))


@pytest.fixture(scope="module")
def trained() -> tuple[NadarayaWatsonClassifier, Normaliser, np.ndarray, np.ndarray]:
    """Nadaraya-Watson on 2 excited runs of 40 samples per surface (186 windows)."""
    runs = [make_frame([(s, 40, True)], seed=10 * s + k) for s in range(3) for k in range(2)]
    si = [to_si(r[list(CHANNEL_NAMES)].to_numpy(dtype=float)) for r in runs]
    norm = Normaliser("zscore").fit_array(np.concatenate(si))
    X = np.concatenate([np.lib.stride_tricks.sliding_window_view(norm.transform(x), W, axis=0).transpose(0, 2, 1)
                        for x in si])
    y = np.concatenate([np.full(len(x) - W + 1, int(r["surface"].iloc[0])) for x, r in zip(si, runs, strict=True)])
    model = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10, backend="brute").fit(X, y, mu=nominal_mu(y))
    return model, norm, X, y


def _save(model: Any, norm: Normaliser, folder: Path, calibration: Calibration | None) -> Path:
    def extra(tmp: Path) -> None:
        norm.save(tmp / NORMALISER_FILE)
        if calibration is not None:
            save_calibration(tmp, calibration)

    save_model(model, folder, meta={"sample_period_s": PERIOD, "window": W}, extra_files=extra)
    return folder


@pytest.fixture(scope="module")
def folders(trained, tmp_path_factory) -> dict[str, Path]:
    model, norm = trained[:2]
    root = tmp_path_factory.mktemp("online_models")
    return {"calibrated": _save(model, norm, root / "nw_cal", CAL),
            "plain": _save(model, norm, root / "nw_plain", None)}


@pytest.fixture
def est(folders) -> OnlineEstimator:
    return OnlineEstimator.load(folders["calibrated"])


def identity_normaliser() -> Normaliser:
    return Normaliser.from_dict({"method": "zscore", "offset": [0.0] * 15, "scale": [1.0] * 15})


class Recorder:
    """A fake classifier that records the windows it is asked about and always says ``p``."""

    classes_ = np.array([0, 1, 2])

    def __init__(self, p: tuple[float, float, float] = (0.1, 0.2, 0.7)) -> None:
        self.p = np.asarray(p)
        self.seen: list[np.ndarray] = []

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(X))
        return np.tile(self.p, (len(X), 1))


# ------------------------------------------------------------------ loading and options


def test_load_calibrated_and_uncalibrated(folders):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cal = OnlineEstimator.load(folders["calibrated"])
    assert cal.calibrated and cal.calibration == CAL and cal.prior.tolist() == [0.3, 0.3, 0.4]
    assert cal.window == W and cal.sample_period_s == PERIOD and cal.channels == CHANNEL_NAMES
    with pytest.warns(RoadsurfaceWarning) as rec:
        plain = OnlineEstimator.load(folders["plain"], evidence_weight=0.5)
    assert len(rec) == 1 and "no calibration.json" in str(rec[0].message) and str(folders["plain"]) in str(rec[0].message)
    assert not plain.calibrated and plain.prior.tolist() == [1 / 3] * 3 and plain.options.evidence_weight == 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        skipped = OnlineEstimator.load(folders["calibrated"], calibrate=False)
    assert not skipped.calibrated and skipped.calibration is None
    b = load_bundle(folders["calibrated"])
    assert b.calibration == CAL and b.doc["window"] == W and b.record == {}
    assert load_bundle(folders["calibrated"], calibration=False).calibration is None


def test_options_are_checked():
    with pytest.raises(ValueError, match="unknown online option.*stale_timeout.*the options are"):
        OnlineOptions.from_options(stale_timeout=1.0)
    assert OnlineOptions.from_options(stale_timeout_s=None) == OnlineOptions()
    for bad in ({"stale_timeout_s": 0.0}, {"change_rate_per_s": -1.0}, {"evidence_weight": math.nan},
                {"excitation_threshold_g": -0.1}, {"confidence_threshold": 1.5}, {"fusion": "yes"},
                {"stale_timeout_s": "1"}):
        with pytest.raises(ValueError, match=f"option {next(iter(bad))}"):
            OnlineOptions(**bad)


# ------------------------------------------------------------------ states


def test_warming_up_names_a_channel_never_sent(est):
    first = est.update(0.0, {"AVz": 1.0})
    assert (first.state, first.time, first.surface, first.confidence) == ("warming_up", 0.0, "unknown", 0.0)
    assert "Vy_SM" in first.reason and "AVz" not in first.reason and math.isnan(first.mu)
    out = []
    for t, v in rows(make_frame([(2, 30, True)]))[1:]:
        v.pop("Vy_SM")
        out += est.feed(t, v)
    assert len(out) == 29 and {e.state for e in out} == {"warming_up"}
    assert out[0].reason.startswith("waiting for channels AVy_L1, AVy_L2, AVy_R1, AVy_R2, Ax_SM")  # t = 0: AVz only
    assert all(e.reason == "waiting for channel Vy_SM (not received yet)" for e in out[1:])
    assert all(math.isnan(e.proba["dry"]) and math.isnan(e.excitation) for e in out)


def test_window_fills_then_estimates_then_holds(est):
    frame = make_frame([(2, 40, True), (2, 40, False)])
    got = feed_all(est, frame)
    assert len(got) == 80 and np.allclose(got["time"], np.arange(80) * PERIOD)
    assert got["state"][:W - 1].tolist() == ["warming_up"] * (W - 1)
    assert got["reason"][:3].tolist() == ["window 1/10 samples", "window 2/10 samples", "window 3/10 samples"]
    assert got["excitation"][:W - 1].isna().all() and got["p_dry"][:W - 1].isna().all()
    excited = got.iloc[W - 1:40]
    assert (excited["state"] == "estimating").all() and (excited["excitation"] >= 0.1).all()
    assert excited["surface"].iloc[-1] == "dry" and excited["confidence"].iloc[-1] > 0.99
    assert abs(excited["mu"].iloc[-1] - 0.9) < 0.01
    # the unexcited windows: holding, no evidence, the answer kept and the confidence never raised
    hold = got.iloc[49:]
    assert (hold["state"] == "holding").all() and (hold["excitation"] < 0.1).all() and (hold["reason"] == "").all()
    assert (hold["surface"] == "dry").all()
    assert (np.diff(got["confidence"].to_numpy()[48:]) <= 0).all()
    # and exactly the HMM prediction: b_k = A^T b_{k-1}
    A = transition_matrix(est.options.change_rate_per_s, PERIOD)
    P = got[["p_ice", "p_wet", "p_dry"]].to_numpy()
    np.testing.assert_allclose(P[50:], P[49:-1] @ A, rtol=1e-12)


def test_gap_longer_than_timeout_resets(est):
    frame = pd.concat([make_frame([(2, 30, True)]), make_frame([(2, 15, False)], t0=3.9)], ignore_index=True)
    got = feed_all(est, frame)
    assert np.allclose(got["time"], np.arange(len(got)) * PERIOD)
    # last sample before the gap at 2.9 s; the tick at 3.5 s is the first older than 0.5 s
    i = int(np.argmin(np.abs(got["time"] - 3.5)))
    assert got["state"][i - 1] == "estimating" and got["state"][i] == "reset"
    assert got["reason"][i] == "channel AVy_L1 stale for 0.6 s at t=3.5 s (timeout 0.5 s, and 14 more)"
    assert math.isnan(got["p_dry"][i]) and got["confidence"][i] == 0.0 and got["surface"][i] == "unknown"
    assert got["state"][i + 1:i + 4].tolist() == ["warming_up"] * 3  # still stale at 3.6, 3.7, 3.8
    assert got["reason"][i + 1].startswith("channel AVy_L1 stale for 0.7 s at t=3.6 s")
    after = got.iloc[i + 4:]  # 3.9 s on: the window fills again
    assert after["reason"].iloc[0] == "window 1/10 samples" and after["state"].iloc[W - 1] == "holding"
    # belief back to the prior: the first full window (unexcited) is the prior, predicted once
    A = transition_matrix(est.options.change_rate_per_s, PERIOD)
    np.testing.assert_allclose(after[["p_ice", "p_wet", "p_dry"]].iloc[W - 1], A.T @ np.array(CAL.class_prior))
    assert after["surface"].iloc[W - 1] == "unknown"  # 0.4 is not confident


def test_a_very_long_gap_restarts_the_clock_with_one_reset(est):
    """A timestamp jump (a paused logger, a CAN clock jumping to the epoch) is one reset, not 10^9 ticks."""
    from roadsurface.online.estimator import MAX_GAP_S

    frame = pd.concat([make_frame([(2, 30, True)]), make_frame([(2, 30, True)], t0=1.7e9)], ignore_index=True)
    got = feed_all(est, frame)
    assert len(got) == 60  # 30 ticks, then 30 on the new clock whose first is the reset
    i = int(np.flatnonzero(got["state"] == "reset")[0])
    assert i == 30 and got["time"][i] == 1.7e9
    assert got["reason"][i].startswith("no sample for") and f"more than {MAX_GAP_S:g} s" in got["reason"][i]
    assert got["state"][i + 1:i + W].tolist() == ["warming_up"] * (W - 1)
    _same(est.run(frame), got)


def test_nan_and_inf_reset_and_are_not_stored(est):
    data = rows(make_frame([(2, 20, True)]))
    for t, v in data[:15]:
        est.feed(t, v)
    held = est._hold.values.copy()
    out = est.feed(1.52, {"AVz": math.nan})  # the ticks at 1.4 and 1.5 s first, then the reset at once
    assert [e.state for e in out] == ["estimating", "estimating", "reset"]
    assert [e.time for e in out] == pytest.approx([1.4, 1.5, 1.6])
    assert out[-1].reason == "channel AVz is nan at t=1.52 s" and est.update(1.52, {}).state == "reset"
    assert est._hold.values[CHANNEL_NAMES.index("AVz")] == held[CHANNEL_NAMES.index("AVz")]
    assert est.feed(1.55, {"AVz": math.inf, "Ax_SM": 0.2}) == []  # the same tick: already a reset
    assert est._hold.values[AX] == pytest.approx(0.2 * G_STANDARD)  # the good value is kept
    out = est.feed(1.7, {"Ay_SM": -math.inf})
    assert [e.state for e in out] == ["reset"] and out[0].reason == "channel Ay_SM is -inf at t=1.7 s"
    assert out[0].time == pytest.approx(1.7)
    assert est.feed(1.8, data[18][1]) == []  # the tick at 1.8 s is pending: more channels may come at 1.8 s
    nxt = est.feed(1.9, data[19][1])
    assert [(round(e.time, 9), e.state, e.reason) for e in nxt] == [(1.8, "warming_up", "window 1/10 samples")]


def test_time_backwards_restarts_the_clock(est):
    data = rows(make_frame([(2, 31, True)]))
    for t, v in data:
        est.feed(t, v)  # tick 3.0 is pending
    out = est.feed(1.05, data[0][1])
    assert [e.state for e in out] == ["estimating", "reset"]
    assert out[0].time == pytest.approx(3.0) and out[1].time == 1.05
    assert out[1].reason == "time went backwards from t=3 s to t=1.05 s (clock restarted)"
    later = est.feed(1.25, data[1][1])  # ticks 1.05 + k * 0.1 of the new clock
    assert [round(e.time, 9) for e in later] == [1.15] and later[0].reason == "window 1/10 samples"


def test_repeated_time_of_a_channel_resets_but_other_channels_may_share_it(est):
    data = rows(make_frame([(2, 12, True)]))
    for t, v in data[:11]:
        est.feed(t, {k: v[k] for k in CHANNEL_NAMES[:7]})
        assert est.feed(t, {k: v[k] for k in CHANNEL_NAMES[7:]}) == []  # same time, other channels: fine
    t_last = data[10][0]
    out = est.feed(t_last, {"Steer_SW": 3.0})
    assert [e.state for e in out] == ["reset"] and out[0].reason == f"channel Steer_SW sent twice at t={t_last:g} s"
    assert out[0].time == pytest.approx(1.0)


def test_unknown_channel_and_bad_time_raise_without_changing_state(est):
    data = rows(make_frame([(2, 5, True)]))
    for t, v in data:
        est.feed(t, v)
    k = est._clock.k
    with pytest.raises(ValueError, match=r"unknown channel 'Speed' at t=0\.7 s; the channels are AVy_L1"):
        est.update(0.7, {"AVz": 1.0, "Speed": 3.0})
    with pytest.raises(ValueError, match=r"channel AVz at t=0\.7 s: value 'x' is not a number"):
        est.update(0.7, {"AVz": "x"})
    with pytest.raises(ValueError, match="sample time must be a finite number"):
        est.update(math.nan, {"AVz": 1.0})
    assert est._clock.k == k and est._hold.latest == pytest.approx(0.4)


def test_reset_forgets_everything(est):
    for t, v in rows(make_frame([(2, 25, True)])):
        est.feed(t, v)
    est.reset()
    e = est.update(5.0, {"AVz": 1.0})
    assert e.state == "warming_up" and e.time == 5.0 and "AVy_L1" in e.reason


def test_every_state_is_reached(est):
    frame = pd.concat([make_frame([(2, 30, True), (2, 20, False)]), make_frame([(0, 25, True)], t0=6.0)],
                      ignore_index=True)
    assert set(feed_all(est, frame)["state"]) == set(STATES)


# ------------------------------------------------------------------ asynchronous channels


def test_asynchronous_channels_are_held_at_the_ticks():
    """Wheel speeds at 50 Hz, the other channels at 20 Hz with a 13 ms phase: each tick holds the last value."""
    model = Recorder()
    est = OnlineEstimator(model, identity_normaliser(), window=W, sample_period_s=PERIOD, calibration=None,
                          options=OnlineOptions(excitation_threshold_g=0.0))
    wheels = [c for c in CHANNEL_NAMES if c.startswith("AVy_")]
    others = [c for c in CHANNEL_NAMES if c not in wheels]
    schedule = {c: np.arange(0, 101) * 0.02 for c in wheels}
    schedule.update({c: 0.013 + np.arange(0, 40) * 0.05 for c in others})

    def value(c: str, t: float) -> float:
        return 1000.0 * t + CHANNEL_NAMES.index(c)  # the value tells when it was sent

    msgs = sorted((t, c) for c, ts in schedule.items() for t in ts.tolist())
    out = []
    for t, c in msgs:
        out += est.feed(t, {c: value(c, t)})
    out += est.finish()
    assert out[0].state == "warming_up" and out[0].reason.startswith("waiting for channels AVz, Ax_SM")
    assert [e.reason for e in out[1:3]] == ["window 1/10 samples", "window 2/10 samples"]
    windows = np.concatenate(model.seen)
    assert len(windows) == len(out) - W == len([e for e in out if e.state == "estimating"])
    ticks = np.array([e.time for e in out])
    scale = to_si(np.ones(15))
    for j, c in enumerate(CHANNEL_NAMES):
        last = schedule[c][np.searchsorted(schedule[c], ticks + 1e-9, side="right") - 1]
        expected = np.array([value(c, t) for t in last]) * scale[j]
        # window ending at tick k (k >= W) holds ticks k - W + 1 .. k
        for r in range(W):
            np.testing.assert_allclose(windows[:, r, j], expected[1 + r:len(expected) - W + 1 + r], rtol=1e-7)
    k = int(np.argmin(np.abs(ticks - 1.0)))  # the tick at 1.0 s: wheels sent at 1.0, the others at 0.963
    assert windows[k - W, -1, 0] == pytest.approx(value("AVy_L1", 1.0) * scale[0])
    assert windows[k - W, -1, 4] == pytest.approx(value("AVz", 0.963) * scale[4])
    assert out[k].excitation == pytest.approx(math.hypot(value("Ax_SM", 0.963), value("Ay_SM", 0.963)))


# ------------------------------------------------------------------ run == feed


def _same(batch: pd.DataFrame, fed: pd.DataFrame) -> None:
    assert len(batch) == len(fed) > 0
    for c in ("state", "surface", "reason"):
        assert batch[c].tolist() == fed[c].tolist(), c
    np.testing.assert_array_equal(batch["time"].to_numpy(), fed["time"].to_numpy())
    np.testing.assert_array_equal(batch["excitation"].to_numpy(), fed["excitation"].to_numpy())
    for c in ("mu", "confidence", "p_ice", "p_wet", "p_dry"):
        np.testing.assert_allclose(batch[c].to_numpy(), fed[c].to_numpy(), rtol=1e-6, atol=1e-9, err_msg=c)


@pytest.mark.parametrize("fusion", [True, False])
def test_run_equals_feeding_the_rows(folders, fusion):
    """Irregular sample times (several samples per tick, skipped ticks), a surface change, a gap."""
    frame = pd.concat([
        make_frame([(2, 40, True), (2, 20, False), (0, 40, True)], seed=3, t0=0.037, jitter=0.06),
        make_frame([(1, 30, True)], seed=4, t0=11.0, dt=0.05),
    ], ignore_index=True)
    frame["extra"] = 1.0  # ignored
    est = OnlineEstimator.load(folders["calibrated"], fusion=fusion)
    batch = est.run(frame)
    assert list(batch.columns) == list(ESTIMATE_COLUMNS)
    fed = feed_all(est, frame)
    _same(batch, fed)
    assert set(batch["state"]) == set(STATES) and set(batch["surface"]) == {"unknown", "dry", "ice", "wet"}
    assert batch["time"].iloc[0] == 0.037 and est._clock.k == len(fed)  # run left the stream alone
    detail = est.run(frame, details=True)
    assert list(detail.columns) == [*ESTIMATE_COLUMNS, *DETAIL_COLUMNS]
    _same(detail, batch)
    rows_path = est._run_by_rows(frame["time"].to_numpy(), frame[list(CHANNEL_NAMES)].to_numpy(), True)
    np.testing.assert_allclose(detail[list(DETAIL_COLUMNS)].to_numpy(), rows_path[list(DETAIL_COLUMNS)].to_numpy(),
                               rtol=1e-6, atol=1e-9)
    raw = detail[["raw_p_ice", "raw_p_wet", "raw_p_dry"]].to_numpy()
    win = detail[["win_p_ice", "win_p_wet", "win_p_dry"]].to_numpy()
    full = detail["excitation"].notna().to_numpy()
    assert np.isnan(raw[~full]).all() and np.isfinite(raw[full]).all()
    np.testing.assert_allclose(win[full], apply_temperature(raw[full], CAL.temperature))


def test_run_with_faults_equals_feeding_the_rows(est):
    frame = make_frame([(2, 40, True)], seed=5)
    frame.loc[15, "AVz"] = np.nan
    frame.loc[25, "Ax_SM"] = np.inf
    back = make_frame([(2, 15, True)], seed=6, t0=1.0)
    frame = pd.concat([frame, back], ignore_index=True)  # time goes back from 3.9 s to 1.0 s
    batch = est.run(frame)
    _same(batch, feed_all(est, frame))
    resets = batch[batch["state"] == "reset"]
    assert resets["reason"].tolist() == ["channel AVz is nan at t=1.5 s", "channel Ax_SM is inf at t=2.5 s",
                                         "time went backwards from t=3.9 s to t=1 s (clock restarted)"]
    assert est.run(frame.iloc[:0]).columns.tolist() == list(ESTIMATE_COLUMNS)
    with pytest.raises(ValueError, match="missing column.*AVz"):
        est.run(frame.drop(columns=["AVz"]))


# ------------------------------------------------------------------ model kinds


def test_model_on_a_subset_of_surfaces_and_a_model_without_predict_proba(trained):
    norm = trained[1]
    X = np.random.default_rng(0).normal(size=(30, W, 15)).astype(np.float32)
    wd = NadarayaWatsonClassifier(n_neighbors=5, backend="brute").fit(X, np.arange(30) % 2 + 1)  # wet, dry
    assert wd.classes_.tolist() == [1, 2]
    p = model_proba(wd, X[:4])
    assert (p[:, 0] == 0).all() and np.allclose(p.sum(axis=1), 1.0)

    class Labels:  # predict only, string labels
        def predict(self, X: np.ndarray) -> np.ndarray:
            return np.array(["dry", "ice"] * len(X))[:len(X)]

    assert model_proba(Labels(), X[:2]).tolist() == [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    est = OnlineEstimator(Labels(), norm, window=W, sample_period_s=PERIOD, calibration=None)
    got = est.run(make_frame([(2, 14, True)]), details=True)
    assert got["win_p_dry"].dropna().tolist() == [1.0, 0.0, 1.0, 0.0, 1.0]

    class Martian:
        classes_ = np.array(["sand"])

        def predict_proba(self, X: np.ndarray) -> np.ndarray:
            return np.ones((len(X), 1))

    with pytest.raises(ValueError, match="model class 'sand' is not a surface"):
        OnlineEstimator(Martian(), norm, window=W, sample_period_s=PERIOD, calibration=None)


def test_knn_model_from_a_folder(trained, tmp_path):
    from roadsurface.models.neighbors.knn import KNNClassifier

    _, norm, X, y = trained
    knn = KNNClassifier(n_neighbors=5, backend="brute").fit(X, y)
    folder = _save(knn, norm, tmp_path / "knn", CAL)
    est = OnlineEstimator.load(folder)
    got = est.run(make_frame([(0, 30, True)], seed=9))
    assert (got["state"] == "estimating").sum() == 21 and got["surface"].iloc[-1] == "ice"


def test_no_estimate_windows_hold(trained):
    norm = trained[1]
    X = np.random.default_rng(0).normal(size=(30, W, 15)).astype(np.float32) + 100.0  # far from every query
    y = np.arange(30) % 3
    nw = NadarayaWatsonClassifier(bandwidth=0.5, radius=1.0, n_neighbors=None, backend="brute").fit(
        X, y, mu=nominal_mu(y))
    assert nw.on_empty == "raise"
    est = OnlineEstimator(nw, norm, window=W, sample_period_s=PERIOD, calibration=CAL)
    assert nw.on_empty == "nan"
    got = est.run(make_frame([(2, 15, True)]))
    full = got.iloc[W - 1:]
    assert (full["state"] == "holding").all() and (full["reason"] == "no model estimate for this window").all()
    np.testing.assert_allclose(full[["p_ice", "p_wet", "p_dry"]].iloc[0],
                               transition_matrix(est.options.change_rate_per_s, PERIOD).T @ est.prior)


# ------------------------------------------------------------------ excitation


def test_excitation_against_a_hand_computation():
    w = np.zeros((1, 3, 15))
    w[0, :, AX] = np.array([0.1, -0.3, 0.2]) * G_STANDARD   # g -> m/s^2
    w[0, :, AY] = np.array([0.4, 0.4, 0.0]) * G_STANDARD
    # sqrt(0.01 + 0.16) = 0.412, sqrt(0.09 + 0.16) = 0.5, 0.2: the largest is 0.5 g
    assert window_excitation(w)[0] == pytest.approx(0.5, rel=1e-12)
    x = np.random.default_rng(1).normal(size=(25, 15))
    views = np.lib.stride_tricks.sliding_window_view(x, 4, axis=0).transpose(0, 2, 1)
    np.testing.assert_array_equal(excitation_series(x, 4), window_excitation(views))
    assert excitation_gain([0.05, 0.1, 0.15, 0.2, 0.8, math.nan], 0.1).round(12).tolist() == [0, 0.5, 0.75, 1, 1, 0]
    assert excitation_gain([0.0, 0.3], 0.0).tolist() == [1.0, 1.0]


def test_replay_equals_running_with_the_new_options(folders):
    """``replay`` (tune-online's fast path) gives what ``run`` gives with those options, faults included."""
    frame = pd.concat([
        make_frame([(2, 40, True), (2, 20, False), (0, 40, True)], seed=3, t0=0.037, jitter=0.06),
        make_frame([(1, 30, True)], seed=4, t0=11.0, dt=0.05),
    ], ignore_index=True)
    frame.loc[50, "AVz"] = np.nan
    est = OnlineEstimator.load(folders["calibrated"])
    details = est.run(frame, details=True)
    median_e = float(details["excitation"].median())
    new = {"evidence_weight": 0.05, "change_rate_per_s": 0.2, "excitation_threshold_g": median_e,
           "confidence_threshold": 0.6}
    want = OnlineEstimator.load(folders["calibrated"], **new).run(frame, details=True)
    got = est.replay(details, **new)
    _same(got, want)
    assert got["state"].tolist() != details["state"].tolist()  # the threshold moved ticks to holding
    _same(est.replay(details), details)
    with pytest.raises(ValueError, match="stale_timeout_s"):
        est.replay(details, stale_timeout_s=1.0)
