"""Vehicle dynamics: body, roll and pitch with load transfer, four wheel spins, transient tyre slip.

State (:class:`VehicleState`) is a set of named arrays over runs: shape
``(n,)`` for the body and ``(n, 4)`` for the wheels, in the CarSim wheel order
:data:`WHEELS` = L1 (front left), R1 (front right), L2 (rear left), R2 (rear
right). Axes ISO 8855: x forward, y left, z up; yaw positive to the left, roll
positive with the right side down, pitch positive nose down.

Equations (one fixed step ``dt`` of semi-implicit Euler: velocities first,
then positions with the new velocities):

Body, planar (Rajamani 2012, sec. 2.2 / 8.2; Gillespie 1992, ch. 6), on a road
plane inclined by ``grade`` and ``bank`` (:func:`road_gravity` gives gravity's
components ``g_x``, ``g_y`` along the body axes and ``g_n`` normal to the road)::

    m (dvx/dt - r vy) = sum Fx_b,i - 1/2 rho Cd A vx |vx| + m g_x
    m (dvy/dt + r vx) = sum Fy_b,i + m g_y
    Iz dr/dt          = sum (x_i Fy_b,i - y_i Fx_b,i + Mz_i)

with tyre forces rotated from each wheel's steered frame into the body frame,
``Fx_b = Fx cos(delta) - Fy sin(delta)``, ``Fy_b = Fx sin(delta) + Fy cos(delta)``.
``ax = dvx/dt - r vy`` and ``ay = dvy/dt + r vx`` (``s.ax``, ``s.ay``) are the
kinematic accelerations of the CG in body axes (the ``Ax_SM`` / ``Ay_SM``
channels); an accelerometer fixed to the road plane feels the specific force
``ax - g_x``, ``ay - g_y`` (on a flat road the same), and one fixed to the body
also the components of ``g`` from the body's roll and pitch relative to the
road, ``s.roll`` and ``s.pitch`` (absolute roll ``roll + bank``, absolute pitch
``pitch - grade``, with this module's sign conventions).

Roll and pitch of the sprung mass (Gillespie 1992, sec. 8.3 and 5.4), driven by
the specific forces (what the suspension feels)::

    Ix phi''   = m_s (ay - g_y) h' + m_s g_n h' sin(phi) - K_phi phi - C_phi phi'
    Iy theta'' = -m_s (ax - g_x) h_s + m_s g_n h_s sin(theta) - K_theta theta - C_theta theta'

(``h'`` sprung-CG height above the roll axis, ``h_s`` sprung-CG height; the
pitch centre is taken at the ground). Load transfer follows the suspension
moments plus the roll-centre (geometric) and unsprung parts::

    dFz_lat,axle = (K_phi,axle phi + C_phi,axle phi' + m_s,axle a_y h_rc,axle + m_u,axle a_y h_u) / t_axle
    dFz_long     = (K_theta theta + C_theta theta' - m_u a_x h_u) / L

with the specific forces ``a_x = ax - g_x``, ``a_y = ay - g_y``; right wheels
gain ``dFz_lat``, front wheels gain ``dFz_long / 2`` each, and the static loads
scale with ``g_n / g``. In steady state the total transfers are the familiar
``m a_y h / t`` and ``m a_x h / L`` (on a grade at rest ``m g sin(theta) h / L``
off the front axle uphill). ``ax``, ``ay`` are those of the previous step (1 ms lag).

Wheels: ``I_w dw/dt = T_drive - r_l Fx + M_y,rr - T_brake``. The drive layout
(:class:`~.powertrain.DriveLayout`: front, rear or all four wheels) gives each
wheel the share ``s_i`` of the torque at the differential carrier (open
differentials), and the carrier turns at ``w_c = sum_i s_i w_i``. With the
lock-up clutch closed (always, for an electric motor) the engine (motor)
inertia ``I_e`` turns with the carrier, ``J_c = I_e g^2``, which couples the
driven wheels::

    (diag(I_w) + J_c s s^T) dw/dt = s T_c + T_ext,     T_ext = M_y,rr - r_l Fx

solved in closed form by the Sherman-Morrison formula (for front-wheel drive
this is the sum and difference modes of the front axle,
``(2 I_w + I_e g^2) dw_c/dt = g eta T_e + sum (M_y,rr - r_l Fx)``).

Brake torque is Coulomb friction on the disc: it opposes spin and, when it
could stop the wheel within the step, holds it at rest (stick), with each
wheel's mobility from the same mass matrix.

Control unit (what a production ABS/ESC unit computes, from what it can
measure: wheel speeds with the calibrated rolling radius, yaw rate,
accelerations, steering angle, pedals): the vehicle-speed estimate
(:func:`~.brakes.estimate_speed`), the estimated slip of each wheel against it
(used by the ABS, EBD, traction and drag-torque control and the regenerative
blending; never the true slip), and every ``esc.update_period_s`` the slower
loop: the friction estimate (max-hold of the measured acceleration, which also
sets the ABS thresholds), the sideslip estimate, the stability control
(:mod:`.esc`) and the gearbox's shift decision.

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

from . import _control_kernels, _kernels
from . import brakes as brk
from . import esc as esc_law
from . import powertrain as ptr
from .steering import friction_sign, road_wheel_angles, steering_constants
from .tyre import (
    _ZERO,
    ROLLING_SIGN_SPEED_M_S,
    TyreParams,
    _rolling_resistance_flat,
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
FRONT_WHEELS = np.array([True, True, False, False])  # per wheel of WHEELS: on the front (steered) axle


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
    load_transfer: FloatArray  # (6, 4) wheel-load change per (roll, roll rate, a_y, pitch, pitch rate, a_x)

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
        return cls(x, y, inertia, fz, m_s, h_s, h_s - h_ra, h_u, _load_transfer(v, m_s, h_u))


def _load_transfer(v: VehicleParams, m_s: float, h_u: float) -> FloatArray:
    """The matrix of :func:`normal_loads`: wheel-load change (N) per unit of each state (module docstring).

    Rows: roll, roll rate, lateral specific force, pitch, pitch rate, longitudinal specific force;
    columns: L1 R1 L2 R2. Right wheels gain the lateral transfer, front wheels half the longitudinal one.
    """
    b, susp = v.body, v.suspension
    L = b.wheelbase_m
    ms_f = m_s * b.cg_to_rear_axle_m / L
    ms_r = m_s * b.cg_to_front_axle_m / L
    m_u = b.unsprung_mass_front_kg + b.unsprung_mass_rear_kg
    front = np.array([
        susp.roll_stiffness_front_Nm_per_rad, susp.roll_damping_front_Nms_per_rad,
        ms_f * susp.roll_centre_height_front_m + b.unsprung_mass_front_kg * h_u, 0.0, 0.0, 0.0,
    ]) / b.track_front_m
    rear = np.array([
        susp.roll_stiffness_rear_Nm_per_rad, susp.roll_damping_rear_Nms_per_rad,
        ms_r * susp.roll_centre_height_rear_m + b.unsprung_mass_rear_kg * h_u, 0.0, 0.0, 0.0,
    ]) / b.track_rear_m
    longitudinal = np.array([
        0.0, 0.0, 0.0, susp.pitch_stiffness_Nm_per_rad, susp.pitch_damping_Nms_per_rad, -m_u * h_u,
    ]) / L
    side = {FRONT_LEFT: -front, FRONT_RIGHT: front, REAR_LEFT: -rear, REAR_RIGHT: rear}
    half = {FRONT_LEFT: 0.5, FRONT_RIGHT: 0.5, REAR_LEFT: -0.5, REAR_RIGHT: -0.5}
    return np.stack([side[w] + half[w] * longitudinal for w in range(4)], axis=1)


def linear_single_track(
    v: VehicleParams, tyre: TyreParams, lambda_k: float = 1.0, lambda_mu: float = 1.0,
    lateral_acceleration: float = 0.0,
) -> dict[str, float]:
    """Linear single-track ("bicycle") model of ``v`` (Rajamani 2012, sec. 2.3; Gillespie eq. 6.15).

    Axle cornering stiffnesses are twice the tyre's at the static wheel loads,
    on a road with the friction law's factors ``lambda_k`` (slip stiffness) and
    ``lambda_mu`` (friction) (:mod:`.friction`; 1 = the tyre file's dry road).
    Returns ``C_f``, ``C_r`` (N/rad), the understeer gradient ``K_us``
    (rad s^2/m^2, i.e. rad per m/s^2 of lateral acceleration) in
    ``delta = (L + K_us v^2) / R``, and the characteristic speed when understeering.

    Also returned: the tyres' pneumatic trails ``t_p_f``, ``t_p_r`` (m, from
    the aligning stiffness ``-dMz/dalpha`` over the cornering stiffness at the
    static loads), the aligning-torque understeer ``K_us_aligning`` and
    ``K_us_total = K_us + K_us_aligning``. With the aligning moments in the
    yaw balance (``a F_f - b F_r + M_zf + M_zr = 0``, ``M_z = -t_p F``) the
    axle forces are ``F_f = m a_y (b + t_p,r) / L'`` and
    ``F_r = m a_y (a - t_p,f) / L'`` with ``L' = L - t_p,f + t_p,r``, so::

        K_us_total = m / L' ((b + t_p,r) / C_f - (a - t_p,f) / C_r)

    which for equal trails is the classic gradient plus Gillespie's (1992,
    ch. 6, aligning-torque understeer) ``m t_p / L (1 / C_f + 1 / C_r)``.

    The simulator has no steering compliance, so this is the only term it adds
    to the classic gradient; its steady-state gradient is compared with
    ``K_us_total`` (tests/simulator/test_dynamics.py).

    With ``lateral_acceleration`` (m/s^2) the axle cornering stiffnesses are
    the sums of the two wheels' at the steady-state loads of that lateral
    acceleration (roll angle ``phi = m_s a_y h' / (K_phi - m_s g h')`` and the
    load transfer of :func:`normal_loads`): the tyres' load sensitivity makes
    the axle with the larger load transfer lose stiffness (Gillespie 1992,
    ch. 6, lateral-load-transfer understeer); the gradient returned is then
    the secant ``(delta - L/R) / a_y`` of that quasi-static single-track
    model. 0 (default) is the classic linear model.
    """
    geo = Geometry.of(v, tyre)
    b = v.body
    fz = geo.fz_static[None, :]
    if lateral_acceleration:
        st = VehicleState.at_rest(1)
        st.ay = np.array([lateral_acceleration])
        susp = v.suspension
        k_phi = susp.roll_stiffness_front_Nm_per_rad + susp.roll_stiffness_rear_Nm_per_rad
        st.roll = st.ay * geo.sprung_mass * geo.roll_arm / (k_phi - geo.sprung_mass * G * geo.roll_arm)
        fz = normal_loads(v, geo, st)
    c_wheel = np.asarray(cornering_stiffness(tyre, fz[0]), dtype=np.float64) * lambda_k
    c_f = float(c_wheel[FRONT_LEFT] + c_wheel[FRONT_RIGHT])
    c_r = float(c_wheel[REAR_LEFT] + c_wheel[REAR_RIGHT])
    m, a, bb, L = b.mass_kg, b.cg_to_front_axle_m, b.cg_to_rear_axle_m, b.wheelbase_m
    k_us = m / L * (bb / c_f - a / c_r)
    v_char = math.sqrt(L / k_us) if k_us > 0 else math.inf
    t_f, t_r = (pneumatic_trail(tyre, float(geo.fz_static[i]), lambda_k=lambda_k, lambda_mu=lambda_mu)
                for i in (FRONT_LEFT, REAR_LEFT))
    l_eff = L - t_f + t_r
    k_total = m / l_eff * ((bb + t_r) / c_f - (a - t_f) / c_r)
    k_at = k_total - k_us
    return {"C_f": c_f, "C_r": c_r, "K_us": k_us, "v_char": v_char, "wheelbase": L,
            "t_p_f": t_f, "t_p_r": t_r, "K_us_aligning": k_at, "K_us_total": k_total}


def pneumatic_trail(tyre: TyreParams, fz: float, alpha: float = 1e-3, lambda_k: float = 1.0,
                    lambda_mu: float = 1.0) -> float:
    """Pneumatic trail at small slip angles, ``t_p = -(dMz/dalpha) / (dFy/dalpha)`` (m), central differences."""
    a = np.array([-alpha, alpha])
    _, fy, mz = tyre_forces(tyre, np.zeros(2), a, np.full(2, fz), lambda_k=lambda_k, lambda_mu=lambda_mu)
    return float(-(mz[1] - mz[0]) / (fy[1] - fy[0]))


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
    abs_slip_allowance: FloatArray  # (n, 4) ABS peak search: release slip added to the thresholds (brakes.abs_control)
    abs_pressure_trend: FloatArray  # (n, 4) ABS peak search: low-passed rate of the wheel pressure (MPa/s)
    abs_search_direction: FloatArray  # (n, 4) ABS peak search: +1 toward more slip, -1 toward less
    gear: IntArray  # engaged gear, 1-based
    time_since_shift: FloatArray  # s
    tcs_factor: FloatArray  # integral state of the traction control's engine-torque factor, in [0, 1]
    steer_sw: FloatArray  # steering-wheel angle (rad)
    steer_rate: FloatArray  # rad/s
    throttle: FloatArray  # actual throttle position [0, 1]
    brake_pedal: FloatArray  # actual brake pedal [0, 1]
    speed_estimate: FloatArray  # control unit's vehicle-speed estimate (m/s, brakes.estimate_speed)
    friction_estimate: FloatArray  # ESC's max-hold of the measured acceleration (units of g)
    sideslip_estimate: FloatArray  # ESC's integrated sideslip (rad)
    yaw_rate_reference: FloatArray  # ESC's linear reference yaw rate after its lag, before the friction bound (rad/s)
    yaw_rate_error: FloatArray  # ESC's last yaw-rate error r - r_ref (rad/s)
    esc_active: FloatArray  # 1 while the ESC brakes a wheel, else 0
    esc_moment: FloatArray  # ESC's yaw-moment demand of its last cycle (N m, positive to the left)
    esc_clock: FloatArray  # time since the last cycle of the control unit's slow loop (s)
    regen_inhibit: FloatArray  # 1 from an ABS intervention on a driven wheel until the brake pedal is released
    regen_demand: FloatArray  # (n, 4) driver's brake demand (MPa) as the regenerative blending sees it (lagged)

    @classmethod
    def at_rest(cls, n: int) -> VehicleState:
        """``n`` cars standing still, in first gear."""
        z = np.zeros(n)
        kw: dict[str, np.ndarray] = {}
        for f in fields(cls):
            if f.name in ("omega", "deflection_long", "deflection_lat", "brake_pressure", "abs_active", "regen_demand",
                          "abs_slip_allowance", "abs_pressure_trend"):
                kw[f.name] = np.zeros((n, 4))
            elif f.name == "abs_search_direction":
                kw[f.name] = np.ones((n, 4))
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
    engine_speed: FloatArray  # (n,) engine or motor speed (rad/s)
    motor_torque: FloatArray  # (n,) engine or motor shaft torque (N m; an electric motor's is negative when regenerating)
    regen_torque: FloatArray  # (n, 4) brake-pedal regeneration replacing friction braking (N m, >= 0); 0 for combustion
    battery_power: FloatArray  # (n,) electric: power from the battery (W, negative = charging); 0 for combustion
    esc_moment: FloatArray  # (n,) ESC yaw-moment demand (N m, positive to the left)


def normal_loads(
    v: VehicleParams,
    geo: Geometry,
    s: VehicleState,
    gravity: tuple[FloatArray | float, FloatArray | float, FloatArray | float] = (0.0, 0.0, G),
) -> FloatArray:
    """Wheel loads (N) from the static loads and the roll/pitch load transfer (module docstring).

    ``gravity`` = ``(g_x, g_y, g_n)`` are the components of gravity along the
    body x and y axes and normal to the road (:func:`road_gravity`); the static
    loads scale with ``g_n / g`` and the load transfer follows the specific
    forces ``s.ax - g_x``, ``s.ay - g_y`` (what the suspension feels).
    """
    g_x, g_y, g_n = gravity
    states = np.stack([s.roll, s.roll_rate, s.ay - g_y, s.pitch, s.pitch_rate, s.ax - g_x], axis=1)
    n = states.shape[0]
    fz = np.empty((n, 4))
    # the static loads scaled by g_n / g (none on a flat road); products summed in row order (_kernels)
    _kernels.normal_loads_2d(geo.fz_static, _load_scale(g_n, n), states, geo.load_transfer, fz)
    return fz


def contact_velocities(
    geo: Geometry, s: VehicleState, delta: FloatArray,
    cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Wheel-centre velocities in each wheel's steered frame, ``(V_cx, V_cy)``, shape ``(n, 4)``.

    ``cos_sin`` = ``(cos(delta), sin(delta))`` if already computed.
    """
    c, sn = (np.cos(delta), np.sin(delta)) if cos_sin is None else cos_sin
    shape = np.broadcast_shapes(np.shape(c), (len(s.vx), 4))
    v_cx, v_cy = np.empty(shape), np.empty(shape)
    _kernels.contact_velocities_2d(s.vx, s.vy, s.yaw_rate, geo.x, geo.y, _per_wheel(c, shape[0]),
                                   _per_wheel(sn, shape[0]), v_cx, v_cy)
    return v_cx, v_cy


