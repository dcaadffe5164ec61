"""Run format: Parquet round trip, manifest, atomic non-clobbering writes, bad input from elsewhere."""

from __future__ import annotations

import hashlib
import json
import warnings

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import roadsurface.data.run_folders as runs_mod
from roadsurface._io import OutputExistsError
from roadsurface._warn import RoadsurfaceWarning
from roadsurface.cli import app
from roadsurface.data.manifest import MANIFEST_NAME, read_manifest
from roadsurface.data.run_folders import add_to_manifest, check_runs_writable, read_runs, write_runs
from roadsurface.data.run_metadata import RunFormatError, RunMetadata
from roadsurface.data.runs import METADATA_KEY, read_run, read_run_metadata, write_run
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


# ----------------------------------------------------------------------------- metadata from elsewhere


def _inject(path, payload: bytes, make_run) -> None:  # type: ignore[no-untyped-def]
    """A run file whose roadsurface metadata is ``payload`` exactly (as another tool might write it)."""
    table = pa.Table.from_pandas(make_run("b", n=12).data, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), METADATA_KEY: payload})
    pq.write_table(table, path)


def _cli(*args: str):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(app, list(args), env={"COLUMNS": "250", "NO_COLOR": "1"})


def _one_error_line(res, *needles: str) -> str:  # type: ignore[no-untyped-def]
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.stdout + res.stderr
    assert "rerun with --debug" not in res.stderr  # an unexpected exception (TypeError, ...)
    (line,) = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    for needle in needles:
        assert needle in line, (needle, line)
    return line


GOOD_META = {"format_version": 1, "run_id": "b", "sample_period_s": 0.1, "surface": "dry"}
BAD_METADATA = [
    (b"[1,2]", ["must be a JSON object", "[1, 2]"]),
    (b'{"run_id": "b", "sample_per', ["not valid JSON"]),
    (b"\xff\xfe{", ["not UTF-8"]),
    (json.dumps({**GOOD_META, "sample_period_s": "0.1"}).encode(), ["'sample_period_s'", "'0.1'", "numeric strings"]),
    (json.dumps({**GOOD_META, "mu": "x"}).encode(), ["'mu'", "'x'"]),
    (json.dumps({**GOOD_META, "seed": 1.5}).encode(), ["'seed'", "1.5"]),
    (json.dumps({**GOOD_META, "extra": 3}).encode(), ["'extra'", "3"]),
    (json.dumps({**GOOD_META, "run_id": 7}).encode(), ["'run_id'", "7"]),
    (json.dumps({**GOOD_META, "split": "holdout"}).encode(), ["'split'", "'holdout'"]),
    (json.dumps({**GOOD_META, "surface": ["dry"]}).encode(), ["'surface'", "['dry']"]),
    (json.dumps({**GOOD_META, "sample_period_s": 1e400}).encode(), ["'sample_period_s'"]),
    (json.dumps({"format_version": 1, "sample_period_s": 0.1}).encode(), ["no 'run_id'"]),
    (json.dumps({**GOOD_META, "format_version": 2}).encode(), ["format version 2", "newer", "upgrade"]),
    (json.dumps({**GOOD_META, "format_version": "1"}).encode(), ["'format_version'", "'1'"]),
]


@pytest.mark.parametrize(("payload", "needles"), BAD_METADATA, ids=range(len(BAD_METADATA)))
def test_bad_metadata_is_a_run_format_error_naming_file_key_and_value(tmp_path, make_run, payload, needles):
    path = tmp_path / "b.parquet"
    _inject(path, payload, make_run)
    for read in (read_run_metadata, read_run, read_runs):
        with pytest.raises(RunFormatError) as info:
            read(path)
        msg = str(info.value)
        assert str(path) in msg and "\n" not in msg
        for needle in needles:
            assert needle in msg, (needle, msg)
    with pytest.raises(RunFormatError, match=str(tmp_path)):
        read_runs(tmp_path)  # a folder without a manifest


@pytest.mark.parametrize(("payload", "needles"), BAD_METADATA[:8], ids=range(8))
def test_bad_metadata_gives_one_error_line_in_inspect_and_validate(tmp_path, make_run, payload, needles):
    path = tmp_path / "b.parquet"
    _inject(path, payload, make_run)
    for target in (path, tmp_path):
        res = _cli("inspect", str(target))
        assert res.exit_code == 2
        _one_error_line(res, str(path), *needles)
        res = _cli("validate", str(target))
        assert res.exit_code in (1, 2)
        _one_error_line(res, str(path), *needles)


