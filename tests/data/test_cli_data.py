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
from roadsurface.data.run_folders import read_runs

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


def row_of(out: str, first: str) -> list[str]:
    """The cells after ``first`` in its table row, or in its record when the terminal was too narrow."""
    lines = out.splitlines()
    for i, line in enumerate(lines):
        cells = [c.strip() for c in line.strip("│┃ ").split("│")]
        if cells and cells[0] == first and len(cells) > 1:
            return cells[1:]
        if line.startswith("- ") and line.split(": ", 1)[-1] == first:
            rec = []
            for nxt in lines[i + 1:]:
                if not nxt.startswith("  "):
                    break
                rec.append(nxt.split(": ", 1)[-1] if ": " in nxt else "")
            return rec
    raise AssertionError(f"no row {first!r} in {out}")


def test_inspect_shows_runs_and_channel_ranges(runs_dir: Path, tmp_path: Path) -> None:
    res = invoke("inspect", str(runs_dir))
    assert res.exit_code == 0, res.stderr
    out = res.stdout
    assert "first" in out and "carsim" in out and "straight" in out and "wet" in out and "21" in out
    assert row_of(out, "Vx_SM")[:3] == ["km/h", "60", "70"]  # 60 + 5 t over 0..2 s
    assert row_of(out, "AVz")[0] == "deg/s"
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
    ids = [c for c in res.stdout.replace("│", " ").split() if c.startswith("test_")]  # table or records
    assert len(ids) == 12 and "runs: 12 (test 12); test queries: 2575" in res.stdout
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


# ----------------------------------------------------------------------------- review findings 5, 7, 13


def stderr_lines(res) -> list[str]:  # type: ignore[no-untyped-def]
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    for line in lines:  # every line is a whole message: nothing wrapped onto a line of its own
        assert line.startswith(("error: ", "warning: ", "invalid: ")) or ".csv: " in line, lines
    return lines


def test_time_in_milliseconds_is_refused_with_the_option_to_pass(tmp_path: Path) -> None:
    f = export(tmp_path / "time_ms.csv")
    df = pd.read_csv(f)
    df["Time"] = (df["Time"] * 1000).round(6)
    df.to_csv(f, index=False)
    out = tmp_path / "runs"
    res = invoke("import", str(f), "--out", str(out), "--surface", "dry")
    assert res.exit_code == 2 and not out.exists()
    (line, summary) = stderr_lines(res)
    assert "looks like milliseconds; pass --time-unit ms (or --time-unit s to accept seconds)" in line
    assert summary.startswith("error: 1 problem(s) in 1 file(s)")
    assert invoke("validate", str(f)).exit_code == 1
    assert invoke("validate", str(f), "--time-unit", "ms").exit_code == 0
    res = invoke("import", str(f), "--out", str(out), "--surface", "dry", "--time-unit", "ms")
    assert res.exit_code == 0, res.stderr
    (run,) = read_runs(out)
    assert run.n_samples == 21 and run.duration_s == pytest.approx(2.0)
    assert invoke("import", str(f), "--out", str(out), "--time-unit", "min").exit_code == 2


def test_units_row_in_ms_is_a_units_row(tmp_path: Path) -> None:
    f = export(tmp_path / "ms_units.csv")
    df = pd.read_csv(f)
    df["Time"] = (df["Time"] * 1000).round(6)
    lines = df.to_csv(index=False).splitlines()
    f.write_text("\n".join([lines[0], ",".join(["ms", *["rpm"] * 4, "deg/s", "g", "g", *["Nm"] * 5, "deg",
                                                   "km/h", "km/h"]), *lines[1:]]))
    res = invoke("validate", str(f))
    assert res.exit_code == 0 and "is not a number" not in res.stderr, res.stderr


def test_label_contradicting_the_mu_column_names_file_column_and_value(tmp_path: Path) -> None:
    f = export(tmp_path / "with_mu.csv")
    df = pd.read_csv(f)
    df["mu"] = 0.35
    df.to_csv(f, index=False)
    res = invoke("import", str(f), "--out", str(tmp_path / "runs"), "--surface", "dry")
    assert res.exit_code == 2
    line = stderr_lines(res)[0]
    assert line.startswith(f"error: {f}, line 2 (data row 1), column 'mu': mu column 0.35 is ice by Table 5.8, "
                           "but --surface says dry")
    assert not (tmp_path / "runs").exists()
    assert invoke("import", str(f), "--out", str(tmp_path / "runs"), "--surface", "ice").exit_code == 0


def test_awkward_csv_files(tmp_path: Path) -> None:
    comma = export(tmp_path / "decimal_comma.csv")
    pd.read_csv(comma).to_csv(comma, index=False, sep=";", decimal=",")
    res = invoke("import", str(comma), "--out", str(tmp_path / "a"), "--surface", "wet")
    assert res.exit_code == 0, res.stderr
    assert stderr_lines(res) == [f"{comma}: looks like ';'-separated with decimal commas; read 0,25 as 0.25"]
    np.testing.assert_allclose(read_runs(tmp_path / "a").get("decimal_comma").data["Vx_SM"],
                               60.0 + 5.0 * np.arange(21) * 0.1, atol=1e-9)
    trunc = export(tmp_path / "trunc_last.csv")
    text = trunc.read_text()
    trunc.write_text(text[: len(text) - 30])
    res = invoke("import", str(trunc), "--out", str(tmp_path / "b"), "--surface", "wet")
    assert res.exit_code == 2 and len(stderr_lines(res)) == 2
    assert "the last line has" in res.stderr and "--lenient would repair" in res.stderr
    res = invoke("import", str(trunc), "--out", str(tmp_path / "b"), "--surface", "wet", "--lenient")
    assert res.exit_code == 0 and "warning:" in res.stderr and "looks truncated" in res.stderr
    good = export(tmp_path / "good.csv")
    res = invoke("import", str(good), "--out", str(tmp_path / "c"), "--period", "100")
    assert res.exit_code == 2 and "--period 100 s gives 1 sample" in res.stderr
    res = invoke("import", str(good), "--out", str(tmp_path / "c"), "--period", "1e-5")
    assert res.exit_code == 2 and "1000x finer than the input's median interval 0.01 s" in res.stderr
    two = export(tmp_path / "tworows.csv", n=2)
    assert invoke("validate", str(two)).exit_code == 1
    assert not (tmp_path / "c").exists()


