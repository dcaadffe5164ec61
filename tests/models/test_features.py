"""Derived features (roadsurface.models.features): hand-computed values, fitting, saving, errors."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from roadsurface._warn import RoadsurfaceWarning
from roadsurface.data.channels import CHANNEL_NAMES, G_STANDARD
from roadsurface.data.windows import Normaliser
from roadsurface.models.features import (
    DERIVED_CHANNELS,
    FEATURE_SETS,
    STATISTICS,
    WINDOW_FEATURES,
    FeaturePipeline,
    VehicleConstants,
    check_feature_set,
    raw_windows,
)

IDX = {c: i for i, c in enumerate(CHANNEL_NAMES)}
R_TRUE = 0.308


def cruise(n: int = 1, w: int = 3, vx: float = 20.0, r: float = R_TRUE) -> np.ndarray:
    """SI windows of straight driving at ``vx`` with free-rolling wheels of radius ``r``."""
    x = np.zeros((n, w, 15))
    x[..., IDX["Vx_SM"]] = vx
    for c in ("AVy_L1", "AVy_L2", "AVy_R1", "AVy_R2"):
        x[..., IDX[c]] = vx / r
    return x


def fitted(features: str = "derived", r: float = R_TRUE) -> FeaturePipeline:
    return FeaturePipeline(features).fit(cruise(5, 10, 20.0, r))


def test_vehicle_defaults_are_the_simulators_default_car() -> None:
    from roadsurface.simulator.dynamics import Geometry, linear_single_track
    from roadsurface.simulator.tyre import default_tyre, effective_rolling_radius
    from roadsurface.simulator.vehicle import default_vehicle

    car, tyre, v = default_vehicle(), default_tyre(), VehicleConstants()
    b = car.body
    assert (v.mass_kg, v.wheelbase_m, v.cg_to_front_axle_m, v.cg_height_m, v.track_front_m, v.track_rear_m) == (
        b.mass_kg, b.wheelbase_m, b.cg_to_front_axle_m, b.cg_height_m, b.track_front_m, b.track_rear_m)
    assert v.steering_ratio == car.steering.ratio
    # effective rolling radius at the static load of the free-rolling (rear) wheels, to 0.5 mm
    fz_rear = Geometry.of(car, tyre).fz_static[2]
    assert v.wheel_radius_m == pytest.approx(float(effective_rolling_radius(tyre, fz_rear)), abs=5e-4)
    assert v.understeer_gradient == pytest.approx(linear_single_track(car, tyre)["K_us"], rel=0.01)
    assert v.driven_axle == "front" and "front-wheel" in (default_vehicle.__doc__ or "")


def test_slip_and_normalised_force_by_hand() -> None:
    x = cruise()
    x[..., IDX["AVy_L1"]] = 20.2 / R_TRUE  # front-left 1 % faster than the ground: slip 0.01
    x[..., IDX["AVy_R1"]] = 20.2 / R_TRUE
    x[..., IDX["My_WC_L1"]] = 300.0
    x[..., IDX["My_WC_R1"]] = 300.0
    x[..., IDX["Ax_SM"]] = 0.2 * G_STANDARD
    x[..., IDX["Ay_SM"]] = 0.15 * G_STANDARD
    d = fitted().derived(x)[0, 0]
    assert d[:4] == pytest.approx([0.01, 0.0, 0.01, 0.0], abs=1e-12)
    # Fx = 600 Nm / 0.308 m = 1948.05 N; Fz,front = m g b / L - m ax h / L
    #    = 1420 * 9.80665 * 1.607 / 2.637 - 1420 * 0.2 * 9.80665 * 0.55 / 2.637 = 8486.229 - 580.887 N
    assert d[4] == pytest.approx(1948.0519 / (8486.2294 - 580.8869), rel=1e-6)
    assert d[5] == 0.0
    assert d[6] == pytest.approx(0.15)
    assert d[7] == pytest.approx(0.25)  # sqrt(0.2^2 + 0.15^2)


def test_slip_in_a_turn_uses_each_wheels_ground_speed() -> None:
    x = cruise()
    x[..., IDX["AVz"]] = 0.2  # turning left: left wheels slower by r t / 2
    d = fitted().derived(x)[0, 0]
    # omega r = 20; v_L1 = 20 - 0.2 * 1.54 / 2 = 19.846 -> kappa = 0.154 / 19.846
    assert d[0] == pytest.approx(0.154 / 19.846, rel=1e-9)
    assert d[2] == pytest.approx(-0.154 / 20.154, rel=1e-9)
    assert d[1] == pytest.approx(0.152 / 19.848, rel=1e-9)  # rear track 1.52 m


def test_yaw_rate_error_against_single_track_reference() -> None:
    x = cruise(vx=25.0)
    x[..., IDX["Steer_SW"]] = 0.3  # 0.02 rad road-wheel angle
    x[..., IDX["AVz"]] = 0.1
    pipe = fitted()
    k = pipe.understeer_gradient_
    assert k == VehicleConstants().understeer_gradient  # no turns to learn from: the fallback
    ref = 25.0 * 0.02 / (2.637 + k * 25.0**2)
    assert pipe.derived(x)[0, 0, 8] == pytest.approx(0.1 - ref, rel=1e-9)


def test_fit_recovers_a_known_rolling_radius_within_half_a_percent() -> None:
    rng = np.random.default_rng(0)
    n, w, r = 300, 10, 0.2987
    x = np.zeros((n, w, 15))
    vx = rng.uniform(6.0, 40.0, (n, 1)) * np.ones((1, w))
    yaw = rng.normal(0.0, 0.05, (n, w))
    x[..., IDX["Vx_SM"]], x[..., IDX["AVz"]] = vx, yaw
    for c, side, t in (("AVy_L1", -1, 1.54), ("AVy_R1", 1, 1.54), ("AVy_L2", -1, 1.52), ("AVy_R2", 1, 1.52)):
        x[..., IDX[c]] = (vx + side * yaw * t / 2) / r * (1 + rng.normal(0, 1e-3, (n, w)))
    # driven front wheels carry drive slip; braked or accelerating samples must be left out
    x[..., IDX["AVy_L1"]] *= 1.03
    x[..., IDX["AVy_R1"]] *= 1.03
    brake = rng.random((n, w)) < 0.3
    x[..., IDX["Ax_SM"]] = np.where(brake, -0.4 * G_STANDARD, 0.0)
    for c in ("AVy_L2", "AVy_R2"):
        x[..., IDX[c]] = np.where(brake, x[..., IDX[c]] * 0.8, x[..., IDX[c]])
        x[..., IDX["My_WC_" + c[-2:]]] = np.where(brake, -600.0, 0.0)
    pipe = FeaturePipeline("derived").fit(x)
    assert pipe.wheel_radius_ == pytest.approx(r, rel=0.005)
    assert abs(pipe.wheel_radius_ - r) < 0.001 * r  # in fact much closer than the requirement
    assert pipe.n_radius_samples_ == int(2 * (~brake).sum())


def test_fit_recovers_the_understeer_gradient_despite_outliers() -> None:
    rng = np.random.default_rng(1)
    n, w, k, L = 200, 10, 0.002, 2.637
    vx = rng.uniform(8.0, 30.0, (n, 1)) * np.ones((1, w))
    yaw = rng.uniform(0.05, 0.15, (n, 1)) * rng.choice([-1.0, 1.0], (n, 1)) * np.ones((1, w))
    delta = yaw * (L + k * vx**2) / vx
    x = cruise(n, w)
    x[..., IDX["Vx_SM"]], x[..., IDX["AVz"]] = vx, yaw
    x[..., IDX["Steer_SW"]] = delta * 15.0
    x[..., IDX["Ay_SM"]] = np.clip(vx * yaw, -2.5, 2.5)
    bad = rng.random((n, w)) < 0.1
    x[..., IDX["Steer_SW"]] = np.where(bad, x[..., IDX["Steer_SW"]] * 3.0, x[..., IDX["Steer_SW"]])
    pipe = FeaturePipeline("both").fit(x)
    assert pipe.n_understeer_samples_ > 1000
    assert pipe.understeer_gradient_ == pytest.approx(k, rel=0.02)
    # plain least squares is pulled far off by the 10 % outliers: the robust fit matters
    q = np.abs(x[..., IDX["Ay_SM"]]) < 0.3 * G_STANDARD
    lhs = (vx * x[..., IDX["Steer_SW"]] / 15.0 - yaw * L)[q]
    rhs = (yaw * vx**2)[q]
    assert abs(float(np.sum(lhs * rhs) / np.sum(rhs * rhs)) - k) > 0.2 * k


def test_radius_falls_back_with_a_warning_without_free_rolling_samples() -> None:
    x = cruise(2, 5, vx=3.0)  # too slow
    with pytest.warns(RoadsurfaceWarning, match="effective rolling radius"):
        pipe = FeaturePipeline("derived").fit(x)
    assert pipe.wheel_radius_ == VehicleConstants().wheel_radius_m and pipe.n_radius_samples_ == 0


def test_sequence_and_tabular_shapes_and_names() -> None:
    x = cruise(4, 6)
    for features, n_seq in (("raw", 15), ("derived", 9), ("both", 24)):
        pipe = fitted(features)
        assert pipe.sequence(x).shape == (4, 6, n_seq) and pipe.sequence(x).dtype == np.float32
        assert len(pipe.sequence_names) == n_seq
        extra = 0 if features == "raw" else len(WINDOW_FEATURES)
        assert pipe.tabular(x).shape == (4, n_seq * len(STATISTICS) + extra) == (4, len(pipe.tabular_names))
    assert fitted("raw").sequence(x).tolist() == x.astype(np.float32).tolist()
    both = fitted("both")
    assert both.sequence_names == CHANNEL_NAMES + DERIVED_CHANNELS
    np.testing.assert_array_equal(both.sequence(x)[..., 15:], fitted("derived").sequence(x))


def test_tabular_statistics_and_slip_slope_by_hand() -> None:
    w = 6
    x = cruise(2, w)
    slip = np.array([0.0, 0.01, 0.02, 0.005, 0.015, 0.03])
    x[0, :, IDX["AVy_L1"]] = 20.0 * (1 + slip) / R_TRUE
    x[0, :, IDX["AVy_R1"]] = 20.0 * (1 + slip) / R_TRUE
    # Fx / Fz = 15 slip + 0.01 on the front axle
    fz_f = 1420.0 * G_STANDARD * 1.607 / 2.637
    torque = (15.0 * slip + 0.01) * fz_f * R_TRUE / 2
    x[0, :, IDX["My_WC_L1"]] = torque
    x[0, :, IDX["My_WC_R1"]] = torque
    x[1, :, IDX["Vx_SM"]] = [10, 11, 12, 13, 14, 16]
    pipe = fitted()
    tab = pipe.tabular(x)
    col = {name: i for i, name in enumerate(pipe.tabular_names)}
    assert tab[0, col["slip_slope_front"]] == pytest.approx(15.0, rel=1e-4)
    assert tab[0, col["slip_slope_front_flat"]] == 0.0
    assert tab[0, col["slip_slope_rear"]] == 0.0 and tab[0, col["slip_slope_rear_flat"]] == 1.0
    assert tab[0, col["slip_L1_mean"]] == pytest.approx(slip.mean(), rel=1e-5)
    assert tab[0, col["slip_L1_std"]] == pytest.approx(slip.std(), rel=1e-5)
    assert tab[0, col["slip_L1_min"]] == pytest.approx(0.0, abs=1e-7)
    assert tab[0, col["slip_L1_max"]] == pytest.approx(0.03, rel=1e-5)
    assert tab[0, col["slip_L1_delta"]] == pytest.approx(0.03, rel=1e-5)
    raw = fitted("raw")
    rcol = {name: i for i, name in enumerate(raw.tabular_names)}
    assert raw.tabular(x)[1, rcol["Vx_SM_delta"]] == pytest.approx(6.0)
    assert raw.tabular(x)[1, rcol["Vx_SM_mean"]] == pytest.approx(76 / 6, rel=1e-6)


def test_to_dict_from_dict_round_trip_gives_equal_outputs() -> None:
    rng = np.random.default_rng(2)
    x = cruise(20, 8) * (1 + rng.normal(0, 0.01, (20, 8, 15)))
    x[..., IDX["AVz"]] = rng.normal(0, 0.1, (20, 8))
    x[..., IDX["Steer_SW"]] = rng.normal(0, 0.5, (20, 8))
    pipe = FeaturePipeline("both", VehicleConstants(mass_kg=1500.0)).fit(x)
    back = FeaturePipeline.from_dict(json.loads(json.dumps(pipe.to_dict())), "model.json")
    assert back.vehicle == pipe.vehicle and back.wheel_radius_ == pipe.wheel_radius_
    np.testing.assert_array_equal(back.tabular(x), pipe.tabular(x))
    np.testing.assert_array_equal(back.sequence(x), pipe.sequence(x))
    assert back.tabular_names == pipe.tabular_names
    d = pipe.to_dict()
    d["vehicle"] = {**d["vehicle"], "mass_kg": -1.0}
    with pytest.raises(ValueError, match=r"model.json: .*mass_kg"):
        FeaturePipeline.from_dict(d, "model.json")
    d = pipe.to_dict()
    del d["wheel_radius_m"]
    with pytest.raises(ValueError, match="model.json: missing key 'wheel_radius_m'"):
        FeaturePipeline.from_dict(d, "model.json")


def test_raw_windows_undo_the_normaliser_and_convert_thesis_units() -> None:
    rng = np.random.default_rng(3)
    si = rng.normal(0, 5, (7, 4, 15))
    norm = Normaliser("zscore").fit_array(si.reshape(-1, 15))
    np.testing.assert_allclose(raw_windows(norm.transform(si), norm), si, atol=1e-4)
    np.testing.assert_allclose(raw_windows(norm.transform(si).reshape(7, 60), norm), si, atol=1e-4)
    thesis = np.zeros((1, 2, 15))
    thesis[..., IDX["Vx_SM"]] = 72.0
    thesis[..., IDX["AVy_L1"]] = 60.0
    thesis[..., IDX["Ax_SM"]] = 0.5
    si_vals = raw_windows(thesis)[0, 0]
    assert si_vals[IDX["Vx_SM"]] == pytest.approx(20.0)
    assert si_vals[IDX["AVy_L1"]] == pytest.approx(2 * math.pi)
    assert si_vals[IDX["Ax_SM"]] == pytest.approx(0.5 * G_STANDARD)


def test_bad_feature_set_names_the_model_and_the_feature() -> None:
    assert check_feature_set("raw", "M") == "raw" and FEATURE_SETS == ("raw", "derived", "both")
    with pytest.raises(ValueError, match=r"LSTMClassifier.*'slips'"):
        check_feature_set("slips", "LSTMClassifier")
    with pytest.raises(ValueError, match=r"SlipSlopeClassifier.*'both'.*supports 'derived'"):
        check_feature_set("both", "SlipSlopeClassifier", ("derived",))
    with pytest.raises(ValueError, match="FeaturePipeline.*'Raw'"):
        FeaturePipeline("Raw")


def test_wrong_channel_count_and_unfitted_use_are_refused() -> None:
    pipe = fitted()
    with pytest.raises(ValueError, match=r"15.*got shape \(3, 10, 14\)"):
        pipe.tabular(np.zeros((3, 10, 14)))
    with pytest.raises(ValueError, match=r"FeaturePipeline.fit.*got shape \(3, 14\)"):
        FeaturePipeline().fit(np.zeros((3, 14)))
    with pytest.raises(ValueError, match="normaliser was fitted on 3 channels"):
        raw_windows(np.zeros((1, 2, 15)), Normaliser().fit_array(np.eye(3)))
    with pytest.raises(NotFittedError):
        FeaturePipeline("raw").sequence(cruise())
    with pytest.raises(ValueError, match="cg_to_front_axle_m"):
        VehicleConstants(cg_to_front_axle_m=3.0)
    with pytest.raises(ValueError, match="driven_axle"):
        VehicleConstants(driven_axle="all")


def test_no_warning_when_fitting_on_normal_driving() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fitted()
