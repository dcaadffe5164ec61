"""The report's PNG figures: per-run accuracy, costs, confusion matrices, per-run pie charts.

Each figure is drawn with matplotlib's Agg backend and written atomically (a
temporary file beside it, renamed into place, with the umask's permissions).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .._io import apply_umask, atomic_path  # noqa: E402
from ..data.surfaces import SURFACE_NAMES  # noqa: E402
from .formatting import fmt_pct, model_label  # noqa: E402
from .reference import KB  # noqa: E402

SURFACE_COLOURS = {"ice": "#9ecae1", "wet": "#3182bd", "dry": "#d8b365", "none": "#bdbdbd"}


THESIS_COLOUR = "#636363"


def _save_png(fig: Any, path: Path) -> Path:
    """Save a matplotlib figure to ``path`` through a temporary file in the same folder."""
    try:
        with atomic_path(path, force=True) as tmp:
            fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


def atomic_plot(path: Path, draw: Callable[[Path], Any]) -> Path:
    """Call ``draw(tmp_png)`` on a fresh path in a temporary folder beside ``path``; rename onto ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{path.stem}.", dir=path.parent))
    tmp = tmp_dir / path.name
    try:
        draw(tmp)
        apply_umask(tmp)
        os.replace(tmp, path)
    finally:
        plt.close("all")
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return path


def plot_pie(run: Mapping[str, Any], name: str, label: str, path: Path) -> Path:
    """Pie chart of the surfaces predicted for one run by one model (Figures 5.5-5.28)."""
    m = run["models"][name]
    counts = {k: int(v) for k, v in m["predicted"].items() if int(v) > 0}
    fig, ax = plt.subplots(figsize=(5.0, 4.2))
    keys = [k for k in (*SURFACE_NAMES, "none") if k in counts]
    vals = [counts[k] for k in keys]
    names = [("no estimate" if k == "none" else k.capitalize()) for k in keys]
    ax.pie(
        vals, labels=[f"{n}: {v}" for n, v in zip(names, vals, strict=True)],
        colors=[SURFACE_COLOURS[k] for k in keys], autopct="%1.1f%%", startangle=90, counterclock=False,
        wedgeprops={"edgecolor": "white"},
    )
    ax.axis("equal")
    fig_no = m.get("thesis_figure")
    head = f"Figure {fig_no} (ours): " if fig_no else ""
    ax.set_title(f"{head}{label}\n{run['title']}", fontsize=10)
    line = f"ours {fmt_pct(m['accuracy'])} of {run['queries']} queries"
    if m.get("thesis_accuracy") is not None:
        line += f"  |  thesis {fmt_pct(m['thesis_accuracy'])}"
    fig.text(0.5, 0.02, line, ha="center", fontsize=9)
    return _save_png(fig, path)


def plot_confusion(matrix: Sequence[Sequence[int]], label: str, path: Path) -> Path:
    """Confusion matrix (rows true surface, columns predicted) with counts and row shares."""
    cm = np.asarray(matrix, dtype=float)
    cols = list(SURFACE_NAMES)
    if cm.shape[1] > len(SURFACE_NAMES) and cm[:, len(SURFACE_NAMES):].sum() == 0:
        cm = cm[:, : len(SURFACE_NAMES)]
    else:
        cols = [*SURFACE_NAMES, "none"]
    rows = cm.sum(axis=1, keepdims=True)
    share = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
    fig, ax = plt.subplots(figsize=(4.8, 4.0))
    ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            ax.text(j, i, f"{int(cm[i, j])}\n{100 * share[i, j]:.1f}%", ha="center", va="center",
                    color="white" if share[i, j] > 0.6 else "black", fontsize=9)
    ax.set_xticks(range(len(cols)), [c.capitalize() for c in cols])
    ax.set_yticks(range(len(SURFACE_NAMES)), [c.capitalize() for c in SURFACE_NAMES])
    ax.set_xlabel("predicted surface")
    ax.set_ylabel("true surface")
    ax.set_title(f"{label}\nall test queries", fontsize=10)
    return _save_png(fig, path)


def plot_accuracy_bars(results: Mapping[str, Any], path: Path) -> Path:
    """Per-run accuracy of every model against the thesis's LSTM and Nadaraya-Watson."""
    runs = results["runs"]
    names = list(results["summary"])
    series: list[tuple[str, list[float], str, str | None]] = []  # label, values, colour, hatch
    palette = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e"]
    for k, name in enumerate(names):
        vals = [100.0 * r["models"][name]["accuracy"] for r in runs]
        series.append((f"{model_label(name, results['models'][name])} (ours)", vals, palette[k % len(palette)], None))
    for tkey, thesis_hatch in (("lstm", "//"), ("nadaraya_watson", "xx")):
        src = next((n for n in names if results["models"][n].get("thesis_model") == tkey), None)
        if src is None:
            continue
        vals = [r["models"][src]["thesis_accuracy"] for r in runs]
        if any(v is not None for v in vals):
            title = "LSTM" if tkey == "lstm" else "Nadaraya-Watson"
            series.append((f"thesis {title}", [np.nan if v is None else 100.0 * v for v in vals], "white", thesis_hatch))
    n, m = len(runs), len(series)
    height = 0.8 / max(m, 1)
    fig, ax = plt.subplots(figsize=(9.0, 1.0 + 0.55 * n * max(1.0, m / 3)))
    y = np.arange(n)
    for k, (lab, vals, colour, hatch) in enumerate(series):
        ax.barh(y + (k - (m - 1) / 2) * height, vals, height=height, label=lab, color=colour,
                hatch=hatch, edgecolor=THESIS_COLOUR if hatch else colour)
    ax.set_yticks(y, [r["title"] for r in runs])
    ax.invert_yaxis()
    ax.set_xlim(0, 100)
    ax.set_xlabel("accuracy (%)")
    ax.set_title("Accuracy per test run: ours against the thesis (Table 5.9)")
    axes_height_in = fig.get_size_inches()[1] * ax.get_position().height
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.5 / axes_height_in), ncol=2, fontsize=8, frameon=False)
    ax.grid(axis="x", alpha=0.3)
    return _save_png(fig, path)


