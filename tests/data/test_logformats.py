"""MDF4 and CAN-log import, on files these tests write with asammdf, python-can and cantools."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from asammdf import MDF, Signal
from typer.testing import CliRunner

from roadsurface._warn import RoadsurfaceWarning
from roadsurface.cli import app
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.column_map import load_mapping_file
from roadsurface.data.ground_truth import RunInfo
from roadsurface.data.logformats import DEFAULT_DBC, import_file, import_files, load_dbc
from roadsurface.data.problems import DataValidationError
from roadsurface.data.run_folders import read_runs
from roadsurface.data.samples import ImportOptions
from roadsurface.data.units import unit_factor

DURATION = 3.0  # s
A_YAW, F_YAW = 8.0, 0.5  # deg/s, Hz: a slow sine in the yaw rate; everything else is a ramp


def truth(name: str, t: np.ndarray) -> np.ndarray:
    """The known signals, in the thesis's units: ramps (any resampling keeps them) and a slow sine."""
    i = CHANNEL_NAMES.index(name)
    if name == "AVz":
        return A_YAW * np.sin(2 * np.pi * F_YAW * t)
    slope = {"AVy": 80.0, "My_WC": 20.0, "Ax": 0.05, "Ay": -0.1, "My_SW": -0.5, "Steer": 5.0, "Vx": 10.0, "Vy": -0.2}
    base = {"AVy": 400.0, "My_WC": 100.0, "Ax": 0.1, "Ay": 0.2, "My_SW": 2.0, "Steer": 10.0, "Vx": 50.0, "Vy": 1.0}
    key = next(k for k in slope if name.startswith(k))
    wheel = 5.0 * i if key in ("AVy", "My_WC") else 0.0  # the four wheels differ
    return base[key] + wheel + slope[key] * t


def box_mean_sine(t: np.ndarray, h: float) -> np.ndarray:
    """Exact mean of the yaw-rate sine over ``[t - h, t + h]``."""
    w = 2 * np.pi * F_YAW
    return A_YAW * np.sin(w * t) * np.sin(w * h) / (w * h)


# groups of an MDF file: (rate Hz, first sample s, channels); each group has its own time base
MDF_GROUPS: list[tuple[float, float, tuple[str, ...]]] = [
    (100.0, 0.0, ("AVy_L1", "AVy_L2", "AVy_R1", "AVy_R2")),
    (50.0, 0.013, ("AVz", "Ax_SM", "Ay_SM")),
    (200.0, 0.0, ("My_WC_L1", "My_WC_L2", "My_WC_R1", "My_WC_R2")),
    (20.0, 0.0, ("My_SW", "Steer_SW")),
    (10.0, 0.0, ("Vx_SM", "Vy_SM")),
]


