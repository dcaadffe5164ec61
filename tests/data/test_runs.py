"""Run format: Parquet round trip, manifest, atomic non-clobbering writes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from roadsurface._io import OutputExistsError
from roadsurface.data.runs import (
    RunFormatError,
    RunMetadata,
    read_manifest,
    read_run,
    read_runs,
    write_run,
    write_runs,
)
from roadsurface.data.surfaces import MuToSurface


def test_parquet_round_trip_keeps_values_and_metadata(tmp_path, make_run):
    run = make_run("run_a", n=30, surface="wet").with_meta(maneuver="side_drift", target_speed_kmh=115.0)
    path = write_run(run, tmp_path / "run_a.parquet")
    back = read_run(path)
    pd.testing.assert_frame_equal(back.data, run.data)
    assert back.meta.maneuver == "side_drift"
    assert back.meta.target_speed_kmh == 115.0
    assert back.meta.surface == "wet"
    assert back.meta.sample_period_s == 0.1


def test_write_refuses_existing_without_force(tmp_path, make_run):
    run = make_run("r", n=20)
    write_run(run, tmp_path / "r.parquet")
    before = (tmp_path / "r.parquet").read_bytes()
    with pytest.raises(OutputExistsError, match="--force"):
        write_run(make_run("r", n=25), tmp_path / "r.parquet")
    assert (tmp_path / "r.parquet").read_bytes() == before
    write_run(make_run("r", n=25), tmp_path / "r.parquet", force=True)
    assert read_run(tmp_path / "r.parquet").n_samples == 25


def test_folder_manifest_and_runset(tmp_path, make_run):
    runs = [make_run(f"r{i}", n=20 + i, split="test" if i == 2 else "trainval") for i in range(3)]
    write_runs(runs, tmp_path)
    entries = read_manifest(tmp_path)
    assert [e["run_id"] for e in entries] == ["r0", "r1", "r2"]
    assert [e["n_samples"] for e in entries] == [20, 21, 22]
    rs = read_runs(tmp_path)
    assert rs.run_ids == ["r0", "r1", "r2"]
    assert rs.filter(split="test").run_ids == ["r2"]
    assert rs.n_samples == 63
    # a clash with any existing run refuses the whole batch and writes nothing new
    with pytest.raises(OutputExistsError):
        write_runs([make_run("r3"), make_run("r0")], tmp_path)
    assert not (tmp_path / "r3.parquet").exists()


def test_bad_run_ids_and_missing_files(tmp_path, make_run):
    with pytest.raises(RunFormatError, match="run id"):
        RunMetadata("../evil")
    write_runs([make_run("r0")], tmp_path)
    (tmp_path / "r0.parquet").unlink()
    with pytest.raises(RunFormatError, match="r0.parquet"):
        read_runs(tmp_path)
    (tmp_path / "junk.parquet").write_text("not parquet")
    with pytest.raises(RunFormatError, match="junk.parquet"):
        read_run(tmp_path / "junk.parquet")


def test_surface_from_mu_column_follows_table_5_8(make_run):
    mu = np.array([0.1] * 5 + [0.45] * 5 + [0.69, 0.7] + [0.9] * 8)
    run = make_run("v", n=20, surface=None, mu_column=mu)
    assert run.surface_per_sample().tolist() == [0] * 5 + [1] * 6 + [2] * 9
    custom = run.surface_per_sample(MuToSurface(0.3, 0.6))
    assert custom[10] == 2


def test_missing_channel_is_named(make_run):
    run = make_run("m", n=10)
    with pytest.raises(RunFormatError, match="AVz"):
        type(run)(run.meta, run.data.drop(columns=["AVz"]))
