"""Batch simulation: many runs stepped together, vectorised over runs, written as project runs.

All runs of a batch share one time loop (1 ms fixed step, semi-implicit
Euler, see :mod:`.dynamics`); every state is an array over runs, so NumPy
does the work of all runs at once. A run that goes unstable (a non-finite
state, or speeds no car reaches) is frozen, reported by id with its state in
:attr:`SimulationResult.failures` and left out; the others go on. ``jobs > 1``
splits the runs over worker processes.

The driver acts every ``driver.update_period_s`` (10 ms); its open-loop
programs are interpolated linearly between its samples at every step. When
the car's sideslip exceeds 25 deg or it rolls backwards (a spin), a driver who
controls the speed lifts off and brakes fully (the ABS keeps the wheels
turning) until the sideslip is below 10 deg and the car moves forward again;
open-loop pedal programs are left alone.
Outputs are filtered and decimated to 10 Hz by :mod:`.sampling`.

Friction comes from each run's :class:`~.road.Road` at every wheel's contact
point (its global position and its distance travelled, see :mod:`.road`),
for all runs at once (:class:`~.road.RoadBatch`), every driver update. The
distance travelled is the odometer of the centre of gravity, the integral of
``sqrt(vx^2 + vy^2)``, written to each run as the ground-truth column
``distance`` (m). A catalog row's ``patches`` lie along that distance.
"""

from __future__ import annotations

import math
import os
import time as _time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from ..data.catalog import Catalog, Scenario, format_patches
from ..data.channels import CHANNEL_NAMES, KMH_TO_M_S, from_si
from ..data.run_metadata import RunMetadata
from ..data.runs import Run
from ..data.surfaces import MuToSurface
from . import powertrain as ptr
from ._fast import clip
from .driver import (
    SpeedController,
    first_order,
    loss_of_control,
    nearest_path_index,
    path_errors,
    preview_curvature_command,
    rate_limit,
    speed_control,
    steer_for_curvature,
)
from .dynamics import (
    WHEELS,
    Model,
    StepOutput,
    VehicleState,
    linear_single_track,
    steady_state,
    step,
)
from .maneuvers import PATH_STEP_M, ManeuverPlan, plan_maneuver
from .noise import SensorNoise
from .road import Patch, Road, RoadBatch
from .sampling import TriangleDecimator
from .tyre import (
    TyreParams,
    default_tyre,
    friction_scale,
    read_tir,
    rolling_resistance_moment,
    slip_stiffness_scale,
)
from .vehicle import VehicleParams, default_vehicle

FloatArray = npt.NDArray[np.float64]

SIMULATOR_VERSION = "1.2.0"
"""Version of the simulator's physics and maneuvers; part of every cache key."""

DT = 0.001  # s, integration step
SAMPLE_PERIOD_S = 0.1  # s, output period
MAX_SPEED_M_S = 150.0  # beyond this a run is declared unstable
MAX_WHEEL_SPEED = 1500.0  # rad/s

# Columns of the 1 kHz quantities that are filtered (names of the output columns).
_FILTERED: tuple[str, ...] = (
    *(f"AVy_{w}" for w in WHEELS), "AVz", "Ax_SM", "Ay_SM", *(f"My_WC_{w}" for w in WHEELS),
    "My_SW", "Steer_SW", "Vx_SM", "Vy_SM",
    "x", "y", "heading", "throttle", "brake", "roll", "pitch", "engine_speed",
    *(f"{q}_{w}" for q in ("kappa", "alpha", "Fx", "Fy", "Fz", "Mz") for w in WHEELS),
    "delta_L1", "delta_R1",
)
_COL = {name: i for i, name in enumerate(_FILTERED)}
_INSTANT: tuple[str, ...] = ("mu", "gear", *(f"mu_{w}" for w in WHEELS), "distance")


@dataclass
class SimulationResult:
    """Runs that completed and the ones that failed (run id -> message with the state)."""

    runs: list[Run]
    failures: dict[str, str] = field(default_factory=dict)
    wall_time_s: float = 0.0
    simulated_time_s: float = 0.0

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


@dataclass
class RawRun:
    """One simulated run before conversion: 10 Hz SI arrays by column name."""

    columns: dict[str, FloatArray]
    n_samples: int