def write_mdf(
    path: Path,
    rename: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
    scale: Mapping[str, float] | None = None,
    drop: Sequence[str] = (),
    edit: Callable[[str, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
    extra: Sequence[Signal] = (),
) -> Path:
    """An MDF4 file of the known signals, one group per rate; names, units and values adjustable per channel."""
    from roadsurface.data.channels import CHANNEL_BY_NAME

    mdf = MDF(version="4.10")
    for rate, t0, names in MDF_GROUPS:
        t = t0 + np.arange(int(round((DURATION - t0) * rate)) + 1) / rate
        sigs = []
        for n in names:
            if n in drop:
                continue
            tt, v = t, truth(n, t) * (scale or {}).get(n, 1.0)
            if edit is not None:
                tt, v = edit(n, tt.copy(), v.copy())
            sigs.append(Signal(v, tt, name=(rename or {}).get(n, n),
                               unit=(units or {}).get(n, CHANNEL_BY_NAME[n].unit)))
        if sigs and edit is not None and len({len(s.timestamps) for s in sigs}) > 1:
            for s in sigs:  # signals of one group share a time base: edited ones get groups of their own
                mdf.append([s])
        elif sigs:
            mdf.append(sigs)
    for s in extra:
        mdf.append([s])
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


def _grid_check(run, rtol_yaw: float = 1e-3) -> None:  # type: ignore[no-untyped-def]
    t = run.time
    for name in CHANNEL_NAMES:
        v = run.data[name].to_numpy()
        if name == "AVz":
            continue
        np.testing.assert_allclose(v, truth(name, t), rtol=0, atol=1e-9, err_msg=name)


# ----------------------------------------------------------------------------- MDF


def test_mdf_signals_at_their_own_rates_import_to_the_known_values(tmp_path: Path) -> None:
    f = write_mdf(tmp_path / "drive 1.mf4")
    run, report = import_file(f, info=RunInfo(surface="wet"))
    assert report.ok and run is not None, [str(p) for p in report.problems]
    assert run.run_id == "drive_1" and run.meta.source == "log" and run.meta.surface == "wet"
    assert run.meta.sample_period_s == 0.1 and list(run.data.columns) == ["time", *CHANNEL_NAMES]
    # the grid spans the time all groups share: from the latest first sample (0.013 s) to 3 s
    t = run.time
    np.testing.assert_allclose(t, 0.013 + np.arange(30) * 0.1, atol=1e-9)
    _grid_check(run)
    # the 50 Hz sine is box-averaged over each 0.1 s (inner samples: full intervals)
    yaw = run.data["AVz"].to_numpy()
    np.testing.assert_allclose(yaw[1:-1], box_mean_sine(t[1:-1], 0.05), atol=1e-3 * A_YAW)
    ex = run.meta.extra
    sig = ex["signals"]
    assert sig["AVy_L1"]["resample_method"] == "average" and sig["AVy_L1"]["samples"] == 301
    assert sig["AVz"]["resample_method"] == "average" and sig["AVz"]["median_interval_s"] == pytest.approx(0.02)
    assert sig["My_SW"]["resample_method"] == "average"  # 20 Hz: exactly 2x the run rate
    assert sig["Vx_SM"]["resample_method"] == "interpolate"  # 10 Hz: the run's own rate
    assert ex["resample_method"] == "mixed" and ex["input_format"] == "mdf" and ex["mdf_version"] == "4.10"
    assert ex["input_samples"] == 301 * 4 + 150 * 3 + 601 * 4 + 61 * 2 + 31 * 2


def test_mdf_missing_signal_names_the_file_and_the_signals_there_are(tmp_path: Path) -> None:
    f = write_mdf(tmp_path / "short.mf4", drop=("Vy_SM",), rename={"AVz": "YawRate"})
    run, report = import_file(f)
    assert run is None
    missing = {p.column: p for p in report.errors if p.code == "missing_channel"}
    assert set(missing) == {"AVz", "Vy_SM"}
    p = missing["Vy_SM"]
    assert str(f) in str(p) and "'YawRate'" in p.message and "'Vx_SM'" not in p.message  # the unused signals
    assert "--map NAME=Vy_SM" in p.message
    with pytest.raises(DataValidationError, match="required channel AVz is missing"):
        import_files([f], tmp_path / "runs")
    assert not (tmp_path / "runs").exists()


def test_mdf_units_are_converted_or_refused(tmp_path: Path) -> None:
    # SI in the file: speeds in m/s, yaw rate in rad/s, accelerations in m/s^2 -> converted to Table 5.1
    si = {"Vx_SM": 1 / 3.6, "Vy_SM": 1 / 3.6, "AVz": math.pi / 180, "Ax_SM": 9.80665, "Ay_SM": 9.80665}
    units = {"Vx_SM": "m/s", "Vy_SM": "m/s", "AVz": "rad/s", "Ax_SM": "m/s^2", "Ay_SM": "m/s²", "AVy_L1": "1/min"}
    f = write_mdf(tmp_path / "si.mf4", units=units, scale=si)
    run, report = import_file(f)
    assert report.ok and run is not None, [str(p) for p in report.problems]
    _grid_check(run)
    assert run.meta.extra["signals"]["Vx_SM"]["factor"] == pytest.approx(3.6)
    assert any("converted Vx_SM from m/s to km/h" in n for n in report.notes)
    assert not any("AVy_L1 from" in n for n in report.notes)  # 1/min is a spelling of rpm, not a conversion
    # a unit the importer does not convert is refused, naming the signal and the unit
    bad = write_mdf(tmp_path / "ft.mf4", units={"Vx_SM": "ft/s", "Steer_SW": "rad/s"})
    run, report = import_file(bad)
    assert run is None
    probs = {p.column: p for p in report.errors if p.code == "unit"}
    assert set(probs) == {"Vx_SM", "Steer_SW"}
    assert probs["Vx_SM"].value == "ft/s" and "signal 'Vx_SM' (group 4) is in 'ft/s'" in probs["Vx_SM"].message
    assert unit_factor("m/s", "km/h") == pytest.approx(3.6) and unit_factor("kph", "km/h") == 1.0


def test_mdf_names_case_insensitive_and_by_mapping_file(tmp_path: Path) -> None:
    rename = {"AVz": "yaw rate", "Vx_SM": "VehSpeed", "AVy_L1": "avy_l1", "My_SW": "my_sw"}
    f = write_mdf(tmp_path / "names.mf4", rename=rename)
    (tmp_path / "car.json").write_text(json.dumps({"yaw rate": "AVz", "VehSpeed": "Vx_SM"}))
    (tmp_path / "car.toml").write_text('"yaw rate" = "AVz"\nVehSpeed = "Vx_SM"\n')
    for map_file in ("car.json", "car.toml"):
        mapping = load_mapping_file(tmp_path / map_file)
        run, report = import_file(f, ImportOptions(mapping=mapping))
        assert report.ok and run is not None, [str(p) for p in report.problems]
        _grid_check(run)
        assert run.meta.extra["signals"]["AVz"]["signal"] == "yaw rate"
        assert run.meta.extra["signals"]["AVy_L1"]["signal"] == "avy_l1"  # case-insensitive match
        assert any("'avy_l1' taken as AVy_L1" in n for n in report.notes)
    # a map naming a signal the file lacks is an error, as for CSV columns
    _, report = import_file(f, ImportOptions(mapping={"yaw_rate": "AVz", "yaw rate": "-"}))
    codes = {p.code for p in report.errors}
    assert "mapping" in codes and "missing_channel" in codes
    with pytest.raises(ValueError, match=r"car_bad.json.*'snow' is not a channel"):
        (tmp_path / "car_bad.json").write_text(json.dumps({"x": "snow"}))
        load_mapping_file(tmp_path / "car_bad.json")


def test_mdf_extras_text_surface_and_label_conflict(tmp_path: Path) -> None:
    t = np.arange(0, 3.0001, 0.5)
    surface = Signal(np.array([b"wet"] * len(t)), t, name="surface", encoding="utf-8")
    brake = Signal(np.full(len(t), 12.0), t, name="Brake", unit="bar")  # not the extra "brake": names differ
    f = write_mdf(tmp_path / "labelled.mf4", extra=[surface, brake])
    run, report = import_file(f, info=RunInfo(surface="wet"))
    assert report.ok and run is not None, [str(p) for p in report.problems]
    assert "brake" not in run.data.columns and (run.data["surface"] == 1).all()
    _, report = import_file(f, info=RunInfo(surface="dry"))
    (p,) = report.errors
    assert (p.code, p.column, p.row) == ("label_conflict", "surface", 1)
    assert "surface column says wet, but --surface says dry (7 of 7 rows disagree)" in p.message


def test_mdf_signal_checks_nan_range_and_gaps_with_sample_numbers(tmp_path: Path) -> None:
    def edit(name: str, t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if name == "AVy_R2":
            v[120] = np.nan  # one missing value: repairable
        if name == "Ay_SM":
            v[40] = 3.5  # g, outside the physical range
        if name == "Vy_SM":
            t, v = np.delete(t, [10, 11]), np.delete(v, [10, 11])  # 2 missing samples at 10 Hz
        return t, v

    f = write_mdf(tmp_path / "bad.mf4", edit=edit)
    run, report = import_file(f)
    assert run is None
    got = {(p.code, p.column, p.row) for p in report.errors}
    assert ("missing_value", "AVy_R2", 121) in got and ("range", "Ay_SM", 41) in got and ("gap", "Vy_SM", 11) in got
    assert "3.5 g is outside the physical range" in str(next(p for p in report.errors if p.code == "range"))
    # without the out-of-range value, --lenient repairs the NaN and bridges the gap
    f2 = write_mdf(tmp_path / "fixable.mf4",
                   edit=lambda n, t, v: edit(n, t, v) if n != "Ay_SM" else (t, v))
    run, report = import_file(f2, ImportOptions(lenient=True))
    assert report.ok and run is not None
    assert run.meta.extra["repaired_cells"] == 1 and run.meta.extra["bridged_gaps"] == 1
    _grid_check(run)  # ramps: interpolation across the repairs is exact


# ----------------------------------------------------------------------------- CAN logs

T_ABS = 1_700_000_000.0  # the BLF's wall-clock start


def can_frames(db, drop_messages: Sequence[str] = (), offsets_ms: int = 1) -> list[can.Message]:  # type: ignore[no-untyped-def]
    """Frames of every message of ``db`` at its cycle time, encoding the known signals (log time from 0)."""
    frames = []
    for k, msg in enumerate(db.messages):
        if msg.name in drop_messages:
            continue
        period = msg.cycle_time / 1000.0
        t = k * offsets_ms / 1000.0 + np.arange(int(round(DURATION / period)) + 1) * period
        for tk in t[t <= DURATION + 1e-9]:
            data = msg.encode({s.name: float(truth(s.name, np.array([tk]))[0]) for s in msg.signals})
            frames.append(can.Message(timestamp=T_ABS + tk, arbitration_id=msg.frame_id, data=data,
                                      is_extended_id=False, channel=0))
    return frames


def write_can_log(path: Path, frames: list[can.Message]) -> Path:
    with can.Logger(str(path)) as log:
        for fr in sorted(frames, key=lambda m: m.timestamp):
            log.on_message_received(fr)
    return path


def _bad_frames() -> list[can.Message]:
    """5 frames of an id the DBC lacks, 3 WheelSpeeds frames too short to decode, 1 error frame."""
    out = [can.Message(timestamp=T_ABS + 0.5 + 0.1 * i, arbitration_id=0x7FF, data=b"\x01\x02\x03",
                       is_extended_id=False) for i in range(5)]
    out += [can.Message(timestamp=T_ABS + 1.0051 + 0.2 * i, arbitration_id=0x100, data=b"\x01\x02",
                        is_extended_id=False) for i in range(3)]
    out.append(can.Message(timestamp=T_ABS + 2.0, is_error_frame=True, arbitration_id=0, is_extended_id=False))
    return out


@pytest.mark.parametrize("suffix", ["blf", "asc"])
def test_can_log_decoded_with_shipped_dbc_equals_the_known_signals(tmp_path: Path, suffix: str) -> None:
    db = load_dbc()
    frames = can_frames(db)
    f = write_can_log(tmp_path / f"drive.{suffix}", frames + _bad_frames())
    with pytest.warns(RoadsurfaceWarning, match=r"8 of \d+ CAN frame\(s\) were not decoded with roadsurface.dbc: "
                      r"5 with an id not in roadsurface.dbc \(0x7FF x5\); 3 that did not decode \(0x100 x3; "
                      r"0x100 WheelSpeeds: Wrong data size"):
        run, report = import_file(f, info=RunInfo(mu=0.35))
    assert report.ok and run is not None, [str(p) for p in report.problems]
    assert run.meta.source == "log" and run.meta.mu == 0.35
    ex = run.meta.extra
    assert ex["undecoded_frames"] == 8 and ex["skipped_frames"] == 1 and ex["dbc"] == "roadsurface.dbc"
    assert ex["can_frames"] == len(frames) + 9
    # time from the log's first frame; the grid starts at the latest first frame (message 5: 4 ms)
    t = run.time
    np.testing.assert_allclose(t, 0.004 + np.arange(30) * 0.1, atol=1e-6)
    by_name = {s.name: s for m in db.messages for s in m.signals}
    for name in CHANNEL_NAMES:
        tol = by_name[name].scale / 2 + 1e-6  # quantisation of the 16-bit signal
        v = run.data[name].to_numpy()
        if name == "AVz":
            np.testing.assert_allclose(v[1:-1], box_mean_sine(t[1:-1], 0.05), atol=tol + 1e-3 * A_YAW)
        else:
            np.testing.assert_allclose(v, truth(name, t), atol=tol, err_msg=name)
    sig = ex["signals"]
    assert sig["AVy_L1"]["samples"] == 301 and sig["AVy_L1"]["resample_method"] == "average"
    assert sig["Vx_SM"]["samples"] == 60  # 50 ms Velocity frames from 4 ms on


def test_can_log_without_frames_of_a_message_is_an_error_naming_the_channels(tmp_path: Path) -> None:
    db = load_dbc()
    f = write_can_log(tmp_path / "no_speed.blf", can_frames(db, drop_messages=("Velocity",)))
    run, report = import_file(f)
    assert run is None
    errs = [p for p in report.errors if p.code == "missing_channel"]
    assert {p.column for p in errs} == {"Vx_SM", "Vy_SM"}
    assert "no decodable frame of message Velocity (0x140) in the log for Vx_SM" in errs[0].message


CUSTOM_DBC = """VERSION ""

NS_ :

BS_:

BU_: ECU

BO_ 1280 Chassis: 8 ECU
 SG_ VehSpd : 0|16@1+ (0.01,0) [0|655] "m/s" Vector__XXX
 SG_ YawRate : 16|16@1- (0.0005,0) [-16|16] "rad/s" Vector__XXX
 SG_ Lat : 32|16@1- (0.01,0) [-300|300] "km/h" Vector__XXX
"""


def test_cli_imports_mdf_and_can_logs_end_to_end(tmp_path: Path) -> None:
    env = {"COLUMNS": "250", "NO_COLOR": "1"}
    runner = CliRunner()
    mf4 = write_mdf(tmp_path / "mdf_run.mf4")
    blf = write_can_log(tmp_path / "can_run.blf", can_frames(load_dbc()))
    out = tmp_path / "runs"
    res = runner.invoke(app, ["import", str(mf4), str(blf), "--out", str(out), "--surface", "dry"], env=env)
    assert res.exit_code == 0, res.stderr
    runs = read_runs(out)
    assert sorted(r.run_id for r in runs) == ["can_run", "mdf_run"]
    assert {r.meta.source for r in runs} == {"log"}
    assert "mixed" in res.stdout or "average" in res.stdout

    # a custom DBC in SI units with other names: --dbc and a --map-file; the DBC lacks most channels
    dbc = tmp_path / "car.dbc"
    dbc.write_text(CUSTOM_DBC)
    (tmp_path / "car.toml").write_text('VehSpd = "Vx_SM"\nYawRate = "AVz"\nLat = "Vy_SM"\n')
    db = cantools.database.load_string(CUSTOM_DBC)
    msg = db.get_message_by_name("Chassis")
    frames = [can.Message(timestamp=T_ABS + k * 0.02, arbitration_id=msg.frame_id, is_extended_id=False,
                          data=msg.encode({"VehSpd": 20.0, "YawRate": 0.1, "Lat": 0.5})) for k in range(100)]
    asc = write_can_log(tmp_path / "custom.asc", frames)
    res = runner.invoke(app, ["import", str(asc), "--out", str(out), "--dbc", str(dbc),
                              "--map-file", str(tmp_path / "car.toml")], env=env)
    assert res.exit_code == 2
    assert "required channel AVy_L1 is missing; the signals of car.dbc not given to a channel: none" in res.stderr
    assert res.stderr.count("error:") == 13  # 12 missing channels, one line each, then the summary ...
    assert "nothing was written" in res.stderr
    # ... while the 3 mapped signals were found and converted (no unit problem)
    assert "unit" not in res.stderr.replace("units", "")

    # errors: a missing --dbc, a bad map file, an unknown suffix; one error line each, exit 2
    res = runner.invoke(app, ["import", str(blf), "--out", str(out), "--dbc", str(tmp_path / "nope.dbc")], env=env)
    assert res.exit_code == 2 and "error: --dbc" in res.stderr and "no such file" in res.stderr
    (tmp_path / "bad.json").write_text("{not json")
    res = runner.invoke(app, ["import", str(mf4), "--out", str(out), "--map-file", str(tmp_path / "bad.json")],
                        env=env)
    assert res.exit_code == 2 and "bad.json: not valid JSON" in res.stderr
    odd = tmp_path / "drive.xyz"
    odd.write_text("x")
    res = runner.invoke(app, ["import", str(odd), "--out", str(out)], env=env)
    assert res.exit_code == 2 and "unknown file type '.xyz'" in res.stderr
    broken = tmp_path / "broken.dbc"
    broken.write_text("BO_ this is not a dbc")
    res = runner.invoke(app, ["import", str(blf), "--out", str(out), "--dbc", str(broken)], env=env)
    assert res.exit_code == 2 and "cannot read the CAN database" in res.stderr and "Traceback" not in res.output


def test_shipped_dbc_covers_the_15_channels_in_their_units() -> None:
    from roadsurface.data.channels import CHANNELS

    db = load_dbc(DEFAULT_DBC)
    cantools.database.load_file(DEFAULT_DBC, strict=True)  # no overlapping signals, all fit their messages
    sigs = {s.name: s for m in db.messages for s in m.signals}
    assert set(sigs) == set(CHANNEL_NAMES)
    for ch in CHANNELS:
        s = sigs[ch.name]
        assert s.unit == ch.unit
        assert (s.minimum, s.maximum) == ch.physical_range
        raw_lo, raw_hi = -(2 ** (s.length - 1)), 2 ** (s.length - 1) - 1  # signed raw range covers the physical
        assert raw_lo * s.scale <= ch.physical_range[0] and raw_hi * s.scale >= ch.physical_range[1]
    assert sorted(m.frame_id for m in db.messages) == [0x100, 0x110, 0x120, 0x130, 0x140]