def road_gravity(
    grade: FloatArray | float, bank: FloatArray | float
) -> tuple[FloatArray | float, FloatArray | float, FloatArray | float]:
    """Gravity in the road-fixed body axes: ``(g_x, g_y, g_n)`` (m/s^2).

    The car stands on a plane inclined by ``grade`` (rad, positive uphill along
    the car's heading) and by ``bank`` (rad, positive when the road's left side
    is higher). With gravity ``-g`` along the vertical, rotated into the road
    plane (pitch by the grade, then roll by the bank; Gillespie 1992, ch. 4,
    for the grade force; Rajamani 2012, ch. 2, for the bank angle)::

        g_x = -g sin(grade)                 (uphill pulls the car back)
        g_y = -g cos(grade) sin(bank)       (left side higher pulls it right)
        g_n =  g cos(grade) cos(bank)       (presses it onto the road)

    On a flat road (both exactly 0) the result is ``(0.0, 0.0, g)`` as plain
    floats, so the step reduces bit for bit to the flat-road equations.
    """
    if isinstance(grade, float) and isinstance(bank, float) and grade == 0.0 and bank == 0.0:
        return 0.0, 0.0, G
    c_grade = np.cos(grade)
    return -G * np.sin(grade), -G * c_grade * np.sin(bank), G * c_grade * np.cos(bank)


