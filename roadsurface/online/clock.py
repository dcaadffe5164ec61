"""The estimator's fixed tick clock and the zero-order hold of asynchronous channels.

Channels arrive asynchronously (a CAN bus: every message on its own period,
10-100 Hz). The online estimator keeps the last value of each channel
(:class:`ChannelHold`) and samples all of them together on a fixed clock
(:class:`TickClock`) whose period is the model's training sample period.

Tick semantics (docs/online.md):

* ticks lie at ``t0 + k * period`` (``k = 0, 1, ...``), ``t0`` the time of the
  first sample (or of the sample that restarted the clock);
* a tick's sample of each channel is that channel's last value received at or
  before the tick (zero-order hold); a sample within ``tol = 1e-6 * period``
  after a tick counts as at the tick;
* when a sample at time ``t`` arrives, the pending ticks ``T < t - tol`` are
  computed with the values held before it, then the sample is stored; a tick
  at ``t`` (``|T - t| <= tol``) is computed when a later sample (or
  :meth:`~roadsurface.online.OnlineEstimator.finish`) shows that no more
  samples at ``t`` can come, so it includes every channel sent at ``t``.

Faults found here (the estimator turns each into a ``reset`` tick):

* a value that is NaN or infinite (not stored: the channel keeps its last good value);
* the same channel sent twice at the same time (the second is not stored);
* time going backwards (before the latest sample of any channel): the clock
  restarts at the new time and the held values are forgotten;
* a channel older than ``stale_timeout_s`` at a tick.

The vectorised helpers (:func:`tick_grid`, :func:`held_index`) reproduce the
same comparisons on whole arrays, so that a recorded run estimated at once
equals the same run fed sample by sample.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from ..data.channels import CHANNEL_NAMES, CHANNELS

TICK_TOLERANCE = 1e-6
"""A sample within ``TICK_TOLERANCE * period`` after a tick counts as at the tick."""

_INDEX = {name: i for i, name in enumerate(CHANNEL_NAMES)}
_SCALE = tuple(c.scale for c in CHANNELS)


def tick_tolerance(period: float) -> float:
    """Tolerance in seconds of "at the same time as a tick": ``TICK_TOLERANCE * period``."""
    return TICK_TOLERANCE * period


def parse_values(time_s: float, values: Mapping[str, float]) -> list[tuple[int, float]]:
    """Channel indices and SI values of one sample (thesis units in).

    Parameters
    ----------
    time_s : float
        Time of the sample (s), used in error messages.
    values : mapping of str to float
        Channel name (:data:`~roadsurface.data.channels.CHANNEL_NAMES`) to value in thesis units.

    Returns
    -------
    list of (int, float)
        ``(channel index, value in SI)``; NaN and inf are kept (the caller reports them).

    Raises
    ------
    ValueError
        An unknown channel name, or a value that is not a number, naming the channel and time.

    Examples
    --------
    >>> parse_values(0.0, {"Ax_SM": 1.0})
    [(5, 9.80665)]
    """
    out = []
    for name, raw in values.items():
        i = _INDEX.get(name)
        if i is None:
            raise ValueError(
                f"unknown channel {name!r} at t={time_s:g} s; the channels are {', '.join(CHANNEL_NAMES)}"
            )
        try:
            v = float(raw)
        except (TypeError, ValueError):
            raise ValueError(f"channel {name} at t={time_s:g} s: value {raw!r} is not a number") from None
        out.append((i, v * _SCALE[i]))
    return out


def missing_reason(missing: list[int]) -> str:
    """Reason of a ``warming_up`` tick at which some channels were never received."""
    names = ", ".join(CHANNEL_NAMES[i] for i in missing)
    return f"waiting for channel{'s' if len(missing) > 1 else ''} {names} (not received yet)"


def stale_reason(tick_time: float, ages: npt.NDArray[np.float64], stale_timeout_s: float) -> str:
    """Reason of a tick at which a channel is stale: the oldest one, its age and the time.

    Parameters
    ----------
    tick_time : float
        The tick (s).
    ages : array of shape (15,)
        Seconds since each channel's last value.
    stale_timeout_s : float
        The timeout.

    Examples
    --------
    >>> a = np.zeros(15); a[4] = 0.62
    >>> stale_reason(12.3, a, 0.5)
    'channel AVz stale for 0.62 s at t=12.3 s (timeout 0.5 s)'
    """
    stale = np.flatnonzero(ages > stale_timeout_s)
    i = int(stale[np.argmax(ages[stale])])
    more = f", and {len(stale) - 1} more" if len(stale) > 1 else ""
    return (f"channel {CHANNEL_NAMES[i]} stale for {ages[i]:.3g} s at t={tick_time:g} s "
            f"(timeout {stale_timeout_s:g} s{more})")


class TickClock:
    """The fixed clock ``t0 + k * period`` and the index of the next tick to compute.

    Parameters
    ----------
    period : float
        Tick period (s), the model's sample period.

    Examples
    --------
    >>> c = TickClock(0.1); c.start(2.0)
    >>> c.pending_before(2.25), c.pending_through(2.3)
    (3, 4)
    """

    def __init__(self, period: float) -> None:
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"tick period must be a positive number of seconds, got {period}")
        self.period = float(period)
        self.tol = tick_tolerance(self.period)
        self.t0: float | None = None
        self.k = 0

    @property
    def started(self) -> bool:
        """Whether a first sample has set ``t0``."""
        return self.t0 is not None

    def start(self, t0: float) -> None:
        """(Re)start the clock: tick 0 at ``t0``."""
        self.t0 = float(t0)
        self.k = 0

    def stop(self) -> None:
        """Forget ``t0``: the next sample starts the clock again."""
        self.t0 = None
        self.k = 0

    def time(self, k: int) -> float:
        """Time of tick ``k`` (s)."""
        assert self.t0 is not None
        return self.t0 + k * self.period

    @property
    def next_time(self) -> float:
        """Time of the next tick to compute."""
        return self.time(self.k)

    def pending_before(self, t: float) -> int:
        """How many pending ticks lie strictly before a sample at ``t`` (``T < t - tol``)."""
        n, limit = 0, t - self.tol
        while self.time(self.k + n) < limit:
            n += 1
        return n

    def pending_through(self, t: float) -> int:
        """How many pending ticks lie at or before ``t`` (``T <= t + tol``): those :meth:`finish` computes."""
        n, limit = 0, t + self.tol
        while not self.time(self.k + n) > limit:
            n += 1
        return n


class ChannelHold:
    """The last value (SI) and time of each of the 15 channels (plain lists: one store per message).

    Examples
    --------
    >>> h = ChannelHold()
    >>> h.store(3, 1.0, 0.5); h.n_seen, h.values[3], h.oldest()
    (1, 0.5, -inf)
    """

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """Forget every value (a fresh start, or after the clock restarted)."""
        n = len(CHANNEL_NAMES)
        self.values: list[float] = [0.0] * n
        self.times: list[float] = [-math.inf] * n
        self.seen: list[bool] = [False] * n
        self.n_seen = 0
        self.latest = -math.inf

    def store(self, i: int, t: float, value: float) -> None:
        """Hold ``value`` (SI) of channel ``i`` received at ``t``."""
        if not self.seen[i]:
            self.seen[i] = True
            self.n_seen += 1
        self.values[i] = value
        self.times[i] = t

    @property
    def complete(self) -> bool:
        """Whether every channel has been received."""
        return self.n_seen == len(CHANNEL_NAMES)

    def missing(self) -> list[int]:
        """Indices of the channels never received."""
        return [i for i, s in enumerate(self.seen) if not s]

    def oldest(self) -> float:
        """Time of the oldest held value (``tick - oldest > timeout`` iff some channel is stale)."""
        return min(self.times)

    def ages(self, tick_time: float) -> npt.NDArray[np.float64]:
        """Seconds since each channel's last value at ``tick_time``."""
        return tick_time - np.asarray(self.times, dtype=np.float64)  # type: ignore[no-any-return]


