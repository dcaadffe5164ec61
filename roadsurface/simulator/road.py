"""Roads: tyre-road friction under each wheel, constant or varying with distance or time.

A :class:`Road` has a base friction coefficient and optional patches. A patch
sets ``mu`` on an interval of one of three coordinates:

* ``"distance"`` (m) - distance travelled: the car's odometer (the path length
  its centre of gravity has covered since the start, curves and slides
  included) plus the wheel's longitudinal position relative to the centre of
  gravity (front axle ahead, rear axle behind). This is what a catalog's
  ``patches`` column means; it follows the road whatever the path.
* ``"x"`` (m) - the global ``x`` coordinate of the wheel's contact point (a
  stretch of road across the x axis: the car starts at ``x = 0`` heading
  along +x);
* ``"time"`` (s) - all four wheels at once.

Later patches win where they overlap. The friction of each wheel is read at
its own contact point, so a wheel crossing onto ice sees it before the
others; the ground truth channel ``mu`` of a run is the mean of the four
wheels' values and ``surface`` its Table 5.8 class. :class:`RoadBatch` does
the same for many roads at once (the batch simulator's form).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

ALONG: tuple[str, ...] = ("x", "time", "distance")
"""Coordinates a :class:`Patch` can lie along, in :class:`RoadBatch`'s code order."""


@dataclass(frozen=True)
class Patch:
    """Friction ``mu`` on ``start <= coordinate < end``; ``along`` is ``"x"`` (m), ``"time"`` (s) or ``"distance"`` (m)."""

    start: float
    end: float
    mu: float
    along: str = "x"

    def __post_init__(self) -> None:
        if self.along not in ALONG:
            raise ValueError(f"patch 'along' must be one of {', '.join(ALONG)}, got {self.along!r}")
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
    >>> Road(0.9, (Patch(50.0, 80.0, 0.1, along="distance"),)).mu_at(
    ...     np.zeros(2), 0.0, distance=np.array([49.0, 51.0])).tolist()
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

    def mu_at(self, x: FloatArray, t: float, distance: FloatArray | None = None) -> FloatArray:
        """Friction at global positions ``x`` (m), time ``t`` (s) and distances travelled ``distance`` (m).

        ``distance`` (same shape as ``x``) is needed only when a patch lies along ``"distance"``.
        """
        x = np.asarray(x, dtype=np.float64)
        mu = np.full(x.shape, self.mu)
        for p in self.patches:
            if p.along == "x":
                inside = (x >= p.start) & (x < p.end)
            elif p.along == "time":
                inside = np.full(x.shape, p.start <= t < p.end)
            else:
                if distance is None:
                    raise ValueError("this road has patches along the distance travelled: give 'distance'")
                d = np.asarray(distance, dtype=np.float64)
                inside = (d >= p.start) & (d < p.end)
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


@dataclass(frozen=True)
class RoadBatch:
    """Many roads as padded arrays, for the friction of every wheel of every run in one go.

    ``start``, ``end``, ``mu`` and ``along`` are ``(n_roads, n_patches)``;
    ``along`` holds the index of the coordinate in :data:`ALONG`, -1 for padding.

    Example
    -------
    >>> b = RoadBatch.of([Road(0.9), Road(0.5, (Patch(10.0, 20.0, 0.1, along="distance"),))])
    >>> b.mu_at(np.zeros((2, 1)), 0.0, np.full((2, 1), 15.0)).ravel().tolist()
    [0.9, 0.1]
    """

    base: FloatArray
    start: FloatArray
    end: FloatArray
    mu: FloatArray
    along: npt.NDArray[np.int64]

    @classmethod
    def of(cls, roads: Sequence[Road]) -> RoadBatch:
        """Stack ``roads``."""
        n = len(roads)
        m = max((len(r.patches) for r in roads), default=0)
        start, end, mu = np.zeros((n, m)), np.zeros((n, m)), np.ones((n, m))
        along = np.full((n, m), -1, dtype=np.int64)
        for i, r in enumerate(roads):
            for j, p in enumerate(r.patches):
                start[i, j], end[i, j], mu[i, j], along[i, j] = p.start, p.end, p.mu, ALONG.index(p.along)
        return cls(np.array([r.mu for r in roads], dtype=np.float64), start, end, mu, along)

    @property
    def uniform(self) -> bool:
        """True when no road has a patch."""
        return self.start.shape[1] == 0

    def mu_at(self, x: FloatArray, t: float, distance: FloatArray) -> FloatArray:
        """Friction ``(n_roads, k)`` at positions ``x`` and distances ``distance`` (both ``(n_roads, k)``), time ``t``."""
        mu = np.repeat(self.base[:, None], x.shape[1], axis=1)
        for j in range(self.start.shape[1]):
            kind = self.along[:, j, None]
            coord = np.where(kind == 0, x, np.where(kind == 1, t, distance))
            inside = (kind >= 0) & (coord >= self.start[:, j, None]) & (coord < self.end[:, j, None])
            mu = np.where(inside, self.mu[:, j, None], mu)
        return mu
