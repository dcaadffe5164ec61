"""Atomic output: permissions follow the umask, locations are checked before the work."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from roadsurface._io import (
    OutputExistsError,
    OutputLocationError,
    atomic_dir,
    check_output_dir,
    check_output_file,
    write_json,
    write_npz,
)


@pytest.fixture
def umask():
    def set_mask(mask: int) -> None:
        os.umask(mask)

    old = os.umask(0o022)
    yield set_mask
    os.umask(old)


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize(("mask", "file_mode", "dir_mode"), [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700),
                                                            (0o002, 0o664, 0o775)])
def test_outputs_get_the_umask_permissions(tmp_path, umask, mask, file_mode, dir_mode):
    """mkstemp/mkdtemp are private (0600/0700); the results must not be (issue 11)."""
    umask(mask)
    write_json(tmp_path / "a.json", {"x": 1})
    write_npz(tmp_path / "a.npz", {"x": np.arange(3)})
    with atomic_dir(tmp_path / "res", marker="results.json") as tmp:
        write_json(tmp / "results.json", {})
    assert mode(tmp_path / "a.json") == file_mode and mode(tmp_path / "a.npz") == file_mode
    assert mode(tmp_path / "res") == dir_mode and mode(tmp_path / "res" / "results.json") == file_mode


def test_model_folder_permissions_match_across_files(tmp_path, umask):
    from roadsurface.models.neighbors.knn import KNNClassifier

    umask(0o022)
    rng = np.random.default_rng(0)
    KNNClassifier(n_neighbors=1).fit(rng.normal(size=(5, 10, 15)), [0, 1, 2, 0, 1]).save(tmp_path / "m")
    assert mode(tmp_path / "m") == 0o755
    assert {mode(p) for p in (tmp_path / "m").iterdir()} == {0o644}


def test_output_checks_before_the_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputLocationError, match="--out .*afile is a file"):
        check_output_dir(tmp_path / "afile", force=True, marker="model.json")
    with pytest.raises(OutputLocationError, match="afile is a file, not a folder"):
        check_output_dir(tmp_path / "afile" / "sub", force=False, marker=None)
    with pytest.raises(OutputLocationError, match="is a folder; give a file name"):
        check_output_file(tmp_path, force=True)
    with pytest.raises(OutputExistsError, match="pass --force"):
        check_output_file(tmp_path / "afile", force=False)
    assert check_output_file(tmp_path / "new" / "deep" / "x.png", force=False).name == "x.png"
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "results.json").write_text("{}")
    with pytest.raises(OutputExistsError, match="pass --force"):
        check_output_dir(tmp_path / "res", force=False, marker="results.json")
    check_output_dir(tmp_path / "res", force=True, marker="results.json")
    (tmp_path / "empty").mkdir()
    check_output_dir(tmp_path / "empty", force=False, marker="results.json")  # an empty folder is free


@pytest.mark.skipif(os.geteuid() != 0 or not os.path.exists("/dev/shm"), reason="needs root to mount")
def test_read_only_location_is_refused_before_the_work(tmp_path):
    import subprocess

    ro = tmp_path / "ro"
    ro.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a read-only tmpfs here")
    try:
        with pytest.raises(OutputLocationError, match="cannot write there"):
            check_output_dir(ro / "out", force=False, marker="model.json")
        with pytest.raises(OutputLocationError, match="cannot write there"):
            check_output_file(ro / "x.png", force=False)
    finally:
        subprocess.run(["umount", str(ro)], check=False)


def test_permission_denied_location_is_refused(tmp_path, monkeypatch):
    """Root ignores chmod, so the probe is exercised by making file creation fail."""
    import tempfile

    def deny(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", deny)
    with pytest.raises(OutputLocationError, match="cannot write there \\(Permission denied\\)"):
        check_output_dir(tmp_path / "out", force=False, marker="model.json")


def test_atomic_dir_crash_leaves_earlier_result(tmp_path):
    with atomic_dir(tmp_path / "res", marker="results.json") as tmp:
        write_json(tmp / "results.json", {"v": 1})
    with pytest.raises(KeyboardInterrupt), atomic_dir(tmp_path / "res", force=True, marker="results.json") as tmp:
        write_json(tmp / "results.json", {"v": 2})
        raise KeyboardInterrupt
    assert (tmp_path / "res" / "results.json").read_text().strip().endswith("}")
    assert '"v": 1' in (tmp_path / "res" / "results.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]
