"""Compiled (numba) kernels of the simulator's hot loop: the only implementation of their equations.

The public NumPy functions (:func:`~.tyre.tyre_forces`,
:func:`~.tyre.relaxation_lengths`, :func:`~.tyre.rolling_resistance_moment`,
:func:`~.steering.kingpin_moments`, :func:`~.steering.steering_wheel_torque`,
:meth:`~.sampling.TriangleDecimator.add`, ...) call these kernels, and so does the
time loop (:func:`~.dynamics.step`): each equation is written once, here,
element by element. The kernels evaluate the same floating-point operations
in the same order as the NumPy expressions they replaced (no ``fastmath``, no
reassociation), and branch on the tyre's coefficients where the NumPy code
used a different (but equivalent) formula for a zero coefficient, so the
results agree with those of the NumPy code to the last bits (the
transcendental functions come from the C library in both). NumPy's ``tanh``
differs from the C library's in the last bit on many arguments, so the smoothed
signs ``tanh(x / x_0)`` of the rolling resistance and the steering-column
friction are computed by the callers with NumPy and passed in.

Tyre coefficients reach a kernel as one NumPy record (:func:`tyre_record`,
fields named as :class:`~.tir.TyreParams`, plus ``is_mf6`` and
``pressure_increment``), so a call costs one argument, not 160.

Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from .tir import TyreParams

FloatArray = npt.NDArray[np.float64]

EPS_FORCE = 1e-6  # N
EPS_STIFFNESS = 1e-6  # N/rad
EPS_MU = 1e-12  # -, keeps B_t = ... / lambda_muy finite on a frictionless road (lambda_mu = 0)

_FLOAT_FIELDS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(TyreParams) if f.name not in ("fittyp", "source")
)
TYRE_DTYPE = np.dtype([(name, np.float64) for name in (*_FLOAT_FIELDS, "is_mf6", "pressure_increment")])
"""Record layout of a tyre's coefficients for the kernels."""

_RECORDS: dict[int, tuple[weakref.ref[TyreParams], np.ndarray]] = {}


def tyre_record(p: TyreParams) -> np.ndarray:
    """The coefficients of ``p`` as a one-element record array of :data:`TYRE_DTYPE` (cached per object)."""
    hit = _RECORDS.get(id(p))
    if hit is not None and hit[0]() is p:
        return hit[1]
    rec = np.zeros(1, dtype=TYRE_DTYPE)
    for name in _FLOAT_FIELDS:
        rec[name] = float(getattr(p, name))
    rec["is_mf6"] = 1.0 if p.is_mf6 else 0.0
    rec["pressure_increment"] = p.pressure_increment
    key = id(p)

    def forget(_ref: weakref.ref[TyreParams]) -> None:
        _RECORDS.pop(key, None)

    _RECORDS[key] = (weakref.ref(p, forget), rec)
    return rec


# --------------------------------------------------------------------------- scalar helpers


@numba.njit(inline="always")
def _max0(x: float) -> float:
    """``np.maximum(x, 0.0)`` (NaN propagates)."""
    return x if (x >= 0.0 or x != x) else 0.0


@numba.njit(inline="always")
def _cap_one(e: float) -> float:
    """Curvature factors are limited to E <= 1 (4.E14, 4.E24, 4.E44, 4.E56, 4.E64); NaN propagates."""
    return e if (e <= 1.0 or e != e) else 1.0


