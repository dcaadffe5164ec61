"""Derived features: wheel slips, normalised tyre forces, utilisation, yaw-rate error.

Every model of :mod:`roadsurface.models` can take ``features="raw"``
(Table 5.1's 15 channels, as the thesis), ``"derived"`` (the physical signals
below) or ``"both"``. The signals are computed **inside** the model from the
raw channels by a :class:`FeaturePipeline` that is fitted on the training
windows and saved with the model (:meth:`FeaturePipeline.to_dict`), so a
saved model needs only the 15 raw channels.

Units. The pipeline works on **SI** windows (rad/s, m/s^2, N m, rad, m/s),
shape ``(n, W, 15)`` in :data:`~roadsurface.data.channels.CHANNEL_NAMES`
order. A model gets normalised windows; :func:`raw_windows` undoes the
normalisation (:meth:`~roadsurface.data.windows.Normaliser.inverse_transform`,
which returns SI because the normaliser is fitted on SI channels) or, without
a normaliser, converts thesis-unit windows to SI
(:func:`~roadsurface.data.channels.to_si`).

Per-sample signals (:data:`DERIVED_CHANNELS`; equations in ``docs/features.md``):

* ``slip_L1 .. slip_R2`` - longitudinal slip ratio of each wheel
  (SAE / Pacejka 2012 ch. 2; Rajamani 2012 ch. 13)::

      kappa_i = (omega_i r_e - v_xi) / max(|v_xi|, v_min),
      v_xi    = V_x -/+ yaw_rate t / 2        (left / right wheel, track t of its axle)

  with the effective rolling radius ``r_e`` learnt by :meth:`FeaturePipeline.fit`.
* ``fx_per_fz_front``, ``fx_per_fz_rear`` - normalised longitudinal force
  (utilised friction) per axle (Gustafsson 1997 sec. 2; Rajamani 2012 ch. 4)::

      F_x,axle = (My_WC_L + My_WC_R) / r_e
      F_z,front = m (g b - a_x h) / L,   F_z,rear = m (g a + a_x h) / L

  (static load plus longitudinal load transfer; ``a``, ``b`` the CG-to-axle
  distances, ``h`` the CG height, ``L`` the wheelbase). The wheels' spin
  inertia and rolling resistance are neglected.
* ``lateral_utilisation`` - ``A_y / g`` (signed).
* ``excitation`` - ``sqrt(A_x^2 + A_y^2) / g``, the used share of the friction
  circle (Gustafsson 1997: the slope is identifiable only when excited).
* ``yaw_rate_error`` - measured yaw rate minus the linear single-track
  (bicycle) model's steady-state yaw rate (Rajamani 2012 ch. 3)::

      r_ref = V_x delta / (L + K_us V_x^2),   delta = Steer_SW / steering_ratio

  with the understeer gradient ``K_us`` learnt by :meth:`FeaturePipeline.fit`
  (rad s^2 / m; ``K_us V_x^2`` has the unit of a length).

Window features (:meth:`FeaturePipeline.tabular`): per sequence channel its
mean, standard deviation, minimum, maximum and last-minus-first value, and
with derived signals also the least-squares **slip slope** of each axle
(Gustafsson 1997: ``F_x / F_z = k (kappa - delta)``, the slope ``k`` falls
with the road friction) and an indicator that the window's slip barely
varied (then the slope is set to 0).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt
from sklearn.exceptions import NotFittedError

from .._warn import warn
from ..data.channels import CHANNEL_NAMES, G_STANDARD, N_CHANNELS, from_si, to_si

FEATURE_SETS: tuple[str, ...] = ("raw", "derived", "both")
"""Feature sets a model can take: the 15 raw channels, the derived signals, or both."""

DERIVED_CHANNELS: tuple[str, ...] = (
    "slip_L1", "slip_L2", "slip_R1", "slip_R2",
    "fx_per_fz_front", "fx_per_fz_rear",
    "lateral_utilisation", "excitation", "yaw_rate_error",
)
"""Per-sample derived signals, in this order (dimensionless, ``yaw_rate_error`` in rad/s)."""

STATISTICS: tuple[str, ...] = ("mean", "std", "min", "max", "delta")
"""Window statistics of each sequence channel in :meth:`FeaturePipeline.tabular` (``delta`` = last - first)."""

WINDOW_FEATURES: tuple[str, ...] = (
    "slip_slope_front", "slip_slope_rear", "slip_slope_front_flat", "slip_slope_rear_flat",
)
"""Window-level derived features: least-squares slip slope per axle and its 'slip did not vary' flag."""

MIN_SLIP_SPEED_M_S = 1.0
"""``v_min`` of the slip denominator (m/s), so slips stay finite near standstill."""
MIN_SLIP_STD = 1e-4
"""Slip standard deviation in a window below which its slip slope is not estimated (set to 0, flagged)."""
MIN_NORMAL_LOAD_SHARE = 0.05
"""An axle's normal load is clipped below this share of the car's weight (against division by ~0)."""

# Learning the effective rolling radius and the understeer gradient (FeaturePipeline.fit)
RADIUS_MAX_AX_G = 0.05
RADIUS_MIN_SPEED_M_S = 5.0
RADIUS_MAX_TORQUE_NM = 10.0
UNDERSTEER_MAX_AY_G = 0.3
UNDERSTEER_MIN_SPEED_M_S = 5.0
UNDERSTEER_MIN_YAW_RATE = 0.02  # rad/s
MIN_FIT_SAMPLES = 20

CHANNEL_INDEX: dict[str, int] = {name: i for i, name in enumerate(CHANNEL_NAMES)}
"""Position of each channel on a window's last axis."""
_OMEGA = [CHANNEL_INDEX[c] for c in ("AVy_L1", "AVy_L2", "AVy_R1", "AVy_R2")]
_TORQUE = [CHANNEL_INDEX[c] for c in ("My_WC_L1", "My_WC_L2", "My_WC_R1", "My_WC_R2")]
_SIDE = np.array([-1.0, -1.0, 1.0, 1.0])  # left wheels see V_x - r t / 2, right ones V_x + r t / 2
_IS_FRONT = np.array([True, False, True, False])  # L1 L2 R1 R2