def low_speed_blend(speed: FloatArray, threshold: float) -> FloatArray:
    """1 at standstill falling to 0 at ``threshold`` (half-cosine), as MF-Tyre's low-speed damping."""
    v = np.asarray(speed, dtype=np.float64)
    out = np.empty(v.shape)
    _kernels.low_speed_blend_flat(np.ascontiguousarray(v).reshape(-1), float(threshold), out.reshape(-1))
    return out


def _per_run(x: FloatArray | float, n: int) -> FloatArray:
    """A float or an (n,) array as a contiguous (n,) float array (no copy if it is one)."""
    if isinstance(x, np.ndarray) and x.shape == (n,) and x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    if isinstance(x, float):
        return np.full(n, x)
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)))


def _per_wheel(x: FloatArray | float, n: int) -> FloatArray:
    """A float or an array broadcastable to (n, 4) as a contiguous (n, 4) float array (no copy if it is one)."""
    if isinstance(x, np.ndarray) and x.shape == (n, 4) and x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    if isinstance(x, float):
        return np.full((n, 4), x)
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (n, 4)))


@dataclass(frozen=True)
class _StepConstants:
    """Per model and step size: the constant arguments of the compiled stages of :func:`step`."""

    tyre: np.ndarray  # the tyre's record (_kernels.tyre_record)
    tyre_stage: FloatArray  # consts of _kernels.tyre_stage
    body: FloatArray  # consts of _kernels.body_stage
    slips: FloatArray  # consts of _control_kernels.wheel_slips
    undriven_start: int
    undriven_stop: int
    driven_start: int  # driven wheels: columns driven_start .. driven_stop - 1
    driven_stop: int


