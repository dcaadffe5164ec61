"""Figures of an online evaluation: per-run timelines, reliability diagrams, risk-coverage, delays.

Drawn with matplotlib's Agg backend and written atomically like every figure
of :mod:`roadsurface.evaluation.figures`. Inputs are plain arrays and the
result objects of :mod:`roadsurface.evaluation.online_metrics`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from .._io import atomic_path  # noqa: E402
from ..data.surfaces import SURFACE_NAMES  # noqa: E402
from .figures import SURFACE_COLOURS  # noqa: E402
from .online_metrics import UNKNOWN, Reliability, RiskCoverage  # noqa: E402

STATE_COLOURS = {"warming_up": "#bdbdbd", "estimating": "#31a354", "holding": "#fec44f", "reset": "#de2d26"}
"""Colour of each estimator state in the timeline's state band."""
UNKNOWN_COLOUR = "#f0f0f0"
CURVE_COLOURS = ("#d95f02", "#1b9e77", "#7570b3", "#e7298a")


def _save(fig: Any, path: Path) -> Path:
    """Save ``fig`` as PNG through a temporary file beside ``path``.

    Margins are set per figure (``subplots_adjust``) instead of
    ``bbox_inches="tight"``, which draws every figure twice.
    """
    try:
        with atomic_path(path, force=True) as tmp:
            fig.savefig(tmp, format="png", dpi=100)
    finally:
        plt.close(fig)
    return path


def _segments(values: Sequence[Any]) -> list[tuple[int, int, Any]]:
    """Maximal runs of equal values as (start, stop, value), stop exclusive."""
    out: list[tuple[int, int, Any]] = []
    start = 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[start]:
            out.append((start, i, values[start]))
            start = i
    return out


def _band(ax: Any, t: npt.NDArray[np.float64], values: Sequence[Any], colours: Mapping[Any, str],
          y: float, height: float) -> None:
    """Draw ``values`` (one per tick) as coloured horizontal bars at ``y``; a tick spans to the next one."""
    if len(t) == 0:
        return
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    ends = np.append(t[1:], t[-1] + step)
    for a, b, v in _segments(list(values)):
        ax.broken_barh([(float(t[a]), float(ends[b - 1] - t[a]))], (y, height),
                       facecolors=colours.get(v, UNKNOWN_COLOUR), edgecolor="none")