def load_tyre(vehicle: VehicleParams) -> TyreParams:
    """The vehicle's tyre: the shipped default or its ``.tir`` file."""
    return default_tyre() if vehicle.tyre == "default" else read_tir(vehicle.tyre)


def _stack_paths(plans: Sequence[ManeuverPlan]) -> tuple[FloatArray, ...]:
    m = max((len(p.path.x) for p in plans if p.path is not None), default=2)
    out = [np.zeros((len(plans), m)) for _ in range(4)]
    for i, p in enumerate(plans):
        if p.path is None:
            out[0][i] = np.arange(m) * PATH_STEP_M
            continue
        k = len(p.path.x)
        for arr, src in zip(out, (p.path.x, p.path.y, p.path.heading, p.path.curvature), strict=True):
            arr[i, :k] = src
            arr[i, k:] = src[-1]
        # continue straight past the end
        extra = np.arange(1, m - k + 1) * PATH_STEP_M
        out[0][i, k:] = p.path.x[-1] + extra * math.cos(p.path.heading[-1])
        out[1][i, k:] = p.path.y[-1] + extra * math.sin(p.path.heading[-1])
        out[3][i, k:] = 0.0
    return tuple(out)


def _stack_programs(plans: Sequence[ManeuverPlan], attr: str, length: int) -> FloatArray:
    out = np.zeros((len(plans), length))
    for i, p in enumerate(plans):
        a = np.asarray(getattr(p, attr), dtype=np.float64)
        k = min(len(a), length)
        out[i, :k] = a[:k]
        out[i, k:] = a[k - 1]
    return out


def _cruise_throttle(model: Model, state: VehicleState) -> FloatArray:
    """Throttle that holds each car's current speed on a straight (for the controller's start)."""
    v = model.vehicle
    f_res = _resistance(model, state.vx)
    w_c = 0.5 * (state.omega[:, 0] + state.omega[:, 1])
    g = ptr.gear_ratio(v.powertrain, state.gear)
    torque = f_res * _drive_radius(model) / (g * v.powertrain.driveline_efficiency)
    return ptr.throttle_for_torque(v.powertrain, g * w_c, torque)


def _drive_radius(model: Model) -> float:
    """Loaded radius of a front tyre at its static load (m): the lever arm of the driving force."""
    return float(model.tyre.unloaded_radius - model.geo.fz_static[0] / model.tyre.vertical_stiffness)


def _resistance(model: Model, vx: FloatArray) -> FloatArray:
    """The driver's estimate of drag plus rolling resistance (N) on a straight at speed ``vx``."""
    a = model.vehicle.aero
    fz = model.geo.fz_static
    r_l = model.tyre.unloaded_radius - fz / model.tyre.vertical_stiffness
    m_rr = rolling_resistance_moment(model.tyre, fz[None, :], np.asarray(vx, dtype=np.float64)[:, None])
    rolling = -(m_rr / r_l[None, :]).sum(axis=1)
    return 0.5 * a.air_density_kg_m3 * a.drag_coefficient * a.frontal_area_m2 * vx * np.abs(vx) + rolling


