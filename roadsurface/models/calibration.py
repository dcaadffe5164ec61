"""Calibration of per-window surface probabilities: one implementation for every model.

A classifier's ``predict_proba`` says how sure it is of each surface, but the
numbers need not be frequencies: an LSTM trained to low cross-entropy on
training windows is over-confident on new runs, and Nadaraya-Watson's kernel
shares are 0 or 1 whenever its neighbours all come from one training run.
Calibration maps them to probabilities that match observed frequencies on
runs the model was not fitted on (the validation runs).

Temperature scaling (Guo et al., *On Calibration of Modern Neural Networks*,
ICML 2017) divides the log-probabilities by one temperature ``T > 0`` and
renormalises::

    z_k = log(max(p_k, eps))
    q_k = exp(z_k / T) / sum_j exp(z_j / T)

``T`` minimises the negative log-likelihood of the validation labels. ``T > 1``
softens an over-confident model, ``T < 1`` sharpens an under-confident one; the
argmax (the predicted surface) never changes. ``eps`` keeps one-hot outputs
(a Nadaraya-Watson query whose neighbours agree) finite: with ``p = (1, 0, 0)``
the calibrated top probability is ``1 / (1 + 2 eps ** (1 / T))``.

A :class:`Calibration` also records the class prior of the training windows,
which the online filter (:mod:`roadsurface.online`) divides out to turn a
posterior into a likelihood. It is saved as ``calibration.json`` in the model
folder (checksummed in ``model.json`` like every model file) by ``roadsurface
train`` and ``reproduce`` (fitted on the validation runs) and replaced by
``roadsurface calibrate`` (fitted on runs the user names); docs/calibration.md.

:func:`surface_proba` is the one way every caller (scoring, calibration, the
online filter) reads a model's probabilities: columns ice, wet, dry, mapped by
the model's ``classes_``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..data.surfaces import N_SURFACES, Surface

CALIBRATION_FILE = "calibration.json"
"""File name of a model's calibration inside its folder."""

EPS = 1e-6
"""Floor of a probability before its logarithm is taken."""

LOG_CLIP = float(np.finfo(np.float64).eps)
"""Floor of the true class's probability in a negative log-likelihood (scikit-learn's ``log_loss`` clip)."""

_FLAT_NLL = 1e-4  # nats per window: a smaller gain than this over T = 1 is no reason to move T
_LOG_T_BOUNDS = (-3.0, 4.5)  # T between 0.05 and 90: enough to bring a one-hot output down to 1/3
TEMPERATURE_BOUNDS = (math.exp(_LOG_T_BOUNDS[0]), math.exp(_LOG_T_BOUNDS[1]))
"""Range searched for ``T``; a fit at the upper bound means the probabilities carry almost no information."""


