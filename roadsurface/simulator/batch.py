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
point (its global position, its side and its distance travelled, see
:mod:`.road`), for all runs at once (:class:`~.road.RoadBatch`), every driver
update: the ground under each wheel (a friction coefficient or a surface type)
becomes the tyre's ``lambda_mu`` and ``lambda_k`` through the run's friction law
(:mod:`.friction`; tables per run and ground are built once before the time
loop). Under ``burckhardt`` the friction of each wheel also falls with its slip
speed, evaluated from the state at each driver update. The grade and bank at
the centre of gravity's distance travelled go to :func:`~.dynamics.step` at
the same rate. The distance travelled is the odometer of the centre of
gravity, the integral of ``sqrt(vx^2 + vy^2)``, written to each run as the
ground-truth column ``distance`` (m); the columns ``grade`` and ``bank`` (rad)
are the road angles there and ``roll``, ``pitch`` (rad) the body's angles. A
catalog row's ``patches``, ``grade`` and ``bank`` lie along that distance.
"""

from __future__ import annotations

import math
import os
import time as _time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from ..data.catalog import Catalog, CatalogError, Scenario, format_patches, format_profile
from ..data.channels import CHANNEL_NAMES, KMH_TO_M_S, from_si
from ..data.run_metadata import RunMetadata
from ..data.runs import Run
from ..data.surfaces import MuToSurface, SurfaceType, surface_library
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
    Geometry,
    Model,
    StepOutput,
    VehicleState,
    contact_velocities,
    linear_single_track,
    steady_state,
    step,
)
from .friction import DEFAULT_FRICTION_LAW, check_law, friction_factors, stiffness_scatter_factors
from .maneuvers import PATH_STEP_M, ManeuverPlan, plan_maneuver
from .noise import SensorNoise
from .road import Ground, Patch, Profile, Road, RoadBatch
from .sampling import TriangleDecimator
from .scheduling import plan_batches
from .sensors import SENSOR_MODELS, ProductionSensors, apply_sensors, draw_errors
from .tyre import (
    TyreParams,
    rolling_resistance_moment,
)
from .vehicle import VehicleParams, default_vehicle
from .vehicles import vehicle_by_name, vehicle_tyre

FloatArray = npt.NDArray[np.float64]

SIMULATOR_VERSION = "2.0.0"
"""Version of the simulator's physics and maneuvers; part of every cache key."""

DT = 0.001  # s, integration step
DEFAULT_SENSOR_MODEL = "production"
"""Sensor model of generated runs whose catalog row names none: what a production car's CAN bus delivers."""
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
_INSTANT: tuple[str, ...] = ("mu", "gear", *(f"mu_{w}" for w in WHEELS), "distance", "grade", "bank")
RIGHT_WHEELS = np.array([w.startswith("R") for w in WHEELS])
"""Right-hand wheels (R1, R2) in :data:`~.dynamics.WHEELS` order: they stand on a road's ``right`` ground."""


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
    w_c = model.carrier_speed(state.omega)
    g = ptr.gear_ratio(v.powertrain, state.gear)
    torque = f_res * _drive_radius(model) / (g * v.powertrain.driveline_efficiency)
    return ptr.throttle_for_torque(v.powertrain, g * w_c, torque)


