"""Track friction of the cart (thesis eqs. 3.20, 3.22-3.27, Table 3.3; Campbell et al. 2008).

The friction force on the cart has two regimes.

*Sliding* (``xdot != 0``), the exponential Stribeck law of eq. 3.20 as
corrected in ERRATA (the printed form lost a minus sign and an absolute value):

.. math::

    F_{fric} = -\\left(\\mu_c + (\\mu_s - \\mu_c)\\, e^{-(|\\dot x| / v_s)^\\gamma}\\right)
               F_N\\, \\mathrm{sgn}(\\dot x) - \\epsilon \\dot x

It falls from ``mu_s F_N`` at vanishing speed to ``mu_c F_N`` (plus the viscous
``eps xdot``) well above the Stribeck velocity ``v_s``: the force opposes the
motion and is a smooth function of ``xdot`` on each side of zero.

*At rest* (``xdot = 0``), static friction, eq. 3.23: it cancels the force
that tries to move the cart up to the break-away limit ``mu_s F_N``::

    F_static = -F_drive                       if |F_drive| <  mu_s F_N   (stick)
             = -mu_s F_N sgn(F_drive)          if |F_drive| >= mu_s F_N   (break away)

Reading of ``F_drive``: eq. 3.23 writes ``F_applied``, the motor force. On the
cart-pole the pendulum also pushes the cart, so this package uses the whole
non-friction force that would accelerate a resting cart (motor plus
pendulum reaction, :func:`roadsurface.pendulum.dynamics.drive_force`); it
equals ``F_applied`` when the pendulum is upright and still, and it is what
keeps a stuck cart exactly at rest.

Numerically ``xdot = 0`` is replaced by the Karnopp stick band
``|xdot| < band`` (ERRATA, "Karnopp-style stick band"): inside the band eq.
3.23 applies, outside eq. 3.20. The simulator (:mod:`.dynamics`) switches
between the regimes with solver events, so the solver never steps across a
discontinuity.

The coefficients are constant (eqs. 3.24, 3.25) for the first 12 training sets
and piecewise constant in time (eqs. 3.26, 3.27) for the other 12:
:func:`constant_coefficients` and :func:`time_varying_coefficients`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]

#: Half-width of the Karnopp stick band around ``xdot = 0`` [m/s]. Small
#: against the Stribeck velocity (0.105 m/s) so that the band is only the
#: numerical stand-in for "at rest".
DEFAULT_STICK_BAND = 1e-4


@dataclass(frozen=True)
class FrictionCoefficients:
    """Static and Coulomb friction coefficients at one instant (dimensionless).

    Parameters
    ----------
    mu_c : float
        Coulomb (sliding) coefficient, Table 3.3: 0.04287.
    mu_s : float
        Static (break-away) coefficient, Table 3.3: 0.08610.
    """

    mu_c: float
    mu_s: float

    def __post_init__(self) -> None:
        if not (self.mu_c >= 0 and self.mu_s >= 0):
            raise ValueError(f"friction coefficients must be >= 0, got mu_c={self.mu_c}, mu_s={self.mu_s}")


#: Eqs. 3.24, 3.25 (Table 3.3): the constant coefficients.
NOMINAL = FrictionCoefficients(mu_c=0.04287, mu_s=0.08610)

#: Eqs. 3.26, 3.27: switching times [s] and the coefficients from each one on.
TIME_VARYING_BREAKS: tuple[float, ...] = (0.125, 0.3755)
TIME_VARYING_LEVELS: tuple[FrictionCoefficients, ...] = (
    FrictionCoefficients(mu_c=0.009, mu_s=0.011),  # 0 <= t < 0.125 s
    FrictionCoefficients(mu_c=0.04287, mu_s=0.08610),  # 0.125 <= t < 0.3755 s
    FrictionCoefficients(mu_c=0.02, mu_s=0.05),  # t >= 0.3755 s
)


@dataclass(frozen=True)
class FrictionSchedule:
    """Coefficients as a piecewise-constant function of time.

    Parameters
    ----------
    name : str
        ``"constant"`` (eqs. 3.24-3.25) or ``"time_varying"`` (eqs. 3.26-3.27).
    breaks : tuple of float
        Increasing switching times [s]; ``len(levels) == len(breaks) + 1``.
    levels : tuple of FrictionCoefficients
        ``levels[k]`` holds on ``[breaks[k-1], breaks[k])``.

    Examples
    --------
    >>> time_varying_coefficients().at(0.2).mu_s
    0.0861
    """

    name: str
    breaks: tuple[float, ...]
    levels: tuple[FrictionCoefficients, ...]

    def __post_init__(self) -> None:
        if len(self.levels) != len(self.breaks) + 1:
            raise ValueError(
                f"schedule {self.name!r}: {len(self.levels)} levels need {len(self.levels) - 1} breaks, "
                f"got {len(self.breaks)}"
            )
        if any(b2 <= b1 for b1, b2 in zip(self.breaks, self.breaks[1:], strict=False)):
            raise ValueError(f"schedule {self.name!r}: breaks must increase, got {self.breaks}")

    def at(self, t: float) -> FrictionCoefficients:
        """Coefficients in force at time ``t`` [s] (right-continuous)."""
        return self.levels[int(np.searchsorted(self.breaks, t, side="right"))]

    def mu_arrays(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(mu_c(t), mu_s(t))`` for an array of times."""
        k = np.searchsorted(self.breaks, np.asarray(t, dtype=float), side="right")
        mu_c = np.array([lv.mu_c for lv in self.levels])[k]
        mu_s = np.array([lv.mu_s for lv in self.levels])[k]
        return mu_c, mu_s


