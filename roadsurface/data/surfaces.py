"""Road surfaces: ice, wet and dry (Table 5.2) and the mu -> surface lookup (Table 5.8).

Surfaces are integer class labels in the one-hot order of Table 5.2:
``0 = ice``, ``1 = wet``, ``2 = dry``. Their nominal friction coefficients
are those of Section 5.1: 0.1, 0.5 and 0.9.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt


class Surface(IntEnum):
    """Road surface class, valued by its index in the one-hot label of Table 5.2."""

    ICE = 0
    WET = 1
    DRY = 2

    @property
    def label(self) -> str:
        """Lower-case name: ``"ice"``, ``"wet"`` or ``"dry"``."""
        return self.name.lower()

    @property
    def nominal_mu(self) -> float:
        """Nominal tyre-road friction coefficient of Section 5.1."""
        return NOMINAL_MU[self]

    @classmethod
    def parse(cls, value: str | int | Surface) -> Surface:
        """Parse ``"ice"``/``"wet"``/``"dry"`` (any case) or an index 0-2."""
        if isinstance(value, Surface):
            return value
        if isinstance(value, (int, np.integer)):
            if 0 <= int(value) < len(cls):
                return cls(int(value))
            raise ValueError(f"surface index must be 0, 1 or 2, got {value}")
        key = str(value).strip().upper()
        if key in cls.__members__:
            return cls[key]
        raise ValueError(f"unknown surface {value!r}; expected one of ice, wet, dry")


SURFACE_NAMES: tuple[str, ...] = tuple(s.label for s in Surface)
N_SURFACES = len(Surface)
NOMINAL_MU: dict[Surface, float] = {Surface.ICE: 0.1, Surface.WET: 0.5, Surface.DRY: 0.9}


def one_hot(surfaces: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """One-hot labels of Table 5.2, shape ``(n, 3)``, from integer surface labels."""
    idx = np.asarray(surfaces, dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= N_SURFACES):
        raise ValueError(f"surface labels must be 0..{N_SURFACES - 1}, got {np.unique(idx)}")
    out = np.zeros((idx.size, N_SURFACES), dtype=np.float32)
    out[np.arange(idx.size), idx.ravel()] = 1.0
    return out


@dataclass(frozen=True)
class MuToSurface:
    """Table 5.8: map a friction coefficient to a surface.

    ``mu < ice_wet`` is ice, ``ice_wet <= mu < wet_dry`` wet, and the rest dry.
    The thesis's boundaries are 0.4 and 0.7.

    Parameters
    ----------
    ice_wet : float
        Boundary between ice and wet.
    wet_dry : float
        Boundary between wet and dry.

    Examples
    --------
    >>> MuToSurface()(np.array([0.1, 0.45, 0.7])).tolist()
    [0, 1, 2]
    """

    ice_wet: float = 0.4
    wet_dry: float = 0.7

    def __post_init__(self) -> None:
        if not (0.0 < self.ice_wet < self.wet_dry):
            raise ValueError(
                f"boundaries must satisfy 0 < ice_wet < wet_dry, got {self.ice_wet}, {self.wet_dry}"
            )

    def __call__(self, mu: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Surface labels for friction values ``mu``."""
        arr = np.asarray(mu, dtype=np.float64)
        return np.searchsorted(
            np.array([self.ice_wet, self.wet_dry]), arr, side="right"
        ).astype(np.int64)

    def to_dict(self) -> dict[str, float]:
        """JSON-ready form."""
        return {"ice_wet": self.ice_wet, "wet_dry": self.wet_dry}

