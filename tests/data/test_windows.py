"""Normalisation (eq. 5.1) fitted on training runs only, windows, run-wise splits."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pandas as pd
import pytest

from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.runs import Run, RunMetadata
from roadsurface.data.windows import Normaliser, make_windows, protocol_datasets, split_runs


def test_thesis_normalisation_is_eq_5_1_as_printed(make_run):
    run = make_run("a", n=40)
    x = run.channels_si()
    norm = Normaliser("thesis").fit([run])
    z = norm.transform(x)
    expected = (x - x.max(0)) / (x.max(0) - x.min(0))
    np.testing.assert_allclose(z, expected, rtol=1e-6, atol=1e-6)
    assert z.max() == pytest.approx(0.0) and z.min() == pytest.approx(-1.0)
    mm = Normaliser("minmax").fit([run]).transform(x)
    np.testing.assert_allclose(mm, z + 1.0, atol=1e-6)  # differs only by a shift
    zs = Normaliser("zscore").fit([run]).transform(x)
    np.testing.assert_allclose(zs.mean(0), 0, atol=1e-5)
    np.testing.assert_allclose(zs.std(0), 1, atol=1e-4)


def test_normaliser_json_round_trip_and_errors(tmp_path, make_run):
    run = make_run("a", n=40)
    norm = Normaliser("zscore").fit([run])
    norm.save(tmp_path / "n.json")
    back = Normaliser.load(tmp_path / "n.json")
    np.testing.assert_array_equal(back.transform(run.channels_si()), norm.transform(run.channels_si()))
    (tmp_path / "bad.json").write_text('{"method": "zscore"}')
    with pytest.raises(ValueError, match="bad.json"):
        Normaliser.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="unknown normalisation"):
        Normaliser("median").fit([run])


def test_run_of_n_samples_gives_n_minus_9_windows_labelled_at_last_sample(make_run):
    mu = np.r_[np.full(15, 0.9), np.full(15, 0.1)]
    run = make_run("v", n=30, surface=None, mu_column=mu)
    other = make_run("w", n=12, surface="wet")
    ws = make_windows([run, other], Normaliser().fit([run, other]))
    assert len(ws) == (30 - 9) + (12 - 9)
    assert ws.X.shape == (24, 10, 15)
    first = ws.for_run("v")
    # window i ends at sample i + 9: dry while the last sample is dry
    assert first.surface.tolist() == [2] * 6 + [0] * 15
    np.testing.assert_allclose(first.times, np.arange(9, 30) * 0.1)
    norm = Normaliser().fit([run, other])
    np.testing.assert_allclose(first.X[3], norm.transform(run.channels_si()[3:13]), rtol=1e-6)
    assert ws.for_run("w").surface.tolist() == [1, 1, 1]
    # no window crosses the boundary between the runs
    np.testing.assert_array_equal(ws.starts[-3:], 30 + np.arange(3))
    assert len(make_windows([make_run("s", n=5)], norm)) == 0


def test_split_by_run_is_disjoint_seeded_and_covers_all():
    ids = [f"run{i:03d}" for i in range(134)]
    tr, va = split_runs(ids, 0.1, seed=3)
    assert set(tr).isdisjoint(va) and set(tr) | set(va) == set(ids)
    assert len(va) == 13
    assert split_runs(list(reversed(ids)), 0.1, seed=3)[1] == sorted(va, key=list(reversed(ids)).index)
    assert split_runs(ids, 0.1, seed=4)[1] != va
    strata = ["ice" if i < 20 else "wet" for i in range(134)]
    _, va2 = split_runs(ids, 0.1, seed=0, strata=strata)
    assert any(int(v[3:]) < 20 for v in va2) and any(int(v[3:]) >= 20 for v in va2)


def test_protocol_fits_normaliser_on_training_runs_only(make_run):
    runs = [make_run(f"t{i}", n=30, seed=i, surface=s) for i, s in enumerate(["ice", "wet", "dry"] * 4)]
    runs.append(make_run("test0", n=40, split="test", seed=99, offset=1000.0))
    data = protocol_datasets(runs, "minmax", val_fraction=0.25, seed=0)
    assert set(data.train_ids).isdisjoint(data.val_ids)
    assert data.test_ids == ["test0"]
    train_x = np.concatenate([r.channels_si() for r in runs if r.run_id in data.train_ids])
    np.testing.assert_allclose(data.normaliser.stats_["max"], train_x.max(0))
    assert data.test.X.min() > 1.0  # the far-off test run is outside the training range
    assert set(np.unique(data.val.run_ids)) == set(data.val_ids)
    assert len(data.test) == 31


def test_one_million_samples_window_in_under_2_gb():
    n = 1_000_000
    rng = np.random.default_rng(0)
    df = pd.DataFrame({"time": np.arange(n) * 0.1, **{c: rng.normal(size=n) for c in CHANNEL_NAMES}})
    run = Run(RunMetadata("big", surface="dry"), df)
    norm = Normaliser().fit([run])
    tracemalloc.start()
    ws = make_windows([run], norm)
    view_first = ws.view()[:2]
    x = ws.X
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(ws) == n - 9 and x.shape == (n - 9, 10, 15)
    assert np.shares_memory(view_first, ws.samples)  # windows are views of the samples
    assert peak < 2 * 1024**3