def _drive_radius(model: Model) -> float:
    """Loaded radius of a driven tyre at its static load (m): the lever arm of the driving force."""
    fz = float(np.mean(model.geo.fz_static[model.drive.driven]))
    return float(model.tyre.unloaded_radius - fz / model.tyre.vertical_stiffness)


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
    friction_law: str | Sequence[str] = "",
    stiffness_scatter: float = 0.0,
    seeds: Sequence[int] | None = None,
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
    friction_law : str or sequence of str
        The friction law (:mod:`.friction`) of every run, or one per run;
        ``""`` is :data:`~.friction.DEFAULT_FRICTION_LAW`.
    stiffness_scatter : float
        Standard deviation of ``ln lambda_k`` around the law, one lognormal
        factor per run drawn from its seed (:func:`~.friction.stiffness_scatter_factors`);
        0 (default) for none.
    seeds : sequence of int, optional
        Per-run seeds for the scatter; default ``0 .. n-1``.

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
    tyre = tyre or vehicle_tyre(vehicle)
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
        full_brake_force_n=2 * (br.torque_gain_front_Nm_per_MPa
                                + (1.0 if br.ebd_enabled else 0.5) * br.torque_gain_rear_Nm_per_MPa)
        * br.max_pressure_MPa / r_drive,
        max_brake=drv.max_brake_from_speed_control,
    )
    s.throttle = np.where(v0 > 0, _cruise_throttle(model, s), 0.0)
    integral[:] = 0.0
    throttle_ff0 = s.throttle.copy()
    throttle_cmd = s.throttle.copy()
    brake_cmd = np.zeros(n)
    sw_cmd = np.zeros(n)

    # --- friction and road angles ---------------------------------------------------------
    batch = RoadBatch.of(roads)
    uniform = batch.uniform
    laws = [friction_law] * n if isinstance(friction_law, str) else list(friction_law)
    if len(laws) != n:
        raise ValueError(f"{n} runs but {len(laws)} friction laws")
    scatter = stiffness_scatter_factors(list(seeds) if seeds is not None else list(range(n)), stiffness_scatter)
    table = _friction_tables(model, batch, laws, scatter)
    speed_term = bool(table.speed_coefficient.any())
    flat = batch.flat
    geo = model.geo

    odometer = np.zeros(n)  # path length of the CG (m)

    def wheel_ground(t: float) -> npt.NDArray[np.int64]:
        """Column of each wheel's ground in the run's tables, ``(n, 4)``."""
        if uniform:
            return np.broadcast_to(np.where(RIGHT_WHEELS, 1, 0), (n, 4)).astype(np.int64)
        ch, sh = np.cos(s.heading), np.sin(s.heading)
        xw = s.x[:, None] + geo.x[None, :] * ch[:, None] - geo.y[None, :] * sh[:, None]
        return batch.ground_at(xw, t, odometer[:, None] + geo.x[None, :], RIGHT_WHEELS)

    # --- outputs --------------------------------------------------------------------------
    dec = TriangleDecimator(n, n_out, len(_FILTERED), steps_per_sample)
    instant = np.zeros((n, n_out, len(_INSTANT)))
    buf = np.zeros((n, len(_FILTERED)))
    fill_layout = (np.array([b.start for b in (_OMEGA, _WHEEL_TORQUE, *(block for block, _ in _TYRE_BLOCKS))]),
                   np.array([*(_COL[col] for col, _ in _STATE_COLUMNS), _COL["My_SW"], _COL["engine_speed"]]))
    alive = np.ones(n, dtype=bool)
    failures: dict[int, str] = {}
    mu_w, lam_mu0, lam_k, c4_w = table.at(wheel_ground(0.0))
    lam = lam_mu0
    grade: FloatArray | float = 0.0
    bank: FloatArray | float = 0.0
    if not flat:
        grade, bank = batch.grade.at(odometer), batch.bank.at(odometer)
    out: StepOutput | None = None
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
            w_c = model.carrier_speed(s.omega)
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
        if r == 0 and i > 0:
            if not uniform:
                mu_w, lam_mu0, lam_k, c4_w = table.at(wheel_ground(t))
                lam = lam_mu0
            if speed_term and out is not None:
                lam = lam_mu0 * np.exp(-c4_w * _slip_speed(geo, s, out))
            if not flat:
                grade, bank = batch.grade.at(odometer), batch.bank.at(odometer)

        # ---- instantaneous outputs at sample times ----
        k, rr = divmod(i, steps_per_sample)
        if rr == 0:
            instant[:, k, 0] = mu_w.mean(axis=1)
            instant[:, k, 1] = s.gear
            instant[:, k, 2:6] = mu_w
            instant[:, k, 6] = odometer
            instant[:, k, 7] = grade
            instant[:, k, 8] = bank

        # ---- physics ----
        out = step(model, s, lam, s.throttle, s.brake_pedal, dt, lambda_k=lam_k, grade=grade, bank=bank)
        odometer += np.hypot(s.vx, s.vy) * dt
        _fill(buf, s, out, dec, i, fill_layout)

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


