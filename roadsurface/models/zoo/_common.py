"""What the zoo's classifiers share: input layouts, labels, mu, linear heads and saving.

Inputs
------
Every model reads ``X`` in one of three layouts (the issue-14 contract):

* windows ``(n, W, 15)``, channels in :data:`~roadsurface.data.channels.CHANNEL_NAMES`
  order, normalised by the model's ``normaliser`` (raw thesis units when it is
  None); any other channel count is refused, naming the model and the count;
* flattened windows ``(n, W * 15)`` (row-major: time step outer, channel
  inner, as :mod:`roadsurface.data.windows` lays them out), read as
  ``(n, W, 15)``;
* any other 2-D ``(n, d)`` (``d`` not a multiple of 15, e.g. what
  scikit-learn's ``check_estimator`` passes): *generic columns*, used as the
  model's features as they are. There are no channels to derive anything
  from, so only ``features="raw"`` is accepted there, and models that need a
  named channel (:class:`~.baselines.SpeedOnlyClassifier`) refuse it.

``n_features_in_`` is the width of the last axis seen in ``fit`` (15 for
windows, ``W * 15`` or ``d`` for 2-D input, as scikit-learn expects); a model
fitted on windows of ``W`` steps takes windows of ``W`` steps in either of the
two window layouts.

Labels are any that scikit-learn classifiers accept (encoded with
:class:`~sklearn.preprocessing.LabelEncoder`, ``classes_`` sorted); ``mu`` is an
optional fit keyword, the per-window friction coefficient.

Saving
------
:class:`ZooClassifier` implements the hooks of :mod:`roadsurface.models.persistence`:
``model.json`` holds the config, the classes, the input layout, the fitted
:class:`~roadsurface.models.features.FeaturePipeline` (its ``to_dict``) and
whether the model was fitted with ``mu``; ``normaliser.json`` holds the
normaliser; each model adds its own arrays (``.npz`` read with
``allow_pickle=False``, safetensors, LightGBM text models).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import numpy.typing as npt
from scipy.special import expit, softmax
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import NotFittedError
from sklearn.preprocessing import LabelEncoder
from sklearn.utils import check_array
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import column_or_1d

from ...data.channels import CHANNEL_NAMES
from ..features import FeaturePipeline, check_feature_set, raw_windows
from ..persistence import (
    MODEL_FILE,
    ModelFileError,
    check_channels,
    labels_from_json,
    labels_to_json,
    save_model,
)

__all__ = [
    "N_CHANNELS",
    "NORMALISER_FILE",
    "ZOO_FORMAT",
    "ZooClassifier",
    "as_input",
    "check_int_tuple",
    "check_mu",
    "check_positive",
    "codes_of",
    "encode_labels",
    "fit_logistic",
    "fit_ridge",
    "linear_proba",
    "plain",
    "standardiser",
    "two_columns",
]

N_CHANNELS = len(CHANNEL_NAMES)
NORMALISER_FILE = "normaliser.json"
ZOO_FORMAT = 1
"""Version of the zoo's saved layout (``model.json['zoo_format']``)."""


