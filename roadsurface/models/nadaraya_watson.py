"""Nadaraya-Watson kernel regression (eq. 4.9) and the road-surface classifier of Sec. 5.3.

The estimate at a query ``z`` is the kernel-weighted mean of the targets of
the training points in its neighbourhood ``N(z)`` (eq. 4.9):

    m(z) = sum_{i in N(z)} K(|z - X_i| / sigma) Y_i / sum_{j in N(z)} K(|z - X_j| / sigma)

with ``|.|`` the Euclidean norm on the flattened window, ``sigma`` the
bandwidth and ``K`` a kernel of Table 4.2 (:data:`KERNELS`). The Gaussian
kernel (eq. 4.12) on the Euclidean distance equals the product of per-feature
Gaussians with the same bandwidth, i.e. ``statsmodels``' ``KernelReg`` local
constant estimator with ``bw = [sigma] * d``; kernel normalising constants
cancel in the ratio.

Neighbourhood ``N(z)``
----------------------
* ``n_neighbors=K`` (default 10): the K nearest by squared Euclidean distance
  (Algorithm 4; Sec. 5.3 uses ``sigma = 0.505, K = 10``).
* ``radius=r``: the points with squared distance ``|z - X_i|^2 < r^2``
  (Algorithm 3 with threshold ``T = r^2``). ``radius`` is a *distance*, in the
  same units as the bandwidth, so the pendulum setting of Sec. 4.4,
  "threshold 0.63 = 3 sigma" with ``sigma = 0.21``, is
  ``NadarayaWatsonRegressor(bandwidth=0.21, radius=0.63, n_neighbors=None)``:
  points farther than three bandwidths are ignored (their Gaussian weight
  would be below ``exp(-4.5) = 1.1 %`` of the weight at distance 0). Reading
  the thesis's 0.63 literally as a squared-distance threshold ``T`` instead
  is ``radius=sqrt(0.63)``.
* both: the K nearest among the points within the radius.
* neither (``n_neighbors=None, radius=None``): all training points (eq. 4.9).

A query with no point in its neighbourhood, or whose neighbours all have zero
kernel weight (compact kernels, all neighbours at ``distance >= sigma``), has
no estimate. With ``on_empty="raise"`` (default) prediction raises a
``ValueError`` naming the queries; with ``on_empty="nan"`` they get NaN.

Numerics: Gaussian weights are computed relative to the nearest neighbour,
``exp(-(d_i^2 - d_min^2) / (2 sigma^2))``, which leaves eq. 4.9 unchanged but
cannot underflow to 0/0 for far queries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from sklearn.base import ClassifierMixin, RegressorMixin

from ..data.surfaces import N_SURFACES, NOMINAL_MU, MuToSurface, Surface
from .neighbors import Neighbourhoods
from .neighbors._estimator import InstanceModel, SingleTargetModel, as_vector
from .persistence import register_model

Kernel = Callable[[np.ndarray], np.ndarray]


def _inside(u: np.ndarray) -> np.ndarray:
    return (np.abs(u) <= 1.0).astype(np.float64)


def _logistic(u: np.ndarray) -> np.ndarray:
    t = np.exp(-np.abs(u))  # 1 / (e^u + 2 + e^-u) = t / (1 + t)^2, overflow-free
    return t / (1.0 + t) ** 2


#: Kernels of Table 4.2 as functions of ``u = distance / sigma`` (``u >= 0``).
#: The logistic kernel is used with its usual unbounded support: the table's
#: printed indicator ``I(|u| <= 1)`` would violate eq. 4.3 (it integrates to
#: 0.46) and is taken as a conversion artefact.
KERNELS: dict[str, Kernel] = {
    "uniform": lambda u: 0.5 * _inside(u),
    "triangular": lambda u: (1.0 - np.abs(u)) * _inside(u),
    "epanechnikov": lambda u: 0.75 * (1.0 - u**2) * _inside(u),
    "quartic": lambda u: (15.0 / 16.0) * (1.0 - u**2) ** 2 * _inside(u),
    "triweight": lambda u: (35.0 / 32.0) * (1.0 - u**2) ** 3 * _inside(u),
    "gaussian": lambda u: np.exp(-0.5 * u**2) / math.sqrt(2.0 * math.pi),
    "cosine": lambda u: (math.pi / 4.0) * np.cos(0.5 * math.pi * u) * _inside(u),
    "logistic": _logistic,
}
KERNEL_ALIASES = {"parabolic": "epanechnikov", "biweight": "quartic"}
ON_EMPTY = ("raise", "nan")


def kernel_function(name: str) -> Kernel:
    """The kernel of Table 4.2 called ``name`` (aliases: parabolic, biweight)."""
    key = KERNEL_ALIASES.get(name, name)
    if key not in KERNELS:
        raise ValueError(
            f"unknown kernel {name!r}; expected one of {', '.join([*KERNELS, *KERNEL_ALIASES])}"
        )
    return KERNELS[key]


def nw_weights(
    nb: Neighbourhoods, bandwidth: float, kernel: str = "gaussian"
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised Nadaraya-Watson weights of every neighbour entry (eq. 4.9).

    Returns ``(weights, empty)``: weights summing to 1 per query (NaN for an
    empty query) and a boolean mask of the queries without an estimate.
    """
    q = nb.query_of()
    nq = nb.n_queries
    counts = nb.counts()
    key = KERNEL_ALIASES.get(kernel, kernel)
    if key == "gaussian":
        nonempty = counts > 0
        dmin = np.zeros(nq)
        if nonempty.any():
            dmin[nonempty] = np.minimum.reduceat(nb.sqdist, nb.indptr[:-1][nonempty])
        w = np.exp(-(nb.sqdist - dmin[q]) / (2.0 * bandwidth**2))
    else:
        w = kernel_function(key)(np.sqrt(nb.sqdist) / bandwidth)
    total = np.bincount(q, weights=w, minlength=nq)
    empty = ~(total > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = w / total[q]
    return w, empty


def _check_nw_params(model: Any) -> None:
    bw = model.bandwidth
    if isinstance(bw, bool) or not isinstance(bw, (int, float, np.floating, np.integer)) or not (
        math.isfinite(float(bw)) and float(bw) > 0
    ):
        raise ValueError(f"bandwidth must be a positive finite number, got {bw!r}")
    r = model.radius
    if r is not None and (
        isinstance(r, bool) or not isinstance(r, (int, float, np.floating, np.integer))
        or not (math.isfinite(float(r)) and float(r) > 0)
    ):
        raise ValueError(f"radius must be a positive finite distance or None, got {r!r}")
    kernel_function(model.kernel)
    if model.on_empty not in ON_EMPTY:
        raise ValueError(f"on_empty must be one of {ON_EMPTY}, got {model.on_empty!r}")
    model._check_common_params()


class _NWBase(InstanceModel):
    """Shared prediction machinery of the NW regressor and classifier."""

    def __init__(
        self,
        bandwidth: float = 0.505,
        n_neighbors: int | None = 10,
        radius: float | None = None,
        kernel: str = "gaussian",
        backend: str = "auto",
        backend_options: dict[str, Any] | None = None,
        feature_names: Sequence[str] | None = None,
        on_empty: str = "raise",
    ) -> None:
        self.bandwidth = bandwidth
        self.n_neighbors = n_neighbors
        self.radius = radius
        self.kernel = kernel
        self.backend = backend
        self.backend_options = backend_options
        self.feature_names = feature_names
        self.on_empty = on_empty

    def _check_params(self) -> None:
        _check_nw_params(self)

    @property
    def _threshold(self) -> float | None:
        return None if self.radius is None else float(self.radius) ** 2

    def _weighted(self, X: npt.ArrayLike) -> list[tuple[int, Neighbourhoods, np.ndarray, np.ndarray]]:
        """Per block: (offset, neighbourhoods, normalised weights, empty mask)."""
        Q = self._query_features(X)
        full = self.n_neighbors is None and self.radius is None
        out = []
        for s, Qb in self._blocks(Q, full):
            nb = self._neighbourhoods(Qb, self.n_neighbors, self._threshold)
            w, empty = nw_weights(nb, float(self.bandwidth), self.kernel)
            out.append((s, nb, w, empty))
        return out

    def _empty_error(self, empty_idx: np.ndarray, nq: int) -> ValueError:
        shown = ", ".join(str(int(i)) for i in empty_idx[:10]) + (" ..." if empty_idx.size > 10 else "")
        if self.radius is not None and self.n_neighbors is None:
            why = (f"no training point within radius {self.radius} (squared distance < "
                   f"{float(self.radius) ** 2:.6g})")
        else:
            why = (f"all neighbours have zero {self.kernel} kernel weight (every neighbour at "
                   f"distance >= bandwidth {self.bandwidth}) or lie outside radius {self.radius}")
        return ValueError(
            f"{empty_idx.size} of {nq} queries have no Nadaraya-Watson estimate: {why}; "
            f"queries {shown}. Widen the radius/bandwidth, use n_neighbors, or on_empty='nan'."
        )

    def _per_query(
        self, X: npt.ArrayLike,
        estimate: Callable[[Neighbourhoods, np.ndarray, np.ndarray, np.ndarray], np.ndarray],
        sample_shape: tuple[int, ...] = (),
    ) -> np.ndarray:
        """``estimate(nb, q, w, ok)`` of every block of queries, NaN where a query has no estimate.

        ``q`` is the query of each neighbour entry, ``w`` its normalised weight
        and ``ok`` the entries of queries that have an estimate; ``estimate``
        returns one value (of ``sample_shape``) per query of the block. With
        ``on_empty="raise"`` a query without an estimate raises instead.
        """
        parts: list[np.ndarray] = []
        empties: list[np.ndarray] = []
        for s, nb, w, empty in self._weighted(X):
            q = nb.query_of()
            est = estimate(nb, q, w, ~empty[q]).astype(np.float64)
            est[empty] = np.nan
            parts.append(est)
            empties.append(np.flatnonzero(empty) + s)
        out = np.concatenate(parts) if parts else np.zeros((0, *sample_shape))
        bad = np.concatenate(empties) if empties else np.zeros(0, np.int64)
        if bad.size and self.on_empty == "raise":
            raise self._empty_error(bad, len(out))
        return out

    def _aggregate(self, X: npt.ArrayLike, target: str) -> np.ndarray:
        """Eq. 4.9 of the stored ``target`` for each query."""
        vals = self._meta_col(target).astype(np.float64)
        return self._per_query(X, lambda nb, q, w, ok: np.bincount(
            q[ok], weights=w[ok] * vals[nb.indices[ok]], minlength=nb.n_queries))

    def explain(self, X: npt.ArrayLike) -> pd.DataFrame:
        """Every neighbour of every query, with its provenance, distance and weight.

        Parameters
        ----------
        X : array of shape (n, W, C) or (n, d)
            Queries.

        Returns
        -------
        pandas.DataFrame
            One row per (query, neighbour), nearest first: ``query``, ``rank``,
            ``train_index``, ``run_id``, ``time`` (s, in its run), the stored
            targets, ``distance`` (Euclidean) and ``weight`` (normalised
            kernel weight of eq. 4.9, NaN where the query has no estimate).
            Queries with an empty radius neighbourhood have no rows.
        """
        frames = [self._explain_frame(nb, w, s) for s, nb, w, _ in self._weighted(X)]
        if not frames:
            return self._explain_frame(Neighbourhoods(np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0)), np.zeros(0))
        return pd.concat(frames, ignore_index=True)