@dataclass(frozen=True)
class _FrictionTables:
    """Per run and ground (columns of :attr:`~.road.RoadBatch.ground_mu`): friction label and tyre factors."""

    mu: FloatArray
    lambda_mu: FloatArray
    lambda_k: FloatArray
    speed_coefficient: FloatArray

    def at(self, ground: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(mu, lambda_mu at zero slip speed, lambda_k, c4) of ground columns ``ground`` (``(n, 4)``)."""
        return tuple(np.take_along_axis(a, ground, axis=1)  # type: ignore[return-value]
                     for a in (self.mu, self.lambda_mu, self.lambda_k, self.speed_coefficient))


def _friction_tables(model: Model, batch: RoadBatch, laws: Sequence[str], scatter: FloatArray) -> _FrictionTables:
    """The friction law of each run applied to each of its road's grounds, once before the time loop."""
    shape = batch.ground_mu.shape
    lam_mu, lam_k, c4 = np.ones(shape), np.ones(shape), np.zeros(shape)
    w = model.vehicle.wheels
    for i, (law, grounds) in enumerate(zip(laws, batch.grounds, strict=True)):
        f = friction_factors(law, model.tyre, grounds, reference_mu=w.stiffness_reference_mu,
                             exponent=w.stiffness_friction_exponent)
        k = len(grounds)
        lam_mu[i, :k], lam_k[i, :k], c4[i, :k] = f.lambda_mu, f.lambda_k * scatter[i], f.speed_coefficient
    return _FrictionTables(batch.ground_mu, lam_mu, lam_k, c4)


def _slip_speed(geo: Geometry, s: VehicleState, out: StepOutput) -> FloatArray:
    """Each wheel's slip speed ``|V_cx| sqrt(kappa^2 + tan^2 alpha)`` (m/s) from the last step's slips.

    ``kappa = -V_sx / |V_cx|`` and ``tan(alpha) = -V_sy / |V_cx|`` (:mod:`.tyre`), so
    this is the length of the contact point's sliding velocity (V_sx, V_sy).
    """
    delta = np.zeros_like(out.kappa)
    delta[:, :2] = out.road_wheel_angle
    v_cx, _ = contact_velocities(geo, s, delta)
    tan_alpha = np.tan(out.alpha)
    return np.abs(v_cx) * np.sqrt(out.kappa * out.kappa + tan_alpha * tan_alpha)


def _wheel_block(quantity: str) -> slice:
    """The four columns ``{quantity}_{wheel}`` of :data:`_FILTERED` (adjacent, in :data:`WHEELS` order)."""
    first = _COL[f"{quantity}_{WHEELS[0]}"]
    assert all(_COL[f"{quantity}_{w}"] == first + k for k, w in enumerate(WHEELS))
    return slice(first, first + len(WHEELS))


_OMEGA, _WHEEL_TORQUE = _wheel_block("AVy"), _wheel_block("My_WC")
_TYRE_BLOCKS = tuple((_wheel_block(q), q) for q in ("kappa", "alpha", "Fx", "Fy", "Fz", "Mz"))
_STATE_COLUMNS = (("AVz", "yaw_rate"), ("Ax_SM", "ax"), ("Ay_SM", "ay"), ("Steer_SW", "steer_sw"), ("Vx_SM", "vx"),
                  ("Vy_SM", "vy"), ("x", "x"), ("y", "y"), ("heading", "heading"), ("throttle", "throttle"),
                  ("brake", "brake_pedal"), ("roll", "roll"), ("pitch", "pitch"))
_DELTA = slice(_COL["delta_L1"], _COL["delta_R1"] + 1)
assert _DELTA.stop - _DELTA.start == 2


def _fill(buf: FloatArray, s: VehicleState, out: StepOutput, dec: TriangleDecimator, i_step: int,
          layout: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]) -> None:
    """Write step ``i_step``'s outputs into the row buffer in :data:`_FILTERED` order and add them to ``dec``.

    ``layout`` = (first column of each four-wheel block: omega, wheel torque, then :data:`_TYRE_BLOCKS`;
    column of each per-run quantity: :data:`_STATE_COLUMNS`, then ``My_SW`` and ``engine_speed``), see
    :func:`simulate_plans`; one compiled pass (:meth:`~.sampling.TriangleDecimator.add_columns`).
    """
    c = np.ascontiguousarray  # (no copy: the step's arrays are contiguous float arrays)
    blocks = (c(s.omega), c(out.wheel_torque), *[c(getattr(out, q.lower())) for _, q in _TYRE_BLOCKS])
    columns = (*[c(getattr(s, attr)) for _, attr in _STATE_COLUMNS], c(out.steer_torque), c(out.engine_speed))
    block_cols, column_cols = layout
    dec.add_columns(i_step, buf, blocks, block_cols, columns, column_cols, c(out.road_wheel_angle), _DELTA.start)


