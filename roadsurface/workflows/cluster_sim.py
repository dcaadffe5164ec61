"""Simulate a catalog on a Dask cluster (``roadsurface simulate --scheduler``).

The catalog is cut into shards by run id (:func:`shard_catalog`): the rows of
one vehicle, longest first, in groups of at most ``shard_runs`` cut where they
cost least, so a shard is one vectorised batch of runs of similar length. Each shard is one task
(:func:`simulate_shard`): a worker simulates it with
:func:`~roadsurface.simulator.batch.simulate_scenarios`, exactly as one process
would (every run's seed comes from its catalog row, and a run's output does
not depend on the other runs of its batch), writes its runs into the output
folder or URL, each file atomically, and returns their manifest entries. Only
then does the client list them in the folder's manifest
(:func:`~roadsurface.data.run_folders.finish_runs_write`), once, after every
shard is done. So:

* a worker lost mid-task costs that task only; the scheduler sends it to
  another worker, which writes the same files again (identical bytes);
* a run is listed once, whatever the retries; a run file whose task never
  finished is a leftover that the manifest does not list (ignored on reading,
  replaced by the next write);
* a crash of the client before the end leaves the folder's earlier manifest.

Example
-------
>>> from roadsurface.data.catalog import Catalog
>>> from roadsurface.workflows.cluster_sim import shard_catalog
>>> cat = Catalog.from_records([{"run_id": f"r{i}", "surface": "dry", "maneuver": "straight",
...                              "target_speed_kmh": 50, "duration_s": 1.0 + i} for i in range(5)])
>>> [[sc.run_id for sc in shard] for shard in shard_catalog(list(cat), 2)]
[['r4', 'r3'], ['r2', 'r1'], ['r0']]
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .._cluster import SchedulerSpec, connect, n_workers, parse_scheduler, run_tasks
from ..data.catalog import Catalog, Scenario
from ..data.run_folders import begin_runs_write, finish_runs_write, write_run_files
from ..simulator.batch import _ProgressBar, check_scenarios, scenario_plan, simulate_scenarios
from ..simulator.noise import SensorNoise
from ..simulator.scheduling import batch_cost, makespan, min_cost_batches
from ..simulator.vehicle import VehicleParams

DEFAULT_SHARD_RUNS = 64
"""Runs per task. A step of the vectorised simulator costs about 0.37 ms + 0.0036 ms per run of the batch
on this machine (2026-12-23, n copies of a 5 s lane change), so 64 runs give 2.8x the throughput of 16;
a lost task still costs one batch only, and 10,000 runs still make 157 tasks to balance over the workers."""


@dataclass(frozen=True)
class ShardTask:
    """One task: the rows of a shard, where to write them, and the simulator's options."""

    scenarios: tuple[Scenario, ...]
    out: str
    vehicle: VehicleParams | None = None
    noise: SensorNoise | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ShardResult:
    """What a task sends back: manifest entries of the runs it wrote, failures, times."""

    entries: list[dict[str, Any]]
    failures: dict[str, str]
    simulated_time_s: float
    wall_time_s: float


@dataclass(frozen=True)
class ClusterSimulation:
    """The outcome of :func:`simulate_on_cluster`."""

    files: list[str]
    failures: dict[str, str]
    simulated_time_s: float
    wall_time_s: float
    n_tasks: int
    n_workers: int

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")


def _duration(sc: Scenario) -> float:
    return float(sc.duration_s) if sc.duration_s is not None else scenario_plan(sc).duration_s


