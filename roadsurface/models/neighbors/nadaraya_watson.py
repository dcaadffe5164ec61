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
no estimate (Algorithm 3: no neighbour inside the threshold, no estimate).
With ``on_empty="raise"`` (default) prediction raises a ``ValueError`` naming
the queries; with ``on_empty="nan"`` estimates (``predict`` of the regressor,
``predict_mu``, ``predict_proba``) are NaN there, :meth:`_NWBase.has_estimate`
says which queries have one, and the classifier's ``predict`` still returns a
label of ``classes_`` (the most frequent training label) unless asked for a
marker, ``predict(X, no_estimate=-1)``.

Numerics: Gaussian weights are computed relative to the nearest neighbour,
``exp(-(d_i^2 - d_min^2) / (2 sigma^2))``, which leaves eq. 4.9 unchanged but
cannot underflow to 0/0 for far queries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from sklearn.base import ClassifierMixin, RegressorMixin

from ...data.surfaces import N_SURFACES, NOMINAL_MU, MuToSurface, Surface
from ..persistence import ModelFileError, register_model
from ._base import Neighbourhoods
from ._estimator import (
    InstanceModel,
    SingleTargetModel,
    as_features,
    as_vector,
    class_labels,
    target_array,
)

if TYPE_CHECKING:
    from ...data.window_stream import WindowSource