@dataclass(frozen=True)
class VehicleConstants:
    """The vehicle constants the derived features need (SI units).

    The defaults are the simulator's default car (``c_class_hatchback.json``,
    a front-wheel-drive C-segment hatchback with 205/55 R16 tyres); a test
    checks them against ``roadsurface.simulator.vehicle.default_vehicle()``.
    ``wheel_radius_m`` is the tyre's effective rolling radius at the static
    rear-wheel load (MF-Tyre 5.2, Pacejka 2012 ch. 8-9), used until
    :meth:`FeaturePipeline.fit` learns it from data.

    Parameters
    ----------
    mass_kg : float
        Total mass.
    wheelbase_m : float
        ``L``.
    cg_to_front_axle_m : float
        ``a``; the CG is ``b = L - a`` ahead of the rear axle.
    cg_height_m : float
        ``h``.
    track_front_m, track_rear_m : float
        Track widths.
    steering_ratio : float
        Steering-wheel angle / road-wheel angle.
    wheel_radius_m : float
        Effective rolling radius ``r_e``.
    driven_axle : {"front", "rear"}
        The driven axle; the other one rolls freely (its wheels give the
        speed reference and the rolling radius).
    understeer_gradient : float
        ``K_us`` (rad s^2 / m) of the linear single-track model,
        ``m / L (b / C_f - a / C_r)`` with the axle cornering stiffnesses at
        the static loads (Rajamani 2012 ch. 3), used until
        :meth:`FeaturePipeline.fit` learns it from data.

    Examples
    --------
    >>> VehicleConstants().cg_to_rear_axle_m
    1.607
    """

    mass_kg: float = 1420.0
    wheelbase_m: float = 2.637
    cg_to_front_axle_m: float = 1.03
    cg_height_m: float = 0.55
    track_front_m: float = 1.54
    track_rear_m: float = 1.52
    steering_ratio: float = 15.0
    wheel_radius_m: float = 0.308
    driven_axle: str = "front"
    understeer_gradient: float = 0.00104

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "driven_axle":
                continue
            value = getattr(self, f.name)
            signed = f.name == "understeer_gradient"  # negative when the car oversteers
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) \
                    or (value <= 0 and not signed):
                raise ValueError(f"vehicle constant {f.name} must be a {'finite' if signed else 'positive'} "
                                 f"number, got {value!r}")
        if self.cg_to_front_axle_m >= self.wheelbase_m:
            raise ValueError(f"vehicle constant cg_to_front_axle_m ({self.cg_to_front_axle_m} m) must be "
                             f"less than wheelbase_m ({self.wheelbase_m} m)")
        if self.driven_axle not in ("front", "rear"):
            raise ValueError(f"vehicle constant driven_axle must be 'front' or 'rear', got {self.driven_axle!r}")

    @property
    def cg_to_rear_axle_m(self) -> float:
        """``b = L - a`` (m)."""
        return round(self.wheelbase_m - self.cg_to_front_axle_m, 12)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Any, where: str = "vehicle") -> VehicleConstants:
        """Inverse of :meth:`to_dict`; unknown or missing keys raise ``ValueError`` naming ``where``."""
        if not isinstance(d, dict):
            raise ValueError(f"{where}: vehicle constants must be an object, got {type(d).__name__}")
        names = {f.name for f in fields(cls)}
        unknown, missing = sorted(set(d) - names), sorted(names - set(d))
        if unknown or missing:
            raise ValueError(f"{where}: vehicle constants have unknown keys {unknown} / missing keys {missing}")
        try:
            return cls(**d)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None


