"""The part every instance-based estimator shares: stored training data and its metadata.

An instance-based model (Chapter 4) has no training phase: :meth:`fit` checks
and stores the windows, their targets and where each came from (run id and
time in the run, for :meth:`explain`), and builds the neighbour-search
backend. :meth:`add` appends data that counts at the very next query.

Inputs
------
``X`` is either windows ``(n, W, C)`` - flattened to ``W * C`` features in
row-major order, time step outer and channel inner, as
:mod:`roadsurface.data.windows` lays them out - or plain features ``(n, d)``.
Training points keep their float32/float64 dtype (other numeric types become
float64); distances are always computed in float64.

Feature names
-------------
Saved models record the names of their input channels (``model.json``
``"channels"``). ``feature_names=None`` means the 15 channels of Table 5.1
(:data:`roadsurface.data.CHANNEL_NAMES`) when the channel axis has 15 entries
(``C == 15``, or ``d`` a multiple of 15 for flat input), and ``f0, f1, ...``
otherwise. Give ``feature_names`` for any other inputs (the pendulum's three
channels, say): one name per channel ``C`` for windows, and for flat input one
per feature or one per channel of a flattened window (``d`` a multiple of the
count).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.sparse import issparse
from sklearn.base import BaseEstimator
from sklearn.exceptions import DataConversionWarning, NotFittedError
from sklearn.utils.multiclass import check_classification_targets

from ...data.channels import CHANNEL_NAMES
from ..persistence import ModelFileError, check_channels, load_npz, save_model, save_npz
from . import NeighborBackend, Neighbourhoods, TrainingStore, build_backend, check_backend_name

TRAIN_FILE = "train.npz"


def default_feature_names(input_shape: Sequence[int]) -> list[str]:
    """Channel names used when ``feature_names`` is None (see module docstring)."""
    n_ch = int(input_shape[-1])
    if (len(input_shape) == 2 and n_ch == len(CHANNEL_NAMES)) or (
        len(input_shape) == 1 and n_ch % len(CHANNEL_NAMES) == 0
    ):
        return list(CHANNEL_NAMES)
    return [f"f{i}" for i in range(n_ch)]


def as_features(X: npt.ArrayLike, what: str = "X") -> tuple[np.ndarray, tuple[int, ...]]:
    """Check windows/features and flatten them to ``(n, d)``.

    Returns the 2-D array (float32 kept, anything else float64) and the shape
    of one sample (``(W, C)`` or ``(d,)``). Raises ``ValueError`` naming the
    first non-finite value. As scikit-learn's ``check_array``: sparse input is
    refused (``TypeError``), as are complex numbers; an object array is
    converted to float64 when every entry is a number (``TypeError`` or
    ``ValueError`` from NumPy otherwise).
    """
    if issparse(X):
        raise TypeError(f"{what} is a sparse matrix: sparse input is not supported; "
                        "pass a dense array (X.toarray())")
    arr = np.asarray(X)
    if np.iscomplexobj(arr):
        raise ValueError(f"Complex data not supported: {what} has dtype {arr.dtype}")
    if arr.dtype == object:
        arr = arr.astype(np.float64)  # TypeError/ValueError naming a non-number entry
    if not (
        np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
        or arr.dtype == bool
    ):
        raise ValueError(f"{what} must be numeric, got dtype {arr.dtype}")
    if arr.ndim not in (2, 3):
        hint = (" Reshape your data: array.reshape(-1, 1) for a single feature or "
                "array.reshape(1, -1) for a single sample.") if arr.ndim < 2 else ""
        raise ValueError(
            f"{what} must be windows (n, W, C) or features (n, d), got shape {arr.shape}.{hint}"
        )
    if arr.dtype != np.float32:
        arr = arr.astype(np.float64)
    if arr.shape[1:] and min(arr.shape[1:]) == 0:
        raise ValueError(f"{what} has an empty feature axis: 0 feature(s) (shape={arr.shape}) "
                         "while a minimum of 1 is required.")
    bad = ~np.isfinite(arr)
    if bad.any():
        pos = tuple(int(i) for i in np.argwhere(bad)[0])
        where = (
            f"window {pos[0]}, step {pos[1]}, channel {pos[2]}" if arr.ndim == 3
            else f"row {pos[0]}, feature {pos[1]}"
        )
        raise ValueError(
            f"{what} contains {int(bad.sum())} non-finite value(s) (NaN or inf); "
            f"first at {where}: {arr[pos]}"
        )
    shape = tuple(int(s) for s in arr.shape[1:])
    return np.ascontiguousarray(arr.reshape(arr.shape[0], int(np.prod(shape)))), shape


def as_vector(
    v: npt.ArrayLike | None, n: int, what: str, dtype: Any = np.float64, allow_nan: bool = False
) -> np.ndarray:
    """A length-``n`` 1-D array (finite if numeric; NaN allowed with ``allow_nan``)."""
    arr = np.asarray(v)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ValueError(f"{what} must have shape ({n},), got {arr.shape}")
    if dtype is not None:
        try:
            arr = arr.astype(dtype)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be convertible to {np.dtype(dtype)}") from None
        bad = ~np.isfinite(arr) if np.issubdtype(arr.dtype, np.floating) else None
        if bad is not None and allow_nan:
            bad &= ~np.isnan(arr)
        if bad is not None and bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{what} contains a non-finite value at row {i}: {arr[i]}")
    return arr


def target_array(y: npt.ArrayLike | None, what: str = "y") -> np.ndarray:
    """``y`` as an array; a column vector ``(n, 1)`` is raveled with scikit-learn's warning."""
    if y is None:
        raise ValueError(f"this estimator requires y to be passed, but the target {what} is None")
    arr = np.asarray(y)
    if arr.ndim == 2 and arr.shape[1] == 1:
        warnings.warn(
            "A column-vector y was passed when a 1d array was expected. Please change the "
            "shape of y to (n_samples, ), for example using ravel().",
            DataConversionWarning, stacklevel=3,
        )
        arr = arr.ravel()
    return arr