@numba.njit(inline="always")
def _sign(x: float) -> float:
    """``np.sign``."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # 0.0, -0.0 or NaN


@numba.njit(inline="always")
def _mf_angle(b: float, c: float, e: float, x: float) -> float:
    """C atan(B x - E (B x - atan(B x))): the argument of sin / cos in every MF curve (Pacejka 2012 eq. 4.6)."""
    bx = b * x
    return c * math.atan(bx - e * (bx - math.atan(bx)))


@numba.njit(inline="always")
def _cos_mf(b: float, c: float, e: float, x: float, unit: bool) -> float:
    """cos(C atan(B x - E (B x - atan B x))); ``unit`` (C = 1, E = 0 exactly): 1 / sqrt(1 + (B x)^2)."""
    if unit:
        bx = b * x
        return 1.0 / math.sqrt(bx * bx + 1.0)
    return math.cos(_mf_angle(b, c, e, x))


@numba.njit(inline="always")
def _mf_forces(c: Any, kappa: float, alpha: float, fz_in: float, gam: float, lam: float, lam_k: float,
               sgn_vx: float, gamma_array: bool) -> tuple[float, float, float]:
    """Fx, Fy, Mz of one wheel: MF 5.2 / 6.1 combined slip (Pacejka 2012, 4.E1-4.E78), see :func:`~.tyre.tyre_forces`.

    ``gamma_array``: camber was given per element (then the trail's curvature
    is evaluated in its general form even where it is zero, as the NumPy code did).
    """
    mf6 = c.is_mf6 != 0.0
    dpi = c.pressure_increment
    r0 = c.unloaded_radius
    fz = _max0(fz_in)  # N; a lifted wheel carries no load
    fz0p = c.fnomin * c.lfzo  # (4.E1), N
    dfz = fz / fz0p - 1.0  # (4.E2a)
    alpha_s = math.tan(alpha)  # alpha* (4.E3)
    cos_alpha = math.cos(alpha)  # (4.E6)
    gamma_s = math.sin(gam)  # gamma* (4.E4)
    if mf6:
        gamma_x = gamma_s
        gamma_y = gamma_s
        gamma_z = gamma_s
    else:
        gamma_x = gamma_s * c.lgax
        gamma_y = gamma_s * c.lgay
        gamma_z = gamma_s * c.lgaz
    camber = gamma_array or gamma_s != 0.0
    gamma_sq = gamma_s * gamma_s if (mf6 and camber) else 0.0
    lmux = c.lmux * lam  # (4.E7, 4.E8 with LMUV = 0, A_mu = 1)
    lmuy = c.lmuy * lam

    # ---- pure longitudinal slip, Fx0 (4.E9-4.E18) ----
    kappa_x = kappa + (c.phx1 * c.lhx + c.phx2 * c.lhx * dfz)  # (4.E10, 4.E17)
    c_x = c.pcx1 * c.lcx  # (4.E11)
    mu_x = (c.pdx1 + c.pdx2 * dfz) * ((1.0 - c.pdx3 * gamma_x * gamma_x) * lmux)  # (4.E13)
    if mf6 and dpi != 0.0:
        mu_x = mu_x * (1.0 + dpi * (c.ppx3 + c.ppx4 * dpi))
    d_x = mu_x * fz  # (4.E12), N
    e_x = c.pex1 * c.lex + dfz * (c.pex2 * c.lex + c.pex3 * c.lex * dfz)  # (4.E14)
    if c.pex3 * c.lex == 0.0:
        e_x = c.pex1 * c.lex + c.pex2 * c.lex * dfz
    e_x = e_x * (1.0 - c.pex4 * _sign(kappa_x))
    e_x = _cap_one(e_x)
    k_x = fz * (c.pkx1 * c.lkx + c.pkx2 * c.lkx * dfz)  # (4.E15), N
    if mf6 and dpi != 0.0:
        k_x = k_x * (1.0 + dpi * (c.ppx1 + c.ppx2 * dpi))
    if c.pkx3 != 0.0:
        k_x = k_x * math.exp(c.pkx3 * dfz)
    k_x = k_x * lam_k  # road scaling LKX
    b_x = k_x / (c_x * d_x + EPS_FORCE)  # (4.E16)
    fx0 = d_x * math.sin(_mf_angle(b_x, c_x, e_x, kappa_x))  # (4.E9), N
    fx0 = fx0 + fz * (c.pvx1 + c.pvx2 * dfz) * (c.lvx * lmux)  # S_Vx (4.E18)

    # ---- pure lateral slip, Fy0 (4.E19-4.E30) ----
    if mf6:
        peak_load = (c.pky2 + c.pky5 * gamma_s * gamma_s) * ((1.0 + c.ppy2 * dpi) * fz0p)
        u = fz / peak_load
        scale = (c.pky1 * fz0p * c.lky * (1.0 + c.ppy1 * dpi)) * (1.0 - c.pky3 * abs(gamma_s))
        if c.pky4 == 2.0:
            k_y = (2.0 * scale) * u / (1.0 + u * u)  # sin(2 atan u)
        else:
            k_y = scale * math.sin(c.pky4 * math.atan(u))
        k_y = k_y * lam_k
        shy = c.phy1 * c.lhy + c.phy2 * c.lhy * dfz  # (4.E27) without camber, rad
        svyg_coeff = 0.0
        if camber:
            svyg_coeff = (c.pvy3 + c.pvy4 * dfz) * gamma_s * c.lkyc
            kyg0 = fz * (c.pky6 + c.pky7 * dfz) * ((1.0 + c.ppy5 * dpi) * c.lkyc)  # (4.E30)
            shy = shy + (kyg0 * gamma_s - fz * svyg_coeff * lmuy) / (k_y + EPS_STIFFNESS)
    else:
        shy = c.phy1 * c.lhy + c.phy2 * c.lhy * dfz + c.phy3 * gamma_y  # (4.E27), rad
        u = fz / (c.pky2 * fz0p)
        scale = (2.0 * c.pky1 * fz0p * c.lky) * (1.0 - c.pky3 * abs(gamma_y))
        k_y = scale * u / (1.0 + u * u) * lam_k  # (4.E25, MF 5.2), N/rad
        svyg_coeff = 0.0
    alpha_y = alpha_s + shy  # (4.E20)
    c_y = c.pcy1 * c.lcy  # (4.E21)
    mu_y = (c.pdy1 + c.pdy2 * dfz) * ((1.0 - c.pdy3 * gamma_y * gamma_y) * lmuy)  # (4.E23)
    if mf6 and dpi != 0.0:
        mu_y = mu_y * (1.0 + dpi * (c.ppy3 + c.ppy4 * dpi))
    d_y = mu_y * fz  # (4.E22), N
    e_y = c.pey1 * c.ley + c.pey2 * c.ley * dfz  # (4.E24)
    e_y_asym = c.pey3 + c.pey4 * gamma_y
    if mf6 and camber and c.pey5 != 0.0:
        e_y = e_y * (1.0 + c.pey5 * gamma_sq - e_y_asym * _sign(alpha_y))
    else:
        e_y = e_y * (1.0 - e_y_asym * _sign(alpha_y))
    e_y = _cap_one(e_y)
    b_y = k_y / (c_y * d_y + EPS_FORCE)  # (4.E26)
    fy0 = d_y * math.sin(_mf_angle(b_y, c_y, e_y, alpha_y))  # (4.E19), N
    if mf6:
        svy_coeff = (c.pvy1 + c.pvy2 * dfz) * c.lvy + svyg_coeff
    else:
        svy_coeff = (c.pvy1 + c.pvy2 * dfz) * c.lvy + (c.pvy3 + c.pvy4 * dfz) * gamma_y
    svy = fz * svy_coeff * lmuy  # (4.E29), N
    fy0 = fy0 + svy

    # ---- combined slip: Fx = G_xa Fx0 (4.E50-4.E57), Fy = G_yk Fy0 + S_Vyk (4.E58-4.E67) ----
    rbx2_kappa = c.rbx2 * kappa
    rbx = c.rbx1 + c.rbx3 * gamma_sq  # (4.E54)
    b_xa = (rbx * c.lxal) / math.sqrt(1.0 + rbx2_kappa * rbx2_kappa)
    e_xa = _cap_one(c.rex1 + c.rex2 * dfz)
    unit_xa = c.rcx1 == 1.0 and c.rex1 == 0.0 and c.rex2 == 0.0
    g_xa = _cos_mf(b_xa, c.rcx1, e_xa, alpha_s + c.rhx1, unit_xa)
    if c.rhx1 != 0.0:
        g_xa = g_xa / _cos_mf(b_xa, c.rcx1, e_xa, c.rhx1, unit_xa)
    fx = g_xa * fx0
    rby2_alpha = c.rby2 * (alpha_s - c.rby3)
    rby = c.rby1 + c.rby4 * gamma_sq  # (4.E62)
    b_yk = (rby * c.lyka) / math.sqrt(1.0 + rby2_alpha * rby2_alpha)
    e_yk = _cap_one(c.rey1 + c.rey2 * dfz)
    shyk = c.rhy1 + c.rhy2 * dfz
    unit_yk = c.rcy1 == 1.0 and c.rey1 == 0.0 and c.rey2 == 0.0
    g_yk = _cos_mf(b_yk, c.rcy1, e_yk, kappa + shyk, unit_yk)
    if c.rhy1 != 0.0 or c.rhy2 != 0.0:
        g_yk = g_yk / _cos_mf(b_yk, c.rcy1, e_yk, shyk, unit_yk)
    fy = g_yk * fy0
    dvyk_coeff = c.rvy1 + c.rvy2 * dfz + c.rvy3 * gamma_s  # (4.E67)
    svyk = 0.0
    if dvyk_coeff != 0.0:
        rvy4_alpha = c.rvy4 * alpha_s
        dvyk = mu_y * fz * dvyk_coeff / math.sqrt(1.0 + rvy4_alpha * rvy4_alpha)
        svyk = dvyk * math.sin(c.rvy5 * math.atan(c.rvy6 * kappa)) * c.lvyka  # (4.E66), N
        fy = fy + svyk

    # ---- aligning moment, pure-slip coefficients (4.E31-4.E49) ----
    k_y_reg = k_y + EPS_STIFFNESS  # (4.E39)
    sht = c.qhz1 + c.qhz2 * dfz + (c.qhz3 + c.qhz4 * dfz) * gamma_z  # (4.E35)
    alpha_t = alpha_s + sht  # (4.E34)
    if mf6:
        camber_bt = 1.0 + c.qbz5 * abs(gamma_z) + c.qbz6 * gamma_z * gamma_z
    else:
        camber_bt = 1.0 + c.qbz4 * gamma_z + c.qbz5 * abs(gamma_z)
    if c.qbz3 == 0.0:
        bz = c.qbz1 + c.qbz2 * dfz
    else:
        bz = c.qbz1 + dfz * (c.qbz2 + c.qbz3 * dfz)
    b_t = bz * (camber_bt * (c.lky * lam_k) / (lmuy + EPS_MU))  # (4.E40)
    c_t = c.qcz1  # (4.E41)
    if mf6:
        camber_dt = 1.0 + c.qdz3 * abs(gamma_z) + c.qdz4 * gamma_z * gamma_z
        if dpi != 0.0:
            camber_dt = camber_dt * (1.0 - c.ppz1 * dpi)
    else:
        camber_dt = 1.0 + c.qdz3 * gamma_z + c.qdz4 * gamma_z * gamma_z
    d_t = fz * (c.qdz1 + c.qdz2 * dfz) * (camber_dt * (r0 / fz0p) * c.ltr)  # (4.E42-4.E43), m
    d_t = d_t * sgn_vx  # the trail is behind the centre in the direction of travel
    if c.qez3 == 0.0:
        e_t = c.qez1 + c.qez2 * dfz
    else:
        e_t = c.qez1 + dfz * (c.qez2 + c.qez3 * dfz)  # (4.E44)
    e_t_asym = c.qez4 + c.qez5 * gamma_z
    e_t = e_t * (1.0 + e_t_asym * (2.0 / math.pi) * math.atan(b_t * c_t * alpha_t))
    e_t = _cap_one(e_t)
    unit_t = (c_t == 1.0 and c.qez1 == 0.0 and c.qez2 == 0.0 and c.qez3 == 0.0 and not gamma_array
              and c.qez4 + c.qez5 * gamma_z == 0.0)

    # ---- aligning moment, combined slip (4.E71-4.E78) ----
    kx_over_ky_kappa = k_x / k_y_reg * kappa
    kk2 = kx_over_ky_kappa * kx_over_ky_kappa
    alpha_t_eq = math.sqrt(alpha_t * alpha_t + kk2)  # (4.E77); sgn(alpha_t) has no effect (even functions)
    trail = d_t * _cos_mf(b_t, c_t, e_t, alpha_t_eq, unit_t) * cos_alpha  # (4.E73), m
    mz = -trail * (fy - svyk)  # F'_y (4.E74), N m
    s_arm = (r0 * c.ls) * (c.ssz1 + (c.ssz3 + c.ssz4 * dfz) * gamma_z)  # (4.E76), m
    s_arm = s_arm + (r0 * c.ls * c.ssz2 / fz0p) * fy
    mz = mz + s_arm * fx
    # residual torque: M_zr = D_r cos[atan(B_r alpha_r,eq)] (4.E75, C_r = 1 in MF 5.2)
    if not mf6:
        d_r_coeff = (c.qdz6 + c.qdz7 * dfz) * c.lres + (c.qdz8 + c.qdz9 * dfz) * gamma_z
    elif camber:
        camber_r = (c.qdz8 + c.qdz9 * dfz) * (1.0 + c.ppz2 * dpi)
        camber_r = camber_r + (c.qdz10 + c.qdz11 * dfz) * abs(gamma_z)
        d_r_coeff = (c.qdz6 + c.qdz7 * dfz) * c.lres + camber_r * gamma_z * c.lkzc
    else:
        d_r_coeff = (c.qdz6 + c.qdz7 * dfz) * c.lres
    if d_r_coeff != 0.0:
        d_r = fz * d_r_coeff * ((r0 * lmuy) * cos_alpha) * sgn_vx  # (4.E47), N m
        b_r = c.qbz9 * (c.lky * lam_k) / (lmuy + EPS_MU) + c.qbz10 * b_y * c_y  # (4.E45)
        alpha_r = alpha_s + (shy + svy / k_y_reg)  # (4.E37-4.E38)
        alpha_r_eq = math.sqrt(alpha_r * alpha_r + kk2)  # (4.E78)
        b_r_a = b_r * alpha_r_eq
        mz = mz + d_r / math.sqrt(1.0 + b_r_a * b_r_a)  # (4.E71-4.E72)
    return fx, fy, mz


@numba.njit(cache=True, nogil=True)
def tyre_forces_flat(rec: Any, kappa: FloatArray, alpha: FloatArray, fz: FloatArray, gamma: FloatArray,
                     lambda_mu: FloatArray, lambda_k: FloatArray, sgn_vx: FloatArray, gamma_array: bool,
                     fx: FloatArray, fy: FloatArray, mz: FloatArray) -> None:
    """:func:`_mf_forces` over 1-d arrays of equal length, into ``fx``, ``fy``, ``mz``."""
    c = rec[0]
    for i in range(kappa.shape[0]):
        fx[i], fy[i], mz[i] = _mf_forces(c, kappa[i], alpha[i], fz[i], gamma[i], lambda_mu[i], lambda_k[i],
                                         sgn_vx[i], gamma_array)


# --------------------------------------------------------------------------- wheel loads, kinematics, slips


@numba.njit(inline="always")
def _effective_rolling_radius(c: Any, fz_in: float) -> float:
    """r_e (m), MF-Tyre 5.2 BREFF / DREFF / FREFF form (:func:`~.tyre.effective_rolling_radius`)."""
    fz = _max0(fz_in)
    rho_nominal = c.fnomin / c.vertical_stiffness  # deflection at Fz0, m
    rho_d = fz / c.fnomin  # normalised deflection, -
    free_radius = c.unloaded_radius * c.q_re0 if c.is_mf6 != 0.0 else c.unloaded_radius
    return free_radius - rho_nominal * (c.dreff * math.atan(c.breff * rho_d) + c.freff * rho_d)


@numba.njit(inline="always")
def _relaxation_lengths(c: Any, fz_in: float, gam: float) -> tuple[float, float]:
    """(sigma_kappa, sigma_alpha) in m, MF-Tyre 5.2 PTX1-3, PTY1-2 (:func:`~.tyre.relaxation_lengths`)."""
    fz = _max0(fz_in)
    fz0p = c.fnomin * c.lfzo
    dfz = fz / fz0p - 1.0
    r0 = c.unloaded_radius
    sigma_kappa = fz * (c.ptx1 + c.ptx2 * dfz) * math.exp(-c.ptx3 * dfz) * (r0 / fz0p) * c.lsgkp
    gamma_y = math.sin(gam) * c.lgay
    sigma_alpha = (c.pty1 * math.sin(2.0 * math.atan(fz / (c.pty2 * fz0p))) * (1.0 - c.pky3 * abs(gamma_y))
                   * r0 * c.lfzo * c.lsgal)
    return sigma_kappa, sigma_alpha


@numba.njit(cache=True, nogil=True)
def rolling_radius_flat(rec: Any, fz: FloatArray, gamma: FloatArray, r_e: FloatArray, sigma_kappa: FloatArray,
                        sigma_alpha: FloatArray) -> None:
    """:func:`_effective_rolling_radius` and :func:`_relaxation_lengths` over 1-d arrays."""
    c = rec[0]
    for i in range(fz.shape[0]):
        r_e[i] = _effective_rolling_radius(c, fz[i])
        sigma_kappa[i], sigma_alpha[i] = _relaxation_lengths(c, fz[i], gamma[i])


@numba.njit(cache=True, nogil=True)
def rolling_resistance_flat(rec: Any, fz_in: FloatArray, v: FloatArray, sign_v: FloatArray, fx: FloatArray,
                            gamma: FloatArray, camber: bool, load_pressure: FloatArray, out: FloatArray) -> None:
    """Rolling resistance moment M_y (N m), MF 5.2 or MF 6.1 (:func:`~.tyre.rolling_resistance_moment`).

    Pacejka 2012 eq. 4.E70: ``-sign_v Fz R0 (QSY1 + QSY2 Fx / Fz0 + QSY3 |V_x / V0| + QSY4 (V_x / V0)^4) LMY``
    (MF 6.1: ``Fz0`` in place of ``Fz``, the camber term when ``camber`` and the factor ``load_pressure``,
    ``(Fz / Fz0)^QSY7 (p_i / p_i0)^QSY8``). ``sign_v`` is the smoothed sign ``tanh(V_x / v_smooth)`` and
    ``load_pressure`` the MF 6.1 factor, both computed by the caller with NumPy (no transcendental function
    here). Operands have the length of ``out`` or length 1 (broadcast).
    """
    c = rec[0]
    n_fz, n_v, n_fx, n_g = fz_in.shape[0], v.shape[0], fx.shape[0], gamma.shape[0]
    for i in range(out.shape[0]):
        fz = _max0(fz_in[i if n_fz > 1 else 0])
        v_ratio = v[i if n_v > 1 else 0] / c.longvl
        v_ratio2 = v_ratio * v_ratio
        coefficient = c.qsy1 + c.qsy2 * fx[i if n_fx > 1 else 0] / c.fnomin + c.qsy3 * abs(v_ratio) \
            + c.qsy4 * v_ratio2 * v_ratio2
        s = sign_v[i if n_v > 1 else 0]
        if c.is_mf6 != 0.0:
            if camber:
                g = gamma[i if n_g > 1 else 0]
                coefficient = coefficient + (c.qsy5 + c.qsy6 * fz / c.fnomin) * g * g
            out[i] = -s * c.fnomin * c.unloaded_radius * coefficient * load_pressure[i] * c.lmy
        else:
            out[i] = -s * fz * c.unloaded_radius * coefficient * c.lmy


@numba.njit(inline="always")
def _low_speed_blend(speed: float, threshold: float) -> float:
    """1 at standstill falling to 0 at ``threshold`` (half-cosine), as MF-Tyre's low-speed damping."""
    u = abs(speed) / threshold
    u = min(max(u, 0.0), 1.0)
    return 0.5 * (1.0 + math.cos(math.pi * u))