def _step_constants(model: Model, dt: float) -> _StepConstants:
    """The :class:`_StepConstants` of ``model`` and ``dt`` (built once per model and step size)."""
    return _control_kernels.per_object(model, f"step {dt!r}", lambda m: _build_step_constants(m, dt))


def _build_step_constants(model: Model, dt: float) -> _StepConstants:
    v = model.vehicle
    body, wh, susp, aero = v.body, v.wheels, v.suspension, v.aero
    und = model.drive.undriven_cols
    return _StepConstants(
        _kernels.tyre_record(model.tyre),
        np.array([0.02, 0.05, model.mu_x_ref, wh.low_speed_damping_long_Ns_per_m,
                  wh.low_speed_damping_lat_Ns_per_m, wh.low_speed_threshold_m_s]),
        np.array([dt, 0.5 * aero.air_density_kg_m3 * aero.drag_coefficient * aero.frontal_area_m2, body.mass_kg,
                  body.yaw_inertia_kgm2,
                  susp.roll_stiffness_front_Nm_per_rad + susp.roll_stiffness_rear_Nm_per_rad,
                  susp.roll_damping_front_Nms_per_rad + susp.roll_damping_rear_Nms_per_rad,
                  model.geo.sprung_mass, model.geo.roll_arm, body.roll_inertia_sprung_kgm2,
                  model.geo.sprung_cg_height, susp.pitch_stiffness_Nm_per_rad, susp.pitch_damping_Nms_per_rad,
                  body.pitch_inertia_sprung_kgm2, wh.min_slip_speed_m_s]),
        np.concatenate([brk.estimate_constants(v.brakes), [brk.FREE_PRESSURE_MPA, wh.min_slip_speed_m_s]]),
        und.start or 0, und.stop or 0, *_column_range(model.drive.driven_cols),
    )


