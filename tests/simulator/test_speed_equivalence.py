"""The simulator's outputs are those recorded before its hot loop was compiled (issue 13, speed).

The compiled kernels (:mod:`roadsurface.simulator._kernels`) and the
per-batch constants of the time loop must leave the physics unchanged: a few
short runs (every vehicle and drive layout, closed- and open-loop maneuvers,
ABS braking, ESC, split friction, patches, grade and bank, the three friction
laws, ideal and production sensors) reproduce the channels recorded in
``data/speed_reference.npz`` to 1e-9 of each channel's largest magnitude.

After an intended change of the physics, record the file again (it is never
overwritten silently)::

    .venv/bin/python tests/simulator/test_speed_equivalence.py --record [--force]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pytest

from roadsurface._io import read_npz, write_npz
from roadsurface.data.catalog import Catalog
from roadsurface.simulator import Road
from roadsurface.simulator.batch import simulate_plans, simulate_scenarios
from roadsurface.simulator.maneuvers import ManeuverPlan, plan_maneuver
from roadsurface.simulator.road import Patch
from roadsurface.simulator.vehicles import vehicle_by_name

REFERENCE = Path(__file__).parent / "data" / "speed_reference.npz"
RTOL = 1e-9
DURATION_S = 2.0

ROWS: list[dict[str, object]] = [
    # front-wheel drive: fishhook on dry asphalt (ESC), production sensors
    {"run_id": "fwd_fishhook", "maneuver": "rollover_steer", "mu": 0.9, "target_speed_kmh": 80,
     "duration_s": DURATION_S, "sensor_model": "production"},
    # lane change through a low-friction patch, slip-speed dependent friction (burckhardt)
    {"run_id": "fwd_dlc_patch", "maneuver": "double_lane_change", "surface_type": "asphalt_wet",
     "target_speed_kmh": 60, "duration_s": DURATION_S, "patches": "5-25:0.2", "friction_law": "burckhardt",
     "sensor_model": "ideal"},
    # all-wheel drive on split friction and a grade
    {"run_id": "awd_sweep_split", "maneuver": "sine_sweep_steer", "mu": 0.5, "target_speed_kmh": 70,
     "duration_s": DURATION_S, "surface_right": "ice", "grade": "0:0;20:6", "sensor_model": "ideal",
     "vehicle": "compact_suv"},
    # rear-wheel drive on a banked road, power law, production sensors
    {"run_id": "rwd_sturn_bank", "maneuver": "s_turn_clothoids", "mu": 0.3, "target_speed_kmh": 100,
     "duration_s": DURATION_S, "bank": "0:0;30:4", "friction_law": "power", "sensor_model": "production",
     "vehicle": "rwd_sedan"},
    # electric car: fishhook on a low-friction road
    {"run_id": "bev_fishhook", "maneuver": "rollover_steer", "mu": 0.3, "target_speed_kmh": 60,
     "duration_s": DURATION_S, "sensor_model": "production", "vehicle": "heavy_bev"},
]


def _brake_plan(v: float, mu: float) -> ManeuverPlan:
    """Straight braking from ``v``: throttle off, full pedal in 0.2 s from 0.3 s (ABS)."""
    p = plan_maneuver("increasing_steer", v, mu, DURATION_S, start_s=1e6)
    t = np.arange(len(p.throttle)) * p.dt
    p.pedal_open_loop = np.ones_like(p.pedal_open_loop)
    p.throttle = np.zeros_like(p.throttle)
    p.brake = np.clip((t - 0.3) / 0.2, 0.0, 1.0)
    return p


def simulate_cases() -> dict[str, np.ndarray]:
    """Every case's channels: per run ``name`` a (samples, columns) array and ``name:columns``."""
    out: dict[str, np.ndarray] = {}
    res = simulate_scenarios(list(Catalog.from_records(ROWS, "speed")))
    assert not res.failures, res.failures
    for run in res.runs:
        numeric = run.data.select_dtypes(include=[np.number])
        out[run.meta.run_id] = numeric.to_numpy(dtype=np.float64)
        out[f"{run.meta.run_id}:columns"] = np.array(list(numeric.columns), dtype=str)
    # ABS (and regenerative blending) braking onto a patch of ice, two cars in one batch each
    for car in ("c_class_hatchback", "heavy_bev"):
        roads = [Road(0.8, (Patch(12.0, 30.0, 0.1, along="distance"),)), Road(0.5)]
        raws, fails = simulate_plans([_brake_plan(25.0, 0.1), _brake_plan(20.0, 0.5)], roads,
                                     vehicle_by_name(car), friction_law=["similarity", "burckhardt"])
        assert not fails, fails
        for k, raw in enumerate(raws):
            assert raw is not None
            names = sorted(raw.columns)
            out[f"brake_{car}_{k}"] = np.stack([raw.columns[c] for c in names], axis=1)
            out[f"brake_{car}_{k}:columns"] = np.array(names, dtype=str)
    return out


@pytest.fixture(scope="module")
def simulated() -> dict[str, np.ndarray]:
    return simulate_cases()


def test_reference_cases_exercise_the_control_systems(simulated: dict[str, np.ndarray]) -> None:
    """The cases reach the regimes where a changed kernel would show: ABS cycling and large slip angles."""
    ref = read_npz(REFERENCE, "simulator speed reference")
    assert set(ref) == set(simulated)
    brake = simulated["brake_c_class_hatchback_0"]
    cols = list(simulated["brake_c_class_hatchback_0:columns"])
    kappa = brake[:, cols.index("kappa_L1")]
    assert kappa.min() < -0.05  # the front wheel goes well into braking slip on the ice
    fish = simulated["fwd_fishhook"]
    fcols = list(simulated["fwd_fishhook:columns"])
    assert np.abs(fish[:, fcols.index("alpha_L2")]).max() > np.deg2rad(3.0)


def test_channels_equal_the_recorded_ones(simulated: dict[str, np.ndarray]) -> None:
    """Every channel of every case within 1e-9 of its largest magnitude (the physics did not change)."""
    ref = read_npz(REFERENCE, "simulator speed reference")
    for name, got in simulated.items():
        if name.endswith(":columns"):
            np.testing.assert_array_equal(got, ref[name], err_msg=name)
            continue
        want = ref[name]
        assert got.shape == want.shape, name
        scale = np.maximum(np.abs(want).max(axis=0), 1e-12)
        err = np.abs(got - want) / scale
        worst = int(np.argmax(err.max(axis=0)))
        assert err.max() <= RTOL, f"{name}: column {ref[name + ':columns'][worst]} off by {err.max():.3g} of its largest magnitude"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Record the simulator's reference outputs for this test.")
    ap.add_argument("--record", action="store_true", help=f"simulate the cases and write {REFERENCE.name}")
    ap.add_argument("--force", action="store_true", help="overwrite an existing reference")
    args = ap.parse_args(argv)
    if not args.record:
        ap.print_help()
        return 2
    write_npz(REFERENCE, simulate_cases(), force=args.force)
    print(f"wrote {REFERENCE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
