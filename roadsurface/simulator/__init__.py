"""Simulator: an open vehicle-dynamics simulator that replaces CarSim for the thesis's data.

Owns the vehicle model (parameters in a JSON file, body with roll and pitch
load transfer, four wheel spins, MF 5.2 tyres with transient slip, steering
with steering-wheel torque, engine, automatic gearbox, open differential,
brakes with ABS and traction control), the closed-loop driver, the ten
maneuvers of Appendix A, roads with constant or patchy friction, sampling to
10 Hz and batch simulation of scenario catalogs into project runs (the 15
channels of Table 5.1 plus ground truth).

Public API
----------
SIMULATOR_VERSION
    Version of the physics; use it in cache keys.
simulate_catalog(catalog, jobs=1, progress=True, noise=None) -> SimulationResult
simulate_scenario(scenario, vehicle=None, noise=None, road=None) -> Run
simulate_scenarios(scenarios, ...) -> SimulationResult
simulate_plans(plans, roads, vehicle=None, tyre=None, ...)
    The core loop, for custom driver programs.
plan_maneuver(maneuver, target_speed_m_s, mu, duration_s=None, **options)
VehicleParams, default_vehicle(), load_vehicle(path)
Road, Patch, SensorNoise
"""

from .batch import (
    SIMULATOR_VERSION,
    SimulationResult,
    simulate_catalog,
    simulate_plans,
    simulate_scenario,
    simulate_scenarios,
    to_run,
)
from .maneuvers import MANEUVER_OPTIONS, ManeuverPlan, default_duration, plan_maneuver
from .noise import SensorNoise
from .road import Patch, Road
from .vehicle import VehicleFileError, VehicleParams, default_vehicle, load_vehicle

__all__ = [
    "MANEUVER_OPTIONS", "SIMULATOR_VERSION", "ManeuverPlan", "Patch", "Road", "SensorNoise",
    "SimulationResult", "VehicleFileError", "VehicleParams", "default_duration", "default_vehicle",
    "load_vehicle", "plan_maneuver", "simulate_catalog", "simulate_plans", "simulate_scenario",
    "simulate_scenarios", "to_run",
]