# ----------------------------------------------------------------------------- runs


def to_run(raw: RawRun, meta: RunMetadata, noise: SensorNoise | None = None, lookup: MuToSurface | None = None,
           sensor_model: str = "ideal", sensors: ProductionSensors | None = None) -> Run:
    """Convert a :class:`RawRun` to a project :class:`Run`: channels in thesis units, extras SI.

    ``sensor_model`` ``"production"`` turns the true channels into what a CAN bus
    delivers (:func:`~.sensors.apply_sensors`, seeded by the run's seed);
    ``"ideal"`` keeps them exact. ``noise`` (the older, unsourced white-noise
    model) adds to the ideal channels only.
    """
    k = raw.n_samples
    data: dict[str, Any] = {"time": np.round(np.arange(k) * SAMPLE_PERIOD_S, 10)}
    seed = meta.seed if meta.seed is not None else 0
    if noise is not None and sensor_model != "ideal":
        raise ValueError(f"run {meta.run_id}: sensor noise adds to the {sensor_model} sensor model's own errors; "
                         "use one of them (sensor_model 'ideal' with noise, or no noise)")
    measured = apply_sensors(raw.columns, sensor_model, seed, sensors, sample_period_s=SAMPLE_PERIOD_S)
    si = np.stack([measured[name] for name in CHANNEL_NAMES], axis=1)
    thesis = from_si(si)
    rng = np.random.default_rng(seed)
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


def _library_ground(name: str, library: Mapping[str, SurfaceType], column: str) -> SurfaceType:
    if name not in library:
        raise ValueError(f"column {column!r}: unknown surface type {name!r}; expected one of {', '.join(sorted(library))}")
    return library[name]


def scenario_road(sc: Scenario, library: Mapping[str, SurfaceType] | None = None) -> Road:
    """The road of a catalog row.

    Base ground: the row's ``surface_type`` from ``library`` (default: the shipped
    :func:`~roadsurface.data.surfaces.surface_library`) or else its ``mu``; the
    right-hand wheels on ``surface_right`` (a mu or a surface type) when given;
    ``patches`` along the distance travelled; ``grade`` and ``bank`` profiles
    (percent in the row, radians in the road).

    Raises
    ------
    ValueError
        An unknown surface type (the message names the column and the name).

    Example
    -------
    >>> from roadsurface.data.catalog import Catalog
    >>> sc = Catalog.from_records([{"maneuver": "constant_speed", "mu": 0.9, "target_speed_kmh": 50,
    ...                             "patches": "100-inf:0.1", "surface_right": "ice", "grade": "0:0;100:5"}]).scenarios[0]
    >>> road = scenario_road(sc)
    >>> road.patches[0], road.right.name, round(float(road.grade.at(200.0)), 4)
    (Patch(start=100.0, end=inf, mu=0.1, along='distance'), 'ice', 0.05)
    """
    needs_library = bool(sc.surface_type) or bool(sc.surface_right and not _is_number(sc.surface_right))
    lib = (surface_library() if library is None else library) if needs_library else {}
    base: Ground = _library_ground(sc.surface_type, lib, "surface_type") if sc.surface_type else sc.mu
    right: Ground | None = None
    if sc.surface_right:
        right = (float(sc.surface_right) if _is_number(sc.surface_right)
                 else _library_ground(sc.surface_right, lib, "surface_right"))
    return Road(base, tuple(Patch(a, b, m, along="distance") for a, b, m in sc.patches), right=right,
                grade=Profile.from_percent(sc.grade), bank=Profile.from_percent(sc.bank))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def check_scenarios(scenarios: Sequence[Scenario], library: Mapping[str, SurfaceType] | None = None,
                    default_law: str = "") -> list[Road]:
    """Every row's road (:func:`scenario_road`), after checking its friction law and surface names.

    Call before simulating anything. Raises :class:`~roadsurface.data.catalog.CatalogError`
    naming the row, ``row N (run_id X)`` (N counts from 1 in ``scenarios``), and the
    bad value: an unknown friction law or surface type.
    """
    check_law(default_law)
    roads: list[Road] = []
    for i, sc in enumerate(scenarios):
        try:
            check_law(sc.friction_law)
            roads.append(scenario_road(sc, library))
            if sc.vehicle:
                vehicle_by_name(sc.vehicle)
            if sc.sensor_model and sc.sensor_model not in SENSOR_MODELS:
                raise ValueError(f"column 'sensor_model': unknown sensor model {sc.sensor_model!r}")
        except ValueError as exc:
            raise CatalogError(f"row {i + 1} (run_id {sc.run_id!r}): {exc}") from None
    return roads


