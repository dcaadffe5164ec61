"""``evaluate`` and ``benchmark`` with ``--scheduler``: scored (and fitted) as Dask tasks on a LocalCluster, the
numbers equal the one-process run's exactly; bad or unreachable schedulers are one-line errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from roadsurface import _cluster
from roadsurface.cli import app
from roadsurface.data.run_folders import write_runs
from roadsurface.evaluation.scoring import shard_runs
from roadsurface.workflows.benchmark import BenchmarkOptions, benchmark
from roadsurface.workflows.evaluate import evaluate
from roadsurface.workflows.train import train

distributed = pytest.importorskip("distributed")

TIMING_KEYS = frozenset({
    # wall times: they differ between any two runs, cluster or not
    "mean_predict_seconds", "mean_predict_seconds_batched", "timed_queries_seconds", "timings", "machine",
    "predict_ms_single", "predict_ms_batched", "train_seconds", "seconds",
    # where and how it ran (only the cluster run records them)
    "command", "cluster", "scheduler", "workers", "task_windows", "created_utc",
    # sha256 and size of predictions.npz, which holds the single-query times
    "files",
    # bytes of the model folder: model.json records the size of training_run.json, whose train_seconds digits
    # vary from one fit to the next (compared separately, within a few bytes)
    "storage_bytes",
})


@pytest.fixture
def noisy_runs(tmp_path: Path, synth: Any) -> Path:
    """The tiny catalog's 12 runs with noise large enough that the surfaces overlap (accuracy below 1)."""
    folder = tmp_path / "runs"
    write_runs([synth.scenario_run(s, noise=8.0) for s in synth.tiny_catalog(test_queries=40)], folder)
    return folder


def _without_timings(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if k not in TIMING_KEYS}
    if isinstance(doc, list):
        return [_without_timings(v) for v in doc]
    return doc


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files if not k.endswith("/query_seconds")}


def test_shards_are_whole_consecutive_runs_of_about_n_windows(synth: Any) -> None:
    runs = [synth.scenario_run(s) for s in synth.tiny_catalog(test_queries=21)]  # 21 windows each at W = 10
    groups = shard_runs(runs, 10, task_windows=40)
    assert [r for g in groups for r in g] == [r.run_id for r in runs]  # every run once, in order
    assert all(len(g) == 2 for g in groups)  # 21 + 21 >= 40 closes a shard
    assert shard_runs(runs, 10, task_windows=10**6) == [tuple(r.run_id for r in runs)]


def test_evaluate_on_the_cluster_equals_the_local_run(cluster: str, tmp_path: Path, noisy_runs: Path) -> None:
    model = tmp_path / "nw"
    train("nw", noisy_runs, model, progress=False)
    local = evaluate(model, noisy_runs, tmp_path / "local", progress=False, measurement_plots=False)
    # 20 windows per task: each of the 3 test runs (40 windows) is a task of its own, scored by 2 workers
    remote = evaluate(model, noisy_runs, tmp_path / "remote", progress=False, measurement_plots=False,
                      scheduler=cluster, task_windows=20)
    assert remote["config"]["cluster"]["tasks"] == 3 and remote["config"]["cluster"]["workers"] == 2
    acc = local["summary"]["nadaraya_watson"]["accuracy"]
    assert 0.4 < acc < 1.0  # the surfaces overlap: probabilities and labels are not trivial
    written = {p: json.loads((tmp_path / p / "results.json").read_text()) for p in ("local", "remote")}
    assert _without_timings(written["remote"]) == _without_timings(written["local"])
    a, b = _npz(tmp_path / "local" / "predictions.npz"), _npz(tmp_path / "remote" / "predictions.npz")
    assert a.keys() == b.keys() and "nadaraya_watson/proba" in a
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)  # bit for bit