@numba.njit(cache=True, nogil=True)
def low_speed_blend_flat(speed: FloatArray, threshold: float, out: FloatArray) -> None:
    """:func:`_low_speed_blend` over a 1-d array."""
    for i in range(speed.shape[0]):
        out[i] = _low_speed_blend(speed[i], threshold)


@numba.njit(inline="always")
def _normal_load(static: float, roll: float, roll_rate: float, a_y: float, pitch: float, pitch_rate: float,
                 a_x: float, lt: Any, w: int) -> float:
    """One wheel's load (N): static part plus the load-transfer matrix times the states (summed in row order)."""
    transfer = roll * lt[0, w]
    transfer += roll_rate * lt[1, w]
    transfer += a_y * lt[2, w]
    transfer += pitch * lt[3, w]
    transfer += pitch_rate * lt[4, w]
    transfer += a_x * lt[5, w]
    return _max0(static + transfer)


@numba.njit(cache=True, nogil=True)
def normal_loads_2d(fz_static: FloatArray, load_scale: FloatArray, states: FloatArray, lt: FloatArray,
                    fz: FloatArray) -> None:
    """Wheel loads ``fz`` (n, 4) from ``states`` (n, 6) (:func:`~.dynamics.normal_loads`).

    ``load_scale`` (n,): ``g_n / g`` of each run, or an empty array for a flat road (static loads unscaled).
    """
    scaled = load_scale.shape[0] > 0
    for i in range(fz.shape[0]):
        for w in range(4):
            static = fz_static[w] * load_scale[i] if scaled else fz_static[w]
            fz[i, w] = _normal_load(static, states[i, 0], states[i, 1], states[i, 2], states[i, 3], states[i, 4],
                                    states[i, 5], lt, w)