def _short_label(name: str) -> str:
    if name.startswith("lstm"):
        return "LSTM"
    if name.startswith("nadaraya_watson") or name.startswith("nw"):
        return "NW re-tuned" if name.endswith("tuned") else "NW"
    return name


def plot_costs(results: Mapping[str, Any], path: Path) -> Path:
    """Training time, storage and mean prediction time per model against the thesis (log scale).

    A zero (the thesis's Nadaraya-Watson training time) has no bar on a log
    axis; it is written as "0" at the foot of its place.
    """
    names = list(results["summary"])
    metrics = (("train_seconds", "training time (s)", 1.0), ("storage_bytes", "storage (KB)", 1.0 / KB),
               ("mean_predict_seconds", "mean prediction time per query (s)", 1.0))
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 3.8))
    for ax, (key, title, scale) in zip(axes, metrics, strict=True):
        x = np.arange(len(names))
        for off, who, style in ((-0.2, "ours", {"color": "#1b9e77"}),
                                (0.2, "thesis", {"color": "white", "hatch": "//", "edgecolor": THESIS_COLOUR})):
            vals = []
            for name in names:
                s = results["summary"][name]
                v = s[key] if who == "ours" else (s.get("thesis") or {}).get(key)
                vals.append(np.nan if v is None else float(v) * scale)
            arr = np.asarray(vals, dtype=float)
            pos = np.where(arr > 0, arr, np.nan)
            ax.bar(x + off, pos, width=0.4, label=who, **style)
            for xi, v in zip(x + off, arr, strict=True):
                if np.isfinite(v):
                    ax.annotate("0" if v <= 0 else f"{v:.3g}", (xi, v if v > 0 else 0.0),
                                xycoords=("data", "data") if v > 0 else ("data", "axes fraction"),
                                ha="center", va="bottom", fontsize=7)
        ax.set_yscale("log")
        ax.set_xticks(x, [_short_label(n) for n in names], fontsize=9)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3, which="major")
    axes[0].legend(fontsize=8, loc="upper right")
    fig.suptitle("Table 5.10: costs, ours against the thesis")
    fig.tight_layout()
    return _save_png(fig, path)


def has_calibrated_probabilities(results: Mapping[str, Any]) -> bool:
    """Whether any model of ``results`` has calibrated probabilities (then the report draws reliability)."""
    return any(((s.get("probability") or {}).get("calibrated")) for s in results["summary"].values())


def plot_reliability(results: Mapping[str, Any], path: Path) -> Path:
    """Reliability diagrams, one column per model: accuracy against confidence, before and after calibration.

    Top row: per bin of the top probability, the share of windows whose top
    surface is right (y) against their mean top probability (x); a calibrated
    model lies on the diagonal. Bottom row: the windows per bin. Curves are
    read from the ``probability`` sections of ``results.json``.
    """
    names = [n for n, s in results["summary"].items() if s.get("probability")]
    if not names:
        raise ValueError("no model of the results has probabilities to draw")
    fig, axes = plt.subplots(2, len(names), figsize=(4.2 * len(names), 6.0), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 1]}, sharex=True)
    styles = (("raw", "model's own", "#d95f02", "o"), ("calibrated", "calibrated", "#1b9e77", "s"))
    for j, name in enumerate(names):
        sec = results["summary"][name]["probability"]
        top, bottom = axes[0][j], axes[1][j]
        top.plot([0, 1], [0, 1], color=THESIS_COLOUR, lw=1, ls="--", label="perfect calibration")
        edges = None
        for k, (part, label, colour, marker) in enumerate(styles):
            scores = sec.get(part)
            if not scores:
                continue
            rel = scores["reliability"]
            edges = np.asarray(rel["edges"], dtype=float)
            conf = np.asarray([np.nan if v is None else v for v in rel["confidence"]], dtype=float)
            acc = np.asarray([np.nan if v is None else v for v in rel["accuracy"]], dtype=float)
            ece = scores.get("ece")
            top.plot(conf, acc, marker=marker, color=colour, lw=1.5,
                     label=f"{label} (ECE {ece:.3f})" if ece is not None else label)
            width = np.diff(edges)
            bottom.bar(edges[:-1] + width * (0.25 + 0.5 * k), rel["count"], width=0.45 * width, color=colour)
        cal = sec.get("calibration") or {}
        title = model_label(name, results["models"].get(name))
        if cal.get("method") == "temperature":
            title += f"\ntemperature T = {cal['temperature']:.3g}"
        top.set_title(title, fontsize=9)
        top.set_xlim(0, 1)
        top.set_ylim(0, 1.02)
        top.set_ylabel("accuracy of the top surface")
        top.grid(alpha=0.3)
        top.legend(fontsize=8, loc="upper left")
        bottom.set_xlabel("confidence (top probability)")
        bottom.set_ylabel("windows")
        if edges is not None:
            bottom.set_xticks(edges[::2])
    fig.suptitle("Reliability of the per-window surface probabilities (test windows)", fontsize=11)
    fig.tight_layout()
    return _save_png(fig, path)
