"""Figures of runs: the Appendix B measurement plot (all 15 channels against time)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .._io import atomic_path  # noqa: E402
from .channels import CHANNELS  # noqa: E402
from .runs import Run  # noqa: E402


def run_title(run: Run) -> str:
    """A caption like the thesis's: ``95 km/h S Turn With Clothoids (Dry)``."""
    m = run.meta
    parts = []
    if m.target_speed_kmh is not None:
        parts.append(f"{m.target_speed_kmh:g} km/h")
    parts.append((m.maneuver or m.run_id).replace("_", " ").title())
    if m.surface:
        parts.append(f"({m.surface.title()})")
    elif m.mu is not None:
        parts.append(f"(mu = {m.mu:g})")
    return " ".join(parts)


def run_figure(run: Run) -> Figure:
    """Appendix B figure: the 15 channels of ``run`` against time, in thesis units."""
    fig, axes = plt.subplots(5, 3, figsize=(13, 13), sharex=True)
    t = run.time
    for ax, ch in zip(axes.T.ravel(), CHANNELS, strict=True):
        ax.plot(t, run.data[ch.name].to_numpy(), lw=1.0, color="tab:blue")
        ax.set_title(f"{ch.name}: {ch.description}", fontsize=8)
        ax.set_ylabel(ch.unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=8)
    fig.suptitle(f"Measurement data: {run_title(run)}  [{run.run_id}]", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return fig


FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf", "svg")
"""File formats of :func:`plot_run`, chosen by the file name's suffix."""


def figure_format(path: str | Path) -> str:
    """The figure format named by ``path``'s suffix; a ``ValueError`` for any other suffix."""
    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"{path}: unknown figure format {Path(path).suffix or '(no suffix)'}; "
                         f"name the file .{', .'.join(FIGURE_FORMATS)}")
    return fmt


def plot_run(run: Run, path: str | Path, force: bool = False, dpi: int = 90) -> Path:
    """Write the Appendix B figure of ``run`` (atomic), as PNG, PDF or SVG by the file's suffix."""
    fmt = figure_format(path)
    fig = run_figure(run)
    try:
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, dpi=dpi, format=fmt)
    finally:
        plt.close(fig)
    return Path(path)