def test_from_dict_never_raises_type_errors():
    for bad in ([1, 2], "x", 3, None, {"run_id": None}, {"run_id": "a", "extra": [1]},
                {"run_id": "a", "sample_period_s": None}, {"run_id": "a", "source": 5},
                {"run_id": "a", "seed": True}, {"run_id": "a", "target_speed_kmh": "fast"},
                {"run_id": "a", "mu": float("nan")}, {"run_id": "a", "surface": True}):
        with pytest.raises(RunFormatError, match="src.json"):
            RunMetadata.from_dict(bad, where="src.json")  # type: ignore[arg-type]
    # ints where floats belong, numpy numbers and null optional keys are fine
    meta = RunMetadata.from_dict({"run_id": "a", "sample_period_s": 1, "seed": np.int64(3), "mu": None,
                                  "surface": 2, "extra": None, "format_version": 1, "other": [1]})
    assert meta.sample_period_s == 1.0 and meta.seed == 3 and meta.surface == "dry"
    assert meta.extra == {"other": [1]} and isinstance(meta.seed, int)


# ----------------------------------------------------------------------------- manifests


def _manifest(folder) -> dict:  # type: ignore[no-untyped-def]
    return json.loads((folder / MANIFEST_NAME).read_text())


def _set_manifest(folder, doc) -> None:  # type: ignore[no-untyped-def]
    (folder / MANIFEST_NAME).write_text(json.dumps(doc))


@pytest.mark.parametrize(("change", "needles"), [
    (lambda runs: runs.__setitem__(0, "r0.parquet"), ["entry 1 must be an object", "'r0.parquet'"]),
    (lambda runs: runs[1].pop("file"), ["entry 2 has no 'file' key"]),
    (lambda runs: runs[0].__setitem__("file", "../x.parquet"), ["entry 1", "'file'", "'../x.parquet'"]),
    (lambda runs: runs[0].__setitem__("file", "/etc/r0.parquet"), ["entry 1", "'/etc/r0.parquet'"]),
    (lambda runs: runs.append(dict(runs[0])), ["entries 1 and 3 both list 'r0.parquet'"]),
    (lambda runs: runs[1].__setitem__("run_id", "r0"), ["entries 1 and 2 both have run id 'r0'"]),
    (lambda runs: runs[0].__setitem__("n_samples", "20"), ["entry 1", "'n_samples'", "'20'"]),
    (lambda runs: runs[0].__setitem__("sha256", 12), ["entry 1", "'sha256'", "12"]),
], ids=["not-object", "no-file", "outside", "absolute", "dup-file", "dup-id", "n_samples", "sha256"])
def test_bad_manifest_entries_are_named(tmp_path, make_run, change, needles):
    write_runs([make_run("r0"), make_run("r1")], tmp_path)
    doc = _manifest(tmp_path)
    change(doc["runs"])
    _set_manifest(tmp_path, doc)
    for read in (read_manifest, read_runs):
        with pytest.raises(RunFormatError) as info:
            read(tmp_path)
        msg = str(info.value)
        assert str(tmp_path / MANIFEST_NAME) in msg
        for needle in needles:
            assert needle in msg, (needle, msg)
    res = _cli("inspect", str(tmp_path))
    assert res.exit_code == 2
    _one_error_line(res, str(tmp_path / MANIFEST_NAME), needles[0])


def test_bad_manifest_documents(tmp_path, make_run):
    write_runs([make_run("r0")], tmp_path)
    for text, needle in [("[1]", "must be an object with a 'runs' list"), ('{"runs": 3}', "'runs' = 3"),
                         ('{"runs": [', "not valid JSON"), ("[" * 100_000, "not valid JSON"),
                         ('{"format_version": 9, "runs": []}', "newer roadsurface")]:
        (tmp_path / MANIFEST_NAME).write_text(text)
        with pytest.raises(RunFormatError, match=needle):
            read_runs(tmp_path)
    (tmp_path / MANIFEST_NAME).write_bytes(b'{"runs": ["\xff"]}')
    with pytest.raises(RunFormatError, match="not UTF-8"):
        read_manifest(tmp_path)