def constant_coefficients() -> FrictionSchedule:
    """Eqs. 3.24, 3.25: ``mu_c = 0.04287``, ``mu_s = 0.08610`` for all ``t >= 0``."""
    return FrictionSchedule("constant", (), (NOMINAL,))


def time_varying_coefficients() -> FrictionSchedule:
    """Eqs. 3.26, 3.27: three levels switching at 0.125 s and 0.3755 s."""
    return FrictionSchedule("time_varying", TIME_VARYING_BREAKS, TIME_VARYING_LEVELS)


SCHEDULES: dict[str, Callable[[], FrictionSchedule]] = {
    "constant": constant_coefficients,
    "time_varying": time_varying_coefficients,
}


def stribeck_friction(
    x_dot: ArrayLike,
    mu_c: ArrayLike,
    mu_s: ArrayLike,
    normal_force: float,
    v_s: float,
    gamma: float,
    epsilon: float,
) -> FloatArray:
    """Sliding friction [N], eq. 3.20 as corrected in ERRATA.

    Parameters
    ----------
    x_dot : array_like
        Cart velocity [m/s]; the law is meant for ``x_dot != 0`` (it returns
        0 at exactly 0, where :func:`static_friction` applies instead).
    mu_c, mu_s : array_like
        Coulomb and static coefficients.
    normal_force : float
        ``F_N = (m + M) g`` [N], eq. 3.22.
    v_s : float
        Stribeck velocity [m/s].
    gamma : float
        Form factor (2 in Table 3.3).
    epsilon : float
        Viscous coefficient [N s/m].

    Returns
    -------
    ndarray
        The friction force [N]; its sign is opposite to ``x_dot``.

    Examples
    --------
    >>> round(float(stribeck_friction(1e-9, 0.04, 0.08, 10.0, 0.1, 2, 3.0)), 6)  # ~ -mu_s F_N
    -0.8
    """
    v = np.asarray(x_dot, dtype=float)
    level = np.asarray(mu_c) + (np.asarray(mu_s) - np.asarray(mu_c)) * np.exp(-((np.abs(v) / v_s) ** gamma))
    return np.asarray(-level * normal_force * np.sign(v) - epsilon * v, dtype=float)


def static_friction(drive_force: ArrayLike, mu_s: ArrayLike, normal_force: float) -> FloatArray:
    """Friction on a cart at rest [N], eq. 3.23.

    Parameters
    ----------
    drive_force : array_like
        The non-friction force trying to move the cart [N] (``F_applied`` in
        eq. 3.23; see the module docstring for the reading).
    mu_s : array_like
        Static coefficient.
    normal_force : float
        ``F_N`` [N].

    Returns
    -------
    ndarray
        ``-drive_force`` while it is below the break-away limit
        ``mu_s F_N`` (the cart sticks), else ``-mu_s F_N sgn(drive_force)``.

    Examples
    --------
    >>> static_friction([0.5, 2.0], 0.1, 10.0).tolist()
    [-0.5, -1.0]
    """
    f = np.asarray(drive_force, dtype=float)
    limit = np.asarray(mu_s, dtype=float) * normal_force
    return np.asarray(np.where(np.abs(f) < limit, -f, -limit * np.sign(f)), dtype=float)


def karnopp_friction(
    x_dot: ArrayLike,
    drive_force: ArrayLike,
    mu_c: ArrayLike,
    mu_s: ArrayLike,
    normal_force: float,
    v_s: float,
    gamma: float,
    epsilon: float,
    band: float = DEFAULT_STICK_BAND,
) -> FloatArray:
    """Friction [N] with the Karnopp stick band: eq. 3.23 inside ``|x_dot| < band``, eq. 3.20 outside.

    Parameters
    ----------
    x_dot : array_like
        Cart velocity [m/s].
    drive_force : array_like
        Non-friction force on the cart [N] (used only inside the band).
    mu_c, mu_s, normal_force, v_s, gamma, epsilon
        As in :func:`stribeck_friction`.
    band : float
        Half-width of the stick band [m/s], > 0.

    Returns
    -------
    ndarray
        The friction force [N].

    Examples
    --------
    >>> karnopp_friction([0.0, 0.5], [0.3, 0.3], 0.04, 0.08, 10.0, 0.1, 2, 3.0).round(3).tolist()
    [-0.3, -1.9]
    """
    if band <= 0:
        raise ValueError(f"stick band must be > 0 m/s, got {band}")
    v = np.asarray(x_dot, dtype=float)
    sliding = stribeck_friction(v, mu_c, mu_s, normal_force, v_s, gamma, epsilon)
    resting = static_friction(drive_force, mu_s, normal_force)
    return np.asarray(np.where(np.abs(v) < band, resting, sliding), dtype=float)