@numba.njit(inline="always")
def _contact_velocity(vx: float, vy: float, r: float, x_w: float, y_w: float, c: float, s: float
                      ) -> tuple[float, float]:
    """Wheel-centre velocity (V_cx, V_cy) in the wheel's steered frame (cos, sin of its steer angle)."""
    vxw = vx - r * y_w
    vyw = vy + r * x_w
    return vxw * c + vyw * s, -vxw * s + vyw * c


@numba.njit(cache=True, nogil=True)
def contact_velocities_2d(vx: FloatArray, vy: FloatArray, yaw_rate: FloatArray, x_w: FloatArray, y_w: FloatArray,
                          cos_d: FloatArray, sin_d: FloatArray, v_cx: FloatArray, v_cy: FloatArray) -> None:
    """:func:`_contact_velocity` of every wheel (n, 4) (:func:`~.dynamics.contact_velocities`)."""
    for i in range(vx.shape[0]):
        for w in range(4):
            v_cx[i, w], v_cy[i, w] = _contact_velocity(vx[i], vy[i], yaw_rate[i], x_w[w], y_w[w], cos_d[i, w],
                                                       sin_d[i, w])


@numba.njit(cache=True, nogil=True)
def tyre_stage(rec: Any, consts: FloatArray, x_w: FloatArray, y_w: FloatArray, fz_static: FloatArray,
               lt: FloatArray, load_scale: FloatArray, g_x: FloatArray, g_y: FloatArray,
               vx: FloatArray, vy: FloatArray, yaw_rate: FloatArray, roll: FloatArray, roll_rate: FloatArray,
               pitch: FloatArray, pitch_rate: FloatArray, ax: FloatArray, ay: FloatArray,
               omega: FloatArray, deflection_long: FloatArray, deflection_lat: FloatArray,
               cos_d: FloatArray, sin_d: FloatArray, lambda_mu: FloatArray, lambda_k: FloatArray,
               out: FloatArray) -> None:
    """Loads, contact velocities, transient slips and tyre forces of every wheel, one step (:func:`~.dynamics.step`).

    ``consts`` = (sigma_kappa floor, sigma_alpha floor, mu_x_ref, longitudinal and lateral low-speed
    damping, low-speed threshold). ``out`` (13, n, 4) receives fz, V_cx, V_cy, r_e, r_loaded,
    sigma_kappa, sigma_alpha, kappa, alpha, Fx, Fy, Mz and V_sx.
    """
    c = rec[0]
    sk_floor, sa_floor, mu_x_ref, damp_long, damp_lat, threshold = (
        consts[0], consts[1], consts[2], consts[3], consts[4], consts[5])
    scaled = load_scale.shape[0] > 0
    for i in range(vx.shape[0]):
        a_y = ay[i] - g_y[i]
        a_x = ax[i] - g_x[i]
        for w in range(4):
            static = fz_static[w] * load_scale[i] if scaled else fz_static[w]
            fz = _normal_load(static, roll[i], roll_rate[i], a_y, pitch[i], pitch_rate[i], a_x, lt, w)
            v_cx, v_cy = _contact_velocity(vx[i], vy[i], yaw_rate[i], x_w[w], y_w[w], cos_d[i, w], sin_d[i, w])
            r_e = _effective_rolling_radius(c, fz)
            r_loaded = c.unloaded_radius - fz / c.vertical_stiffness
            sigma_k, sigma_a = _relaxation_lengths(c, fz, 0.0)
            sigma_k = max(sigma_k, sk_floor)
            sigma_a = max(sigma_a, sa_floor)
            kappa = min(max(deflection_long[i, w] / sigma_k, -1.0), 1.5)
            alpha = math.atan(deflection_lat[i, w] / sigma_a)
            lam = lambda_mu[i, w]
            fx, fy, mz = _mf_forces(c, kappa, alpha, fz, 0.0, lam, lambda_k[i, w],
                                    -1.0 if v_cx < 0.0 else 1.0, False)
            v_sx = v_cx - omega[i, w] * r_e  # longitudinal slip velocity (m/s)
            blend = _low_speed_blend(v_cx, threshold)
            f_limit = mu_x_ref * lam * fz
            fx = min(max(fx - damp_long * blend * v_sx, -f_limit), f_limit)
            fy = min(max(fy - damp_lat * blend * v_cy, -f_limit), f_limit)
            out[0, i, w] = fz
            out[1, i, w] = v_cx
            out[2, i, w] = v_cy
            out[3, i, w] = r_e
            out[4, i, w] = r_loaded
            out[5, i, w] = sigma_k
            out[6, i, w] = sigma_a
            out[7, i, w] = kappa
            out[8, i, w] = alpha
            out[9, i, w] = fx
            out[10, i, w] = fy
            out[11, i, w] = mz
            out[12, i, w] = v_sx