def _n_samples(sc: Scenario, plan: ManeuverPlan) -> int:
    if sc.duration_s is not None:
        return int(round(sc.duration_s / SAMPLE_PERIOD_S)) + 1
    return int(round(plan.duration_s / SAMPLE_PERIOD_S)) + 1


def _road_extra(sc: Scenario, friction_law: str, stiffness_factor: float | None) -> dict[str, Any]:
    """Metadata of a row's road and friction: law, surface types, profiles (only those set), scatter."""
    extra: dict[str, Any] = {"friction_law": friction_law}
    if sc.patches:
        extra.update(patches=format_patches(sc.patches), patches_along="distance")
    for key in ("surface_type", "surface_right"):
        if getattr(sc, key):
            extra[key] = getattr(sc, key)
    for key in ("grade", "bank"):
        if getattr(sc, key):
            extra[key] = format_profile(getattr(sc, key))
    if stiffness_factor is not None:
        extra["stiffness_factor"] = stiffness_factor
    return extra


def _meta(sc: Scenario, vehicle: VehicleParams, plan: ManeuverPlan, noise: SensorNoise | None,
          friction_law: str = DEFAULT_FRICTION_LAW, stiffness_factor: float | None = None,
          sensor_model: str = "ideal") -> RunMetadata:
    sensor_extra: dict[str, Any] = {"sensor_model": sensor_model}
    if sensor_model == "production":
        sensor_extra["sensor_errors"] = draw_errors(sc.seed).as_dict()
    return RunMetadata(
        run_id=sc.run_id, sample_period_s=SAMPLE_PERIOD_S, source="simulator", maneuver=sc.maneuver,
        target_speed_kmh=sc.target_speed_kmh, surface=sc.surface, mu=sc.mu, vehicle=vehicle.name,
        split=sc.split, seed=sc.seed,
        extra={"simulator_version": SIMULATOR_VERSION, "duration_s": plan.duration_s,
               "sensor_noise": noise is not None, **sensor_extra, "abs_enabled": vehicle.brakes.abs_enabled,
               "tcs_enabled": vehicle.brakes.tcs_enabled, "esc_enabled": vehicle.esc.enabled,
               **({"group": sc.group} if sc.group else {}),
               **_road_extra(sc, friction_law, stiffness_factor)},
    )


def _scaled(progress: Callable[[float], None], start: float, share: float) -> Callable[[float], None]:
    """``progress`` of one part of a batch: its fraction ``f`` reported as ``start + share * f``."""
    return lambda f: progress(start + share * f)