# ---------------------------------------------------------------- inputs
def as_input(X: Any, model: str, what: str = "X") -> tuple[npt.NDArray[np.float64], int]:
    """Checked float64 input, windows ``(n, W, 15)`` or generic columns ``(n, d)``, and the input's width.

    A 2-D array whose width is a multiple of 15 is reshaped to windows
    ``(n, W, 15)``; any other 2-D array is returned as generic columns. The
    width is the size of the last axis of ``X`` as given (``n_features_in_``).

    Parameters
    ----------
    X : array_like
        Windows ``(n, W, 15)``, flattened windows ``(n, W * 15)`` or columns ``(n, d)``.
    model : str
        The model's name, for error messages.
    what : str
        The input's name, for error messages.

    Raises
    ------
    ValueError
        Windows whose channel count is not 15, another number of dimensions,
        no samples, a non-finite value (scikit-learn's wording).
    TypeError
        Sparse input.

    Examples
    --------
    >>> arr, width = as_input(np.zeros((4, 30)), "M")
    >>> arr.shape, width
    ((4, 2, 15), 30)
    >>> as_input(np.zeros((4, 3)), "M")[0].shape
    (4, 3)
    """
    arr = check_array(X, dtype=np.float64, allow_nd=True, input_name=what)
    if arr.ndim == 3:
        if arr.shape[2] != N_CHANNELS:
            raise ValueError(
                f"{model}: {what} windows have {arr.shape[2]} channels (shape {arr.shape}); expected the "
                f"{N_CHANNELS} channels of Table 5.1 ({', '.join(CHANNEL_NAMES)})"
            )
        if arr.shape[1] == 0:
            raise ValueError(f"{model}: {what} has windows of length 0 (shape {arr.shape})")
        return arr, N_CHANNELS
    if arr.ndim != 2:
        raise ValueError(f"{model}: {what} must be windows (n, W, 15) or a 2-D array, got shape {arr.shape}")
    width = int(arr.shape[1])
    if width % N_CHANNELS == 0:
        return arr.reshape(len(arr), width // N_CHANNELS, N_CHANNELS), width
    return arr, width


def encode_labels(y: Any, n: int, model: str, min_classes: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``(codes, classes)`` of class labels ``y`` of ``n`` samples (:class:`~sklearn.preprocessing.LabelEncoder`).

    Raises ``ValueError`` for ``y=None``, a wrong length, continuous targets
    (``"Unknown label type"``) and fewer than ``min_classes`` classes; a
    column vector warns (``DataConversionWarning``) and is flattened.

    Examples
    --------
    >>> codes, classes = encode_labels(["wet", "ice", "wet"], 3, "M")
    >>> codes.tolist(), classes.tolist()
    ([1, 0, 1], ['ice', 'wet'])
    """
    if y is None:
        raise ValueError(f"{model} requires y to be passed, but the target y is None")
    arr = np.asarray(y)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = column_or_1d(arr, warn=True)
    if arr.ndim != 1 or len(arr) != n:
        raise ValueError(f"{model}: y must have shape ({n},) to match X, got {arr.shape}")
    check_classification_targets(arr)
    enc = LabelEncoder().fit(arr)
    classes = enc.classes_
    if len(classes) < min_classes:
        raise ValueError(
            f"{model} needs samples of at least {min_classes} classes in the data, but the data "
            f"contains only one class: {plain(classes[0])!r}"
        )
    return enc.transform(arr).astype(np.int64), classes


def plain(value: Any) -> Any:
    """A NumPy scalar as the Python value (for messages: ``7``, not ``np.int64(7)``)."""
    return value.item() if isinstance(value, np.generic) else value


def codes_of(y: Any, classes: np.ndarray, n: int, model: str, what: str = "y") -> np.ndarray:
    """Indices into ``classes`` of labels ``y`` (validation labels); ``ValueError`` for an unseen label."""
    arr = np.asarray(y)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = column_or_1d(arr, warn=True)
    if arr.ndim != 1 or len(arr) != n:
        raise ValueError(f"{model}: {what} must have shape ({n},), got {arr.shape}")
    bad = ~np.isin(arr, classes)
    if bad.any():
        raise ValueError(f"{model}: {what} has label {plain(arr[bad][0])!r}, not one of the training classes "
                         f"{classes.tolist()}")
    return np.searchsorted(classes, arr).astype(np.int64)


def check_mu(mu: Any, n: int, model: str, what: str = "mu") -> np.ndarray | None:
    """``mu`` as finite float64 ``(n,)`` (None stays None); ``ValueError`` naming the first bad value."""
    if mu is None:
        return None
    arr = np.asarray(mu, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{model}: {what} must have shape ({n},) to match X, got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{model}: {what}[{i}] is {arr[i]}; every window needs a finite friction coefficient")
    return arr




# ---------------------------------------------------------------- linear heads
def standardiser(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column means and standard deviations of ``F`` (1 where a column is constant)."""
    mean = F.mean(axis=0)
    std = F.std(axis=0)
    return mean, np.where(std > 1e-12 * np.maximum(1.0, np.abs(mean)), std, 1.0)


def fit_logistic(Z: np.ndarray, codes: np.ndarray, C: float, random_state: int) -> tuple[np.ndarray, np.ndarray]:
    """``(coef, intercept)`` of scikit-learn's multinomial ``LogisticRegression`` (lbfgs) on ``Z``.

    Two classes give one row (the logistic of class 1), as scikit-learn.
    """
    from sklearn.linear_model import LogisticRegression

    lr = LogisticRegression(C=float(C), max_iter=2000, random_state=random_state).fit(Z, codes)
    return lr.coef_.astype(np.float64), lr.intercept_.astype(np.float64)


def linear_proba(Z: np.ndarray, coef: np.ndarray, intercept: np.ndarray) -> np.ndarray:
    """``LogisticRegression.predict_proba`` from its arrays: softmax of ``Z coef^T + b`` (sigmoid for 2 classes)."""
    z = Z @ coef.T + intercept
    if coef.shape[0] == 1:
        p1 = expit(z[:, 0])
        return np.column_stack([1.0 - p1, p1])
    return np.asarray(softmax(z, axis=1))


def fit_ridge(Z: np.ndarray, mu: np.ndarray, alpha: float = 1.0) -> tuple[np.ndarray, float]:
    """``(coef, intercept)`` of scikit-learn's ``Ridge(alpha)`` of ``mu`` on ``Z``."""
    from sklearn.linear_model import Ridge

    r = Ridge(alpha=alpha).fit(Z, mu)
    return np.asarray(r.coef_, dtype=np.float64), float(r.intercept_)


# ---------------------------------------------------------------- the shared estimator
class ZooClassifier(ClassifierMixin, BaseEstimator):
    """Base of the zoo's classifiers: input layouts, labels, mu, features and persistence.

    Subclasses set :attr:`normaliser` (and ``features`` when
    :attr:`_uses_features`) in ``__init__`` and implement :meth:`_fit_core`,
    :meth:`_proba` and, for ``mu``, :meth:`_mu`; :meth:`_transform` turns
    checked input into the model's features (default: the pipeline's window
    statistics). ``_save_files`` / ``_load_files`` / ``_extra_doc`` add their
    fitted arrays to a saved folder.
    """

    _config_excluded: ClassVar[tuple[str, ...]] = ("normaliser",)
    """Parameters saved outside ``model.json``'s config (the normaliser is its own file)."""
    _tuple_params: ClassVar[tuple[str, ...]] = ()
    """Parameters that are tuples (JSON lists on disk)."""
    _uses_features: ClassVar[bool] = True
    """Has a ``features`` parameter and a fitted :class:`FeaturePipeline` (``pipeline_``) for windows."""
    _uses_validation: ClassVar[bool] = False
    _needs_windows: ClassVar[bool] = False
    _min_classes: ClassVar[int] = 2

    normaliser: Any
    features: str

    # fitted state
    classes_: np.ndarray
    n_features_in_: int
    window_: int | None
    pipeline_: FeaturePipeline | None
    fitted_with_mu_: bool

    # ---- hooks
    def _check_params(self) -> None:
        return None

    def _check_window(self, window: int) -> None:
        """Raise ``ValueError`` when windows of ``window`` steps are too short for the model."""
        return None

    def _fit_core(
        self, F: np.ndarray, codes: np.ndarray, mu: np.ndarray | None,
        val: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None,
    ) -> None:
        """Fit the model on features ``F`` and label codes (each subclass: its learner)."""
        raise NotImplementedError(f"{type(self).__name__} must implement _fit_core")

    def _proba(self, F: np.ndarray) -> np.ndarray:
        """Class probabilities of features ``F`` (each subclass: its learner)."""
        raise NotImplementedError(f"{type(self).__name__} must implement _proba")

    def _mu(self, F: np.ndarray) -> np.ndarray:
        """mu estimates of features ``F`` (each subclass: its mu head)."""
        raise NotImplementedError(f"{type(self).__name__} must implement _mu")

    def _transform(self, arr: np.ndarray, pipeline: FeaturePipeline | None) -> np.ndarray:
        """Features of checked input ``arr``: window statistics, or the generic columns as they are."""
        if pipeline is None:
            return arr
        return np.asarray(pipeline.tabular(self._raw(arr)), dtype=np.float64)

    def _extra_doc(self) -> dict[str, Any]:
        return {}

    def _save_files(self, folder: Path) -> None:
        return None

    def _load_files(self, folder: Path, doc: dict[str, Any]) -> None:
        return None

    # ---- sklearn
    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "classes_")

    @property
    def _name(self) -> str:
        return type(self).__name__

    def _check_fitted(self) -> None:
        if not hasattr(self, "classes_"):
            raise NotFittedError(f"this {self._name} is not fitted yet; call fit first")

    def _feature_set(self) -> str:
        if not self._uses_features:
            return "raw"
        return check_feature_set(self.features, self._name)

    def _raw(self, arr: np.ndarray) -> np.ndarray:
        """Physical (SI) windows of model input ``arr`` (:func:`~roadsurface.models.features.raw_windows`)."""
        return np.asarray(raw_windows(arr, self.normaliser), dtype=np.float64)

    def _layout(self, arr: np.ndarray, features: str) -> int | None:
        """Window length of checked input (None: generic columns), refused where the model cannot use it."""
        if arr.ndim == 3:
            self._check_window(int(arr.shape[1]))
            return int(arr.shape[1])
        if self._needs_windows:
            raise ValueError(
                f"{self._name}: X has {arr.shape[1]} columns, not windows of the {N_CHANNELS} channels "
                f"(a width that is a multiple of {N_CHANNELS}, or shape (n, W, {N_CHANNELS})); it reads "
                "named channels"
            )
        if features != "raw":
            raise ValueError(
                f"{self._name}(features={features!r}): derived features need windows of the "
                f"{N_CHANNELS} channels, but X has {arr.shape[1]} columns (not a multiple of "
                f"{N_CHANNELS}); use features='raw' for generic columns"
            )
        try:
            self._check_window(1)
        except ValueError as exc:
            raise ValueError(f"{self._name}: X has {arr.shape[1]} columns (not a multiple of {N_CHANNELS}), read "
                             f"as windows of one step; {exc}") from None
        return None

    def _validation(
        self, validation_data: Any, fit_shape: tuple[int, ...], classes: np.ndarray,
        pipeline: FeaturePipeline | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
        if validation_data is None or not self._uses_validation:
            return None
        if not isinstance(validation_data, (tuple, list)) or len(validation_data) not in (2, 3):
            raise ValueError(f"{self._name}: validation_data must be (X_val, y_val) or (X_val, y_val, mu_val)")
        arr, _ = as_input(validation_data[0], self._name, "validation X")
        if arr.shape[1:] != fit_shape:
            raise ValueError(f"{self._name}: validation X has samples of shape {arr.shape[1:]}, the "
                             f"training X {fit_shape}")
        codes = codes_of(validation_data[1], classes, len(arr), self._name, "validation y")
        mu = check_mu(validation_data[2], len(arr), self._name, "validation mu") if len(validation_data) == 3 else None
        return self._transform(arr, pipeline), codes, mu

    def fit(self, X: Any, y: Any, *, mu: Any = None, validation_data: Any = None) -> Self:
        """Fit on windows ``X`` and labels ``y`` (and friction ``mu``).

        Parameters
        ----------
        X : array_like, shape (n, W, 15), (n, W * 15) or (n, d)
            Windows normalised by ``normaliser`` (raw thesis units when None),
            or generic columns (see :mod:`roadsurface.models.zoo._common`).
        y : array_like, shape (n,)
            Class labels (the surfaces 0, 1, 2 or any labels).
        mu : array_like, shape (n,), optional
            Friction coefficient of each window: fits the mu head too
            (:meth:`predict_mu`).
        validation_data : (X_val, y_val) or (X_val, y_val, mu_val), optional
            Windows of other runs for early stopping (models that stop
            early; the others ignore it).

        Returns
        -------
        self
        """
        self._check_params()
        features = self._feature_set()
        arr, width = as_input(X, self._name)
        codes, classes = encode_labels(y, len(arr), self._name, self._min_classes)
        mu_arr = check_mu(mu, len(arr), self._name)
        window = self._layout(arr, features)
        pipeline = None
        if window is not None and self._uses_features:
            pipeline = FeaturePipeline(features).fit(self._raw(arr))
        val = self._validation(validation_data, tuple(arr.shape[1:]), classes, pipeline)
        F = self._transform(arr, pipeline)
        self.classes_ = classes
        self.window_ = window
        self.pipeline_ = pipeline
        self.fitted_with_mu_ = mu_arr is not None
        self.n_features_in_ = width
        self._fit_core(F, codes, mu_arr, val)
        return self

    # ---- prediction
    def _expected(self) -> str:
        if self.window_ is None:
            return f"{self.n_features_in_} generic columns"
        return (f"windows of {self.window_} steps of the {N_CHANNELS} channels, shape (n, {self.window_}, "
                f"{N_CHANNELS}) or (n, {self.window_ * N_CHANNELS})")

    def _prepared(self, X: Any) -> np.ndarray:
        """Features of ``X`` after checking it matches what the model was fitted on."""
        self._check_fitted()
        arr, width = as_input(X, self._name)
        window = int(arr.shape[1]) if arr.ndim == 3 else None
        if window != self.window_ or (window is None and width != self.n_features_in_):
            raise ValueError(f"X has {width} features, but {self._name} is expecting "
                             f"{self.n_features_in_} features as input: X has shape {np.shape(X)}, the model "
                             f"was fitted on {self._expected()}")
        return self._transform(arr, self.pipeline_)

    def predict_proba(self, X: Any) -> npt.NDArray[np.float64]:
        """Probability of each class, shape (n, n_classes), columns in ``classes_`` order.

        Parameters
        ----------
        X : array_like, shape (n, W, 15), (n, W * 15) or (n, d)
            As in :meth:`fit`.
        """
        return np.asarray(self._proba(self._prepared(X)), dtype=np.float64)

    def predict(self, X: Any) -> np.ndarray:
        """Most probable class label of each window (ties: the first in ``classes_``)."""
        proba = self.predict_proba(X)  # NotFittedError before classes_ is read
        return self.classes_[np.argmax(proba, axis=1)]

    def predict_mu(self, X: Any) -> npt.NDArray[np.float64]:
        """Predicted friction coefficient of each window (fitted with ``mu`` only).

        Raises
        ------
        ValueError
            The model was fitted without ``mu``.
        """
        self._check_fitted()
        if not self.fitted_with_mu_:
            raise ValueError(f"{self._name} was fitted without mu: fit(X, y, mu=...) to predict mu")
        return np.asarray(self._mu(self._prepared(X)), dtype=np.float64)

    # ---- persistence
    def save(self, folder: str | Path, force: bool = False) -> int:
        """Save into ``folder`` (no pickle); return its size in bytes. Refuses to overwrite unless ``force``."""
        self._check_fitted()
        return save_model(self, folder, force=force)

    def _config(self) -> dict[str, Any]:
        params = self.get_params(deep=False)
        for k in self._config_excluded:
            params.pop(k, None)
        for k in self._tuple_params:
            params[k] = [int(v) for v in params[k]]
        return params

    def _channel_names(self) -> list[str]:
        if self.window_ is None:
            return [f"x{k}" for k in range(self.n_features_in_)]
        return list(CHANNEL_NAMES)

    def _model_doc(self) -> dict[str, Any]:
        self._check_fitted()
        return {
            "channels": self._channel_names(),
            "zoo_format": ZOO_FORMAT,
            "config": self._config(),
            "classes": labels_to_json(self.classes_),
            "input": {"window": self.window_, "n_features_in": int(self.n_features_in_)},
            "feature_pipeline": None if self.pipeline_ is None else self.pipeline_.to_dict(),
            "fitted_with_mu": bool(self.fitted_with_mu_),
            "normaliser": NORMALISER_FILE if self.normaliser is not None else None,
            **self._extra_doc(),
        }

    def _save_arrays(self, folder: Path) -> None:
        if self.normaliser is not None:
            self.normaliser.save(folder / NORMALISER_FILE, force=True)
        self._save_files(folder)

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> Self:
        where = folder / MODEL_FILE
        if doc.get("zoo_format") != ZOO_FORMAT:
            raise ModelFileError(f"{where}: zoo format {doc.get('zoo_format')!r}, this software reads {ZOO_FORMAT}")
        config = dict(doc["config"])
        for k in cls._tuple_params:
            config[k] = tuple(config[k])
        model = cls(**config)
        inp = doc["input"]
        model.window_ = None if inp["window"] is None else int(inp["window"])
        model.n_features_in_ = int(inp["n_features_in"])
        check_channels(doc, model._channel_names(), where)
        model.classes_ = labels_from_json(list(doc["classes"]))
        pipe = doc["feature_pipeline"]
        model.pipeline_ = None if pipe is None else FeaturePipeline.from_dict(pipe, str(where))
        if cls._uses_features and model.window_ is not None and model.pipeline_ is None:
            raise ModelFileError(f"{where}: a model fitted on windows needs its 'feature_pipeline'")
        saved_features = getattr(model.pipeline_, "features", model.features if cls._uses_features else "raw")
        if cls._uses_features and saved_features != model.features:
            raise ModelFileError(f"{where}: feature pipeline computes {saved_features!r} features, the config "
                                 f"says features={model.features!r}")
        model.fitted_with_mu_ = bool(doc["fitted_with_mu"])
        if doc.get("normaliser"):
            from ...data.windows import Normaliser

            model.normaliser = Normaliser.load(folder / str(doc["normaliser"]))
        model._load_files(folder, doc)
        return model


def check_positive(value: Any, name: str, model: str, integer: bool = False, allow_none: bool = False) -> None:
    """``ValueError`` unless ``value`` is a positive finite number (an int when ``integer``)."""
    if value is None and allow_none:
        return
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok and integer:
        ok = float(value).is_integer()
    if not ok or not (math.isfinite(float(value)) and float(value) > 0):
        kind = "a positive integer" if integer else "a positive number"
        raise ValueError(f"{model}: {name} must be {kind}{' or None' if allow_none else ''}, got {value!r}")


def check_int_tuple(value: Any, name: str, model: str) -> tuple[int, ...]:
    """``value`` as a non-empty tuple of positive ints; ``ValueError`` otherwise."""
    items = list(value) if isinstance(value, (list, tuple)) else None
    if not items or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1 for v in items):
        raise ValueError(f"{model}: {name} must be one or more positive ints, got {value!r}")
    return tuple(int(v) for v in items)


def two_columns(proba: np.ndarray, n_classes: int) -> np.ndarray:
    """Probabilities with one column per class (LightGBM's binary output is one column, class 1)."""
    p = np.asarray(proba, dtype=np.float64)
    if p.ndim == 1:
        p = np.column_stack([1.0 - p, p])
    if p.shape[1] != n_classes:
        raise ValueError(f"internal: {p.shape[1]} probability columns for {n_classes} classes")
    return p
