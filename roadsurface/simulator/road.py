"""Roads: tyre-road friction under each wheel, constant or varying with distance or time.

A :class:`Road` has a base friction coefficient and optional patches. A patch
sets ``mu`` on an interval of the global ``x`` coordinate (a stretch of road:
the car starts at ``x = 0`` heading along +x) or of time. Later patches win
where they overlap. The friction of each wheel is read at its own contact
point, so a wheel crossing onto ice sees it before the others; the ground
truth channel ``mu`` of a run is the mean of the four wheels' values and
``surface`` its Table 5.8 class.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Patch:
    """Friction ``mu`` on ``start <= coordinate < end``; ``along`` is ``"x"`` (m) or ``"time"`` (s)."""

    start: float
    end: float
    mu: float
    along: str = "x"

    def __post_init__(self) -> None:
        if self.along not in ("x", "time"):
            raise ValueError(f"patch 'along' must be 'x' or 'time', got {self.along!r}")
        if not self.end > self.start:
            raise ValueError(f"patch end ({self.end}) must exceed its start ({self.start})")
        if not 0.0 < self.mu <= 2.0:
            raise ValueError(f"patch mu must lie in (0, 2], got {self.mu}")


@dataclass(frozen=True)
class Road:
    """A flat road with friction ``mu`` and optional :class:`Patch` es.

    Examples
    --------
    >>> road = Road(0.9, (Patch(50.0, 80.0, 0.1),))
    >>> road.mu_at(np.array([10.0, 60.0]), 0.0).tolist()
    [0.9, 0.1]
    """

    mu: float
    patches: tuple[Patch, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not 0.0 < self.mu <= 2.0:
            raise ValueError(f"road mu must lie in (0, 2], got {self.mu}")

    @property
    def is_uniform(self) -> bool:
        """True when the friction is the same everywhere and always."""
        return not self.patches

    def mu_at(self, x: FloatArray, t: float) -> FloatArray:
        """Friction at global positions ``x`` (m) and time ``t`` (s)."""
        x = np.asarray(x, dtype=np.float64)
        mu = np.full(x.shape, self.mu)
        for p in self.patches:
            inside = (x >= p.start) & (x < p.end) if p.along == "x" else np.full(x.shape, p.start <= t < p.end)
            mu = np.where(inside, p.mu, mu)
        return mu

    @classmethod
    def steps(cls, mus: list[float], boundaries: list[float], along: str = "x") -> Road:
        """A road whose friction steps through ``mus`` at ``boundaries`` (one fewer than ``mus``)."""
        if len(boundaries) != len(mus) - 1:
            raise ValueError("need exactly one boundary between consecutive mu values")
        edges = [-np.inf, *boundaries, np.inf]
        patches = tuple(Patch(float(edges[i]), float(edges[i + 1]), mus[i], along) for i in range(1, len(mus)))
        return cls(mus[0], patches)