def check_feature_set(features: Any, model: str, supported: tuple[str, ...] = FEATURE_SETS) -> str:
    """Return ``features`` if ``model`` supports it, else raise ``ValueError`` naming both.

    Parameters
    ----------
    features : str
        The requested feature set.
    model : str
        The model's name, for the message.
    supported : tuple of str
        The feature sets the model supports.

    Returns
    -------
    str

    Examples
    --------
    >>> check_feature_set("both", "LSTMClassifier")
    'both'
    """
    if not isinstance(features, str) or features not in supported:
        raise ValueError(f"{model}: unknown or unsupported feature set features={features!r}; "
                         f"{model} supports {', '.join(repr(s) for s in supported)}")
    return features


def as_windows(X: npt.ArrayLike, where: str = "windows") -> npt.NDArray[np.float64]:
    """``X`` as float64 windows ``(n, W, 15)``; 2-D ``(n, W * 15)`` is reshaped.

    Raises ``ValueError`` naming ``where`` and the shape when the last axis is
    not the 15 channels of Table 5.1.
    """
    x = np.asarray(X, dtype=np.float64)
    if x.ndim == 2 and x.shape[1] > 0 and x.shape[1] % N_CHANNELS == 0:
        x = x.reshape(x.shape[0], x.shape[1] // N_CHANNELS, N_CHANNELS)
    if x.ndim != 3 or x.shape[2] != N_CHANNELS or x.shape[1] < 1:
        raise ValueError(f"{where}: need windows of shape (n, W, {N_CHANNELS}) (the channels "
                         f"{', '.join(CHANNEL_NAMES)}) or (n, W * {N_CHANNELS}), got shape {x.shape}")
    return x


def raw_windows(X: npt.ArrayLike, normaliser: Any = None) -> npt.NDArray[np.float64]:
    """Physical (SI) windows from a model's input.

    Parameters
    ----------
    X : array of shape (n, W, 15) or (n, W * 15)
        Normalised windows (with ``normaliser``) or thesis-unit windows (without).
    normaliser : Normaliser or None
        The fitted :class:`~roadsurface.data.windows.Normaliser` the windows
        were made with; its ``inverse_transform`` gives SI. None: ``X`` is in
        thesis units (rpm, deg/s, g, Nm, deg, km/h) and is converted to SI.

    Returns
    -------
    ndarray of float64, shape (n, W, 15)
        SI units (rad/s, m/s^2, N m, rad, m/s).

    Examples
    --------
    >>> x = np.zeros((1, 2, 15)); x[..., 13] = 36.0   # Vx_SM 36 km/h
    >>> float(raw_windows(x)[0, 0, 13])
    10.0
    """
    x = as_windows(X)
    if normaliser is None:
        return to_si(x)
    n_in = getattr(normaliser, "n_features_in_", None)
    if n_in != N_CHANNELS:
        raise ValueError(f"the normaliser was fitted on {n_in} channels, the windows have {N_CHANNELS}")
    return np.asarray(normaliser.inverse_transform(x), dtype=np.float64)


def thesis_units(X_si: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """SI windows back to thesis units (:func:`~roadsurface.data.channels.from_si`)."""
    return from_si(as_windows(X_si))


def _huber_slope(x: np.ndarray, y: np.ndarray, iterations: int = 20) -> float:
    """Slope of ``y = k x`` (no intercept) by Huber IRLS (c = 1.345 MAD scale; Huber 1981)."""
    w = np.ones_like(x)
    k = float(np.sum(x * y) / max(np.sum(x * x), 1e-300))
    for _ in range(iterations):
        res = y - k * x
        scale = 1.4826 * float(np.median(np.abs(res - np.median(res))))
        if scale <= 0:
            break
        u = np.abs(res) / (1.345 * scale)
        w = np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
        k_new = float(np.sum(w * x * y) / max(np.sum(w * x * x), 1e-300))
        if abs(k_new - k) <= 1e-10 * max(abs(k), 1e-12):
            k = k_new
            break
        k = k_new
    return k


def window_slope(x: np.ndarray, y: np.ndarray, min_std: float = MIN_SLIP_STD) -> tuple[np.ndarray, np.ndarray]:
    """Per-window least-squares slope of ``y`` on ``x`` (with intercept), shape ``(n, W)`` each.

    Returns ``(slope, flat)``: ``flat`` is 1.0 where ``x``'s standard deviation
    in the window is below ``min_std`` (then ``slope`` is 0), else 0.0.
    """
    xc = x - x.mean(axis=1, keepdims=True)
    yc = y - y.mean(axis=1, keepdims=True)
    var = np.mean(xc * xc, axis=1)
    flat = var < min_std**2
    slope = np.where(flat, 0.0, np.mean(xc * yc, axis=1) / np.where(flat, 1.0, var))
    return slope, flat.astype(np.float64)


class FeaturePipeline:
    """Raw channels -> model features (per sample and per window), fitted on training windows.

    Parameters
    ----------
    features : {"raw", "derived", "both"}
        ``"raw"``: the 15 channels unchanged (SI); ``"derived"``:
        :data:`DERIVED_CHANNELS`; ``"both"``: the 15 channels then the derived ones.
    vehicle : VehicleConstants, optional
        The car (default: the simulator's default car).

    Attributes
    ----------
    wheel_radius_ : float
        Effective rolling radius (m) learnt by :meth:`fit` (the vehicle's
        constant when the training windows hold too few free-rolling samples).
    understeer_gradient_ : float
        ``K_us`` (rad s^2 / m) learnt by :meth:`fit`.
    n_radius_samples_, n_understeer_samples_ : int
        Training samples each was learnt from (0: the fallback was used).
    sequence_names, tabular_names : tuple of str
        Names of the columns of :meth:`sequence` and :meth:`tabular`.

    Examples
    --------
    >>> x = np.zeros((4, 10, 15)); x[..., 13] = 20.0; x[..., [0, 1, 2, 3]] = 20.0 / 0.3
    >>> pipe = FeaturePipeline("derived").fit(x)
    >>> round(pipe.wheel_radius_, 3)
    0.3
    >>> pipe.sequence(x).shape, pipe.tabular(x).shape
    ((4, 10, 9), (4, 49))
    """

    def __init__(self, features: str = "raw", vehicle: VehicleConstants | None = None) -> None:
        self.features = check_feature_set(features, "FeaturePipeline")
        if vehicle is not None and not isinstance(vehicle, VehicleConstants):
            raise ValueError(f"FeaturePipeline: vehicle must be VehicleConstants, got {type(vehicle).__name__}")
        self.vehicle = vehicle if vehicle is not None else VehicleConstants()

    # ---------------------------------------------------------------- fitting
    def fit(self, X_raw: npt.ArrayLike) -> FeaturePipeline:  # noqa: N803 - scikit-learn's name
        """Learn the effective rolling radius and the understeer gradient from SI training windows.

        * ``r_e``: median of ``v_xi / omega_i`` over the free-rolling
          (non-driven) axle's wheels at samples with ``|A_x| < 0.05 g``,
          ``V_x > 5 m/s`` and ``|My_WC| < 10 N m`` (no brake torque), where
          ``v_xi`` is the wheel's ground speed (yaw corrected).
        * ``K_us``: Huber-robust least squares of ``V_x delta - r L = K_us r V_x^2``
          (the single-track reference solved for ``K_us``) over quasi-steady
          samples: ``|A_y| < 0.3 g``, ``V_x > 5 m/s``, ``|r| > 0.02 rad/s`` and a
          yaw rate that changed by less than 10 % since the previous sample.

        Each falls back to the vehicle's constant when fewer than 20 samples
        qualify (the radius with a warning: the slips depend on it; straight
        driving alone leaves ``K_us`` unidentifiable and does not warn).

        Parameters
        ----------
        X_raw : array of shape (n, W, 15)
            Training windows in SI units (:func:`raw_windows`).

        Returns
        -------
        self
        """
        x = as_windows(X_raw, "FeaturePipeline.fit")
        v = self.vehicle
        vx, ax, ay, yaw = x[..., CHANNEL_INDEX["Vx_SM"]], x[..., CHANNEL_INDEX["Ax_SM"]], x[..., CHANNEL_INDEX["Ay_SM"]], x[..., CHANNEL_INDEX["AVz"]]
        # effective rolling radius on the free-rolling axle
        free = ~_IS_FRONT if v.driven_axle == "front" else _IS_FRONT
        track = np.where(_IS_FRONT, v.track_front_m, v.track_rear_m)
        v_wheel = vx[..., None] + _SIDE * yaw[..., None] * track / 2.0
        omega = x[..., _OMEGA]
        torque = x[..., _TORQUE]
        ok = ((np.abs(ax) < RADIUS_MAX_AX_G * G_STANDARD) & (vx > RADIUS_MIN_SPEED_M_S))[..., None] \
            & (np.abs(torque) < RADIUS_MAX_TORQUE_NM) & (omega > 0.5) & free
        ratios = v_wheel[ok] / omega[ok]
        if ratios.size >= MIN_FIT_SAMPLES:
            self.wheel_radius_ = float(np.median(ratios))
            self.n_radius_samples_ = int(ratios.size)
        else:
            warn(f"FeaturePipeline: only {ratios.size} free-rolling training samples (|Ax| < "
                 f"{RADIUS_MAX_AX_G} g, Vx > {RADIUS_MIN_SPEED_M_S} m/s); the effective rolling radius "
                 f"is the vehicle constant {v.wheel_radius_m} m")
            self.wheel_radius_ = float(v.wheel_radius_m)
            self.n_radius_samples_ = 0
        # understeer gradient on quasi-steady samples
        delta = x[..., CHANNEL_INDEX["Steer_SW"]] / v.steering_ratio
        steady = np.zeros(yaw.shape, dtype=bool)
        steady[:, 1:] = np.abs(np.diff(yaw, axis=1)) < 0.1 * np.abs(yaw[:, 1:])
        q = steady & (np.abs(ay) < UNDERSTEER_MAX_AY_G * G_STANDARD) & (vx > UNDERSTEER_MIN_SPEED_M_S) \
            & (np.abs(yaw) > UNDERSTEER_MIN_YAW_RATE)
        if int(q.sum()) >= MIN_FIT_SAMPLES:
            lhs = vx[q] * delta[q] - yaw[q] * v.wheelbase_m
            rhs = yaw[q] * vx[q] ** 2
            self.understeer_gradient_ = _huber_slope(rhs, lhs)
            self.n_understeer_samples_ = int(q.sum())
        else:
            self.understeer_gradient_ = float(v.understeer_gradient)
            self.n_understeer_samples_ = 0
        self._set_names()
        return self

    def _set_names(self) -> None:
        raw, der = CHANNEL_NAMES, DERIVED_CHANNELS
        self.sequence_names: tuple[str, ...] = {"raw": raw, "derived": der, "both": raw + der}[self.features]
        stats = tuple(f"{c}_{s}" for c in self.sequence_names for s in STATISTICS)
        self.tabular_names: tuple[str, ...] = stats + (WINDOW_FEATURES if self.features != "raw" else ())

    def _check_fitted(self) -> None:
        if not hasattr(self, "wheel_radius_"):
            raise NotFittedError("FeaturePipeline is not fitted; call fit() on the training windows first")

    # ------------------------------------------------------------- signals
    def slips(self, X_raw: npt.ArrayLike) -> npt.NDArray[np.float64]:  # noqa: N803
        """Longitudinal slip ratio of each wheel, shape ``(n, W, 4)`` in L1, L2, R1, R2 order.

        ``kappa_i = (omega_i r_e - v_xi) / max(|v_xi|, v_min)`` with
        ``v_xi = V_x -/+ yaw_rate * track / 2`` (Pacejka 2012 ch. 2).
        """
        self._check_fitted()
        return _slips(as_windows(X_raw), self.vehicle, self.wheel_radius_)

    def normal_loads(self, X_raw: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:  # noqa: N803
        """Front and rear axle normal loads (N), each ``(n, W)``: static load plus longitudinal transfer."""
        return axle_loads(as_windows(X_raw)[..., CHANNEL_INDEX["Ax_SM"]], self.vehicle)

    def derived(self, X_raw: npt.ArrayLike) -> npt.NDArray[np.float64]:  # noqa: N803
        """The :data:`DERIVED_CHANNELS` of each sample, shape ``(n, W, 9)`` float64."""
        self._check_fitted()
        x = as_windows(X_raw)
        v, r_e = self.vehicle, self.wheel_radius_
        kappa = _slips(x, v, r_e)
        fz_f, fz_r = axle_loads(x[..., CHANNEL_INDEX["Ax_SM"]], v)
        torque = x[..., _TORQUE]
        fx_f = (torque[..., 0] + torque[..., 2]) / r_e / fz_f
        fx_r = (torque[..., 1] + torque[..., 3]) / r_e / fz_r
        ax, ay = x[..., CHANNEL_INDEX["Ax_SM"]], x[..., CHANNEL_INDEX["Ay_SM"]]
        vx, yaw = x[..., CHANNEL_INDEX["Vx_SM"]], x[..., CHANNEL_INDEX["AVz"]]
        delta = x[..., CHANNEL_INDEX["Steer_SW"]] / v.steering_ratio
        denom = np.maximum(v.wheelbase_m + self.understeer_gradient_ * vx**2, 0.1 * v.wheelbase_m)
        yaw_ref = vx * delta / denom
        return np.concatenate([
            kappa,
            np.stack([fx_f, fx_r, ay / G_STANDARD, np.hypot(ax, ay) / G_STANDARD, yaw - yaw_ref], axis=-1),
        ], axis=-1)

    def sequence(self, X_raw: npt.ArrayLike) -> npt.NDArray[np.float32]:  # noqa: N803
        """Per-sample model inputs, shape ``(n, W, len(sequence_names))`` float32.

        Parameters
        ----------
        X_raw : array of shape (n, W, 15)
            SI windows (:func:`raw_windows`).

        Returns
        -------
        ndarray of float32
        """
        self._check_fitted()
        x = as_windows(X_raw)
        if self.features == "raw":
            return x.astype(np.float32)
        d = self.derived(x)
        out = d if self.features == "derived" else np.concatenate([x, d], axis=-1)
        return out.astype(np.float32)

    def tabular(self, X_raw: npt.ArrayLike) -> npt.NDArray[np.float32]:  # noqa: N803
        """Window statistics, shape ``(n, len(tabular_names))`` float32.

        Per sequence channel (channel-major): mean, std, min, max, last - first
        (:data:`STATISTICS`); with derived features also :data:`WINDOW_FEATURES`:
        the least-squares slope of ``fx_per_fz_front`` on the mean front slip
        (and rear), 0 where the slip's standard deviation is below
        :data:`MIN_SLIP_STD`, with a 0/1 flag for that.

        Parameters
        ----------
        X_raw : array of shape (n, W, 15)
            SI windows (:func:`raw_windows`).

        Returns
        -------
        ndarray of float32
        """
        self._check_fitted()
        x = as_windows(X_raw)
        d = self.derived(x) if self.features != "raw" else None
        seq = x if d is None else (d if self.features == "derived" else np.concatenate([x, d], axis=-1))
        stats = np.stack([
            seq.mean(axis=1), seq.std(axis=1), seq.min(axis=1), seq.max(axis=1), seq[:, -1] - seq[:, 0],
        ], axis=-1).reshape(seq.shape[0], -1)
        if d is None:
            return stats.astype(np.float32)
        front_slip = 0.5 * (d[..., 0] + d[..., 2])
        rear_slip = 0.5 * (d[..., 1] + d[..., 3])
        s_f, flat_f = window_slope(front_slip, d[..., 4])
        s_r, flat_r = window_slope(rear_slip, d[..., 5])
        return np.concatenate([stats, np.stack([s_f, s_r, flat_f, flat_r], axis=-1)], axis=1).astype(np.float32)

    # --------------------------------------------------------------- saving
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (feature set, vehicle constants, learnt constants)."""
        self._check_fitted()
        return {
            "features": self.features,
            "vehicle": self.vehicle.to_dict(),
            "wheel_radius_m": self.wheel_radius_,
            "understeer_gradient_rad_s2_per_m": self.understeer_gradient_,
            "n_radius_samples": self.n_radius_samples_,
            "n_understeer_samples": self.n_understeer_samples_,
            "sequence_names": list(self.sequence_names),
            "tabular_names": list(self.tabular_names),
        }

    @classmethod
    def from_dict(cls, d: Any, where: str = "feature pipeline") -> FeaturePipeline:
        """Inverse of :meth:`to_dict`; a malformed entry raises ``ValueError`` naming ``where``."""
        if not isinstance(d, dict):
            raise ValueError(f"{where}: a feature pipeline must be an object, got {type(d).__name__}")
        try:
            pipe = cls(d["features"], VehicleConstants.from_dict(d["vehicle"], f"{where}: vehicle"))
            pipe.wheel_radius_ = float(d["wheel_radius_m"])
            pipe.understeer_gradient_ = float(d["understeer_gradient_rad_s2_per_m"])
            pipe.n_radius_samples_ = int(d["n_radius_samples"])
            pipe.n_understeer_samples_ = int(d["n_understeer_samples"])
        except KeyError as exc:
            raise ValueError(f"{where}: missing key {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None
        if not (math.isfinite(pipe.wheel_radius_) and pipe.wheel_radius_ > 0
                and math.isfinite(pipe.understeer_gradient_)):
            raise ValueError(f"{where}: wheel_radius_m must be positive and understeer gradient finite, got "
                             f"{pipe.wheel_radius_}, {pipe.understeer_gradient_}")
        pipe._set_names()
        for key in ("sequence_names", "tabular_names"):
            if key in d and list(d[key]) != list(getattr(pipe, key)):
                raise ValueError(f"{where}: {key} {d[key]} do not match this software's {list(getattr(pipe, key))}")
        return pipe

    def __repr__(self) -> str:
        return f"FeaturePipeline(features={self.features!r})"


def _slips(x: np.ndarray, v: VehicleConstants, r_e: float) -> np.ndarray:
    """Slip ratio per wheel (L1, L2, R1, R2), shape ``(n, W, 4)``."""
    vx, yaw = x[..., CHANNEL_INDEX["Vx_SM"]], x[..., CHANNEL_INDEX["AVz"]]
    track = np.where(_IS_FRONT, v.track_front_m, v.track_rear_m)
    v_wheel = vx[..., None] + _SIDE * yaw[..., None] * track / 2.0
    return (x[..., _OMEGA] * r_e - v_wheel) / np.maximum(np.abs(v_wheel), MIN_SLIP_SPEED_M_S)


def axle_loads(ax: np.ndarray, v: VehicleConstants) -> tuple[np.ndarray, np.ndarray]:
    """Front and rear axle normal loads (N) at longitudinal acceleration ``ax`` (m/s^2).

    ``F_z,front = m (g b - a_x h) / L``, ``F_z,rear = m (g a + a_x h) / L``:
    static load plus the longitudinal load transfer ``m a_x h / L``
    (Rajamani 2012 ch. 4), each clipped below at
    :data:`MIN_NORMAL_LOAD_SHARE` of the weight.

    Examples
    --------
    >>> [round(float(f)) for f in axle_loads(np.array(0.0), VehicleConstants())]
    [8486, 5439]
    """
    m, g, L, h = v.mass_kg, G_STANDARD, v.wheelbase_m, v.cg_height_m
    transfer = m * ax * h / L
    floor = MIN_NORMAL_LOAD_SHARE * m * g
    fz_f = np.maximum(m * g * v.cg_to_rear_axle_m / L - transfer, floor)
    fz_r = np.maximum(m * g * v.cg_to_front_axle_m / L + transfer, floor)
    return fz_f, fz_r
