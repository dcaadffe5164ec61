"""Vehicle parameter file: the default car, its sources, and clear errors on bad files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from roadsurface.simulator.vehicle import VehicleFileError, default_vehicle, load_vehicle


def _default_doc() -> dict:
    return json.loads(json.dumps(default_vehicle().to_dict()))


def _write(tmp_path: Path, doc: dict) -> Path:
    p = tmp_path / "car.json"
    p.write_text(json.dumps(doc), encoding="utf-8")
    return p


def test_default_vehicle_is_a_c_class_fwd_hatchback_with_sources() -> None:
    v = default_vehicle()
    assert 1200 < v.body.mass_kg < 1600
    assert 2.5 < v.body.wheelbase_m < 2.8
    assert 0.55 < v.body.cg_to_rear_axle_m / v.body.wheelbase_m < 0.65  # ~60 % on the front axle
    assert v.brakes.abs_enabled
    for key in ("dimensions", "inertias_and_cg_height", "suspension", "powertrain", "tyre"):
        assert len(v.sources[key]) > 20


def test_round_trip_through_a_file(tmp_path: Path) -> None:
    p = _write(tmp_path, _default_doc())
    assert load_vehicle(p) == default_vehicle()


def test_replace_changes_one_field() -> None:
    v = default_vehicle().replace(brakes={"abs_enabled": False})
    assert not v.brakes.abs_enabled and v.body == default_vehicle().body
    with pytest.raises(KeyError, match="no field"):
        default_vehicle().replace(brakes={"abs": False})


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["body"].pop("mass_kg"), r"body: missing field\(s\) mass_kg"),
        (lambda d: d["body"].__setitem__("mass_kg", -5), r"body\.mass_kg: must be > 0"),
        (lambda d: d["body"].__setitem__("mass_kg", "heavy"), r"body\.mass_kg: 'heavy' is not a finite number"),
        (lambda d: d["steering"].__setitem__("wheels", 2), r"steering: unknown field\(s\) wheels"),
        (lambda d: d["brakes"].__setitem__("abs_enabled", 1), r"brakes\.abs_enabled: must be true or false"),
        (lambda d: d["body"].__setitem__("cg_to_front_axle_m", 3.0), r"cg_to_front_axle_m .* must be less than"),
        (lambda d: d["powertrain"].__setitem__("gear_ratios", [1.0, 2.0]), r"gear_ratios must decrease"),
        (lambda d: d["powertrain"]["engine_drag_torque_Nm"].pop(), r"engine_drag_torque_Nm has 9 values"),
    ],
)
def test_bad_files_name_the_file_and_field(tmp_path: Path, edit, message: str) -> None:  # type: ignore[no-untyped-def]
    doc = _default_doc()
    edit(doc)
    p = _write(tmp_path, doc)
    with pytest.raises(VehicleFileError, match=message) as exc:
        load_vehicle(p)
    assert str(p) in str(exc.value)


def test_invalid_json_and_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "car.json"
    p.write_text("{not json", encoding="utf-8")
    with pytest.raises(VehicleFileError, match="not valid JSON"):
        load_vehicle(p)
    with pytest.raises(FileNotFoundError, match="no such vehicle file"):
        load_vehicle(tmp_path / "missing.json")


def test_relative_tyre_path_resolves_beside_the_vehicle_file(tmp_path: Path) -> None:
    doc = _default_doc()
    doc["tyre"] = "my.tir"
    v = load_vehicle(_write(tmp_path, doc))
    assert v.tyre == str(tmp_path / "my.tir")
