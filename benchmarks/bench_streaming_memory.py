"""Peak memory of training the LSTM on a large catalog: in-memory windows against the streaming path.

Builds a factorial sweep (maneuvers x surfaces x speeds x seeds) with the
simulator, or takes ``--runs FOLDER``, then trains the LSTM for a few epochs
in a fresh subprocess per path, each through
:func:`roadsurface.workflows.train.train` (what ``roadsurface train --model
lstm [--stream]`` runs), and reports each child's peak resident set size
(``resource.getrusage(RUSAGE_SELF).ru_maxrss`` read in the child at its
end, so one child's peak never masks the other's).

The simulated sweep is written in blocks of ``--block`` runs and a rerun
skips the runs the folder's manifest already lists, so a long simulation
can be resumed.

Examples
--------
    python benchmarks/bench_streaming_memory.py --n-runs 300 --sweep-dir /tmp/sweep300 --json out.json
    python benchmarks/bench_streaming_memory.py --runs /tmp/sweep300 --epochs 2 --memory-budget 512
"""

from __future__ import annotations

import argparse
import itertools
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

SURFACES = ("ice", "wet", "dry")
MANEUVERS = (
    "double_lane_change", "sine_sweep_steer", "s_turn_clothoids", "brake_in_turn", "increasing_steer",
    "side_drift", "rollover_steer", "straight", "increasing_speed", "accelerate_and_brake",
)
SPEEDS_KMH = (40.0, 60.0, 80.0, 100.0, 120.0)
SPEEDLESS = {"increasing_speed", "accelerate_and_brake"}


def sweep_records(n_runs: int, duration_s: float, test_share: float = 0.1) -> list[dict[str, Any]]:
    """``n_runs`` factorial catalog rows: maneuvers x surfaces x speeds, then further seeds.

    Every tenth block of (maneuver, speed, seed) goes to the test split (not
    used by training, kept so the folder is a whole protocol); the rest are
    ``trainval``.
    """
    rows: list[dict[str, Any]] = []
    test_every = max(1, round(1 / test_share)) if test_share > 0 else 0
    blocks = ((seed, speed, maneuver) for seed in itertools.count() for speed in SPEEDS_KMH for maneuver in MANEUVERS)
    for block, (seed, speed, maneuver) in enumerate(blocks):
        split = "test" if test_every and block % test_every == test_every - 1 else "trainval"
        for surface in SURFACES:
            if len(rows) == n_runs:
                return rows
            rows.append({
                "run_id": f"sw_{maneuver}_{surface}_{int(speed):03d}_s{seed}",
                "split": split,
                "surface": surface,
                "maneuver": maneuver,
                "target_speed_kmh": None if maneuver in SPEEDLESS else speed,
                "duration_s": duration_s,
                "seed": 50_000 + len(rows),
            })
    return rows


