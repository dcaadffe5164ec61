"""How much a window excites the tyres: the friction-utilisation demand, in g.

A tyre transmits at most ``mu * F_z`` horizontally (the friction circle, or
Kamm's circle: Pacejka, *Tire and Vehicle Dynamics*, 3rd ed., 2012, Sec. 1.3),
so a car whose horizontal acceleration is ``a`` uses a friction of at least
``a / g``. Below the friction of the most slippery surface every surface
carries the car the same way: the sensors see the same signals and no
estimator can tell the surfaces apart (Gustafsson, *Slip-based tire-road
friction estimation*, Automatica 33(6), 1997, makes the same point for slip:
friction is only observable under excitation). The excitation of a window of
``W`` samples is the largest demand in it::

    e = max_{i = 1..W} sqrt(Ax_SM_i^2 + Ay_SM_i^2) / g0       [g]

with ``Ax_SM``, ``Ay_SM`` the sprung-mass accelerations in m/s^2 and
``g0 = 9.80665 m/s^2``. It is the per-window form of
:func:`roadsurface.evaluation.scoring.peak_acceleration_g`.

A wheel-slip term is left out on purpose: slip needs each tyre's rolling
radius (unknown here: the runs record wheel spin in rpm and the car's speed,
not the radius), and the spread between wheel speeds that needs no radius is
dominated by cornering geometry (the outer wheels roll faster) rather than by
slip.

The window's weight in the fusion (:mod:`.fusion`) is ``evidence_weight * gain(e)``::

    gain(e) = 0                      if e <  e_min
            = min(1, e / (2 e_min))  if e >= e_min        (e_min > 0)
    gain(e) = 1                                           (e_min = 0)

``e_min`` is ``OnlineOptions.excitation_threshold_g``: a window below it is
``holding`` and adds no evidence; one at the threshold counts half, one at
twice the threshold or more counts fully.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view

from ..data.channels import CHANNEL_NAMES, G_STANDARD

AX = CHANNEL_NAMES.index("Ax_SM")
AY = CHANNEL_NAMES.index("Ay_SM")


def window_excitation(windows_si: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Excitation ``e`` of each window (module docstring), in g.

    Parameters
    ----------
    windows_si : array of shape (n, W, 15)
        Windows of samples in SI units (not normalised), channels in
        :data:`~roadsurface.data.channels.CHANNEL_NAMES` order.

    Returns
    -------
    ndarray of shape (n,)
        ``max_i sqrt(Ax_i^2 + Ay_i^2) / g0`` per window.

    Examples
    --------
    >>> w = np.zeros((1, 3, 15)); w[0, 1, AX] = 3.0; w[0, 1, AY] = 4.0   # 5 m/s^2
    >>> window_excitation(w).round(4).tolist()
    [0.5099]
    """
    w = np.asarray(windows_si, dtype=np.float64)
    if w.ndim != 3 or w.shape[2] != len(CHANNEL_NAMES):
        raise ValueError(f"windows must have shape (n, W, {len(CHANNEL_NAMES)}), got {w.shape}")
    if w.shape[1] == 0:
        return np.full(w.shape[0], np.nan)
    return np.hypot(w[:, :, AX], w[:, :, AY]).max(axis=1) / G_STANDARD  # type: ignore[no-any-return]


def excitation_series(samples_si: npt.ArrayLike, window: int) -> npt.NDArray[np.float64]:
    """Excitation of every window of ``window`` consecutive samples: :func:`window_excitation` of each, at once.

    The demand ``sqrt(Ax^2 + Ay^2)`` is computed once per sample and its
    running maximum taken, so the values equal :func:`window_excitation` of
    each window exactly.

    Parameters
    ----------
    samples_si : array of shape (n, 15)
        Consecutive samples in SI units.
    window : int
        ``W``.

    Returns
    -------
    ndarray of shape (n - W + 1,)
        Entry ``j`` is the excitation of samples ``j .. j + W - 1`` (empty when ``n < W``).

    Examples
    --------
    >>> x = np.zeros((4, 15)); x[:, AX] = [0.0, 9.80665, 0.0, 0.0]
    >>> excitation_series(x, 2).tolist()
    [1.0, 1.0, 0.0]
    """
    x = np.asarray(samples_si, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != len(CHANNEL_NAMES):
        raise ValueError(f"samples must have shape (n, {len(CHANNEL_NAMES)}), got {x.shape}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    if len(x) < window:
        return np.zeros(0)
    demand = np.hypot(x[:, AX], x[:, AY])
    return sliding_window_view(demand, window).max(axis=1) / G_STANDARD  # type: ignore[no-any-return]


def excitation_gain(excitation_g: npt.ArrayLike, threshold_g: float) -> npt.NDArray[np.float64]:
    """``gain(e)`` of the module docstring: 0 below the threshold, 1/2 at it, 1 from twice it.

    Parameters
    ----------
    excitation_g : array_like
        Excitations ``e`` (g); NaN gives 0.
    threshold_g : float
        ``e_min`` (g), ``>= 0``.

    Returns
    -------
    ndarray
        Gains in ``[0, 1]``, the shape of ``excitation_g``.

    Examples
    --------
    >>> excitation_gain([0.1, 0.25, 0.375, 0.5, 1.0], 0.25).tolist()
    [0.0, 0.5, 0.75, 1.0, 1.0]
    """
    e = np.asarray(excitation_g, dtype=np.float64)
    if threshold_g < 0 or not np.isfinite(threshold_g):
        raise ValueError(f"excitation threshold must be a number >= 0 g, got {threshold_g}")
    ok = np.isfinite(e) & (e >= threshold_g)
    if threshold_g == 0:
        return np.where(ok, 1.0, 0.0)
    return np.where(ok, np.minimum(1.0, np.where(ok, e, 0.0) / (2.0 * threshold_g)), 0.0)


def gain(excitation_g: float, threshold_g: float) -> float:
    """Scalar :func:`excitation_gain` (the per-tick path; same arithmetic).

    Examples
    --------
    >>> gain(0.375, 0.25)
    0.75
    """
    e = float(excitation_g)
    if not (e >= threshold_g):  # also NaN
        return 0.0
    if threshold_g == 0:
        return 1.0
    return min(1.0, e / (2.0 * threshold_g))
