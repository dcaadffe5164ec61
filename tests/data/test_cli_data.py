"""The data commands end to end: import, inspect, validate, catalog (typer's CliRunner)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.catalog import Catalog
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.runs import read_runs

ENV = {"COLUMNS": "250", "NO_COLOR": "1"}


def invoke(*args: str):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(app, list(args), env=ENV)


def export(path: Path, n: int = 201, rate_hz: float = 100.0) -> Path:
    """A 100 Hz CarSim-style export with a ramp in Vx_SM and a sine in AVz."""
    t = np.arange(n) / rate_hz
    df = pd.DataFrame({"Time": t, **{c: np.full(n, 0.25) for c in CHANNEL_NAMES}})
    df["Vx_SM"] = 60.0 + 5.0 * t
    df["AVz"] = 4.0 * np.sin(2 * np.pi * 0.5 * t)
    df.to_csv(path, index=False)
    return path


def snapshot(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}


@pytest.fixture
def runs_dir(tmp_path: Path) -> Path:
    out = tmp_path / "runs"
    res = invoke("import", str(export(tmp_path / "first.csv")), "--out", str(out), "--surface", "wet",
                 "--maneuver", "straight", "--target-speed", "60")
    assert res.exit_code == 0, res.stderr
    return out


def test_import_writes_a_10hz_run(runs_dir: Path) -> None:
    (run,) = read_runs(runs_dir)
    assert run.run_id == "first" and run.n_samples == 21 and run.meta.surface == "wet"
    assert run.meta.maneuver == "straight" and run.meta.target_speed_kmh == 60.0
    np.testing.assert_allclose(run.data["Vx_SM"], 60.0 + 5.0 * run.time, atol=1e-9)
    assert sorted(p.name for p in runs_dir.iterdir()) == ["first.parquet", "manifest.json"]


def test_existing_output_needs_force(tmp_path: Path, runs_dir: Path) -> None:
    before = snapshot(runs_dir)
    src = tmp_path / "first.csv"
    res = invoke("import", str(src), "--out", str(runs_dir), "--surface", "dry")
    assert res.exit_code == 2
    assert "--force" in res.stderr and "nothing was written" in res.stderr
    assert snapshot(runs_dir) == before
    assert read_runs(runs_dir).get("first").meta.surface == "wet"
    res = invoke("import", str(src), "--out", str(runs_dir), "--surface", "dry", "--force")
    assert res.exit_code == 0, res.stderr
    assert read_runs(runs_dir).get("first").meta.surface == "dry"


def _bad(kind: str, path: Path) -> tuple[Path, str, str]:
    """Write a bad export of ``kind``; return it, the column and the location the error must name."""
    f = export(path)
    df = pd.read_csv(f).astype(object)
    col, where = "", ""
    if kind == "missing_channel":
        df = df.drop(columns=["My_WC_R2"])
        col, where = "My_WC_R2", "line 1"
    elif kind == "duplicate_channel":
        df.columns = [c if c != "Ay_SM" else "Ax_SM" for c in df.columns]
        col, where = "Ax_SM", "line 1"
    elif kind == "non_numeric":
        df.loc[40, "Steer_SW"] = "left"
        col, where = "Steer_SW", "line 42 (data row 41)"
    elif kind == "nan":
        df.loc[50, "AVy_L2"] = "NaN"
        col, where = "AVy_L2", "line 52 (data row 51)"
    elif kind == "inf":
        df.loc[60, "Vy_SM"] = "inf"
        col, where = "Vy_SM", "line 62 (data row 61)"
    elif kind == "time_order":
        df.loc[70, "Time"] = 0.1
        col, where = "Time", "line 72 (data row 71)"
    elif kind == "gap":
        df = df.drop(index=range(80, 90))
        col, where = "Time", "line 82 (data row 81)"
    elif kind in ("ax", "ay", "vx_high", "vx_low"):
        channel, value = {"ax": ("Ax_SM", 3.2), "ay": ("Ay_SM", -3.01), "vx_high": ("Vx_SM", 450.0),
                          "vx_low": ("Vx_SM", -300.0)}[kind]
        df.loc[90, channel] = value
        col, where = channel, "line 92 (data row 91)"
    elif kind == "empty":
        f.write_text("")
        return f, "", ""
    df.to_csv(f, index=False)
    return f, col, where


BAD_KINDS = ["missing_channel", "duplicate_channel", "non_numeric", "nan", "inf", "time_order", "gap",
             "ax", "ay", "vx_high", "vx_low", "empty"]


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_bad_input_is_refused_with_location_and_writes_nothing(tmp_path: Path, runs_dir: Path, kind: str) -> None:
    good = export(tmp_path / "second.csv")
    bad, col, where = _bad(kind, tmp_path / f"bad_{kind}.csv")
    before = snapshot(runs_dir)
    res = invoke("import", str(good), str(bad), "--out", str(runs_dir))
    assert res.exit_code == 2
    assert str(bad) in res.stderr and "nothing was written" in res.stderr
    if kind == "empty":
        assert "the file is empty" in res.stderr
    else:
        assert f"{where}, column '{col}'" in res.stderr
    assert snapshot(runs_dir) == before  # not even the good file's run was written
    fresh = tmp_path / "fresh"
    assert invoke("import", str(bad), "--out", str(fresh)).exit_code == 2
    assert not fresh.exists()
    assert invoke("validate", str(bad)).exit_code == 1


def test_lenient_repairs_and_warns_with_counts(tmp_path: Path) -> None:
    f = export(tmp_path / "holes.csv")
    df = pd.read_csv(f).drop(index=[30, 31]).astype(object)
    df.loc[100, "Vx_SM"] = ""
    df.to_csv(f, index=False)
    out = tmp_path / "runs"
    res = invoke("import", str(f), "--out", str(out))
    assert res.exit_code == 2 and "--lenient would repair" in res.stderr and not out.exists()
    assert invoke("validate", str(f)).exit_code == 1
    res = invoke("validate", str(f), "--lenient")
    assert res.exit_code == 0 and "2 repairable problem(s)" in res.stdout
    res = invoke("import", str(f), "--out", str(out), "--lenient")
    assert res.exit_code == 0, res.stderr
    assert "warning:" in res.stderr
    assert "repaired 1 missing cell(s) by interpolation and bridged 1 time gap(s) (2 missing sample(s))" in res.stderr
    (run,) = read_runs(out)
    np.testing.assert_allclose(run.data["Vx_SM"], 60.0 + 5.0 * run.time, atol=1e-9)


def test_map_option_renames_columns(tmp_path: Path) -> None:
    f = export(tmp_path / "log.csv")
    pd.read_csv(f).rename(columns={"AVz": "yaw_rate", "Time": "t"}).to_csv(f, index=False)
    out = tmp_path / "runs"
    res = invoke("import", str(f), "--out", str(out))
    assert res.exit_code == 2 and "required channel AVz is missing" in res.stderr
    res = invoke("import", str(f), "--out", str(out), "--map", "yaw_rate=AVz", "--map", "t=time",
                 "--source", "log", "--mu", "0.3", "--run-id", "drive_1")
    assert res.exit_code == 0, res.stderr
    run = read_runs(out).get("drive_1")
    assert run.meta.mu == 0.3 and run.meta.source == "log"
    assert run.surface_per_sample().tolist() == [0] * run.n_samples  # mu 0.3 -> ice by Table 5.8
    inner = run.data["AVz"].to_numpy()[1:-1]
    w, h = np.pi, 0.05
    expected = 4.0 * np.sin(w * run.time[1:-1]) * np.sin(w * h) / (w * h)
    np.testing.assert_allclose(inner, expected, atol=1e-3)
    assert invoke("import", str(f), "--out", str(out), "--map", "yaw_rate").exit_code == 2


def test_usage_errors_exit_2(tmp_path: Path) -> None:
    f = export(tmp_path / "a.csv")
    out = str(tmp_path / "o")
    assert "not both" in invoke("import", str(f), "--out", out, "--surface", "dry", "--mu", "0.9").stderr
    assert invoke("import", str(f), "--out", out, "--maneuver", "wheelie").exit_code == 2
    assert invoke("import", str(f), "--out", out, "--period", "-1").exit_code == 2
    assert invoke("import", str(f), "--out", out, "--resample", "cubic").exit_code == 2
    assert not (tmp_path / "o").exists()


def test_validate_exit_codes(tmp_path: Path, runs_dir: Path) -> None:
    res = invoke("validate", str(export(tmp_path / "ok.csv")))
    assert res.exit_code == 0 and "valid:" in res.stdout
    assert invoke("validate", str(runs_dir)).exit_code == 0
    assert invoke("validate", str(runs_dir / "first.parquet")).exit_code == 0
    assert invoke("validate", str(tmp_path / "nothing_here")).exit_code == 2
    (runs_dir / "first.parquet").rename(runs_dir / "moved.parquet")
    res = invoke("validate", str(runs_dir))
    assert res.exit_code == 1
    assert "lists 'first.parquet', which is missing" in res.stderr
    assert "does not match the run id 'first'" in res.stderr


def test_inspect_shows_runs_and_channel_ranges(runs_dir: Path, tmp_path: Path) -> None:
    res = invoke("inspect", str(runs_dir))
    assert res.exit_code == 0, res.stderr
    out = res.stdout
    assert "first" in out and "carsim" in out and "straight" in out and "wet" in out and "21" in out
    vx = next(line for line in out.splitlines() if "Vx_SM" in line)
    assert "km/h" in vx and "│     60 │    70 │" in vx  # 60 + 5 t over 0..2 s
    avz = next(line for line in out.splitlines() if " AVz " in line)
    assert "deg/s" in avz
    res = invoke("inspect", str(runs_dir / "first.parquet"))
    assert res.exit_code == 0 and "1 run(s)" in res.stdout
    res = invoke("inspect", str(export(tmp_path / "x.csv")))
    assert res.exit_code == 2 and "roadsurface validate" in res.stderr


def test_catalog_thesis_csv_has_146_rows_and_test_query_sum(tmp_path: Path) -> None:
    res = invoke("catalog", "--format", "csv")
    assert res.exit_code == 0, res.stderr
    df = pd.read_csv(io.StringIO(res.stdout))
    assert len(df) == 146 and (df["split"] == "test").sum() == 12 and (df["split"] == "trainval").sum() == 134
    assert int(df.loc[df["split"] == "test", "queries"].sum()) == 2575
    assert "runs: 146 (trainval 134, test 12); test queries: 2575" in res.stderr
    f = tmp_path / "mine.csv"
    f.write_text(res.stdout)
    again = invoke("catalog", str(f), "--format", "csv")
    assert again.stdout == res.stdout  # the printed CSV reads back as the same catalog
    assert [s.run_id for s in Catalog.read(f)] == [s.run_id for s in Catalog.thesis()]


def test_catalog_table_and_split(tmp_path: Path) -> None:
    res = invoke("catalog")
    assert res.exit_code == 0
    assert "runs: 146 (trainval 134, test 12); test queries: 2575" in res.stdout
    assert res.stdout.count("trainval_") == 134
    res = invoke("catalog", "thesis", "--split", "test")
    assert res.stdout.count("│ test_") == 12 and "runs: 12 (test 12); test queries: 2575" in res.stdout
    bad = tmp_path / "bad.csv"
    bad.write_text("maneuver,surface\nmoonwalk,dry\n")
    res = invoke("catalog", str(bad))
    assert res.exit_code == 2 and "unknown maneuver 'moonwalk'" in res.stderr
    assert invoke("catalog", "--format", "xml").exit_code == 2
    assert invoke("catalog", "--split", "holdout").exit_code == 2


def test_cell_text_is_printed_literally(tmp_path: Path) -> None:
    f = export(tmp_path / "markup.csv")
    df = pd.read_csv(f).astype(object)
    df.loc[3, "AVz"] = "[/]"  # would be Rich markup if not escaped
    df.to_csv(f, index=False)
    res = invoke("validate", str(f))
    assert res.exit_code == 1 and "'[/]' is not a number" in res.stderr


def test_help_teaches() -> None:
    for cmd in ("import", "inspect", "validate", "catalog"):
        res = invoke(cmd, "--help")
        assert res.exit_code == 0 and "Usage" in res.stdout
    assert "--lenient" in invoke("import", "--help").stdout
