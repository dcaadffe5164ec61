"""Run folders on fsspec URLs (memory://, file://, s3://) and the phased write used by Dask tasks."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import uuid
import warnings
from pathlib import Path

import fsspec
import pandas as pd
import pytest
from fsspec.implementations.memory import MemoryFileSystem

from roadsurface._io import FsPath, OutputExistsError, OutputLocationError, UrlError, is_url
from roadsurface._warn import RoadsurfaceWarning
from roadsurface.data.manifest import MANIFEST_NAME, read_manifest
from roadsurface.data.run_folders import (
    begin_runs_write,
    check_runs_writable,
    finish_runs_write,
    read_runs,
    write_run_files,
    write_runs,
)
from roadsurface.data.run_metadata import RunFormatError


@pytest.fixture
def mem_url():  # type: ignore[no-untyped-def]
    """A fresh folder on the in-memory file system (its store is shared by the process: removed after)."""
    name = f"rs-test-{uuid.uuid4().hex[:12]}"
    yield f"memory://{name}/runs"
    fs = fsspec.filesystem("memory")
    if fs.exists(f"/{name}"):
        fs.rm(f"/{name}", recursive=True)


def _mem_bytes(url: str) -> bytes:
    fs, path = fsspec.core.url_to_fs(url)
    return bytes(fs.cat_file(path))


def _mem_names(url: str) -> list[str]:
    fs, path = fsspec.core.url_to_fs(url)
    return sorted(p.rsplit("/", 1)[-1] for p in fs.ls(path, detail=False))


def test_is_url_tells_urls_from_paths():
    assert [is_url(x) for x in ("s3://b/runs", "memory://x", "file:///tmp/x", "simplecache::s3://b/x")] == [True] * 4
    assert [is_url(x) for x in ("runs/test", "/abs/runs", "C:/runs", Path("s3://x"), 3)] == [False] * 5


def test_memory_write_reads_back_equal_to_the_local_write(tmp_path, mem_url, make_run):
    runs = [make_run(f"r{i}", n=20 + i, seed=i, split="test" if i == 2 else "trainval") for i in range(3)]
    local = write_runs(runs, tmp_path / "local")
    remote = write_runs(runs, mem_url)
    assert remote == [f"{mem_url}/r{i}.parquet" for i in range(3)]
    # the same files: manifest byte for byte (its entries name files relative to the folder), same run bytes
    assert _mem_bytes(f"{mem_url}/{MANIFEST_NAME}") == (tmp_path / "local" / MANIFEST_NAME).read_bytes()
    assert read_manifest(mem_url) == read_manifest(tmp_path / "local")
    for path, url, e in zip(local, remote, read_manifest(mem_url), strict=True):
        data = _mem_bytes(url)
        assert data == path.read_bytes()
        assert e["sha256"] == hashlib.sha256(data).hexdigest()
    back = read_runs(mem_url)
    assert back.root == mem_url and back.run_ids == ["r0", "r1", "r2"] and back.n_samples == 63
    for run, orig in zip(back, runs, strict=True):
        pd.testing.assert_frame_equal(run.data, orig.data)
        assert run.meta == orig.meta
    assert read_runs(mem_url, splits=["test"]).run_ids == ["r2"]
    assert read_runs(f"{mem_url}/r1.parquet").run_ids == ["r1"]  # one file, checked against its manifest


def test_reading_a_url_checks_each_run_against_the_manifest_sha256(mem_url, make_run):
    write_runs([make_run("r0"), make_run("r1")], mem_url)
    fs, root = fsspec.core.url_to_fs(mem_url)
    fs.pipe_file(f"{root}/r1.parquet", _mem_bytes(f"{mem_url}/r0.parquet"))  # replaced behind its back
    for target in (mem_url, f"{mem_url}/r1.parquet"):
        with pytest.raises(RunFormatError, match="changed since the manifest was written: checksum") as info:
            read_runs(target)
        assert f"{mem_url}/r1.parquet" in str(info.value) and f"{mem_url}/{MANIFEST_NAME}" in str(info.value)
    fs.rm_file(f"{root}/r1.parquet")
    with pytest.raises(RunFormatError, match=f"{mem_url}/{MANIFEST_NAME}: lists r1.parquet, which is missing"):
        read_runs(mem_url)
    with pytest.raises(FileNotFoundError, match=f"{mem_url}/nothing: no such run folder"):
        read_runs(f"{mem_url}/nothing")


def test_phased_write_from_two_tasks_and_a_retry_lists_each_run_once(mem_url, make_run):
    write_runs([make_run("old", n=15)], mem_url)
    runs = {f"r{i}": make_run(f"r{i}", n=20, seed=i) for i in range(4)}
    handle = begin_runs_write(mem_url, list(runs))
    assert handle.folder == mem_url and [e["file"] for e in handle.kept] == ["old.parquet"]
    # each "task" gets plain data (a URL string) and sends back JSON-ready dicts
    task_a = write_run_files([runs["r0"], runs["r1"]], str(handle.folder))
    task_b = write_run_files([runs["r2"], runs["r3"]], str(handle.folder))
    retried_a = write_run_files([runs["r0"], runs["r1"]], str(handle.folder))  # a lost worker's task, again
    assert json.loads(json.dumps(task_a + task_b)) == task_a + task_b
    assert retried_a == task_a  # identical bytes: the same sha256
    files = finish_runs_write(handle, task_a + task_b + retried_a)
    assert files == [f"{mem_url}/r{i}.parquet" for i in range(4)]
    entries = read_manifest(mem_url)
    assert [e["file"] for e in entries] == ["old.parquet"] + [f"r{i}.parquet" for i in range(4)]
    assert _mem_names(mem_url) == sorted([MANIFEST_NAME, "old.parquet"] + [f"r{i}.parquet" for i in range(4)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no leftover, no unlisted file
        assert read_runs(mem_url).run_ids == ["old", "r0", "r1", "r2", "r3"]


def test_finish_refuses_two_results_for_one_run_and_unannounced_runs(mem_url, make_run):
    handle = begin_runs_write(mem_url, ["r0", "r1"])
    first = write_run_files([make_run("r0", n=20)], mem_url)
    second = write_run_files([make_run("r0", n=25)], mem_url)  # not the same run: a different sha256
    stray = write_run_files([make_run("r9")], mem_url)
    before = _mem_bytes(f"{mem_url}/{MANIFEST_NAME}")
    with pytest.raises(RunFormatError, match="run 'r0' was written twice with different contents"):
        finish_runs_write(handle, first + second)
    with pytest.raises(RunFormatError, match="run 'r9' was not announced to begin_runs_write"):
        finish_runs_write(handle, stray)
    fs, root = fsspec.core.url_to_fs(mem_url)
    fs.rm_file(f"{root}/r0.parquet")
    with pytest.raises(RunFormatError, match="1 run file.s. reported written are missing .first: r0.parquet"):
        finish_runs_write(handle, second)
    assert _mem_bytes(f"{mem_url}/{MANIFEST_NAME}") == before  # every refusal comes before the manifest
    with pytest.raises(RunFormatError, match="has no manifest.json; call begin_runs_write"):
        write_run_files([make_run("r0")], f"{mem_url}-elsewhere")


def test_a_crash_between_begin_and_finish_leaves_the_earlier_manifest(mem_url, make_run):
    write_runs([make_run("r0", n=20), make_run("r1", n=20)], mem_url)
    earlier = read_manifest(mem_url)
    handle = begin_runs_write(mem_url, ["r2", "r3"])
    write_run_files([make_run("r2"), make_run("r3")], mem_url)
    del handle  # the client dies before finish_runs_write
    assert read_manifest(mem_url) == earlier
    with pytest.warns(RoadsurfaceWarning, match=r"2 run file\(s\) not listed in manifest.json .*r2.parquet, r3.parquet"):
        assert read_runs(mem_url).run_ids == ["r0", "r1"]
    write_runs([make_run("r2", n=30), make_run("r3")], mem_url)  # the leftovers need no force
    assert read_runs(mem_url).get("r2").n_samples == 30
    # a forced rewrite that crashes: the runs being replaced left the manifest first, the others stay verified
    begin_runs_write(mem_url, ["r0"], force=True)
    write_run_files([make_run("r0", n=40)], mem_url)
    with pytest.warns(RoadsurfaceWarning, match="1 run file"):
        assert read_runs(mem_url).run_ids == ["r1", "r2", "r3"]


def test_force_semantics_on_urls(mem_url, make_run):
    write_runs([make_run("r0", n=20)], mem_url)
    before = _mem_bytes(f"{mem_url}/r0.parquet")
    with pytest.raises(OutputExistsError, match=f"1 run.s. exist in {mem_url} .first: r0.parquet.; pass --force"):
        write_runs([make_run("r5"), make_run("r0", n=30)], mem_url)
    with pytest.raises(OutputExistsError):
        check_runs_writable(mem_url, ["r0"])
    with pytest.raises(OutputExistsError):
        begin_runs_write(mem_url, ["r0"])
    assert _mem_bytes(f"{mem_url}/r0.parquet") == before and "r5.parquet" not in _mem_names(mem_url)
    check_runs_writable(mem_url, ["r0"], force=True)
    check_runs_writable(mem_url, ["r9"])
    write_runs([make_run("r0", n=30)], mem_url, force=True)
    (e,) = read_manifest(mem_url)
    assert read_runs(mem_url).get("r0").n_samples == 30
    assert e["sha256"] == hashlib.sha256(_mem_bytes(f"{mem_url}/r0.parquet")).hexdigest() != hashlib.sha256(before).hexdigest()
    with pytest.raises(RunFormatError, match="duplicate run ids: r1"):
        begin_runs_write(mem_url, ["r1", "r1"])


def test_file_url_writes_what_the_plain_path_writes(tmp_path, make_run):
    runs = [make_run(f"r{i}", n=20, seed=i) for i in range(2)]
    url = f"file://{tmp_path / 'via_url'}"
    files = write_runs(runs, url)
    paths = write_runs(runs, tmp_path / "plain")
    assert files == [f"{url}/r0.parquet", f"{url}/r1.parquet"]
    assert (tmp_path / "via_url" / MANIFEST_NAME).read_bytes() == (tmp_path / "plain" / MANIFEST_NAME).read_bytes()
    for p in paths:
        assert (tmp_path / "via_url" / p.name).read_bytes() == p.read_bytes()
    assert sorted(p.name for p in (tmp_path / "via_url").iterdir()) == ["manifest.json", "r0.parquet", "r1.parquet"]
    for a, b in zip(read_runs(url), read_runs(tmp_path / "plain"), strict=True):
        pd.testing.assert_frame_equal(a.data, b.data)
    assert read_runs(tmp_path / "via_url").run_ids == ["r0", "r1"]  # the same folder, read as a path
    with pytest.raises(OutputExistsError, match=f"exist in {url} "):
        write_runs(runs, url)


def test_a_failed_move_on_a_url_leaves_the_earlier_file_and_no_temporary(tmp_path, make_run, monkeypatch):
    """Off object stores a run is written under a temporary name and moved (fs.mv) onto its name."""
    url = f"file://{tmp_path}"
    write_runs([make_run("r0", n=20)], url)
    handle = begin_runs_write(url, ["r0"], force=True)
    before = (tmp_path / "r0.parquet").read_bytes()
    fs = FsPath.from_url(url).fs

    def broken_mv(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(type(fs), "mv", broken_mv)
    with pytest.raises(OutputLocationError, match=f"{url}/r0.parquet: cannot write it .No space left on device."):
        write_run_files([make_run("r0", n=30)], url)
    monkeypatch.undo()
    assert (tmp_path / "r0.parquet").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json", "r0.parquet"]
    finish_runs_write(handle, write_run_files([make_run("r0", n=30)], url))
    assert read_runs(url).get("r0").n_samples == 30


class _ReadOnlyMemoryFS(MemoryFileSystem):
    """An in-memory file system that refuses every write (a read-only bucket, a mount without permission)."""

    protocol = "romemory"
    store: dict = {}  # noqa: RUF012 - its own store, not memory://'s
    pseudo_dirs = [""]  # noqa: RUF012

    def _open(self, path, mode="rb", **kwargs):  # type: ignore[no-untyped-def,override]
        if "r" not in mode:
            raise PermissionError(13, "Permission denied", path)
        return super()._open(path, mode, **kwargs)

    def makedirs(self, path, exist_ok=False):  # type: ignore[no-untyped-def,override]
        raise PermissionError(13, "Permission denied", path)


def test_an_unwritable_url_is_refused_in_one_line_before_anything_is_written(tmp_path, make_run):
    fsspec.register_implementation("romemory", _ReadOnlyMemoryFS, clobber=True)
    url = "romemory://bucket/runs"
    for call in (lambda: check_runs_writable(url, ["r0"]), lambda: check_runs_writable(url, ["r0"], force=True),
                 lambda: write_runs([make_run("r0")], url), lambda: begin_runs_write(url, ["r0"])):
        with pytest.raises(OutputLocationError) as info:
            call()
        assert str(info.value) == f"{url}: cannot write there (PermissionError: Permission denied)"
    assert _ReadOnlyMemoryFS.store == {}
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(OutputLocationError, match=f"{tmp_path}/a_file is a file, not a folder"):
        write_runs([make_run("r0")], f"file://{tmp_path}/a_file/runs")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.skipif(importlib.util.find_spec("s3fs") is not None, reason="s3fs is installed: s3:// works here")
def test_s3_without_s3fs_names_the_package(make_run):
    url = "s3://bucket/runs"
    message = f"{url}: needs the s3fs package (pip install s3fs)"
    for call in (lambda: check_runs_writable(url, ["r0"]), lambda: write_runs([make_run("r0")], url),
                 lambda: read_runs(url), lambda: read_manifest(url), lambda: write_run_files([], url)):
        with pytest.raises(UrlError) as info:
            call()
        assert str(info.value) == message


def test_an_unknown_protocol_is_named(make_run):
    with pytest.raises(UrlError, match=r"^nosuchfs://x/runs: unknown file system protocol 'nosuchfs'"):
        write_runs([make_run("r0")], "nosuchfs://x/runs")
    with pytest.raises(OutputLocationError):  # UrlError is an OutputLocationError (a ValueError: a user error)
        read_runs("nosuchfs://x/runs")