def _as_proba(proba: npt.ArrayLike, what: str = "proba") -> npt.NDArray[np.float64]:
    p = np.asarray(proba, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != N_SURFACES:
        raise ValueError(f"{what} must have shape (n, {N_SURFACES}), got {p.shape}")
    return p


def surface_columns(classes: Any) -> npt.NDArray[np.int64]:
    """Surface index (0 ice, 1 wet, 2 dry) of each class label of a model (``classes_``).

    Labels are the integers 0-2 (integral floats too) or the names ``"ice"``,
    ``"wet"``, ``"dry"`` in any case; the one mapping that :func:`surface_proba`
    and the online estimator use.

    Raises
    ------
    ValueError
        A label that is no surface, or a surface named twice.

    Examples
    --------
    >>> surface_columns(["Dry", "ice"]).tolist()
    [2, 0]
    """
    cols = []
    for c in np.asarray(classes).ravel().tolist():
        label = int(c) if isinstance(c, float) and c.is_integer() else c
        try:
            cols.append(int(Surface.parse(label)))
        except ValueError:
            raise ValueError(f"model class {c!r} is not a surface (ice, wet, dry or 0, 1, 2)") from None
    if len(set(cols)) != len(cols):
        raise ValueError(f"model classes {np.asarray(classes).tolist()} name a surface twice")
    return np.asarray(cols, dtype=np.int64)


def surface_proba(model: Any, X: Any) -> npt.NDArray[np.float64] | None:
    """``model.predict_proba(X)`` with columns ice, wet, dry (Table 5.2 order), float64.

    Columns are mapped by the model's ``classes_`` (surface labels 0-2 or the
    names ``"ice"``, ``"wet"``, ``"dry"``); a surface the model never saw in
    training gets probability 0. Rows the model could not answer stay NaN.

    Parameters
    ----------
    model : estimator
        A fitted classifier.
    X : array of shape (n, W, 15)
        Normalised windows.

    Returns
    -------
    ndarray of shape (n, 3), or None
        None when the model has no ``predict_proba``, or its columns cannot be
        matched to surfaces (``classes_`` missing or not surfaces).

    Examples
    --------
    >>> class Two:
    ...     classes_ = np.array([0, 2])
    ...     def predict_proba(self, X): return np.array([[0.25, 0.75]])
    >>> surface_proba(Two(), np.zeros((1, 10, 15))).tolist()
    [[0.25, 0.0, 0.75]]
    """
    if not hasattr(model, "predict_proba"):
        return None
    n = len(X)
    try:
        p = np.asarray(model.predict_proba(X), dtype=np.float64)
    except (NotImplementedError, AttributeError):
        return None
    if p.ndim != 2 or len(p) != n:
        return None
    classes = getattr(model, "classes_", None)
    if classes is None:
        return p if p.shape[1] == N_SURFACES else None
    try:
        idx = surface_columns(classes)
    except ValueError:
        return None
    if idx.shape != (p.shape[1],):
        return None
    if np.array_equal(idx, np.arange(N_SURFACES)):
        return p
    full = np.zeros((len(p), N_SURFACES))
    full[:, idx] = p
    full[~np.isfinite(p).all(axis=1)] = np.nan
    return full


def apply_temperature(proba: npt.ArrayLike, temperature: float, eps: float = EPS) -> npt.NDArray[np.float64]:
    """Temperature-scaled probabilities (module docstring); NaN rows stay NaN.

    Parameters
    ----------
    proba : array of shape (n, 3)
        Probabilities (rows summing to 1, or NaN where the model had no estimate).
    temperature : float
        ``T > 0``.
    eps : float
        Floor of a probability before its logarithm.

    Returns
    -------
    ndarray of shape (n, 3)

    Examples
    --------
    >>> apply_temperature([[0.5, 0.25, 0.25]], 1.0).round(3).tolist()
    [[0.5, 0.25, 0.25]]
    >>> apply_temperature([[0.5, 0.25, 0.25]], 2.0).round(3).tolist()   # sqrt 2 : 1 : 1
    [[0.414, 0.293, 0.293]]
    """
    if not (temperature > 0 and math.isfinite(temperature)):
        raise ValueError(f"temperature must be a positive number, got {temperature}")
    p = _as_proba(proba)
    out = np.full(p.shape, np.nan)
    ok = np.isfinite(p).all(axis=1)
    if ok.any():
        z = np.log(np.clip(p[ok], eps, 1.0)) / temperature
        z -= z.max(axis=1, keepdims=True)
        e = np.exp(z)
        out[ok] = e / e.sum(axis=1, keepdims=True)
    return out


def negative_log_likelihood(proba: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """Mean ``-log p_y`` over the rows with a finite estimate; NaN when there are none.

    The true class's probability is floored at :data:`LOG_CLIP` (as
    ``sklearn.metrics.log_loss``), so a confident mistake costs about 36, not infinity.

    Examples
    --------
    >>> round(negative_log_likelihood([[0.5, 0.25, 0.25], [0.5, 0.25, 0.25]], [0, 1]), 4)  # (ln 2 + ln 4) / 2
    1.0397
    """
    p = _as_proba(proba)
    labels = np.asarray(y, dtype=np.int64)
    if labels.shape != (len(p),):
        raise ValueError(f"y must have one label per row of proba: {labels.shape} for {len(p)} rows")
    ok = np.isfinite(p).all(axis=1) & (labels >= 0) & (labels < N_SURFACES)
    if not ok.any():
        return float("nan")
    return _nll(p[ok], labels[ok])


def _nll(proba: np.ndarray, y: np.ndarray) -> float:
    return float(-np.mean(np.log(np.clip(proba[np.arange(len(y)), y], LOG_CLIP, 1.0)))) + 0.0  # no -0.0


@dataclass(frozen=True)
class Calibration:
    """A fitted calibration: the temperature, and the class prior of the training windows.

    Attributes
    ----------
    method : str
        ``"temperature"`` (scaling, module docstring) or ``"none"`` (identity).
    temperature : float
        ``T``; 1.0 for ``"none"``.
    class_prior : tuple of float
        Share of ice, wet and dry among the training windows.
    n_windows : int
        Validation windows the temperature was fitted on.
    nll_before, nll_after : float or None
        Mean negative log-likelihood on those windows before (the model's own
        probabilities) and after calibration.
    run_ids : tuple of str
        The runs of those windows.
    source : str
        How it was made, e.g. ``"train: validation runs"`` or ``"roadsurface calibrate --runs DIR"``.

    Examples
    --------
    >>> cal = Calibration(temperature=2.0)
    >>> cal.transform([[0.5, 0.25, 0.25]]).round(3).tolist()
    [[0.414, 0.293, 0.293]]
    >>> Calibration.from_dict(cal.to_dict()) == cal
    True
    """

    method: str = "temperature"
    temperature: float = 1.0
    class_prior: tuple[float, ...] = field(default=(1 / 3, 1 / 3, 1 / 3))
    n_windows: int = 0
    nll_before: float | None = None
    nll_after: float | None = None
    run_ids: tuple[str, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        if self.method not in ("temperature", "none"):
            raise ValueError(f"calibration method must be 'temperature' or 'none', got {self.method!r}")
        if not (self.temperature > 0 and math.isfinite(self.temperature)):
            raise ValueError(f"calibration temperature must be a positive number, got {self.temperature}")
        prior = np.asarray(self.class_prior, dtype=np.float64)
        if (prior.shape != (N_SURFACES,) or not np.isfinite(prior).all() or (prior < 0).any()
                or not math.isclose(prior.sum(), 1.0, abs_tol=1e-6)):
            raise ValueError(f"class_prior must be {N_SURFACES} shares summing to 1, got {self.class_prior}")
        if self.n_windows < 0:
            raise ValueError(f"calibration n_windows must be >= 0, got {self.n_windows}")

    @property
    def at_bound(self) -> bool:
        """Whether ``T`` sits at an end of :data:`TEMPERATURE_BOUNDS` (the fit wanted more)."""
        lo, hi = TEMPERATURE_BOUNDS
        return self.method == "temperature" and not (lo * 1.01 < self.temperature < hi / 1.01)

    def transform(self, proba: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Calibrated probabilities, shape ``(n, 3)``; NaN rows stay NaN."""
        if self.method == "none":
            return _as_proba(proba).copy()
        return apply_temperature(proba, self.temperature)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``calibration.json``)."""
        d = asdict(self)
        d["class_prior"] = list(self.class_prior)
        d["run_ids"] = list(self.run_ids)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "calibration") -> Calibration:
        """Inverse of :meth:`to_dict`; a ``ValueError`` naming ``where`` for bad content."""
        if not isinstance(d, dict):
            raise ValueError(f"{where}: must hold a JSON object")
        known = {"method", "temperature", "class_prior", "n_windows", "nll_before", "nll_after", "run_ids", "source"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}")
        try:
            run_ids = d.get("run_ids", ())
            if isinstance(run_ids, str) or not isinstance(run_ids, (list, tuple)):
                raise ValueError(f"run_ids must be a list of run ids, got {run_ids!r}")
            return cls(
                method=str(d.get("method", "temperature")),
                temperature=float(d.get("temperature", 1.0)),
                class_prior=tuple(float(v) for v in d.get("class_prior", (1 / 3,) * N_SURFACES)),
                n_windows=int(d.get("n_windows", 0)),
                nll_before=None if d.get("nll_before") is None else float(d["nll_before"]),
                nll_after=None if d.get("nll_after") is None else float(d["nll_after"]),
                run_ids=tuple(str(r) for r in run_ids),
                source=str(d.get("source", "")),
            )
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None


def class_prior(y: npt.ArrayLike) -> tuple[float, ...]:
    """Share of each surface among labels ``y`` (0 ice, 1 wet, 2 dry); uniform when empty.

    Examples
    --------
    >>> class_prior([0, 0, 2, 2])
    (0.5, 0.0, 0.5)
    """
    labels = np.asarray(y, dtype=np.int64)
    labels = labels[(labels >= 0) & (labels < N_SURFACES)]
    if labels.size == 0:
        return (1 / N_SURFACES,) * N_SURFACES
    counts = np.bincount(labels, minlength=N_SURFACES).astype(np.float64)
    return tuple(float(v) for v in counts / counts.sum())


def fit_calibration(
    proba: npt.ArrayLike, y: npt.ArrayLike, prior: tuple[float, ...] | None = None
) -> Calibration:
    """Fit the temperature on validation probabilities ``proba`` and labels ``y``.

    ``T`` minimises the mean negative log-likelihood (bounded Brent search on
    ``log T`` over :data:`_LOG_T_BOUNDS`; the NLL is convex in ``1 / T``, so
    the minimum is global); when ``T = 1`` is within 1e-4 nats per window of
    that minimum (a flat NLL, e.g. every validation window right and sure),
    ``T = 1`` is kept. Rows with NaN (no estimate) are left out. With no
    usable row the result is the identity (``method="none"``).

    Parameters
    ----------
    proba : array of shape (n, 3)
        Uncalibrated probabilities of the validation windows.
    y : array of int, shape (n,)
        Their true surfaces.
    prior : tuple of float, optional
        Class prior of the training windows (:func:`class_prior`); uniform if omitted.

    Returns
    -------
    Calibration

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> y = rng.integers(0, 3, 500)
    >>> p = np.full((500, 3), 0.005); p[np.arange(500), y] = 0.99   # always right, very sure
    >>> wrong = rng.random(500) < 0.2                                 # ... but wrong one time in five
    >>> p[wrong] = np.roll(p[wrong], 1, axis=1)
    >>> fit_calibration(p, y).temperature > 1   # over-confident: softened
    True
    """
    from scipy.optimize import minimize_scalar

    p = _as_proba(proba)
    labels = np.asarray(y, dtype=np.int64)
    if labels.shape != (len(p),):
        raise ValueError(f"y must have one label per row of proba: {labels.shape} for {len(p)} rows")
    ok = np.isfinite(p).all(axis=1) & (labels >= 0) & (labels < N_SURFACES)
    p, labels = p[ok], labels[ok]
    pri = prior if prior is not None else (1 / N_SURFACES,) * N_SURFACES
    if len(p) == 0:
        return Calibration("none", 1.0, pri, 0)
    before = _nll(p, labels)
    res = minimize_scalar(lambda lt: _nll(apply_temperature(p, math.exp(lt)), labels),
                          bounds=_LOG_T_BOUNDS, method="bounded", options={"xatol": 1e-4})
    t = float(math.exp(res.x))
    after = _nll(apply_temperature(p, t), labels)
    at_one = _nll(apply_temperature(p, 1.0), labels)
    if at_one <= after + _FLAT_NLL:  # a flat optimum (every window right and sure): T = 1, not an arbitrary T
        t, after = 1.0, at_one
    return Calibration("temperature", t, pri, int(len(p)), before, after)


def save_calibration(folder: str | Path, calibration: Calibration) -> Path:
    """Write ``calibration.json`` into ``folder`` (a model's staging folder); returns its path.

    Use it inside ``save_model``'s ``extra_files`` or
    :func:`roadsurface.models.persistence.replace_model_files`, so that
    ``model.json`` checksums it.
    """
    from .._io import write_json

    return write_json(Path(folder) / CALIBRATION_FILE, calibration.to_dict(), force=True)


def load_calibration(folder: str | Path) -> Calibration | None:
    """The calibration saved in model folder ``folder``, or None when it has none.

    Raises
    ------
    ValueError
        The file exists but is not a valid calibration (naming the file).
    """
    from .._io import read_json

    path = Path(folder) / CALIBRATION_FILE
    if not path.exists():
        return None
    return Calibration.from_dict(read_json(path), where=str(path))