@register_model("nadaraya_watson")
class NadarayaWatsonRegressor(RegressorMixin, _NWBase, SingleTargetModel):  # type: ignore[misc]
    """Nadaraya-Watson kernel regression (eq. 4.9, Algorithms 3 and 4).

    Parameters
    ----------
    bandwidth : float, default 0.505
        Kernel bandwidth ``sigma`` (Definition 14), in feature units.
    n_neighbors : int or None, default 10
        Neighbourhood of the K nearest points (Algorithm 4); None for no limit.
    radius : float or None, default None
        Keep points with Euclidean distance ``< radius`` (Algorithm 3 with
        squared-distance threshold ``T = radius**2``); see the module docstring.
    kernel : str, default "gaussian"
        A kernel of Table 4.2: uniform, triangular, epanechnikov (parabolic),
        quartic (biweight), triweight, gaussian, cosine, logistic.
    backend : str, default "auto"
        Neighbour search: auto, heap, brute, faiss, sklearn, hnsw
        (:mod:`roadsurface.models.neighbors`).
    backend_options : dict or None
        Keyword arguments of the backend (e.g. ``{"ef": 128}`` for hnsw).
    feature_names : list of str or None
        Input channel names saved with the model (default: Table 5.1's 15).
    on_empty : {"raise", "nan"}, default "raise"
        What a query without neighbours gets.

    Attributes
    ----------
    n_train_ : int
        Stored training samples.
    feature_names_ : list of str
        Input channel names.
    backend_ : NeighborBackend
        The resolved search backend.

    Examples
    --------
    >>> X = np.linspace(0, 1, 50)[:, None]
    >>> reg = NadarayaWatsonRegressor(bandwidth=0.1, n_neighbors=None).fit(X, 2 * X[:, 0])
    >>> round(float(reg.predict([[0.5]])[0]), 3)
    1.0
    """

    _targets = ("y",)

    def predict(self, X: npt.ArrayLike) -> np.ndarray:
        """Nadaraya-Watson estimate (eq. 4.9) for each query.

        Returns
        -------
        ndarray of shape (n,)
        """
        return self._aggregate(X, "y")