def test_runs_not_in_the_manifest_are_ignored_with_one_warning(tmp_path, make_run):
    write_runs([make_run("r0")], tmp_path)
    for i in range(1, 6):
        write_run(make_run(f"x{i}"), tmp_path / f"x{i}.parquet")
    with pytest.warns(RoadsurfaceWarning) as record:
        rs = read_runs(tmp_path)
    assert rs.run_ids == ["r0"]  # the manifest is the truth
    (w,) = record
    msg = str(w.message)
    assert "5 run file(s) not listed in manifest.json" in msg
    assert "x1.parquet, x2.parquet, x3.parquet and 2 more" in msg
    assert "add_to_manifest" in msg and str(tmp_path) in msg
    res = _cli("inspect", str(tmp_path))
    assert res.exit_code == 0
    assert [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")] == [f"warning: {msg}"]
    # ... and listing them makes them part of the folder
    assert add_to_manifest(tmp_path, ["x1.parquet"]) == ["x1.parquet"]
    with pytest.warns(RoadsurfaceWarning, match="4 run file"):
        assert read_runs(tmp_path).run_ids == ["r0", "x1"]
    add_to_manifest(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_runs(tmp_path)) == 6


# ----------------------------------------------------------------------------- crash safety


def test_rerun_after_an_interrupted_write_replaces_leftovers_without_force(tmp_path, make_run):
    write_runs([make_run("r0", n=20)], tmp_path)
    # interrupted after the run file, before the manifest: r1 exists but is not listed
    write_run(make_run("r1", n=20), tmp_path / "r1.parquet")
    write_runs([make_run("r1", n=25), make_run("r2")], tmp_path)  # no force needed for the leftover
    assert read_runs(tmp_path).get("r1").n_samples == 25
    # a run the manifest lists still needs force, and nothing is written then
    before = (tmp_path / "r0.parquet").read_bytes()
    with pytest.raises(OutputExistsError, match="r0.parquet"):
        write_runs([make_run("r3"), make_run("r0", n=30)], tmp_path)
    assert (tmp_path / "r0.parquet").read_bytes() == before and not (tmp_path / "r3.parquet").exists()
    with pytest.raises(OutputExistsError):
        check_runs_writable(tmp_path, ["r0"])
    check_runs_writable(tmp_path, ["r0"], force=True)
    check_runs_writable(tmp_path, ["r9"])


def _interrupt_after(monkeypatch, n_files: int) -> None:  # type: ignore[no-untyped-def]
    real = runs_mod._write_run
    count = {"n": 0}

    def flaky(*args, **kwargs):  # type: ignore[no-untyped-def]
        if count["n"] == n_files:
            raise KeyboardInterrupt
        count["n"] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(runs_mod, "_write_run", flaky)


def test_interrupted_first_write_leaves_a_manifest_and_the_rerun_works(tmp_path, make_run, monkeypatch):
    out = tmp_path / "runs"
    _interrupt_after(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt):
        write_runs([make_run(f"r{i}") for i in range(4)], out)
    monkeypatch.undo()
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "r0.parquet", "r1.parquet"]
    assert read_manifest(out) == []
    with pytest.warns(RoadsurfaceWarning, match="2 run file"), pytest.raises(RunFormatError, match="lists no runs"):
        read_runs(out)
    write_runs([make_run(f"r{i}") for i in range(4)], out)  # the same command again, no --force
    assert read_runs(out).run_ids == ["r0", "r1", "r2", "r3"]


