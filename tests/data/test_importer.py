"""CSV import: resampling against analytic signals, column maps, units rows, lenient repair."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from roadsurface._io import OutputExistsError
from roadsurface._warn import RoadsurfaceWarning
from roadsurface.data.channels import CHANNEL_NAMES, CHANNELS, from_si, to_si
from roadsurface.data.column_map import parse_mapping
from roadsurface.data.ground_truth import RunInfo
from roadsurface.data.importer import import_csv, import_files, sanitise_run_id
from roadsurface.data.problems import DataValidationError
from roadsurface.data.resampling import box_average, choose_method, output_times, sample_and_hold
from roadsurface.data.run_folders import read_runs
from roadsurface.data.samples import MAX_UPSAMPLING, ImportOptions

# analytic test signals (thesis units): ramps, a slow sine, vibration at the box filter's nulls
F_SLOW = 0.5  # Hz
A_SLOW = 8.0  # deg/s
VIB = 50.0  # Nm amplitude of a 20 Hz wheel-torque vibration


def _signals(t: np.ndarray) -> dict[str, np.ndarray]:
    sig = {c: np.full_like(t, 1.0 + 0.25 * i) for i, c in enumerate(CHANNEL_NAMES)}
    sig["Vx_SM"] = 50.0 + 10.0 * t  # km/h ramp
    sig["AVy_L1"] = 400.0 + 80.0 * t  # rpm ramp
    sig["AVz"] = A_SLOW * np.sin(2 * np.pi * F_SLOW * t)  # deg/s
    sig["My_WC_L1"] = 100.0 + VIB * np.sin(2 * np.pi * 20.0 * t + 0.7)  # Nm, 20 Hz vibration
    sig["Ax_SM"] = 0.2 * np.sin(2 * np.pi * 10.0 * t + 1.1)  # g, 10 Hz vibration only
    return sig


def carsim_csv(path: Path, rate_hz: float = 100.0, duration_s: float = 3.0, units_row: bool = False,
               time_name: str = "Time", t0: float = 0.0) -> Path:
    """A CarSim-style export: ``Time`` in s, the 15 channels, one unrelated CarSim column."""
    n = int(round(duration_s * rate_hz)) + 1
    t = t0 + np.arange(n) / rate_hz
    df = pd.DataFrame({time_name: t, **_signals(t - t0), "X_o": np.linspace(0, 80, n)})
    text = df.to_csv(index=False, float_format="%.12g")
    if units_row:
        lines = text.splitlines()
        units = ["s", *[c.unit for c in CHANNELS], "m"]
        text = "\n".join([lines[0], ",".join(units), *lines[1:]]) + "\n"
    path.write_text(text)
    return path


def box_mean_sine(t: np.ndarray, amp: float, f: float, h: float, phase: float = 0.0) -> np.ndarray:
    """Exact mean of ``amp sin(2 pi f s + phase)`` over ``[t - h, t + h]``."""
    w = 2 * np.pi * f
    return amp * np.sin(w * t + phase) * np.sin(w * h) / (w * h)


def test_carsim_100hz_imports_to_10hz_run_with_analytic_values(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "DLC 120 (dry).csv", rate_hz=100.0, duration_s=3.0)
    run, report = import_csv(f, info=RunInfo(surface="dry", maneuver="double_lane_change", target_speed_kmh=120))
    assert report.ok and run is not None
    assert run.run_id == "DLC_120_dry"
    assert run.meta.sample_period_s == 0.1 and run.meta.surface == "dry"
    assert run.meta.extra["resample_method"] == "average"
    assert run.meta.extra["input_samples"] == 301
    assert any("X_o" in n for n in report.notes)  # the unrelated column is reported as ignored
    t = run.time
    np.testing.assert_allclose(t, np.arange(31) * 0.1, atol=1e-12)
    assert list(run.data.columns) == ["time", *CHANNEL_NAMES]
    # ramps pass the box filter unchanged at every sample, including the shrunk end intervals
    np.testing.assert_allclose(run.data["Vx_SM"], 50.0 + 10.0 * t, atol=1e-9)
    np.testing.assert_allclose(run.data["AVy_L1"], 400.0 + 80.0 * t, atol=1e-9)
    # the slow sine equals the analytic mean over each 0.1 s interval (the state tolerance:
    # the linear interpolant of 100 Hz samples is within (w dt)^2 / 12 = 8e-5 of the sine)
    inner = slice(1, -1)
    expected = box_mean_sine(t, A_SLOW, F_SLOW, 0.05)
    np.testing.assert_allclose(run.data["AVz"].to_numpy()[inner], expected[inner], atol=1e-3 * A_SLOW)
    # first sample: interval shrunk to the point t0 -> the input value itself
    assert run.data["AVz"].iloc[0] == pytest.approx(0.0, abs=1e-12)
    # 20 Hz and 10 Hz vibration sit on the box filter's nulls: removed, not aliased
    np.testing.assert_allclose(run.data["My_WC_L1"].to_numpy()[inner], 100.0, atol=1e-9)
    np.testing.assert_allclose(run.data["Ax_SM"].to_numpy()[inner], 0.0, atol=1e-9)
    # naive decimation (every 10th sample) would alias the vibration into a constant offset
    naive = 100.0 + VIB * np.sin(2 * np.pi * 20.0 * t + 0.7)
    assert np.all(np.abs(naive[inner] - 100.0) > 30.0)
    # constant channels are exact
    for i, c in enumerate(CHANNEL_NAMES):
        if c not in ("Vx_SM", "AVy_L1", "AVz", "My_WC_L1", "Ax_SM"):
            np.testing.assert_allclose(run.data[c], 1.0 + 0.25 * i, atol=1e-12)


def test_box_filter_attenuates_a_sine_by_sinc(tmp_path: Path) -> None:
    # 3 Hz at 1 kHz input: output amplitude sinc(f P) = sin(pi f P) / (pi f P) = 0.8584
    t = np.arange(0, 2.0 + 1e-12, 0.001)
    x = np.sin(2 * np.pi * 3.0 * t)
    grid = output_times(0.0, 2.0, 0.1)
    y = box_average(t, x, grid, 0.05)
    gain = math.sin(math.pi * 0.3) / (math.pi * 0.3)
    # the linear interpolant's own error is (w dt)^2 / 12 = 3.0e-5 relative
    np.testing.assert_allclose(y[1:-1], gain * np.sin(2 * np.pi * 3.0 * grid[1:-1]), atol=4e-5)
    assert np.max(np.abs(y)) < 0.86  # attenuated, unlike point sampling (amplitude 0.951 on this grid)


def test_box_average_of_a_parabola_matches_trapezoid_theory() -> None:
    # mean of the linear interpolant of s^2 over [c-h, c+h] = c^2 + h^2/3 + dt^2/6
    dt, h = 0.01, 0.05
    t = np.arange(0, 1.0 + 1e-12, dt)
    c = np.array([0.3, 0.5, 0.8])
    np.testing.assert_allclose(box_average(t, t**2, c, h), c**2 + h**2 / 3 + dt**2 / 6, rtol=1e-10)


def test_box_average_handles_irregular_samples() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.004, 0.016, 400))
    x = 3.0 - 2.0 * t
    c = np.linspace(t[0] + 0.05, t[-1] - 0.05, 20)
    np.testing.assert_allclose(box_average(t, x, c, 0.05), 3.0 - 2.0 * c, atol=1e-10)


def test_low_and_irregular_rates_are_linearly_interpolated(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "slow.csv", rate_hz=4.0, duration_s=3.0)
    run, report = import_csv(f)
    assert report.ok and run is not None
    assert run.meta.extra["resample_method"] == "interpolate"
    t = run.time
    np.testing.assert_allclose(run.data["Vx_SM"], 50.0 + 10.0 * t, atol=1e-9)
    ts = np.arange(13) / 4.0
    np.testing.assert_allclose(run.data["AVz"], np.interp(t, ts, A_SLOW * np.sin(2 * np.pi * F_SLOW * ts)),
                               atol=1e-9)
    assert choose_method(0.05, 0.1) == "average"
    assert choose_method(0.06, 0.1) == "interpolate"
    assert choose_method(0.01, 0.1, "interpolate") == "interpolate"


def test_log_already_at_the_run_period_is_copied(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "ten_hz.csv", rate_hz=10.0, duration_s=2.0, t0=5.0)
    run, report = import_csv(f)
    assert report.ok and run is not None
    np.testing.assert_allclose(run.time, 5.0 + np.arange(21) * 0.1, atol=1e-12)
    np.testing.assert_allclose(run.data["AVz"], A_SLOW * np.sin(2 * np.pi * F_SLOW * np.arange(21) * 0.1),
                               atol=1e-9)


def test_units_row_is_recognised_and_checked(tmp_path: Path) -> None:
    plain, _ = import_csv(carsim_csv(tmp_path / "a.csv"))
    with_units, report = import_csv(carsim_csv(tmp_path / "b.csv", units_row=True))
    assert report.ok and plain is not None and with_units is not None
    pd.testing.assert_frame_equal(plain.data, with_units.data)
    f = carsim_csv(tmp_path / "c.csv", units_row=True)
    lines = f.read_text().splitlines()
    units = lines[1].split(",")
    units[1 + CHANNEL_NAMES.index("Vx_SM")] = "m/s"
    f.write_text("\n".join([lines[0], ",".join(units), *lines[2:]]))
    run, report = import_csv(f)
    assert run is None
    (p,) = report.errors
    assert (p.code, p.column, p.line, p.value) == ("unit", "Vx_SM", 2, "m/s")
    assert "km/h" in p.message


@pytest.mark.parametrize("name", ["Time", "time", "T"])
def test_time_column_names(tmp_path: Path, name: str) -> None:
    run, report = import_csv(carsim_csv(tmp_path / "x.csv", time_name=name))
    assert report.ok and run is not None and run.n_samples == 31


def test_t_is_not_time_when_time_exists(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "x.csv")
    df = pd.read_csv(f)
    df["T"] = 20.0  # e.g. a temperature column of a log
    df.to_csv(f, index=False)
    run, report = import_csv(f)
    assert report.ok and run is not None
    assert any("T" in n.split(": ")[-1].split(", ") for n in report.notes)


def test_column_map_renames_log_columns(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "log.csv")
    df = pd.read_csv(f).rename(columns={"AVz": "yaw_rate", "Time": "t_s", "Vx_SM": "speed"})
    df["mu_est"] = 0.5
    df.to_csv(f, index=False)
    run, report = import_csv(f)  # without the map the channels are missing
    assert run is None and {p.column for p in report.errors} == {"time", "AVz", "Vx_SM"}
    mapping = parse_mapping(["yaw_rate=AVz", "t_s=time", "speed=Vx_SM", "mu_est=mu", "X_o=-"])
    run, report = import_csv(f, ImportOptions(mapping=mapping), RunInfo(source="log"))
    assert report.ok and run is not None
    t = run.time
    np.testing.assert_allclose(run.data["AVz"].to_numpy()[1:-1], box_mean_sine(t, A_SLOW, F_SLOW, 0.05)[1:-1],
                               atol=1e-3 * A_SLOW)
    np.testing.assert_allclose(run.data["Vx_SM"], 50.0 + 10.0 * t, atol=1e-9)
    np.testing.assert_allclose(run.data["mu"], 0.5)
    assert run.meta.source == "log" and run.meta.extra["column_map"]["yaw_rate"] == "AVz"
    assert not report.notes  # X_o dropped explicitly, nothing else ignored


def test_parse_mapping_errors() -> None:
    with pytest.raises(ValueError, match="NAME=CHANNEL"):
        parse_mapping(["yaw_rate"])
    with pytest.raises(ValueError, match="'AVzz' is not a channel"):
        parse_mapping(["yaw_rate=AVzz"])
    with pytest.raises(ValueError, match="mapped twice"):
        parse_mapping(["a=AVz", "a=Ax_SM"])


def test_sanitise_run_id() -> None:
    assert sanitise_run_id("DLC 120 km/h (dry)") == "DLC_120_km_h_dry"
    assert sanitise_run_id("__run.v2") == "run.v2"
    assert sanitise_run_id("***") == "run"


def _with_holes(path: Path) -> Path:
    """100 Hz export with 2 missing rows (a gap) and a 2-cell hole in Steer_SW."""
    f = carsim_csv(path)
    df = pd.read_csv(f)
    df = df.drop(index=[100, 101]).reset_index(drop=True)
    df["Steer_SW"] = 30.0 * df["Time"]  # a ramp: interpolation repairs it exactly
    df = df.astype({"Steer_SW": object})
    df.loc[150, "Steer_SW"] = ""
    df.loc[151, "Steer_SW"] = "NaN"
    df.to_csv(f, index=False)
    return f


def test_lenient_repairs_small_gaps_and_counts_them(tmp_path: Path) -> None:
    f = _with_holes(tmp_path / "holes.csv")
    run, report = import_csv(f)
    assert run is None
    assert sorted(p.code for p in report.errors) == ["gap", "missing_value"]
    assert all(p.repairable for p in report.errors)
    gap = next(p for p in report.errors if p.code == "gap")
    assert gap.line == 102 and gap.row == 101 and "2 missing sample" in gap.message
    hole = next(p for p in report.errors if p.code == "missing_value")
    assert (hole.column, hole.line, hole.row) == ("Steer_SW", 152, 151)
    run, report = import_csv(f, ImportOptions(lenient=True))
    assert report.ok and run is not None and len(report.warnings) == 2
    assert any("repaired 2 missing cell(s)" in n and "bridged 1 time gap(s) (2 missing sample(s))" in n
               for n in report.notes)
    assert run.meta.extra["repaired_cells"] == 2 and run.meta.extra["bridged_gaps"] == 1
    np.testing.assert_allclose(run.data["Steer_SW"], 30.0 * run.time, atol=1e-9)
    np.testing.assert_allclose(run.data["Vx_SM"], 50.0 + 10.0 * run.time, atol=1e-9)


def test_lenient_refuses_gaps_longer_than_max_gap(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "long_gap.csv")
    df = pd.read_csv(f).drop(index=list(range(100, 105)))  # 5 missing samples
    df.to_csv(f, index=False)
    run, report = import_csv(f, ImportOptions(lenient=True, max_gap=3))
    assert run is None
    (p,) = report.errors
    assert p.code == "gap" and not p.repairable and "longer than --max-gap 3" in p.message
    run, report = import_csv(f, ImportOptions(lenient=True, max_gap=5))
    assert report.ok and run is not None


def test_ground_truth_labels_are_held_not_averaged(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "split_mu.csv")
    df = pd.read_csv(f)
    df["mu"] = np.where(df["Time"] < 1.234, 0.1, 0.9)
    df["surface"] = np.where(df["Time"] < 1.234, "ice", "dry")
    df.to_csv(f, index=False)
    run, report = import_csv(f)
    assert report.ok and run is not None
    t = run.time
    np.testing.assert_array_equal(run.data["mu"], np.where(t < 1.234, 0.1, 0.9))
    assert run.data["surface"].dtype == np.int64
    np.testing.assert_array_equal(run.surface_per_sample(), np.where(t < 1.234, 0, 2))
    assert set(np.unique(run.data["mu"])) == {0.1, 0.9}


def test_sample_and_hold() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(sample_and_hold(t, np.array([1, 2, 3, 4.0]), np.array([0.0, 0.15, 0.2, 0.3])),
                                  [1, 2, 3, 4])


def test_channel_unit_round_trips_through_csv_and_parquet(tmp_path: Path) -> None:
    # SI values of one sample -> thesis units in the CSV -> run -> Parquet -> SI again
    si = np.array([2 * np.pi, 4 * np.pi, 6 * np.pi, 8 * np.pi, np.pi, 9.80665, -4.903325,
                   100.0, 200.0, -300.0, 400.0, 2.5, np.pi / 2, 10.0, -1.0])
    thesis = from_si(si)
    np.testing.assert_allclose(thesis[:4], [60.0, 120.0, 180.0, 240.0])  # rpm
    np.testing.assert_allclose(thesis[4:7], [180.0, 1.0, -0.5])  # deg/s, g
    np.testing.assert_allclose(thesis[12:], [90.0, 36.0, -3.6])  # deg, km/h
    for c, x in zip(CHANNELS, thesis, strict=True):
        assert from_si(to_si(x, c.name), c.name) == pytest.approx(x, rel=1e-15)
        assert to_si(1.0, c.name) == pytest.approx(c.scale)
    t = np.arange(0, 1.0 + 1e-9, 0.01)
    df = pd.DataFrame({"Time": t, **{c: np.full(t.size, v) for c, v in zip(CHANNEL_NAMES, thesis, strict=True)}})
    f = tmp_path / "units.csv"
    df.to_csv(f, index=False, float_format="%.17g")
    result = import_files([f], tmp_path / "runs", info=RunInfo(mu=0.5))
    (back,) = read_runs(tmp_path / "runs")
    np.testing.assert_allclose(back.channels_si(), np.tile(si, (11, 1)), rtol=1e-12)
    assert back.meta.mu == 0.5 and back.meta.extra == result.runs[0].meta.extra
    pd.testing.assert_frame_equal(back.data, result.runs[0].data)


def test_import_files_all_or_nothing_and_force(tmp_path: Path) -> None:
    good = carsim_csv(tmp_path / "good.csv")
    bad = carsim_csv(tmp_path / "bad.csv")
    bad.write_text(bad.read_text().replace("\n0.5,", "\nabc,", 1))
    out = tmp_path / "runs"
    with pytest.raises(DataValidationError) as exc:
        import_files([good, bad], out)
    assert not out.exists()
    (p,) = exc.value.errors
    assert p.file.endswith("bad.csv") and p.column == "Time" and p.line == 52 and p.value == "abc"
    with pytest.warns(RoadsurfaceWarning, match="no ground truth"):
        import_files([good], out)
    before = {q.name: q.stat().st_mtime_ns for q in out.iterdir()}
    with pytest.raises(OutputExistsError):
        import_files([good], out)
    assert {q.name: q.stat().st_mtime_ns for q in out.iterdir()} == before
    import_files([good], out, info=RunInfo(surface="wet"), force=True)
    assert read_runs(out).get("good").meta.surface == "wet"


def test_import_files_refuses_duplicate_run_ids(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    f1 = carsim_csv(tmp_path / "a" / "run.csv")
    f2 = carsim_csv(tmp_path / "b" / "run.csv")
    with pytest.raises(DataValidationError, match="run id 'run' also comes from"):
        import_files([f1, f2], tmp_path / "out")
    with pytest.raises(ValueError, match="single FILE"):
        import_files([f1, f2], tmp_path / "out", info=RunInfo(run_id="x"))
    assert not (tmp_path / "out").exists()


def test_run_info_validation() -> None:
    with pytest.raises(ValueError, match="not both"):
        RunInfo(surface="dry", mu=0.9)
    with pytest.raises(ValueError, match="unknown surface"):
        RunInfo(surface="gravel")
    with pytest.raises(ValueError, match="--maneuver"):
        RunInfo(maneuver="drift")
    with pytest.raises(ValueError, match="--period"):
        ImportOptions(period_s=0.0)
    with pytest.raises(ValueError, match="--time-unit"):
        ImportOptions(time_unit="min")


def test_docs_channel_table_matches_the_code() -> None:
    doc = Path(__file__).resolve().parents[2] / "docs" / "data-format.md"
    rows = [line.split("|")[1:-1] for line in doc.read_text().splitlines() if line.startswith("| ") and "`" in line]
    rows = [[c.strip() for c in r] for r in rows if len(r) == 8 and r[0].strip().isdigit()]
    assert [int(r[0]) for r in rows] == list(range(15))
    for r, ch in zip(rows, CHANNELS, strict=True):
        assert r[1] == f"`{ch.name}`" and r[2] == ch.description and r[3] == ch.unit and r[4] == ch.si_unit
        assert float(r[5]) == pytest.approx(ch.scale, rel=1e-9)
        lo, hi = (float(x) for x in r[7].split(".."))
        assert (lo, hi) == ch.physical_range


# ----------------------------------------------------------------------------- time units


def _scaled_time(path: Path, factor: float, unit: str | None = None, rate_hz: float = 100.0) -> Path:
    """``carsim_csv`` with the time column multiplied by ``factor``, with a units row of ``unit``."""
    f = carsim_csv(path, rate_hz=rate_hz, units_row=unit is not None)
    lines = f.read_text().splitlines()
    start = 2 if unit is not None else 1
    if unit is not None:
        lines[1] = unit + lines[1][1:]  # the time cell was "s"
    for i in range(start, len(lines)):
        t, rest = lines[i].split(",", 1)
        lines[i] = f"{float(t) * factor:.12g},{rest}"
    f.write_text("\n".join(lines) + "\n")
    return f


def test_time_in_milliseconds_without_units_row_is_refused_with_a_hint(tmp_path: Path) -> None:
    f = _scaled_time(tmp_path / "time_ms.csv", 1000.0)
    run, report = import_csv(f)
    assert run is None
    (p,) = report.errors
    assert p.code == "time_unit" and p.column == "Time"
    assert "looks like milliseconds" in p.message and "--time-unit ms" in p.message and "--time-unit s" in p.message
    run, report = import_csv(f, ImportOptions(time_unit="ms"))
    assert report.ok and run is not None
    plain, _ = import_csv(carsim_csv(tmp_path / "plain.csv"))
    assert plain is not None
    pd.testing.assert_frame_equal(run.data, plain.data)
    assert run.meta.extra["input_time_unit"] == "ms"
    # --time-unit s accepts the slow clock (here at a period that does not upsample 100x)
    run, report = import_csv(f, ImportOptions(time_unit="s", period_s=10.0))
    assert report.ok and run is not None and run.duration_s == pytest.approx(3000.0)
    # a few hand-made rows are not judged
    small = carsim_csv(tmp_path / "small.csv", rate_hz=1.0, duration_s=3.0)
    assert import_csv(small)[1].ok


@pytest.mark.parametrize(("unit", "factor"), [("ms", 1e3), ("us", 1e6), ("[ms]", 1e3), ("µs", 1e6), ("s", 1.0)])
def test_units_row_in_ms_or_us_converts_time(tmp_path: Path, unit: str, factor: float) -> None:
    f = _scaled_time(tmp_path / "u.csv", factor, unit=unit)
    run, report = import_csv(f)
    assert report.ok and not report.problems and run is not None  # no "'ms' is not a number" errors
    plain, _ = import_csv(carsim_csv(tmp_path / "plain.csv"))
    assert plain is not None
    pd.testing.assert_frame_equal(run.data, plain.data)


def test_units_row_contradicting_time_unit_option(tmp_path: Path) -> None:
    f = _scaled_time(tmp_path / "u.csv", 1e3, unit="ms")
    _, report = import_csv(f, ImportOptions(time_unit="s"))
    p = next(p for p in report.errors if p.code == "unit")
    assert (p.line, p.value) == (2, "ms") and "--time-unit is s" in p.message
    assert import_csv(f, ImportOptions(time_unit="ms"))[1].ok


# ----------------------------------------------------------------------------- label contradictions


def _with_labels(path: Path, mu: float | None = None, surface: str | None = None) -> Path:
    f = carsim_csv(path)
    df = pd.read_csv(f)
    if mu is not None:
        df["mu"] = mu
    if surface is not None:
        df["surface"] = surface
    df.to_csv(f, index=False)
    return f


@pytest.mark.parametrize(
    ("column", "info", "message"),
    [
        ({"mu": 0.35}, RunInfo(surface="dry"), "mu column 0.35 is ice by Table 5.8, but --surface says dry"),
        ({"surface": "ice"}, RunInfo(surface="dry"), "surface column says ice, but --surface says dry"),
        ({"mu": 0.35}, RunInfo(mu=0.9), "mu column 0.35 is ice by Table 5.8, but --mu 0.9 is dry by Table 5.8"),
        ({"surface": "wet"}, RunInfo(mu=0.1), "surface column says wet, but --mu 0.1 is ice by Table 5.8"),
    ],
)
def test_labels_contradicting_the_file_are_refused(tmp_path: Path, column: dict, info: RunInfo,  # type: ignore[type-arg]
                                                   message: str) -> None:
    f = _with_labels(tmp_path / "with_label.csv", **column)
    run, report = import_csv(f, info=info)
    assert run is None
    (p,) = report.errors
    name = next(iter(column))
    assert p.code == "label_conflict" and p.column == name and (p.line, p.row) == (2, 1)
    assert p.file == str(f) and message in p.message and "301 of 301 rows disagree" in p.message


def test_labels_that_agree_are_accepted(tmp_path: Path) -> None:
    assert import_csv(_with_labels(tmp_path / "a.csv", mu=0.35), info=RunInfo(surface="ice"))[1].ok
    assert import_csv(_with_labels(tmp_path / "b.csv", mu=0.35), info=RunInfo(mu=0.3))[1].ok
    assert import_csv(_with_labels(tmp_path / "c.csv", surface="dry"), info=RunInfo(surface="dry"))[1].ok


def test_wrong_surface_word_says_what_is_expected(tmp_path: Path) -> None:
    f = _with_labels(tmp_path / "badlabel.csv", surface="snow")
    _, report = import_csv(f)
    p = report.errors[0]
    assert p.code == "non_numeric" and p.column == "surface"
    assert p.message == "'snow' is not a surface label (ice, wet, dry, 0, 1 or 2)"


# ----------------------------------------------------------------------------- awkward CSV files


def test_semicolon_file_with_decimal_commas_is_read(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "comma.csv")
    pd.read_csv(f).to_csv(f, index=False, sep=";", decimal=",", float_format="%.12g")
    run, report = import_csv(f)
    assert report.ok and not report.problems and run is not None
    assert any("looks like ';'-separated with decimal commas" in n for n in report.notes)
    plain, _ = import_csv(carsim_csv(tmp_path / "plain.csv"))
    assert plain is not None
    pd.testing.assert_frame_equal(run.data, plain.data)


def test_truncated_last_line_is_one_error_or_dropped_when_lenient(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "trunc.csv")
    text = f.read_text()
    f.write_text(text[: len(text) - 60])  # power loss in the middle of the last line
    run, report = import_csv(f)
    assert run is None
    (p,) = report.errors
    assert p.code == "truncated" and p.line == 302 and p.repairable and "--lenient drops" in p.message
    run, report = import_csv(f, ImportOptions(lenient=True))
    assert report.ok and run is not None and [q.code for q in report.warnings] == ["truncated"]
    assert run.meta.extra["input_samples"] == 300


def test_period_is_checked_against_the_input(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "x.csv")  # 3 s at 100 Hz
    (p,) = import_csv(f, ImportOptions(period_s=100.0))[1].errors
    assert p.code == "period" and "--period 100 s gives 1 sample" in p.message and "3 s" in p.message
    (p,) = import_csv(f, ImportOptions(period_s=1e-5))[1].errors
    assert p.code == "period" and "1000x finer" in p.message and "0.01 s" in p.message
    assert f"{MAX_UPSAMPLING:g}x" in p.message
    assert import_csv(f, ImportOptions(period_s=1e-4))[1].ok  # exactly 100x is allowed
    two = carsim_csv(tmp_path / "tworows.csv", duration_s=0.01)  # 2 rows, 10 ms apart
    run, report = import_csv(two)
    assert run is None and [q.code for q in report.errors] == ["period"]
    assert "a run needs at least 2" in report.errors[0].message


def test_jittered_fast_log_imports_cleanly_and_real_gaps_are_still_found(tmp_path: Path) -> None:
    f = carsim_csv(tmp_path / "jitter.csv", duration_s=10.0)
    df = pd.read_csv(f)
    rng = np.random.default_rng(3)
    df["Time"] = df["Time"] + rng.uniform(-0.003, 0.003, len(df))  # +-3 ms on a 10 ms clock
    df.to_csv(f, index=False)
    assert (np.diff(df["Time"]) > 0.015).sum() >= 3  # the old rule called these gaps
    run, report = import_csv(f)
    assert report.ok and not report.problems and run is not None
    assert run.meta.extra["bridged_gaps"] == 0
    np.testing.assert_allclose(run.data["Vx_SM"].to_numpy()[1:-1], 50.0 + 10.0 * run.time[1:-1], atol=0.02)
    df.drop(index=[500, 501]).to_csv(f, index=False)  # two samples really missing
    (p,) = import_csv(f)[1].errors
    assert p.code == "gap" and p.row == 501 and "about 2 missing sample(s)" in p.message


def test_import_without_ground_truth_warns_once(tmp_path: Path) -> None:
    files = [carsim_csv(tmp_path / f"{k}.csv") for k in ("a", "b")]
    with pytest.warns(RoadsurfaceWarning) as caught:
        import_files(files, tmp_path / "runs")
    (w,) = caught
    assert "2 of 2 imported run(s) have no ground truth (a, b)" in str(w.message)
    assert "train" in str(w.message) and "evaluate" in str(w.message)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        import_files(files, tmp_path / "labelled", info=RunInfo(surface="wet"))
