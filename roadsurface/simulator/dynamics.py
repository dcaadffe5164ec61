"""Vehicle dynamics: body, roll and pitch with load transfer, four wheel spins, transient tyre slip.

State (:class:`VehicleState`) is a set of named arrays over runs: shape
``(n,)`` for the body and ``(n, 4)`` for the wheels, in the CarSim wheel order
:data:`WHEELS` = L1 (front left), R1 (front right), L2 (rear left), R2 (rear
right). Axes ISO 8855: x forward, y left, z up; yaw positive to the left, roll
positive with the right side down, pitch positive nose down.

Equations (one fixed step ``dt`` of semi-implicit Euler: velocities first,
then positions with the new velocities):

Body, planar (Rajamani 2012, sec. 2.2 / 8.2; Gillespie 1992, ch. 6)::

    m (dvx/dt - r vy) = sum Fx_b,i - 1/2 rho Cd A vx |vx|
    m (dvy/dt + r vx) = sum Fy_b,i
    Iz dr/dt          = sum (x_i Fy_b,i - y_i Fx_b,i + Mz_i)

with tyre forces rotated from each wheel's steered frame into the body frame,
``Fx_b = Fx cos(delta) - Fy sin(delta)``, ``Fy_b = Fx sin(delta) + Fy cos(delta)``.
``ax = dvx/dt - r vy`` and ``ay = dvy/dt + r vx`` are the accelerations of the
CG in body axes (the ``Ax_SM`` / ``Ay_SM`` channels; no gravity component,
the road is flat).

Roll and pitch of the sprung mass (Gillespie 1992, sec. 8.3 and 5.4)::

    Ix phi''   = m_s ay h' + m_s g h' sin(phi) - K_phi phi - C_phi phi'
    Iy theta'' = -m_s ax h_s + m_s g h_s sin(theta) - K_theta theta - C_theta theta'

(``h'`` sprung-CG height above the roll axis, ``h_s`` sprung-CG height; the
pitch centre is taken at the ground). Load transfer follows the suspension
moments plus the roll-centre (geometric) and unsprung parts::

    dFz_lat,axle = (K_phi,axle phi + C_phi,axle phi' + m_s,axle ay h_rc,axle + m_u,axle ay h_u) / t_axle
    dFz_long     = (K_theta theta + C_theta theta' - m_u ax h_u) / L

right wheels gain ``dFz_lat``, front wheels gain ``dFz_long / 2`` each. In
steady state the total transfers are the familiar ``m ay h / t`` and
``m ax h / L``. ``ax``, ``ay`` are those of the previous step (1 ms lag).

Wheels: ``I_w dw/dt = T_drive - r_l Fx + M_y,rr - T_brake``. The open
differential gives both front wheels the same drive torque; with the
lock-up clutch closed the engine inertia ``I_e`` turns with the carrier, so in
the sum and difference modes of the front axle (``w_c = (w_L + w_R) / 2``,
``w_d = w_L - w_R``)::

    (2 I_w + I_e g^2) dw_c/dt = g eta T_e + sum_{L,R} (M_y,rr - r_l Fx)
    I_w dw_d/dt                = (M_y,rr - r_l Fx)_L - (M_y,rr - r_l Fx)_R

Brake torque is Coulomb friction on the disc: it opposes spin and, when it
could stop the wheel within the step, holds it at rest (stick).

Tyres: transient slip with relaxation lengths (Pacejka 2012, sec. 7.2, the
"deflection" form that stays finite at standstill). Longitudinal deflection
``u`` and lateral deflection ``v`` of the contact patch obey::

    du/dt = -V_sx - |V_cx|_reg u / sigma_kappa     kappa' = u / sigma_kappa
    dv/dt = -V_cy - |V_cx|_reg v / sigma_alpha     alpha' = atan(v / sigma_alpha)

with ``V_sx = V_cx - w r_e``, ``|V_cx|_reg = max(|V_cx|, v_min)``; in steady
state ``kappa' = (w r_e - V_cx) / |V_cx|`` and ``tan(alpha') = -V_cy / |V_cx|``,
the slips of :mod:`.tyre`. The Magic Formula (MF 5.2, combined slip) turns
them into Fx, Fy, Mz. Below ``low_speed_threshold`` a damping force
proportional to the slip velocity fades in (cosine blend, as the low-speed
damping of MF-Tyre), so the car comes to rest without ringing on its tyres.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

from . import brakes as brk
from . import powertrain as ptr
from ._fast import clip
from .steering import kingpin_moments, road_wheel_angles, steering_wheel_torque
from .tyre import (
    TyreParams,
    cornering_stiffness,
    effective_rolling_radius,
    longitudinal_stiffness,
    peak_friction,
    relaxation_lengths,
    rolling_resistance_moment,
    tyre_forces,
)
from .vehicle import G, VehicleParams

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

WHEELS: tuple[str, ...] = ("L1", "R1", "L2", "R2")
"""Wheel order of every ``(n, 4)`` array: front left, front right, rear left, rear right."""
FRONT_LEFT, FRONT_RIGHT, REAR_LEFT, REAR_RIGHT = range(4)


def road_tyre(p: TyreParams, isotropic: bool = True) -> TyreParams:
    """The tyre as used on the road model.

    With ``isotropic`` the file's LMUX is rescaled so that the tyre's peak
    longitudinal friction at nominal load equals its peak lateral friction.
    Then :func:`~.tyre.friction_scale` (which sets the peak lateral friction
    to the road's mu) makes the road's mu the peak friction coefficient in every
    direction, the usual meaning of "road friction coefficient". Without it the
    tyre keeps its own x/y friction ratio (PDX1/PDY1).
    """
    if not isotropic:
        return p
    mu_x, mu_y = peak_friction(p, p.fnomin)
    return dataclasses.replace(p, lmux=p.lmux * float(mu_y) / float(mu_x))


@dataclass(frozen=True)
class Geometry:
    """Per-wheel constants derived from :class:`VehicleParams` (arrays over the 4 wheels)."""

    x: FloatArray  # wheel x positions from the CG (m)
    y: FloatArray  # wheel y positions (m)
    inertia: FloatArray  # spin inertia (kg m^2)
    fz_static: FloatArray  # static loads (N)
    sprung_mass: float
    sprung_cg_height: float
    roll_arm: float  # sprung CG height above the roll axis (m)
    unsprung_cg_height: float

    @classmethod
    def of(cls, v: VehicleParams, tyre: TyreParams) -> Geometry:
        """Geometry of vehicle ``v`` with ``tyre``."""
        b = v.body
        a, bb, L = b.cg_to_front_axle_m, b.cg_to_rear_axle_m, b.wheelbase_m
        tf, tr = b.track_front_m, b.track_rear_m
        x = np.array([a, a, -bb, -bb])
        y = np.array([tf / 2, -tf / 2, tr / 2, -tr / 2])
        w = v.wheels
        inertia = np.array([w.spin_inertia_front_kgm2] * 2 + [w.spin_inertia_rear_kgm2] * 2)
        weight = b.mass_kg * G
        fz = np.array([weight * bb / (2 * L)] * 2 + [weight * a / (2 * L)] * 2)
        h_u = tyre.unloaded_radius
        m_u = b.unsprung_mass_front_kg + b.unsprung_mass_rear_kg
        m_s = b.sprung_mass_kg
        h_s = (b.mass_kg * b.cg_height_m - m_u * h_u) / m_s
        s = v.suspension
        h_ra = s.roll_centre_height_front_m + (s.roll_centre_height_rear_m - s.roll_centre_height_front_m) * a / L
        return cls(x, y, inertia, fz, m_s, h_s, h_s - h_ra, h_u)


def linear_single_track(v: VehicleParams, tyre: TyreParams) -> dict[str, float]:
    """Linear single-track ("bicycle") model of ``v`` (Rajamani 2012, sec. 2.3; Gillespie eq. 6.15).

    Axle cornering stiffnesses are twice the tyre's at the static wheel loads.
    Returns ``C_f``, ``C_r`` (N/rad), the understeer gradient ``K_us``
    (rad s^2/m^2, i.e. rad per m/s^2 of lateral acceleration) in
    ``delta = (L + K_us v^2) / R``, and the characteristic speed when understeering.
    """
    geo = Geometry.of(v, tyre)
    b = v.body
    c_f = 2.0 * float(cornering_stiffness(tyre, geo.fz_static[0]))
    c_r = 2.0 * float(cornering_stiffness(tyre, geo.fz_static[2]))
    m, a, bb, L = b.mass_kg, b.cg_to_front_axle_m, b.cg_to_rear_axle_m, b.wheelbase_m
    k_us = m / L * (bb / c_f - a / c_r)
    v_char = math.sqrt(L / k_us) if k_us > 0 else math.inf
    return {"C_f": c_f, "C_r": c_r, "K_us": k_us, "v_char": v_char, "wheelbase": L}


def yaw_rate_gain(v: VehicleParams, tyre: TyreParams, speed_m_s: float) -> float:
    """Steady-state yaw rate per front road-wheel angle, ``r / delta = v / (L + K_us v^2)`` (1/s)."""
    lst = linear_single_track(v, tyre)
    return speed_m_s / (lst["wheelbase"] + lst["K_us"] * speed_m_s**2)


@dataclass
class VehicleState:
    """Vehicle states of ``n`` runs; arrays ``(n,)`` or ``(n, 4)`` (wheel order :data:`WHEELS`)."""

    x: FloatArray  # global position (m)
    y: FloatArray
    heading: FloatArray  # yaw angle psi (rad)
    vx: FloatArray  # CG velocity in body axes (m/s)
    vy: FloatArray
    yaw_rate: FloatArray  # r (rad/s)
    roll: FloatArray  # phi (rad), right side down positive
    roll_rate: FloatArray
    pitch: FloatArray  # theta (rad), nose down positive
    pitch_rate: FloatArray
    ax: FloatArray  # last body-axis accelerations (m/s^2)
    ay: FloatArray
    omega: FloatArray  # (n, 4) wheel spin (rad/s), forward positive
    deflection_long: FloatArray  # (n, 4) tyre contact deflection u (m)
    deflection_lat: FloatArray  # (n, 4) v (m)
    brake_pressure: FloatArray  # (n, 4) wheel-cylinder pressure (MPa)
    abs_active: FloatArray  # (n, 4) 1 while the ABS modulates that wheel, else 0
    gear: IntArray  # engaged gear, 1-based
    time_since_shift: FloatArray  # s
    tcs_factor: FloatArray  # integral state of the traction control's engine-torque factor, in [0, 1]
    steer_sw: FloatArray  # steering-wheel angle (rad)
    steer_rate: FloatArray  # rad/s
    throttle: FloatArray  # actual throttle position [0, 1]
    brake_pedal: FloatArray  # actual brake pedal [0, 1]

    @classmethod
    def at_rest(cls, n: int) -> VehicleState:
        """``n`` cars standing still, in first gear."""
        z = np.zeros(n)
        kw: dict[str, np.ndarray] = {}
        for f in fields(cls):
            if f.name in ("omega", "deflection_long", "deflection_lat", "brake_pressure", "abs_active"):
                kw[f.name] = np.zeros((n, 4))
            elif f.name == "gear":
                kw[f.name] = np.ones(n, dtype=np.int64)
            elif f.name == "tcs_factor":
                kw[f.name] = np.ones(n)
            elif f.name == "time_since_shift":
                kw[f.name] = np.full(n, 10.0)
            else:
                kw[f.name] = z.copy()
        return cls(**kw)  # type: ignore[arg-type]

    def take(self, index: npt.NDArray[np.int64] | npt.NDArray[np.bool_]) -> VehicleState:
        """The states of a subset of runs."""
        return VehicleState(**{f.name: getattr(self, f.name)[index].copy() for f in fields(self)})

    def put(self, index: npt.NDArray[np.int64] | npt.NDArray[np.bool_], other: VehicleState) -> None:
        """Overwrite the states of runs ``index`` with ``other``."""
        for f in fields(self):
            getattr(self, f.name)[index] = getattr(other, f.name)

    def finite(self) -> npt.NDArray[np.bool_]:
        """Per run: every state finite."""
        ok = np.ones(len(self.vx), dtype=bool)
        for f in fields(self):
            a = getattr(self, f.name)
            ok &= np.isfinite(a).reshape(len(ok), -1).all(axis=1)
        return ok

    def describe(self, i: int) -> str:
        """A one-line summary of run ``i``'s state for error messages."""
        return (
            f"x={self.x[i]:.1f} m y={self.y[i]:.1f} m heading={self.heading[i]:.2f} rad "
            f"vx={self.vx[i]:.2f} vy={self.vy[i]:.2f} m/s yaw_rate={self.yaw_rate[i]:.2f} rad/s "
            f"roll={self.roll[i]:.3f} pitch={self.pitch[i]:.3f} rad "
            f"omega={np.array2string(self.omega[i], precision=1)} rad/s gear={self.gear[i]}"
        )


@dataclass
class StepOutput:
    """Quantities of one step that become channels (SI)."""

    fx: FloatArray  # (n, 4) tyre forces in the wheel frame (N)
    fy: FloatArray
    mz: FloatArray
    fz: FloatArray
    kappa: FloatArray  # transient slip ratio
    alpha: FloatArray  # transient slip angle (rad)
    wheel_torque: FloatArray  # (n, 4) drive + brake torque at the wheel centre (N m), forward positive
    steer_torque: FloatArray  # (n,) My_SW (N m)
    road_wheel_angle: FloatArray  # (n, 2) front left/right (rad)
    engine_speed: FloatArray  # (n,) rad/s


def normal_loads(v: VehicleParams, geo: Geometry, s: VehicleState) -> FloatArray:
    """Wheel loads (N) from the static loads and the roll/pitch load transfer (module docstring)."""
    b, susp = v.body, v.suspension
    L = b.wheelbase_m
    ms_f = geo.sprung_mass * b.cg_to_rear_axle_m / L
    ms_r = geo.sprung_mass * b.cg_to_front_axle_m / L
    h_u = geo.unsprung_cg_height
    d_front = (
        susp.roll_stiffness_front_Nm_per_rad * s.roll
        + susp.roll_damping_front_Nms_per_rad * s.roll_rate
        + (ms_f * susp.roll_centre_height_front_m + b.unsprung_mass_front_kg * h_u) * s.ay
    ) / b.track_front_m
    d_rear = (
        susp.roll_stiffness_rear_Nm_per_rad * s.roll
        + susp.roll_damping_rear_Nms_per_rad * s.roll_rate
        + (ms_r * susp.roll_centre_height_rear_m + b.unsprung_mass_rear_kg * h_u) * s.ay
    ) / b.track_rear_m
    m_u = b.unsprung_mass_front_kg + b.unsprung_mass_rear_kg
    d_long = (
        susp.pitch_stiffness_Nm_per_rad * s.pitch + susp.pitch_damping_Nms_per_rad * s.pitch_rate - m_u * s.ax * h_u
    ) / L
    fz = np.empty((len(s.vx), 4))
    fz[:, FRONT_LEFT] = geo.fz_static[0] - d_front + 0.5 * d_long
    fz[:, FRONT_RIGHT] = geo.fz_static[1] + d_front + 0.5 * d_long
    fz[:, REAR_LEFT] = geo.fz_static[2] - d_rear - 0.5 * d_long
    fz[:, REAR_RIGHT] = geo.fz_static[3] + d_rear - 0.5 * d_long
    return np.maximum(fz, 0.0)


def contact_velocities(
    geo: Geometry, s: VehicleState, delta: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Wheel-centre velocities in each wheel's steered frame, ``(V_cx, V_cy)``, shape ``(n, 4)``."""
    vxw = s.vx[:, None] - s.yaw_rate[:, None] * geo.y[None, :]
    vyw = s.vy[:, None] + s.yaw_rate[:, None] * geo.x[None, :]
    c, sn = np.cos(delta), np.sin(delta)
    return vxw * c + vyw * sn, -vxw * sn + vyw * c


def low_speed_blend(speed: FloatArray, threshold: float) -> FloatArray:
    """1 at standstill falling to 0 at ``threshold`` (half-cosine), as MF-Tyre's low-speed damping."""
    u = clip(np.abs(speed) / threshold, 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(math.pi * u))


@dataclass(frozen=True)
class Model:
    """A vehicle, its tyre and the constants the step needs."""

    vehicle: VehicleParams
    tyre: TyreParams
    geo: Geometry
    mu_x_ref: float  # tyre's peak longitudinal friction at nominal load, lambda_mu = 1

    @classmethod
    def of(cls, vehicle: VehicleParams, tyre: TyreParams) -> Model:
        """Build the model (applies :func:`road_tyre`)."""
        t = road_tyre(tyre, vehicle.wheels.road_friction_isotropic)
        mu_x, _ = peak_friction(t, t.fnomin)
        return cls(vehicle, t, Geometry.of(vehicle, t), float(mu_x))


def step(
    model: Model,
    s: VehicleState,
    lambda_mu: FloatArray,
    throttle_cmd: FloatArray,
    pedal: FloatArray,
    dt: float,
    lambda_k: FloatArray | float = 1.0,
) -> StepOutput:
    """Advance ``s`` (in place) by ``dt`` seconds; returns the step's tyre forces and torques.

    ``throttle_cmd`` and ``pedal`` are the actuator positions for this step
    (after the driver's lags); ``lambda_mu`` (n, 4) is the friction scale
    under each wheel and ``lambda_k`` the road's scaling of the slip
    stiffnesses (:func:`~.tyre.slip_stiffness_scale`). The steering-wheel angle is ``s.steer_sw``.
    """
    v, tyre, geo = model.vehicle, model.tyre, model.geo
    body, wh, pt = v.body, v.wheels, v.powertrain
    n = len(s.vx)

    # --- steering and loads -------------------------------------------------------
    d_left, d_right = road_wheel_angles(s.steer_sw, v.steering, body.wheelbase_m, body.track_front_m)
    delta = np.zeros((n, 4))
    delta[:, FRONT_LEFT] = d_left
    delta[:, FRONT_RIGHT] = d_right
    fz = normal_loads(v, geo, s)

    # --- tyre kinematics and forces -------------------------------------------------
    v_cx, v_cy = contact_velocities(geo, s, delta)
    r_e = effective_rolling_radius(tyre, fz)
    r_loaded = tyre.unloaded_radius - fz / tyre.vertical_stiffness
    sigma_k, sigma_a = relaxation_lengths(tyre, fz)
    sigma_k = np.maximum(sigma_k, 0.02)
    sigma_a = np.maximum(sigma_a, 0.05)
    kappa = clip(s.deflection_long / sigma_k, -1.0, 1.5)
    alpha = np.arctan(s.deflection_lat / sigma_a)
    fx, fy, mz = tyre_forces(tyre, kappa, alpha, fz, lambda_mu=lambda_mu, lambda_k=lambda_k, vx=v_cx)
    v_sx = v_cx - s.omega * r_e  # longitudinal slip velocity (m/s)
    blend = low_speed_blend(v_cx, wh.low_speed_threshold_m_s)
    f_limit = model.mu_x_ref * lambda_mu * fz
    fx = clip(fx - wh.low_speed_damping_long_Ns_per_m * blend * v_sx, -f_limit, f_limit)
    fy = clip(fy - wh.low_speed_damping_lat_Ns_per_m * blend * v_cy, -f_limit, f_limit)
    m_rr = rolling_resistance_moment(tyre, fz, v_cx)

    # --- powertrain ------------------------------------------------------------------
    w_carrier = 0.5 * (s.omega[:, FRONT_LEFT] + s.omega[:, FRONT_RIGHT])
    kin_slip = (s.omega * r_e - v_cx) / np.maximum(np.abs(v_cx), wh.min_slip_speed_m_s)
    driven_slip = np.maximum(kin_slip[:, FRONT_LEFT], kin_slip[:, FRONT_RIGHT])
    throttle_eff = throttle_cmd * brk.tcs_factor(v.brakes, s.tcs_factor, driven_slip)
    g = ptr.gear_ratio(pt, s.gear)
    if v.brakes.tcs_enabled:
        # engine drag torque control (MSR): no engine braking while a driven wheel locks up
        dragging = np.minimum(kin_slip[:, FRONT_LEFT], kin_slip[:, FRONT_RIGHT]) < -v.brakes.tcs_slip_limit
        if dragging.any():
            w_turbine = np.maximum(g * w_carrier, pt.idle_speed_rad_s)
            zero_torque = ptr.throttle_for_torque(pt, w_turbine, np.zeros(n))
            throttle_eff = np.where(dragging, np.maximum(throttle_eff, zero_torque), throttle_eff)
    t_carrier, w_engine, locked = ptr.driveline_torque(pt, w_carrier, s.gear, throttle_eff)
    drive = np.zeros((n, 4))
    drive[:, FRONT_LEFT] = 0.5 * t_carrier
    drive[:, FRONT_RIGHT] = 0.5 * t_carrier

    # --- wheel spin (explicit part, before brakes) -----------------------------------
    t_ext = m_rr - r_loaded * fx  # tyre torques about the wheel axis (N m)
    i_w_f = geo.inertia[FRONT_LEFT]
    j_sum = 2.0 * i_w_f + np.where(locked, pt.engine_inertia_kgm2 * g * g, 0.0)
    dwc = (t_carrier + t_ext[:, FRONT_LEFT] + t_ext[:, FRONT_RIGHT]) / j_sum
    dwd = (t_ext[:, FRONT_LEFT] - t_ext[:, FRONT_RIGHT]) / i_w_f
    omega_free = s.omega.copy()
    omega_free[:, FRONT_LEFT] += dt * (dwc + 0.5 * dwd)
    omega_free[:, FRONT_RIGHT] += dt * (dwc - 0.5 * dwd)
    omega_free[:, 2:] += dt * t_ext[:, 2:] / geo.inertia[2:]

    # --- brakes: pressure (with ABS), then Coulomb torque with stick -----------------
    demand = brk.demand_pressures(v.brakes, pedal)
    s.brake_pressure, s.abs_active = brk.abs_pressures(
        v.brakes, demand, s.brake_pressure, s.abs_active, kin_slip, v_cx, dt
    )
    capacity = brk.torque_capacity(v.brakes, s.brake_pressure)
    # mobility (1/kg m^2) of each wheel to its own torque, and front cross-mobility
    m_self = np.empty((n, 4))
    m_self[:, :2] = (1.0 / j_sum + 0.5 / i_w_f)[:, None]
    m_self[:, 2:] = 1.0 / geo.inertia[2:]
    m_cross = 1.0 / j_sum - 0.5 / i_w_f
    brake_torque = -np.sign(omega_free) * np.minimum(capacity, np.abs(omega_free) / (m_self * dt))
    omega_new = omega_free + dt * m_self * brake_torque
    omega_new[:, FRONT_LEFT] += dt * m_cross * brake_torque[:, FRONT_RIGHT]
    omega_new[:, FRONT_RIGHT] += dt * m_cross * brake_torque[:, FRONT_LEFT]

    # --- body ------------------------------------------------------------------------
    c, sn = np.cos(delta), np.sin(delta)
    fxb = fx * c - fy * sn
    fyb = fx * sn + fy * c
    aero = v.aero
    drag = 0.5 * aero.air_density_kg_m3 * aero.drag_coefficient * aero.frontal_area_m2 * s.vx * np.abs(s.vx)
    m = body.mass_kg
    ax = (fxb.sum(axis=1) - drag) / m
    ay = fyb.sum(axis=1) / m
    mz_total = (geo.x[None, :] * fyb - geo.y[None, :] * fxb + mz).sum(axis=1)
    dr = mz_total / body.yaw_inertia_kgm2

    susp = v.suspension
    k_phi = susp.roll_stiffness_front_Nm_per_rad + susp.roll_stiffness_rear_Nm_per_rad
    c_phi = susp.roll_damping_front_Nms_per_rad + susp.roll_damping_rear_Nms_per_rad
    ms = geo.sprung_mass
    ddphi = (
        ms * ay * geo.roll_arm + ms * G * geo.roll_arm * np.sin(s.roll) - k_phi * s.roll - c_phi * s.roll_rate
    ) / body.roll_inertia_sprung_kgm2
    ddtheta = (
        -ms * ax * geo.sprung_cg_height
        + ms * G * geo.sprung_cg_height * np.sin(s.pitch)
        - susp.pitch_stiffness_Nm_per_rad * s.pitch
        - susp.pitch_damping_Nms_per_rad * s.pitch_rate
    ) / body.pitch_inertia_sprung_kgm2

    # semi-implicit Euler: velocities, then positions with the new velocities
    s.vx = s.vx + dt * (ax + s.yaw_rate * s.vy)
    s.vy = s.vy + dt * (ay - s.yaw_rate * s.vx)
    s.yaw_rate = s.yaw_rate + dt * dr
    s.roll_rate = s.roll_rate + dt * ddphi
    s.pitch_rate = s.pitch_rate + dt * ddtheta
    s.roll = s.roll + dt * s.roll_rate
    s.pitch = s.pitch + dt * s.pitch_rate
    s.heading = s.heading + dt * s.yaw_rate
    ch, sh = np.cos(s.heading), np.sin(s.heading)
    s.x = s.x + dt * (s.vx * ch - s.vy * sh)
    s.y = s.y + dt * (s.vx * sh + s.vy * ch)
    s.omega = omega_new
    s.ax, s.ay = ax, ay

    # tyre deflections: implicit in the decay term, slip velocity with the new wheel speed
    v_reg = np.maximum(np.abs(v_cx), wh.min_slip_speed_m_s)
    s.deflection_long = (s.deflection_long + dt * (omega_new * r_e - v_cx)) / (1.0 + dt * v_reg / sigma_k)
    s.deflection_lat = (s.deflection_lat - dt * v_cy) / (1.0 + dt * v_reg / sigma_a)
    # a sliding contact patch cannot deflect further than where the force saturates
    s.deflection_long = clip(s.deflection_long, -1.0 * sigma_k, 1.5 * sigma_k)
    s.deflection_lat = clip(s.deflection_lat, -3.0 * sigma_a, 3.0 * sigma_a)

    # --- gearbox and traction control -------------------------------------------------
    new_gear = ptr.select_gear(pt, s.gear, w_carrier, throttle_cmd, s.time_since_shift)
    s.time_since_shift = np.where(new_gear != s.gear, 0.0, s.time_since_shift + dt)
    s.gear = new_gear
    s.tcs_factor = brk.tcs_integral(v.brakes, s.tcs_factor, driven_slip, dt)

    # --- steering-wheel torque ----------------------------------------------------------
    m_kl, m_kr = kingpin_moments(fx[:, :2], fy[:, :2], mz[:, :2], v.steering)
    my_sw = steering_wheel_torque(m_kl, m_kr, s.steer_rate, v.steering)

    return StepOutput(
        fx=fx, fy=fy, mz=mz, fz=fz, kappa=kappa, alpha=alpha,
        wheel_torque=drive + brake_torque, steer_torque=my_sw,
        road_wheel_angle=delta[:, :2], engine_speed=w_engine,
    )


def steady_state(model: Model, speed_m_s: FloatArray, drive_force_n: FloatArray | None = None) -> VehicleState:
    """Cars driving straight at ``speed_m_s``, wheels rolling freely, in the cruise gear.

    With ``drive_force_n`` (total traction force holding the speed, N) the front
    tyres start with the slip that transmits it and the rear tyres with the slip
    that balances their rolling resistance (linear range, ``kappa = Fx / K_x``),
    so the run starts without a transient.
    """
    speed = np.asarray(speed_m_s, dtype=np.float64)
    n = len(speed)
    s = VehicleState.at_rest(n)
    s.vx = speed.copy()
    fz = model.geo.fz_static
    r_e = effective_rolling_radius(model.tyre, fz)
    kappa = np.zeros((n, 4))
    if drive_force_n is not None:
        k_x = longitudinal_stiffness(model.tyre, fz)
        m_rr = rolling_resistance_moment(model.tyre, fz, np.ones(4))  # sign for forward rolling
        r_l = model.tyre.unloaded_radius - fz / model.tyre.vertical_stiffness
        moving = speed > 0.5
        kappa[:, :2] = np.where(moving, 0.5 * np.asarray(drive_force_n), 0.0)[:, None] / k_x[None, :2]
        kappa[:, 2:] = np.where(moving[:, None], (m_rr[2:] / r_l[2:] / k_x[2:])[None, :], 0.0)
    sigma_k, _ = relaxation_lengths(model.tyre, fz)
    s.deflection_long = kappa * sigma_k[None, :]
    s.omega = speed[:, None] * (1.0 + kappa) / r_e[None, :]
    s.gear = ptr.cruise_gear(model.vehicle.powertrain, s.omega[:, 0])
    return s
