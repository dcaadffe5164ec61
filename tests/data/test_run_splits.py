"""``read_runs(folder, splits=...)``: a workflow reads the runs of some splits without opening the others."""

from __future__ import annotations

import pytest

from roadsurface.data.run_folders import read_runs, write_runs
from roadsurface.data.run_metadata import RunFormatError


def test_only_the_runs_of_the_chosen_splits_are_opened(tmp_path, make_run) -> None:  # type: ignore[no-untyped-def]
    runs = [make_run("a", split="train"), make_run("b", split="test"), make_run("c", split=None),
            make_run("d", split="val")]
    write_runs(runs, tmp_path / "runs")
    (tmp_path / "runs" / "b.parquet").write_bytes(b"not a parquet file")  # a test run that must not be opened
    chosen = read_runs(tmp_path / "runs", splits=("train", "val", None))
    assert sorted(r.run_id for r in chosen) == ["a", "c", "d"]
    with pytest.raises(RunFormatError, match="b.parquet"):
        read_runs(tmp_path / "runs", splits=("test",))


def test_choosing_by_split_needs_a_manifest(tmp_path, make_run) -> None:  # type: ignore[no-untyped-def]
    write_runs([make_run("a", split="train")], tmp_path / "runs")
    (tmp_path / "runs" / "manifest.json").unlink()
    assert len(read_runs(tmp_path / "runs")) == 1
    with pytest.raises(RunFormatError, match="no manifest.json"):
        read_runs(tmp_path / "runs", splits=("train",))