STREAM_CHUNK_WINDOWS = 65536
"""Windows read per chunk by :meth:`NadarayaWatsonClassifier.fit_stream` (about 39 MB of 10 x 15 float32)."""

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

    def has_estimate(self, X: npt.ArrayLike) -> np.ndarray:
        """Which queries have a Nadaraya-Watson estimate (never raises, whatever ``on_empty``).

        A query has none when its neighbourhood is empty (Algorithm 3: no
        training point inside the radius) or all its neighbours have zero
        kernel weight (compact kernels).

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        parts = [~empty for _, _, _, empty in self._weighted(X)]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)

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
        Neighbour search: auto, heap, brute, faiss, pca, ivf, sklearn, hnsw
        (:mod:`roadsurface.models.neighbors`).
    backend_options : dict or None
        Keyword arguments of the backend (e.g. ``{"ef": 128}`` for hnsw).
    feature_names : list of str or None
        Input channel names saved with the model (default: Table 5.1's 15).
    on_empty : {"raise", "nan"}, default "raise"
        What a query without an estimate gets: a ``ValueError``, or NaN
        (:meth:`has_estimate` tells which queries have one).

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


def nominal_mu(surfaces: npt.ArrayLike) -> np.ndarray:
    """Each surface's nominal friction coefficient (0.1 ice, 0.5 wet, 0.9 dry).

    ``clf.fit(X, s, mu=nominal_mu(s))`` is Sec. 5.3's classifier on labels
    without measured mu (what ``fit(X, s)`` without ``mu`` did before it
    became the kernel-weighted vote).
    """
    s = np.asarray(surfaces)
    return NadarayaWatsonClassifier._surfaces_and_mu(s, None, len(s) if s.ndim else -1)["mu"]


@register_model("nadaraya_watson_classifier")
class NadarayaWatsonClassifier(ClassifierMixin, _NWBase):  # type: ignore[misc]
    """Road-surface classifier of Sec. 5.3: NW estimate of mu, then Table 5.8.

    Two ways to fit, chosen by ``fit``'s ``mu``:

    * **with** ``mu`` (Sec. 5.3, what the evaluation does): the regression
      target is the friction coefficient ``mu``; the predicted ``mu``
      (:meth:`predict_mu`) maps to a surface with Table 5.8's lookup
      (``mu < 0.4`` ice, ``< 0.7`` wet, else dry; boundaries configurable).
      ``y`` must be surfaces 0, 1, 2 and ``classes_`` is ``[0, 1, 2]``, every
      surface the lookup can give, whichever surfaces the training set has.
      ``predict_proba`` is the share of kernel weight carried by the
      neighbours of each surface; it can disagree with :meth:`predict`
      (neighbours half ice and half dry give ``mu = 0.5``: *wet* by Table
      5.8, with zero wet weight), because :meth:`predict` follows the thesis.
    * **without** ``mu`` (any labels scikit-learn classifiers accept: ints,
      strings, bools; this is how scikit-learn's ``check_estimator`` fits):
      there is no friction coefficient to regress, so eq. 4.9 estimates each
      class's indicator instead. ``classes_`` is the sorted distinct labels,
      ``predict_proba`` the share of kernel weight of each class's
      neighbours and ``predict`` its most probable class (ties: the first in
      ``classes_``); ``predict_mu`` is unavailable and ``mu_boundaries``
      unused. For surfaces without measured mu, ``mu=nominal_mu(y)`` gives
      Sec. 5.3's estimate on the nominal values.

    A query without an estimate (``on_empty="nan"``, e.g. an empty radius
    neighbourhood; Algorithm 3) gets the most frequent training label from
    :meth:`predict` (so that predictions stay in ``classes_``), or the marker
    given as ``predict(X, no_estimate=...)``, e.g. -1 as the evaluation
    counts "no estimate"; :meth:`has_estimate` tells which queries have one.

    Parameters
    ----------
    bandwidth, n_neighbors, radius, kernel, backend, backend_options, feature_names, on_empty
        As :class:`NadarayaWatsonRegressor` (defaults: Sec. 5.3's sigma = 0.505, K = 10).
    mu_boundaries : (float, float), default (0.4, 0.7)
        Ice/wet and wet/dry boundaries of Table 5.8 (used when fitted with ``mu``).

    Attributes
    ----------
    classes_ : ndarray
        ``[0, 1, 2]`` (ice, wet, dry; :class:`roadsurface.data.Surface`) when
        fitted with ``mu``, else the sorted distinct training labels.

    Examples
    --------
    >>> X = np.array([[0.0], [0.1], [1.0], [1.1], [2.0], [2.1]])
    >>> clf = NadarayaWatsonClassifier(bandwidth=0.2, n_neighbors=2)
    >>> clf.fit(X, [0, 0, 1, 1, 2, 2], mu=[0.1, 0.12, 0.5, 0.52, 0.9, 0.88]).predict([[0.05], [2.05]]).tolist()
    [0, 2]
    >>> clf.fit(X, ["ice", "ice", "wet", "wet", "dry", "dry"]).predict([[0.05], [2.05]]).tolist()
    ['ice', 'dry']
    """

    #: stored targets with ``mu`` (Sec. 5.3); fitted without ``mu``: ``("y",)``
    _targets: tuple[str, ...] = ("surface", "mu")
    _VOTE_TARGETS: tuple[str, ...] = ("y",)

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

    @property
    def _uses_mu(self) -> bool:
        """Fitted with ``mu`` (Sec. 5.3: eq. 4.9 on mu, then Table 5.8)."""
        return "mu" in self._targets

    @staticmethod
    def _surfaces_and_mu(y: npt.ArrayLike, mu: npt.ArrayLike | None, n: int) -> dict[str, np.ndarray]:
        """The stored targets ``surface`` and ``mu`` (mu None: each surface's nominal mu)."""
        ys = target_array(y)
        if ys.ndim != 1 or ys.shape[0] != n:
            raise ValueError(f"y must have shape ({n},), got {ys.shape}")
        if not (np.issubdtype(ys.dtype, np.integer) or (
            np.issubdtype(ys.dtype, np.floating) and np.all(np.isfinite(ys)) and np.all(ys == np.round(ys))
        )):
            raise ValueError(f"with mu, y must be integer surface labels 0 (ice), 1 (wet), 2 (dry) "
                             f"(Table 5.8 maps mu to them), got dtype {ys.dtype}")
        ys = ys.astype(np.int64)
        bad = (ys < 0) | (ys >= N_SURFACES)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"with mu, y must be surface labels 0 (ice), 1 (wet), 2 (dry); row {i} is {ys[i]}")
        if mu is None:
            mu_arr = np.array([NOMINAL_MU[Surface(i)] for i in range(N_SURFACES)])[ys]
        else:
            mu_arr = as_vector(target_array(mu, "mu"), n, "mu")
        return {"surface": ys, "mu": mu_arr}

    def _update_classes(self) -> None:
        if self._uses_mu:
            self.classes_ = np.arange(N_SURFACES, dtype=np.int64)
            self._codes = self._meta_col("surface").astype(np.int64)
        else:
            self.classes_, self._codes = np.unique(self._meta_col("y"), return_inverse=True)

    @classmethod
    def _saved_targets(cls, doc: dict[str, Any], folder: Any) -> tuple[str, ...]:
        targets = tuple(doc.get("targets") or cls._targets)
        if targets not in (cls._targets, cls._VOTE_TARGETS):
            raise ModelFileError(f"{folder}: targets {list(targets)} are not those of a "
                                 f"{cls.__name__} ({list(cls._targets)} or {list(cls._VOTE_TARGETS)})")
        return targets

    def fit(
        self, X: npt.ArrayLike, y: npt.ArrayLike, mu: npt.ArrayLike | None = None,
        run_ids: npt.ArrayLike | None = None, times: npt.ArrayLike | None = None,
    ) -> NadarayaWatsonClassifier:
        """Store training windows with their labels (and friction coefficients).

        Parameters
        ----------
        X : array of shape (n, W, C) or (n, d)
            Training windows.
        y : array of shape (n,)
            With ``mu``: surfaces (0 ice, 1 wet, 2 dry). Without: any class labels.
        mu : array of float, shape (n,), optional
            Friction coefficient, the regression target of Sec. 5.3 (then
            ``predict`` is Table 5.8 of the estimate). Without it the model
            is the kernel-weighted vote over the labels ``y`` (class
            docstring); ``mu=nominal_mu(y)`` uses the nominal 0.1, 0.5, 0.9.
        run_ids, times : arrays, optional
            Provenance for :meth:`explain`.

        Returns
        -------
        self
        """
        if mu is None:
            self._targets = self._VOTE_TARGETS
            self._fit_samples(X, lambda n: {"y": class_labels(y, n)}, run_ids, times)
        else:
            self._targets = type(self)._targets
            self._fit_samples(X, lambda n: self._surfaces_and_mu(y, mu, n), run_ids, times)
        return self

    def fit_stream(
        self, source: WindowSource, use_mu: bool = True, chunk_windows: int = STREAM_CHUNK_WINDOWS,
    ) -> NadarayaWatsonClassifier:
        """Build the training matrix and index from a :class:`~roadsurface.data.window_stream.WindowSource`, chunk by chunk.

        The ``(n, W * C)`` float32 matrix is allocated once and filled with
        ``chunk_windows`` windows at a time as the run files are read (one
        run's samples and one chunk of windows resident, never the windows
        as ``(n, W, C)`` plus their pandas runs); then the neighbour-search
        backend is built on it as :meth:`fit` builds it. The model equals
        ``fit(ws.X, ws.surface, mu=ws.mu, run_ids=ws.run_ids, times=ws.times)``
        on the in-memory windows ``ws`` of the same runs (``use_mu=False``:
        ``fit(ws.X, ws.surface, ...)``, the vote over surfaces).

        Returns
        -------
        self
        """
        self._check_params()
        n, shape = len(source), (int(source.window), int(source.n_channels))
        X2 = np.empty((n, shape[0] * shape[1]), dtype=np.float32)
        surface = np.empty(n, dtype=np.int64)
        mu = np.empty(n, dtype=np.float64)
        times = np.empty(n, dtype=np.float64)
        run_parts: list[np.ndarray] = []
        pos = 0
        for chunk in source.labelled_chunks(chunk_windows):
            m = len(chunk)
            flat, _ = as_features(chunk.X)
            X2[pos : pos + m] = flat
            surface[pos : pos + m] = chunk.surface
            mu[pos : pos + m] = chunk.mu
            times[pos : pos + m] = chunk.times
            run_parts.append(chunk.run_ids)
            pos += m
            del chunk, flat
        if pos != n:
            raise RuntimeError(f"internal: the source gave {pos} windows, it has {n}")
        run_ids = np.concatenate(run_parts) if run_parts else np.zeros(0, dtype=np.str_)
        if use_mu:
            self._targets = type(self)._targets
            targets = self._surfaces_and_mu(surface, mu, n)
        else:
            self._targets = self._VOTE_TARGETS
            targets = {"y": class_labels(surface, n)}
        self._store_training(X2, shape, targets, run_ids, times)
        return self

    def predict_mu_stream(self, source: WindowSource, chunk: int = 4096) -> np.ndarray:
        """:meth:`predict_mu` of every window of ``source``, in order, ``chunk`` windows at a time."""
        parts = [self.predict_mu(X) for X, _ in source.chunks(chunk)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def predict_proba_stream(self, source: WindowSource, chunk: int = 4096) -> np.ndarray:
        """:meth:`predict_proba` of every window of ``source``, in order, ``chunk`` windows at a time."""
        parts = [self.predict_proba(X) for X, _ in source.chunks(chunk)]
        return np.concatenate(parts) if parts else np.zeros((0, len(self.classes_)))

    def add(
        self, X: npt.ArrayLike, y: npt.ArrayLike, mu: npt.ArrayLike | None = None,
        run_ids: npt.ArrayLike | None = None, times: npt.ArrayLike | None = None,
    ) -> NadarayaWatsonClassifier:
        """Append training windows; they count at the next query (no refit).

        A model fitted with ``mu`` takes surfaces (``mu`` default: their
        nominal values); one fitted without takes labels only (new labels
        join ``classes_``).

        Returns
        -------
        self
        """
        self._check_fitted()
        if self._uses_mu:
            self._add_samples(X, lambda n: self._surfaces_and_mu(y, mu, n), run_ids, times)
        else:
            if mu is not None:
                raise ValueError("this model was fitted without mu (a vote over its labels); "
                                 "add labels only, or refit with mu")
            self._add_samples(X, lambda n: {"y": class_labels(y, n)}, run_ids, times)
        self._update_classes()
        return self

    def predict_mu(self, X: npt.ArrayLike) -> np.ndarray:
        """Nadaraya-Watson estimate of the friction coefficient (eq. 4.9).

        Only for a model fitted with ``mu``.

        Returns
        -------
        ndarray of shape (n,)
        """
        self._check_fitted()
        if not self._uses_mu:
            raise ValueError("this model was fitted without mu (a vote over its labels): it has no "
                             "friction coefficient to estimate; fit with mu for Sec. 5.3's estimate")
        return self._aggregate(X, "mu")

    def _fallback_label(self) -> Any:
        """The label of a query without an estimate: the most frequent training label."""
        return self.classes_[int(np.argmax(np.bincount(self._codes, minlength=len(self.classes_))))]

    def predict(self, X: npt.ArrayLike, no_estimate: Any = None) -> np.ndarray:
        """Class of each query (fitted with ``mu``: Table 5.8 applied to :meth:`predict_mu`).

        Parameters
        ----------
        X : array of shape (n, W, C) or (n, d)
            Queries.
        no_estimate : label, optional
            What a query without an estimate gets (only with
            ``on_empty="nan"``; ``"raise"`` raises instead). None (default):
            the most frequent training label, so every prediction is in
            ``classes_``. Give a marker outside ``classes_`` to see them, e.g.
            ``-1`` (``roadsurface.evaluation.metrics.NO_ESTIMATE``: counted as
            "none").

        Returns
        -------
        ndarray of shape (n,)
            Labels of ``classes_`` (fitted with ``mu``: 0 ice, 1 wet, 2 dry).
        """
        self._check_fitted()
        if self._uses_mu:
            mu = self.predict_mu(X)
            empty = np.isnan(mu)
            out = self._lookup()(np.nan_to_num(mu, nan=0.0))
        else:
            proba = self.predict_proba(X)
            empty = np.isnan(proba).any(axis=1)
            out = self.classes_[np.argmax(np.nan_to_num(proba, nan=-1.0), axis=1)]
        if empty.any():
            if no_estimate is None:
                out[empty] = self._fallback_label()
            else:
                fill = np.asarray(no_estimate).dtype
                dtype = np.dtype(object)  # a marker of another kind (-1 among strings) stays as given
                if (fill.kind in "SU") == (out.dtype.kind in "SU"):
                    try:
                        dtype = np.result_type(out.dtype, fill)
                    except TypeError:
                        pass
                out = out.astype(dtype)
                out[empty] = no_estimate
        return out

    def predict_proba(self, X: npt.ArrayLike) -> np.ndarray:
        """Share of the kernel weight of each class's neighbours.

        Returns
        -------
        ndarray of shape (n, n_classes)
            Columns ``classes_`` (ice, wet, dry when fitted with ``mu``); rows
            sum to 1 (NaN without an estimate, ``on_empty="nan"``).
        """
        self._check_fitted()
        codes, n_cls = self._codes, len(self.classes_)
        return self._per_query(X, lambda nb, q, w, ok: np.bincount(
            q[ok] * n_cls + codes[nb.indices[ok]], weights=w[ok], minlength=nb.n_queries * n_cls,
        ).reshape(nb.n_queries, n_cls), (n_cls,))