# --------------------------------------------------------------------------- body and tyre-deflection integration


@numba.njit(cache=True, nogil=True)
def body_stage(consts: FloatArray, x_w: FloatArray, y_w: FloatArray, g_x: FloatArray, g_y: FloatArray,
               g_n: FloatArray, fx: FloatArray, fy: FloatArray, mz: FloatArray, cos_d: FloatArray,
               sin_d: FloatArray, body: Any, omega_new: FloatArray, r_e: FloatArray, v_cx: FloatArray,
               v_cy: FloatArray, sigma_k: FloatArray, sigma_a: FloatArray, deflection_long: FloatArray,
               deflection_lat: FloatArray, new_body: FloatArray, new_long: FloatArray, new_lat: FloatArray) -> None:
    """One semi-implicit Euler step of body, roll, pitch and tyre deflections (:func:`~.dynamics.step`).

    ``consts`` = (dt, drag factor 1/2 rho Cd A, m, I_z, K_phi, C_phi, m_s, h', I_x, h_s, K_theta, C_theta,
    I_y, v_min); ``body`` (a tuple of 12 arrays (n,)) and ``new_body`` (12, n): x, y, heading, vx, vy,
    yaw rate, roll, roll rate, pitch, pitch rate, ax, ay (the module docstring of :mod:`.dynamics` gives the equations).
    """
    dt, drag_k, m, iz, k_phi, c_phi, ms, roll_arm, ix, h_s, k_theta, c_theta, iy, v_min = (
        consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6], consts[7], consts[8],
        consts[9], consts[10], consts[11], consts[12], consts[13])
    for i in range(fx.shape[0]):
        fxb_sum = 0.0
        fyb_sum = 0.0
        mz_total = 0.0
        for w in range(4):
            fxb = fx[i, w] * cos_d[i, w] - fy[i, w] * sin_d[i, w]
            fyb = fx[i, w] * sin_d[i, w] + fy[i, w] * cos_d[i, w]
            fxb_sum += fxb
            fyb_sum += fyb
            mz_total += x_w[w] * fyb - y_w[w] * fxb + mz[i, w]
        vx, vy, r = body[3][i], body[4][i], body[5][i]
        roll, roll_rate, pitch, pitch_rate = body[6][i], body[7][i], body[8][i], body[9][i]
        drag = drag_k * vx * abs(vx)
        ax = (fxb_sum - drag) / m + g_x[i]
        ay = fyb_sum / m + g_y[i]
        dr = mz_total / iz
        ddphi = (ms * (ay - g_y[i]) * roll_arm + ms * g_n[i] * roll_arm * math.sin(roll) - k_phi * roll
                 - c_phi * roll_rate) / ix
        ddtheta = (-ms * (ax - g_x[i]) * h_s + ms * g_n[i] * h_s * math.sin(pitch) - k_theta * pitch
                   - c_theta * pitch_rate) / iy
        vx_new = vx + dt * (ax + r * vy)
        vy_new = vy + dt * (ay - r * vx_new)
        r_new = r + dt * dr
        roll_rate_new = roll_rate + dt * ddphi
        pitch_rate_new = pitch_rate + dt * ddtheta
        heading = body[2][i] + dt * r_new
        ch, sh = math.cos(heading), math.sin(heading)
        new_body[0, i] = body[0][i] + dt * (vx_new * ch - vy_new * sh)
        new_body[1, i] = body[1][i] + dt * (vx_new * sh + vy_new * ch)
        new_body[2, i] = heading
        new_body[3, i] = vx_new
        new_body[4, i] = vy_new
        new_body[5, i] = r_new
        new_body[6, i] = roll + dt * roll_rate_new
        new_body[7, i] = roll_rate_new
        new_body[8, i] = pitch + dt * pitch_rate_new
        new_body[9, i] = pitch_rate_new
        new_body[10, i] = ax
        new_body[11, i] = ay
        # tyre deflections: implicit in the decay term, slip velocity with the new wheel speed; a sliding
        # contact patch cannot deflect further than where the force saturates
        for w in range(4):
            v_reg = max(abs(v_cx[i, w]), v_min)
            sk, sa = sigma_k[i, w], sigma_a[i, w]
            u = (deflection_long[i, w] + dt * (omega_new[i, w] * r_e[i, w] - v_cx[i, w])) / (1.0 + dt * v_reg / sk)
            v = (deflection_lat[i, w] - dt * v_cy[i, w]) / (1.0 + dt * v_reg / sa)
            new_long[i, w] = min(max(u, -1.0 * sk), 1.5 * sk)
            new_lat[i, w] = min(max(v, -3.0 * sa), 3.0 * sa)


