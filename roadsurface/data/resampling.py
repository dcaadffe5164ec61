"""Resampling onto the run grid: box average or interpolation for signals, sample-and-hold for labels.

Resampling (to the run period, default 0.1 s)
---------------------------------------------
The output grid starts at the first input time: ``t_k = t_0 + k P`` for every
``t_k <= t_end``. The method is chosen from the median input interval ``dt``:

``average`` (``dt <= P / 2``, i.e. at least two input samples per output period)
    Anti-aliased decimation by a centred box filter. Each output value is the
    time average of the input over ``[t_k - P/2, t_k + P/2]``, computed exactly
    as the integral of the piecewise-linear interpolant of the samples (running
    trapezoid sum) divided by the interval length. The box filter has zero
    phase (no delay), passes a linear signal unchanged, and has nulls at
    multiples of ``1 / P`` (10, 20, ... Hz for 0.1 s), so wheel and engine
    vibration at those frequencies does not alias into the 10 Hz run; a sine
    of frequency ``f`` is scaled by ``sinc(f P)``. Because the average is
    time-weighted, it stays correct for jittered or irregular fast logs (and
    timestamp jitter is no gap: see :func:`~roadsurface.data.column_checks.find_gaps`). At
    the two ends of the run the interval is shrunk symmetrically to stay
    inside the data (the very first sample is the input value at ``t_0``).

``interpolate`` (``dt > P / 2``: rates near, at or below the output rate)
    Linear interpolation of the samples at ``t_k``. There is nothing to
    anti-alias; a log already at the run period on the same grid is copied.

Ground-truth labels (``mu``, ``surface``) are never averaged: each output sample
takes the last input sample at or before ``t_k``, so a label is always a value
that was in the log.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from .column_map import LABEL_COLUMNS

DEFAULT_PERIOD_S = 0.1
"""Run sample period of the thesis (Section 5.1)."""
METHODS = ("auto", "average", "interpolate")


def output_times(t0: float, t_end: float, period_s: float) -> npt.NDArray[np.float64]:
    """The run grid ``t0 + k * period_s`` for every point not after ``t_end``."""
    k = int(math.floor((t_end - t0) / period_s + 1e-9)) + 1
    return np.round(t0 + np.arange(k) * period_s, 9)


def box_average(
    t: npt.NDArray[np.float64],
    x: npt.NDArray[np.float64],
    centres: npt.NDArray[np.float64],
    half_width: float,
) -> npt.NDArray[np.float64]:
    """Time average of the piecewise-linear interpolant of ``(t, x)`` over ``[c - h, c + h]``.

    The interval is shrunk symmetrically where it would leave ``[t[0], t[-1]]``;
    where it shrinks to a point the interpolated value is returned.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Strictly increasing sample times.
    x : ndarray, shape (n,) or (n, c)
        Samples.
    centres : ndarray, shape (k,)
        Output times within ``[t[0], t[-1]]``.
    half_width : float
        ``h``, half the averaging interval (``P / 2`` for period ``P``).

    Returns
    -------
    ndarray, shape (k,) or (k, c)
        Averages.

    Examples
    --------
    A ramp passes unchanged; a sine at the filter's null frequency vanishes:

    >>> t = np.arange(101) * 0.01
    >>> box_average(t, 2 * t, np.array([0.5]), 0.05).round(12).tolist()
    [1.0]
    >>> bool(abs(box_average(t, np.sin(2 * np.pi * 10 * t), np.array([0.5]), 0.05)[0]) < 1e-12)
    True
    """
    tt = np.asarray(t, dtype=np.float64)
    xx = np.asarray(x, dtype=np.float64)
    one_d = xx.ndim == 1
    if one_d:
        xx = xx[:, None]
    c = np.asarray(centres, dtype=np.float64)
    dt = np.diff(tt)
    # running integral of the interpolant at the knots (trapezoid rule is exact for it)
    knots = np.concatenate([np.zeros((1, xx.shape[1])), np.cumsum(0.5 * (xx[1:] + xx[:-1]) * dt[:, None], axis=0)])
    slope = (xx[1:] - xx[:-1]) / dt[:, None]

    def integral(tau: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        i = np.clip(np.searchsorted(tt, tau, side="right") - 1, 0, len(tt) - 2)
        s = (tau - tt[i])[:, None]
        return knots[i] + xx[i] * s + 0.5 * slope[i] * s * s

    h = np.clip(np.minimum(half_width, np.minimum(c - tt[0], tt[-1] - c)), 0.0, None)
    wide = h > 1e-6 * half_width
    hs = np.where(wide, h, 1.0)
    avg = (integral(c + hs) - integral(c - hs)) / (2.0 * hs)[:, None]
    point = np.column_stack([np.interp(c, tt, xx[:, j]) for j in range(xx.shape[1])])
    out = np.where(wide[:, None], avg, point)
    return out[:, 0] if one_d else out


def sample_and_hold(
    t: npt.NDArray[np.float64], x: npt.NDArray[np.float64], at: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Value of the last sample at or before each time of ``at`` (the first sample before ``t[0]``)."""
    tol = 1e-9 * max(1.0, float(np.max(np.abs(t))))
    i = np.clip(np.searchsorted(t, at + tol, side="right") - 1, 0, len(t) - 1)
    return np.asarray(x, dtype=np.float64)[i]


def choose_method(median_interval_s: float, period_s: float, method: str = "auto") -> str:
    """``"average"`` when there are at least two input samples per output period, else ``"interpolate"``."""
    if method != "auto":
        return method
    return "average" if median_interval_s <= 0.5 * period_s * (1 + 1e-9) else "interpolate"


def resample(
    t: npt.NDArray[np.float64],
    columns: Mapping[str, npt.NDArray[np.float64]],
    period_s: float = DEFAULT_PERIOD_S,
    method: str = "auto",
    grid: npt.NDArray[np.float64] | None = None,
) -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]], str]:
    """Resample complete columns (no NaN) onto the run grid (see the module docstring).

    ``grid`` (within ``[t[0], t[-1]]``) replaces the grid from ``t[0]``: the
    common grid of the signals of a multi-rate log
    (:func:`~roadsurface.data.importer.import_signals`).

    Returns
    -------
    ndarray, dict, str
        Output times, resampled columns, the method used.
    """
    med = float(np.median(np.diff(t)))
    used = choose_method(med, period_s, method)
    if grid is None:
        grid = output_times(float(t[0]), float(t[-1]), period_s)
    signals = [k for k in columns if k not in LABEL_COLUMNS]
    out: dict[str, npt.NDArray[np.float64]] = {}
    if signals:
        block = np.column_stack([columns[k] for k in signals])
        if used == "average":
            res = box_average(t, block, grid, 0.5 * period_s)
        else:
            res = np.column_stack([np.interp(grid, t, block[:, j]) for j in range(block.shape[1])])
        out.update({k: res[:, j] for j, k in enumerate(signals)})
    for k in columns:
        if k in LABEL_COLUMNS:
            out[k] = sample_and_hold(t, columns[k], grid)
    return grid, out, used
