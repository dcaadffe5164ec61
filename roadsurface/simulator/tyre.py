"""Magic Formula tyre model, MF 5.2 and MF 6.1 / 6.2 forms, vectorised over any array shape.

Implements the steady-state Magic Formula of H. B. Pacejka, *Tire and Vehicle
Dynamics*, 3rd ed., 2012, section 4.3.2, equations (4.E1)-(4.E78). Which form is
evaluated follows the parameter set's version (:attr:`TyreParams.is_mf6`, the
file's FITTYP):

* MF 5.2 (FITTYP 5, 6, 52): no inflation-pressure terms, cornering stiffness
  ``PKY1 Fz0' sin(2 atan(Fz / (PKY2 Fz0')))``, camber through LGAX / LGAY / LGAZ.
  This path is the one roadsurface has always evaluated, unchanged.
* MF 6.1 (FITTYP 61; 62 uses the same force and moment equations): the pressure
  terms with dp_i = (INFLPRES - NOMPRES) / NOMPRES (4.E2b) in mu_x, K_x (4.E13,
  4.E15), mu_y, K_ya (4.E23, 4.E25), the camber stiffness (4.E30) and the trail and
  residual torque (4.E42, 4.E47); K_ya = PKY1 Fz0' (1 + PPY1 dp_i) (1 - PKY3 |g|)
  sin(PKY4 atan(Fz / ((PKY2 + PKY5 g^2) (1 + PPY2 dp_i) Fz0'))) (4.E25); camber
  through gamma* directly with the camber stiffness K_yg0 in S_Hy (4.E27-4.E30), PEY5,
  RBX3, RBY4, QBZ6, QDZ10-11 (4.E24, 4.E54, 4.E62, 4.E40, 4.E47); rolling resistance
  with its load and pressure exponents QSY7-8; rolling radius with Q_RE0. For a file
  at its nominal pressure dp_i = 0 and every pressure factor is 1.

Both: no turn slip (all zeta_i = 1), no speed-dependent friction decay
(lambda*_mu = lambda'_mu = lambda_mu, eqs 4.E7-4.E8 with LMUV = 0 and A_mu = 1).
Equation numbers are cited next to the code.

Axes and signs (ISO 8855, Pacejka 2012 ch. 4): x forward, y left, z up at the
contact point.

This module is longer than the project's usual 600 lines on purpose: the
equations (4.E1)-(4.E78) are kept together, in the book's order, so that each
can be checked against the next one (the Gymnasium CartPole style of one
physics model in one readable place); splitting pure slip, combined slip and
the aligning moment apart would scatter shared intermediate terms.

* ``kappa`` -- longitudinal slip ratio, ``kappa = (Omega r_e - V_cx) / |V_cx|``:
  positive while driving (Fx > 0), -1 for a locked wheel moving forward.
* ``alpha`` -- slip angle (rad), ``tan(alpha) = -V_cy / |V_cx|``: a positive
  alpha gives a positive (leftward) side force, so the cornering stiffness is
  positive. The aligning moment of a forward-rolling tyre is then negative for
  a positive side force (the force acts a pneumatic trail behind the centre).
* ``gamma`` -- camber (inclination) angle (rad), positive with the top of the
  wheel leaning to the left (+y).
* ``vx`` (optional) -- wheel-centre forward speed (m/s); only its sign is used:
  rolling backwards reverses the pneumatic trail and residual torque
  (sgn(V_cx) in eqs 4.E42 and 4.E47).

Road friction: ``lambda_mu`` multiplies the file's LMUX and LMUY (the friction
scaling factors lambda_mu_x = lambda_mu_y); :func:`friction_scale` turns a road
friction coefficient into that factor. With LMUX = LMUY = 1 in the file, a road
of ``mu_road`` gets ``lambda_mu = mu_road / PDY1``.

Low-speed regularisation (slip definitions that stay finite at standstill,
relaxation lengths) is the caller's job: :func:`relaxation_lengths` gives the
MF 5.2 relaxation lengths for it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib.resources import as_file, files
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from roadsurface.simulator import _kernels
from roadsurface.simulator.tir import TirFileError, TyreParams, read_tir

__all__ = [
    "DEFAULT_TIR",
    "DEFAULT_TYRE_NAME",
    "TirFileError",
    "TyreParams",
    "combined_slip_weights",
    "cornering_stiffness",
    "default_tyre",
    "effective_rolling_radius",
    "friction_scale",
    "longitudinal_stiffness",
    "available_tyres",
    "peak_friction",
    "read_tir",
    "relaxation_lengths",
    "rolling_resistance_moment",
    "tyre_by_name",
    "tyre_forces",
]

FloatArray = NDArray[np.float64]

#: File name of the shipped default tyre (roadsurface/simulator/data/).
DEFAULT_TIR = "c_class_205_55R16.tir"

#: Small numbers that keep the divisions of the MF finite (Pacejka 2012, "epsilon"
#: in eqs 4.E18, 4.E26, 4.E39): for B = K / (C D + eps) with D = 0 at Fz = 0.
_EPS_FORCE = 1e-6  # N
_EPS_STIFFNESS = 1e-6  # N/rad
_EPS_MU = 1e-12  # -, keeps B_t = ... / lambda_muy finite on a frictionless road (lambda_mu = 0)


def default_tyre() -> TyreParams:
    """The shipped 205/55 R16 MF 5.2 tyre (``roadsurface/simulator/data/c_class_205_55R16.tir``).

    Hand-written, not a fit to measurements (see :func:`available_tyres`).

    Example
    -------
    >>> p = default_tyre()
    >>> p.fnomin
    4000.0
    """
    resource = files("roadsurface.simulator") / "data" / DEFAULT_TIR
    with as_file(resource) as path:
        return read_tir(path)


@dataclass(frozen=True)
class _ShippedTyre:
    """A tyre property file shipped in ``roadsurface/simulator/data/``."""

    file: str  # file name in the data folder
    convention: str  # sign convention of the file (read_tir's ``convention``)
    label: str  # one line: size, MF version, provenance


#: Name of :func:`default_tyre` in the registry (what a vehicle's ``"tyre": "default"`` means).
DEFAULT_TYRE_NAME = "c_class_205_55R16"

_SHIPPED_TYRES: dict[str, _ShippedTyre] = {
    DEFAULT_TYRE_NAME: _ShippedTyre(
        DEFAULT_TIR,
        "pacejka",
        "205/55 R16 passenger-car tyre, MF 5.2, hand-written, not a fit to measurements "
        "(default of the C-class hatchback)",
    ),
    "mf61_205_60R15": _ShippedTyre(
        "mf61_205_60R15.tir",
        "iso",
        "205/60 R15 passenger-car tyre, MF 6.1 at 2.0 bar, fitted to measurements "
        "(MF-Tyre example set, as published in Modelica ExternData, BSD-2-Clause)",
    ),
}


def available_tyres() -> dict[str, str]:
    """The shipped tyres: name -> one-line label (size, MF version, provenance).

    A label says "fitted to measurements" for a published fit and "hand-written"
    for a set written without measurements. The sources and licences are in
    ``roadsurface/simulator/data/TYRES.md`` and ``docs/tyres.md``.

    Example
    -------
    >>> sorted(available_tyres())
    ['c_class_205_55R16', 'mf61_205_60R15']
    >>> "hand-written" in available_tyres()["c_class_205_55R16"]
    True
    """
    return {name: tyre.label for name, tyre in _SHIPPED_TYRES.items()}


def tyre_by_name(name_or_path: str | os.PathLike[str]) -> TyreParams:
    """A tyre by registry name (:func:`available_tyres`), ``"default"``, or ``.tir`` path.

    Parameters
    ----------
    name_or_path : str or path-like
        ``"default"`` (:func:`default_tyre`), a shipped name such as
        ``"mf61_205_60R15"``, or the path of a ``.tir`` file. A file is read with
        ``convention="auto"``: ISO-W files (PKY1 < 0, as TNO and Adams write them)
        are mirrored into the Pacejka convention, see :func:`~.tir.read_tir`.

    Returns
    -------
    TyreParams

    Raises
    ------
    TirFileError
        Neither a shipped name nor an existing file (the message lists the names), or
        a file :func:`~.tir.read_tir` refuses.

    Example
    -------
    >>> p = tyre_by_name("mf61_205_60R15")
    >>> p.fittyp, p.pky1 > 0, p.nompres
    (61, True, 200000.0)
    """
    if isinstance(name_or_path, str):
        if name_or_path == "default":
            return default_tyre()
        shipped = _SHIPPED_TYRES.get(name_or_path)
        if shipped is not None:
            with as_file(files("roadsurface.simulator") / "data" / shipped.file) as path:
                return read_tir(path, convention=shipped.convention)
    path = Path(name_or_path)
    if not path.is_file():
        raise TirFileError(
            f"tyre {str(name_or_path)!r}: not a shipped tyre (one of 'default', "
            f"{', '.join(repr(n) for n in _SHIPPED_TYRES)}) and no such .tir file"
        )
    return read_tir(path, convention="auto")


def _as_float(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _scalar_or_array(x: Any) -> Any:
    """Python float for a scalar (cheap arithmetic), float array otherwise."""
    if np.ndim(x) == 0:
        return float(x)
    return np.asarray(x, dtype=np.float64)


# ---------------------------------------------------------------------------------------
# Small building blocks. The model is evaluated every integration step for every wheel
# of every run, so terms whose coefficients are zero (shifts of a symmetric tyre, camber
# terms at zero camber) are skipped instead of multiplying whole arrays by zero; the
# results are identical to evaluating the full expressions.
# ---------------------------------------------------------------------------------------
def _is_zero(x: Any) -> bool:
    """True for a Python scalar equal to zero (an array is never treated as zero)."""
    return isinstance(x, float | int) and x == 0.0


def _is_one(x: Any) -> bool:
    return not isinstance(x, np.ndarray) and x == 1.0


def _abs(x: Any) -> Any:
    """|x|, staying a Python float for a Python float (cheaper scalar arithmetic)."""
    return abs(x) if isinstance(x, float | int) else np.abs(x)


def _lin(c0: float, c1: float, dfz: Any) -> Any:
    """c0 + c1 dfz (the MF's linear load dependence), a scalar when c1 == 0."""
    return c0 if c1 == 0.0 else c0 + c1 * dfz


def _quad(c0: float, c1: float, c2: float, dfz: Any) -> Any:
    """c0 + c1 dfz + c2 dfz^2, a scalar when c1 == c2 == 0."""
    if c2 == 0.0:
        return _lin(c0, c1, dfz)
    return c0 + dfz * (c1 + c2 * dfz)


def _cap_one(e: Any) -> Any:
    """Curvature factors are limited to E <= 1 (4.E14, 4.E24, 4.E44, 4.E56, 4.E64)."""
    return np.minimum(e, 1.0) if isinstance(e, np.ndarray) else min(e, 1.0)


def _mf_angle(b: Any, c: Any, e: Any, x: Any) -> Any:
    """C atan(B x - E (B x - atan(B x))): the argument of sin / cos in every MF curve.

    Pacejka 2012 eq. (4.6): y = D sin[C arctan{B x - E (B x - arctan B x)}].
    Works in place on its own temporaries (never on ``b``, ``e`` or ``x``).
    """
    bx = b * x
    if not (isinstance(bx, np.ndarray) and bx.ndim > 0):  # scalars: plain expression
        if _is_zero(e):
            return c * np.arctan(bx)
        return c * np.arctan(bx - e * (bx - np.arctan(bx)))
    if _is_zero(e):
        out = np.arctan(bx, out=bx)
    else:
        out = np.arctan(bx)
        np.subtract(bx, out, out=out)  # B x - atan(B x)
        out *= e
        np.subtract(bx, out, out=out)  # B x - E (B x - atan(B x))
        np.arctan(out, out=out)
    if c != 1.0:
        out *= c
    return out


def _cos_mf(b: Any, c: Any, e: Any, x: Any) -> Any:
    """cos(C atan(B x - E (B x - atan B x))); for C = 1, E = 0 exactly 1 / sqrt(1 + (B x)^2)."""
    if c == 1.0 and _is_zero(e):
        bx = b * x
        if isinstance(bx, np.ndarray) and bx.ndim > 0:
            bx *= bx
            bx += 1.0
            np.sqrt(bx, out=bx)
            return np.reciprocal(bx, out=bx)
        return 1.0 / np.sqrt(1.0 + bx * bx)
    angle = _mf_angle(b, c, e, x)
    if isinstance(angle, np.ndarray) and angle.ndim > 0:
        return np.cos(angle, out=angle)
    return np.cos(angle)


def _sin_mf(b: Any, c: Any, e: Any, x: Any) -> Any:
    """sin(C atan(B x - E (B x - atan B x))), the Magic Formula divided by D (4.6)."""
    angle = _mf_angle(b, c, e, x)
    if isinstance(angle, np.ndarray) and angle.ndim > 0:
        return np.sin(angle, out=angle)
    return np.sin(angle)


def _load_increment(p: TyreParams, fz: FloatArray) -> tuple[float, FloatArray]:
    """Fz0' = LFZO Fz0 (4.E1) and dfz = (Fz - Fz0') / Fz0' (4.E2a)."""
    fz0p = p.fnomin * p.lfzo  # N
    return fz0p, fz / fz0p - 1.0


def _pressure_factor(c1: float, c2: float, dpi: float) -> float:
    """1 + c1 dp_i + c2 dp_i^2, the MF 6.1 pressure factor (4.E13, 4.E15, 4.E23)."""
    return 1.0 + dpi * (c1 + c2 * dpi)


def _camber(p: TyreParams, gamma_s: Any) -> tuple[Any, Any, Any]:
    """Camber seen by Fx, Fy, Mz: gamma* LGAX/LGAY/LGAZ in MF 5.2, gamma* itself in MF 6.1 (4.E4)."""
    if p.is_mf6:
        return gamma_s, gamma_s, gamma_s
    return gamma_s * p.lgax, gamma_s * p.lgay, gamma_s * p.lgaz


def _mu_x(p: TyreParams, dfz: Any, gamma_x: Any, lmux: Any) -> Any:
    """Longitudinal friction coefficient (4.E13); MF 6.1 adds (1 + pPx3 dp_i + pPx4 dp_i^2)."""
    mu = _lin(p.pdx1, p.pdx2, dfz) * ((1.0 - p.pdx3 * gamma_x * gamma_x) * lmux)
    if p.is_mf6:
        dpi = p.pressure_increment
        if dpi != 0.0:
            mu = mu * _pressure_factor(p.ppx3, p.ppx4, dpi)
    return mu


def _mu_y(p: TyreParams, dfz: Any, gamma_y: Any, lmuy: Any) -> Any:
    """Lateral friction coefficient (4.E23); MF 6.1 adds (1 + pPy3 dp_i + pPy4 dp_i^2)."""
    mu = _lin(p.pdy1, p.pdy2, dfz) * ((1.0 - p.pdy3 * gamma_y * gamma_y) * lmuy)
    if p.is_mf6:
        dpi = p.pressure_increment
        if dpi != 0.0:
            mu = mu * _pressure_factor(p.ppy3, p.ppy4, dpi)
    return mu


def _kx(p: TyreParams, fz: Any, dfz: Any) -> Any:
    """Longitudinal slip stiffness K_xkappa = Fz (pKx1 + pKx2 dfz) exp(pKx3 dfz) LKX (4.E15), N.

    MF 6.1 multiplies by (1 + pPx1 dp_i + pPx2 dp_i^2).
    """
    k = fz * _lin(p.pkx1 * p.lkx, p.pkx2 * p.lkx, dfz)
    if p.is_mf6:
        dpi = p.pressure_increment
        if dpi != 0.0:
            k = k * _pressure_factor(p.ppx1, p.ppx2, dpi)
    return k if p.pkx3 == 0.0 else k * np.exp(p.pkx3 * dfz)


def _ky(p: TyreParams, fz: Any, fz0p: float, gamma_y: Any) -> Any:
    """Cornering stiffness K_yalpha (4.E25), N/rad.

    MF 5.2: K_ya = pKy1 Fz0' sin[2 atan{Fz / (pKy2 Fz0')}] (1 - pKy3 |gamma*|) LKY,
    evaluated with sin(2 atan u) = 2 u / (1 + u^2). MF 6.1: :func:`_ky_mf6`.
    """
    if p.is_mf6:
        return _ky_mf6(p, fz, fz0p, gamma_y)
    u = fz / (p.pky2 * fz0p)
    scale = (2.0 * p.pky1 * fz0p * p.lky) * (1.0 - p.pky3 * _abs(gamma_y))
    return scale * u / (1.0 + u * u)


def _ky_mf6(p: TyreParams, fz: Any, fz0p: float, gamma_s: Any) -> Any:
    """MF 6.1 cornering stiffness (4.E25), N/rad.

    K_ya = pKy1 Fz0' (1 + pPy1 dp_i) (1 - pKy3 |gamma*|)
           sin[pKy4 atan{Fz / ((pKy2 + pKy5 gamma*^2) (1 + pPy2 dp_i) Fz0')}] LKY;
    pKy4 = 2 with no pressure or camber terms is the MF 5.2 form.
    """
    dpi = p.pressure_increment
    peak_load = (p.pky2 + p.pky5 * gamma_s * gamma_s) * ((1.0 + p.ppy2 * dpi) * fz0p)  # N
    u = fz / peak_load
    scale = (p.pky1 * fz0p * p.lky * (1.0 + p.ppy1 * dpi)) * (1.0 - p.pky3 * _abs(gamma_s))
    if p.pky4 == 2.0:
        return (2.0 * scale) * u / (1.0 + u * u)  # sin(2 atan u)
    return scale * np.sin(p.pky4 * np.arctan(u))


def _g_xa(
    p: TyreParams, kappa: FloatArray, alpha_s: FloatArray, dfz: Any, gamma_sq: Any = 0.0
) -> Any:
    """Combined-slip weighting G_xa of Fx (4.E51-4.E57; MF 6.1: + rBx3 gamma*^2 in B_xa).

    G_xa = cos[C_xa atan{B_xa a_s - E_xa (B_xa a_s - atan(B_xa a_s))}] / G_xa0,
    a_s = alpha* + S_Hxa, G_xa0 the same at a_s = S_Hxa,
    B_xa = rBx1 cos[atan(rBx2 kappa)] LXAL, C_xa = rCx1, E_xa = rEx1 + rEx2 dfz, S_Hxa = rHx1;
    cos(atan(u)) = 1 / sqrt(1 + u^2).
    """
    rbx2_kappa = p.rbx2 * kappa
    rbx = p.rbx1 if _is_zero(gamma_sq) else p.rbx1 + p.rbx3 * gamma_sq  # (4.E54)
    b_xa = (rbx * p.lxal) / np.sqrt(1.0 + rbx2_kappa * rbx2_kappa)  # -
    e_xa = _cap_one(_lin(p.rex1, p.rex2, dfz))  # -
    shxa = p.rhx1  # rad
    if shxa == 0.0:
        return _cos_mf(b_xa, p.rcx1, e_xa, alpha_s)  # G_xa0 = cos(0) = 1
    return _cos_mf(b_xa, p.rcx1, e_xa, alpha_s + shxa) / _cos_mf(b_xa, p.rcx1, e_xa, shxa)


def _g_yk(
    p: TyreParams, kappa: FloatArray, alpha_s: FloatArray, dfz: Any, gamma_sq: Any = 0.0
) -> Any:
    """Combined-slip weighting G_yk of Fy (4.E59-4.E65; MF 6.1: + rBy4 gamma*^2 in B_yk).

    G_yk = cos[C_yk atan{B_yk k_s - E_yk (B_yk k_s - atan(B_yk k_s))}] / G_yk0,
    k_s = kappa + S_Hyk, G_yk0 the same at k_s = S_Hyk,
    B_yk = rBy1 cos[atan{rBy2 (alpha* - rBy3)}] LYKA, C_yk = rCy1, E_yk = rEy1 + rEy2 dfz,
    S_Hyk = rHy1 + rHy2 dfz.
    """
    rby2_alpha = p.rby2 * (alpha_s - p.rby3)
    rby = p.rby1 if _is_zero(gamma_sq) else p.rby1 + p.rby4 * gamma_sq  # (4.E62)
    b_yk = (rby * p.lyka) / np.sqrt(1.0 + rby2_alpha * rby2_alpha)  # -
    e_yk = _cap_one(_lin(p.rey1, p.rey2, dfz))  # -
    shyk = _lin(p.rhy1, p.rhy2, dfz)  # -
    if _is_zero(shyk):
        return _cos_mf(b_yk, p.rcy1, e_yk, kappa)  # G_yk0 = 1
    return _cos_mf(b_yk, p.rcy1, e_yk, kappa + shyk) / _cos_mf(b_yk, p.rcy1, e_yk, shyk)


def tyre_forces(
    p: TyreParams,
    kappa: ArrayLike,
    alpha: ArrayLike,
    Fz: ArrayLike,
    *,
    gamma: ArrayLike = 0.0,
    lambda_mu: ArrayLike = 1.0,
    lambda_k: ArrayLike = 1.0,
    vx: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Steady-state tyre forces and aligning moment, Magic Formula combined slip.

    MF 5.2 or MF 6.1 equations as the set's version says (module docstring), at the
    set's inflation pressure (``p.inflpres``) for MF 6.x.

    Parameters
    ----------
    p : TyreParams
        Tyre coefficients (:func:`default_tyre`, :func:`read_tir`).
    kappa : array_like
        Longitudinal slip ratio (-), positive when driving.
    alpha : array_like
        Slip angle (rad), positive alpha gives positive Fy.
    Fz : array_like
        Vertical load (N); values <= 0 (wheel off the ground) give zero forces.
    gamma : array_like, default 0
        Camber angle (rad).
    lambda_mu : array_like, default 1
        Road-friction scaling (>= 0), applied as LMUX = LMUY = lambda_mu times the
        file's LMUX / LMUY (see :func:`friction_scale`); 0 is a frictionless road.
    lambda_k : array_like, default 1
        Road scaling of the slip stiffnesses (> 0), applied as LKX = LKY =
        lambda_k times the file's LKX / LKY (see :func:`slip_stiffness_scale`).
    vx : array_like, optional
        Wheel-centre forward speed (m/s); only its sign is used (rolling backwards
        reverses the trail and residual torque). ``None`` means forward.

    Returns
    -------
    Fx, Fy, Mz : ndarray
        Longitudinal force (N), lateral force (N), aligning moment (N m), all of the
        broadcast shape of the inputs.

    Example
    -------
    >>> p = default_tyre()
    >>> Fx, Fy, Mz = tyre_forces(p, 0.0, 0.02, 4000.0)
    >>> bool(Fy > 0 and Mz < 0)
    True
    """
    arrays = [_as_float(x) for x in (kappa, alpha, Fz, gamma, lambda_mu, lambda_k)]
    gamma_array = arrays[3].ndim > 0
    sgn_vx = np.array(1.0) if vx is None else np.where(_as_float(vx) < 0.0, -1.0, 1.0)
    shape = np.broadcast_shapes(*(a.shape for a in arrays), sgn_vx.shape)
    flat = [np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1) for a in (*arrays, sgn_vx)]
    fx, fy, mz = (np.empty(shape) for _ in range(3))
    kappa_f, alpha_f, fz_f, gamma_f, lam_f, lam_k_f, sgn_f = flat
    _kernels.tyre_forces_flat(_kernels.tyre_record(p), kappa_f, alpha_f, fz_f, gamma_f, lam_f, lam_k_f, sgn_f,
                              gamma_array, fx.reshape(-1), fy.reshape(-1), mz.reshape(-1))
    return fx, fy, mz


def _full(x: Any, shape: tuple[int, ...]) -> FloatArray:
    """``x`` as a float array of the broadcast shape (a no-op when it has it already)."""
    if isinstance(x, np.ndarray) and x.shape == shape:
        return x
    return np.broadcast_to(np.asarray(x, dtype=np.float64), shape).copy()


def combined_slip_weights(
    p: TyreParams, kappa: ArrayLike, alpha: ArrayLike, Fz: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """The combined-slip weighting functions (G_xa, G_yk) of MF 5.2 (4.E51, 4.E59).

    G_xa multiplies the pure-slip Fx0 by the effect of the slip angle, G_yk the
    pure-slip Fy0 by the effect of the slip ratio; both are 1 when the other slip
    is zero (with zero shifts RHX1, RHY1, RHY2).
    """
    kappa_a = _as_float(kappa)
    alpha_s = np.tan(_as_float(alpha))
    fz = np.maximum(_as_float(Fz), 0.0)
    _, dfz = _load_increment(p, fz)
    shape = np.broadcast_shapes(kappa_a.shape, alpha_s.shape, fz.shape)
    return _full(_g_xa(p, kappa_a, alpha_s, dfz), shape), _full(_g_yk(p, kappa_a, alpha_s, dfz), shape)


def friction_scale(p: TyreParams, mu_road: ArrayLike) -> FloatArray:
    """The lambda_mu that gives the tyre a peak lateral friction ``mu_road`` at nominal load.

    At Fz = Fz0 (dfz = 0 when LFZO = 1), zero camber, mu_y = PDY1 LMUY lambda_mu
    (4.E23), so ``lambda_mu = mu_road / (PDY1 LMUY)`` (with LFZO != 1 the exact
    dfz = 1 / LFZO - 1 is used). The same factor scales LMUX, so the peak
    longitudinal friction becomes mu_road PDX1 / PDY1 (1.15 mu_road for the
    shipped tyre): the tyre's own x/y friction ratio is kept.

    Raises
    ------
    ValueError
        If ``mu_road`` is negative or not finite.

    Example
    -------
    >>> p = default_tyre()
    >>> float(friction_scale(p, 0.5))
    0.5
    """
    mu = _as_float(mu_road)
    if not np.all(np.isfinite(mu)) or np.any(mu < 0.0):
        raise ValueError(f"mu_road must be finite and >= 0, got {mu_road!r}")
    dfz_nominal = 1.0 / p.lfzo - 1.0
    mu_y_unit = _mu_y(p, dfz_nominal, 0.0, p.lmuy)  # mu_y at Fz0 with lambda_mu = 1
    return np.asarray(mu / mu_y_unit, dtype=np.float64)


def slip_stiffness_scale(
    mu_road: ArrayLike, reference_mu: float = 0.9, exponent: float = 0.5
) -> FloatArray:
    """Road scaling ``lambda_k`` of the tyre's slip stiffnesses: ``min(1, mu / mu_ref) ** exponent``.

    The friction factors LMUX / LMUY lower only the peak of the force curve; in
    the Magic Formula the slope at zero slip (K_x, K_y) stays that of the dry
    road. Measurements show that the initial slope falls on slippery roads as
    well - the basis of slip-based friction estimation (Gustafsson, "Slip-based
    tire-road friction estimation", Automatica 33(6), 1997, ref. [12] of the
    thesis; Pacejka 2012 sec. 4.3.2 provides LKX / LKY for such scaling). With
    the default exponent 0.5 the stiffness on wet (mu 0.5) is 75 % and on ice
    (mu 0.1) 33 % of dry asphalt's (mu_ref 0.9); roads at or above ``mu_ref``
    keep the tyre file's stiffness. ``exponent = 0`` turns the effect off.

    Example
    -------
    >>> [round(float(x), 3) for x in slip_stiffness_scale([0.1, 0.5, 0.9, 1.2])]
    [0.333, 0.745, 1.0, 1.0]
    """
    mu = np.maximum(_as_float(mu_road), 0.0)
    if reference_mu <= 0 or exponent < 0:
        raise ValueError(f"need reference_mu > 0 and exponent >= 0, got {reference_mu}, {exponent}")
    return np.minimum(mu / reference_mu, 1.0) ** exponent


def cornering_stiffness(p: TyreParams, Fz: ArrayLike, gamma: ArrayLike = 0.0) -> FloatArray:
    """Cornering stiffness K_yalpha = dFy0/dalpha at alpha_y = 0 (N/rad), (4.E25).

    MF 5.2: ``K_ya = PKY1 Fz0' sin(2 atan(Fz / (PKY2 Fz0'))) (1 - PKY3 |gamma|) LKY``;
    MF 6.1: ``PKY1 Fz0' (1 + PPY1 dp_i) (1 - PKY3 |gamma|) sin(PKY4 atan(Fz / ((PKY2 +
    PKY5 gamma^2) (1 + PPY2 dp_i) Fz0'))) LKY``. With zero horizontal shift (PHY1 = PHY2
    = 0 and no camber) this is dFy/dalpha at alpha = kappa = 0, otherwise the slope at
    alpha_y = 0 (alpha = -S_Hy); it does not depend on the road friction.
    """
    fz = np.maximum(_as_float(Fz), 0.0)
    fz0p, _ = _load_increment(p, fz)
    _, gamma_y, _ = _camber(p, np.sin(_as_float(gamma)))
    return np.asarray(_ky(p, fz, fz0p, gamma_y), dtype=np.float64)


def longitudinal_stiffness(p: TyreParams, Fz: ArrayLike) -> FloatArray:
    """Longitudinal slip stiffness K_xkappa = dFx0/dkappa at kappa_x = 0 (N), (4.E15).

    MF 6.1 includes the pressure factor (1 + PPX1 dp_i + PPX2 dp_i^2).
    """
    fz = np.maximum(_as_float(Fz), 0.0)
    _, dfz = _load_increment(p, fz)
    return np.asarray(_kx(p, fz, dfz), dtype=np.float64)


def peak_friction(
    p: TyreParams, Fz: ArrayLike, lambda_mu: ArrayLike = 1.0, gamma: ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Peak friction coefficients (mu_x, mu_y) = (D_x / Fz, D_y / Fz) in pure slip (4.E13, 4.E23).

    The pure-slip peak forces are D_x = mu_x Fz and D_y = mu_y Fz (plus the
    vertical shifts S_Vx, S_Vy: zero for the hand-written tyre, a few N for a fitted
    one). Decreases with load when PDX2 / PDY2 < 0; MF 6.1 includes the pressure
    factors (1 + PPX3 dp_i + PPX4 dp_i^2), (1 + PPY3 dp_i + PPY4 dp_i^2).
    """
    fz = np.maximum(_as_float(Fz), 0.0)
    _, dfz = _load_increment(p, fz)
    lam = _as_float(lambda_mu)
    gamma_x, gamma_y, _ = _camber(p, np.sin(_as_float(gamma)))
    mu_x = _mu_x(p, dfz, gamma_x, p.lmux * lam)
    mu_y = _mu_y(p, dfz, gamma_y, p.lmuy * lam)
    shape = np.broadcast_shapes(np.shape(mu_x), np.shape(mu_y))
    return (
        np.broadcast_to(np.asarray(mu_x, dtype=np.float64), shape).copy(),
        np.broadcast_to(np.asarray(mu_y, dtype=np.float64), shape).copy(),
    )