def build_sweep(folder: Path, n_runs: int, duration_s: float, jobs: int, block: int) -> dict[str, Any]:
    """Simulate the sweep into ``folder`` (resumable); wall time and sizes."""
    from roadsurface.data.catalog import Catalog
    from roadsurface.data.manifest import read_manifest
    from roadsurface.data.run_folders import write_runs
    from roadsurface.simulator import simulate_catalog

    records = sweep_records(n_runs, duration_s)
    done = {e.get("run_id") for e in read_manifest(folder)} if folder.is_dir() else set()
    todo = [r for r in records if r["run_id"] not in done]
    t0 = time.perf_counter()
    for s in range(0, len(todo), block):
        part = todo[s : s + block]
        res = simulate_catalog(Catalog.from_records(part, "sweep"), jobs=jobs, progress=False)
        if res.failures:
            print(f"{len(res.failures)} run(s) failed: {sorted(res.failures)[:3]}", file=sys.stderr)
        write_runs(res.runs, folder)
        print(f"simulated {min(s + block, len(todo))}/{len(todo)} runs ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr, flush=True)
    size = sum(p.stat().st_size for p in folder.glob("*.parquet"))
    return {"n_runs": len(records), "simulated_now": len(todo), "simulation_s": time.perf_counter() - t0,
            "disk_bytes": size}


def child(args: argparse.Namespace) -> None:
    """Train the LSTM one way, then print this process's peak RSS as JSON."""
    from rich.console import Console

    from roadsurface.workflows.train import train

    hidden = [int(h) for h in args.hidden_sizes.split(",")]
    params: dict[str, Any] = {"hidden_sizes": hidden, "epochs": args.epochs}
    if args.batch_size:
        params["batch_size"] = args.batch_size
    budget = None if not args.stream else int(args.memory_budget * 2**20)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rec = train("lstm", args.runs, Path(tmp) / "model", lstm_params=params, seed=0, progress=False,
                    console=Console(stderr=True, quiet=True), stream=args.stream, memory_budget_bytes=budget)
        seconds = time.perf_counter() - t0
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(json.dumps({
        "path": "stream" if args.stream else "in-memory",
        "peak_rss_bytes": int(peak_kib) * 1024,
        "seconds": seconds,
        "n_train_windows": rec["n_train_windows"],
        "n_val_windows": rec["n_val_windows"],
        "n_train_runs": len(rec["train_run_ids"]),
        "memory_budget_bytes": budget,
        "streamed": (rec.get("extra") or {}).get("streamed"),
    }))


def run_child(runs: Path, stream: bool, args: argparse.Namespace) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--child", "--runs", str(runs), "--epochs", str(args.epochs),
           "--hidden-sizes", args.hidden_sizes, "--memory-budget", str(args.memory_budget)]
    if args.batch_size:
        cmd += ["--batch-size", str(args.batch_size)]
    if stream:
        cmd.append("--stream")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=Path, help="An existing run folder (else a sweep is simulated).")
    ap.add_argument("--n-runs", type=int, default=300, help="Runs of the simulated sweep (default 300).")
    ap.add_argument("--sweep-dir", type=Path, help="Where to write the sweep (default: a temporary folder).")
    ap.add_argument("--duration", type=float, default=20.0, help="Seconds per simulated run (default 20).")
    ap.add_argument("--jobs", type=int, default=1, help="Simulation processes.")
    ap.add_argument("--block", type=int, default=50, help="Runs simulated and written per block.")
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--hidden-sizes", default="130,30,125,115", help="LSTM layers (default Table 5.7's).")
    ap.add_argument("--batch-size", type=int, default=0, help="0: the preset's.")
    ap.add_argument("--memory-budget", type=float, default=512.0, help="Streaming budget, MiB (default 512).")
    ap.add_argument("--only", choices=("both", "stream", "in-memory"), default="both")
    ap.add_argument("--json", type=Path, help="Write the results here.")
    ap.add_argument("--force", action="store_true", help="Replace an existing --json file.")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--stream", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.json and not args.force:
        from roadsurface._io import check_output_file

        check_output_file(args.json, force=False, option="--json")  # before hours of simulation
    if args.child:
        child(args)
        return
    doc: dict[str, Any] = {"epochs": args.epochs, "hidden_sizes": args.hidden_sizes}
    if args.runs is None:
        folder = args.sweep_dir or Path(tempfile.mkdtemp(prefix="sweep-")) / "runs"
        doc["sweep"] = build_sweep(folder, args.n_runs, args.duration, args.jobs, args.block)
        runs = folder
    else:
        runs = args.runs
    doc["runs"] = str(runs)
    results = []
    for stream in (False, True):
        if args.only == ("in-memory" if stream else "stream"):
            continue
        r = run_child(runs, stream, args)
        results.append(r)
        print(f"{r['path']:>9}: peak RSS {r['peak_rss_bytes'] / 2**20:8.0f} MiB, {r['seconds']:6.1f} s, "
              f"{r['n_train_windows']} training windows of {r['n_train_runs']} runs", flush=True)
    doc["results"] = results
    if args.json:
        from roadsurface._io import write_json

        write_json(args.json, doc, force=args.force)


if __name__ == "__main__":
    main()