def simulate_scenarios(
    scenarios: Sequence[Scenario],
    *,
    vehicle: VehicleParams | None = None,
    noise: SensorNoise | None = None,
    roads: Sequence[Road] | None = None,
    progress: Callable[[float], None] | None = None,
    friction_law: str = "",
    stiffness_scatter: float = 0.0,
    surfaces: Mapping[str, SurfaceType] | None = None,
    sensor_model: str = "",
) -> SimulationResult:
    """Simulate catalog rows in this process: one vectorised batch per vehicle.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The rows.
    vehicle : VehicleParams, optional
        The car of the rows whose ``vehicle`` column is empty. Default: the C-class
        hatchback. A row naming a vehicle (``roadsurface vehicles``, or a file)
        drives that one.
    noise : SensorNoise, optional
        The older white-noise model on ideal sensors (off when None).
    roads : sequence of Road, optional
        One per row; default :func:`scenario_road` (the row's ground, split,
        patches, grade and bank).
    progress : callable, optional
        Called with the fraction done.
    friction_law : str
        Law of the rows that name none (``""``: :data:`~.friction.DEFAULT_FRICTION_LAW`).
    stiffness_scatter : float
        Per-run lognormal scatter of ``lambda_k`` (std of its log), seeded by each
        row's seed; 0 for none (:func:`simulate_plans`).
    surfaces : mapping, optional
        The surface library for ``surface_type`` names (default: the shipped one).
    sensor_model : str
        Sensor model of the rows that name none (``""``: :data:`DEFAULT_SENSOR_MODEL`,
        production sensors; ``"ideal"`` when ``noise`` is given).

    Returns
    -------
    SimulationResult

    Raises
    ------
    CatalogError
        Before anything is simulated, for a row with an unknown friction law,
        surface type, vehicle or sensor model (``row N (run_id X)``, N counting
        from 1 in ``scenarios``).

    Example
    -------
    >>> from roadsurface.data.catalog import Catalog
    >>> cat = Catalog.from_records([{"maneuver": "constant_speed", "mu": 0.9, "target_speed_kmh": 36,
    ...                              "duration_s": 2.0, "patches": "10-inf:0.1"}])
    >>> simulate_scenarios(list(cat)).runs[0].data["surface"].iloc[[0, -1]].tolist()
    [2, 0]
    """
    t0 = _time.perf_counter()
    checked = check_scenarios(scenarios, surfaces, friction_law)
    default_sensors = sensor_model or ("ideal" if noise is not None else DEFAULT_SENSOR_MODEL)
    if default_sensors not in SENSOR_MODELS:
        raise ValueError(f"sensor_model must be one of {', '.join(SENSOR_MODELS)}, got {sensor_model!r}")
    rds = list(roads) if roads is not None else checked
    laws = [check_law(sc.friction_law or friction_law) for sc in scenarios]
    models = [sc.sensor_model or default_sensors for sc in scenarios]
    seeds = [sc.seed for sc in scenarios]
    factors = stiffness_scatter_factors(seeds, stiffness_scatter) if stiffness_scatter > 0 else None
    # one batch per vehicle: every run of a batch shares the vehicle's parameters
    by_vehicle: dict[str, list[int]] = {}
    for i, sc in enumerate(scenarios):
        by_vehicle.setdefault(sc.vehicle, []).append(i)
    cars = {name: (vehicle_by_name(name) if name else (vehicle or default_vehicle())) for name in by_vehicle}
    plans: list[ManeuverPlan | None] = [None] * len(scenarios)
    raws: list[RawRun | None] = [None] * len(scenarios)
    ns = [0] * len(scenarios)
    fails: dict[int, str] = {}
    done = 0
    for name, idx in by_vehicle.items():
        car = cars[name]
        part = [scenarios[i] for i in idx]
        part_plans = [scenario_plan(sc, dt=car.driver.update_period_s) for sc in part]
        part_ns = [_n_samples(sc, p) for sc, p in zip(part, part_plans, strict=True)]
        share, before = len(idx) / len(scenarios), done / len(scenarios)
        part_raws, part_fails = simulate_plans(
            part_plans, [rds[i] for i in idx], car, n_samples=part_ns,
            progress=None if progress is None else _scaled(progress, before, share),
            run_ids=[sc.run_id for sc in part], friction_law=[laws[i] for i in idx],
            stiffness_scatter=stiffness_scatter, seeds=[seeds[i] for i in idx])
        for k, i in enumerate(idx):
            plans[i], raws[i], ns[i] = part_plans[k], part_raws[k], part_ns[k]
        fails.update({idx[k]: msg for k, msg in part_fails.items()})
        done += len(idx)
    runs = []
    for i, sc in enumerate(scenarios):
        raw, plan = raws[i], plans[i]
        if raw is None or plan is None:
            continue
        car = cars[sc.vehicle]
        meta = _meta(sc, car, plan, noise, laws[i], None if factors is None else float(factors[i]), models[i])
        runs.append(to_run(raw, meta, noise, sensor_model=models[i]))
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


