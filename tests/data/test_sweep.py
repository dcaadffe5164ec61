"""Factorial sweep catalogs (roadsurface.data.sweep): order, run ids, seeds, splits, errors, 10,000 rows."""

from __future__ import annotations

import hashlib
import itertools
import math
import time
from collections import Counter

import pytest

from roadsurface.data import sweep as sweep_module
from roadsurface.data.catalog import ALL_MANEUVERS, Catalog, CatalogError
from roadsurface.data.surfaces import surface_library
from roadsurface.data.sweep import (
    SEED_RANGE,
    SweepError,
    describe_counts,
    run_seed,
    split_number,
    sweep_catalog,
    sweep_counts,
)

VEHICLES = ("c_class_hatchback", "compact_suv", "rwd_sedan", "heavy_bev")
SURFACES = ("asphalt_dry", "asphalt_wet", "snow", "ice", "0.3")
MANEUVERS = ("double_lane_change", "sine_sweep_steer", "straight", "brake_in_turn", "s_turn_clothoids")
SPEEDS = tuple(float(v) for v in range(20, 220, 20))  # 10 speeds
SEEDS = 10  # 4 x 5 x 5 x 10 x 10 = 10,000 runs


def big() -> Catalog:
    return sweep_catalog(VEHICLES, SURFACES, MANEUVERS, SPEEDS, SEEDS, known_vehicles=VEHICLES)


def test_ten_thousand_rows_in_under_a_second_unique_and_balanced() -> None:
    timings = []
    for _ in range(2):  # the better of two: the machine is shared
        t0 = time.perf_counter()
        cat = big()
        timings.append(time.perf_counter() - t0)
    assert min(timings) < 1.0, timings
    assert len(cat) == 10_000
    assert len({s.run_id for s in cat}) == 10_000
    assert len({s.seed for s in cat}) == 10_000
    counts = sweep_counts(cat)
    expected = {"vehicle": 2500, "surface": 2000, "maneuver": 2000, "speed": 1000, "seed": 1000}
    for factor, n in expected.items():
        assert set(counts.per_factor[factor].values()) == {n}, factor
    assert counts.per_factor["sensor_model"] == {"default": 10_000} and counts.collapsed == 0
    # every combination of the factors exactly once per seed index
    combos = Counter((s.vehicle, s.surface_type or s.mu, s.maneuver, s.target_speed_kmh) for s in cat)
    assert len(combos) == 1000 and set(combos.values()) == {SEEDS}
    # splits: each run independently train/val/test with p = 0.7/0.15/0.15 -> binomial counts, 4 sigma
    splits = Counter(s.split for s in cat)
    for name, p in (("train", 0.7), ("val", 0.15), ("test", 0.15)):
        sigma = math.sqrt(10_000 * p * (1 - p))
        assert abs(splits[name] - 10_000 * p) < 4 * sigma, splits


def test_rows_follow_the_documented_product_order() -> None:
    cat = big()
    product = itertools.product(VEHICLES, SURFACES, MANEUVERS, SPEEDS, range(SEEDS))
    library = surface_library()
    for sc, (car, surface, move, speed, k) in zip(cat, product, strict=True):
        token = surface if surface in library else f"mu{surface}"
        assert sc.run_id == f"sweep-{car}-{token}-{move}-{speed:g}kmh-s{k}"
        assert (sc.vehicle, sc.maneuver, sc.target_speed_kmh) == (car, move, speed)
    assert cat.scenarios[1].run_id == "sweep-c_class_hatchback-asphalt_dry-double_lane_change-20kmh-s1"
    assert cat.scenarios[SEEDS].run_id == "sweep-c_class_hatchback-asphalt_dry-double_lane_change-40kmh-s0"


def test_seed_is_blake2b_of_the_run_id_and_a_row_does_not_depend_on_its_sweep() -> None:
    cat = big()
    low, high = SEED_RANGE
    for sc in cat.scenarios[:50]:
        digest = hashlib.blake2b(sc.run_id.encode(), digest_size=8, person=b"rs-sweep-seed").digest()
        assert sc.seed == low + int.from_bytes(digest, "big") % (high - low) == run_seed(sc.run_id)
    assert all(2**32 <= s.seed < 2**53 and float(s.seed) == s.seed for s in cat)  # exact in float64
    small = sweep_catalog(["heavy_bev"], ["0.3", "ice"], ["straight"], [60.0, 180.0], 3, known_vehicles=VEHICLES)
    by_id = {s.run_id: s for s in cat}
    assert len(small) == 12
    for sc in small:
        assert by_id[sc.run_id] == sc  # same row, same seed and split, whatever else the sweep holds
    assert [s.seed for s in big()] == [s.seed for s in cat]  # deterministic