def plot_timeline(
    path: Path,
    title: str,
    time: npt.ArrayLike,
    true_surface: npt.ArrayLike,
    reported: npt.ArrayLike,
    mu_true: npt.ArrayLike,
    mu_est: npt.ArrayLike,
    proba: npt.ArrayLike,
    confidence: npt.ArrayLike,
    excitation: npt.ArrayLike,
    state: Sequence[str],
    confidence_threshold: float,
    excitation_threshold: float,
) -> Path:
    """One run's online estimate against the truth, four panels over time.

    1. true and estimated mu, with the true surface (upper band) and the
       reported surface (lower band, white where unknown) as colour bands;
    2. the fused probability of each surface and the confidence, with the
       confidence threshold;
    3. the excitation with the excitation threshold;
    4. the estimator's state as a colour band.

    Parameters
    ----------
    path : Path
        PNG to write.
    title : str
        Figure title (the run).
    time : array, shape (n,)
        Tick times (s).
    true_surface, reported : array of int, shape (n,)
        True and reported surface (0/1/2, -1 unknown).
    mu_true, mu_est : array, shape (n,)
        True and estimated friction.
    proba : array, shape (n, 3)
        Fused probabilities (ice, wet, dry).
    confidence, excitation : array, shape (n,)
        Per tick.
    state : sequence of str
        Estimator state per tick.
    confidence_threshold, excitation_threshold : float
        Drawn as dashed lines.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> plot_timeline(Path("t.png"), "run", t, y, r, mu, mu_hat, p, conf, exc, states, 0.9, 0.1)  # doctest: +SKIP
    """
    t = np.asarray(time, dtype=np.float64)
    y = np.asarray(true_surface, dtype=np.int64)
    r = np.asarray(reported, dtype=np.int64)
    p = np.asarray(proba, dtype=np.float64)
    names = {i: s for i, s in enumerate(SURFACE_NAMES)} | {UNKNOWN: "unknown"}
    colours = {**SURFACE_COLOURS, "unknown": "white"}
    fig, axes = plt.subplots(4, 1, figsize=(10.0, 7.5), sharex=True,
                             gridspec_kw={"height_ratios": [3.0, 2.2, 1.6, 0.5]})
    ax = axes[0]
    ax.plot(t, np.asarray(mu_true, dtype=np.float64), color="black", lw=1.4, label="true mu")
    ax.plot(t, np.asarray(mu_est, dtype=np.float64), color="#e6550d", lw=1.2, label="estimated mu")
    _band(ax, t, [names[int(v)] for v in y], colours, 1.08, 0.07)
    _band(ax, t, [names[int(v)] for v in r], colours, 0.99, 0.07)
    ax.text(1.005, 1.115, "true", transform=ax.get_yaxis_transform(), fontsize=7, va="center")
    ax.text(1.005, 1.025, "reported", transform=ax.get_yaxis_transform(), fontsize=7, va="center")
    ax.set_ylim(0.0, 1.17)
    ax.set_ylabel("mu")
    handles = [plt.Rectangle((0, 0), 1, 1, color=SURFACE_COLOURS[s]) for s in SURFACE_NAMES]
    first = ax.legend(loc="lower left", fontsize=7, ncol=2)
    ax.add_artist(first)
    ax.legend(handles, list(SURFACE_NAMES), loc="lower right", fontsize=7, ncol=3, title="surface",
              title_fontsize=7)
    ax.set_title(title, fontsize=10)

    ax = axes[1]
    for k, s in enumerate(SURFACE_NAMES):
        ax.plot(t, p[:, k], color=SURFACE_COLOURS[s] if s != "ice" else "#6baed6", lw=1.2, label=f"p_{s}")
    ax.plot(t, np.asarray(confidence, dtype=np.float64), color="black", lw=0.8, ls=":", label="confidence")
    ax.axhline(confidence_threshold, color="#636363", ls="--", lw=0.8, label=f"threshold {confidence_threshold:g}")
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("probability")
    ax.legend(loc="lower left", fontsize=7, ncol=5)

    ax = axes[2]
    ax.plot(t, np.asarray(excitation, dtype=np.float64), color="#756bb1", lw=1.0, label="excitation")
    ax.axhline(excitation_threshold, color="#636363", ls="--", lw=0.8, label=f"threshold {excitation_threshold:g} g")
    ax.set_ylabel("excitation (g)")
    ax.legend(loc="upper left", fontsize=7, ncol=2)

    ax = axes[3]
    _band(ax, t, list(state), STATE_COLOURS, 0.0, 1.0)
    ax.set_yticks([])
    ax.set_ylim(0.0, 1.0)
    ax.set_ylabel("state", rotation=0, ha="right", va="center")
    shown = [s for s in STATE_COLOURS if s in set(state)]
    ax.legend([plt.Rectangle((0, 0), 1, 1, color=STATE_COLOURS[s]) for s in shown], shown,
              loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7, ncol=1,
              frameon=False)
    ax.set_xlabel("time (s)")
    if len(t):
        ax.set_xlim(float(t[0]), float(t[-1]))
    fig.align_ylabels(axes)
    fig.subplots_adjust(left=0.08, right=0.86, top=0.95, bottom=0.07, hspace=0.22)
    return _save(fig, path)


def plot_reliability(path: Path, curves: Mapping[str, Reliability], title: str = "Reliability") -> Path:
    """Reliability diagrams side by side: accuracy against mean top probability per bin, with the ECE.

    Each panel shows the bins' accuracy as coloured bars, the (mean top
    probability, accuracy) points, the diagonal of perfect calibration and,
    as narrow grey bars on the same 0-1 scale, the share of rows in each bin.

    Parameters
    ----------
    path : Path
        PNG to write.
    curves : mapping label -> Reliability
        One panel each (e.g. ``"per window, raw"``, ``"per window, calibrated"``, ``"fused"``).
    title : str
        Figure title.

    Returns
    -------
    Path

    Examples
    --------
    >>> from .online_metrics import reliability
    >>> plot_reliability(Path("rel.png"), {"fused": reliability(y, p)})   # doctest: +SKIP
    """
    n = max(1, len(curves))
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.8), squeeze=False, sharey=True)
    for k, (label, rel) in enumerate(curves.items()):
        ax = axes[0, k]
        width = float(rel.edges[1] - rel.edges[0]) if rel.edges.size > 1 else 0.1
        centres = rel.edges[:-1] + width / 2
        ok = rel.counts > 0
        share = rel.counts / rel.n if rel.n else np.zeros(rel.counts.shape, dtype=float)
        ax.bar(centres[ok], rel.accuracy[ok], width=width * 0.9, color=CURVE_COLOURS[k % len(CURVE_COLOURS)],
               alpha=0.75, label="accuracy")
        ax.bar(centres, share, width=width * 0.3, color="#636363", label="share of rows")
        ax.plot(rel.confidence[ok], rel.accuracy[ok], "o", color="black", ms=3, label="(mean p, accuracy)")
        ax.plot([0, 1], [0, 1], color="#636363", ls="--", lw=0.8)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ece = f"{rel.ece:.3f}" if np.isfinite(rel.ece) else "-"
        ax.set_title(f"{label}\nECE {ece} (n={rel.n})", fontsize=9)
        ax.set_xlabel("top probability")
        if k == 0:
            ax.set_ylabel("accuracy / share")
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=10, y=0.98)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.80, bottom=0.14, wspace=0.08)
    return _save(fig, path)


