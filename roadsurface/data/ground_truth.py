"""Ground truth on import: :class:`RunInfo` (``--surface``, ``--mu`` ...) and its checks against the labels.

``--surface`` / ``--mu`` (:class:`RunInfo`) are checked against a ``surface``
or ``mu`` column (:func:`label_conflicts`, mu through Table 5.8). A run with no
ground truth at all is imported with one warning (:mod:`roadsurface._warn`)
that training and evaluation will need a surface or mu; :func:`has_ground_truth`
tells whether a run has any.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .catalog import ALL_MANEUVERS
from .problems import Problem
from .runs import Run
from .samples import CsvData, _fmt
from .surfaces import MuToSurface, Surface


@dataclass(frozen=True)
class RunInfo:
    """Metadata the user gives on import (``--surface``, ``--mu``, ``--maneuver`` ...).

    ``source`` defaults to ``carsim`` for a CSV file and ``log`` for an MDF
    file or a CAN log.
    """

    run_id: str | None = None
    source: str | None = None
    surface: str | None = None
    mu: float | None = None
    maneuver: str | None = None
    target_speed_kmh: float | None = None
    vehicle: str | None = None

    def __post_init__(self) -> None:
        if self.surface is not None and self.mu is not None:
            raise ValueError("give --surface or --mu, not both")
        if self.surface is not None:
            Surface.parse(self.surface)
        if self.mu is not None and not (0.0 < self.mu <= 2.0):
            raise ValueError(f"--mu must lie in (0, 2], got {self.mu}")
        if self.maneuver is not None and self.maneuver not in ALL_MANEUVERS:
            raise ValueError(f"--maneuver {self.maneuver!r}: expected one of {', '.join(ALL_MANEUVERS)}")
        if self.target_speed_kmh is not None and not (0.0 < self.target_speed_kmh <= 400.0):
            raise ValueError(f"--target-speed must lie in (0, 400] km/h, got {self.target_speed_kmh}")


def _surface_word(label: float) -> str:
    return Surface(int(label)).label


def label_conflicts(data: CsvData, info: RunInfo, lookup: MuToSurface | None = None) -> list[Problem]:
    """``--surface`` / ``--mu`` against the file's ``surface`` and ``mu`` columns (Table 5.8).

    One ``label_conflict`` problem per contradicted column, at its first
    contradicting row, with the number of rows that disagree.
    """
    lk = lookup or MuToSurface()
    if info.surface is not None:
        given = int(Surface.parse(info.surface))
        said = f"--surface says {Surface(given).label}"
    elif info.mu is not None:
        given = int(lk(info.mu))
        said = f"--mu {info.mu:g} is {Surface(given).label} by Table 5.8"
    else:
        return []
    locate = data.locate()
    out: list[Problem] = []
    for name in ("mu", "surface"):
        if name not in data.columns:
            continue
        v = data.columns[name]
        ok = np.isfinite(v)
        if name == "mu":
            implied = np.full(v.shape, given, dtype=np.int64)
            implied[ok] = lk(v[ok])
        else:
            implied = np.where(ok, v, given).astype(np.int64)
        bad = np.flatnonzero(ok & (implied != given))
        if bad.size == 0:
            continue
        i = int(bad[0])
        what = f"mu column {_fmt(v[i])} is {_surface_word(implied[i])} by Table 5.8" if name == "mu" else \
            f"surface column says {_surface_word(v[i])}"
        more = f" ({bad.size} of {int(ok.sum())} rows disagree)" if bad.size > 1 else ""
        line, row = locate(i)
        out.append(Problem(data.file, "label_conflict", f"{what}, but {said}{more}; fix the label or drop "
                           f"--{'surface' if info.surface is not None else 'mu'}",
                           data.labels.get(name, name), line, row, _fmt(v[i]) if name == "mu" else _surface_word(v[i])))
    return out


def has_ground_truth(run: Run) -> bool:
    """Whether a run knows its surface or mu (metadata or a ``surface`` / ``mu`` column)."""
    return (run.meta.surface is not None or run.meta.mu is not None
            or "surface" in run.data.columns or "mu" in run.data.columns)