def _column_range(cols: slice) -> tuple[int, int]:
    """(first, stop) of a contiguous slice of the four wheel columns."""
    first, stop, step = cols.indices(len(WHEELS))
    if step != 1 or stop <= first:
        raise ValueError(f"dynamics: driven wheel columns {cols!r} are not a contiguous non-empty range")
    return first, stop


def _load_scale(g_n: FloatArray | float, n: int) -> FloatArray:
    """``g_n / g`` per run for the static loads, or an empty array on a flat road (loads unscaled)."""
    if isinstance(g_n, float) and g_n == G:
        return np.empty(0)
    return _per_run(np.asarray(g_n) / G, n)


@dataclass(frozen=True)
class Model:
    """A vehicle, its tyre and the constants the step needs."""

    vehicle: VehicleParams
    tyre: TyreParams
    geo: Geometry
    mu_x_ref: float  # tyre's peak longitudinal friction at nominal load, lambda_mu = 1
    drive: ptr.DriveLayout  # driven wheels and their torque shares
    r_nominal: FloatArray  # (4,) effective rolling radius at the static loads: the control unit's calibration (m)
    brake_gains: FloatArray  # (4,) brake torque per MPa (N m / MPa)
    esc: esc_law.EscConstants  # the stability control's reference model and brake lever arms
    share_over_inertia: FloatArray  # (4,) share_i / I_i of the driveline's mass matrix (1/(kg m^2))
    share_sq_over_inertia: float  # sum share_i^2 / I_i
    overall_ratios: FloatArray  # gearbox times final drive per gear (index gear - 1)

    @classmethod
    def of(cls, vehicle: VehicleParams, tyre: TyreParams) -> Model:
        """Build the model (applies :func:`road_tyre`)."""
        t = road_tyre(tyre, vehicle.wheels.road_friction_isotropic)
        mu_x, _ = peak_friction(t, t.fnomin)
        geo = Geometry.of(vehicle, t)
        drive = ptr.drive_layout(vehicle.powertrain)
        r_nom = np.asarray(effective_rolling_radius(t, geo.fz_static), dtype=np.float64)
        r_loaded = t.unloaded_radius - geo.fz_static / t.vertical_stiffness
        b = vehicle.body
        lst = linear_single_track(vehicle, t)
        esc_c = esc_law.esc_constants(
            lst["K_us"], b.wheelbase_m, (0.5 * b.track_front_m, 0.5 * b.track_rear_m),
            (float(r_loaded[FRONT_LEFT]), float(r_loaded[REAR_LEFT])), vehicle.brakes,
        )
        soi = drive.share / geo.inertia
        pt = vehicle.powertrain
        return cls(vehicle, t, geo, float(mu_x), drive, r_nom, brk.torque_capacity(vehicle.brakes, np.ones(4)),
                   esc_c, soi, float((drive.share * soi).sum()),
                   np.asarray(pt.gear_ratios, dtype=np.float64) * pt.final_drive_ratio)

    def carrier_speed(self, omega: FloatArray) -> FloatArray:
        """Speed of the powertrain's output (rad/s) for wheel spins ``(n, 4)`` (:func:`~.powertrain.carrier_speed`)."""
        return ptr.carrier_speed(self.drive, omega)


