"""Every bad-input case is found, located (file, column, line / row) and typed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.column_checks import (
    check_labels,
    check_range,
    find_gaps,
    missing_runs,
    parse_numeric,
)
from roadsurface.data.column_map import parse_mapping
from roadsurface.data.csv_reader import read_csv
from roadsurface.data.problems import (
    MAX_REPORTS_PER_KIND,
    DataValidationError,
    Problem,
    ValidationReport,
    count_problems,
    csv_locator,
    sample_locator,
)
from roadsurface.data.run_checks import validate_run, validate_run_file, validate_run_folder
from roadsurface.data.run_folders import write_runs
from roadsurface.data.run_metadata import RunMetadata
from roadsurface.data.runs import Run, write_run
from roadsurface.data.samples import ImportOptions


def good_frame(n: int = 60, rate_hz: float = 100.0) -> pd.DataFrame:
    """A valid CarSim-style table as text cells (so tests can put anything in a cell)."""
    t = np.arange(n) / rate_hz
    df = pd.DataFrame({"Time": t, **{c: np.full(n, 0.5) for c in CHANNEL_NAMES}})
    df["Vx_SM"] = 80.0 + t
    return df.astype(object)


def write(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False)
    return path


def errors(path: Path, **opts: object) -> list[Problem]:
    data, report = read_csv(path, ImportOptions(**opts))  # type: ignore[arg-type]
    return report.errors


def only(problems: list[Problem]) -> Problem:
    assert len(problems) == 1, [str(p) for p in problems]
    return problems[0]


def test_good_file_has_no_problem(tmp_path: Path) -> None:
    data, report = read_csv(write(good_frame(), tmp_path / "ok.csv"))
    assert report.ok and not report.problems and data is not None
    assert data.median_interval_s == pytest.approx(0.01)


def test_missing_channel_names_it_with_a_hint(tmp_path: Path) -> None:
    df = good_frame().drop(columns=["Ax_SM"])
    p = only(errors(write(df, tmp_path / "m.csv")))
    assert (p.code, p.column, p.line) == ("missing_channel", "Ax_SM", 1)
    assert str(p).startswith(f"{tmp_path / 'm.csv'}, line 1, column 'Ax_SM': required channel Ax_SM is missing")
    df = good_frame().rename(columns={"Ax_SM": "ax_sm"})
    p = only(errors(write(df, tmp_path / "m2.csv")))
    assert "did you mean 'ax_sm'? (--map ax_sm=Ax_SM)" in p.message


def test_missing_time_column(tmp_path: Path) -> None:
    df = good_frame().rename(columns={"Time": "zeit"})
    p = only(errors(write(df, tmp_path / "t.csv")))
    assert (p.code, p.column) == ("missing_channel", "time")


def test_duplicate_channels(tmp_path: Path) -> None:
    f = tmp_path / "d.csv"
    df = good_frame()
    text = df.to_csv(index=False).splitlines()
    header = text[0].replace("Ay_SM", "AVz")  # two columns named AVz, none Ay_SM
    f.write_text("\n".join([header, *text[1:]]))
    errs = errors(f)
    dup = next(p for p in errs if p.code == "duplicate_channel")
    assert dup.line == 1 and "'AVz' (column 6)" in dup.message and "'AVz' (column 8)" in dup.message
    assert {p.code for p in errs} == {"duplicate_channel", "missing_channel"}
    # a mapped column that collides with an existing one
    df["yaw"] = 1.0
    p = only(errors(write(df, tmp_path / "d2.csv"), mapping=parse_mapping(["yaw=AVz"])))
    assert p.code == "duplicate_channel" and "yaw (-> AVz)" in str(p.column)


def test_map_of_an_absent_column(tmp_path: Path) -> None:
    p = only(errors(write(good_frame(), tmp_path / "a.csv"), mapping={"yaw_rate": "Ay_SM"}))
    assert (p.code, p.column, p.line) == ("mapping", "yaw_rate", 1)


def test_non_numeric_cell(tmp_path: Path) -> None:
    df = good_frame()
    df.loc[9, "Ay_SM"] = "0.3g"
    p = only(errors(write(df, tmp_path / "n.csv")))
    assert (p.code, p.column, p.line, p.row, p.value) == ("non_numeric", "Ay_SM", 11, 10, "0.3g")
    assert "line 11 (data row 10), column 'Ay_SM': '0.3g' is not a number" in str(p)


def test_nan_and_empty_cells(tmp_path: Path) -> None:
    df = good_frame()
    df.loc[5, "My_SW"] = "NaN"
    df.loc[20, "AVy_R2"] = ""
    errs = errors(write(df, tmp_path / "nan.csv"))
    assert [(p.code, p.column, p.row, p.repairable) for p in errs] == [
        ("missing_value", "My_SW", 6, True), ("missing_value", "AVy_R2", 21, True)]


def test_nan_at_the_edge_or_too_long_is_not_repairable(tmp_path: Path) -> None:
    df = good_frame()
    df.loc[0, "My_SW"] = "nan"
    df.loc[10:14, "Steer_SW"] = ""
    errs = errors(write(df, tmp_path / "nan.csv"), lenient=True)
    assert [(p.column, p.row) for p in errs] == [("My_SW", 1), ("Steer_SW", 11)]
    assert "start of the data" in errs[0].message and "5 consecutive missing values" in errs[1].message


def test_infinite_values(tmp_path: Path) -> None:
    df = good_frame()
    df.loc[3, "Vy_SM"] = "inf"
    df.loc[4, "Vy_SM"] = "-Infinity"
    errs = errors(write(df, tmp_path / "inf.csv"), lenient=True)
    assert [(p.code, p.row, p.value) for p in errs] == [("infinite", 4, "inf"), ("infinite", 5, "-Infinity")]


def test_empty_inputs(tmp_path: Path) -> None:
    (tmp_path / "zero.csv").write_text("")
    (tmp_path / "header.csv").write_text(",".join(["Time", *CHANNEL_NAMES]) + "\n")
    (tmp_path / "one.csv").write_text(",".join(["Time", *CHANNEL_NAMES]) + "\n" + ",".join(["0"] * 16) + "\n")
    assert only(errors(tmp_path / "zero.csv")).message == "the file is empty"
    assert "no data rows" in only(errors(tmp_path / "header.csv")).message
    p = only(errors(tmp_path / "one.csv"))
    assert p.code == "empty" and p.line == 2 and "at least 2 samples" in p.message
    p = only(errors(tmp_path / "absent.csv"))
    assert p.code == "unreadable" and p.file.endswith("absent.csv")


def test_time_not_strictly_increasing(tmp_path: Path) -> None:
    df = good_frame()
    df.loc[30, "Time"] = df.loc[29, "Time"]  # repeated time
    df.loc[41, "Time"] = 0.2  # goes back
    errs = errors(write(df, tmp_path / "order.csv"), lenient=True)
    assert [(p.code, p.column, p.line) for p in errs] == [("time_order", "Time", 32), ("time_order", "Time", 43)]
    assert "0.29 s is not after the previous row's 0.29 s" in errs[0].message


def test_gap_longer_than_max_gap(tmp_path: Path) -> None:
    df = good_frame().drop(index=range(20, 26)).reset_index(drop=True)  # 6 missing samples
    p = only(errors(write(df, tmp_path / "gap.csv"), max_gap=3))
    assert (p.code, p.column, p.line, p.repairable) == ("gap", "Time", 22, False)
    assert "about 6 missing sample(s)" in p.message and "after line 21" in p.message
    assert only(errors(tmp_path / "gap.csv", max_gap=6)).repairable
    assert not errors(tmp_path / "gap.csv", max_gap=6, lenient=True)


def test_blank_line_inside_data_is_an_error_trailing_blank_lines_are_not(tmp_path: Path) -> None:
    f = tmp_path / "blank.csv"
    lines = good_frame().to_csv(index=False).splitlines()
    f.write_text("\n".join(lines) + "\n\n\n")
    assert not errors(f)
    f.write_text("\n".join([*lines[:10], "", *lines[10:]]))
    p = next(p for p in errors(f, lenient=True) if p.column == "Time")
    assert p.line == 11 and "time column must be complete" in p.message


def test_line_with_too_many_fields(tmp_path: Path) -> None:
    f = tmp_path / "wide.csv"
    lines = good_frame().to_csv(index=False).splitlines()
    lines[7] += ",1"
    f.write_text("\n".join(lines))
    p = only(errors(f))
    assert (p.code, p.line) == ("parse", 8) and "17 fields where the header has 16" in p.message


@pytest.mark.parametrize(
    ("channel", "value", "bound"),
    [("Ax_SM", 3.5, "[-3, 3] g"), ("Ay_SM", -3.2, "[-3, 3] g"), ("Vx_SM", 401.0, "[-250, 400] km/h"),
     ("Vx_SM", -260.0, "[-250, 400] km/h"), ("AVz", 400.0, "deg/s")],
)
def test_values_outside_physical_range(tmp_path: Path, channel: str, value: float, bound: str) -> None:
    df = good_frame()
    df.loc[12, channel] = value
    p = only(errors(write(df, tmp_path / "r.csv"), lenient=True))
    assert (p.code, p.column, p.line, p.row) == ("range", channel, 14, 13)
    assert f"{value:g}" in p.message and bound in p.message


def test_many_bad_cells_are_capped_and_counted(tmp_path: Path) -> None:
    df = good_frame()
    df.loc[10:19, "Ax_SM"] = 5.0
    errs = errors(write(df, tmp_path / "many.csv"))
    assert len(errs) == MAX_REPORTS_PER_KIND + 1
    assert [p.row for p in errs[:MAX_REPORTS_PER_KIND]] == [11, 12, 13]
    assert "and 7 more value(s)" in errs[-1].message and errs[-1].row == 14


def test_units_row_with_wrong_unit(tmp_path: Path) -> None:
    f = tmp_path / "u.csv"
    lines = good_frame().to_csv(index=False).splitlines()
    units = ["s", *["rpm"] * 4, "rad/s", "g", "g", *["N-m"] * 5, "deg", "kph", "km/h"]
    f.write_text("\n".join([lines[0], ",".join(units), *lines[1:]]))
    p = only(errors(f))
    assert (p.code, p.column, p.line, p.value) == ("unit", "AVz", 2, "rad/s")


def test_labels_and_ranges_helpers() -> None:
    probs = check_labels(np.array([0, 1, 3, 2.0]), "surface", "f", "surface", sample_locator)
    assert [(p.row, p.value) for p in probs] == [(3, "3")]
    probs = check_labels(np.array([0.5, 0.0, 2.5]), "mu", "f", "mu", sample_locator)
    assert [p.row for p in probs] == [2, 3]
    assert check_range(np.array([np.nan, 0.0, 2.9]), "Ax_SM", "f", "Ax_SM", sample_locator) == []


def test_gap_and_run_helpers() -> None:
    med, gaps = find_gaps(np.array([0.0, 0.1, 0.2, 0.5, 0.6, 0.75]))
    assert med == pytest.approx(0.1)
    assert [(g.before, g.missing_samples) for g in gaps] == [(2, 2)]  # 0.15 s is within 1.5 x median
    assert missing_runs(np.array([1, 1, 0, 0, 1, 0, 1], dtype=bool)) == [(0, 2), (4, 5), (6, 7)]


# ----------------------------------------------------------------------------- run files


def ten_hz_run(run_id: str = "r", n: int = 30) -> Run:
    t = np.arange(n) * 0.1
    data = {"time": t, **{c: np.zeros(n) for c in CHANNEL_NAMES}}
    return Run(RunMetadata(run_id, surface="ice"), pd.DataFrame(data))


def test_validate_run_finds_nan_period_range_and_labels() -> None:
    run = ten_hz_run()
    assert validate_run(run, "r.parquet") == []
    bad = run.data.copy()
    bad.loc[4, "AVz"] = np.nan
    bad.loc[7, "Ay_SM"] = -4.0
    bad.loc[20:, "time"] += 0.05
    bad["surface"] = 0
    bad.loc[2, "surface"] = 5
    probs = validate_run(Run(run.meta, bad), "r.parquet")
    found = {(p.code, p.column, p.row) for p in probs}
    assert found == {("missing_value", "AVz", 5), ("range", "Ay_SM", 8), ("period", "time", 21),
                     ("label", "surface", 3)}
    assert "row 21, column 'time': time step 0.15 s differs" in str(next(p for p in probs if p.code == "period"))


def test_validate_run_file_and_folder(tmp_path: Path) -> None:
    write_runs([ten_hz_run("a"), ten_hz_run("b")], tmp_path / "runs")
    reports = validate_run_folder(tmp_path / "runs")
    assert all(r.ok for r in reports) and len(reports) == 3
    (tmp_path / "runs" / "b.parquet").unlink()
    reports = validate_run_folder(tmp_path / "runs")
    p = only([p for r in reports for p in r.errors])
    assert p.code == "run_format" and "lists 'b.parquet', which is missing" in p.message
    write_run(ten_hz_run("c"), tmp_path / "renamed.parquet")
    p = only(validate_run_file(tmp_path / "renamed.parquet").errors)
    assert "does not match the run id 'c'" in p.message
    (tmp_path / "junk.parquet").write_text("not parquet")
    assert only(validate_run_file(tmp_path / "junk.parquet").errors).code == "run_format"


def test_many_repairable_holes_are_summarised_and_stay_repairable(tmp_path: Path) -> None:
    df = good_frame()
    for i in range(5, 50, 5):  # 9 isolated holes
        df.loc[i, "My_SW"] = ""
    df.loc[0, "My_SW"] = ""  # plus one at the edge: never repairable
    f = write(df, tmp_path / "holes.csv")
    errs = errors(f)
    assert [p.repairable for p in errs] == [False, True, True, True, True]
    assert errs[0].row == 1
    assert errs[-1].message == "and 6 more missing cell(s) in 6 more place(s); all repairable with --lenient"
    (only_error,) = errors(f, lenient=True)
    assert only_error.row == 1 and "start of the data" in only_error.message


def test_timestamp_jitter_is_no_gap() -> None:
    rng = np.random.default_rng(7)
    nominal = np.arange(2000) * 0.01
    t = nominal + rng.uniform(-0.003, 0.003, nominal.size)  # up to 0.3 of an interval late or early
    assert (np.diff(t) > 0.015).sum() > 20
    med, gaps = find_gaps(t)
    assert med == pytest.approx(0.01, rel=0.05) and gaps == []
    # a slow clock drift does not add up to gaps either
    _, gaps = find_gaps(nominal * 1.0004 + rng.uniform(-0.003, 0.003, nominal.size))
    assert gaps == []
    # real missing samples in the jittered log: found, and counted right
    keep = np.ones(t.size, dtype=bool)
    keep[[300, 1200, 1201, 1202]] = False
    _, gaps = find_gaps(t[keep])
    assert [(g.before, g.missing_samples) for g in gaps] == [(299, 1), (1198, 3)]


def test_problem_count_includes_the_summarised_ones(tmp_path: Path) -> None:
    df = good_frame(200)
    for i in range(20, 180, 20):  # 8 gaps of 1 missing sample each
        df = df.drop(index=i)
    f = write(df, tmp_path / "gaps.csv")
    _, report = read_csv(f)
    listed = report.errors
    assert len(listed) == MAX_REPORTS_PER_KIND + 1 and listed[-1].count == 5
    assert "and 5 more missing sample(s) in 5 more place(s)" in listed[-1].message
    assert count_problems(listed) == 8
    assert str(DataValidationError([report])).startswith("8 problem(s) in 1 file(s)")
    df = good_frame()
    df.loc[10:19, "Ax_SM"] = 5.0
    errs = errors(write(df, tmp_path / "many.csv"))
    assert count_problems(errs) == 10 and errs[-1].count == 7
    assert count_problems(ValidationReport("x").errors) == 0


def test_parse_numeric_decimal_commas_and_huge_numbers() -> None:
    cells = pd.Series(["0,25", "-1,5e3", "1.234,5", "", "9" * 400, "12", None], dtype=object)
    col, probs = parse_numeric(cells, "f", "c", csv_locator(2), decimal_comma=True)
    assert col.values[:2].tolist() == [0.25, -1500.0] and col.values[5] == 12.0
    assert col.missing.tolist() == [False, False, False, True, False, False, True]
    assert [(p.code, p.value) for p in probs] == [("non_numeric", "1.234,5"), ("infinite", "9" * 400)]
    col, probs = parse_numeric(cells, "f", "c", csv_locator(2))
    assert [p.value for p in probs if p.code == "non_numeric"] == ["0,25", "-1,5e3", "1.234,5"]


def test_one_sample_run_is_invalid() -> None:
    probs = validate_run(ten_hz_run(n=1), "r.parquet")
    assert [(p.code, p.message) for p in probs] == [("empty", "run r has 1 sample; a run needs at least 2")]