def tick_grid(t0: float, t_last: float, period: float) -> npt.NDArray[np.float64]:
    """All ticks ``t0 + k * period <= t_last + tol`` (the ticks a stream from ``t0`` to ``t_last`` gives).

    The same comparison as :meth:`TickClock.pending_through`, on every ``k`` at once.

    Examples
    --------
    >>> tick_grid(0.0, 0.3, 0.1).round(2).tolist()
    [0.0, 0.1, 0.2, 0.3]
    """
    limit = t_last + tick_tolerance(period)
    n = max(int(math.floor((limit - t0) / period)) + 1, 1)
    while t0 + n * period <= limit:
        n += 1
    while n > 1 and t0 + (n - 1) * period > limit:
        n -= 1
    return np.asarray(t0 + np.arange(n, dtype=np.int64) * period, dtype=np.float64)


def held_index(sample_times: npt.NDArray[np.float64], ticks: npt.NDArray[np.float64], period: float) -> npt.NDArray[np.int64]:
    """Index of the sample each tick holds: the last ``i`` with ``sample_times[i] - tol <= tick`` (-1: none).

    ``sample_times`` must be increasing. It is the sample-by-sample rule (a
    tick ``T`` is computed before a sample at ``t`` exactly when ``T < t - tol``)
    on whole arrays.

    Examples
    --------
    >>> held_index(np.array([0.0, 0.02, 0.05, 0.1]), np.array([0.0, 0.1]), 0.1).tolist()
    [0, 3]
    """
    shifted = sample_times - tick_tolerance(period)
    return np.searchsorted(shifted, ticks, side="right").astype(np.int64) - 1