def test_surface_names_and_numbers_follow_the_library_and_table_5_8() -> None:
    lib = surface_library()
    cat = sweep_catalog(["c_class_hatchback"], ["ice", "snow", "asphalt_wet", 0.39, "0.4", 0.7],
                        ["constant_speed"], [50])
    rows = {s.run_id.split("-")[2]: s for s in cat}
    assert rows["ice"].surface_type == "ice" and rows["ice"].mu == round(lib["ice"].peak_mu, 4) == 0.05
    assert rows["snow"].surface == "ice"  # peak 0.19 < 0.4 (Table 5.8)
    assert rows["asphalt_wet"].mu == round(lib["asphalt_wet"].peak_mu, 4)
    # Table 5.8: ice < 0.4 <= wet < 0.7 <= dry
    assert [(rows[k].surface, rows[k].mu, rows[k].surface_type) for k in ("mu0.39", "mu0.4", "mu0.7")] == [
        ("ice", 0.39, ""), ("wet", 0.4, ""), ("dry", 0.7, "")]


def test_csv_round_trip_gives_the_same_rows() -> None:
    cat = sweep_catalog(VEHICLES[:2], ["asphalt_dry", "0.25"], ["straight", "increasing_speed", "random_inputs"],
                        [30, 62.5], 2, durations={"straight": 12.5}, sensor_models=("ideal", "production"))
    frame = cat.to_frame()
    frame["seed"] = frame["seed"].astype("Int64")
    back = Catalog.from_csv_text(frame.to_csv(index=False), "sweep.csv")
    assert back.scenarios == cat.scenarios


def test_speedless_maneuvers_get_one_row_per_combination() -> None:
    cat = sweep_catalog(["c_class_hatchback"], ["asphalt_dry"], ["straight", "increasing_speed", "accelerate_and_brake"],
                        [30, 60, 90], 2)
    per = Counter(s.maneuver for s in cat)
    assert per == {"straight": 6, "increasing_speed": 2, "accelerate_and_brake": 2}
    assert {s.target_speed_kmh for s in cat if s.maneuver != "straight"} == {None}
    assert "sweep-c_class_hatchback-asphalt_dry-increasing_speed-na-s1" in {s.run_id for s in cat}
    counts = sweep_counts(cat)
    assert counts.collapsed == 2 * 2 * (3 - 1)  # 2 maneuvers x 2 seeds x the 2 speeds not made
    assert "8 fewer runs because increasing_speed, accelerate_and_brake define their own speed" in describe_counts(counts)
    only = sweep_catalog(["c_class_hatchback"], ["ice"], ["increasing_speed"], [], 3)  # no speed needed
    assert len(only) == 3


def test_split_fractions_and_split_by_condition() -> None:
    args = (VEHICLES, SURFACES, MANEUVERS[:2], SPEEDS[:5], 4)
    assert {s.split for s in sweep_catalog(*args, split_fractions=(1, 0, 0))} == {"train"}
    assert {s.split for s in sweep_catalog(*args, split_fractions=(0, 0, 1))} == {"test"}
    cat = sweep_catalog(*args, split_by="condition")
    by_condition: dict[str, set[str]] = {}
    for s in cat:
        by_condition.setdefault(s.run_id.rsplit("-", 1)[0], set()).add(s.split)
    assert len(by_condition) == 200 and all(len(v) == 1 for v in by_condition.values())
    assert {next(iter(v)) for v in by_condition.values()} == {"train", "val", "test"}
    # the split draw is uniform: the mean of 10,000 draws is 1/2 within 4 sigma (sigma = sqrt(1/12 / n))
    draws = [split_number(s.run_id) for s in big()]
    assert abs(sum(draws) / len(draws) - 0.5) < 4 * math.sqrt(1 / 12 / len(draws))


def test_durations_sensor_models_and_groups() -> None:
    cat = sweep_catalog(["rwd_sedan"], ["ice"], ["straight", "rollover_steer"], [40], 1,
                        durations={"straight": 15.0}, sensor_models=("ideal", "production"),
                        group_by=("surface", "speed", "sensor_model"))
    assert [(s.maneuver, s.duration_s, s.sensor_model, s.group) for s in cat] == [
        ("straight", 15.0, "ideal", "ice-40kmh-ideal"), ("straight", 15.0, "production", "ice-40kmh-production"),
        ("rollover_steer", None, "ideal", "ice-40kmh-ideal"), ("rollover_steer", None, "production", "ice-40kmh-production"),
    ]
    assert cat.scenarios[0].run_id == "sweep-rwd_sedan-ice-straight-40kmh-ideal-s0"
    flat = sweep_catalog(["rwd_sedan"], ["ice"], ["straight"], [40], 2, durations=8, group_by=())
    assert [(s.duration_s, s.group) for s in flat] == [(8.0, ""), (8.0, "")]
    assert [s.group for s in sweep_catalog(["rwd_sedan"], ["ice"], ["straight"], [40], 2, group_by=("seed",))] == [
        "s0", "s1"]