@register_model("nadaraya_watson_classifier")
class NadarayaWatsonClassifier(ClassifierMixin, _NWBase):  # type: ignore[misc]
    """Road-surface classifier of Sec. 5.3: NW estimate of mu, then Table 5.8.

    The regression target is the friction coefficient ``mu``; the predicted
    ``mu`` maps to a surface with Table 5.8's lookup (``mu < 0.4`` ice,
    ``< 0.7`` wet, else dry; boundaries configurable). ``predict_proba`` is
    the share of kernel weight carried by the neighbours of each surface; it
    can disagree with :meth:`predict` (neighbours half ice and half dry give
    ``mu = 0.5``: *wet* by Table 5.8, with zero wet weight), because
    :meth:`predict` follows the thesis.

    Parameters
    ----------
    bandwidth, n_neighbors, radius, kernel, backend, backend_options, feature_names, on_empty
        As :class:`NadarayaWatsonRegressor` (defaults: Sec. 5.3's sigma = 0.505, K = 10).
    mu_boundaries : (float, float), default (0.4, 0.7)
        Ice/wet and wet/dry boundaries of Table 5.8.

    Attributes
    ----------
    classes_ : ndarray
        ``[0, 1, 2]`` (ice, wet, dry; :class:`roadsurface.data.Surface`).

    Examples
    --------
    >>> X = np.array([[0.0], [0.1], [1.0], [1.1], [2.0], [2.1]])
    >>> clf = NadarayaWatsonClassifier(bandwidth=0.2, n_neighbors=2).fit(X, [0, 0, 1, 1, 2, 2])
    >>> clf.predict([[0.05], [2.05]]).tolist()
    [0, 2]
    """

    _targets = ("surface", "mu")

    def __init__(
        self,
        bandwidth: float = 0.505,
        n_neighbors: int | None = 10,
        radius: float | None = None,
        kernel: str = "gaussian",
        backend: str = "auto",
        backend_options: dict[str, Any] | None = None,
        feature_names: Sequence[str] | None = None,
        on_empty: str = "raise",
        mu_boundaries: tuple[float, float] = (0.4, 0.7),
    ) -> None:
        super().__init__(
            bandwidth=bandwidth, n_neighbors=n_neighbors, radius=radius, kernel=kernel, backend=backend,
            backend_options=backend_options, feature_names=feature_names, on_empty=on_empty,
        )
        self.mu_boundaries = mu_boundaries

    def _check_params(self) -> None:
        _check_nw_params(self)
        self._lookup()

    def _lookup(self) -> MuToSurface:
        b = self.mu_boundaries
        if not isinstance(b, (tuple, list)) or len(b) != 2:
            raise ValueError(f"mu_boundaries must be two numbers (ice/wet, wet/dry), got {b!r}")
        return MuToSurface(float(b[0]), float(b[1]))

    @staticmethod
    def _surfaces_and_mu(y: npt.ArrayLike, mu: npt.ArrayLike | None, n: int) -> dict[str, np.ndarray]:
        """The stored targets ``surface`` and ``mu`` (default: each surface's nominal mu)."""
        ys = np.asarray(y)
        if ys.ndim != 1 or ys.shape[0] != n:
            raise ValueError(f"y must have shape ({n},), got {ys.shape}")
        if not (np.issubdtype(ys.dtype, np.integer) or (
            np.issubdtype(ys.dtype, np.floating) and np.all(np.isfinite(ys)) and np.all(ys == np.round(ys))
        )):
            raise ValueError(f"y must be integer surface labels 0 (ice), 1 (wet), 2 (dry), got dtype {ys.dtype}")
        ys = ys.astype(np.int64)
        bad = (ys < 0) | (ys >= N_SURFACES)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"y must be surface labels 0 (ice), 1 (wet), 2 (dry); row {i} is {ys[i]}")
        if mu is None:
            table = np.array([NOMINAL_MU[Surface(s)] for s in range(N_SURFACES)])
            mu_arr = table[ys]
        else:
            mu_arr = as_vector(mu, n, "mu")
        return {"surface": ys, "mu": mu_arr}

    def fit(
        self, X: npt.ArrayLike, y: npt.ArrayLike, mu: npt.ArrayLike | None = None,
        run_ids: npt.ArrayLike | None = None, times: npt.ArrayLike | None = None,
    ) -> NadarayaWatsonClassifier:
        """Store training windows with their surfaces and friction coefficients.

        Parameters
        ----------
        X : array of shape (n, W, C) or (n, d)
            Training windows.
        y : array of int, shape (n,)
            Surfaces (0 ice, 1 wet, 2 dry).
        mu : array of float, shape (n,), optional
            Friction coefficient, the regression target (Sec. 5.3). Default:
            each surface's nominal mu (0.1, 0.5, 0.9).
        run_ids, times : arrays, optional
            Provenance for :meth:`explain`.

        Returns
        -------
        self
        """
        self._fit_samples(X, lambda n: self._surfaces_and_mu(y, mu, n), run_ids, times)
        self.classes_ = np.arange(N_SURFACES, dtype=np.int64)
        return self

    def _restore(self, arrays: dict[str, np.ndarray], shape: tuple[int, ...]) -> None:
        self.classes_ = np.arange(N_SURFACES, dtype=np.int64)
        super()._restore(arrays, shape)

    def add(
        self, X: npt.ArrayLike, y: npt.ArrayLike, mu: npt.ArrayLike | None = None,
        run_ids: npt.ArrayLike | None = None, times: npt.ArrayLike | None = None,
    ) -> NadarayaWatsonClassifier:
        """Append training windows; they count at the next query (no refit).

        Returns
        -------
        self
        """
        self._add_samples(X, lambda n: self._surfaces_and_mu(y, mu, n), run_ids, times)
        return self

    def predict_mu(self, X: npt.ArrayLike) -> np.ndarray:
        """Nadaraya-Watson estimate of the friction coefficient (eq. 4.9).

        Returns
        -------
        ndarray of shape (n,)
        """
        return self._aggregate(X, "mu")

    def predict(self, X: npt.ArrayLike) -> np.ndarray:
        """Surface of each query: Table 5.8 applied to :meth:`predict_mu`.

        Returns
        -------
        ndarray of int, shape (n,)
            0 ice, 1 wet, 2 dry (-1 for a query without an estimate when
            ``on_empty="nan"``).
        """
        mu = self.predict_mu(X)
        out = self._lookup()(np.nan_to_num(mu, nan=0.0))
        out[np.isnan(mu)] = -1
        return out

    def predict_proba(self, X: npt.ArrayLike) -> np.ndarray:
        """Share of the kernel weight of each surface's neighbours.

        Returns
        -------
        ndarray of shape (n, 3)
            Columns ice, wet, dry; rows sum to 1 (NaN without an estimate).
        """
        surf = self._meta_col("surface").astype(np.int64)
        return self._per_query(X, lambda nb, q, w, ok: np.bincount(
            q[ok] * N_SURFACES + surf[nb.indices[ok]], weights=w[ok], minlength=nb.n_queries * N_SURFACES,
        ).reshape(nb.n_queries, N_SURFACES), (N_SURFACES,))
