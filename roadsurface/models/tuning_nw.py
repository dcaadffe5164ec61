"""Choosing the bandwidth and K of Nadaraya-Watson on validation data (Sec. 5.3).

The thesis chose ``sigma = 0.505`` and ``K = 10`` "by trial and error" for the
best validation accuracy. :func:`tune_nadaraya_watson` does the same trial
systematically over a grid: the ``max(ks)`` nearest training windows of every
validation window are found *once* (exact search), and every ``(K, sigma)``
pair is then scored from those sorted neighbour lists - the K nearest are the
first K of the ``max(ks)`` nearest - so a grid of hundreds of pairs costs
little more than one prediction pass.

Selection rule: the highest validation accuracy (classifier) or lowest RMSE
(regressor); ties go to the smallest K, then the smallest bandwidth. The full
grid is returned for a report figure (:func:`plot_tuning`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..data.surfaces import MuToSurface
from .neighbors import Neighbourhoods
from .neighbors._estimator import as_features, as_vector
from .neighbors.nadaraya_watson import (
    NadarayaWatsonClassifier,
    NadarayaWatsonRegressor,
    nominal_mu,
    nw_weights,
)

DEFAULT_KS: tuple[int, ...] = (1, 2, 3, 5, 7, 10, 15, 20, 30, 50)


def default_bandwidths() -> list[float]:
    """21 log-spaced bandwidths from 0.05 to 5, plus the thesis's 0.505."""
    return sorted({*np.round(np.geomspace(0.05, 5.0, 21), 4).tolist(), 0.505})


def _grid_inputs(
    bandwidths: Sequence[float] | None, ks: Sequence[int] | None, n_train: int
) -> tuple[list[float], list[int]]:
    bws = [float(b) for b in (default_bandwidths() if bandwidths is None else bandwidths)]
    kk = sorted({int(k) for k in (DEFAULT_KS if ks is None else ks)})
    if not bws or any(not (np.isfinite(b) and b > 0) for b in bws):
        raise ValueError(f"bandwidths must be positive finite numbers, got {bws}")
    if not kk or kk[0] < 1:
        raise ValueError(f"ks must be positive integers, got {kk}")
    if kk[-1] > n_train:
        raise ValueError(f"largest K = {kk[-1]} exceeds the {n_train} training samples")
    return bws, kk


