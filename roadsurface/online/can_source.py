"""Live CAN input for the online estimator: frames read with python-can, decoded with cantools.

:func:`can_samples` turns the frames of a bus into the samples
:meth:`~roadsurface.online.OnlineEstimator.feed` takes: ``(time_s, {channel:
value})``, one per decoded frame, with the channels its message carries, in
the DBC's (thesis) units, at the frame's timestamp relative to the first
frame received. The estimator's zero-order hold and tick clock do the rest,
so messages at different periods (the shipped DBC: wheel speeds and torques
at 100 Hz, dynamics and steering at 50 Hz, velocity at 20 Hz) need no
resampling here.

Which signal gives which channel is decided once, before the first frame, by
:func:`channel_signals`, with the rules of ``roadsurface import`` for CAN logs
(:func:`roadsurface.data.logformats.match_signals`): a column map
``NAME=CHANNEL`` first (``NAME`` a signal, or ``Message.Signal``; ``NAME=-``
drops a signal), then the exact channel name, then the channel name in any
case. A channel that no signal gives is an error naming it, before the bus is
read.

Frames that give nothing never stop the stream; they are counted in
:class:`CanCounters`:

* error and remote frames: ``skipped``;
* an id that is not in the database (or has the other id format,
  standard/extended): ``unknown``, silently (a real bus carries many
  messages that are not ours);
* a known id whose payload does not decode (too short ...): ``failed``, with
  one :func:`roadsurface._warn.warn` the first time each id fails (not one per
  frame: a broken sender would flood the terminal). The estimator is not told:
  the frame's channels keep their last values and, if the fault persists, the
  estimator's stale timeout resets it (state ``reset`` with the channel named).

A payload of the right length always decodes (to whatever its bits say);
values are not range-checked here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from .._warn import warn
from ..data.channels import CHANNEL_NAMES
from ..data.logformats import FrameCounts, dbc_signals, frame_ids, match_signals

DEFAULT_INTERFACE = "socketcan"
"""python-can interface used when none is given."""
POLL_S = 0.2
"""Longest single wait for a frame, so that an idle timeout and Ctrl-C are seen promptly."""


@dataclass
class CanCounters(FrameCounts):
    """What :func:`can_samples` read from the bus: a CAN log's :class:`FrameCounts` and two more counts.

    Attributes
    ----------
    total : int
        Frames received (every kind).
    decoded : int
        Frames decoded that gave at least one channel.
    unused : int
        Frames of database messages that carry no mapped channel.

    ``skipped``, ``unknown``, ``failed`` and ``reasons`` are :class:`FrameCounts`'.
    """

    decoded: int = 0
    unused: int = 0

    def summary(self) -> str:
        """One line: frames read, decoded, and what was left out.

        Examples
        --------
        >>> from collections import Counter
        >>> CanCounters(total=10, decoded=8, unknown=Counter({0x7FF: 2})).summary()
        '10 CAN frame(s): 8 decoded, 2 with an id not in the database (0x7FF x2)'
        """
        parts = [f"{self.decoded} decoded"]
        if self.n_unknown:
            parts.append(f"{self.n_unknown} with an id not in the database ({frame_ids(self.unknown)})")
        if self.n_failed:
            parts.append(f"{self.n_failed} that did not decode ({frame_ids(self.failed)})")
        if self.skipped:
            parts.append(f"{self.skipped} error/remote")
        if self.unused:
            parts.append(f"{self.unused} of messages without a channel")
        return f"{self.total} CAN frame(s): " + ", ".join(parts)


def channel_signals(
    db: Any, mapping: Mapping[str, str] | None = None, where: str = "--dbc"
) -> dict[int, list[tuple[str, str]]]:
    """Which signal of which message gives each channel.

    Parameters
    ----------
    db : cantools.database.can.Database
        The CAN database (:func:`roadsurface.data.logformats.load_dbc`).
    mapping : mapping of str to str, optional
        Column map ``signal -> channel`` (``Message.Signal`` accepted; ``-`` drops).
    where : str
        Names the database in error messages.

    Returns
    -------
    dict
        Frame id -> ``[(signal name, channel), ...]``; non-channel targets
        (``mu``, ``surface`` ...) are left out.

    Raises
    ------
    ValueError
        A channel no signal gives, two signals for one channel, or a map entry
        naming no signal; the message names them.

    Examples
    --------
    >>> from roadsurface.data.logformats import load_dbc
    >>> sorted(channel_signals(load_dbc()))  # the shipped DBC: five messages
    [256, 272, 288, 304, 320]
    """
    names, aliases, lookup = dbc_signals(db)
    targets, problems, _notes = match_signals(names, dict(mapping or {}), where, "the database's signals", aliases)
    if problems:
        missing = [p.column for p in problems if p.code == "missing_channel"]
        head = f"{where}: " + "; ".join(p.message for p in problems[:3])
        if len(problems) > 3:
            head += f"; and {len(problems) - 3} more"
        if missing:
            head = f"{where}: no signal gives channel(s) {', '.join(str(m) for m in missing)}. " + head
        raise ValueError(head)
    out: dict[int, list[tuple[str, str]]] = {}
    for target, key in targets.items():
        if target not in CHANNEL_NAMES:
            continue
        msg, sig = lookup[key]
        out.setdefault(int(msg.frame_id), []).append((sig.name, target))
    return out


def open_bus(interface: str, channel: str, bitrate: int | None = None, **kwargs: Any) -> Any:
    """``can.Bus(interface=..., channel=...)``; errors name the interface and channel.

    Raises
    ------
    OSError
        The bus cannot be opened (no such device, the interface's driver or
        library is missing ...).

    Examples
    --------
    >>> bus = open_bus("virtual", "demo")
    >>> bus.channel_info
    'Virtual bus channel demo'
    >>> bus.shutdown()
    """
    import can

    options: dict[str, Any] = dict(kwargs)
    if bitrate is not None:
        options["bitrate"] = bitrate
    try:
        return can.Bus(interface=interface, channel=channel, **options)
    except Exception as exc:  # python-can raises CanError, OSError, ImportError, ValueError by interface
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise OSError(f"--can {channel} (interface {interface}): cannot open the CAN bus ({text})") from None


def can_samples(
    bus: Any,
    db: Any,
    signals: Mapping[int, list[tuple[str, str]]] | None = None,
    *,
    idle_timeout_s: float | None = 5.0,
    max_frames: int | None = None,
    counters: CanCounters | None = None,
) -> Iterator[tuple[float, dict[str, float]]]:
    """Yield ``(time_s, {channel: value})`` for each decoded frame of ``bus``.

    Parameters
    ----------
    bus : can.BusABC
        An open bus (:func:`open_bus`); it is not shut down here.
    db : cantools.database.can.Database
        Decodes the frames.
    signals : mapping, optional
        :func:`channel_signals` of ``db`` (computed when not given).
    idle_timeout_s : float or None
        Stop after this many seconds without a frame (None or 0: wait forever).
    max_frames : int, optional
        Stop after this many frames (of every kind).
    counters : CanCounters, optional
        Filled while reading (pass one to read the counts afterwards).

    Yields
    ------
    (float, dict)
        Time since the first frame received (s) and the channels the frame gave.

    Examples
    --------
    >>> import can
    >>> from roadsurface.data.logformats import load_dbc
    >>> db = load_dbc()
    >>> msg = db.get_message_by_name("Velocity")
    >>> with can.Bus(interface="virtual", channel="doc", preserve_timestamps=True) as tx, \\
    ...         can.Bus(interface="virtual", channel="doc") as rx:
    ...     for k in range(2):
    ...         tx.send(can.Message(timestamp=100 + 0.05 * k, arbitration_id=msg.frame_id,
    ...                             data=msg.encode({"Vx_SM": 50.0, "Vy_SM": 0.0}), is_extended_id=False))
    ...     [(round(t, 3), v["Vx_SM"]) for t, v in can_samples(rx, db, idle_timeout_s=0.1)]
    [(0.0, 50.0), (0.05, 50.0)]
    """
    sig_map = dict(signals) if signals is not None else channel_signals(db)
    counts = counters if counters is not None else CanCounters()
    by_id = {int(m.frame_id): m for m in db.messages}
    idle = idle_timeout_s if idle_timeout_s is not None and idle_timeout_s > 0 else math.inf
    first: float | None = None
    last_seen = time.monotonic()
    while max_frames is None or counts.total < max_frames:
        wait = POLL_S if math.isinf(idle) else max(0.0, min(POLL_S, idle - (time.monotonic() - last_seen)))
        frame = bus.recv(timeout=wait)
        if frame is None:
            if time.monotonic() - last_seen >= idle:
                return
            continue
        last_seen = time.monotonic()
        counts.total += 1
        stamp = float(frame.timestamp)
        if first is None:
            first = stamp
        if frame.is_error_frame or frame.is_remote_frame:
            counts.skipped += 1
            continue
        fid = int(frame.arbitration_id)
        msg = by_id.get(fid)
        if msg is None or bool(frame.is_extended_id) != bool(msg.is_extended_frame):
            counts.unknown[fid] += 1
            continue
        wanted = sig_map.get(fid)
        if not wanted:
            counts.unused += 1
            continue
        try:
            decoded = msg.decode(bytes(frame.data), decode_choices=False, scaling=True)
        except Exception as exc:  # cantools: DecodeError, bitstruct errors on short data ...
            counts.failed[fid] += 1
            if fid not in counts.reasons:
                reason = " ".join(str(exc).split()) or type(exc).__name__
                counts.reasons[fid] = reason
                warn(f"CAN frame 0x{fid:X} ({msg.name}) at t={stamp - first:.6g} s did not decode: {reason}; "
                     "its frames are skipped and counted (this warning is shown once per id)")
            continue
        values = {}
        for sig_name, channel in wanted:
            v = decoded.get(sig_name)  # absent in a multiplexed frame of another mux value
            if v is not None:
                values[channel] = float(v)
        if not values:
            counts.unused += 1
            continue
        counts.decoded += 1
        yield stamp - first, values
