"""``simulate --scheduler``: runs sharded into Dask tasks on a LocalCluster equal the one-process run, a worker
killed mid-catalog loses and doubles nothing, and bad scheduler options are one-line errors."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from roadsurface._cluster import ClusterError, connect, parse_scheduler, run_tasks
from roadsurface.cli import app
from roadsurface.data.catalog import Catalog
from roadsurface.data.run_folders import read_runs, write_runs
from roadsurface.simulator import simulate_catalog
from roadsurface.workflows.cluster_sim import shard_catalog, simulate_on_cluster

MANEUVERS = ("straight", "double_lane_change", "increasing_speed", "rollover_steer", "side_drift", "constant_speed")


def _catalog(n: int, duration_s: float = 1.5) -> Catalog:
    """``n`` short runs of different maneuvers, surfaces and speeds (production sensors, seeded per row)."""
    surfaces = ("dry", "wet", "ice")
    return Catalog.from_records([
        {"run_id": f"c{i:02d}", "surface": surfaces[i % 3], "maneuver": MANEUVERS[i % len(MANEUVERS)],
         "target_speed_kmh": 40 + 7 * i, "duration_s": duration_s + 0.1 * (i % 4), "seed": 100 + i}
        for i in range(n)], name="tiny")


def test_parse_scheduler_reads_local_and_addresses_and_names_a_bad_value() -> None:
    assert parse_scheduler("local:3").n_workers == 3
    assert parse_scheduler("tcp://10.1.2.3:8786").address == "tcp://10.1.2.3:8786"
    assert parse_scheduler("node7:8786").address == "tcp://node7:8786"
    for bad in ("local:0", "local", "http//x", "local:two", ""):
        with pytest.raises(ClusterError, match="--scheduler"):
            parse_scheduler(bad)


def test_an_unreachable_scheduler_is_one_clear_error_naming_it() -> None:
    t0 = time.perf_counter()
    with pytest.raises(ClusterError, match=r"no Dask scheduler answered at tcp://127\.0\.0\.1:9 within 1 s"):
        with connect("tcp://127.0.0.1:9", timeout_s=1.0):
            pass
    assert time.perf_counter() - t0 < 10


def test_shards_hold_one_vehicle_longest_runs_first_and_cover_every_row_once() -> None:
    rows = [{"run_id": f"r{i}", "surface": "dry", "maneuver": "straight", "target_speed_kmh": 50,
             "duration_s": 1.0 + (i % 5), "vehicle": "compact_suv" if i % 3 == 0 else ""} for i in range(20)]
    cat = list(Catalog.from_records(rows))
    shards = shard_catalog(cat, 4)
    assert sorted(sc.run_id for s in shards for sc in s) == sorted(sc.run_id for sc in cat)
    for s in shards:
        assert len(s) <= 4 and len({sc.vehicle for sc in s}) == 1
        assert [sc.duration_s for sc in s] == sorted((sc.duration_s for sc in s), reverse=True)


def test_cluster_simulation_equals_the_one_process_run(cluster: str, tmp_path: Path) -> None:
    cat = _catalog(5)
    local = simulate_catalog(cat, jobs=1, progress=False)
    write_runs(local.runs, tmp_path / "local")
    res = simulate_on_cluster(cat, str(tmp_path / "dask"), cluster, shard_runs=2, progress=False)
    assert res.n_tasks == 3 and res.n_workers == 2 and not res.failures
    assert sorted(res.files) == sorted(f"{r.run_id}.parquet" for r in local.runs)
    one, many = read_runs(tmp_path / "local"), read_runs(tmp_path / "dask")
    assert one.run_ids == many.run_ids
    for r1 in one:
        r2 = many.get(r1.run_id)
        assert r1.data.equals(r2.data) and r1.meta == r2.meta
    manifests = [json.loads((tmp_path / d / "manifest.json").read_text())["runs"] for d in ("local", "dask")]
    assert [e["sha256"] for e in manifests[0]] == [e["sha256"] for e in manifests[1]]


def test_a_worker_killed_mid_catalog_loses_and_doubles_nothing(cluster: str, tmp_path: Path) -> None:
    """Eight one-run tasks on two workers; once the first run file is on disk one worker process is killed
    (SIGKILL, mid-task). Its task is rescheduled; every run is listed once and equals the one-process run."""
    cat = _catalog(8, duration_s=2.5)
    out = tmp_path / "dask"
    with connect(cluster) as client:
        pids = client.run(os.getpid)
    outcome: dict[str, object] = {}

    def go() -> None:
        try:
            outcome["result"] = simulate_on_cluster(cat, str(out), cluster, shard_runs=1, progress=False)
        except BaseException as exc:  # noqa: BLE001 - reported below
            outcome["error"] = exc

    worker = threading.Thread(target=go)
    worker.start()
    deadline = time.monotonic() + 120
    while not list(out.glob("*.parquet")) and time.monotonic() < deadline:
        time.sleep(0.02)
    victim = sorted(pids.values())[0]
    os.kill(victim, signal.SIGKILL)
    worker.join(timeout=300)
    assert "error" not in outcome, outcome.get("error")
    res = outcome["result"]
    with connect(cluster) as client:
        assert victim not in client.run(os.getpid).values()  # the killed worker was replaced
    listed = json.loads((out / "manifest.json").read_text())["runs"]
    assert sorted(e["run_id"] for e in listed) == [sc.run_id for sc in cat]  # each run once
    assert sorted(p.name for p in out.glob("*.parquet")) == sorted(e["file"] for e in listed)
    assert sorted(res.files) == sorted(e["file"] for e in listed)  # type: ignore[attr-defined]
    local = {r.run_id: r for r in simulate_catalog(cat, jobs=1, progress=False).runs}
    for r in read_runs(out):
        assert r.data.equals(local[r.run_id].data)


def test_a_task_that_keeps_failing_is_named(cluster: str) -> None:
    with connect(cluster) as client, pytest.raises(ClusterError, match=r"shard-7: failed on the cluster: "
                                                                       r"ValueError: math domain error"):
        run_tasks(client, math.sqrt, [-1.0], keys=["shard-7"], retries=1)


def _invoke(*args: str) -> object:
    return CliRunner().invoke(app, list(args), env={"COLUMNS": "40", "NO_COLOR": "1",
                                                    "ROADSURFACE_SCHEDULER_TIMEOUT": "1"})


def test_cli_simulates_on_the_cluster_and_refuses_bad_schedulers(cluster: str, tmp_path: Path) -> None:
    cat_file = tmp_path / "tiny.csv"
    cat_file.write_text(_catalog(3, duration_s=1.0).to_frame().to_csv(index=False))
    out = tmp_path / "runs"
    res = _invoke("simulate", "--catalog", str(cat_file), "--out", str(out), "--scheduler", cluster,
                  "--shard-runs", "2")
    assert res.exit_code == 0, res.output  # type: ignore[attr-defined]
    assert "wrote 3 run(s)" in res.output and "2 task(s)" in res.output  # type: ignore[attr-defined]
    assert len(read_runs(out)) == 3
    bad = _invoke("simulate", "--catalog", str(cat_file), "--out", str(tmp_path / "b"), "--scheduler", "local:0")
    assert bad.exit_code == 2 and "error: --scheduler 'local:0'" in bad.output  # type: ignore[attr-defined]
    gone = _invoke("simulate", "--catalog", str(cat_file), "--out", str(tmp_path / "c"),
                   "--scheduler", "tcp://127.0.0.1:9")
    assert gone.exit_code == 1  # type: ignore[attr-defined]
    lines = [ln for ln in gone.output.splitlines() if ln.strip()]  # type: ignore[attr-defined]
    assert len(lines) == 1 and "no Dask scheduler answered at tcp://127.0.0.1:9" in lines[0]
    assert not (tmp_path / "c").exists()  # nothing was written


def test_cli_writes_runs_to_an_fsspec_url(tmp_path: Path) -> None:
    """``simulate --out memory://...`` (here in this process, without a cluster) writes the runs and the manifest
    through fsspec; reading the URL back gives the runs of a local write."""
    cat_file = tmp_path / "tiny.csv"
    cat_file.write_text(_catalog(2, duration_s=1.0).to_frame().to_csv(index=False))
    url = "memory://simulate-cli-test/runs"
    res = _invoke("simulate", "--catalog", str(cat_file), "--out", url)
    assert res.exit_code == 0, res.output  # type: ignore[attr-defined]
    assert f"wrote 2 run(s) to {url}" in " ".join(res.output.split())  # type: ignore[attr-defined]
    remote = read_runs(url)
    assert remote.run_ids == ["c00", "c01"]
    local = {r.run_id: r for r in simulate_catalog(_catalog(2, duration_s=1.0), progress=False).runs}
    for r in remote:
        assert r.data.equals(local[r.run_id].data)
    again = _invoke("simulate", "--catalog", str(cat_file), "--out", url)
    assert again.exit_code == 2 and "pass --force" in again.output  # type: ignore[attr-defined]