def effective_rolling_radius(p: TyreParams, Fz: ArrayLike) -> FloatArray:
    """Effective rolling radius r_e (m): V_x = Omega r_e in free rolling.

    MF-Tyre 5.2 form (``.tir`` keys BREFF, DREFF, FREFF; Pacejka 2012 ch. 8-9):

        rho_Fz = Fz / Cz                         (vertical deflection of a linear tyre, m)
        rho_d  = rho_Fz / (Fz0 / Cz) = Fz / Fz0  (normalised deflection, -)
        r_e    = R0 - (Fz0 / Cz) (DREFF atan(BREFF rho_d) + FREFF rho_d)

    At Fz = Fz0 the shipped tyre gives r_e = R0 - 0.46 rho_Fz0, between the loaded
    radius R0 - rho_Fz and R0 (so for 0.5-2 Fz0); above Fz0 r_e hardly changes with
    load (dr_e/dFz ~ 0.1 of the loaded radius's), the radial-tyre behaviour the
    BREFF/DREFF/FREFF form was made for. Below ~0.4 Fz0 this
    form (with DREFF BREFF + FREFF > 1, as in published MF-Swift files) puts r_e
    slightly under the loaded radius; r_e(0) = R0.

    MF 6.x sets replace R0 by the free radius at rest R_Omega = Q_RE0 R0 (MF-Tyre 6.1;
    its speed growth Q_V1 (Omega R0 / V0)^2 needs the wheel speed and is left out), so
    r_e(0) = Q_RE0 R0; the vertical stiffness is the file's linear
    VERTICAL_STIFFNESS (its pressure and quadratic terms PFZ1, Q_FZ2 are not read).
    """
    r_e, _, _ = _rolling_radius_and_relaxation(p, Fz, 0.0)
    return r_e


