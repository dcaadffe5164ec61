"""Windows read lazily from run files: the same windows, labels and normalisation as the in-memory protocol."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pandas as pd
import pytest

from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.run_folders import read_runs, write_runs
from roadsurface.data.run_metadata import RunFormatError, RunMetadata
from roadsurface.data.runs import Run
from roadsurface.data.window_stream import SlabCache, folder_runs, stream_protocol
from roadsurface.data.windows import Normaliser, protocol_datasets

SURFACES = ("ice", "wet", "dry")
SAMPLE_BYTES = 15 * 4


def synthetic_run(run_id: str, n: int, surface: str, split: str, seed: int, offset: float = 0.0) -> Run:
    """A run of ``n`` samples at 10 Hz with random-walk channels (as tests/conftest.py's)."""
    rng = np.random.default_rng(seed)
    data = {"time": np.arange(n) * 0.1}
    for i, c in enumerate(CHANNEL_NAMES):
        data[c] = offset + np.cumsum(rng.normal(0, 1, n)) + i
    return Run(RunMetadata(run_id, surface=surface, split=split, source="test"), pd.DataFrame(data))


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """11 runs of 30-80 samples, one too short for a window and one test run, written with a manifest."""
    runs = [synthetic_run(f"r{i:02d}", n=30 + 5 * i, surface=SURFACES[i % 3], split="trainval", seed=i,
                          offset=2.0 * (i % 3)) for i in range(11)]
    runs.append(synthetic_run("short", n=7, surface="wet", split="trainval", seed=99))
    runs.append(synthetic_run("t0", n=40, surface="dry", split="test", seed=50))
    root = tmp_path_factory.mktemp("stream") / "runs"
    write_runs(runs, root)
    return root


@pytest.fixture(scope="module")
def mem(run_folder):
    """The in-memory protocol of the folder (eq. 5.1 normalisation)."""
    return protocol_datasets(read_runs(run_folder), "thesis", 10, 0.25, 3)


@pytest.fixture
def own_folder(run_folder, tmp_path):
    """A copy of the run folder that a test may damage."""
    return shutil.copytree(run_folder, tmp_path / "runs")


def _all_windows(source):
    parts = [x for x, _ in source.chunks(7)]
    return np.concatenate(parts) if parts else np.zeros((0, source.window, 15), np.float32)


@pytest.mark.parametrize("method", ["thesis", "minmax", "zscore"])
def test_windows_labels_and_splits_equal_protocol_datasets(run_folder, method):
    mem = protocol_datasets(read_runs(run_folder), method, 10, 0.25, 3)
    st = stream_protocol(run_folder, method, 10, 0.25, 3, memory_budget_bytes=1 << 20)
    assert (st.train_ids, st.val_ids, st.test_ids) == (mem.train_ids, mem.val_ids, mem.test_ids)
    for ws, src in ((mem.train, st.train), (mem.val, st.val), (mem.test, st.test)):
        assert len(src) == len(ws) > 0
        np.testing.assert_array_equal(src.labels, ws.surface)
        np.testing.assert_array_equal(src.window_run_ids(), ws.run_ids)
        X = _all_windows(src)
        assert X.dtype == np.float32
        if method == "zscore":  # mean/std merged run by run: equal to rounding
            np.testing.assert_allclose(X, ws.X, rtol=0, atol=1e-5)
        else:  # min and max are exact: the same float32 windows
            np.testing.assert_array_equal(X, ws.X)
    # streaming normalisation (Chan et al. 1983) against Normaliser.fit_array on all training samples
    for key in ("min", "max", "mean", "std"):
        np.testing.assert_allclose(st.normaliser.stats_[key], mem.normaliser.stats_[key], rtol=1e-9, atol=0)
    np.testing.assert_allclose(st.normaliser.scale_, mem.normaliser.scale_, rtol=1e-9)


def test_labelled_chunks_equal_make_windows(run_folder, mem):
    st = stream_protocol(run_folder, "thesis", 10, 0.25, 3)
    chunks = list(st.train.labelled_chunks(chunk=100))
    assert len(chunks) > 1 and max(len(c) for c in chunks) < 100 + 85
    np.testing.assert_array_equal(np.concatenate([c.X for c in chunks]), mem.train.X)
    np.testing.assert_array_equal(np.concatenate([c.mu for c in chunks]), mem.train.mu)
    np.testing.assert_array_equal(np.concatenate([c.times for c in chunks]), mem.train.times)
    np.testing.assert_array_equal(np.concatenate([c.run_ids for c in chunks]), mem.train.run_ids)


def test_small_budget_epoch_is_every_window_once_and_memory_stays_within_it(run_folder, mem):
    # budget of 4 runs of 85 samples: groups of at most 2 runs' samples, so several slabs per epoch
    budget = 4 * 85 * SAMPLE_BYTES
    st = stream_protocol(run_folder, "thesis", 10, 0.25, 3, memory_budget_bytes=budget)
    rng = np.random.default_rng(0)
    plan = st.train.plan(rng.permutation)
    assert len(plan.groups) >= 3
    seen_pos, seen_X = [], []
    for X, pos in st.train.epoch_batches(16, rng.permutation):
        seen_pos.append(pos)
        seen_X.append(X)
    pos = np.concatenate(seen_pos)
    assert len(seen_pos) == -(-len(mem.train) // 16)  # ceil(n / batch): the in-memory loop's step count
    assert np.array_equal(np.sort(pos), np.arange(len(mem.train)))  # each window exactly once
    np.testing.assert_array_equal(np.concatenate(seen_X), mem.train.X[pos])  # and the right samples
    assert 0 < st.cache.peak_bytes <= budget
    # a block shuffle: windows of one slab are contiguous in the order
    groups_in_order = plan.group_of_run[st.train.run_of[plan.order]]
    assert np.all(np.diff(groups_in_order) >= 0)


def test_batches_are_seeded_and_label_each_window(run_folder, mem):
    st = stream_protocol(run_folder, "thesis", 10, 0.25, 3)
    a = list(st.train.batches(32, seed=5))
    b = list(st.train.batches(32, seed=5))
    c = list(st.train.batches(32, seed=6))
    assert all(np.array_equal(x1, x2) and np.array_equal(y1, y2) for (x1, y1), (x2, y2) in zip(a, b, strict=True))
    assert not np.array_equal(a[0][1], c[0][1])
    # one permutation of all windows (everything fits): the order is rng.permutation(n)
    order = np.random.default_rng([5, 0]).permutation(len(mem.train))
    np.testing.assert_array_equal(np.concatenate([y for _, y in a]), mem.train.surface[order])
    np.testing.assert_array_equal(a[0][0], mem.train.X[order[:32]])


def test_single_slab_is_decoded_once_across_epochs(run_folder):
    st = stream_protocol(run_folder, "thesis", 10, 0.25, 3)
    for epoch in range(3):
        for _ in st.train.batches(50, seed=0, epoch=epoch):
            pass
    assert st.cache.decodes == 1
    # one slab of the training runs that give windows (the 7-sample run gives none and is never decoded)
    assert st.cache.peak_bytes == sum(
        r.n_samples for r in read_runs(run_folder) if r.run_id in st.train_ids and r.n_samples >= 10) * SAMPLE_BYTES


def test_given_normaliser_and_no_test_runs_read(own_folder):
    run_folder = own_folder
    norm = Normaliser("minmax").fit_array(np.r_[np.zeros((1, 15)), np.ones((1, 15))])
    (run_folder / "t0.parquet").write_bytes(b"corrupt")  # the test run is never opened
    st = stream_protocol(run_folder, "thesis", 10, 0.25, 3, include_test=False, normaliser=norm)
    assert st.normaliser is norm and st.test_ids == [] and len(st.test) == 0
    with pytest.raises(RunFormatError, match="t0.parquet"):
        stream_protocol(run_folder, "thesis", 10, 0.25, 3)


def test_a_run_changed_after_indexing_is_refused(own_folder):
    run_folder = own_folder
    st = stream_protocol(run_folder, "thesis", 10, 0.25, 3)
    victim = run_folder / f"{st.train_ids[0]}.parquet"
    st_info = victim.stat()
    os.utime(victim, ns=(st_info.st_atime_ns, st_info.st_mtime_ns + 10**9))
    with pytest.raises(RunFormatError, match="changed since its windows were indexed"):
        next(st.train.chunks())


def test_budget_errors_name_the_run_and_the_budget(run_folder):
    # half of 6000 bytes holds 50 samples of 15 float32; r05 (55 samples) is the first training run above
    with pytest.raises(ValueError, match=r"run r05 needs 3300 bytes decoded.*memory_budget_bytes=6000"):
        stream_protocol(run_folder, "thesis", 10, 0.25, 3, memory_budget_bytes=6000)
    with pytest.raises(ValueError, match="memory_budget_bytes must be at least"):
        SlabCache(10)


def test_folder_runs_reads_the_manifest_only(run_folder):
    refs = folder_runs(run_folder, splits={"test"})
    assert [r.run_id for r in refs] == ["t0"] and refs[0].meta.surface == "dry" and refs[0].sha256