def _estimates(
    d: np.ndarray, idx: np.ndarray, values: np.ndarray, k: int, bw: float, kernel: str,
    threshold: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """NW estimate of ``values`` from the first ``k`` neighbours; (estimates, empty mask)."""
    nb = Neighbourhoods.from_dense(d[:, :k], idx[:, :k])
    if threshold is not None:
        keep = nb.sqdist < threshold
        counts = keep.reshape(-1, k).sum(axis=1)
        indptr = np.zeros(counts.size + 1, np.int64)
        np.cumsum(counts, out=indptr[1:])
        nb = Neighbourhoods(indptr, nb.indices[keep], nb.sqdist[keep])
    w, empty = nw_weights(nb, bw, kernel)
    q = nb.query_of()
    ok = ~empty[q]
    est = np.bincount(q[ok], weights=w[ok] * values[nb.indices[ok]], minlength=nb.n_queries).astype(np.float64)
    est[empty] = np.nan
    return est, empty


def tune_nadaraya_watson(
    X_tr: npt.ArrayLike, y_tr: npt.ArrayLike, X_val: npt.ArrayLike, y_val: npt.ArrayLike,
    mu_tr: npt.ArrayLike | None = None, bandwidths: Sequence[float] | None = None,
    ks: Sequence[int] | None = None, kernel: str = "gaussian",
    mu_boundaries: tuple[float, float] = (0.4, 0.7), backend: str = "auto",
) -> dict[str, Any]:
    """Grid search of bandwidth and K for :class:`NadarayaWatsonClassifier` on validation data.

    Parameters
    ----------
    X_tr, y_tr : arrays
        Training windows ``(n, W, C)`` and surfaces.
    X_val, y_val : arrays
        Validation windows and surfaces.
    mu_tr : array, optional
        Training friction coefficients (default: nominal mu of each surface).
    bandwidths : sequence of float, optional
        Candidate sigmas (default :func:`default_bandwidths`).
    ks : sequence of int, optional
        Candidate K (default :data:`DEFAULT_KS`).
    kernel, mu_boundaries, backend
        As :class:`NadarayaWatsonClassifier`.

    Returns
    -------
    dict
        ``bandwidth``, ``n_neighbors``, ``accuracy`` (validation accuracy of
        the best pair), ``bandwidths``, ``ks``, ``accuracy_grid`` (list over K
        of lists over bandwidth) and ``table`` (one dict per pair:
        bandwidth, n_neighbors, accuracy, n_empty).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(300, 4)); y = (X[:, 0] > 0).astype(int) * 2
    >>> best = tune_nadaraya_watson(X[:200], y[:200], X[200:], y[200:], ks=[1, 5], bandwidths=[0.5, 1])
    >>> best["accuracy"] > 0.8
    True
    """
    X2, _ = as_features(X_tr, "X_tr")
    Xv, _ = as_features(X_val, "X_val")
    bws, kk = _grid_inputs(bandwidths, ks, X2.shape[0])
    clf = NadarayaWatsonClassifier(
        bandwidth=bws[0], n_neighbors=kk[-1], kernel=kernel, backend=backend,
        mu_boundaries=mu_boundaries,
    ).fit(X_tr, y_tr, mu=nominal_mu(y_tr) if mu_tr is None else mu_tr)
    yv = np.asarray(y_val).astype(np.int64)
    if yv.shape != (Xv.shape[0],):
        raise ValueError(f"y_val must have shape ({Xv.shape[0]},), got {yv.shape}")
    Q = clf._query_features(X_val, "X_val")
    d, idx = clf.backend_.kneighbors(Q, kk[-1])
    mu = clf._meta_col("mu").astype(np.float64)
    lookup = MuToSurface(*mu_boundaries)
    grid = np.zeros((len(kk), len(bws)))
    table = []
    for a, k in enumerate(kk):
        for b, bw in enumerate(bws):
            est, empty = _estimates(d, idx, mu, k, bw, kernel)
            pred = lookup(np.nan_to_num(est, nan=-1.0))
            correct = (pred == yv) & ~empty
            acc = float(correct.mean()) if yv.size else float("nan")
            grid[a, b] = acc
            table.append({"bandwidth": bw, "n_neighbors": k, "accuracy": acc, "n_empty": int(empty.sum())})
    ia, ib = np.unravel_index(int(np.argmax(grid)), grid.shape)  # first max: smallest K, then bw
    a, b = int(ia), int(ib)
    return {
        "bandwidth": bws[b], "n_neighbors": kk[a], "accuracy": float(grid[a, b]),
        "metric": "accuracy", "kernel": kernel,
        "bandwidths": bws, "ks": kk, "accuracy_grid": grid.tolist(), "table": table,
    }


def tune_nadaraya_watson_regressor(
    X_tr: npt.ArrayLike, y_tr: npt.ArrayLike, X_val: npt.ArrayLike, y_val: npt.ArrayLike,
    bandwidths: Sequence[float] | None = None, ks: Sequence[int] | None = None,
    kernel: str = "gaussian", radius_factor: float | None = None, backend: str = "auto",
) -> dict[str, Any]:
    """Grid search of bandwidth and K for :class:`NadarayaWatsonRegressor` by validation RMSE.

    ``radius_factor=f`` also limits each neighbourhood to the radius ``f * sigma``
    (Sec. 4.4 used ``f = 3``). Pairs that leave any validation query without an
    estimate are scored ``inf``.

    Returns
    -------
    dict
        ``bandwidth``, ``n_neighbors``, ``rmse``, ``radius`` (``f * sigma`` or
        None), ``bandwidths``, ``ks``, ``rmse_grid`` and ``table``.
    """
    X2, _ = as_features(X_tr, "X_tr")
    Xv, _ = as_features(X_val, "X_val")
    bws, kk = _grid_inputs(bandwidths, ks, X2.shape[0])
    if radius_factor is not None and not (np.isfinite(radius_factor) and radius_factor > 0):
        raise ValueError(f"radius_factor must be positive, got {radius_factor!r}")
    reg = NadarayaWatsonRegressor(bandwidth=bws[0], n_neighbors=kk[-1], kernel=kernel,
                                  backend=backend).fit(X_tr, y_tr)
    yv = as_vector(y_val, Xv.shape[0], "y_val")
    Q = reg._query_features(X_val, "X_val")
    d, idx = reg.backend_.kneighbors(Q, kk[-1])
    yt = reg._meta_col("y").astype(np.float64)
    grid = np.zeros((len(kk), len(bws)))
    table = []
    for a, k in enumerate(kk):
        for b, bw in enumerate(bws):
            thr = None if radius_factor is None else (radius_factor * bw) ** 2
            est, empty = _estimates(d, idx, yt, k, bw, kernel, thr)
            rmse = float(np.sqrt(np.mean((est - yv) ** 2))) if not empty.any() else float("inf")
            grid[a, b] = rmse
            table.append({"bandwidth": bw, "n_neighbors": k, "rmse": rmse, "n_empty": int(empty.sum())})
    ia, ib = np.unravel_index(int(np.argmin(grid)), grid.shape)
    a, b = int(ia), int(ib)
    return {
        "bandwidth": bws[b], "n_neighbors": kk[a], "rmse": float(grid[a, b]),
        "radius": None if radius_factor is None else radius_factor * bws[b],
        "metric": "rmse", "kernel": kernel,
        "bandwidths": bws, "ks": kk, "rmse_grid": grid.tolist(), "table": table,
    }


def plot_tuning(result: dict[str, Any], path: str | Path, force: bool = False) -> Path:
    """Heat map of the validation score over (K, bandwidth), best pair marked (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._io import atomic_path

    metric = result["metric"]
    grid = np.asarray(result[f"{metric}_grid"], dtype=float)
    bws, kk = result["bandwidths"], result["ks"]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.35 * len(bws) + 2), max(3.5, 0.35 * len(kk) + 1.5)))
    im = ax.imshow(np.where(np.isfinite(grid), grid, np.nan), aspect="auto", origin="lower",
                   cmap="viridis" if metric == "accuracy" else "viridis_r")
    ax.set_xticks(range(len(bws)), [f"{b:.3g}" for b in bws], rotation=90, fontsize=7)
    ax.set_yticks(range(len(kk)), [str(k) for k in kk], fontsize=7)
    ax.set_xlabel("bandwidth sigma")
    ax.set_ylabel("K (n_neighbors)")
    a, b = kk.index(result["n_neighbors"]), bws.index(result["bandwidth"])
    ax.plot(b, a, "r*", ms=14)
    ax.set_title(f"validation {metric}: best sigma = {result['bandwidth']:.3g}, "
                 f"K = {result['n_neighbors']} ({result[metric]:.4g})", fontsize=9)
    fig.colorbar(im, ax=ax, label=metric)
    fig.tight_layout()
    try:
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return Path(path)