def plot_risk_coverage(
    path: Path,
    curves: Mapping[str, RiskCoverage],
    operating: Mapping[str, tuple[float, float]] | None = None,
) -> Path:
    """Risk (error share of the accepted ticks) against coverage as the confidence threshold is swept.

    Parameters
    ----------
    path : Path
        PNG to write.
    curves : mapping label -> RiskCoverage
        One curve each.
    operating : mapping label -> (coverage, risk), optional
        Points to mark (the estimator's configured threshold).

    Returns
    -------
    Path

    Examples
    --------
    >>> from .online_metrics import risk_coverage
    >>> plot_risk_coverage(Path("rc.png"), {"fused": risk_coverage(y, p)})   # doctest: +SKIP
    """
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    for k, (label, rc) in enumerate(curves.items()):
        colour = CURVE_COLOURS[k % len(CURVE_COLOURS)]
        aurc = f"{rc.aurc:.3f}" if np.isfinite(rc.aurc) else "-"
        ax.step(rc.coverage, rc.risk, where="post", color=colour, lw=1.3, label=f"{label} (AURC {aurc})")
        if operating and label in operating:
            cov, risk = operating[label]
            if np.isfinite(risk):
                ax.plot([cov], [risk], "o", color=colour, ms=6, mec="black")
    ax.set_xlim(0, 1)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("coverage (share of ticks with an estimate)")
    ax.set_ylabel("risk (share of those wrong)")
    ax.set_title("Risk-coverage: sweeping the confidence threshold\n(dot: the configured threshold)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.86, bottom=0.13)
    return _save(fig, path)


def plot_delays(path: Path, delays: Sequence[float], excited: Sequence[bool]) -> Path:
    """Empirical distribution of the detection delays, all changes and the excited ones.

    Parameters
    ----------
    path : Path
        PNG to write.
    delays : sequence of float
        Delay per change (NaN: never detected; shown as never reaching 1).
    excited : sequence of bool
        Whether each change was excited.

    Returns
    -------
    Path

    Examples
    --------
    >>> plot_delays(Path("delays.png"), [0.9, 1.4, float("nan")], [True, True, False])   # doctest: +SKIP
    """
    d = np.asarray(delays, dtype=np.float64)
    e = np.asarray(excited, dtype=bool)
    fig, ax = plt.subplots(figsize=(5.6, 3.8))
    for k, (label, sel) in enumerate((("all changes", np.ones_like(e)), ("excited changes", e))):
        x = d[sel]
        if x.size == 0:
            continue
        found = np.sort(x[np.isfinite(x)])
        y = np.arange(1, found.size + 1) / x.size
        ax.step(np.concatenate([[0.0], found]), np.concatenate([[0.0], y]), where="post",
                color=CURVE_COLOURS[k], lw=1.4, label=f"{label} (n={x.size}, {np.isfinite(x).sum()} detected)")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(left=0)
    ax.set_xlabel("detection delay (s)")
    ax.set_ylabel("share of changes detected")
    ax.set_title("Detection delay after a surface change", fontsize=10)
    if d.size:
        ax.legend(fontsize=8, loc="lower right")
    else:  # runs of one surface each (the thesis's test runs): nothing to detect
        ax.text(0.5, 0.5, "no surface change in these runs", ha="center", va="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.9, bottom=0.15)
    return _save(fig, path)