def simulate_plans(
    plans: Sequence[ManeuverPlan],
    roads: Sequence[Road],
    vehicle: VehicleParams | None = None,
    tyre: TyreParams | None = None,
    *,
    n_samples: Sequence[int] | None = None,
    dt: float = DT,
    progress: Callable[[float], None] | None = None,
    run_ids: Sequence[str] | None = None,
) -> tuple[list[RawRun | None], dict[int, str]]:
    """Simulate ``plans`` on ``roads`` together; the core loop.

    Parameters
    ----------
    plans, roads : sequences of equal length
        What each run's driver does and the road it drives on.
    vehicle, tyre : optional
        Default: :func:`~.vehicle.default_vehicle` and its tyre.
    n_samples : sequence of int, optional
        10 Hz samples per run; default ``round(duration / 0.1) + 1``.
    dt : float
        Integration step (s); 0.1 s must be a whole number of steps.
    progress : callable, optional
        Called with the fraction done (0..1) now and then.
    run_ids : sequence of str, optional
        Names for failure messages.

    Returns
    -------
    raws : list
        Per run a :class:`RawRun` or None if it failed.
    failures : dict
        Index of a failed run -> message with its state.
    """
    if len(plans) != len(roads):
        raise ValueError(f"{len(plans)} plans but {len(roads)} roads")
    n = len(plans)
    if n == 0:
        return [], {}
    vehicle = vehicle or default_vehicle()
    tyre = tyre or load_tyre(vehicle)
    model = Model.of(vehicle, tyre)
    drv = vehicle.driver
    steps_per_sample = int(round(SAMPLE_PERIOD_S / dt))
    if abs(steps_per_sample * dt - SAMPLE_PERIOD_S) > 1e-12:
        raise ValueError(f"dt = {dt} s does not divide the 0.1 s output period")
    k_drv = max(1, int(round(drv.update_period_s / dt)))
    drv_dt = k_drv * dt
    for p in plans:
        if abs(p.dt - drv_dt) > 1e-12:
            raise ValueError(f"plan {p.maneuver} sampled every {p.dt} s but the driver acts every {drv_dt} s")
    if n_samples is None:
        n_samples = [int(round(p.duration_s / SAMPLE_PERIOD_S)) + 1 for p in plans]
    n_samples = [int(k) for k in n_samples]
    n_out = max(n_samples)
    ids = list(run_ids) if run_ids is not None else [f"run {i}" for i in range(n)]

    # --- initial state -------------------------------------------------------------------
    v0 = np.array([p.initial_speed_m_s for p in plans])
    s = steady_state(model, v0, _resistance(model, v0))
    lst = linear_single_track(vehicle, model.tyre)
    steer_cfg = vehicle.steering
    wheelbase = vehicle.body.wheelbase_m

    # --- programs ------------------------------------------------------------------------
    n_prog = n_out * steps_per_sample // k_drv + 3
    steer_prog = _stack_programs(plans, "steer_program", n_prog)
    v_target = _stack_programs(plans, "speed_target", n_prog)
    open_pedal = _stack_programs(plans, "pedal_open_loop", n_prog) > 0.5
    thr_prog = _stack_programs(plans, "throttle", n_prog)
    brk_prog = _stack_programs(plans, "brake", n_prog)
    closed_steer = np.array([p.closed_loop_steering for p in plans])
    max_accel = np.array([p.max_accel_demand for p in plans])
    px, py, ph, pk = _stack_paths(plans)
    path_idx = np.zeros(n, dtype=np.int64)

    # controller states
    integral = np.zeros(n)
    lost = np.zeros(n, dtype=bool)
    r_drive = _drive_radius(model)
    br = vehicle.brakes
    ctrl = SpeedController(
        kp=drv.speed_kp_per_m_s, ki=drv.speed_ki_per_m, mass_kg=vehicle.body.mass_kg, drive_radius_m=r_drive,
        full_brake_force_n=2 * (br.torque_gain_front_Nm_per_MPa + 0.5 * br.torque_gain_rear_Nm_per_MPa)
        * br.max_pressure_MPa / r_drive,
        max_brake=drv.max_brake_from_speed_control,
    )
    s.throttle = np.where(v0 > 0, _cruise_throttle(model, s), 0.0)
    integral[:] = 0.0
    throttle_ff0 = s.throttle.copy()
    throttle_cmd = s.throttle.copy()
    brake_cmd = np.zeros(n)
    sw_cmd = np.zeros(n)

    # --- friction -------------------------------------------------------------------------
    batch = RoadBatch.of(roads)
    uniform = batch.uniform
    mu_run = batch.base
    lam_uniform = np.repeat(friction_scale(model.tyre, mu_run)[:, None], 4, axis=1)

    def stiffness(mu: FloatArray) -> FloatArray:
        """Road scaling of the slip stiffnesses under each wheel (tyre.slip_stiffness_scale)."""
        w = vehicle.wheels
        return slip_stiffness_scale(mu, w.stiffness_reference_mu, w.stiffness_friction_exponent)

    geo = model.geo

    odometer = np.zeros(n)  # path length of the CG (m)

    def wheel_mu(t: float) -> FloatArray:
        if uniform:
            return np.repeat(mu_run[:, None], 4, axis=1)
        ch, sh = np.cos(s.heading), np.sin(s.heading)
        xw = s.x[:, None] + geo.x[None, :] * ch[:, None] - geo.y[None, :] * sh[:, None]
        return batch.mu_at(xw, t, odometer[:, None] + geo.x[None, :])

    # --- outputs --------------------------------------------------------------------------
    dec = TriangleDecimator(n, n_out, len(_FILTERED), steps_per_sample)
    instant = np.zeros((n, n_out, len(_INSTANT)))
    buf = np.zeros((n, len(_FILTERED)))
    alive = np.ones(n, dtype=bool)
    failures: dict[int, str] = {}
    mu_w = wheel_mu(0.0)
    lam = lam_uniform if uniform else friction_scale(model.tyre, mu_w)
    lam_k = stiffness(mu_w)
    rows = np.arange(n)
    n_steps = dec.n_steps
    report_every = max(1, n_steps // 200)

    for i in range(n_steps):
        t = i * dt
        # ---- driver (every k_drv steps) ----
        j, r = divmod(i, k_drv)
        if r == 0:
            jj = min(j, n_prog - 1)
            vx = s.vx
            # steering
            if closed_steer.any():
                path_idx = nearest_path_index(px, py, path_idx, s.x, s.y)
                course = s.heading + np.arctan2(s.vy, np.maximum(np.abs(vx), 1.0))
                e, e_psi = path_errors(px, py, ph, path_idx, s.x, s.y, course)
                speed = np.maximum(vx, 0.0)
                preview = np.maximum(drv.min_preview_m, drv.preview_time_s * speed)
                ahead = np.minimum(path_idx + np.round(speed * drv.feedforward_preview_s / PATH_STEP_M).astype(np.int64), px.shape[1] - 1)
                k_cmd = preview_curvature_command(e, e_psi, pk[rows, ahead], preview)
                sw_path = steer_for_curvature(k_cmd, speed, wheelbase, lst["K_us"], steer_cfg.ratio)
                sw_cmd = np.where(closed_steer, sw_path, sw_cmd)
            # speed controller, and what the driver does after losing control
            w_c = 0.5 * (s.omega[:, 0] + s.omega[:, 1])
            thr_pi, brk_pi, integral = speed_control(
                ctrl, vehicle.powertrain, v_target[:, jj] - vx, integral, _resistance(model, vx), w_c, s.gear,
                max_accel, drv_dt,
            )
            lost = loss_of_control(vx, s.vy, lost)
            integral = np.where(lost, 0.0, integral)
            thr_pi = np.where(lost, 0.0, thr_pi)
            brk_pi = np.where(lost, 1.0, brk_pi)
            op = open_pedal[:, jj]
            throttle_cmd = np.where(op, thr_prog[:, jj], thr_pi)
            brake_cmd = np.where(op, brk_prog[:, jj], brk_pi)
            if i == 0:
                throttle_cmd = np.where(op, throttle_cmd, np.maximum(throttle_cmd, throttle_ff0))
        # ---- actuators ----
        jj = min(j, n_prog - 2)
        frac = r / k_drv
        sw_open = steer_prog[:, jj] + frac * (steer_prog[:, jj + 1] - steer_prog[:, jj])
        lag = first_order(s.steer_sw, sw_cmd, drv.steer_lag_s, dt)
        target = np.where(closed_steer, lag, sw_open)
        lim = steer_cfg.max_wheel_angle_rad
        new_sw = clip(rate_limit(s.steer_sw, target, steer_cfg.max_rate_rad_s, dt), -lim, lim)
        s.steer_rate = (new_sw - s.steer_sw) / dt
        s.steer_sw = new_sw
        s.throttle = clip(first_order(s.throttle, throttle_cmd, drv.throttle_lag_s, dt), 0.0, 1.0)
        s.brake_pedal = clip(first_order(s.brake_pedal, brake_cmd, drv.brake_lag_s, dt), 0.0, 1.0)
        if not uniform and r == 0:
            mu_w = wheel_mu(t)
            lam = friction_scale(model.tyre, mu_w)
            lam_k = stiffness(mu_w)

        # ---- instantaneous outputs at sample times ----
        k, rr = divmod(i, steps_per_sample)
        if rr == 0:
            instant[:, k, 0] = mu_w.mean(axis=1)
            instant[:, k, 1] = s.gear
            instant[:, k, 2:6] = mu_w
            instant[:, k, 6] = odometer

        # ---- physics ----
        out = step(model, s, lam, s.throttle, s.brake_pedal, dt, lambda_k=lam_k)
        odometer += np.hypot(s.vx, s.vy) * dt
        _fill(buf, s, out)
        dec.add(i, buf)

        # ---- health check ----
        if rr == 0 or i == n_steps - 1:
            bad = alive & ~(
                s.finite()
                & (np.abs(s.vx) < MAX_SPEED_M_S)
                & (np.abs(s.vy) < MAX_SPEED_M_S)
                & (np.abs(s.omega) < MAX_WHEEL_SPEED).all(axis=1)
                & np.isfinite(buf).all(axis=1)
            )
            for b in np.flatnonzero(bad):
                failures[int(b)] = f"{ids[b]}: unstable at t = {t:.3f} s: {s.describe(int(b))}"
                alive[b] = False
            if bad.any():
                rest = VehicleState.at_rest(int(bad.sum()))
                s.put(bad, rest)
        if progress is not None and i % report_every == 0:
            progress(i / n_steps)
    if progress is not None:
        progress(1.0)

    filt = dec.result()
    raws: list[RawRun | None] = []
    for i in range(n):
        if not alive[i]:
            raws.append(None)
            continue
        k = n_samples[i]
        cols = {name: filt[i, :k, c].copy() for name, c in _COL.items()}
        for c_i, name in enumerate(_INSTANT):
            cols[name] = instant[i, :k, c_i].copy()
        raws.append(RawRun(cols, k))
    return raws, failures


def _fill(buf: FloatArray, s: VehicleState, out: StepOutput) -> None:
    """Write one step's outputs into the row buffer in :data:`_FILTERED` order."""
    c = _COL
    for w_i, w in enumerate(WHEELS):
        buf[:, c[f"AVy_{w}"]] = s.omega[:, w_i]
        buf[:, c[f"My_WC_{w}"]] = out.wheel_torque[:, w_i]
        buf[:, c[f"kappa_{w}"]] = out.kappa[:, w_i]
        buf[:, c[f"alpha_{w}"]] = out.alpha[:, w_i]
        buf[:, c[f"Fx_{w}"]] = out.fx[:, w_i]
        buf[:, c[f"Fy_{w}"]] = out.fy[:, w_i]
        buf[:, c[f"Fz_{w}"]] = out.fz[:, w_i]
        buf[:, c[f"Mz_{w}"]] = out.mz[:, w_i]
    buf[:, c["AVz"]] = s.yaw_rate
    buf[:, c["Ax_SM"]] = s.ax
    buf[:, c["Ay_SM"]] = s.ay
    buf[:, c["My_SW"]] = out.steer_torque
    buf[:, c["Steer_SW"]] = s.steer_sw
    buf[:, c["Vx_SM"]] = s.vx
    buf[:, c["Vy_SM"]] = s.vy
    buf[:, c["x"]] = s.x
    buf[:, c["y"]] = s.y
    buf[:, c["heading"]] = s.heading
    buf[:, c["throttle"]] = s.throttle
    buf[:, c["brake"]] = s.brake_pedal
    buf[:, c["roll"]] = s.roll
    buf[:, c["pitch"]] = s.pitch
    buf[:, c["engine_speed"]] = out.engine_speed
    buf[:, c["delta_L1"]] = out.road_wheel_angle[:, 0]
    buf[:, c["delta_R1"]] = out.road_wheel_angle[:, 1]


# ----------------------------------------------------------------------------- runs


def to_run(raw: RawRun, meta: RunMetadata, noise: SensorNoise | None = None, lookup: MuToSurface | None = None) -> Run:
    """Convert a :class:`RawRun` to a project :class:`Run`: channels in thesis units, extras SI."""
    k = raw.n_samples
    data: dict[str, Any] = {"time": np.round(np.arange(k) * SAMPLE_PERIOD_S, 10)}
    si = np.stack([raw.columns[name] for name in CHANNEL_NAMES], axis=1)
    thesis = from_si(si)
    rng = np.random.default_rng(meta.seed if meta.seed is not None else 0)
    for c_i, name in enumerate(CHANNEL_NAMES):
        col = thesis[:, c_i]
        data[name] = noise.apply(name, col, rng) if noise is not None else col
    data["mu"] = raw.columns["mu"]
    data["surface"] = (lookup or MuToSurface())(raw.columns["mu"]).astype(np.int64)
    data["gear"] = raw.columns["gear"].astype(np.int64)
    for name in (*_FILTERED, *_INSTANT[2:]):
        if name not in CHANNEL_NAMES:
            data[name] = raw.columns[name]
    return Run(meta, pd.DataFrame(data))


def scenario_plan(sc: Scenario, dt: float = 0.01, **options: Any) -> ManeuverPlan:
    """The maneuver plan of a catalog row.

    The plan sees the lowest friction on the row's road (:attr:`Scenario.lowest_mu`);
    ``random_inputs`` is seeded by the row's seed unless ``options`` give one.
    """
    v = None if sc.target_speed_kmh is None else sc.target_speed_kmh * KMH_TO_M_S
    if sc.maneuver == "random_inputs":
        options = {"seed": sc.seed, **options}
    return plan_maneuver(sc.maneuver, v, sc.lowest_mu, sc.duration_s, dt=dt, **options)


def scenario_road(sc: Scenario) -> Road:
    """The road of a catalog row: its ``mu``, with its ``patches`` along the distance travelled.

    Example
    -------
    >>> from roadsurface.data.catalog import Catalog
    >>> sc = Catalog.from_records([{"maneuver": "constant_speed", "mu": 0.9, "target_speed_kmh": 50,
    ...                             "patches": "100-inf:0.1"}]).scenarios[0]
    >>> scenario_road(sc).patches[0]
    Patch(start=100.0, end=inf, mu=0.1, along='distance')
    """
    return Road(sc.mu, tuple(Patch(a, b, m, along="distance") for a, b, m in sc.patches))


def _n_samples(sc: Scenario, plan: ManeuverPlan) -> int:
    if sc.duration_s is not None:
        return int(round(sc.duration_s / SAMPLE_PERIOD_S)) + 1
    return int(round(plan.duration_s / SAMPLE_PERIOD_S)) + 1


def _meta(sc: Scenario, vehicle: VehicleParams, plan: ManeuverPlan, noise: SensorNoise | None) -> RunMetadata:
    return RunMetadata(
        run_id=sc.run_id, sample_period_s=SAMPLE_PERIOD_S, source="simulator", maneuver=sc.maneuver,
        target_speed_kmh=sc.target_speed_kmh, surface=sc.surface, mu=sc.mu, vehicle=vehicle.name,
        split=sc.split, seed=sc.seed,
        extra={"simulator_version": SIMULATOR_VERSION, "duration_s": plan.duration_s,
               "sensor_noise": noise is not None, "abs_enabled": vehicle.brakes.abs_enabled,
               "tcs_enabled": vehicle.brakes.tcs_enabled,
               **({"patches": format_patches(sc.patches), "patches_along": "distance"} if sc.patches else {})},
    )


def simulate_scenarios(
    scenarios: Sequence[Scenario],
    *,
    vehicle: VehicleParams | None = None,
    noise: SensorNoise | None = None,
    roads: Sequence[Road] | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimulationResult:
    """Simulate catalog rows in one vectorised batch (this process).

    Parameters
    ----------
    scenarios : sequence of Scenario
        The rows.
    vehicle : VehicleParams, optional
        Default: the C-class hatchback.
    noise : SensorNoise, optional
        Sensor noise (off when None).
    roads : sequence of Road, optional
        One per row; default :func:`scenario_road` (the row's mu and patches).
    progress : callable, optional
        Called with the fraction done.

    Returns
    -------
    SimulationResult

    Example
    -------
    >>> from roadsurface.data.catalog import Catalog
    >>> cat = Catalog.from_records([{"maneuver": "constant_speed", "mu": 0.9, "target_speed_kmh": 36,
    ...                              "duration_s": 2.0, "patches": "10-inf:0.1"}])
    >>> simulate_scenarios(list(cat)).runs[0].data["surface"].iloc[[0, -1]].tolist()
    [2, 0]
    """
    t0 = _time.perf_counter()
    vehicle = vehicle or default_vehicle()
    plans = [scenario_plan(sc, dt=vehicle.driver.update_period_s) for sc in scenarios]
    rds = list(roads) if roads is not None else [scenario_road(sc) for sc in scenarios]
    ns = [_n_samples(sc, p) for sc, p in zip(scenarios, plans, strict=True)]
    raws, fails = simulate_plans(plans, rds, vehicle, n_samples=ns, progress=progress,
                                 run_ids=[sc.run_id for sc in scenarios])
    runs = [to_run(raw, _meta(sc, vehicle, p, noise), noise)
            for sc, p, raw in zip(scenarios, plans, raws, strict=True) if raw is not None]
    failures = {scenarios[i].run_id: msg for i, msg in fails.items()}
    sim_t = sum((k - 1) * SAMPLE_PERIOD_S for k, raw in zip(ns, raws, strict=True) if raw is not None)
    return SimulationResult(runs, failures, _time.perf_counter() - t0, sim_t)


def simulate_scenario(scenario: Scenario, *, vehicle: VehicleParams | None = None,
                      noise: SensorNoise | None = None, road: Road | None = None) -> Run:
    """Simulate one catalog row; raises ``RuntimeError`` with the state if it goes unstable."""
    res = simulate_scenarios([scenario], vehicle=vehicle, noise=noise, roads=None if road is None else [road])
    if res.failures:
        raise RuntimeError(res.failures[scenario.run_id])
    return res.runs[0]


class _ProgressBar:
    """A Rich progress bar on stderr whose ``with`` block also works inside a caller's live display
    (then it stays silent instead of raising ``LiveError``)."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True),
        )
        self._live = False

    def __enter__(self) -> Any:
        from rich.errors import LiveError

        try:
            self.progress.start()
            self._live = True
        except LiveError:
            self._live = False
        return self.progress

    def __exit__(self, *exc: object) -> None:
        if self._live:
            self.progress.stop()


def _worker(args: tuple[list[Scenario], VehicleParams | None, SensorNoise | None]) -> SimulationResult:
    scenarios, vehicle, noise = args
    return simulate_scenarios(scenarios, vehicle=vehicle, noise=noise)


def simulate_catalog(
    catalog: Catalog,
    *,
    jobs: int = 1,
    progress: bool = True,
    noise: SensorNoise | bool | None = None,
    vehicle: VehicleParams | None = None,
) -> SimulationResult:
    """Simulate every row of ``catalog``.

    Parameters
    ----------
    catalog : Catalog
        The scenarios (e.g. ``Catalog.thesis()``).
    jobs : int
        Worker processes; runs are dealt out in order of duration so each worker
        gets a similar load. 1 runs in this process.
    progress : bool
        Show a Rich progress bar.
    noise : SensorNoise or bool, optional
        Sensor-noise model (``True`` for the defaults); off by default.
    vehicle : VehicleParams, optional
        Default: the C-class hatchback.

    Returns
    -------
    SimulationResult
        ``.runs`` in catalog order (failed runs left out) and ``.failures``.
    """
    nz = SensorNoise() if noise is True else (noise or None)
    scenarios = list(catalog)
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    t0 = _time.perf_counter()
    jobs = min(jobs, max(1, len(scenarios)), os.cpu_count() or 1)
    bar = _ProgressBar() if progress else None
    if jobs == 1:
        if bar is not None:
            with bar as prog:
                task = prog.add_task(f"simulating {len(scenarios)} runs", total=1.0)
                res = simulate_scenarios(scenarios, vehicle=vehicle, noise=nz,
                                         progress=lambda f: prog.update(task, completed=f))
        else:
            res = simulate_scenarios(scenarios, vehicle=vehicle, noise=nz)
        res.wall_time_s = _time.perf_counter() - t0
        return res
    dur = [(sc.duration_s if sc.duration_s is not None else scenario_plan(sc).duration_s) for sc in scenarios]
    order = np.argsort(dur)[::-1]
    groups: list[list[Scenario]] = [[] for _ in range(jobs)]
    for pos, idx in enumerate(order):
        groups[pos % jobs].append(scenarios[int(idx)])
    results: list[SimulationResult] = []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_worker, (g, vehicle, nz)) for g in groups if g]
        if bar is not None:
            with bar as prog:
                task = prog.add_task(f"simulating {len(scenarios)} runs on {jobs} processes", total=len(futures))
                for f in futures:
                    results.append(f.result())
                    prog.advance(task)
        else:
            results = [f.result() for f in futures]
    by_id = {r.run_id: r for res in results for r in res.runs}
    failures = {k: v for res in results for k, v in res.failures.items()}
    runs = [by_id[sc.run_id] for sc in scenarios if sc.run_id in by_id]
    sim_t = sum(res.simulated_time_s for res in results)
    return SimulationResult(runs, failures, _time.perf_counter() - t0, sim_t)
