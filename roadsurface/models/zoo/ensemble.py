"""Soft voting over classifiers: the weighted mean of their ``predict_proba``.

``p(c | x) = sum_m w_m p_m(c | x) / sum_m w_m`` over members ``m`` with the
same ``classes_`` (soft voting; Kuncheva, *Combining Pattern Classifiers*,
2nd ed., 2014, Sec. 5.2; scikit-learn's ``VotingClassifier(voting="soft")``).
``predict_mu`` is the same weighted mean of the members' ``predict_mu``
where every member has one.

Members may be fitted already (the best models of a benchmark, trained with
their own settings and validation runs) or not: ``fit`` keeps a fitted member
as it is and fits a clone of an unfitted one (with ``mu`` and
``validation_data`` where its ``fit`` takes them). Each member sees the same
``X``, so all must have been trained on windows of the same normalisation.

Saved as a folder: ``model.json`` (the weights, the classes) and one
sub-folder per member, ``members/00``, ``members/01``, ..., each a complete
saved model (:func:`roadsurface.models.persistence.save_model`, checked and
loaded by :func:`~roadsurface.models.persistence.load_model`); nothing is
pickled.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import numpy.typing as npt
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from ..persistence import (
    MODEL_FILE,
    ModelFileError,
    labels_from_json,
    labels_to_json,
    load_model,
    register_model,
    save_model,
)
from ._common import ZOO_FORMAT, plain

__all__ = ["EnsembleClassifier"]

MEMBERS_DIR = "members"


def _is_fitted(est: Any) -> bool:
    try:
        check_is_fitted(est)
    except NotFittedError:
        return False
    return True


def _accepts(est: Any, name: str) -> bool:
    try:
        return name in inspect.signature(est.fit).parameters
    except (TypeError, ValueError):
        return False


@register_model("ensemble_classifier")
class EnsembleClassifier(ClassifierMixin, BaseEstimator):
    """Soft voting over classifiers with the same classes (weighted mean of ``predict_proba``).

    Parameters
    ----------
    members : sequence of estimators
        Classifiers with ``predict_proba``; fitted ones are used as they are,
        unfitted ones are cloned and fitted by :meth:`fit`.
    weights : sequence of float, optional
        Non-negative weight of each member (default: equal weights).

    Attributes
    ----------
    members_ : list of estimators
        The fitted members, in order.
    weights_ : ndarray of shape (n_members,)
        Normalised weights (summing to 1).
    classes_ : ndarray
        The members' common classes.
    n_features_in_ : int
        As the first member's.

    Examples
    --------
    >>> from roadsurface.models.zoo import LogisticWindowClassifier, MajorityClassifier
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(60, 10, 15))
    >>> y = (X[:, :, 0].mean(axis=1) > 0).astype(int)
    >>> ens = EnsembleClassifier([LogisticWindowClassifier(), MajorityClassifier()], weights=[3, 1]).fit(X, y)
    >>> ens.predict_proba(X[:2]).shape
    (2, 2)
    """

    _config_excluded: ClassVar[tuple[str, ...]] = ("members",)
    """Parameters saved outside ``model.json``'s config (each member is its own sub-folder)."""

    members_: list[Any]
    weights_: np.ndarray
    classes_: np.ndarray
    n_features_in_: int

    def __init__(self, members: Sequence[Any], weights: Sequence[float] | None = None) -> None:
        self.members = members
        self.weights = weights

    @property
    def normaliser(self) -> Any:
        """The first fitted member's ``normaliser`` (every member sees the same windows), or None.

        What :func:`roadsurface.models.bundle.load_bundle` reads; not a parameter.
        """
        for m in getattr(self, "members_", ()):
            norm = getattr(m, "normaliser", None)
            if norm is not None:
                return norm
        return None

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "members_")

    def _check_fitted(self) -> None:
        if not hasattr(self, "members_"):
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet; call fit first")

    def _checked_weights(self, n: int) -> np.ndarray:
        name = type(self).__name__
        if self.weights is None:
            return np.full(n, 1.0 / n)
        try:
            w = np.asarray([float(v) for v in self.weights], dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: weights must be numbers, got {self.weights!r}") from None
        if w.shape != (n,):
            raise ValueError(f"{name}: {len(w)} weights for {n} members")
        if not np.isfinite(w).all() or (w < 0).any() or not w.sum() > 0:
            raise ValueError(f"{name}: weights must be finite, non-negative and not all 0, got {w.tolist()}")
        return w / w.sum()

    def _checked_members(self) -> list[Any]:
        name = type(self).__name__
        members = list(self.members) if isinstance(self.members, (list, tuple)) else None
        if not members:
            raise ValueError(f"{name}: members must be a non-empty list of classifiers, got {self.members!r}")
        for k, m in enumerate(members):
            if not hasattr(m, "predict_proba") or not hasattr(m, "fit"):
                raise ValueError(f"{name}: member {k} ({type(m).__name__}) has no fit/predict_proba")
        return members

    def fit(self, X: Any, y: Any, *, mu: Any = None, validation_data: Any = None) -> Self:
        """Fit the unfitted members (clones) and check that all share the classes of ``y``.

        Parameters
        ----------
        X : array_like, shape (n, W, 15) or (n, d)
            Windows as the members take them.
        y : array_like, shape (n,)
            Class labels.
        mu : array_like, shape (n,), optional
            Friction coefficients, passed to members whose ``fit`` takes ``mu``.
        validation_data : tuple, optional
            ``(X_val, y_val)`` or ``(X_val, y_val, mu_val)``, passed to
            members whose ``fit`` takes it (the first two entries to those
            that take pairs only).

        Returns
        -------
        self
        """
        name = type(self).__name__
        members = self._checked_members()
        weights = self._checked_weights(len(members))
        if y is None:
            raise ValueError(f"{name} requires y to be passed, but the target y is None")
        fitted: list[Any] = []
        for m in members:
            if _is_fitted(m):
                fitted.append(m)
                continue
            est = clone(m)
            kw: dict[str, Any] = {}
            if mu is not None and _accepts(est, "mu"):
                kw["mu"] = mu
            if validation_data is not None and _accepts(est, "validation_data"):
                takes_mu = _accepts(est, "mu")
                kw["validation_data"] = tuple(validation_data) if takes_mu else tuple(validation_data)[:2]
            fitted.append(est.fit(X, y, **kw))
        classes = np.asarray(fitted[0].classes_)
        for k, m in enumerate(fitted[1:], start=1):
            if not np.array_equal(np.asarray(m.classes_), classes):
                raise ValueError(f"{name}: member {k} ({type(m).__name__}) has classes "
                                 f"{np.asarray(m.classes_).tolist()}, member 0 {classes.tolist()}")
        y_arr = np.asarray(y)
        unseen = ~np.isin(y_arr.ravel(), classes)
        if unseen.any():
            raise ValueError(f"{name}: y has label {plain(y_arr.ravel()[unseen][0])!r} outside the members' classes "
                             f"{classes.tolist()}")
        self.members_ = fitted
        self.weights_ = weights
        self.classes_ = classes
        n_in = getattr(fitted[0], "n_features_in_", None)
        self.n_features_in_ = int(n_in if n_in is not None else np.asarray(X).shape[-1])
        return self

    def predict_proba(self, X: Any) -> npt.NDArray[np.float64]:
        """Weighted mean of the members' ``predict_proba``, shape (n, n_classes)."""
        self._check_fitted()
        total: np.ndarray | None = None
        for w, m in zip(self.weights_, self.members_, strict=True):
            p = w * np.asarray(m.predict_proba(X), dtype=np.float64)
            total = p if total is None else total + p
        assert total is not None
        return total

    def predict(self, X: Any) -> np.ndarray:
        """Most probable class of the soft vote (ties: the first in ``classes_``)."""
        proba = self.predict_proba(X)  # NotFittedError before classes_ is read
        return self.classes_[np.argmax(proba, axis=1)]

    def predict_mu(self, X: Any) -> npt.NDArray[np.float64]:
        """Weighted mean of the members' ``predict_mu`` (every member must predict mu).

        Raises
        ------
        ValueError
            A member has no ``predict_mu`` or was fitted without ``mu``.
        """
        self._check_fitted()
        lacking = [f"{k} ({type(m).__name__})" for k, m in enumerate(self.members_)
                   if not hasattr(m, "predict_mu") or getattr(m, "fitted_with_mu_", True) is False]
        if lacking:
            raise ValueError(f"{type(self).__name__}: members {', '.join(lacking)} do not predict mu "
                             "(fitted without mu, or no mu head)")
        return np.asarray(sum(w * np.asarray(m.predict_mu(X), dtype=np.float64)
                              for w, m in zip(self.weights_, self.members_, strict=True)), dtype=np.float64)

    # ---- persistence
    def save(self, folder: str | Path, force: bool = False) -> int:
        """Save into ``folder`` with one sub-folder per member; return its size in bytes."""
        self._check_fitted()
        return save_model(self, folder, force=force)

    def _member_dirs(self) -> list[str]:
        return [f"{MEMBERS_DIR}/{k:02d}" for k in range(len(self.members_))]

    def _model_doc(self) -> dict[str, Any]:
        self._check_fitted()
        first = self.members_[0]
        channels = first._channel_names() if hasattr(first, "_channel_names") else None
        out: dict[str, Any] = {
            "zoo_format": ZOO_FORMAT,
            "config": {"weights": None if self.weights is None else [float(v) for v in self.weights]},
            "weights_normalised": [float(v) for v in self.weights_],
            "classes": labels_to_json(self.classes_),
            "n_features_in": int(self.n_features_in_),
            "members": [{"folder": d, "kind": getattr(type(m), "_model_kind", None)}
                        for d, m in zip(self._member_dirs(), self.members_, strict=True)],
        }
        if channels is not None:
            out["channels"] = channels
        return out

    def _save_arrays(self, folder: Path) -> None:
        for d, m in zip(self._member_dirs(), self.members_, strict=True):
            if getattr(type(m), "_model_kind", None) is None:
                raise ValueError(f"{type(self).__name__}: member {type(m).__name__} is not a registered model "
                                 "class and cannot be saved without pickle")
            save_model(m, folder / d)

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> Self:
        where = folder / MODEL_FILE
        if doc.get("zoo_format") != ZOO_FORMAT:
            raise ModelFileError(f"{where}: zoo format {doc.get('zoo_format')!r}, this software reads {ZOO_FORMAT}")
        entries = doc["members"]
        if not isinstance(entries, list) or not entries:
            raise ModelFileError(f"{where}: 'members' must be a non-empty list")
        members = []
        for e in entries:
            sub = Path(str(e["folder"]))
            if sub.is_absolute() or ".." in sub.parts:
                raise ModelFileError(f"{where}: member folder {str(sub)!r} points outside the model folder")
            members.append(load_model(folder / sub))
        model = cls(members=members, weights=doc["config"]["weights"])
        model.members_ = members
        model.weights_ = np.asarray(doc["weights_normalised"], dtype=np.float64)
        if model.weights_.shape != (len(members),) or not math.isclose(float(model.weights_.sum()), 1.0):
            raise ModelFileError(f"{where}: weights_normalised does not fit {len(members)} members")
        model.classes_ = labels_from_json(list(doc["classes"]))
        for k, m in enumerate(members):
            if not np.array_equal(np.asarray(m.classes_), model.classes_):
                raise ModelFileError(f"{folder / str(entries[k]['folder'])}: member classes "
                                     f"{np.asarray(m.classes_).tolist()} differ from {model.classes_.tolist()}")
        model.n_features_in_ = int(doc["n_features_in"])
        return model
