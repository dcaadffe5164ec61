"""Benchmark of the vehicle simulator: the full thesis catalog, throughput, profile, physics figures.

Run::

    .venv/bin/python benchmarks/bench_simulator.py [--jobs 2] [--skip-catalog] [--out DIR]

Prints

1. the baseline: one run simulated alone (simulated seconds per wall second
   and per CPU second), measured in this process;
2. the full thesis catalog (146 runs): wall and CPU time, simulated seconds per
   wall second, ratio to the baseline, failures, and that every channel of
   every run is finite;
3. where the time goes: a cProfile of a 3 s batch of all 146 scenarios;
4. the acceptance figures of issue 3 (yaw-rate gain error, lateral and
   braking limits, free rolling, double-lane-change path error, sine-sweep
   peaks), the numbers the tests assert on.

Timings are ratios against the baseline measured here, so they compare across
machines; the absolute numbers depend on the machine's load.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "simulator"))

from roadsurface.data.catalog import Catalog  # noqa: E402
from roadsurface.simulator import Road, plan_maneuver, simulate_catalog  # noqa: E402
from roadsurface.simulator.batch import scenario_plan, simulate_plans  # noqa: E402


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def baseline() -> float:
    """Simulated seconds per CPU second of one 10 s run alone."""
    plan = plan_maneuver("double_lane_change", 80 / 3.6, 0.9, 10.0)
    w0, c0 = _clock()
    simulate_plans([plan], [Road(0.9)])
    w1, c1 = _clock()
    print(f"baseline: one 10 s run: {w1 - w0:.1f} s wall, {c1 - c0:.1f} s CPU -> "
          f"{10.0 / (w1 - w0):.1f} sim-s per wall-s, {10.0 / (c1 - c0):.1f} sim-s per CPU-s")
    return 10.0 / (c1 - c0)


def full_catalog(jobs: int, base: float, out: Path | None) -> None:
    cat = Catalog.thesis()
    w0, c0 = _clock()
    res = simulate_catalog(cat, jobs=jobs, progress=True)
    w1, c1 = _clock()
    finite = all(np.isfinite(r.channels()).all() for r in res.runs)
    cpu = c1 - c0 if jobs == 1 else float("nan")
    print(f"thesis catalog: {len(res.runs)}/{len(cat)} runs, {len(res.failures)} failed, all channels finite: {finite}")
    print(f"  {res.simulated_time_s:.0f} s simulated in {w1 - w0:.1f} s wall "
          f"({f'CPU {cpu:.1f} s' if jobs == 1 else f'{jobs} processes'}), "
          f"{res.simulated_time_s / (w1 - w0):.1f} sim-s per wall-s "
          f"= {res.simulated_time_s / (w1 - w0) / base:.1f} x the single-run baseline")
    for k, v in res.failures.items():
        print("  FAILED", k, v)
    by_id = {r.run_id: r for r in res.runs}
    ab = by_id.get("test_ice_accelerate_and_brake_na")
    if ab is not None:
        print(f"  test_ice_accelerate_and_brake_na: final speed {ab.data['Vx_SM'].iloc[-1]:.3f} km/h")
    inc = by_id.get("test_dry_increasing_speed_na")
    if inc is not None:
        print(f"  test_dry_increasing_speed_na: max throttle {inc.data['throttle'].max():.3f}")
    vx = np.concatenate([r.data["Vx_SM"].to_numpy() for r in res.runs])
    print(f"  Vx_SM over all runs: [{vx.min():.1f}, {vx.max():.1f}] km/h (negative: spun cars sliding backwards)")
    if out is not None:
        from roadsurface.data.run_folders import write_runs

        write_runs(res.runs, out, force=True)
        print(f"  written to {out}")


def profile() -> None:
    cat = Catalog.thesis()
    plans = [scenario_plan(s) for s in cat]
    roads = [Road(s.mu) for s in cat]
    prof = cProfile.Profile()
    prof.enable()
    simulate_plans(plans, roads, n_samples=[31] * len(plans))
    prof.disable()
    s = io.StringIO()
    pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(14)
    print("profile of 146 runs x 3 s (3100 steps), by own time:")
    print("\n".join(line for line in s.getvalue().splitlines() if line.strip())[:4000])


def physics() -> None:
    from simulator_lab import dry_lab_cases, run_lab, straight_brake

    from roadsurface.simulator.dynamics import yaw_rate_gain
    from roadsurface.simulator.tyre import default_tyre, effective_rolling_radius
    from roadsurface.simulator.vehicle import G, default_vehicle

    v, t = default_vehicle(), default_tyre()
    lab = run_lab(dry_lab_cases())
    noabs = run_lab({f"b{mu}": (straight_brake(25.0, 4.0, mu=mu), Road(mu)) for mu in (0.1, 0.5, 0.9)},
                    vehicle=v.replace(brakes={"abs_enabled": False}))

    def tail(x: np.ndarray) -> float:
        return float(np.mean(x[-10:]))

    print("acceptance figures:")
    for name in ("corner_15", "corner_25"):
        r = lab[name]
        delta = 0.5 * (tail(r["delta_L1"]) + tail(r["delta_R1"]))
        gain = tail(r["AVz"]) / delta
        exp = yaw_rate_gain(v, t, tail(r["Vx_SM"]))
        print(f"  {name}: ay {abs(tail(r['Ay_SM'])) / G:.3f} g, yaw gain {gain:.3f} vs single-track {exp:.3f} "
              f"({100 * (gain / exp - 1):+.1f} %)")
    for mu in (0.1, 0.5, 0.9):
        ay = np.convolve(np.abs(lab[f"limit_{mu}"]["Ay_SM"]), np.ones(10) / 10, mode="valid").max()
        on = -lab[f"brake_abs_{mu}"]["Ax_SM"]
        off = -noabs[f"b{mu}"]["Ax_SM"]
        def tyre_decel(run: dict) -> float:  # tyres' braking force / mass, without drag and rolling resistance
            return float((-sum(run[f"Fx_{w}"] for w in ("L1", "R1", "L2", "R2"))).max() / v.body.mass_kg)

        on_t, off_t = tyre_decel(lab[f"brake_abs_{mu}"]), tyre_decel(noabs[f"b{mu}"])
        print(f"  mu {mu}: max steady ay {ay / (mu * G):.3f} mu g; peak braking decel (Ax_SM, with drag and "
              f"rolling resistance) ABS on {on.max() / (mu * G):.3f}, ABS off {off.max() / (mu * G):.3f} mu g; "
              f"from the tyres alone ABS on {on_t / (mu * G):.3f}, ABS off {off_t / (mu * G):.3f} mu g")
    r = lab["free_rolling"]
    errs = [abs(tail(r[f"AVy_{w}"]) * float(effective_rolling_radius(t, tail(r[f"Fz_{w}"]))) / tail(r["Vx_SM"]) - 1)
            for w in ("L1", "R1", "L2", "R2")]
    print(f"  free rolling: max |omega r_e / v - 1| = {100 * max(errs):.3f} %")
    c = lab["coast"]
    ke = 0.5 * v.body.mass_kg * (c["Vx_SM"] ** 2 + c["Vy_SM"] ** 2)
    print(f"  coasting: max KE increase between samples {np.diff(ke).max():.3g} J; KE {ke[0]:.0f} -> {ke[-1]:.0f} J")
    path = lab.plans["dlc_80"].path
    assert path is not None
    print(f"  DLC 80 km/h dry: max path error {np.abs(path.lateral_offset(lab['dlc_80']['x'], lab['dlc_80']['y'])).max():.3f} m")
    print(f"  accelerate and brake: final speed {lab['acc_brake']['Vx_SM'][-1]:.4f} m/s")
    print(f"  increasing speed: max throttle {lab['inc_speed']['throttle'].max():.3f}")
    print(f"  sine sweep 100 km/h: peak |Ay| ice {np.abs(lab['sweep_0.1']['Ay_SM']).max() / G:.3f} g, "
          f"dry {np.abs(lab['sweep_0.9']['Ay_SM']).max() / G:.3f} g")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--skip-catalog", action="store_true")
    ap.add_argument("--out", type=Path, default=None, help="also write the 146 runs here")
    args = ap.parse_args()
    base = baseline()
    if not args.skip_catalog:
        full_catalog(args.jobs, base, args.out)
    profile()
    physics()


if __name__ == "__main__":
    main()