def test_benchmark_on_the_cluster_equals_the_local_run(cluster: str, tmp_path: Path, noisy_runs: Path) -> None:
    def opts(out: str, scheduler: str | None) -> BenchmarkOptions:
        return BenchmarkOptions(out=tmp_path / out, catalogs=("tiny",), runs={"tiny": noisy_runs},
                                models=("nw", "logistic", "majority", "speed_only"), seeds=(0,),
                                thesis_normalisation=("nw",), latency_sample=3, n_boot=200, progress=False,
                                scheduler=scheduler, task_windows=50)

    local = benchmark(opts("local", None))
    remote = benchmark(opts("remote", cluster))
    assert remote["config"]["workers"] == 2
    names = [e["name"] for e in local["entries"]]
    assert names == ["nw", "logistic", "majority", "speed_only", "nw (eq. 5.1)"]
    assert 0.4 < {e["name"]: e for e in local["entries"]}["nw"]["accuracy"] < 1.0
    assert _without_timings(remote) == _without_timings(local)  # entries, intervals, paired difference, record
    board = {p: json.loads((tmp_path / p / "leaderboard.json").read_text()) for p in ("local", "remote")}
    assert _without_timings(board["remote"]) == _without_timings(board["local"])
    for a, b in zip(local["entries"], remote["entries"], strict=True):
        assert abs(a["storage_bytes"] - b["storage_bytes"]) <= 8
    files = {p: {f.relative_to(tmp_path / p / "models"): f for f in (tmp_path / p / "models").rglob("*")
                 if f.is_file()} for p in ("local", "remote")}
    assert files["remote"].keys() == files["local"].keys()
    assert len([f for f in files["local"] if f.name == "model.json"]) == 5
    for rel, f in files["local"].items():  # weights, normaliser, calibration, conformal: byte for byte
        if f.name not in ("model.json", "training_run.json"):  # they record the fit time
            assert files["remote"][rel].read_bytes() == f.read_bytes(), rel
    assert not list(tmp_path.glob(".remote.*"))  # no staging folder left behind


def _invoke(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


def test_cli_runs_on_the_cluster_and_refuses_bad_schedulers(
    cluster: str, tmp_path: Path, noisy_runs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    model = tmp_path / "nw"
    train("nw", noisy_runs, model, progress=False)
    ok = _invoke("evaluate", "--model", str(model), "--runs", str(noisy_runs), "--out", str(tmp_path / "ev"),
                 "--no-progress", "--no-measurement-plots", "--scheduler", cluster)
    assert ok.exit_code == 0, ok.output
    assert "1 task(s) on 2 worker(s)" in ok.output
    for cmd in (("evaluate", "--model", str(model), "--runs", str(noisy_runs)),
                ("benchmark", "--catalog", "tiny", "--runs", f"tiny={noisy_runs}", "--models", "majority")):
        bad = _invoke(*cmd, "--out", str(tmp_path / "bad"), "--scheduler", "local:0")
        assert bad.exit_code == 2 and "error: --scheduler 'local:0'" in bad.output, bad.output
        bad = _invoke(*cmd, "--out", str(tmp_path / "bad"), "--scheduler", "http//nowhere")
        assert bad.exit_code == 2 and "expected local:N" in bad.output, bad.output
    # an unreachable scheduler (waited for 1 s instead of the default 10 s, to keep the test short)
    monkeypatch.setenv(_cluster.TIMEOUT_ENV, "1")
    for cmd in (("evaluate", "--model", str(model), "--runs", str(noisy_runs)),
                ("benchmark", "--catalog", "tiny", "--runs", f"tiny={noisy_runs}", "--models", "majority")):
        gone = _invoke(*cmd, "--out", str(tmp_path / "gone"), "--scheduler", "tcp://127.0.0.1:9")
        lines = [ln for ln in gone.output.splitlines() if ln.strip()]
        assert gone.exit_code == 1 and len(lines) == 1, gone.output
        assert "no Dask scheduler answered at tcp://127.0.0.1:9" in lines[0]
    assert not (tmp_path / "bad").exists() and not (tmp_path / "gone").exists()