def test_interrupted_forced_rewrite_keeps_the_folder_readable(tmp_path, make_run, monkeypatch):
    write_runs([make_run(f"r{i}", n=20) for i in range(3)], tmp_path)
    _interrupt_after(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        write_runs([make_run("r0", n=30), make_run("r1", n=30)], tmp_path, force=True)
    monkeypatch.undo()
    # the runs being replaced left the manifest first: what it lists is complete and verified
    with pytest.warns(RoadsurfaceWarning, match="2 run file"):
        assert read_runs(tmp_path).run_ids == ["r2"]
    write_runs([make_run("r0", n=30), make_run("r1", n=30)], tmp_path)  # leftovers: no force needed
    assert [r.n_samples for r in read_runs(tmp_path)] == [30, 30, 20]


def test_writing_into_a_folder_without_manifest_keeps_its_runs(tmp_path, make_run):
    write_run(make_run("old"), tmp_path / "old.parquet")
    with pytest.raises(OutputExistsError):  # without a manifest, every run file there is a run
        write_runs([make_run("old")], tmp_path)
    write_runs([make_run("new")], tmp_path)
    assert [e["file"] for e in read_manifest(tmp_path)] == ["new.parquet", "old.parquet"]
    assert read_runs(tmp_path).run_ids == ["new", "old"]


# ----------------------------------------------------------------------------- checksums


def test_manifest_records_and_checks_sha256(tmp_path, make_run):
    write_runs([make_run("r0"), make_run("r1")], tmp_path)
    for e in read_manifest(tmp_path):
        assert e["sha256"] == hashlib.sha256((tmp_path / e["file"]).read_bytes()).hexdigest()
    # a run file replaced behind the manifest's back
    write_run(make_run("r1", n=33), tmp_path / "r1.parquet", force=True)
    for read in (read_runs, lambda folder: read_run(folder / "r1.parquet")):
        with pytest.raises(RunFormatError, match="changed since the manifest was written: checksum") as info:
            read(tmp_path)
        assert str(tmp_path / "r1.parquet") in str(info.value)
    res = _cli("inspect", str(tmp_path))
    assert res.exit_code == 2
    _one_error_line(res, str(tmp_path / "r1.parquet"), "changed since the manifest was written")
    res = _cli("validate", str(tmp_path))
    assert res.exit_code == 1 and "changed since the manifest was written" in res.stderr
    # a flipped byte is caught too
    data = bytearray((tmp_path / "r0.parquet").read_bytes())
    data[len(data) // 2] ^= 0x01
    (tmp_path / "r0.parquet").write_bytes(bytes(data))
    with pytest.raises(RunFormatError, match="r0.parquet: changed since"):
        read_run(tmp_path / "r0.parquet")
    # write_runs updates the checksum; an older manifest without sha256 still reads
    write_runs([make_run("r0"), make_run("r1", n=33)], tmp_path, force=True)
    assert read_runs(tmp_path).get("r1").n_samples == 33
    doc = _manifest(tmp_path)
    for e in doc["runs"]:
        del e["sha256"]
    _set_manifest(tmp_path, doc)
    write_run(make_run("r1", n=34), tmp_path / "r1.parquet", force=True)
    assert read_runs(tmp_path).get("r1").n_samples == 34


def test_reading_hashes_each_file_once(tmp_path, make_run, monkeypatch):
    write_runs([make_run(f"r{i}") for i in range(5)], tmp_path)
    calls = []
    real = hashlib.sha256
    monkeypatch.setattr(runs_mod.hashlib, "sha256", lambda *a: calls.append(1) or real(*a))
    assert len(read_runs(tmp_path)) == 5
    assert len(calls) == 5


def test_an_overlong_run_id_is_refused_before_any_folder_is_made(tmp_path):
    """`import --run-id <300 chars>` printed Errno 36 and left an empty --out folder (review finding 17)."""
    from roadsurface.data.channels import CHANNEL_NAMES
    from roadsurface.data.run_metadata import MAX_RUN_ID_LENGTH

    with pytest.raises(RunFormatError, match=f"characters long; at most {MAX_RUN_ID_LENGTH}"):
        RunMetadata("r" * 300)
    t = np.arange(30) * 0.1
    pd.DataFrame({"time": t, **{c: np.full(30, 0.2) for c in CHANNEL_NAMES}}).to_csv(tmp_path / "g.csv", index=False)
    res = CliRunner().invoke(app, ["import", str(tmp_path / "g.csv"), "--out", str(tmp_path / "out"),
                                   "--surface", "dry", "--run-id", "r" * 300])
    assert res.exit_code == 2 and "characters long" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "out").exists()


def test_a_failed_first_write_leaves_no_empty_folder(tmp_path, monkeypatch, make_run):
    import roadsurface.data.run_folders as folders

    def boom(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(folders, "_write_manifest", boom)
    with pytest.raises(OSError, match="No space left"):
        folders.write_runs([make_run("a")], tmp_path / "new")
    assert not (tmp_path / "new").exists()
