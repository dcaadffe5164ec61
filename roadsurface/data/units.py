"""Units of input files: the spellings of Table 5.1's units, conversions from other units, time units.

A CSV units row must name each channel's own unit (:func:`unit_matches`,
which accepts spellings such as ``N-m`` for ``Nm`` or ``kph`` for ``km/h``); a
signal of an MDF file or a DBC in another known unit is converted on import
(:func:`unit_factor`, :data:`UNIT_CONVERSIONS`). A time column is in seconds,
milliseconds or microseconds (:data:`TIME_UNIT_CHOICES`, the ``--time-unit``
values; :data:`TIME_UNIT_DIVISORS`).
"""

from __future__ import annotations

import math

from .channels import G_STANDARD

_UNIT_ALIASES: dict[str, frozenset[str]] = {
    "rpm": frozenset({"rpm", "rev/min", "1/min"}),
    "deg/s": frozenset({"deg/s", "deg/sec", "°/s", "degrees/s", "deg/s."}),
    "g": frozenset({"g", "g's", "gs"}),
    "Nm": frozenset({"nm", "n-m", "n*m", "n.m", "n·m", "n m"}),
    "deg": frozenset({"deg", "degree", "degrees", "°"}),
    "km/h": frozenset({"km/h", "kph", "km/hr", "kmh", "km/h."}),
}


def _norm_unit(u: str) -> str:
    return u.strip().strip("[]()").strip().lower()


def unit_matches(found: str, unit: str) -> bool:
    """Whether a unit written in a CSV units row means the channel unit ``unit``."""
    f = _norm_unit(found)
    return f == unit.lower() or f in _UNIT_ALIASES.get(unit, frozenset())


_RAD = 180.0 / math.pi
UNIT_CONVERSIONS: dict[str, dict[str, float]] = {
    "rpm": {"rad/s": 60.0 / (2.0 * math.pi), "deg/s": 1.0 / 6.0, "rev/s": 60.0, "rps": 60.0},
    "deg/s": {"rad/s": _RAD},
    "g": {"m/s^2": 1.0 / G_STANDARD, "m/s2": 1.0 / G_STANDARD, "m/s²": 1.0 / G_STANDARD,
          "m/s/s": 1.0 / G_STANDARD, "m s^-2": 1.0 / G_STANDARD},
    "Nm": {"knm": 1000.0, "kn-m": 1000.0, "kn m": 1000.0},
    "deg": {"rad": _RAD},
    "km/h": {"m/s": 3.6, "mph": 1.609344, "mi/h": 1.609344},
}
"""Channel unit -> {other unit (lower case): factor to the channel unit} for measurement logs.

A signal of an MDF file or a DBC in one of these units is multiplied by the
factor on import (``m/s`` -> ``km/h``: 3.6). CSV units rows are not converted.
"""


def unit_factor(found: str, unit: str) -> float | None:
    """Factor taking a value in unit ``found`` to the channel unit ``unit``; None when unknown.

    1 for ``unit`` itself and its spellings (:func:`unit_matches`), the factor
    of :data:`UNIT_CONVERSIONS` for a known other unit.

    Examples
    --------
    >>> unit_factor("kph", "km/h"), unit_factor("m/s", "km/h"), unit_factor("m/s", "deg")
    (1.0, 3.6, None)
    """
    if unit_matches(found, unit):
        return 1.0
    return UNIT_CONVERSIONS.get(unit, {}).get(_norm_unit(found))


# ----------------------------------------------------------------------------- time units


TIME_UNITS = frozenset({"s", "sec", "secs", "second", "seconds"})
"""Units-row spellings of seconds."""
_TIME_UNIT_WORDS: dict[str, frozenset[str]] = {
    "s": TIME_UNITS,
    "ms": frozenset({"ms", "msec", "msecs", "millisecond", "milliseconds"}),
    "us": frozenset({"us", "µs", "μs", "usec", "usecs", "microsecond", "microseconds"}),
}
TIME_UNIT_CHOICES = ("auto", "s", "ms", "us")
"""``--time-unit`` values; ``auto`` reads a units row, else seconds with a check (see :mod:`~roadsurface.data.samples`)."""
TIME_UNIT_DIVISORS: dict[str, float] = {"s": 1.0, "ms": 1e3, "us": 1e6}


def _time_unit_of(cell: str) -> str | None:
    """``"s"``, ``"ms"`` or ``"us"`` when a units-row cell names a time unit, else None."""
    u = _norm_unit(cell)
    for unit, words in _TIME_UNIT_WORDS.items():
        if u in words:
            return unit
    return None