def relaxation_lengths(
    p: TyreParams, Fz: ArrayLike, gamma: ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Relaxation lengths (sigma_kappa, sigma_alpha) in m, MF-Tyre 5.2 (keys PTX1-3, PTY1-2).

        sigma_kappa = Fz (PTX1 + PTX2 dfz) exp(-PTX3 dfz) (R0 / Fz0') LSGKP
        sigma_alpha = PTY1 sin(2 atan(Fz / (PTY2 Fz0'))) (1 - PKY3 |gamma|) R0 LFZO LSGAL

    Use with the first-order slip lag d(kappa')/dt = (kappa - kappa') |V_x| / sigma_kappa
    (Pacejka 2012 sec. 7.2) to keep slips finite near standstill.
    """
    _, sigma_kappa, sigma_alpha = _rolling_radius_and_relaxation(p, Fz, gamma)
    return sigma_kappa, sigma_alpha


def _rolling_radius_and_relaxation(p: TyreParams, Fz: ArrayLike, gamma: ArrayLike
                                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(r_e, sigma_kappa, sigma_alpha) of the broadcast shape, from the compiled kernel (:mod:`._kernels`)."""
    fz, gam = _as_float(Fz), _as_float(gamma)
    shape = np.broadcast_shapes(fz.shape, gam.shape)
    out = [np.empty(shape) for _ in range(3)]
    _kernels.rolling_radius_flat(_kernels.tyre_record(p), *(np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1)
                                                          for a in (fz, gam)), *(o.reshape(-1) for o in out))
    return out[0], out[1], out[2]


ROLLING_SIGN_SPEED_M_S = 0.1
"""Default ``v_smooth`` of :func:`rolling_resistance_moment`: the speed scale of its smoothed sign (m/s)."""


def rolling_resistance_moment(
    p: TyreParams,
    Fz: ArrayLike,
    vx: ArrayLike,
    *,
    Fx: ArrayLike = 0.0,
    v_smooth: float = ROLLING_SIGN_SPEED_M_S,
    gamma: ArrayLike = 0.0,
) -> FloatArray:
    """Rolling resistance moment M_y about the wheel axis (N m), MF 5.2 (QSY1-QSY4) or MF 6.1.

    MF 5.2:

        |M_y| = Fz R0 (QSY1 + QSY2 Fx / Fz0 + QSY3 |V_x / V0| + QSY4 (V_x / V0)^4) LMY

    (Pacejka 2012 eq. 4.E70 without the MF 6.1 load-exponent, camber and pressure
    terms; V0 = LONGVL.) MF 6.1 (4.E70 with its load and pressure exponents):

        |M_y| = Fz0 R0 (QSY1 + QSY2 Fx / Fz0 + QSY3 |V_x / V0| + QSY4 (V_x / V0)^4
                + (QSY5 + QSY6 Fz / Fz0) gamma^2) (Fz / Fz0)^QSY7 (p_i / p_i0)^QSY8 LMY,

    normalised by Fz0 so that QSY7 = 1, p_i = p_i0, gamma = 0 is the MF 5.2 form (the
    exponents are those of the SAE J2452 rolling-resistance law, load^~0.9 and
    pressure^~-0.4). ``gamma`` (rad) is used by MF 6.x sets only. Sign: opposes rolling. A wheel rolling forward spins with
    positive omega_y (ISO: y to the left), so M_y < 0 for V_x > 0. The sign is
    smoothed as tanh(V_x / v_smooth) so the moment vanishes continuously at rest
    (no chatter); ``v_smooth`` in m/s.

    Example
    -------
    >>> p = default_tyre()
    >>> bool(rolling_resistance_moment(p, 4000.0, 10.0) < 0)
    True
    """
    if not v_smooth > 0.0:
        raise ValueError(f"v_smooth must be > 0 m/s, got {v_smooth!r}")
    fz_in, v, fx, gamma_a = _as_float(Fz), _as_float(vx), _as_float(Fx), _as_float(gamma)
    shape = np.broadcast_shapes(fz_in.shape, v.shape, fx.shape, *((gamma_a.shape,) if p.is_mf6 else ()))
    camber = bool(p.is_mf6 and np.any(gamma_a != 0.0))
    out = np.empty(shape)
    _rolling_resistance_flat(p, _flat_operand(fz_in, shape), _flat_operand(v, shape), v_smooth,
                             _flat_operand(fx, shape), _flat_operand(gamma_a, shape) if camber else _ZERO, camber,
                             out.reshape(-1))
    return out


_ZERO = np.zeros(1)  # a zero operand of a flat kernel (kernels never write it)
_NO_VALUES = np.empty(0)


def _rolling_resistance_flat(p: TyreParams, fz: FloatArray, v: FloatArray, v_smooth: float, fx: FloatArray,
                             gamma: FloatArray, camber: bool, out: FloatArray) -> None:
    """:func:`rolling_resistance_moment` of 1-d operands (length of ``out`` or 1) into ``out``.

    The smoothed sign (NumPy's ``tanh``) and MF 6.1's load and pressure factor (NumPy's power) are
    evaluated here, the rest in ``_kernels.rolling_resistance_flat``; :func:`~.dynamics.step` calls it directly.
    """
    sign_v = np.tanh(v / v_smooth)
    load_pressure = _NO_VALUES
    if p.is_mf6:
        load_pressure = (np.maximum(fz, 0.0) / p.fnomin) ** p.qsy7 * (1.0 + p.pressure_increment) ** p.qsy8  # -
        if load_pressure.shape != out.shape:
            load_pressure = np.ascontiguousarray(np.broadcast_to(load_pressure, out.shape))
    _kernels.rolling_resistance_flat(_kernels.tyre_record(p), fz, v, sign_v, fx, gamma, camber, load_pressure, out)


def _flat_operand(a: FloatArray, shape: tuple[int, ...], full: bool = False) -> FloatArray:
    """``a`` as a contiguous 1-d operand of a flat kernel over ``shape``: one element if it is one (broadcast
    in the kernel, unless ``full``), else its values broadcast to ``shape``."""
    if a.size == 1 and not full:
        return np.ascontiguousarray(a, dtype=np.float64).reshape(1)
    if a.shape == shape and a.flags.c_contiguous:
        return a.reshape(-1)
    return np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1)
