"""``roadsurface catalog sweep``: the CSV it writes loads and simulates; bad input is one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.catalog import ALL_MANEUVERS, Catalog
from roadsurface.data.surfaces import surface_library
from roadsurface.data.sweep import sweep_catalog
from roadsurface.simulator import simulate_catalog
from roadsurface.simulator.vehicles import available_vehicles


def invoke(*args: str, columns: str = "250"):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(app, ["catalog", "sweep", *args], env={"COLUMNS": columns, "NO_COLOR": "1"})


def test_writes_a_catalog_that_loads_back_and_simulates(tmp_path: Path) -> None:
    out = tmp_path / "sweep.csv"
    res = invoke("--vehicles", "compact_suv,heavy_bev", "--surfaces", "asphalt_wet,ice,0.5",
                 "--maneuvers", "straight,increasing_speed", "--speeds", "30,60", "--seeds", "2",
                 "--duration", "2", "--out", str(out))
    assert res.exit_code == 0, res.stderr
    # 2 vehicles x 3 surfaces x (straight at 2 speeds + increasing_speed once) x 2 seeds
    assert len(res.stdout.strip().splitlines()) == 1
    line = res.stdout.strip()
    assert line.startswith(f"wrote {out}: 36 runs; vehicle: 2 values x 18 runs; surface: 3 values x 12 runs; ")
    assert "maneuver: straight 24, increasing_speed 12; speed: 3 values x 12 runs; sensor_model: default; " \
           "seed: 2 values x 18 runs; " in line
    assert "12 fewer runs because increasing_speed defines its own speed" in line
    assert line.endswith("; 0.02 h simulated in all (72 s)")  # 36 runs x 2 s
    cat = Catalog.load(out)
    expected = sweep_catalog(["compact_suv", "heavy_bev"], ["asphalt_wet", "ice", "0.5"],
                             ["straight", "increasing_speed"], [30, 60], 2, durations=2.0,
                             known_vehicles=list(available_vehicles()))
    assert cat.scenarios == expected.scenarios
    two = cat.filter(only=["sweep-compact_suv-asphalt_wet-straight-30kmh-s0",
                           "sweep-compact_suv-asphalt_wet-straight-30kmh-s1"])
    result = simulate_catalog(two, progress=False)
    assert not result.failures and [r.run_id for r in result.runs] == [s.run_id for s in two]
    for run, sc in zip(result.runs, two, strict=True):
        assert run.n_samples == 21  # 2 s at 10 Hz
        assert (run.meta.seed, run.meta.vehicle, run.meta.split) == (sc.seed, "compact_suv", sc.split)
        assert run.meta.extra["surface_type"] == "asphalt_wet"
    # the production sensors draw per-run constants from the seed: the two replicates differ
    assert result.runs[0].meta.extra["sensor_errors"] != result.runs[1].meta.extra["sensor_errors"]


def test_all_and_the_default_durations_in_the_summary(tmp_path: Path) -> None:
    out = tmp_path / "all.csv"
    # documented default durations: rollover steer 10 s, sine sweep 30 s (roadsurface.simulator.maneuvers)
    res = invoke("--vehicles", "all", "--surfaces", "all", "--maneuvers", "rollover_steer,sine_sweep_steer",
                 "--speeds", "80", "--out", str(out))
    assert res.exit_code == 0, res.stderr
    n_vehicles, n_surfaces = len(available_vehicles()), len(surface_library())
    assert res.stdout.strip().endswith(f"({n_vehicles * n_surfaces * (10 + 30)} s)")
    cat = Catalog.load(out)
    assert {s.vehicle for s in cat} == set(available_vehicles())
    assert {s.surface_type for s in cat} == set(surface_library())
    assert {s.group for s in cat} == set(available_vehicles())  # grouped by vehicle by default
    res = invoke("--surfaces", "ice", "--maneuvers", "all", "--speeds", "50", "--group-by", "none",
                 "--out", str(tmp_path / "m.csv"))
    assert res.exit_code == 0, res.stderr
    cat = Catalog.load(tmp_path / "m.csv")
    assert [s.maneuver for s in cat] == list(ALL_MANEUVERS)
    assert {s.vehicle for s in cat} == {"c_class_hatchback"} and {s.group for s in cat} == {""}


def test_an_existing_file_is_kept_unless_force(tmp_path: Path) -> None:
    out = tmp_path / "sweep.csv"
    out.write_text("mine\n")
    args = ("--surfaces", "ice", "--maneuvers", "straight", "--speeds", "40", "--out", str(out))
    res = invoke(*args)
    assert res.exit_code == 2 and out.read_text() == "mine\n"
    assert res.stderr.strip() == f"error: {out} exists; pass --force to overwrite it"
    assert invoke(*args, "--force").exit_code == 0
    assert len(Catalog.load(out)) == 1


GOOD = {"--vehicles": "c_class_hatchback", "--surfaces": "ice", "--maneuvers": "straight", "--speeds": "40"}


@pytest.mark.parametrize(("option", "value", "message"), [
    ("--vehicles", "c_class_hatchback,tractor",
     "--vehicles: unknown vehicle 'tractor'; expected one of c_class_hatchback, compact_suv, rwd_sedan, heavy_bev"),
    ("--surfaces", "asphalt_dry,gravel",
     "--surfaces: unknown surface 'gravel'; expected a surface type (asphalt_dry, asphalt_wet, cobblestone_dry, "
     "cobblestone_wet, concrete_dry, ice, snow) or a friction coefficient mu in (0, 2]"),
    ("--surfaces", "3", "--surfaces: mu 3 is outside (0, 2]"),
    ("--maneuvers", "moonwalk", "--maneuvers: unknown maneuver 'moonwalk'; expected one of double_lane_change,"),
    ("--speeds", "30,-5", "--speeds: speed -5 km/h is outside (0, 400]; target speeds must be positive"),
    ("--speeds", "30,fast", "--speeds: 'fast' is not a number (km/h)"),
    ("--speeds", "30,,60", "--speeds: '30,,60' has an empty item"),
    ("--seeds", "0", "--seeds: seeds must be a whole number >= 1 (runs per combination), got 0"),
    ("--split-fractions", "0.8,0.15,0.15", "--split-fractions: fractions 0.8, 0.15, 0.15 sum to 1.1, not 1"),
    ("--split-by", "vehicle", "--split-by: unknown split_by 'vehicle'; expected one of run, condition"),
    ("--sensor-models", "lidar", "--sensor-models: unknown sensor model 'lidar'"),
    ("--duration", "0", "--duration: duration 0.0 s must be a finite duration > 0"),
])
def test_bad_input_is_one_line_at_40_columns_and_writes_nothing(tmp_path: Path, option: str, value: str,
                                                                message: str) -> None:
    out = tmp_path / "sweep.csv"
    args = {**GOOD, option: value}
    res = invoke(*[x for kv in args.items() for x in kv], "--out", str(out), columns="40")
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: " + message), lines
    assert not out.exists()


def test_help_teaches_the_sweep_and_named_catalogs_still_print() -> None:
    env = {"COLUMNS": "100", "NO_COLOR": "1"}
    main = CliRunner().invoke(app, ["catalog", "--help"], env=env)
    assert main.exit_code == 0 and "roadsurface catalog sweep --help" in " ".join(main.stdout.split())
    res = CliRunner().invoke(app, ["catalog", "sweep", "--help"], env=env)
    assert res.exit_code == 0 and "catalog sweep [OPTIONS]" in res.stdout
    text = " ".join(res.stdout.split())
    for option in ("--vehicles", "--surfaces", "--maneuvers", "--speeds", "--seeds", "--split-fractions", "--out",
                   "--force"):
        assert option in text
    for name in surface_library():
        assert name in text  # the help lists every shipped surface type
    named = CliRunner().invoke(app, ["catalog", "thesis", "--split", "test", "--format", "csv"], env=env)
    assert named.exit_code == 0 and len(named.stdout.strip().splitlines()) == 1 + 12
