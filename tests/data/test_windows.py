"""Normalisation (eq. 5.1) fitted on training runs only, windows, run-wise splits."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pandas as pd
import pytest

from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.run_metadata import RunMetadata
from roadsurface.data.runs import Run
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


def _with_value(run: Run, row: int, channel: str, value: float) -> Run:
    df = run.data.copy()
    df.loc[row, channel] = value
    return Run(run.meta, df)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_samples_name_run_time_and_channel(make_run, value):
    good = make_run("good", n=30)
    bad = _with_value(make_run("bad_run", n=30, seed=1), 17, "Ay_SM", value)
    with pytest.raises(ValueError, match=r"training run bad_run: channel Ay_SM is .*at time 1\.7 s \(sample 18\)"):
        Normaliser().fit([good, bad])
    norm = Normaliser().fit([good])
    with pytest.raises(ValueError, match=r"run bad_run: channel Ay_SM is .*at time 1\.7 s \(sample 18\)") as info:
        make_windows([good, bad], norm)
    assert "roadsurface validate" in str(info.value)
    # protocol_datasets: a bad validation or test run is named too (not "window 11, step 9, channel 6")
    test_run = Run(bad.meta.__class__.from_dict({**bad.meta.to_dict(), "split": "test"}), bad.data)
    with pytest.raises(ValueError, match="run bad_run: channel Ay_SM"):
        protocol_datasets([good, make_run("other", n=30, seed=2), test_run])
    with pytest.raises(ValueError, match=r"first: .* in Ay_SM at sample 18"):
        Normaliser().fit_array(bad.channels_si())
    # a run too short to give a window is not checked (it gives no window)
    short = _with_value(make_run("short", n=5), 2, "AVz", value)
    assert len(make_windows([good, short], norm)) == 21


def test_overflow_in_normalisation_is_named(make_run):
    good = make_run("good", n=30)
    norm = Normaliser("zscore").fit([good])
    huge = _with_value(make_run("huge", n=30), 4, "Vx_SM", 1e300)
    with pytest.raises(ValueError, match=r"run huge: channel Vx_SM is 2\.77778e\+299 \(SI\), which becomes inf"):
        make_windows([huge], norm)


def test_label_problems_name_run_and_time(make_run):
    run = make_run("lab", n=20, surface=None)
    df = run.data.copy()
    df["surface"] = 2.0
    df.loc[6, "surface"] = np.nan
    with pytest.raises(ValueError, match=r"run lab: column 'surface' is nan at time 0\.6 s \(sample 7\)"):
        Run(run.meta, df).surface_per_sample()
    mu = np.full(20, 0.9)
    mu[3] = np.nan
    with pytest.raises(ValueError, match=r"run lab: column 'mu' is nan at time 0\.3 s"):
        make_run("lab", n=20, surface=None, mu_column=mu).surface_per_sample()


def test_small_splits_hold_out_at_most_ceil_of_the_fraction():
    # finding 14: 6 runs, 2 per surface, val_fraction 0.1 -> 1 validation run, not 3
    ids = [f"r{i}" for i in range(6)]
    strata = ["ice", "ice", "wet", "wet", "dry", "dry"]
    for seed in range(5):
        tr, va = split_runs(ids, 0.1, seed=seed, strata=strata)
        assert len(va) == 1 and len(tr) == 5 and set(tr) | set(va) == set(ids)
    assert split_runs(ids, 0.0, strata=strata) == (ids, [])
    assert split_runs(["solo"], 0.1) == (["solo"], [])  # the only run stays in training
    assert split_runs(["a", "b"], 0.1)[1] in (["a"], ["b"])  # asked for a validation set: at least one
    assert split_runs(["i", "w", "d"], 0.9, strata=["ice", "wet", "dry"])[1] == []  # one run per surface
    for n, frac in [(6, 0.5), (7, 0.3), (10, 0.25), (134, 0.1), (19, 0.1), (4, 0.9)]:
        runs = [f"x{i}" for i in range(n)]
        groups = [("ice", "wet", "dry")[i % 3] for i in range(n)]
        for st in (None, groups):
            _, va = split_runs(runs, frac, seed=1, strata=st)
            assert 1 <= len(va) <= math.ceil(frac * n), (n, frac, st, va)
    # every surface keeps a training run, and each is represented in validation when the count allows
    tr, va = split_runs(ids, 0.5, seed=0, strata=strata)
    assert {strata[ids.index(v)] for v in va} == {"ice", "wet", "dry"}
    assert {strata[ids.index(t)] for t in tr} == {"ice", "wet", "dry"}


def test_thesis_catalog_split_keeps_its_14_validation_runs():
    from roadsurface.data.catalog import Catalog

    pool = [s for s in Catalog.load("thesis") if s.split == "trainval"]
    tr, va = split_runs([s.run_id for s in pool], 0.1, seed=0, strata=[s.surface or "" for s in pool])
    assert len(pool) == 134 and len(va) == 14 <= math.ceil(0.1 * 134)
    by_id = {s.run_id: s.surface for s in pool}
    assert sorted(by_id[v] for v in va).count("ice") == 2


def test_protocol_with_few_runs_keeps_most_for_training(make_run):
    runs = [make_run(f"t{i}", n=30, seed=i, surface=s) for i, s in enumerate(["ice", "wet", "dry"] * 2)]
    runs.append(make_run("test0", n=30, split="test", seed=9))
    data = protocol_datasets(runs, val_fraction=0.1, seed=0)
    assert len(data.val_ids) == 1 and len(data.train_ids) == 5 and data.test_ids == ["test0"]
