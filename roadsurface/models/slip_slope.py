"""The model-based baseline: slip-slope friction estimation (Gustafsson 1997; Rajamani et al. 2012).

In the linear range of a tyre the normalised longitudinal force grows in
proportion to the wheel slip, ``F_x / F_z = k (kappa - delta)``, and the
**slip slope** ``k`` is smaller on slippery roads (Gustafsson 1997, "Slip-based
tire-road friction estimation", Automatica 33(6):1087-1099; the simulator
scales the slip stiffness by ``(mu / 0.9) ** 0.5``). The industry has
estimated ``k`` with recursive least squares for decades (Gustafsson 1997;
Rajamani, Phanomchoeng, Piyabongkarn & Lew 2012, "Algorithms for real-time
estimation of individual wheel tire-road friction coefficients", IEEE/ASME
Trans. Mechatronics 17(6):1183-1195). :class:`SlipSlopeClassifier` does so per
window (equations in ``docs/features.md``):

1. **Signals** (SI; :mod:`roadsurface.models.features`). Speed reference from
   the non-driven wheels (``speed_reference="wheels"``; the default car is
   front-wheel drive): ``V_ref = r_e (omega_L + omega_R) / 2`` of the free
   axle (its centre moves at ``V_x``), or the ``Vx_SM`` channel
   (``"vx"``). Driven-axle slip ``kappa = (r_e omega_driven - v_d) /
   max(|v_d|, v_min)`` where ``v_d`` is the driven axle centre's speed along
   the wheels (``V_x cos delta + (V_y + a r) sin delta`` for a steered front
   axle, Rajamani 2012 ch. 2). Normalised force ``y = (My_WC_L +
   My_WC_R) / r_e / F_z,axle`` with the axle load from the static load and
   the longitudinal load transfer.
2. **Recursive least squares with forgetting** (Gustafsson 1997;
   Ljung 1999 ch. 11) of ``y_t = theta^T phi_t``, ``phi_t = [kappa_t, 1]``,
   ``theta = [k, c]``, over the window's samples in order (all windows at once)::

       K_t     = P phi / (lambda + phi^T P phi)
       theta_t = theta + K_t (y_t - phi^T theta)
       P_t     = (P - K_t phi^T P) / lambda

   from ``theta_0 = [slope_prior, offset_prior]`` and ``P_0 =
   diag(slope_prior_var, offset_prior_var)`` (a prior, relative to the noise
   variance). The offset ``c`` stands for Gustafsson's ``-k delta`` (a
   rolling-radius mismatch) plus the rolling-resistance moment in ``My_WC``;
   a 1 s window rarely excites enough to separate it from the slope, so by
   default it is held near 0.01 (chosen on validation runs: a free offset
   leaves the slope at chance). Samples below ``min_speed`` or
   (with the wheel reference) with torque on the reference wheels (braking)
   do not update.
3. **Excitation gate**: a window with fewer than ``min_samples`` updates, a
   largest ``|y|`` below ``min_force`` or a slip range below
   ``min_slip_range`` has no slope information; it gets the training class
   shares (the class prior).
4. **Slope to surface**: ``z = log(clip(k, 0.01, 1000))``. The classes are
   ordered by their training median of ``z``; thresholds between consecutive
   classes are chosen to maximise the training accuracy, by default the
   balanced one (``class_weight="balanced"``; exact search over the
   quantiles of ``z``). ``predict_proba`` is the adjacent-category logit model
   whose decision boundaries are those thresholds,
   ``log p_k - log p_{k-1} = s_k (z - t_k)``, with the scales ``s_k > 0``
   fitted by maximum likelihood on the training windows, so that the
   probabilities can be calibrated.
5. **Friction-circle bound** (``utilisation_bound=True``): a window that used
   ``sqrt(A_x^2 + A_y^2) / g = u`` needs ``mu >= u`` (Rajamani 2012 ch. 13),
   so a class whose training windows (``utilisation_quantile`` of them)
   never used that much is ruled out: its probability is 0 when ``u`` exceeds
   its cap ``cap_k`` (the quantile of the class's training utilisation,
   non-decreasing along the friction order; the highest class has none),
   and the other classes share the probability. The probabilities are
   smooth in the slope and jump at the caps.
6. ``predict_mu`` (when fitted with ``mu``): isotonic regression of ``mu`` on
   ``z`` (monotone increasing), at least ``u`` with the bound; gated windows
   get the training mean of ``mu``.

A lateral (cornering-stiffness) variant is not implemented.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import NotFittedError
from sklearn.isotonic import IsotonicRegression
from sklearn.preprocessing import LabelEncoder

from ..data.channels import CHANNEL_NAMES, G_STANDARD, N_CHANNELS
from .features import (
    CHANNEL_INDEX,
    MIN_SLIP_SPEED_M_S,
    FeaturePipeline,
    VehicleConstants,
    axle_loads,
    check_feature_set,
    raw_windows,
)
from .persistence import (
    ModelFileError,
    check_channels,
    load_npz,
    register_model,
    save_model,
    save_npz,
)

ARRAYS_FILE = "slip_slope.npz"
NORMALISER_FILE = "normaliser.json"
SLIP_SLOPE_FORMAT = 1
SLOPE_RANGE = (1e-2, 1e3)
"""Slopes are clipped to this range before the logarithm ``z = log k``."""
MODEL = "SlipSlopeClassifier"


def _check_params(est: SlipSlopeClassifier) -> VehicleConstants:
    check_feature_set(est.features, MODEL, ("derived",))
    if not (isinstance(est.forgetting, (int, float)) and 0 < est.forgetting <= 1):
        raise ValueError(f"{MODEL}: forgetting must be in (0, 1], got {est.forgetting!r}")
    if est.driven_axle not in ("front", "rear"):
        raise ValueError(f"{MODEL}: driven_axle must be 'front' or 'rear', got {est.driven_axle!r}")
    if est.speed_reference not in ("wheels", "vx"):
        raise ValueError(f"{MODEL}: speed_reference must be 'wheels' or 'vx', got {est.speed_reference!r}")
    for name in ("slope_prior_var", "offset_prior_var"):
        value = getattr(est, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{MODEL}: {name} must be a positive number, got {value!r}")
    for name in ("min_force", "min_slip_range", "min_speed", "slope_prior", "offset_prior"):
        value = getattr(est, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ValueError(f"{MODEL}: {name} must be a finite number, got {value!r}")
    if not (isinstance(est.min_samples, int) and est.min_samples >= 2):
        raise ValueError(f"{MODEL}: min_samples must be an integer >= 2, got {est.min_samples!r}")
    if est.class_weight not in (None, "balanced"):
        raise ValueError(f"{MODEL}: class_weight must be None or 'balanced', got {est.class_weight!r}")
    if not (isinstance(est.utilisation_quantile, (int, float)) and 0 < est.utilisation_quantile <= 1):
        raise ValueError(f"{MODEL}: utilisation_quantile must be in (0, 1], got {est.utilisation_quantile!r}")
    v = est.vehicle
    if v is None:
        vehicle = VehicleConstants()
    elif isinstance(v, VehicleConstants):
        vehicle = v
    elif isinstance(v, dict):
        vehicle = VehicleConstants.from_dict({**VehicleConstants().to_dict(), **v}, f"{MODEL}: vehicle")
    else:
        raise ValueError(f"{MODEL}: vehicle must be VehicleConstants, a dict or None, got {type(v).__name__}")
    return dataclasses.replace(vehicle, driven_axle=est.driven_axle)


def rls_slope(
    kappa: npt.ArrayLike,
    y: npt.ArrayLike,
    update: npt.ArrayLike | None = None,
    forgetting: float = 0.95,
    prior: tuple[float, float] = (10.0, 0.0),
    prior_var: tuple[float, float] = (1e8, 1e8),
) -> npt.NDArray[np.float64]:
    """Recursive least squares of ``y = k kappa + c`` over each row, all rows at once.

    Parameters
    ----------
    kappa, y : arrays of shape (n, W)
        Regressor (slip) and target (normalised force) per window and sample.
    update : bool array of shape (n, W), optional
        Samples that update the estimate (default: all).
    forgetting : float
        Forgetting factor ``lambda`` in (0, 1].
    prior, prior_var : (float, float)
        ``theta_0 = [k_0, c_0]`` and the diagonal of ``P_0`` (RLS's ``P`` is the
        parameter covariance over the noise variance of ``y``; large values
        make the result the least-squares fit of the window).

    Returns
    -------
    ndarray of shape (n, 2)
        ``[k, c]`` after each row's last sample.

    Examples
    --------
    >>> s = np.linspace(0.0, 0.02, 10)[None]
    >>> rls_slope(s, 15.0 * s + 0.01).round(3).tolist()
    [[15.0, 0.01]]
    """
    k_arr = np.asarray(kappa, dtype=np.float64)
    y_arr = np.asarray(y, dtype=np.float64)
    if k_arr.ndim != 2 or y_arr.shape != k_arr.shape:
        raise ValueError(f"kappa and y must have the same shape (n, W), got {k_arr.shape} and {y_arr.shape}")
    n, w = k_arr.shape
    upd = np.ones((n, w), dtype=bool) if update is None else np.asarray(update, dtype=bool)
    lam = float(forgetting)
    th0, th1 = np.full(n, float(prior[0])), np.full(n, float(prior[1]))
    p00, p01, p11 = np.full(n, float(prior_var[0])), np.zeros(n), np.full(n, float(prior_var[1]))
    for t in range(w):  # loop over the W samples; vectorised over the windows
        k, m = k_arr[:, t], upd[:, t]
        g0, g1 = p00 * k + p01, p01 * k + p11  # P phi
        den = lam + k * g0 + g1
        k0, k1 = g0 / den, g1 / den
        e = y_arr[:, t] - (th0 * k + th1)
        th0, th1 = np.where(m, th0 + k0 * e, th0), np.where(m, th1 + k1 * e, th1)
        p00, p01, p11 = (np.where(m, (p00 - k0 * g0) / lam, p00), np.where(m, (p01 - k0 * g1) / lam, p01),
                         np.where(m, (p11 - k1 * g1) / lam, p11))
    return np.stack([th0, th1], axis=1)


def best_thresholds(
    z: np.ndarray, codes: np.ndarray, order: np.ndarray, weights: np.ndarray | None = None,
    n_candidates: int = 256,
) -> np.ndarray:
    """Thresholds ``t_1 <= ... <= t_{m-1}`` on ``z`` maximising the accuracy of ``order[k]`` between ``t_k, t_{k+1}``.

    Exact over the candidates (midpoints between quantiles of ``z``, plus
    one below and one above all of them) by dynamic programming. ``weights``
    (one per class code) weights each class's windows, e.g. ``1 / count``
    for the balanced accuracy.

    Examples
    --------
    >>> z = np.array([0.0, 0.1, 1.0, 1.1, 2.0, 2.1]); c = np.array([0, 0, 1, 1, 2, 2])
    >>> best_thresholds(z, c, np.array([0, 1, 2])).round(2).tolist()
    [0.55, 1.55]
    """
    m = len(order)
    if m < 2:
        return np.zeros(0)
    q = np.unique(np.quantile(z, np.linspace(0.0, 1.0, n_candidates)))
    cand = np.concatenate([[q[0] - 1.0], (q[:-1] + q[1:]) / 2.0, [q[-1] + 1.0]])
    # cnt[k, i]: windows of class order[k] with z < cand[i]
    w = np.ones(int(codes.max()) + 1 if codes.size else 1) if weights is None else np.asarray(weights, float)
    cnt = np.stack([np.searchsorted(np.sort(z[codes == c]), cand, side="left") * w[c] for c in order])
    totals = np.array([np.sum(codes == c) * w[c] for c in order], dtype=np.float64)
    best = cnt[0].copy()  # threshold 1 at cand[i]: class 0 gets z < cand[i]
    back = []
    for k in range(1, m - 1):
        score = best - cnt[k]
        run_max = np.maximum.accumulate(score)
        idx = np.arange(len(cand))
        is_new = score >= run_max
        arg = np.maximum.accumulate(np.where(is_new, idx, 0))
        back.append(arg)
        best = cnt[k] + run_max
    final = best + totals[m - 1] - cnt[m - 1]
    j = int(np.argmax(final))
    picks = [j]
    for arg in reversed(back):
        j = int(arg[j])
        picks.append(j)
    chosen = picks[::-1]
    # each threshold to the middle of its plateau of equal accuracy (the others held), not its edge
    for i in range(m - 1):
        gain = cnt[i] - cnt[i + 1]  # score of threshold i at each candidate, up to a constant
        lo = chosen[i - 1] if i > 0 else 0
        hi = chosen[i + 1] if i < m - 2 else len(cand) - 1
        left = right = chosen[i]
        while left > lo and gain[left - 1] == gain[chosen[i]]:
            left -= 1
        while right < hi and gain[right + 1] == gain[chosen[i]]:
            right += 1
        chosen[i] = (left + right) // 2
    return cand[np.array(chosen)]


@register_model("slip_slope_classifier")
class SlipSlopeClassifier(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """Road surface from the slip slope of each window (model-based baseline; see the module docstring).

    Parameters
    ----------
    forgetting : float, default 0.95
        RLS forgetting factor ``lambda`` per sample.
    driven_axle : {"front", "rear"}, default "front"
        The driven axle, whose slip is regressed; the other one is the speed reference.
    speed_reference : {"wheels", "vx"}, default "wheels"
        Vehicle speed from the non-driven wheels or from the ``Vx_SM`` channel.
    min_force : float, default 0.02
        Excitation gate: largest ``|F_x / F_z|`` a window needs.
    min_slip_range : float, default 0.0
        Excitation gate: slip range (max - min) a window needs.
    min_samples : int, default 3
        Excitation gate: samples that updated the estimate.
    min_speed : float, default 5.0
        Samples below this reference speed (m/s) do not update.
    slope_prior, slope_prior_var : float, default 10.0, 1e6
        RLS start value of the slope ``k`` and its entry of ``P_0`` (relative
        to the noise variance of ``F_x / F_z``; 1e6 leaves the slope to the data).
    offset_prior, offset_prior_var : float, default 0.01, 1e-4
        The same for the offset ``c``: 0.01 is the rolling-resistance share of
        ``My_WC``, and the small variance holds the offset there (a 1 s window
        cannot separate slope and offset). The defaults were chosen on the
        thesis catalog's validation runs (``docs/features.md``).
    utilisation_bound : bool, default True
        Apply the friction-circle bound ``mu >= sqrt(A_x^2 + A_y^2) / g``.
    utilisation_quantile : float, default 0.99
        Quantile of a class's training utilisation taken as its cap.
    class_weight : {None, "balanced"}, default "balanced"
        None: thresholds maximise the training accuracy and the scales the
        likelihood; "balanced": each class weighs as much as the others
        (balanced accuracy, class-weighted likelihood; the prior of windows
        without excitation stays the training class shares).
    features : {"derived"}, default "derived"
        Feature set (only the derived physical signals).
    vehicle : VehicleConstants or dict, optional
        The car (default: the simulator's default car).
    normaliser : Normaliser, optional
        The normalisation the input windows went through (saved with the
        model); None: windows in thesis units.

    Attributes
    ----------
    classes_ : ndarray
        The training labels, sorted.
    order_ : ndarray of int
        Class indices (into ``classes_``) by increasing median slope.
    thresholds_ : ndarray
        ``log k`` thresholds between consecutive classes of ``order_``.
    scales_ : ndarray
        Logistic scales ``s_k`` of the thresholds.
    caps_ : ndarray
        Utilisation cap of each class (``inf`` for the highest-friction one).
    prior_ : ndarray
        Training class shares (probabilities of windows without excitation).
    pipeline_ : FeaturePipeline
        Rolling radius and the other constants learnt from the training windows.
    informative_share_ : float
        Share of the training windows that passed the excitation gate.

    Examples
    --------
    >>> from roadsurface.models.features import thesis_units
    >>> rng = np.random.default_rng(0)
    >>> X = np.zeros((60, 10, 15)); X[..., 13] = 20.0; X[..., [1, 3]] = 20.0 / 0.308
    >>> slip = rng.uniform(0.0, 0.02, (60, 10)); c = np.repeat([5.0, 15.0, 30.0], 20)[:, None]
    >>> X[..., 0] = X[..., 2] = 20.0 * (1 + slip) / 0.308
    >>> X[..., 7] = X[..., 9] = c * slip * 8486.2 * 0.308 / 2
    >>> clf = SlipSlopeClassifier(offset_prior=0.0).fit(thesis_units(X), np.repeat(["ice", "wet", "dry"], 20))
    >>> float(clf.score(thesis_units(X), np.repeat(["ice", "wet", "dry"], 20)))
    1.0
    """

    _config_excluded: tuple[str, ...] = ("normaliser",)

    def __init__(
        self,
        forgetting: float = 0.95,
        driven_axle: str = "front",
        speed_reference: str = "wheels",
        min_force: float = 0.02,
        min_slip_range: float = 0.0,
        min_samples: int = 3,
        min_speed: float = 5.0,
        slope_prior: float = 10.0,
        slope_prior_var: float = 1e6,
        offset_prior: float = 0.01,
        offset_prior_var: float = 1e-4,
        utilisation_bound: bool = True,
        utilisation_quantile: float = 0.99,
        class_weight: str | None = "balanced",
        features: str = "derived",
        vehicle: VehicleConstants | dict[str, Any] | None = None,
        normaliser: Any = None,
    ) -> None:
        self.forgetting = forgetting
        self.driven_axle = driven_axle
        self.speed_reference = speed_reference
        self.min_force = min_force
        self.min_slip_range = min_slip_range
        self.min_samples = min_samples
        self.min_speed = min_speed
        self.slope_prior = slope_prior
        self.slope_prior_var = slope_prior_var
        self.offset_prior = offset_prior
        self.offset_prior_var = offset_prior_var
        self.utilisation_bound = utilisation_bound
        self.utilisation_quantile = utilisation_quantile
        self.class_weight = class_weight
        self.features = features
        self.vehicle = vehicle
        self.normaliser = normaliser

    # ------------------------------------------------------------------ input
    def _raw(self, X: npt.ArrayLike) -> np.ndarray:
        x = np.asarray(X, dtype=np.float64)
        if x.ndim == 2 and x.shape[1] % N_CHANNELS != 0:
            raise ValueError(f"{MODEL}: needs windows of the {N_CHANNELS} channels of Table 5.1, shape (n, W, "
                             f"{N_CHANNELS}) or (n, W * {N_CHANNELS}); got shape {x.shape} (generic tabular "
                             "columns have no wheel speeds or torques to estimate a slip slope from)")
        if x.ndim not in (2, 3):
            raise ValueError(f"{MODEL}: expected 2-D or 3-D windows, got shape {x.shape}")
        if x.shape[0] == 0:
            raise ValueError(f"{MODEL}: got 0 windows (shape {x.shape})")
        raw = raw_windows(x, self.normaliser)
        if raw.shape[1] < 2:
            raise ValueError(f"{MODEL}: windows of {raw.shape[1]} sample(s) are too short; the slip slope "
                             "needs at least 2 samples per window")
        if not np.isfinite(raw).all():
            i, t, j = (int(v) for v in np.argwhere(~np.isfinite(raw))[0])
            raise ValueError(f"{MODEL}: window {i} has a NaN or inf in {CHANNEL_NAMES[j]} at sample {t}")
        return raw

    def _signals(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        """Driven-axle slip and normalised force per sample; slope, gate and utilisation per window."""
        v, r_e = self.pipeline_.vehicle, self.pipeline_.wheel_radius_
        ix = CHANNEL_INDEX
        front = v.driven_axle == "front"
        drv = ("AVy_L1", "AVy_R1") if front else ("AVy_L2", "AVy_R2")
        ref = ("AVy_L2", "AVy_R2") if front else ("AVy_L1", "AVy_R1")
        omega_d = 0.5 * (raw[..., ix[drv[0]]] + raw[..., ix[drv[1]]])
        omega_r = 0.5 * (raw[..., ix[ref[0]]] + raw[..., ix[ref[1]]])
        yaw, vy = raw[..., ix["AVz"]], raw[..., ix["Vy_SM"]]
        delta = raw[..., ix["Steer_SW"]] / v.steering_ratio
        lateral_front = (vy + v.cg_to_front_axle_m * yaw) * np.sin(delta)
        if self.speed_reference == "vx":
            vx = raw[..., ix["Vx_SM"]]
        elif front:  # the rear axle centre moves at V_x
            vx = r_e * omega_r
        else:  # front wheels roll along their steered heading
            vx = (r_e * omega_r - lateral_front) / np.maximum(np.cos(delta), 0.1)
        v_d = vx * np.cos(delta) + lateral_front if front else vx
        kappa = (r_e * omega_d - v_d) / np.maximum(np.abs(v_d), MIN_SLIP_SPEED_M_S)
        fz_f, fz_r = axle_loads(raw[..., ix["Ax_SM"]], v)
        tq = ("My_WC_L1", "My_WC_R1") if front else ("My_WC_L2", "My_WC_R2")
        fz = fz_f if front else fz_r
        force = (raw[..., ix[tq[0]]] + raw[..., ix[tq[1]]]) / r_e / fz
        update = vx > self.min_speed
        if self.speed_reference == "wheels":
            rq = ("My_WC_L2", "My_WC_R2") if front else ("My_WC_L1", "My_WC_R1")
            update &= (np.abs(raw[..., ix[rq[0]]]) + np.abs(raw[..., ix[rq[1]]])) < 20.0  # no brake on the reference
        theta = rls_slope(kappa, force, update, self.forgetting, (self.slope_prior, self.offset_prior),
                          (self.slope_prior_var, self.offset_prior_var))
        n_upd = update.sum(axis=1)
        f_max = np.where(update, np.abs(force), 0.0).max(axis=1)
        k_hi = np.where(update, kappa, -np.inf).max(axis=1)
        k_lo = np.where(update, kappa, np.inf).min(axis=1)
        slip_range = np.where(n_upd > 0, k_hi - k_lo, 0.0)
        info = (n_upd >= self.min_samples) & (f_max >= self.min_force) & (slip_range >= self.min_slip_range)
        util = np.hypot(raw[..., ix["Ax_SM"]], raw[..., ix["Ay_SM"]]).max(axis=1) / G_STANDARD
        return {"slope": theta[:, 0], "offset": theta[:, 1], "informative": info, "utilisation": util,
                "z": np.log(np.clip(theta[:, 0], *SLOPE_RANGE))}

    # -------------------------------------------------------------- the model
    def _logits(self, z: np.ndarray, info: np.ndarray, util: np.ndarray, scales: np.ndarray) -> np.ndarray:
        n, n_cls = len(z), len(self.classes_)
        out = np.empty((n, n_cls))
        with np.errstate(divide="ignore"):
            out[:] = np.log(self.prior_)[None, :]
        slope_logits = np.full((n, n_cls), -np.inf)
        steps = scales[None, :] * (z[:, None] - self.thresholds_[None, :])  # (n, m - 1)
        cum = np.concatenate([np.zeros((n, 1)), np.cumsum(steps, axis=1)], axis=1)
        slope_logits[:, self.order_] = cum
        out[info] = slope_logits[info]
        if self.utilisation_bound:
            ruled_out = util[:, None] > self.caps_[None, :]
            prior_rows = np.where(ruled_out, -np.inf, np.log(self.prior_)[None, :])
            out = np.where(ruled_out, -np.inf, out)
            empty = np.isneginf(out).all(axis=1)  # only classes without slope windows left: their prior
            out[empty] = prior_rows[empty]
        return out

    def _proba(self, s: dict[str, np.ndarray], scales: np.ndarray) -> np.ndarray:
        lg = self._logits(s["z"], s["informative"], s["utilisation"], scales)
        return np.exp(lg - logsumexp(lg, axis=1, keepdims=True))

    def fit(
        self,
        X: npt.ArrayLike,
        y: npt.ArrayLike,
        *,
        mu: npt.ArrayLike | None = None,
        validation_data: Any = None,
    ) -> SlipSlopeClassifier:
        """Learn the rolling radius, thresholds, scales, caps and (with ``mu``) the slope-to-mu map.

        Parameters
        ----------
        X : array of shape (n, W, 15) or (n, W * 15)
            Training windows (normalised with ``normaliser``, else thesis units).
        y : array of shape (n,)
            Class labels (any; e.g. surfaces 0 ice, 1 wet, 2 dry).
        mu : array of shape (n,), optional
            Friction coefficient per window, for :meth:`predict_mu`.
        validation_data : optional
            Accepted for the common API; not used (nothing is tuned on it).

        Returns
        -------
        self
        """
        vehicle = _check_params(self)
        raw = self._raw(X)
        y_arr = np.asarray(y)
        if y_arr.ndim != 1 or y_arr.shape[0] != raw.shape[0]:
            raise ValueError(f"{MODEL}: y must have shape ({raw.shape[0]},), got {y_arr.shape}")
        enc = LabelEncoder().fit(y_arr)
        codes = enc.transform(y_arr)
        self.classes_ = enc.classes_
        n_cls = len(self.classes_)
        if n_cls < 2:
            raise ValueError(f"{MODEL}: needs at least 2 classes in y, got {n_cls} ({self.classes_.tolist()})")
        self.pipeline_ = FeaturePipeline("derived", vehicle).fit(raw)
        self.n_features_in_ = N_CHANNELS
        self.window_ = int(raw.shape[1])
        s = self._signals(raw)
        info, z, util = s["informative"], s["z"], s["utilisation"]
        self.prior_ = np.bincount(codes, minlength=n_cls) / len(codes)
        medians = np.array([np.median(z[info & (codes == c)]) if np.any(info & (codes == c)) else np.nan
                            for c in range(n_cls)])
        active = np.flatnonzero(np.isfinite(medians))
        self.order_ = active[np.argsort(medians[active], kind="stable")]
        counts = np.bincount(codes, minlength=n_cls).astype(np.float64)
        cls_w = counts.sum() / (n_cls * counts) if self.class_weight == "balanced" else np.ones(n_cls)
        self.thresholds_ = (best_thresholds(z[info], codes[info], self.order_, cls_w)
                            if len(self.order_) >= 2 else np.zeros(0))
        # utilisation caps, non-decreasing along the friction order; the top class is never capped
        caps = np.full(n_cls, np.inf)
        running = 0.0
        by_friction = list(self.order_) + [c for c in range(n_cls) if c not in set(self.order_)]
        for c in by_friction[:-1]:
            running = max(running, float(np.quantile(util[codes == c], self.utilisation_quantile)))
            caps[c] = running
        self.caps_ = caps
        # scales by maximum likelihood (log-parametrised, so they stay positive)
        m = len(self.thresholds_)
        w_win = cls_w[codes] / cls_w[codes].sum()

        def nll(params: np.ndarray) -> float:
            p = self._proba(s, np.exp(params))
            return -float(np.sum(w_win * np.log(np.maximum(p[np.arange(len(codes)), codes], 1e-12))))

        if m:
            res = minimize(nll, np.full(m, np.log(2.0)), method="L-BFGS-B", bounds=[(-6.0, 6.0)] * m)
            self.scales_ = np.exp(res.x)
        else:
            self.scales_ = np.zeros(0)
        self.train_log_loss_ = nll(np.log(self.scales_)) if m else nll(np.zeros(0))
        self.informative_share_ = float(info.mean())
        # slope -> mu
        self.mu_fitted_ = mu is not None
        if mu is not None:
            mu_arr = np.asarray(mu, dtype=np.float64)
            if mu_arr.shape != (raw.shape[0],) or not np.isfinite(mu_arr).all():
                raise ValueError(f"{MODEL}: mu must be {raw.shape[0]} finite values, got shape {mu_arr.shape}")
            self.mu_mean_ = float(mu_arr.mean())
            if info.sum() >= 2:
                iso = IsotonicRegression(increasing=True, out_of_bounds="clip").fit(z[info], mu_arr[info])
                self.mu_z_, self.mu_values_ = np.asarray(iso.X_thresholds_), np.asarray(iso.y_thresholds_)
            else:
                self.mu_z_, self.mu_values_ = np.array([0.0]), np.array([self.mu_mean_])
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "classes_"):
            raise NotFittedError(f"This {MODEL} instance is not fitted yet; call fit() first")

    def window_slopes(self, X: npt.ArrayLike) -> dict[str, np.ndarray]:
        """Per window: RLS ``slope`` and ``offset``, ``informative`` (gate), ``utilisation``, ``z = log slope``."""
        self._check_fitted()
        return self._signals(self._raw(X))

    def predict_proba(self, X: npt.ArrayLike) -> np.ndarray:
        """Class probabilities, shape ``(n, n_classes)`` in ``classes_`` order.

        Windows without excitation get the training class shares (times the
        friction-circle bound when it is on).
        """
        self._check_fitted()
        return self._proba(self._signals(self._raw(X)), self.scales_)

    def predict(self, X: npt.ArrayLike) -> np.ndarray:
        """Most probable class of each window (between the slope thresholds, within the bound)."""
        proba = self.predict_proba(X)
        return np.asarray(self.classes_[np.argmax(proba, axis=1)])

    def predict_mu(self, X: npt.ArrayLike) -> np.ndarray:
        """Friction coefficient per window (isotonic in the slope; only when fitted with ``mu``)."""
        self._check_fitted()
        if not self.mu_fitted_:
            raise ValueError(f"{MODEL} was fitted without mu: fit(X, y, mu=...) to estimate the friction coefficient")
        s = self._signals(self._raw(X))
        out = np.where(s["informative"], np.interp(s["z"], self.mu_z_, self.mu_values_), self.mu_mean_)
        if self.utilisation_bound:
            out = np.maximum(out, s["utilisation"])
        return np.asarray(out)

    # ------------------------------------------------------------ persistence
    def save(self, folder: str | Path, force: bool = False, **kwargs: Any) -> int:
        """Save into ``folder`` (JSON + ``.npz``, no pickle); return its size in bytes."""
        self._check_fitted()
        return save_model(self, folder, force=force, **kwargs)

    def _config(self) -> dict[str, Any]:
        params = self.get_params()
        params.pop("normaliser")
        v = params["vehicle"]
        params["vehicle"] = v.to_dict() if isinstance(v, VehicleConstants) else v
        return params

    def _model_doc(self) -> dict[str, Any]:
        self._check_fitted()
        return {
            "slip_slope_format": SLIP_SLOPE_FORMAT,
            "config": self._config(),
            "n_features_in": int(self.n_features_in_),
            "train_window": int(self.window_),
            "feature_pipeline": self.pipeline_.to_dict(),
            "normaliser": NORMALISER_FILE if self.normaliser is not None else None,
            "training": {"informative_share": self.informative_share_, "log_loss": self.train_log_loss_,
                         "mu_fitted": self.mu_fitted_},
        }

    def _save_arrays(self, folder: Path) -> None:
        arrays: dict[str, np.ndarray] = {
            "classes": np.asarray(self.classes_), "order": self.order_, "thresholds": self.thresholds_,
            "scales": self.scales_, "caps": self.caps_, "prior": self.prior_,
        }
        if self.mu_fitted_:
            arrays.update(mu_z=self.mu_z_, mu_values=self.mu_values_, mu_mean=np.array(self.mu_mean_))
        save_npz(folder / ARRAYS_FILE, **arrays)
        if self.normaliser is not None:
            self.normaliser.save(folder / NORMALISER_FILE)

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> SlipSlopeClassifier:
        where = folder / "model.json"
        if doc.get("slip_slope_format") != SLIP_SLOPE_FORMAT:
            raise ModelFileError(f"{where}: slip-slope format {doc.get('slip_slope_format')!r}, this software "
                                 f"reads {SLIP_SLOPE_FORMAT}")
        check_channels(doc, CHANNEL_NAMES, where)
        model = cls(**doc["config"])
        try:
            _check_params(model)
        except ValueError as exc:
            raise ModelFileError(f"{where}: invalid config ({exc})") from None
        model.pipeline_ = FeaturePipeline.from_dict(doc["feature_pipeline"], f"{where}: feature_pipeline")
        files = doc.get("files") or {}
        arr = load_npz(folder / ARRAYS_FILE, (files.get(ARRAYS_FILE) or {}).get("sha256"))
        model.classes_ = arr["classes"]
        model.order_ = arr["order"].astype(np.int64)
        model.thresholds_, model.scales_ = arr["thresholds"], arr["scales"]
        model.caps_, model.prior_ = arr["caps"], arr["prior"]
        n_cls = len(model.classes_)
        if not (model.prior_.shape == model.caps_.shape == (n_cls,) and model.thresholds_.shape
                == model.scales_.shape == (max(len(model.order_) - 1, 0),)):
            raise ModelFileError(f"{folder / ARRAYS_FILE}: arrays do not fit {n_cls} classes")
        tr = doc["training"]
        model.informative_share_ = float(tr["informative_share"])
        model.train_log_loss_, model.mu_fitted_ = float(tr["log_loss"]), bool(tr["mu_fitted"])
        if model.mu_fitted_:
            model.mu_z_, model.mu_values_ = arr["mu_z"], arr["mu_values"]
            model.mu_mean_ = float(arr["mu_mean"])
        model.n_features_in_ = int(doc["n_features_in"])
        model.window_ = int(doc["train_window"])
        if doc.get("normaliser"):
            from ..data.windows import Normaliser

            model.normaliser = Normaliser.load(folder / str(doc["normaliser"]))
        return model