def step(
    model: Model,
    s: VehicleState,
    lambda_mu: FloatArray,
    throttle_cmd: FloatArray,
    pedal: FloatArray,
    dt: float,
    lambda_k: FloatArray | float = 1.0,
    grade: FloatArray | float = 0.0,
    bank: FloatArray | float = 0.0,
) -> StepOutput:
    """Advance ``s`` (in place) by ``dt`` seconds; returns the step's tyre forces and torques.

    ``throttle_cmd`` and ``pedal`` are the actuator positions for this step
    (after the driver's lags); ``lambda_mu`` (n, 4) is the friction scale
    under each wheel and ``lambda_k`` the road's scaling of the slip
    stiffnesses (:func:`~.tyre.slip_stiffness_scale`). The steering-wheel angle is ``s.steer_sw``.
    ``grade`` and ``bank`` (rad, float or (n,)) are the road's inclination under
    the car (:func:`road_gravity`): gravity enters the body's equations of
    motion, the wheel loads and the roll and pitch moments.
    """
    v, tyre, geo = model.vehicle, model.tyre, model.geo
    body, pt, br, esc_p = v.body, v.powertrain, v.brakes, v.esc
    lay = model.drive
    n = len(s.vx)

    # --- steering and loads -------------------------------------------------------
    d_left, d_right = road_wheel_angles(s.steer_sw, v.steering, body.wheelbase_m, body.track_front_m)
    delta = np.zeros((n, 4))
    delta[:, FRONT_LEFT] = d_left
    delta[:, FRONT_RIGHT] = d_right
    cos_d, sin_d = np.cos(delta), np.sin(delta)
    gravity = road_gravity(grade, bank)
    g_x, g_y, g_n = gravity

    # --- loads, tyre kinematics and forces (compiled: _kernels.tyre_stage) -----------
    const = _step_constants(model, dt)
    g_x_n, g_y_n = _per_run(g_x, n), _per_run(g_y, n)
    stage = np.empty((13, n, 4))
    _kernels.tyre_stage(
        const.tyre, const.tyre_stage, geo.x, geo.y, geo.fz_static, geo.load_transfer, _load_scale(g_n, n),
        g_x_n, g_y_n, s.vx, s.vy, s.yaw_rate, s.roll, s.roll_rate, s.pitch, s.pitch_rate, s.ax, s.ay,
        s.omega, s.deflection_long, s.deflection_lat, cos_d, sin_d,
        _per_wheel(lambda_mu, n), _per_wheel(lambda_k, n), stage,
    )
    fz, v_cx, v_cy, r_e, r_loaded, sigma_k, sigma_a, kappa, alpha, fx, fy, mz, v_sx = stage
    m_rr = np.empty((n, 4))  # rolling resistance moment (tyre.rolling_resistance_moment, no Fx or camber term)
    _rolling_resistance_flat(tyre, fz.reshape(-1), v_cx.reshape(-1), ROLLING_SIGN_SPEED_M_S, _ZERO, _ZERO, False,
                             m_rr.reshape(-1))

    # --- control unit: speed estimate, estimated slips (compiled: wheel_slips), stability control ----
    # each wheel speed (calibrated radius) as a forward speed of the CG (steering angle, yaw rate, sideslip
    # estimate); braking or coasting: no drive torque asked for (or the brake pedal pressed)
    v_ref, ref_w, slip = np.empty(n), np.empty((n, 4)), np.empty((n, 4))
    _control_kernels.wheel_slips(
        const.slips, model.r_nominal, geo.x, geo.y, s.omega, s.yaw_rate, s.sideslip_estimate, s.speed_estimate,
        s.ax, _per_run(pedal, n), _per_run(throttle_cmd, n), cos_d, sin_d, s.brake_pressure, s.abs_active,
        const.undriven_start, const.undriven_stop, dt, v_ref, ref_w, slip,
    )
    s.speed_estimate = v_ref
    s.esc_clock = s.esc_clock + dt
    cycle = bool(s.esc_clock[0] >= esc_p.update_period_s - 0.5 * dt)
    if cycle:
        _control_cycle(model, s, v_ref, 0.5 * (d_left + d_right))
    esc_on = s.esc_active > 0.5
    esc_any = bool(esc_on.any())
    if esc_p.enabled and esc_any:
        throttle_cmd = throttle_cmd * esc_law.engine_factor(esc_p, s.esc_moment)

    # --- powertrain ------------------------------------------------------------------
    release, reapply = brk.abs_thresholds(br, G * s.friction_estimate)
    w_carrier = (s.omega * lay.share).sum(axis=1)
    # the largest driven-wheel slip, the throttle after the traction control (brk.tcs_factor) and its next
    # integral state (brk.tcs_integral, stored after the step), and the drag-torque control (MSR): no engine
    # braking / coast regeneration while a driven wheel locks up (compiled: traction_rows)
    driven_slip, throttle_eff, tcs_next, dragging = np.empty(n), np.empty(n), np.empty(n), np.empty(n, dtype=bool)
    _control_kernels.traction_rows(brk.tcs_constants(br), slip, const.driven_start, const.driven_stop,
                                   _per_run(throttle_cmd, n), _per_run(s.tcs_factor, n), dt, throttle_eff, driven_slip, tcs_next,
                                   dragging)
    demand = brk.demand_pressures(br, pedal, proportioning=not br.ebd_enabled)
    g = model.overall_ratios[s.gear - 1]
    if v.motor is not None:
        # regeneration stops at the first ABS action on a driven wheel (or a driven wheel past the ABS
        # release slip) and stays off until the brake pedal is released
        driven_slips = slip[:, lay.driven_cols]
        slipping = (driven_slips.min(axis=1) < -release[:, 0]) | (s.abs_active[:, lay.driven_cols].max(axis=1) > 0.5)
        s.regen_inhibit = np.where(pedal > 0.02, np.maximum(s.regen_inhibit, slipping), 0.0)
        fade = ptr.regen_fade(v.motor, v_ref) * ~((s.regen_inhibit > 0.5) | esc_on | dragging)
        # the blending follows the driver's demand through the same lag as the hydraulics
        s.regen_demand = brk.follow_pressure(br, s.regen_demand, demand, dt)
        t_carrier, w_engine, t_motor, regen = ptr.electric_driveline(
            pt, v.motor, lay, w_carrier, throttle_eff, s.regen_demand * model.brake_gains, fade
        )
        demand = np.maximum(demand - regen / model.brake_gains, 0.0)
        j_c: FloatArray | float = pt.engine_inertia_kgm2 * g * g
        battery = ptr.battery_power(v.motor, t_motor, w_engine)
    else:
        if dragging.any():
            w_turbine = np.maximum(g * w_carrier, pt.idle_speed_rad_s)
            zero_torque = ptr.throttle_for_torque(pt, w_turbine, np.zeros(n))
            throttle_eff = np.where(dragging, np.maximum(throttle_eff, zero_torque), throttle_eff)
        t_carrier, w_engine, locked = ptr.driveline_torque(pt, w_carrier, s.gear, throttle_eff, g)
        j_c = np.where(locked, pt.engine_inertia_kgm2 * g * g, 0.0)
        t_motor = t_carrier / (pt.driveline_efficiency * g)
        regen = np.zeros((n, 4))
        battery = np.zeros(n)

    # --- wheel spin (explicit part, before brakes; compiled: wheel_spin_free) --------------
    # Wheels and the engine (or motor) inertia J_c seen at the carrier, coupled by the open
    # differentials: (I + J_c s s^T) dw/dt = s T_c + T_ext, solved by Sherman-Morrison.
    drive, k_cpl, omega_free = np.empty((n, 4)), np.empty(n), np.empty((n, 4))
    _control_kernels.wheel_spin_free(
        lay.share, geo.inertia, model.share_over_inertia, model.share_sq_over_inertia, s.omega,
        _per_run(t_carrier, n), _per_run(j_c, n), m_rr, r_loaded, fx, dt, drive, k_cpl, omega_free,
    )

    # --- brakes: pressure (regeneration, EBD, ESC, ABS), then Coulomb torque with stick ----
    if br.ebd_enabled and pedal.max() > 0.0:
        demand = brk.ebd_hold(br, demand, s.brake_pressure, slip)
    if esc_any:
        request = esc_law.wheel_pressures(esc_p, model.esc, s.esc_moment, s.yaw_rate)
        demand = np.maximum(demand, request)
        # the ESC sets the slip of the front wheel it brakes against oversteer: the ABS lets that wheel go to
        # brake_slip_limit (a rear wheel keeps the ABS thresholds, or it would lose its side force)
        esc_front = (request > 0.0) & FRONT_WHEELS
        release = np.where(esc_front, np.maximum(release, esc_p.brake_slip_limit), release)
        reapply = np.where(esc_front, release * (br.abs_reapply_slip / br.abs_release_slip), reapply)
    search = (s.abs_slip_allowance, s.abs_pressure_trend, s.abs_search_direction)
    s.brake_pressure, s.abs_active, search = brk.abs_control(
        br, demand, s.brake_pressure, s.abs_active, slip, ref_w, dt, release, reapply, search, G * s.friction_estimate, s.ay
    )
    s.abs_slip_allowance, s.abs_pressure_trend, s.abs_search_direction = search
    brake_torque, omega_new = np.empty((n, 4)), np.empty((n, 4))
    _control_kernels.brake_torques(model.brake_gains, geo.inertia, model.share_over_inertia, s.brake_pressure,
                                   k_cpl, omega_free, dt, brake_torque, omega_new)

    # --- body, then tyre deflections (compiled: _kernels.body_stage) ------------------
    c = np.ascontiguousarray
    body_in = (c(s.x, dtype=np.float64), c(s.y, dtype=np.float64), c(s.heading, dtype=np.float64),
               c(s.vx, dtype=np.float64), c(s.vy, dtype=np.float64), c(s.yaw_rate, dtype=np.float64),
               c(s.roll, dtype=np.float64), c(s.roll_rate, dtype=np.float64), c(s.pitch, dtype=np.float64),
               c(s.pitch_rate, dtype=np.float64), c(s.ax, dtype=np.float64), c(s.ay, dtype=np.float64))
    body_out = np.empty((len(body_in), n))
    new_long, new_lat = np.empty((n, 4)), np.empty((n, 4))
    _kernels.body_stage(
        const.body, geo.x, geo.y, g_x_n, g_y_n, _per_run(g_n, n), fx, fy, mz, cos_d, sin_d,
        body_in, omega_new, r_e, v_cx, v_cy, sigma_k, sigma_a, s.deflection_long, s.deflection_lat,
        body_out, new_long, new_lat,
    )
    (s.x, s.y, s.heading, s.vx, s.vy, s.yaw_rate, s.roll, s.roll_rate, s.pitch, s.pitch_rate,
     s.ax, s.ay) = body_out
    s.omega = omega_new
    s.deflection_long, s.deflection_lat = new_long, new_lat

    # --- gearbox (its control unit decides in the slow cycle) and traction control ---------
    if v.motor is None:
        s.time_since_shift = s.time_since_shift + dt
        if cycle:
            new_gear = ptr.select_gear(pt, s.gear, w_carrier, throttle_cmd, s.time_since_shift, g)
            s.time_since_shift = np.where(new_gear != s.gear, 0.0, s.time_since_shift)
            s.gear = new_gear
    s.tcs_factor = tcs_next

    # --- steering-wheel torque ----------------------------------------------------------
    # (steering.kingpin_moments, then steering.steering_wheel_torque; compiled: steering_torque_rows)
    rate = _per_run(s.steer_rate, n)
    my_sw = np.empty(n)
    _kernels.steering_torque_rows(steering_constants(v.steering), fx, fy, mz, rate, friction_sign(rate), my_sw)

    return StepOutput(
        fx=fx, fy=fy, mz=mz, fz=fz, kappa=kappa, alpha=alpha,
        wheel_torque=drive + brake_torque, steer_torque=my_sw,
        road_wheel_angle=delta[:, :2], engine_speed=w_engine,
        motor_torque=t_motor, regen_torque=regen, battery_power=battery, esc_moment=s.esc_moment,
    )