@pytest.mark.parametrize(("kwargs", "factor", "words"), [
    ({"vehicles": ["tractor"]}, "vehicles", ["unknown vehicle 'tractor'", "expected one of " + ", ".join(VEHICLES)]),
    ({"vehicles": ["c_class_hatchback", "c_class_hatchback"]}, "vehicles", ["'c_class_hatchback' is given twice"]),
    ({"surfaces": ["gravel"]}, "surfaces", ["unknown surface 'gravel'", "asphalt_dry, asphalt_wet, cobblestone_dry",
                                            "mu in (0, 2]"]),
    ({"surfaces": ["dry"]}, "surfaces", ["'dry' is a surface class, not a surface type", "asphalt_dry"]),
    ({"surfaces": [2.5]}, "surfaces", ["mu 2.5 is outside (0, 2]"]),
    ({"surfaces": ["0"]}, "surfaces", ["mu 0 is outside (0, 2]"]),
    ({"surfaces": ["0.5", 0.50]}, "surfaces", ["surface 'mu0.5' is given twice"]),
    ({"maneuvers": ["moonwalk"]}, "maneuvers", ["unknown maneuver 'moonwalk'", ", ".join(ALL_MANEUVERS)]),
    ({"speeds_kmh": [0]}, "speeds_kmh", ["speed 0 km/h is outside (0, 400]"]),
    ({"speeds_kmh": [-10]}, "speeds_kmh", ["speed -10 km/h is outside (0, 400]"]),
    ({"speeds_kmh": [401]}, "speeds_kmh", ["speed 401 km/h is outside (0, 400]"]),
    ({"speeds_kmh": [float("nan")]}, "speeds_kmh", ["speed nan km/h"]),
    ({"speeds_kmh": ["fast"]}, "speeds_kmh", ["speed 'fast' is not a number"]),
    ({"speeds_kmh": []}, "speeds_kmh", ["give at least one target speed (km/h) for straight"]),
    ({"seeds": 0}, "seeds", ["seeds must be a whole number >= 1", "got 0"]),
    ({"seeds": -2}, "seeds", ["got -2"]),
    ({"seeds": 1.5}, "seeds", ["got 1.5"]),
    ({"seeds": True}, "seeds", ["got True"]),
    ({"split_fractions": (0.5, 0.5, 0.5)}, "split_fractions", ["0.5, 0.5, 0.5 sum to 1.5, not 1"]),
    ({"split_fractions": (1.1, -0.1, 0.0)}, "split_fractions", ["finite and >= 0"]),
    ({"split_fractions": (0.9, 0.1)}, "split_fractions", ["give 3 fractions (train, val, test), got 2"]),
    ({"split_by": "maneuver"}, "split_by", ["unknown split_by 'maneuver'; expected one of run, condition"]),
    ({"group_by": ["colour"]}, "group_by", ["unknown factor 'colour'; expected one of vehicle, surface, maneuver"]),
    ({"sensor_models": ["lidar"]}, "sensor_models", ["unknown sensor model 'lidar'; expected one of ideal, production"]),
    ({"durations": -1.0}, "durations", ["duration -1.0 s must be a finite duration > 0"]),
    ({"durations": {"moonwalk": 3.0}}, "durations", ["unknown maneuver 'moonwalk'"]),
    ({"vehicles": []}, "vehicles", ["give at least one value"]),
    ({"surfaces": "ice"}, "surfaces", ["give a list of values, not the text 'ice'"]),
])
def test_bad_factor_values_name_the_value_and_the_valid_ones(kwargs, factor, words) -> None:  # type: ignore[no-untyped-def]
    args = {"vehicles": ["c_class_hatchback"], "surfaces": ["ice"], "maneuvers": ["straight"], "speeds_kmh": [60],
            "seeds": 1, "known_vehicles": VEHICLES, **kwargs}
    with pytest.raises(SweepError) as info:
        sweep_catalog(**args)
    assert info.value.factor == factor
    message = str(info.value)
    assert "\n" not in message
    for w in words:
        assert w in message


def test_vehicle_names_without_a_registry_are_only_checked_to_be_names() -> None:
    assert len(sweep_catalog(["my_truck"], ["ice"], ["straight"], [60])) == 1
    with pytest.raises(SweepError, match="'cars/my truck.json' is not a registered vehicle name"):
        sweep_catalog(["cars/my truck.json"], ["ice"], ["straight"], [60])


def test_a_seed_collision_is_refused_not_ignored(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sweep_module, "run_seed", lambda run_id: 2**40)
    with pytest.raises(CatalogError, match=r"runs 'sweep-a-ice-straight-60kmh-s0' and 'sweep-a-ice-straight-60kmh-s1' "
                                           r"hash to the same seed 1099511627776"):
        sweep_catalog(["a"], ["ice"], ["straight"], [60], 2)
