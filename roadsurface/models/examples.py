"""The worked examples of Chapter 4, with their figures.

* :func:`knn_example` - Sec. 4.1: K-NN with K = 5 on the 18 points of
  Table 4.1, query (240, 250); the thesis's answer is Blue (Figure 4.1).
* :func:`nw_parabola_example` - Sec. 4.2: Nadaraya-Watson regression of
  ``f(x) = x - x^2`` from noisy samples, 25 equally spaced predictions on
  [-50, 50] with the Gaussian kernel and bandwidths 1.9 (well tuned, Figure
  4.3), 0.5 (overfit, Figure 4.4) and 4 (underfit, Figure 4.5).

Choices the thesis leaves open (documented in docs/nw.md):

* ``N(0, 100)`` is read as *variance* 100 (ERRATA), noise std 10.
* The training sample is not given. Here it is the 101 points
  ``x = -50, -49, ..., 50`` (spacing 1) with seeded noise (seed 0). Spacing 1
  is what makes the thesis's bandwidths behave as described: sigma = 0.5 sees
  essentially one sample per prediction (it reproduces the noise), sigma = 4
  averages about 20 samples and the curvature bias ``sigma^2 f''/2 = -16``
  shows, sigma = 1.9 is between.
* Because ``f`` spans 0 to -2550, the fits differ by a few units only, so each
  figure has a second panel with the prediction error ``m(x) - f(x)``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .._io import OutputExistsError, atomic_path, write_json  # noqa: E402
from .neighbors.knn import KNNClassifier  # noqa: E402
from .neighbors.nadaraya_watson import NadarayaWatsonRegressor  # noqa: E402

_TABLE_4_1_ROWS: tuple[tuple[float, float, str], ...] = (
    (100, 100, "Red"), (200, 200, "Red"), (120, 200, "Red"), (50, 120, "Red"),
    (320, 155, "Red"), (81, 319, "Red"),
    (278, 100, "Blue"), (450, 94, "Blue"), (291, 200, "Blue"), (374, 190, "Blue"),
    (256, 187, "Blue"), (313, 291, "Blue"),
    (432, 430, "Green"), (170, 385, "Green"), (250, 380, "Green"), (281, 282, "Green"),
    (455, 321, "Green"), (390, 403, "Green"),
)
#: Table 4.1: ``(X, labels)`` with ``X`` of shape (18, 2) (features X, Y).
TABLE_4_1: tuple[np.ndarray, np.ndarray] = (
    np.array([r[:2] for r in _TABLE_4_1_ROWS], dtype=np.float64),
    np.array([r[2] for r in _TABLE_4_1_ROWS]),
)
KNN_QUERY = (240.0, 250.0)
KNN_K = 5

PARABOLA_BANDWIDTHS: dict[str, float] = {"4.3": 1.9, "4.4": 0.5, "4.5": 4.0}
PARABOLA_TITLES = {"4.3": "well-tuned bandwidth", "4.4": "overfitting", "4.5": "underfitting"}
NOISE_STD = 10.0  # N(0, 100) read as variance 100
N_PREDICTIONS = 25
DOMAIN = (-50.0, 50.0)


def parabola(x: np.ndarray) -> np.ndarray:
    """The target function of Sec. 4.2, ``f(x) = x - x^2``."""
    return x - x**2


def parabola_training(
    seed: int = 0, spacing: float = 1.0, noise_std: float = NOISE_STD
) -> tuple[np.ndarray, np.ndarray]:
    """Training sample ``(x, y)``: ``x`` on a grid over [-50, 50], ``y = f(x) + N(0, noise_std^2)``."""
    n = int(round((DOMAIN[1] - DOMAIN[0]) / spacing)) + 1
    x = np.linspace(DOMAIN[0], DOMAIN[1], n)
    y = parabola(x) + np.random.default_rng(seed).normal(0.0, noise_std, size=n)
    return x, y


def _refuse_existing(paths: list[Path], force: bool) -> None:
    existing = [str(p) for p in paths if p.exists()]
    if existing and not force:
        raise OutputExistsError(f"{', '.join(existing)} exist; pass --force to overwrite")


def _save(fig: Any, path: Path, force: bool) -> None:
    try:
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)


def knn_example(out: str | Path, force: bool = False) -> dict[str, Any]:
    """Sec. 4.1: classify (240, 250) with K = 5 on Table 4.1; write Figure 4.1.

    Writes ``figure_4_1_knn.png`` and ``knn_example.json`` into ``out``.

    Returns
    -------
    dict
        ``prediction`` (``"Blue"`` as in the thesis), ``votes`` and the
        ``neighbours`` (coordinates, label, distance).
    """
    out = Path(out)
    fig_path, json_path = out / "figure_4_1_knn.png", out / "knn_example.json"
    _refuse_existing([fig_path, json_path], force)
    X, labels = TABLE_4_1
    clf = KNNClassifier(n_neighbors=KNN_K, backend="heap", feature_names=["X", "Y"]).fit(X, labels)
    q = np.array([KNN_QUERY])
    pred = str(clf.predict(q)[0])
    ex = clf.explain(q)
    votes = {str(c): int(v) for c, v in zip(clf.classes_, clf.predict_proba(q)[0] * KNN_K, strict=True)}
    neighbours: list[dict[str, Any]] = [
        {"X": float(X[i, 0]), "Y": float(X[i, 1]), "label": str(lab), "distance": float(d)}
        for i, lab, d in zip(ex["train_index"], ex["y"], ex["distance"], strict=True)
    ]

    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    colours = {"Red": "tab:red", "Blue": "tab:blue", "Green": "tab:green"}
    for lab, c in colours.items():
        m = labels == lab
        ax.scatter(X[m, 0], X[m, 1], s=45, color=c, label=lab, zorder=3)
    for nb in neighbours:
        ax.plot([KNN_QUERY[0], nb["X"]], [KNN_QUERY[1], nb["Y"]], color="0.5", lw=0.8, zorder=1)
    r = neighbours[-1]["distance"]
    ax.add_patch(plt.Circle(KNN_QUERY, r, fill=False, ls="--", color="0.4"))
    ax.scatter(*KNN_QUERY, marker="*", s=260, color=colours.get(pred, "k"), edgecolor="k",
               zorder=4, label=f"query {KNN_QUERY} -> {pred}")
    ax.set_xlabel("X")
    ax.set_ylabel("Y")
    ax.set_aspect("equal")
    ax.set_title(f"Figure 4.1: K-NN, K = {KNN_K} (votes: "
                 + ", ".join(f"{k} {v}" for k, v in votes.items()) + ")")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, fig_path, force)
    result = {"query": list(KNN_QUERY), "k": KNN_K, "prediction": pred, "votes": votes,
              "neighbours": neighbours, "figure": fig_path.name}
    write_json(json_path, result, force=force)
    return result


def nw_parabola_example(out: str | Path, force: bool = False, seed: int = 0) -> dict[str, Any]:
    """Sec. 4.2: Nadaraya-Watson fits of ``x - x^2``; write Figures 4.3-4.5.

    Writes ``figure_4_3_nw_sigma_1.9.png``, ``figure_4_4_nw_sigma_0.5.png``,
    ``figure_4_5_nw_sigma_4.png`` and ``nw_parabola.json`` into ``out``.

    Returns
    -------
    dict
        Per figure: bandwidth, the 25 query points and predictions, RMSE
        against ``f`` over all 25 and over the 23 interior points, and the
        mean error over the points at least 5 sigma from both ends (the
        bias; theory ``sigma^2 f''/2 = -sigma^2`` for sigma >= 1).
    """
    out = Path(out)
    names = {fig: out / f"figure_{fig.replace('.', '_')}_nw_sigma_{bw:g}.png"
             for fig, bw in PARABOLA_BANDWIDTHS.items()}
    json_path = out / "nw_parabola.json"
    _refuse_existing([*names.values(), json_path], force)
    x_tr, y_tr = parabola_training(seed)
    xq = np.linspace(DOMAIN[0], DOMAIN[1], N_PREDICTIONS)
    fq = parabola(xq)
    x_fine = np.linspace(DOMAIN[0], DOMAIN[1], 801)
    result: dict[str, Any] = {
        "function": "f(x) = x - x^2", "noise": "N(0, 100) read as variance: std 10",
        "training": {"x": "grid -50..50 step 1", "n": int(x_tr.size), "seed": seed},
        "figures": {},
    }
    for fig_no, bw in PARABOLA_BANDWIDTHS.items():
        reg = NadarayaWatsonRegressor(bandwidth=bw, n_neighbors=None, feature_names=["x"])
        reg.fit(x_tr[:, None], y_tr)
        pred = reg.predict(xq[:, None])
        err = pred - fq
        interior = slice(1, -1)
        central = np.abs(xq) <= DOMAIN[1] - 5.0 * bw  # >= 5 sigma from both ends
        stats = {
            "bandwidth": bw,
            "x": xq.tolist(), "prediction": pred.tolist(),
            "rmse": float(math.sqrt(np.mean(err**2))),
            "rmse_interior": float(math.sqrt(np.mean(err[interior] ** 2))),
            "mean_error_interior": float(np.mean(err[interior])),
            "mean_error_central": float(np.mean(err[central])),
            "bias_theory_central": -(bw**2),  # sigma^2 f''/2 with f'' = -2
            "figure": names[fig_no].name,
        }
        result["figures"][fig_no] = stats

        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.0, 7.0), sharex=True,
                                      gridspec_kw={"height_ratios": [2.2, 1]})
        ax.scatter(x_tr, y_tr, s=8, color="0.6", label="training data (noise std 10)")
        ax.plot(x_fine, parabola(x_fine), color="k", lw=1.0, label="f(x) = x - x$^2$")
        ax.plot(xq, pred, "o-", color="tab:red", ms=4, lw=1.2, label="25 NW predictions")
        ax.set_ylabel("y")
        ax.legend(fontsize=8, loc="lower center")
        ax.grid(alpha=0.3)
        ax.set_title(f"Figure {fig_no}: Nadaraya-Watson, {PARABOLA_TITLES[fig_no]}, "
                     f"$\\sigma$ = {bw:g}")
        ax2.axhline(0.0, color="k", lw=0.8)
        ax2.scatter(x_tr, y_tr - parabola(x_tr), s=6, color="0.7", label="training noise")
        ax2.plot(xq, err, "o-", color="tab:red", ms=4, lw=1.2, label="prediction - f(x)")
        ax2.set_ylim(-45, 45)
        ax2.set_xlabel("x")
        ax2.set_ylabel("error")
        ax2.legend(fontsize=7, loc="lower center", ncol=2)
        ax2.grid(alpha=0.3)
        ax2.text(0.01, 0.97, f"RMSE interior {stats['rmse_interior']:.2f}, "
                 f"mean error {stats['mean_error_interior']:.2f} "
                 f"(end points: {err[0]:.0f}, {err[-1]:.0f})",
                 transform=ax2.transAxes, va="top", fontsize=7)
        fig.tight_layout()
        _save(fig, names[fig_no], force)
    write_json(json_path, result, force=force)
    return result