def _control_cycle(model: Model, s: VehicleState, v_ref: FloatArray, delta: FloatArray) -> None:
    """One cycle (every ``esc.update_period_s``) of the slower estimators and the stability control, in place.

    The friction estimate (which also sets the ABS thresholds) and the
    sideslip estimate run on every car; the yaw-moment demand only when the
    ESC is enabled (:mod:`.esc`). Each run integrates over its own time since
    the last cycle (``s.esc_clock``).
    """
    esc_p = model.vehicle.esc
    h = s.esc_clock
    moving = v_ref > esc_p.min_speed_m_s
    s.friction_estimate = esc_law.friction_estimate(esc_p, s.friction_estimate, s.ax, s.ay, h)
    s.sideslip_estimate = esc_law.sideslip_estimate(esc_p, s.sideslip_estimate, s.ay, s.yaw_rate, v_ref, moving, h)
    desired = esc_law.desired_yaw_rate(model.esc, v_ref, delta)
    s.yaw_rate_reference = esc_law.follow(s.yaw_rate_reference, desired, esc_p.reference_time_constant_s, h)
    error = s.yaw_rate - esc_law.friction_bounded(s.yaw_rate_reference, v_ref, s.friction_estimate)
    on = esc_law.intervening(esc_p, error, s.sideslip_estimate, moving) & esc_p.enabled
    if on.any():
        s.esc_moment = esc_law.yaw_moment_demand(esc_p, error, s.yaw_rate_error, s.sideslip_estimate, on, h)
    else:
        s.esc_moment = np.zeros_like(error)
    s.yaw_rate_error = error
    s.esc_active = on.astype(np.float64)
    s.esc_clock = np.zeros_like(h)


def steady_state(model: Model, speed_m_s: FloatArray, drive_force_n: FloatArray | None = None) -> VehicleState:
    """Cars driving straight at ``speed_m_s``, wheels rolling freely, in the cruise gear.

    With ``drive_force_n`` (total traction force holding the speed, N) the driven
    tyres start with the slip that transmits their share of it and the undriven
    tyres with the slip that balances their rolling resistance (linear range,
    ``kappa = Fx / K_x``), so the run starts without a transient. The control
    unit's speed estimate starts at the true speed.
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
        share = model.drive.share
        driven = np.where(moving, np.asarray(drive_force_n), 0.0)[:, None] * share[None, :] / k_x[None, :]
        rolling = np.where(moving[:, None], (m_rr / r_l / k_x)[None, :], 0.0)
        kappa = np.where(share[None, :] > 0, driven, rolling)
    sigma_k, _ = relaxation_lengths(model.tyre, fz)
    s.deflection_long = kappa * sigma_k[None, :]
    s.omega = speed[:, None] * (1.0 + kappa) / r_e[None, :]
    s.gear = ptr.cruise_gear(model.vehicle.powertrain, model.carrier_speed(s.omega))
    s.speed_estimate = speed.copy()
    return s
