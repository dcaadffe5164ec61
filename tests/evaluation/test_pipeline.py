"""The reproduce pipeline end to end on a tiny catalog with a stand-in simulator; the run cache."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import pytest
import torch

import roadsurface.workflows.cache as pl
import roadsurface.workflows.reproduce as rp
from roadsurface._io import OutputExistsError
from roadsurface.data.catalog import Catalog
from roadsurface.evaluation.results import read_results


@dataclass
class FakeResult:
    runs: list
    failures: dict = field(default_factory=dict)


class FakeSimulator:
    """Stands in for roadsurface.simulator.simulate_catalog: synthetic runs, one failure."""

    def __init__(self, synth, fail: set[str] | None = None) -> None:
        self.synth = synth
        self.calls = 0
        self.fail = fail or set()

    def __call__(self, catalog, jobs=1, progress=True):
        self.calls += 1
        runs = [self.synth.scenario_run(s) for s in catalog if s.run_id not in self.fail]
        return FakeResult(runs, {rid: "vehicle spun out (test)" for rid in self.fail})


@pytest.fixture
def catalog_file(tmp_path, synth):
    path = tmp_path / "tiny.csv"
    synth.tiny_catalog().to_frame().to_csv(path, index=False)
    return path


def test_cache_key_depends_on_catalog_simulator_and_seed():
    cat = Catalog.thesis()
    key = pl.run_cache_key(cat, "1.0", 0)
    assert key == pl.run_cache_key(Catalog.thesis(), "1.0", 0)
    assert key != pl.run_cache_key(cat, "1.1", 0)
    assert key != pl.run_cache_key(pl.apply_seed(cat, 1), "1.0", 1)
    assert key != pl.run_cache_key(cat.filter(split="test"), "1.0", 0)
    assert key != pl.run_cache_key(cat, "1.0", 0, simulator_source="edited")
    assert len(pl.simulator_source_sha256()) == 64
    assert [s.seed for s in pl.apply_seed(cat, 5)][:2] == [s.seed + 5 for s in cat][:2]


def test_quick_catalog_is_small_and_keeps_thesis_test_runs_whole():
    q = pl.quick_catalog(Catalog.thesis())
    tests = [s for s in q if s.split == "test"]
    assert sorted((s.surface, s.queries) for s in tests) == [
        ("dry", 61), ("dry", 106), ("ice", 191), ("ice", 241), ("wet", 61), ("wet", 121)]
    assert all(s.duration_s == pytest.approx((s.queries + 8) * 0.1) for s in tests)
    trainval = [s for s in q if s.split == "trainval"]
    assert len(trainval) == 12 and {s.duration_s for s in trainval} == {8.0}  # 3 surfaces x 4 maneuvers
    wet_dlc = [s.target_speed_kmh for s in trainval if s.surface == "wet" and s.maneuver == "double_lane_change"]
    assert wet_dlc == [130.0]  # the middle of 70..200 km/h
    full = pl.quick_catalog(Catalog.thesis(), per_group=2, trainval_duration_s=None, test_per_surface=None)
    assert sum(s.queries for s in full if s.split == "test") == 2575 and len(full) == 24 + 12


def test_simulate_cached_reuses_runs_and_refuses_failed_test_runs(tmp_path, monkeypatch, synth):
    fake = FakeSimulator(synth, fail={"trainval_dry_double_lane_change_080"})
    monkeypatch.setattr(pl, "_simulator", lambda: (fake, "fake-1"))
    cat = synth.tiny_catalog()
    first = pl.simulate_cached(cat, cache_dir=tmp_path, progress=False)
    second = pl.simulate_cached(cat, cache_dir=tmp_path, progress=False)
    assert fake.calls == 1 and second.from_cache and not first.from_cache
    key = pl.run_cache_key(cat, "fake-1", 0, pl.simulator_source_sha256())
    assert first.folder == second.folder == tmp_path / "runs" / key
    assert len(second.runs) == 11 and second.failures == {"trainval_dry_double_lane_change_080": "vehicle spun out (test)"}
    pl.simulate_cached(cat, cache_dir=tmp_path, progress=False, use_cache=False)
    assert fake.calls == 2
    bad = FakeSimulator(synth, fail={"test_wet_side_drift_115"})
    monkeypatch.setattr(pl, "_simulator", lambda: (bad, "fake-2"))
    with pytest.raises(pl.PipelineError, match="test_wet_side_drift_115: vehicle spun out"):
        pl.simulate_cached(cat, cache_dir=tmp_path, progress=False)


def test_reproduce_end_to_end_with_a_stand_in_simulator(tmp_path, monkeypatch, catalog_file, synth):
    torch.set_num_threads(1)
    fake = FakeSimulator(synth, fail={"trainval_ice_double_lane_change_060"})
    monkeypatch.setattr(pl, "_simulator", lambda: (fake, "fake-1"))
    out = tmp_path / "out"
    opts = rp.ReproduceOptions(out=out, catalog=str(catalog_file), cache_dir=tmp_path / "cache", epochs=2,
                               hidden_sizes=(8,), progress=False)
    doc = rp.reproduce(opts)
    assert read_results(out / "results.json") == doc
    # the baselines are scored beside the models, so that a confound in the catalog shows
    assert set(doc["summary"]) == {*rp.MODEL_NAMES, "majority (baseline)", "speed_only (baseline)"}
    assert doc["config"]["protocol"]["test_windows_built_before_evaluation"] == 0
    for name in rp.MODEL_NAMES:
        assert (out / "models" / name / "model.json").exists()
        s = doc["summary"][name]
        files = [p for p in (out / "models" / name).rglob("*") if p.is_file() and p.name != "training_run.json"]
        assert s["storage_bytes"] == sum(p.stat().st_size for p in files) > 0
        assert s["timed_queries"] == s["queries"] == 63 and s["train_seconds"] >= 0
    assert doc["summary"]["nadaraya_watson"]["accuracy"] == 1.0
    assert doc["models"]["nadaraya_watson"]["hyperparameters"]["bandwidth"] == 0.505
    tuned = doc["models"]["nadaraya_watson_tuned"]
    assert tuned["extra"]["tuning"]["bandwidth"] == tuned["hyperparameters"]["bandwidth"]
    assert doc["failures"] == {"trainval_ice_double_lane_change_060": "vehicle spun out (test)"}
    assert doc["config"]["n_train_runs"] + doc["config"]["n_val_runs"] == 8
    assert set(doc["timings"]) >= {"simulate", "windows", "train lstm", "evaluate", "report", "total"}
    assert doc["machine"]["usable_cores"] >= 1 and doc["machine"]["cpu_model"]
    report = (out / "report.md").read_text()
    assert "spun out" in report
    # the online stage: every model run as the online estimator on the test runs, linked from the report
    assert set(doc["online"]) == set(rp.MODEL_NAMES) and "online" in doc["timings"]
    for name in rp.MODEL_NAMES:
        online = json.loads((out / "online" / name / "online.json").read_text())
        assert online["summary"] == doc["online"][name]["summary"]
        assert online["summary"]["ticks"] > 0 and (out / "online" / name / "figures" / "reliability.png").exists()
        assert f"(online/{name}/report.md)" in report
    with pytest.raises(OutputExistsError, match="results.json"):
        rp.reproduce(opts)
    assert fake.calls == 1  # refused before simulating anything


def test_reproduce_cli_with_the_real_simulator_and_models(tmp_path):
    """`roadsurface reproduce` on a 7-run catalog: real simulator, LSTM and Nadaraya-Watson."""
    from typer.testing import CliRunner

    from roadsurface.cli import app

    torch.set_num_threads(1)
    rows = ["split,surface,maneuver,target_speed_kmh,duration_s,queries"]
    rows += [f"trainval,{surf},double_lane_change,{v},2," for surf in ("ice", "wet", "dry") for v in (60, 100)]
    rows += ["test,wet,side_drift,115,,61"]  # the thesis's 115 km/h Side Drift (Wet): 61 queries
    (tmp_path / "cat.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    args = ["reproduce", "--catalog", str(tmp_path / "cat.csv"), "--out", str(out), "--cache-dir",
            str(tmp_path / "cache"), "--epochs", "1", "--jobs", "1", "--no-progress"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    doc = read_results(out / "results.json")
    (run,) = doc["runs"]
    assert run["queries"] == 61 == run["thesis"]["queries"] and run["thesis"]["appendix_figure"] == "B.7"
    assert run["models"]["lstm"]["thesis_correct"] == 40 and run["models"]["nadaraya_watson"]["thesis_correct"] == 44
    assert doc["config"]["simulator_version"] and doc["config"]["runs_from_cache"] is False
    assert (out / "figures" / "measurements_test_wet_side_drift_115.png").stat().st_size > 10_000
    assert 0.0 < run["peak_acceleration_g"] < 1.2  # a side drift on a wet road: at most about mu g
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 2 and "--force" in again.output