def _worker(args: tuple[list[list[Scenario]], VehicleParams | None, SensorNoise | None, dict[str, Any]]
            ) -> SimulationResult:
    """One process's share: its batches one after the other (:func:`~.scheduling.plan_batches`)."""
    batches, vehicle, noise, friction = args
    t0 = _time.perf_counter()
    parts = [simulate_scenarios(b, vehicle=vehicle, noise=noise, **friction) for b in batches]
    return SimulationResult([r for p in parts for r in p.runs], {k: v for p in parts for k, v in p.failures.items()},
                            _time.perf_counter() - t0, sum(p.simulated_time_s for p in parts))


def simulate_catalog(
    catalog: Catalog,
    *,
    jobs: int = 1,
    progress: bool = True,
    noise: SensorNoise | bool | None = None,
    vehicle: VehicleParams | None = None,
    friction_law: str = "",
    stiffness_scatter: float = 0.0,
    sensor_model: str = "",
) -> SimulationResult:
    """Simulate every row of ``catalog``.

    Parameters
    ----------
    catalog : Catalog
        The scenarios (e.g. ``Catalog.thesis()``).
    jobs : int
        Worker processes; 1 runs in this process. The runs are cut into
        batches and dealt to the processes by :func:`~.scheduling.plan_batches`
        (longest first, the longest run's batch as small as balance needs);
        the plan changes the wall time only, never a run.
    progress : bool
        Show a Rich progress bar.
    noise : SensorNoise or bool, optional
        Sensor-noise model (``True`` for the defaults); off by default.
    vehicle : VehicleParams, optional
        Default: the C-class hatchback.
    friction_law, stiffness_scatter, sensor_model
        As :func:`simulate_scenarios` (production sensors unless a row or ``sensor_model`` says otherwise).

    Returns
    -------
    SimulationResult
        ``.runs`` in catalog order (failed runs left out) and ``.failures``.

    Raises
    ------
    CatalogError
        Before anything is simulated, naming the catalog row (``row N (run_id X)``)
        with an unknown friction law or surface type.
    """
    nz = SensorNoise() if noise is True else (noise or None)
    scenarios = list(catalog)
    check_scenarios(scenarios, default_law=friction_law)
    friction: dict[str, Any] = {"friction_law": friction_law, "stiffness_scatter": stiffness_scatter,
                                "sensor_model": sensor_model}
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    t0 = _time.perf_counter()
    jobs = min(jobs, max(1, len(scenarios)), os.cpu_count() or 1)
    dur = [(sc.duration_s if sc.duration_s is not None else scenario_plan(sc).duration_s) for sc in scenarios]
    plan = [[[scenarios[i] for i in b] for b in proc] for proc in plan_batches(dur, jobs) if proc]
    bar = _ProgressBar() if progress else None
    results: list[SimulationResult] = []
    if jobs == 1:
        batches = plan[0] if plan else []
        if bar is None:
            results = [simulate_scenarios(b, vehicle=vehicle, noise=nz, **friction) for b in batches]
        else:
            with bar as prog:
                task = prog.add_task(f"simulating {len(scenarios)} runs", total=1.0)
                done = 0
                for b in batches:
                    share, before = len(b) / len(scenarios), done / len(scenarios)
                    results.append(simulate_scenarios(
                        b, vehicle=vehicle, noise=nz, **friction,
                        progress=_scaled(lambda f: prog.update(task, completed=f), before, share)))
                    done += len(b)
    else:
        with ProcessPoolExecutor(max_workers=len(plan)) as pool:
            futures = [pool.submit(_worker, (proc, vehicle, nz, friction)) for proc in plan]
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