def test_problem_count_matches_what_is_listed(tmp_path: Path) -> None:
    f = export(tmp_path / "gaps.csv")
    pd.read_csv(f).drop(index=list(range(20, 180, 20))).to_csv(f, index=False)  # 8 gaps
    res = invoke("validate", str(f))
    assert res.exit_code == 1
    assert res.stderr.count("error: ") == 4 and "and 5 more missing sample(s) in 5 more place(s)" in res.stderr
    assert "invalid: 8 problem(s) in 1 of 1 file(s)" in res.stderr
    res = invoke("import", str(f), "--out", str(tmp_path / "runs"))
    assert "error: 8 problem(s) in 1 file(s)" in res.stderr


def test_import_without_ground_truth_warns(tmp_path: Path) -> None:
    f = export(tmp_path / "unlabelled.csv")
    res = invoke("import", str(f), "--out", str(tmp_path / "runs"))
    assert res.exit_code == 0
    (line,) = stderr_lines(res)
    assert line.startswith("warning: 1 of 1 imported run(s) have no ground truth (unlabelled)")
    assert "`roadsurface train` and `evaluate` will need a surface or mu" in line
    res = invoke("import", str(f), "--out", str(tmp_path / "runs2"), "--mu", "0.5")
    assert res.exit_code == 0 and "warning" not in res.stderr


def test_catalog_reports_every_bad_row(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("maneuver,surface,target_speed_kmh\nmoonwalk,dry,10\nstraight,dry,50\nstraight,snow,10\n"
                   "straight,dry,abc\n")
    res = invoke("catalog", str(bad))
    assert res.exit_code == 2
    lines = stderr_lines(res)
    assert [line.split(", column")[0] for line in lines[:3]] == [f"error: {bad}, row {i}" for i in (1, 3, 4)]
    assert lines[3] == f"error: 3 problem(s) in catalog {bad}"


def test_brackets_in_paths_and_values_print_literally(tmp_path: Path) -> None:
    folder = tmp_path / "in [bold]x[" / "]"  # its path holds "[/]"
    folder.mkdir(parents=True)
    f = export(folder / "run [bold] [x].csv")
    out = tmp_path / "out[" / "]"
    assert "[/]" in str(f) and "[/]" in str(out)
    res = invoke("import", str(f), "--out", str(out), "--surface", "dry")
    assert res.exit_code == 0, res.stderr
    assert f"imported into {out}" in res.stdout and "run [bold] [x].csv" in res.stdout
    assert invoke("import", str(f), "--out", str(out)).stderr.count(str(out)) == 1  # refused overwrite
    res = invoke("inspect", str(out))
    assert res.exit_code == 0 and f"in {out}" in res.stdout


def test_run_ids_are_not_folded_in_narrow_tables(tmp_path: Path) -> None:
    rid = "a_rather_long_run_identifier_of_40_chars"
    out = tmp_path / "runs"
    assert invoke("import", str(export(tmp_path / "x.csv")), "--out", str(out), "--run-id", rid,
                  "--surface", "dry").exit_code == 0
    res = CliRunner().invoke(app, ["inspect", str(out)], env={"COLUMNS": "80", "NO_COLOR": "1"})
    assert res.exit_code == 0 and rid in res.stdout


LONG = "a_very_long_folder_name_[x]_" + "y" * 80


@pytest.mark.parametrize("columns", ["40", "80", "200", None])
@pytest.mark.parametrize("case", ["validate_missing", "import_missing", "validate_bad", "import_bad", "inspect_csv"])
def test_error_lines_do_not_depend_on_the_terminal_width(tmp_path: Path, columns: str | None, case: str) -> None:
    folder = tmp_path / LONG
    folder.mkdir()
    missing = folder / "no such [x] file.csv"
    bad = export(folder / "bad [x].csv")
    df = pd.read_csv(bad).astype(object)
    df.loc[4, "AVz"] = "left"
    df.to_csv(bad, index=False)
    assert len(str(missing)) > 100
    args, path = {
        "validate_missing": (["validate", str(missing)], missing),
        "import_missing": (["import", str(missing), "--out", str(tmp_path / "o")], missing),
        "validate_bad": (["validate", str(bad)], bad),
        "import_bad": (["import", str(bad), "--out", str(tmp_path / "o")], bad),
        "inspect_csv": (["inspect", str(bad)], bad),
    }[case]
    res = CliRunner().invoke(app, args, env={"COLUMNS": columns, "NO_COLOR": "1"})
    assert res.exit_code in (1, 2)
    lines = res.stderr.splitlines()
    assert all(line.startswith(("error: ", "invalid: ")) for line in lines), lines
    assert any(line.startswith(f"error: {path}") or f" {path} " in line for line in lines), lines
    assert not (tmp_path / "o").exists()
