"""Input checks of the LSTM estimators: windows ``X`` and class labels.

``X`` is windows ``(n, W, C)`` (float32; other numeric types are converted)
or, as scikit-learn passes feature matrices, ``(n, d)``: read as ``n``
windows of **one time step** with ``d`` channels, i.e. ``X[:, None, :]``.
A model fitted on 2-D input therefore also takes ``(n, 1, d)`` windows, and a
model fitted on windows of ``W > 1`` steps refuses 2-D input.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.utils import check_array
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import column_or_1d

__all__ = ["as_windows", "class_labels", "require_y"]


def as_windows(X: Any, what: str = "X") -> np.ndarray:
    """Checked, C-contiguous, writeable float32 windows ``(n, W, C)`` (2-D ``(n, d)`` is ``(n, 1, d)``).

    Raises ``ValueError`` for another number of dimensions, an empty axis or a
    non-finite value (naming its window, step and channel), ``TypeError`` for
    sparse input.
    """
    if (type(X) is np.ndarray and X.dtype == np.float32 and X.ndim == 3 and X.flags.c_contiguous
            and X.flags.writeable and X.size):
        # fast path (the online estimator's one window per tick): the checks below, without
        # check_array's ~0.4 ms of generic validation for an array that is already what it returns
        arr = X
    else:
        arr = check_array(X, dtype=np.float32, allow_nd=True, ensure_all_finite=False, input_name=what)
    if arr.ndim == 2:
        arr = arr[:, None, :]
    if arr.ndim != 3:
        raise ValueError(f"{what} must be windows of shape (n, W, C) or features (n, d), got shape {arr.shape}")
    if arr.shape[1] == 0 or arr.shape[2] == 0:
        raise ValueError(f"{what} has windows of shape {arr.shape[1:]} (W, C): "
                         f"{arr.shape[2]} feature(s) (shape={arr.shape}) while a minimum of 1 is required.")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{what} has a non-finite value (NaN or inf) at window {bad[0]}, step {bad[1]}, "
                         f"channel {bad[2]}")
    arr = np.ascontiguousarray(arr)
    return arr if arr.flags.writeable else arr.copy()


def require_y(y: Any, name: str) -> None:
    """``ValueError`` (scikit-learn's wording) when a supervised estimator gets ``y=None``."""
    if y is None:
        raise ValueError(f"{name} requires y to be passed, but the target y is None")


def class_labels(y: Any, n: int) -> np.ndarray:
    """Checked 1-D class labels of ``n`` windows.

    Any labels scikit-learn classifiers take (integers, strings, booleans; a
    column vector warns and is flattened); integral floats become int64;
    continuous targets raise ``ValueError("Unknown label type: ...")``.
    """
    arr = np.asarray(y)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = column_or_1d(arr, warn=True)
    if arr.shape != (n,):
        raise ValueError(f"y must have shape ({n},) to match X, got {arr.shape}")
    check_classification_targets(arr)
    if arr.dtype.kind == "f":
        arr = arr.astype(np.int64)  # integral (check_classification_targets refused others)
    return arr
