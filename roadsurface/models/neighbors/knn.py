"""K-nearest-neighbour classification and regression (Algorithm 2, Sec. 4.1).

1. Squared Euclidean distance from the query to every stored point.
2. The K closest points (ties in distance: the earlier training point, as the
   max-heap of Algorithm 4 does; :mod:`roadsurface.models.neighbors`).
3. Numerical labels: the mean of the K labels. Categorical labels: the most
   frequent label among the K.

Vote ties (two labels equally frequent among the K) go to the tied label
whose nearest member is closest to the query; ``predict_proba`` is the vote
share of each class.

Example of Sec. 4.1: with Table 4.1 (:data:`roadsurface.models.examples.TABLE_4_1`)
and K = 5 the query (240, 250) is Blue.

Labels are any that scikit-learn classifiers accept (ints, strings, bools;
``classes_`` holds them sorted). Because ``predict`` breaks vote ties by the
nearest member while ``predict_proba`` is the plain vote share, the two agree
except on ties (scikit-learn's ``check_classifiers_train`` assumes they always
agree; see tests/models/test_sklearn_neighbors.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from sklearn.base import ClassifierMixin, RegressorMixin

from ..persistence import register_model
from ._base import Neighbourhoods
from ._estimator import SingleTargetModel, class_labels


class _KNNBase(SingleTargetModel):
    n_neighbors: int

    def __init__(
        self,
        n_neighbors: int = 5,
        backend: str = "auto",
        backend_options: dict[str, Any] | None = None,
        feature_names: Sequence[str] | None = None,
    ) -> None:
        self.n_neighbors = n_neighbors
        self.backend = backend
        self.backend_options = backend_options
        self.feature_names = feature_names

    def _check_params(self) -> None:
        if self.n_neighbors is None:
            raise ValueError("n_neighbors must be a positive integer (Algorithm 2 needs K)")
        self._check_common_params()

    def _knn(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(sqdist, indices)`` of the K nearest, ``(n, K)``, sorted."""
        Q = self._query_features(X)
        ds, ids = [], []
        for _, Qb in self._blocks(Q, full=False):
            d, i = self.backend_.kneighbors(Qb, int(self.n_neighbors))
            ds.append(d)
            ids.append(i)
        k = int(self.n_neighbors)
        if not ds:
            return np.zeros((0, k)), np.zeros((0, k), np.int64)
        return np.concatenate(ds), np.concatenate(ids)

    def explain(self, X: npt.ArrayLike) -> pd.DataFrame:
        """The K neighbours of every query with provenance, distance and weight ``1/K``.

        Returns
        -------
        pandas.DataFrame
            Columns ``query, rank, train_index, run_id, time, y, distance, weight``.
        """
        d, i = self._knn(X)
        nb = Neighbourhoods.from_dense(d, i)
        return self._explain_frame(nb, np.full(nb.indices.size, 1.0 / int(self.n_neighbors)))


@register_model("knn_classifier")
class KNNClassifier(ClassifierMixin, _KNNBase):  # type: ignore[misc]
    """K-NN classifier (Algorithm 2, categorical labels).

    Parameters
    ----------
    n_neighbors : int, default 5
        K.
    backend : str, default "auto"
        Neighbour search backend (:mod:`roadsurface.models.neighbors`).
    backend_options : dict or None
        Backend keyword arguments.
    feature_names : list of str or None
        Input channel names saved with the model.

    Attributes
    ----------
    classes_ : ndarray
        Sorted distinct labels (any type NumPy sorts: ints or strings).

    Examples
    --------
    >>> from roadsurface.models.examples import TABLE_4_1
    >>> X, labels = TABLE_4_1
    >>> KNNClassifier(n_neighbors=5).fit(X, labels).predict([[240, 250]]).tolist()
    ['Blue']
    """

    def _targets_of(self, y: npt.ArrayLike, n: int) -> dict[str, np.ndarray]:
        return {"y": class_labels(y, n)}

    def _update_classes(self) -> None:
        self.classes_, self._codes = np.unique(self._meta_col("y"), return_inverse=True)

    def _append(
        self, X: npt.ArrayLike, targets: dict[str, np.ndarray],
        run_ids: npt.ArrayLike | None, times: npt.ArrayLike | None,
    ) -> None:
        super()._append(X, targets, run_ids, times)
        self._update_classes()

    def _votes(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        d, idx = self._knn(X)
        nq, k = idx.shape
        codes = self._codes[idx]
        n_cls = len(self.classes_)
        counts = np.zeros((nq, n_cls))
        first = np.full((nq, n_cls), k, dtype=np.int64)
        rows = np.repeat(np.arange(nq), k)
        np.add.at(counts, (rows, codes.ravel()), 1.0)
        ranks = np.tile(np.arange(k), nq)
        np.minimum.at(first, (rows, codes.ravel()), ranks)
        return counts, first

    def predict_proba(self, X: npt.ArrayLike) -> np.ndarray:
        """Vote share of each class among the K neighbours, ``(n, n_classes)``."""
        counts, _ = self._votes(X)
        return counts / float(self.n_neighbors)

    def predict(self, X: npt.ArrayLike) -> np.ndarray:
        """Most frequent label among the K nearest (ties: the class with the nearest member)."""
        counts, first = self._votes(X)
        k = int(self.n_neighbors)
        key = counts * (k + 1) + (k - first)  # more votes first, then nearer first member
        return self.classes_[np.argmax(key, axis=1)]


@register_model("knn_regressor")
class KNNRegressor(RegressorMixin, _KNNBase):  # type: ignore[misc]
    """K-NN regressor (Algorithm 2, numerical labels: the mean of the K labels).

    Parameters
    ----------
    n_neighbors : int, default 5
        K.
    backend, backend_options, feature_names
        As :class:`KNNClassifier`.

    Examples
    --------
    >>> X = np.arange(10.0)[:, None]
    >>> KNNRegressor(n_neighbors=3).fit(X, X[:, 0] ** 2).predict([[4.0]]).tolist()
    [16.666666666666668]
    """

    def predict(self, X: npt.ArrayLike) -> np.ndarray:
        """Mean label of the K nearest points, ``(n,)``."""
        _, idx = self._knn(X)
        return self._meta_col("y").astype(np.float64)[idx].mean(axis=1)