def class_labels(y: npt.ArrayLike | None, n: int, what: str = "y") -> np.ndarray:
    """Class labels of ``n`` samples: any labels scikit-learn classifiers accept.

    Continuous targets are refused (``Unknown label type: continuous``, from
    scikit-learn's ``check_classification_targets``). Object arrays become a
    plain NumPy dtype (saved models hold no object arrays): their own type
    when all entries share one (ints, strings), else strings.
    """
    arr = target_array(y, what)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ValueError(f"{what} must have shape ({n},), got {arr.shape}")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise ValueError(f"{what} contains a non-finite label")
    check_classification_targets(arr)
    if arr.dtype == object:
        plain = np.asarray(arr.tolist())
        arr = plain if plain.dtype != object and plain.ndim == 1 else arr.astype(str)
    return arr


class InstanceModel(BaseEstimator):  # type: ignore[misc]
    """Base class: stored windows + metadata + a neighbour-search backend.

    Subclasses define ``_targets`` (names of the per-sample target arrays),
    ``_neighbourhoods`` parameters (``n_neighbors``, ``radius``) and the
    prediction rule.
    """

    _targets: tuple[str, ...] = ("y",)
    _target_dtypes: dict[str, Any] = {"y": np.float64}

    # Set by subclasses' __init__ (scikit-learn: stored unchanged).
    n_neighbors: int | None
    backend: str
    backend_options: dict[str, Any] | None
    feature_names: Sequence[str] | None
    #: ``backend_.auto_choice`` read from a saved model, used by the next build
    _saved_backend_choice: Any = None

    # ------------------------------------------------------------------ fit
    def _check_common_params(self) -> None:
        k = self.n_neighbors
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1):
            raise ValueError(f"n_neighbors must be a positive integer or None, got {k!r}")
        check_backend_name(self.backend)
        if self.backend_options is not None and not isinstance(self.backend_options, dict):
            raise ValueError(f"backend_options must be a dict or None, got {self.backend_options!r}")

    def _resolve_feature_names(self, shape: tuple[int, ...]) -> list[str]:
        if self.feature_names is None:
            return default_feature_names(shape)
        names = [str(s) for s in self.feature_names]
        n_ch = shape[-1]
        ok = len(names) == n_ch if len(shape) == 2 else (len(names) > 0 and n_ch % len(names) == 0)
        if not ok:
            raise ValueError(
                f"feature_names has {len(names)} names but the inputs have shape {shape} "
                f"({'channels' if len(shape) == 2 else 'features'}: {n_ch})"
            )
        return names

    def _store_training(
        self, X2: np.ndarray, shape: tuple[int, ...], targets: dict[str, np.ndarray],
        run_ids: npt.ArrayLike | None, times: npt.ArrayLike | None,
    ) -> None:
        n = X2.shape[0]
        if n < 1:
            raise ValueError("X has no training samples")
        if self.n_neighbors is not None and self.n_neighbors > n:
            raise ValueError(f"n_neighbors={self.n_neighbors} is larger than the {n} training samples "
                             f"(n_samples={n})")
        self.feature_names_ = self._resolve_feature_names(shape)
        self.input_shape_ = shape
        self.n_features_in_ = int(X2.shape[1])
        self._store = TrainingStore(X2)
        self._meta = {k: TrainingStore(np.asarray(v)[:, None]) for k, v in targets.items()}
        self._meta["run_id"] = TrainingStore(self._run_ids(run_ids, n)[:, None])
        self._meta["time"] = TrainingStore(self._times(times, n)[:, None])
        # "auto" checks on the data that the ivf index prunes (neighbors.build_backend);
        # a loaded model reuses the choice saved with it instead of measuring again.
        saved, self._saved_backend_choice = getattr(self, "_saved_backend_choice", None), None
        self.backend_ = build_backend(self.backend, self._store, n_neighbors=self.n_neighbors,
                                      choice=saved, **(self.backend_options or {}))
        self._update_classes()

    def _update_classes(self) -> None:
        """Derive ``classes_`` from the stored targets (classifiers; called after every store or append)."""

    @staticmethod
    def _run_ids(run_ids: npt.ArrayLike | None, n: int) -> np.ndarray:
        if run_ids is None:
            return np.full(n, "", dtype="<U1")
        arr = np.asarray(run_ids)
        if arr.ndim == 0:
            arr = np.full(n, str(arr))
        return as_vector(arr, n, "run_ids", dtype=str)

    @staticmethod
    def _times(times: npt.ArrayLike | None, n: int) -> np.ndarray:
        if times is None:
            return np.full(n, np.nan)
        return as_vector(times, n, "times", allow_nan=True)

    def _check_fitted(self) -> None:
        if not hasattr(self, "_store"):
            raise NotFittedError(f"{type(self).__name__} is not fitted; call fit() first")

    def _query_features(self, X: npt.ArrayLike, what: str = "X") -> np.ndarray:
        self._check_fitted()
        X2, shape = as_features(X, what)
        if shape != self.input_shape_ and (X2.shape[1] != self.n_features_in_ or len(shape) == len(self.input_shape_)):
            raise ValueError(
                f"{what} has {X2.shape[1]} features, but {type(self).__name__} is expecting "
                f"{self.n_features_in_} features as input: {what} has samples of shape {shape} but "
                f"the model was fitted on {self.input_shape_}"
            )
        return X2

    # ------------------------------------------------------------ training data
    @property
    def n_train_(self) -> int:
        """Number of stored training samples (grows with :meth:`add`)."""
        self._check_fitted()
        return self._store.n

    @property
    def X_train_(self) -> np.ndarray:
        """The stored training samples, ``(n, d)`` (a view; do not modify)."""
        self._check_fitted()
        return self._store.data

    def _meta_col(self, name: str) -> np.ndarray:
        self._check_fitted()
        return self._meta[name].data[:, 0]

    @property
    def run_ids_(self) -> np.ndarray:
        """Run id of every stored sample."""
        self._check_fitted()
        return self._meta_col("run_id")

    @property
    def times_(self) -> np.ndarray:
        """Time in its run of every stored sample (s)."""
        self._check_fitted()
        return self._meta_col("time")

    def _fit_samples(
        self, X: npt.ArrayLike, targets_of: Callable[[int], dict[str, np.ndarray]],
        run_ids: npt.ArrayLike | None, times: npt.ArrayLike | None,
    ) -> None:
        """Check the parameters and ``X``, then store ``X`` with ``targets_of(n_samples)``."""
        self._check_params()
        X2, shape = as_features(X)
        self._store_training(X2, shape, targets_of(X2.shape[0]), run_ids, times)

    def _add_samples(
        self, X: npt.ArrayLike, targets_of: Callable[[int], dict[str, np.ndarray]],
        run_ids: npt.ArrayLike | None, times: npt.ArrayLike | None,
    ) -> None:
        """Check ``X`` and append it with ``targets_of(n_samples)`` (see :meth:`_append`)."""
        X2, _ = as_features(X, "X (added)")
        self._append(X, targets_of(X2.shape[0]), run_ids, times)

    def _append(
        self, X: npt.ArrayLike, targets: dict[str, np.ndarray],
        run_ids: npt.ArrayLike | None, times: npt.ArrayLike | None,
    ) -> None:
        X2 = self._query_features(X, "X (added)")
        m = X2.shape[0]
        if m == 0:
            return
        X2 = X2.astype(self._store.dtype, copy=False)
        ids = self._run_ids(run_ids, m)
        old = self._meta["run_id"].data
        if ids.dtype.itemsize > old.dtype.itemsize:  # widen the fixed-width string store
            self._meta["run_id"] = TrainingStore(old.astype(ids.dtype))
        start, stop = self._store.append(X2)
        for k, v in targets.items():
            v = np.asarray(v)
            old = self._meta[k].data
            if v.dtype.kind == "U" and old.dtype.kind == "U" and v.dtype.itemsize > old.dtype.itemsize:
                self._meta[k] = TrainingStore(old.astype(v.dtype))  # widen fixed-width string labels
            self._meta[k].append(v[:, None])
        self._meta["run_id"].append(ids[:, None])
        self._meta["time"].append(self._times(times, m)[:, None])
        self.backend_.on_add(start, stop)

    # -------------------------------------------------------- neighbourhoods
    def _block_size(self, full: bool) -> int:
        if full:
            return max(1, (1 << 24) // max(self._store.n, 1))
        return 1024

    def _neighbourhoods(self, Q: np.ndarray, n_neighbors: int | None, threshold: float | None) -> Neighbourhoods:
        """The neighbourhood of each query (K nearest, threshold, both, or all)."""
        backend: NeighborBackend = self.backend_
        n = self._store.n
        if n_neighbors is not None:
            d, idx = backend.kneighbors(Q, min(n_neighbors, n))
            nb = Neighbourhoods.from_dense(d, idx)
            if threshold is not None:
                keep = nb.sqdist < threshold
                counts = keep.reshape(d.shape).sum(axis=1, dtype=np.int64)
                indptr = np.zeros(len(Q) + 1, np.int64)
                np.cumsum(counts, out=indptr[1:])
                nb = Neighbourhoods(indptr, nb.indices[keep], nb.sqdist[keep])
            return nb
        if threshold is not None:
            return backend.radius_neighbors(Q, threshold)
        d = backend.all_sqdist(Q)
        return Neighbourhoods.from_dense(d, np.broadcast_to(np.arange(n, dtype=np.int64), d.shape))

    def _blocks(self, Q: np.ndarray, full: bool) -> list[tuple[int, np.ndarray]]:
        b = self._block_size(full)
        return [(s, Q[s : s + b]) for s in range(0, len(Q), b)]

    # --------------------------------------------------------------- explain
    def _explain_frame(
        self, nb: Neighbourhoods, weights: np.ndarray, query_offset: int = 0
    ) -> pd.DataFrame:
        q = nb.query_of()
        rank = np.arange(nb.indices.size) - nb.indptr[q]
        idx = nb.indices
        cols: dict[str, Any] = {
            "query": q + query_offset,
            "rank": rank,
            "train_index": idx,
            "run_id": self._meta_col("run_id")[idx],
            "time": self._meta_col("time")[idx],
        }
        for name in self._targets:
            cols[name] = self._meta_col(name)[idx]
        cols["distance"] = np.sqrt(nb.sqdist)
        cols["weight"] = weights
        return pd.DataFrame(cols)

    # ----------------------------------------------------------- persistence
    def _config(self) -> dict[str, Any]:
        cfg: dict[str, Any] = {}
        for k, v in self.get_params(deep=False).items():
            if isinstance(v, tuple):
                v = list(v)
            if k == "feature_names" and v is not None:
                v = [str(s) for s in v]
            cfg[k] = v
        return cfg

    def _model_doc(self) -> dict[str, Any]:
        self._check_fitted()
        return {
            "channels": list(self.feature_names_),
            "config": self._config(),
            "input_shape": list(self.input_shape_),
            "n_train": int(self._store.n),
            "dtype": str(self._store.dtype),
            "targets": list(self._targets),
            "arrays": TRAIN_FILE,
            **({"backend_choice": dict(self.backend_.auto_choice)} if self.backend_.auto_choice else {}),
        }

    def _save_arrays(self, folder: Path) -> None:
        arrays = {
            "X": self._store.data,
            "run_ids": self._meta_col("run_id"),
            "times": self._meta_col("time"),
        }
        for name in self._targets:
            arrays[name] = self._meta_col(name)
        save_npz(Path(folder) / TRAIN_FILE, **arrays)

    def save(self, folder: str | Path, force: bool = False) -> int:
        """Save the model (configuration + training data, no pickle); return its size in bytes.

        Parameters
        ----------
        folder : str or Path
            Destination folder (``model.json`` + ``train.npz``).
        force : bool
            Replace an existing folder.

        Returns
        -------
        int
            Storage size of the saved model in bytes.
        """
        self._check_fitted()
        return save_model(self, folder, force=force)

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> InstanceModel:
        cfg = dict(doc["config"])
        shape = tuple(int(s) for s in doc["input_shape"])
        expected = cfg.get("feature_names") or default_feature_names(shape)
        check_channels(doc, list(expected), folder)
        model = cls(**cfg)
        model._check_params()
        # what backend="auto" chose at fit (absent in older files: measured again, same data)
        model._saved_backend_choice = doc.get("backend_choice")
        targets = cls._saved_targets(doc, folder)
        model._targets = targets
        arrays = load_npz(Path(folder) / doc.get("arrays", TRAIN_FILE))
        missing = [k for k in ("X", "run_ids", "times", *targets) if k not in arrays]
        if missing:
            raise ModelFileError(f"{folder}/{TRAIN_FILE}: missing arrays {missing}")
        X = arrays["X"]
        n = int(doc["n_train"])
        if X.ndim != 2 or X.shape[0] != n or X.shape[1] != int(np.prod(shape)):
            raise ModelFileError(
                f"{folder}/{TRAIN_FILE}: X has shape {X.shape}, model.json says {n} samples of {shape}"
            )
        for k in (*targets, "run_ids", "times"):
            if arrays[k].shape != (n,):
                raise ModelFileError(f"{folder}/{TRAIN_FILE}: {k} has shape {arrays[k].shape}, expected ({n},)")
        model._restore(arrays, shape)
        return model

    @classmethod
    def _saved_targets(cls, doc: dict[str, Any], folder: Path) -> tuple[str, ...]:
        """The target arrays a saved model holds (the class's ``_targets``; see the NW classifier)."""
        return tuple(cls._targets)

    def _restore(self, arrays: dict[str, np.ndarray], shape: tuple[int, ...]) -> None:
        targets = {k: arrays[k] for k in self._targets}
        self._store_training(arrays["X"], shape, targets, arrays["run_ids"], arrays["times"])

    def _check_params(self) -> None:
        self._check_common_params()


class SingleTargetModel(InstanceModel):
    """An instance model fitted on samples ``X`` and one label array ``y``.

    Subclasses check and convert the labels in :meth:`_targets_of` (default:
    finite numbers, stored as target ``"y"``).
    """

    def _targets_of(self, y: npt.ArrayLike, n: int) -> dict[str, np.ndarray]:
        """The stored target arrays for labels ``y`` of ``n`` samples."""
        return {"y": as_vector(target_array(y), n, "y")}

    def fit(
        self, X: npt.ArrayLike, y: npt.ArrayLike,
        run_ids: npt.ArrayLike | None = None, times: npt.ArrayLike | None = None,
    ) -> Self:
        """Store the training data and its labels (there is no training phase, Chapter 4).

        Parameters
        ----------
        X : array of shape (n, W, C) or (n, d)
            Training windows or features.
        y : array of shape (n,)
            Labels: numerical targets (regressors) or classes (classifiers).
        run_ids : array of str, optional
            Run of each sample (for :meth:`explain`).
        times : array of float, optional
            Time of each sample in its run, s.

        Returns
        -------
        self
        """
        self._fit_samples(X, lambda n: self._targets_of(y, n), run_ids, times)
        return self

    def add(
        self, X: npt.ArrayLike, y: npt.ArrayLike,
        run_ids: npt.ArrayLike | None = None, times: npt.ArrayLike | None = None,
    ) -> Self:
        """Append labelled training data; it counts at the next query (no refit).

        Returns
        -------
        self
        """
        self._add_samples(X, lambda n: self._targets_of(y, n), run_ids, times)
        return self
