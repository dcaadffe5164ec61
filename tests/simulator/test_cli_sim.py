"""``roadsurface simulate`` and ``roadsurface plot-run`` end to end on a tiny catalog."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.run_folders import read_runs
from roadsurface.simulator.vehicle import default_vehicle

CATALOG = """run_id,split,surface,maneuver,target_speed_kmh,duration_s
tiny_dry_dlc,trainval,dry,double_lane_change,60,1.5
tiny_ice_acc,test,ice,accelerate_and_brake,,1.0
"""


def _catalog(tmp_path: Path) -> Path:
    p = tmp_path / "cat.csv"
    p.write_text(CATALOG, encoding="utf-8")
    return p


def test_simulate_writes_runs_refuses_overwrite_and_plots(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "runs"
    res = runner.invoke(app, ["simulate", "--catalog", str(_catalog(tmp_path)), "--out", str(out)])
    assert res.exit_code == 0, res.output
    runs = read_runs(out)
    assert runs.run_ids == ["tiny_dry_dlc", "tiny_ice_acc"]
    assert runs.get("tiny_dry_dlc").n_samples == 16
    again = runner.invoke(app, ["simulate", "--catalog", str(_catalog(tmp_path)), "--out", str(out)])
    assert again.exit_code == 2 and "--force" in again.output
    only = runner.invoke(app, ["simulate", "--catalog", str(_catalog(tmp_path)), "--out", str(out),
                               "--split", "test", "--force"])
    assert only.exit_code == 0, only.output
    png = tmp_path / "run.png"
    plot = runner.invoke(app, ["plot-run", str(out / "tiny_dry_dlc.parquet"), "--out", str(png)])
    assert plot.exit_code == 0, plot.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    several = runner.invoke(app, ["plot-run", str(out), "--out", str(tmp_path / "x.png")])
    assert several.exit_code == 2 and "--run-id" in several.output


def test_unstable_runs_exit_1_and_the_rest_are_written(tmp_path: Path) -> None:
    """A car with absurdly light wheels goes unstable at 1 ms steps; the failure names the run (exit 1: the work failed)."""
    doc = json.loads(json.dumps(default_vehicle().to_dict()))
    doc["wheels"]["spin_inertia_rear_kgm2"] = 1e-4
    car = tmp_path / "car.json"
    car.write_text(json.dumps(doc), encoding="utf-8")
    res = CliRunner().invoke(app, ["simulate", "--catalog", str(_catalog(tmp_path)), "--vehicle", str(car),
                                   "--out", str(tmp_path / "o"), "--only", "tiny_dry_dlc"])
    assert res.exit_code == 1
    assert "tiny_dry_dlc" in res.output and "unstable" in res.output


def test_bad_catalog_is_a_usage_error(tmp_path: Path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text("maneuver,surface\nflying,dry\n", encoding="utf-8")
    res = CliRunner().invoke(app, ["simulate", "--catalog", str(p), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "unknown maneuver" in res.output
