"""A factorial sweep simulated on local Dask clusters of 1 and 2 workers, in the same process.

Run::

    .venv/bin/python benchmarks/bench_cluster_sweep.py [--runs 1000] [--workers 1,2] [--duration 10]
        [--out DIR] [--json FILE]

Builds a sweep of ``--runs`` runs (4 vehicles x 5 surfaces x 5 maneuvers x speeds x seeds, every run
``--duration`` simulated seconds, production sensors: ``roadsurface.data.sweep.sweep_catalog``),
simulates it with ``roadsurface.workflows.cluster_sim.simulate_on_cluster`` once per worker count
(``local:N``, one thread per worker), each into its own folder, and prints per run: wall time, runs
per second, simulated seconds per second, the disk size of the run folder, and the speed-up of each
worker count over the first. The runs of the two simulations are compared file by file (their
SHA-256s must be equal). The issue's goal: at least 1.8x from 1 to 2 workers on this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

VEHICLES = ("c_class_hatchback", "compact_suv", "rwd_sedan", "heavy_bev")
SURFACES = ("asphalt_dry", "asphalt_wet", "cobblestone_wet", "snow", "ice")
MANEUVERS = ("double_lane_change", "s_turn_clothoids", "brake_in_turn", "gentle_curves", "random_inputs")
SPEEDS = (40.0, 60.0, 80.0, 100.0)


def build(n_runs: int, duration_s: float):  # type: ignore[no-untyped-def]
    """The first sweep of the factors above with at least ``n_runs`` rows, cut to ``n_runs`` rows."""
    from roadsurface.data.catalog import Catalog
    from roadsurface.data.sweep import sweep_catalog
    from roadsurface.simulator.vehicles import available_vehicles

    per_seed = len(VEHICLES) * len(SURFACES) * len(MANEUVERS) * len(SPEEDS)
    seeds = max(1, -(-n_runs // per_seed))
    cat = sweep_catalog(VEHICLES, list(SURFACES), MANEUVERS, SPEEDS, seeds, durations=duration_s,
                        sensor_models=("production",), known_vehicles=available_vehicles())
    rows = list(cat)[:n_runs]
    return Catalog(rows, f"sweep{n_runs}")


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.iterdir() if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", default="1,2", help="Comma-separated worker counts, e.g. 1,2")
    ap.add_argument("--duration", type=float, default=10.0, help="Simulated seconds per run")
    ap.add_argument("--shard-runs", type=int, default=64)
    ap.add_argument("--out", type=Path, default=None, help="Keep the run folders here (default: a temp dir)")
    ap.add_argument("--json", type=Path, default=None, help="Also write the figures as JSON here")
    args = ap.parse_args()

    from roadsurface.workflows.cluster_sim import simulate_on_cluster

    cat = build(args.runs, args.duration)
    counts = [int(w) for w in args.workers.split(",")]
    root = args.out or Path(tempfile.mkdtemp(prefix="bench-cluster-"))
    root.mkdir(parents=True, exist_ok=True)
    print(f"sweep: {len(cat)} runs x {args.duration:g} s, shards of {args.shard_runs}; folders in {root}",
          flush=True)
    rows = []
    checks: dict[int, dict[str, str]] = {}
    try:
        for w in counts:
            out = root / f"local{w}"
            if out.exists():
                shutil.rmtree(out)
            t0 = time.perf_counter()
            res = simulate_on_cluster(cat, str(out), f"local:{w}", shard_runs=args.shard_runs, progress=True)
            wall = time.perf_counter() - t0
            manifest = json.loads((out / "manifest.json").read_text())["runs"]
            checks[w] = {e["file"]: e["sha256"] for e in manifest}
            size = folder_bytes(out)
            rows.append({"workers": w, "wall_s": wall, "runs": len(res.files), "failures": len(res.failures),
                         "runs_per_s": len(res.files) / wall, "sim_s_per_s": res.simulated_time_s / wall,
                         "simulated_s": res.simulated_time_s, "tasks": res.n_tasks, "disk_bytes": size})
            print(json.dumps(rows[-1]), flush=True)
    finally:
        if args.out is None:
            shutil.rmtree(root, ignore_errors=True)
    base = rows[0]["wall_s"]
    print(f"\n{'workers':>7} {'wall s':>8} {'runs/s':>7} {'sim-s/s':>8} {'disk MB':>8} {'speed-up':>8}")
    for r in rows:
        r["speedup"] = base / r["wall_s"]
        print(f"{r['workers']:>7} {r['wall_s']:>8.1f} {r['runs_per_s']:>7.2f} {r['sim_s_per_s']:>8.1f} "
              f"{r['disk_bytes'] / 1e6:>8.1f} {r['speedup']:>7.2f}x")
    same = len({json.dumps(c, sort_keys=True) for c in checks.values()}) == 1
    print(f"identical run files across worker counts: {same}")
    if args.json is not None:
        args.json.write_text(json.dumps({"runs": len(cat), "duration_s": args.duration, "rows": rows,
                                         "identical": same}, indent=2) + "\n")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