# --------------------------------------------------------------------------- output sampling


@numba.njit(inline="always")
def _accumulate(s0: FloatArray, s1: FloatArray, i: int, q: int, value: float, weight: float) -> None:
    """One value into the running bin sums of :class:`~.sampling.TriangleDecimator`: ``s0 += v``, ``s1 += f v``."""
    s0[i, q] += value
    if weight > 0.0:
        s1[i, q] += weight * value


@numba.njit(cache=True, nogil=True)
def accumulate_2d(s0: FloatArray, s1: FloatArray, values: FloatArray, weight: float) -> None:
    """:func:`_accumulate` over ``(n_runs, n_quantities)`` values (:meth:`~.sampling.TriangleDecimator.add`)."""
    for i in range(values.shape[0]):
        for q in range(values.shape[1]):
            _accumulate(s0, s1, i, q, values[i, q], weight)


@numba.njit(cache=True, nogil=True)
def fill_rows(buf: FloatArray, blocks: Any, block_cols: Any, columns: Any, column_cols: Any, pairs: FloatArray,
              pair_col: int, s0: FloatArray, s1: FloatArray, weight: float, accumulate: bool) -> None:
    """Copy one step's outputs into the row buffer ``buf`` ``(n, n_quantities)``, then accumulate it.

    ``blocks`` are ``(n, 4)`` arrays written to columns ``block_cols[k] .. block_cols[k] + 3``, ``columns``
    ``(n,)`` arrays written to ``column_cols[k]``, ``pairs`` (``(n, >= 2)``, its first two columns) to
    ``pair_col, pair_col + 1``. With ``accumulate`` the row is added to the decimator's bin sums ``s0``, ``s1``
    with weight ``weight`` (:func:`_accumulate`, as :meth:`~.sampling.TriangleDecimator.add`).
    """
    for i in range(buf.shape[0]):
        for k in range(len(blocks)):
            block = blocks[k]
            c0 = block_cols[k]
            for w in range(4):
                buf[i, c0 + w] = block[i, w]
        for k in range(len(columns)):
            buf[i, column_cols[k]] = columns[k][i]
        buf[i, pair_col] = pairs[i, 0]
        buf[i, pair_col + 1] = pairs[i, 1]
        if accumulate:
            for q in range(buf.shape[1]):
                _accumulate(s0, s1, i, q, buf[i, q], weight)