def shard_catalog(scenarios: Sequence[Scenario], shard_runs: int = DEFAULT_SHARD_RUNS,
                  workers: int = 1) -> list[list[Scenario]]:
    """Cut rows into shards of at most ``shard_runs``: one vehicle per shard, longest runs first.

    Each vehicle's rows, sorted longest first, are cut where the batches cost least in total
    (:func:`~roadsurface.simulator.scheduling.min_cost_batches`). With several ``workers`` the cap is
    lowered (to no less than half of ``shard_runs``) where that shortens the estimated wall time of
    the tasks on the workers (:func:`~roadsurface.simulator.scheduling.makespan`): 17 equal tasks on 2
    workers leave one idle for a task's time, 20 slightly smaller ones do not. Deterministic (ties
    keep catalog order), so the same catalog and worker count give the same tasks. The shards come
    costliest first, the order in which they are submitted.
    """
    if shard_runs < 1:
        raise ValueError(f"shard_runs must be >= 1, got {shard_runs}")
    by_vehicle: dict[str, list[tuple[float, int, Scenario]]] = {}
    for i, sc in enumerate(scenarios):
        by_vehicle.setdefault(sc.vehicle, []).append((-_duration(sc), i, sc))
    groups = [sorted(rows, key=lambda r: (r[0], r[1])) for rows in by_vehicle.values()]
    durations = [[-r[0] for r in g] for g in groups]

    def cuts(cap: int) -> list[list[tuple[int, int]]]:
        return [min_cost_batches(d, max_runs=cap) for d in durations]

    def span(cap: int) -> float:
        return makespan([batch_cost(d[a], b - a) for d, cut in zip(durations, cuts(cap), strict=True)
                         for a, b in cut], workers)

    cap = shard_runs
    if workers > 1 and scenarios:
        cap = min(range(shard_runs, max(1, shard_runs // 2) - 1, -1), key=lambda c: (span(c), -c))
    shards = [(batch_cost(d[a], b - a), [r[2] for r in g[a:b]])
              for g, d, cut in zip(groups, durations, cuts(cap), strict=True) for a, b in cut]
    return [shard for _, shard in sorted(shards, key=lambda cs: -cs[0])]  # the costliest first, as LPT wants


def simulate_shard(task: ShardTask) -> ShardResult:
    """Simulate one shard and write its runs into ``task.out`` (the Dask task; idempotent)."""
    t0 = time.perf_counter()
    res = simulate_scenarios(list(task.scenarios), vehicle=task.vehicle, noise=task.noise, **task.options)
    entries = write_run_files(res.runs, task.out)
    return ShardResult(entries, dict(res.failures), res.simulated_time_s, time.perf_counter() - t0)


def simulate_on_cluster(
    catalog: Catalog,
    out: str,
    scheduler: str | SchedulerSpec,
    *,
    shard_runs: int = DEFAULT_SHARD_RUNS,
    force: bool = False,
    progress: bool = True,
    noise: SensorNoise | None = None,
    vehicle: VehicleParams | None = None,
    friction_law: str = "",
    stiffness_scatter: float = 0.0,
    sensor_model: str = "",
    memory_limit: str | None = None,
) -> ClusterSimulation:
    """Simulate every row of ``catalog`` on a Dask cluster and write the runs into ``out``.

    Parameters
    ----------
    catalog : Catalog
        The rows.
    out : str
        Run folder: a path every worker can reach, or an fsspec URL (``s3://...``).
    scheduler : str or SchedulerSpec
        ``local:N`` or a scheduler address (:func:`~roadsurface._cluster.parse_scheduler`).
    shard_runs : int
        Runs per task (:data:`DEFAULT_SHARD_RUNS`).
    force : bool
        Replace runs the folder already lists.
    progress : bool
        A Rich bar over the tasks.
    noise, vehicle, friction_law, stiffness_scatter, sensor_model
        As :func:`~roadsurface.simulator.batch.simulate_catalog`.
    memory_limit : str, optional
        Memory limit of each worker of a local cluster.

    Returns
    -------
    ClusterSimulation
        The names of the files written (listed in the manifest), failures per run id, times.

    Raises
    ------
    ClusterError
        The scheduler cannot be reached, or a task failed for good; the
        manifest then lists none of this call's runs.
    CatalogError, OutputExistsError
        Before anything is sent to the cluster.
    """
    t0 = time.perf_counter()
    spec = parse_scheduler(scheduler) if isinstance(scheduler, str) else scheduler
    scenarios = list(catalog)
    check_scenarios(scenarios, default_law=friction_law)
    options: dict[str, Any] = {"friction_law": friction_law, "stiffness_scatter": stiffness_scatter,
                               "sensor_model": sensor_model}
    with connect(spec, memory_limit=memory_limit) as client:  # an unreachable scheduler: nothing written
        workers = n_workers(client)
        shards = shard_catalog(scenarios, shard_runs, workers)
        tasks = [ShardTask(tuple(s), str(out), vehicle, noise, options) for s in shards]
        keys = [f"simulate-{s[0].run_id}" for s in shards]
        handle = begin_runs_write(out, [sc.run_id for sc in scenarios], force)
        if progress:
            with _ProgressBar() as prog:
                bar = prog.add_task(f"simulating {len(scenarios)} runs in {len(tasks)} tasks on {spec.text}",
                                    total=len(tasks))
                results = run_tasks(client, simulate_shard, tasks, keys=keys,
                                    progress=lambda done, total: prog.update(bar, completed=done))
        else:
            results = run_tasks(client, simulate_shard, tasks, keys=keys)
    entries = [e for r in results for e in r.entries]
    files = [str(f).replace("\\", "/").rsplit("/", 1)[-1] for f in finish_runs_write(handle, entries)]
    failures = {k: v for r in results for k, v in r.failures.items()}
    sim_t = sum(r.simulated_time_s for r in results)
    return ClusterSimulation(files, failures, sim_t, time.perf_counter() - t0, len(tasks), workers)
