"""The 15 measurement channels of Table 5.1, their units and SI conversions.

The order of :data:`CHANNEL_NAMES` is fixed and documented: it is the order of
Table 5.1, and the order of the feature axis of every window and every model.

Wheel naming follows CarSim (see ERRATA): the letter is the side and the digit
the axle, so ``L1`` is front-left, ``R1`` front-right, ``L2`` rear-left and
``R2`` rear-right. (Table 5.1 of the thesis describes ``AVy_L2`` as front-right
and ``AVy_R1`` as rear-left; that text is not CarSim's convention and real
CarSim exports would import wrongly with it.)

Units: runs on disk and CarSim exports carry the thesis's units (rpm, deg/s,
g, Nm, deg, km/h). Inside the code everything is SI (rad/s, m/s^2, N m, rad,
m/s); :func:`to_si` and :func:`from_si` are the only places that convert.

Sign conventions (ISO 8855 vehicle axes, x forward, y left, z up):

* ``AVy_*`` wheel spin, positive when rolling forward.
* ``AVz`` yaw rate, positive counter-clockwise seen from above (turning left).
* ``Ax_SM``, ``Ay_SM`` accelerations of the sprung mass, positive forward / left.
* ``My_WC_*`` net drive-minus-brake torque at the wheel centre, positive when
  it drives the car forward.
* ``My_SW`` steering-wheel torque the driver applies, positive counter-clockwise.
* ``Steer_SW`` steering-wheel angle, positive to the left.
* ``Vx_SM``, ``Vy_SM`` sprung-mass velocity in the vehicle frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

G_STANDARD = 9.80665  # m/s^2, standard gravity, CarSim's "g"
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
DEG_TO_RAD = math.pi / 180.0
KMH_TO_M_S = 1.0 / 3.6


@dataclass(frozen=True)
class Channel:
    """One measurement channel.

    Attributes
    ----------
    name : str
        CarSim's channel name (Table 5.1).
    unit : str
        Unit on disk and in CarSim exports.
    si_unit : str
        Unit inside the code.
    scale : float
        Multiply a value in ``unit`` by ``scale`` to get ``si_unit``.
    description : str
        What the channel measures.
    physical_range : tuple of float
        Plausible range in ``unit``; values outside are rejected on import.
    """

    name: str
    unit: str
    si_unit: str
    scale: float
    description: str
    physical_range: tuple[float, float]


# Ranges allow a car that has spun and slides backwards (seen at -140 km/h in 200 km/h
# rollover-steer runs) and reversing; 6000 rpm is ~700 km/h on a 0.31 m tyre.
_WHEEL_SPEED_RANGE = (-2000.0, 6000.0)  # rpm
_WHEEL_TORQUE_RANGE = (-20000.0, 20000.0)  # Nm

CHANNELS: tuple[Channel, ...] = (
    Channel("AVy_L1", "rpm", "rad/s", RPM_TO_RAD_S, "Front-left wheel rotation speed", _WHEEL_SPEED_RANGE),
    Channel("AVy_L2", "rpm", "rad/s", RPM_TO_RAD_S, "Rear-left wheel rotation speed", _WHEEL_SPEED_RANGE),
    Channel("AVy_R1", "rpm", "rad/s", RPM_TO_RAD_S, "Front-right wheel rotation speed", _WHEEL_SPEED_RANGE),
    Channel("AVy_R2", "rpm", "rad/s", RPM_TO_RAD_S, "Rear-right wheel rotation speed", _WHEEL_SPEED_RANGE),
    Channel("AVz", "deg/s", "rad/s", DEG_TO_RAD, "Yaw rate", (-360.0, 360.0)),
    Channel("Ax_SM", "g", "m/s^2", G_STANDARD, "Longitudinal acceleration", (-3.0, 3.0)),
    Channel("Ay_SM", "g", "m/s^2", G_STANDARD, "Lateral acceleration", (-3.0, 3.0)),
    Channel("My_WC_L1", "Nm", "N m", 1.0, "Front-left wheel torque", _WHEEL_TORQUE_RANGE),
    Channel("My_WC_L2", "Nm", "N m", 1.0, "Rear-left wheel torque", _WHEEL_TORQUE_RANGE),
    Channel("My_WC_R1", "Nm", "N m", 1.0, "Front-right wheel torque", _WHEEL_TORQUE_RANGE),
    Channel("My_WC_R2", "Nm", "N m", 1.0, "Rear-right wheel torque", _WHEEL_TORQUE_RANGE),
    Channel("My_SW", "Nm", "N m", 1.0, "Steering wheel torque", (-200.0, 200.0)),
    Channel("Steer_SW", "deg", "rad", DEG_TO_RAD, "Steering wheel angle", (-1080.0, 1080.0)),
    Channel("Vx_SM", "km/h", "m/s", KMH_TO_M_S, "Longitudinal speed", (-250.0, 400.0)),
    Channel("Vy_SM", "km/h", "m/s", KMH_TO_M_S, "Lateral speed", (-200.0, 200.0)),
)
"""The 15 channels in their fixed order (Table 5.1)."""

CHANNEL_NAMES: tuple[str, ...] = tuple(c.name for c in CHANNELS)
CHANNEL_BY_NAME: dict[str, Channel] = {c.name: c for c in CHANNELS}
N_CHANNELS = len(CHANNELS)

_SCALES = np.array([c.scale for c in CHANNELS], dtype=np.float64)


def channel(name: str) -> Channel:
    """Return the :class:`Channel` called ``name``; raise ``KeyError`` naming it if unknown."""
    try:
        return CHANNEL_BY_NAME[name]
    except KeyError:
        raise KeyError(
            f"unknown channel {name!r}; the channels are {', '.join(CHANNEL_NAMES)}"
        ) from None


def to_si(values: npt.ArrayLike, name: str | None = None) -> npt.NDArray[np.float64]:
    """Convert thesis units to SI.

    Parameters
    ----------
    values : array_like
        With ``name`` given: values of that channel. Without: an array whose
        last axis is the 15 channels in :data:`CHANNEL_NAMES` order.
    name : str, optional
        Channel name.

    Returns
    -------
    ndarray
        The values in SI units.

    Examples
    --------
    >>> float(to_si(1.0, "Ax_SM"))
    9.80665
    """
    arr = np.asarray(values, dtype=np.float64)
    if name is not None:
        return arr * channel(name).scale
    if arr.shape[-1] != N_CHANNELS:
        raise ValueError(f"last axis must hold the {N_CHANNELS} channels, got shape {arr.shape}")
    return arr * _SCALES


def from_si(values: npt.ArrayLike, name: str | None = None) -> npt.NDArray[np.float64]:
    """Convert SI to thesis units; the inverse of :func:`to_si`."""
    arr = np.asarray(values, dtype=np.float64)
    if name is not None:
        return arr / channel(name).scale
    if arr.shape[-1] != N_CHANNELS:
        raise ValueError(f"last axis must hold the {N_CHANNELS} channels, got shape {arr.shape}")
    return arr / _SCALES