# --------------------------------------------------------------------------- steering


@numba.njit(inline="always")
def _kingpin_moments(c: FloatArray, fx_l: float, fy_l: float, mz_l: float, fx_r: float, fy_r: float, mz_r: float
                     ) -> tuple[float, float]:
    """Moments about the left and right kingpin axes, ``Mz - t_m Fy -/+ s Fx`` (:func:`~.steering.kingpin_moments`)."""
    t_m, scrub = c[0], c[1]
    return mz_l - t_m * fy_l - scrub * fx_l, mz_r - t_m * fy_r + scrub * fx_r


@numba.njit(inline="always")
def _steering_wheel_torque(c: FloatArray, m_left: float, m_right: float, rate: float, tanh_rate: float) -> float:
    """``My_SW`` (N m) from the kingpin moments, the steering-wheel rate and ``tanh(rate / 0.05)``
    (:func:`~.steering.steering_wheel_torque`)."""
    load = -(m_left + m_right) / c[2] * c[3]
    return load + c[4] * rate + c[5] * tanh_rate


@numba.njit(cache=True, nogil=True)
def kingpin_moments_2d(c: FloatArray, fx: FloatArray, fy: FloatArray, mz: FloatArray, m_left: FloatArray,
                       m_right: FloatArray) -> None:
    """:func:`_kingpin_moments` of rows ``(n, >= 2)`` (columns left, right front wheel) into ``(n,)`` arrays.

    ``c`` = (mechanical trail, scrub radius, steering ratio, assist fraction, column damping, column friction).
    """
    for i in range(fx.shape[0]):
        m_left[i], m_right[i] = _kingpin_moments(c, fx[i, 0], fy[i, 0], mz[i, 0], fx[i, 1], fy[i, 1], mz[i, 1])


@numba.njit(cache=True, nogil=True)
def steering_wheel_torque_flat(c: FloatArray, m_left: FloatArray, m_right: FloatArray, rate: FloatArray,
                               tanh_rate: FloatArray, out: FloatArray) -> None:
    """:func:`_steering_wheel_torque` over 1-d arrays; ``c`` as in :func:`kingpin_moments_2d`."""
    for i in range(out.shape[0]):
        out[i] = _steering_wheel_torque(c, m_left[i], m_right[i], rate[i], tanh_rate[i])


@numba.njit(cache=True, nogil=True)
def steering_torque_rows(c: FloatArray, fx: FloatArray, fy: FloatArray, mz: FloatArray, rate: FloatArray,
                         tanh_rate: FloatArray, out: FloatArray) -> None:
    """Kingpin moments of the front wheels (columns 0, 1 of ``(n, 4)`` forces), then ``My_SW`` into ``out``."""
    for i in range(out.shape[0]):
        m_left, m_right = _kingpin_moments(c, fx[i, 0], fy[i, 0], mz[i, 0], fx[i, 1], fy[i, 1], mz[i, 1])
        out[i] = _steering_wheel_torque(c, m_left, m_right, rate[i], tanh_rate[i])
