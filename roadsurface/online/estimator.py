"""The online road-surface estimator: asynchronous channels in, a fused surface and mu out.

:class:`OnlineEstimator` wraps any saved window classifier (LSTM,
Nadaraya-Watson, K-NN) for a stream of measurements:

1. channels arrive asynchronously; the last value of each is held and all are
   sampled together on a fixed tick clock of the model's sample period
   (:mod:`.clock`);
2. every tick whose window of the last ``W`` ticks is complete is a window
   of the model: raw thesis-unit values -> SI (:func:`~roadsurface.data.channels.to_si`)
   -> the model's :class:`~roadsurface.data.windows.Normaliser` -> ``(1, W, 15)``
   -> ``predict_proba`` (columns mapped by ``classes_`` onto ice, wet, dry)
   -> :class:`~roadsurface.models.calibration.Calibration` (identity if none);
3. the window's excitation (:mod:`.excitation`) gates and weights it;
4. an HMM forward filter (:mod:`.fusion`) fuses the windows into a belief
   over the surfaces; ``mu`` is the belief-weighted nominal friction.

States of a tick (:data:`STATES`):

============== ============================================================
``warming_up`` a channel was never received, a channel is still stale, or
               the window is not full yet (since the start or a reset)
``estimating`` the window is full, excites the tyres and has a model estimate
``holding``    the window is full but does not excite the tyres (or the
               model has no estimate): the belief is only propagated
``reset``      a fault: a NaN/inf value, time going backwards, a channel sent
               twice at one time, a channel stale for longer than
               ``stale_timeout_s``; the window is cleared and the belief
               goes back to the prior
============== ============================================================

See docs/online.md for the equations and options.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from .._warn import warn
from ..data.channels import CHANNEL_NAMES, G_STANDARD, to_si
from ..data.surfaces import N_SURFACES, NOMINAL_MU, SURFACE_NAMES, Surface
from ..data.windows import DEFAULT_WINDOW, Normaliser
from ..models.bundle import load_bundle
from ..models.calibration import Calibration, surface_columns
from .clock import (
    ChannelHold,
    TickClock,
    held_index,
    missing_reason,
    parse_values,
    stale_reason,
    tick_grid,
)
from .excitation import AX, AY, excitation_series, gain
from .fusion import Filter, transition_matrix

ESTIMATE_COLUMNS: tuple[str, ...] = (
    "time", "surface", "mu", "confidence", "excitation", "p_ice", "p_wet", "p_dry", "state", "reason",
)
"""Columns of :meth:`OnlineEstimator.run` and keys of :meth:`Estimate.to_row`."""

DETAIL_COLUMNS: tuple[str, ...] = tuple(f"{kind}_p_{s}" for kind in ("raw", "win") for s in SURFACE_NAMES)
"""Extra columns of ``run(frame, details=True)``: the model's raw and calibrated window probabilities."""

STATES: tuple[str, ...] = ("warming_up", "estimating", "holding", "reset")
"""States of a tick (module docstring)."""

UNKNOWN = "unknown"
"""The surface reported below the confidence threshold or outside ``estimating``/``holding``."""

RUN_CHUNK = 4096
"""Windows per ``predict_proba`` call in :meth:`OnlineEstimator.run`."""

NO_ESTIMATE_REASON = "no model estimate for this window"

_NOMINAL = tuple(NOMINAL_MU[Surface(i)] for i in range(N_SURFACES))
_WARMING, _ESTIMATING, _HOLDING, _RESET = STATES


@dataclass(frozen=True)
class Estimate:
    """The estimator's output at one tick.

    Attributes
    ----------
    time : float
        Tick time (s) on the estimator's fixed clock.
    surface : str
        ``"ice"``, ``"wet"``, ``"dry"`` or ``"unknown"`` (unknown unless the state
        is ``estimating`` or ``holding`` and ``confidence >= confidence_threshold``).
    mu : float
        ``sum_s belief_s * nominal_mu_s`` (0.1, 0.5, 0.9); NaN without a belief.
    proba : dict of str to float
        Fused belief per surface; NaN while ``warming_up`` and at ``reset``.
    confidence : float
        Largest entry of ``proba``; 0.0 while ``warming_up`` and at ``reset``.
    excitation : float
        Excitation of the tick's window (g, :mod:`.excitation`); NaN when the window is not full.
    state : str
        One of :data:`STATES`.
    reason : str
        Why, for ``reset`` and ``warming_up`` (and ``holding`` without a model
        estimate); ``""`` otherwise.

    Examples
    --------
    >>> e = Estimate(0.0, "unknown", float("nan"), {"ice": float("nan"), "wet": float("nan"),
    ...              "dry": float("nan")}, 0.0, float("nan"), "warming_up", "window 1/10 samples")
    >>> e.to_row()["state"]
    'warming_up'
    """

    time: float
    surface: str
    mu: float
    proba: dict[str, float]
    confidence: float
    excitation: float
    state: str
    reason: str

    def to_row(self) -> dict[str, Any]:
        """The estimate as a row with keys :data:`ESTIMATE_COLUMNS`."""
        return {
            "time": self.time, "surface": self.surface, "mu": self.mu, "confidence": self.confidence,
            "excitation": self.excitation, "p_ice": self.proba["ice"], "p_wet": self.proba["wet"],
            "p_dry": self.proba["dry"], "state": self.state, "reason": self.reason,
        }


@dataclass(frozen=True)
class OnlineOptions:
    """Options of the online estimator.

    The defaults of ``change_rate_per_s``, ``evidence_weight``,
    ``excitation_threshold_g`` and ``confidence_threshold`` are provisional:
    they are to be set from runs on validation data.

    Attributes
    ----------
    stale_timeout_s : float, default 0.5
        A channel whose last value is older than this (s) at a tick resets the estimator.
    change_rate_per_s : float, default 1/30
        HMM surface-change rate ``lambda`` (1/s): the surface changes within
        ``dt`` with probability ``1 - exp(-lambda dt)``, spread evenly over the
        other surfaces (one change in 30 s on average).
    evidence_weight : float, default 0.3
        Exponent on a fully excited window's likelihood (consecutive windows
        overlap, so they are not independent evidence); 0 makes windows count nothing.
    excitation_threshold_g : float, default 0.1
        ``e_min`` (g): a window whose excitation is below it is ``holding`` and
        adds no evidence (0.1 g is ice's nominal friction: below it every
        surface carries the car alike).
    confidence_threshold : float, default 0.9
        Below this confidence the surface is ``"unknown"``.
    fusion : bool, default True
        False: no HMM; the estimate is the last excited window's calibrated
        probabilities (``holding`` keeps the last ones).

    Examples
    --------
    >>> OnlineOptions(stale_timeout_s=1.0).stale_timeout_s
    1.0
    """

    stale_timeout_s: float = 0.5
    change_rate_per_s: float = 1.0 / 30.0
    evidence_weight: float = 0.3
    excitation_threshold_g: float = 0.1
    confidence_threshold: float = 0.9
    fusion: bool = True

    def __post_init__(self) -> None:
        def num(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"option {name} must be a number, got {v!r}")
            return float(v)

        if not (num("stale_timeout_s") > 0 and math.isfinite(self.stale_timeout_s)):
            raise ValueError(f"option stale_timeout_s must be a positive number of seconds, got {self.stale_timeout_s}")
        for name in ("change_rate_per_s", "evidence_weight", "excitation_threshold_g"):
            v = num(name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"option {name} must be a number >= 0, got {v}")
        if not 0.0 <= num("confidence_threshold") <= 1.0:
            raise ValueError(f"option confidence_threshold must lie in [0, 1], got {self.confidence_threshold}")
        if not isinstance(self.fusion, (bool, np.bool_)):
            raise ValueError(f"option fusion must be true or false, got {self.fusion!r}")

    @classmethod
    def from_options(cls, **options: Any) -> OnlineOptions:
        """Options from keyword arguments; a value of None keeps the default.

        Raises
        ------
        ValueError
            An unknown option name (naming it and the known ones) or a bad value.
        """
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise ValueError(f"unknown online option(s) {', '.join(unknown)}; the options are {', '.join(known)}")
        return cls(**{k: v for k, v in options.items() if v is not None})


MAX_GAP_S = 10.0
"""A sample more than this many seconds after the previous one restarts the clock (s).

The ticks of a shorter gap are emitted one by one (``reset`` once a channel
is stale, then ``warming_up``); a longer gap (a logger paused, a CAN
timestamp that jumps to the epoch) gives one ``reset`` estimate naming the
gap instead of one estimate per 0.1 s of it, as time going backwards does.
"""

ONLINE_OPTIONS_FILE = "online_options.json"
"""Options chosen for a model on its validation runs (``roadsurface tune-online``), in its folder."""


def read_options_file(folder: str | Path) -> dict[str, Any]:
    """The ``options`` of a model folder's :data:`ONLINE_OPTIONS_FILE`; ``{}`` when it has none.

    Raises
    ------
    ValueError
        The file is not a JSON object with an ``options`` object of :class:`OnlineOptions` fields.
    """
    from .._io import read_json

    path = Path(folder) / ONLINE_OPTIONS_FILE
    if not path.exists():
        return {}
    doc = read_json(path)
    opts = doc.get("options") if isinstance(doc, dict) else None
    if not isinstance(opts, dict):
        raise ValueError(f"{path}: must hold a JSON object with an 'options' object")
    known = {f.name for f in fields(OnlineOptions)}
    unknown = sorted(set(opts) - known)
    if unknown:
        raise ValueError(f"{path}: unknown online option(s) {', '.join(unknown)}")
    return dict(opts)


def _class_columns(model: Any) -> npt.NDArray[np.int64]:
    """Surface index of each of the model's classes (``classes_``; none: ice, wet, dry)."""
    classes = getattr(model, "classes_", None)
    return np.arange(N_SURFACES, dtype=np.int64) if classes is None else surface_columns(classes)


def model_proba(model: Any, windows: npt.ArrayLike, columns: npt.NDArray[np.int64] | None = None) -> npt.NDArray[np.float64]:
    """A model's per-window probabilities of ice, wet and dry, shape ``(n, 3)``.

    ``predict_proba``'s columns are the model's ``classes_`` (a model trained
    on a subset of the surfaces has fewer): they are placed in their surface's
    column, the others are 0. A model without ``predict_proba`` gives its
    ``predict`` label as one-hot probabilities. A row with a NaN (no estimate,
    e.g. Nadaraya-Watson with no neighbour in range) is all NaN.

    Parameters
    ----------
    model : classifier
        Fitted, taking windows ``(n, W, 15)`` of normalised samples.
    windows : array of shape (n, W, 15)
        Normalised windows.
    columns : array of int, optional
        Surface index of each class (default from ``model.classes_``).

    Returns
    -------
    ndarray of shape (n, 3)

    Examples
    --------
    >>> class Two:                 # a model that knows only wet and dry
    ...     classes_ = np.array([1, 2])
    ...     def predict_proba(self, X): return np.tile([0.25, 0.75], (len(X), 1))
    >>> model_proba(Two(), np.zeros((1, 10, 15))).tolist()
    [[0.0, 0.25, 0.75]]
    """
    X = np.asarray(windows)
    if not callable(getattr(model, "predict_proba", None)):
        try:
            idx = [int(Surface.parse(v)) for v in np.asarray(model.predict(X)).tolist()]
        except ValueError as exc:
            raise ValueError(f"model's predict gave a label that is not a surface ({exc})") from None
        onehot = np.zeros((len(X), N_SURFACES))
        onehot[np.arange(len(X)), idx] = 1.0
        return onehot
    p = np.asarray(model.predict_proba(X), dtype=np.float64)
    cols = _class_columns(model) if columns is None else columns
    if p.ndim != 2 or p.shape != (len(X), len(cols)):
        raise ValueError(f"model's predict_proba gave shape {p.shape} for {len(X)} windows "
                         f"and {len(cols)} classes")
    out = np.zeros((len(X), N_SURFACES))
    out[:, cols] = p
    out[~np.isfinite(p).all(axis=1)] = np.nan
    return out


class _Tracker:
    """The per-tick state machine and fusion, shared by the sample-by-sample and the batch path.

    Beliefs and window probabilities are lists of 3 floats (NumPy calls on
    3-vectors would cost more than the arithmetic).
    """

    def __init__(self, window: int, prior: npt.NDArray[np.float64], options: OnlineOptions, period: float) -> None:
        self.window = window
        self.prior = [float(v) for v in prior]
        self.options = options
        self.filter = Filter(transition_matrix(options.change_rate_per_s, period), prior)
        self.threshold = options.excitation_threshold_g
        self.restart()
        self.stale = False

    def restart(self) -> None:
        self.count = 0
        self.belief = list(self.prior)
        self.last_q: list[float] | None = None

    def tick(
        self, status: str, reason: str, excitation: float | None, q: list[float] | None,
    ) -> tuple[str, str, list[float] | None, float]:
        """``(state, reason, proba or None, excitation)`` of one tick.

        ``status`` is ``"fault"``, ``"stale"``, ``"missing"`` or ``"ok"`` (the
        tick's sample was added to the window); ``excitation`` and ``q`` belong
        to the window when it is full (``q`` None: not computed or no estimate).
        """
        if status != "ok":
            was_stale, self.stale = self.stale, status == "stale"
            if status == "fault" or (status == "stale" and not was_stale):
                self.restart()
                return _RESET, reason, None, math.nan
            self.count = 0
            return _WARMING, reason, None, math.nan
        self.stale = False
        self.count += 1
        if self.count < self.window:
            return _WARMING, f"window {self.count}/{self.window} samples", None, math.nan
        if excitation is None:
            raise RuntimeError("internal error: a full window without its excitation")
        g = gain(excitation, self.threshold)
        evidence = g > 0 and q is not None and math.isfinite(sum(q))
        state, why = (_ESTIMATING, "") if evidence else (_HOLDING, "" if g == 0 else NO_ESTIMATE_REASON)
        if self.options.fusion:
            self.belief = self.filter.step(self.belief, q if evidence else None,
                                           self.options.evidence_weight * g if evidence else 0.0)
            return state, why, self.belief, excitation
        if evidence:
            self.last_q = q
        return state, why, self.prior if self.last_q is None else self.last_q, excitation


def _derive(proba: list[float] | None, state: str, threshold: float) -> tuple[str, float, float]:
    """``(surface, mu, confidence)`` of a tick (same arithmetic as :func:`_derive_columns`)."""
    if proba is None:
        return UNKNOWN, math.nan, 0.0
    conf = max(proba)
    mu = proba[0] * _NOMINAL[0] + proba[1] * _NOMINAL[1] + proba[2] * _NOMINAL[2]
    live = state in (_ESTIMATING, _HOLDING)
    return (SURFACE_NAMES[proba.index(conf)] if live and conf >= threshold else UNKNOWN), mu, conf


def _derive_columns(P: npt.NDArray[np.float64], states: npt.NDArray[np.str_], threshold: float) -> tuple[
        npt.NDArray[np.object_], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """:func:`_derive` of every tick at once (``P`` NaN rows: no belief)."""
    has = np.asarray(np.isfinite(P).all(axis=1), dtype=bool)
    conf = np.where(has, np.max(np.where(has[:, None], P, 0.0), axis=1), 0.0)
    mu = P[:, 0] * _NOMINAL[0] + P[:, 1] * _NOMINAL[1] + P[:, 2] * _NOMINAL[2]
    live = has & np.isin(states, (_ESTIMATING, _HOLDING)) & (conf >= threshold)
    names = np.asarray(SURFACE_NAMES, dtype=object)[np.argmax(np.where(has[:, None], P, 0.0), axis=1)]
    surface = np.where(live, names, UNKNOWN).astype(object)
    return surface, mu, conf


class _Window:
    """The last ``W`` normalised samples, kept contiguous, and their demands ``sqrt(Ax^2 + Ay^2)`` (m/s^2).

    Rows are written into a buffer of ``2 W``; when it is full the last
    ``W - 1`` move to its start, so :meth:`view` is always one contiguous
    ``(W, C)`` block without a copy per tick.
    """

    def __init__(self, window: int, n_channels: int) -> None:
        self.window = window
        self.buf = np.empty((2 * window, n_channels), dtype=np.float32)
        self.demand: deque[float] = deque(maxlen=window)
        self.clear()

    def clear(self) -> None:
        self.pos = 0
        self.n = 0
        self.demand.clear()

    def append(self, row: npt.NDArray[np.float32], demand: float) -> None:
        if self.pos == len(self.buf):
            keep = self.window - 1
            self.buf[:keep] = self.buf[self.pos - keep:self.pos]
            self.pos = keep
        self.buf[self.pos] = row
        self.pos += 1
        self.n = min(self.n + 1, self.window)
        self.demand.append(demand)

    @property
    def full(self) -> bool:
        return self.n == self.window

    def view(self) -> npt.NDArray[np.float32]:
        return self.buf[self.pos - self.window:self.pos]

    def excitation(self) -> float:
        """The window's excitation (g): the same arithmetic as :func:`.excitation_series`."""
        return max(self.demand) / G_STANDARD


def _nan3() -> dict[str, float]:
    return {s: math.nan for s in SURFACE_NAMES}


class OnlineEstimator:
    """Online surface and friction estimation from asynchronous channels (module docstring).

    Parameters
    ----------
    model : classifier
        Fitted on windows ``(n, W, 15)`` of normalised samples, with
        ``predict_proba`` (columns ``classes_``) or ``predict`` (one-hot).
        A Nadaraya-Watson model with ``on_empty="raise"`` is switched to
        ``"nan"``: a window without neighbours is ``holding``, never an exception.
    normaliser : Normaliser
        The model's normalisation (SI samples in).
    window : int
        Samples per window ``W`` (ticks).
    sample_period_s : float
        The model's sample period: the tick period (s).
    calibration : Calibration or None
        Calibration of the window probabilities and the training class prior;
        None: probabilities used as the model gives them, uniform prior.
    options : OnlineOptions, optional
        Defaults: :class:`OnlineOptions`.
    name : str
        Shown in messages (e.g. the model folder).

    Attributes
    ----------
    calibrated : bool
        Whether a calibration is applied.
    options : OnlineOptions
    channels : tuple of str
        The 15 channels (:data:`~roadsurface.data.channels.CHANNEL_NAMES`), thesis units.

    Examples
    --------
    >>> est = OnlineEstimator.load("models/nw", stale_timeout_s=1.0)     # doctest: +SKIP
    >>> for t, values in stream:                                         # doctest: +SKIP
    ...     e = est.update(t, values)          # {"AVz": 1.5, "Ax_SM": 0.02, ...}, thesis units
    ...     print(e.time, e.state, e.surface, e.mu, e.confidence)
    >>> table = est.run(run.data)              # a recorded run at once   # doctest: +SKIP
    """

    channels: tuple[str, ...] = CHANNEL_NAMES

    def __init__(
        self,
        model: Any,
        normaliser: Normaliser,
        *,
        window: int,
        sample_period_s: float,
        calibration: Calibration | None,
        options: OnlineOptions | None = None,
        name: str = "",
    ) -> None:
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ValueError(f"window must be a whole number of samples >= 1, got {window!r}")
        if not (isinstance(sample_period_s, (int, float)) and sample_period_s > 0 and math.isfinite(sample_period_s)):
            raise ValueError(f"sample_period_s must be a positive number of seconds, got {sample_period_s!r}")
        if getattr(model, "on_empty", None) == "raise" and callable(getattr(model, "set_params", None)):
            model.set_params(on_empty="nan")
        self.model = model
        self.normaliser = normaliser
        self.window = int(window)
        self.sample_period_s = float(sample_period_s)
        self.calibration = calibration
        self.calibrated = calibration is not None
        self.options = options if options is not None else OnlineOptions()
        self.name = name
        self.prior = (np.asarray(calibration.class_prior, dtype=np.float64) if calibration is not None
                      else np.full(N_SURFACES, 1.0 / N_SURFACES))
        self._columns = _class_columns(model) if callable(getattr(model, "predict_proba", None)) else None
        self._details = False
        self.reset()

    # ---------------------------------------------------------------- loading

    @classmethod
    def load(cls, model_dir: str | Path, calibrate: bool = True, **options: Any) -> OnlineEstimator:
        """An estimator for a saved model folder.

        Parameters
        ----------
        model_dir : path
            A model folder (``roadsurface train``): model, ``normaliser.json``,
            ``model.json`` with ``window`` and ``sample_period_s``, and
            ``calibration.json`` when calibrated.
        calibrate : bool, default True
            Apply ``calibration.json``. A folder without one loads with a
            warning (once) and :attr:`calibrated` False: probabilities are used
            as the model gives them, with a uniform class prior. False skips
            the file (no warning).
        **options
            :class:`OnlineOptions` fields; None keeps the folder's
            :data:`ONLINE_OPTIONS_FILE` value (``roadsurface tune-online``)
            or, without one, the default.

        Returns
        -------
        OnlineEstimator

        Raises
        ------
        ValueError
            An unknown option or a bad value; a corrupt model folder
            (:class:`~roadsurface.models.persistence.ModelFileError`).

        Examples
        --------
        >>> est = OnlineEstimator.load("models/nw", fusion=False)   # doctest: +SKIP
        """
        saved = read_options_file(model_dir)
        opts = OnlineOptions.from_options(**{**saved, **{k: v for k, v in options.items() if v is not None}})
        bundle = load_bundle(model_dir, calibration=calibrate)
        folder = Path(model_dir)
        window = bundle.doc.get("window", bundle.record.get("window"))
        if window is None:
            window = DEFAULT_WINDOW
            warn(f"{folder}: model.json records no window; using the thesis's {DEFAULT_WINDOW} samples")
        period = bundle.doc.get("sample_period_s", bundle.record.get("sample_period_s"))
        if period is None:
            raise ValueError(f"{folder}: model.json records no sample_period_s; the tick period is unknown")
        if calibrate and bundle.calibration is None:
            warn(f"{folder}: no calibration.json; the online estimator uses the model's window "
                 "probabilities uncalibrated, with a uniform class prior")
        return cls(bundle.model, bundle.normaliser, window=int(window), sample_period_s=float(period),
                   calibration=bundle.calibration, options=opts, name=str(folder))

    def _fresh(self) -> OnlineEstimator:
        other = OnlineEstimator(self.model, self.normaliser, window=self.window,
                                sample_period_s=self.sample_period_s, calibration=self.calibration,
                                options=self.options, name=self.name)
        return other

    # ---------------------------------------------------------------- model

    def _window_proba(self, windows: npt.NDArray[np.float32]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """``(raw, calibrated)`` probabilities of normalised windows ``(n, W, 15)``."""
        raw = model_proba(self.model, windows, self._columns)
        if self.calibration is None:
            return raw, raw
        q = raw.copy()
        ok = np.isfinite(raw).all(axis=1)
        if ok.any():
            q[ok] = self.calibration.transform(raw[ok])
        return raw, q

    # ---------------------------------------------------------------- streaming

    def reset(self) -> None:
        """Forget everything: the clock, the held values, the window and the belief."""
        self._clock = TickClock(self.sample_period_s)
        self._hold = ChannelHold()
        self._win = _Window(self.window, len(CHANNEL_NAMES))
        self._tracker = _Tracker(self.window, self.prior, self.options, self.sample_period_s)
        self._last: Estimate | None = None
        self._fault_k: int | None = None
        self._detail_rows: list[npt.NDArray[np.float64]] = []

    def _estimate(self, t: float, state: str, reason: str, proba: list[float] | None,
                  excitation: float) -> Estimate:
        surface, mu, conf = _derive(proba, state, self.options.confidence_threshold)
        p = _nan3() if proba is None else dict(zip(SURFACE_NAMES, proba, strict=True))
        return Estimate(t, surface, mu, p, conf, float(excitation), state, reason)

    def _emit_tick(self, status: str, reason: str = "") -> Estimate:
        """Compute the next tick (``status`` "fault" for a reset from the input, else from the hold)."""
        clock, hold, win = self._clock, self._hold, self._win
        t = clock.time(clock.k)
        if status != "fault":
            if not hold.complete:
                status, reason = "missing", missing_reason(hold.missing())
            elif t - hold.oldest() > self.options.stale_timeout_s:
                status, reason = "stale", stale_reason(t, hold.ages(t), self.options.stale_timeout_s)
            else:
                status = "ok"
        e: float | None = None
        q = raw = None
        if status == "ok":
            v = hold.values
            win.append(self.normaliser.transform(np.asarray(v, dtype=np.float64)), float(np.hypot(v[AX], v[AY])))
            if win.full:
                e = win.excitation()
                if self._details or gain(e, self.options.excitation_threshold_g) > 0:
                    r, c = self._window_proba(win.view()[None])
                    raw, q = r[0], c[0]
        else:
            win.clear()
        if self._details:
            nan = np.full(N_SURFACES, np.nan)
            self._detail_rows.append(np.concatenate([nan if raw is None else raw, nan if q is None else q]))
        state, why, proba, exc = self._tracker.tick(status, reason, e, None if q is None else q.tolist())
        clock.k += 1
        est = self._estimate(t, state, why, proba, exc)
        self._last = est
        return est

    def feed(self, time_s: float, values: Mapping[str, float]) -> list[Estimate]:
        """Take one sample: the values (thesis units) of some channels at ``time_s``.

        Parameters
        ----------
        time_s : float
            Time of the values (s). The first sample starts the clock.
        values : mapping of str to float
            Channel name to value, thesis units (rpm, deg/s, g, Nm, deg, km/h);
            any subset of :attr:`channels`. An empty mapping only advances time.

        Returns
        -------
        list of Estimate
            Every tick this sample completed, oldest first (possibly none).
            A NaN/inf value, time going backwards, or a channel sent twice at
            one time gives a ``reset`` estimate at the next tick, at once.

        Raises
        ------
        ValueError
            An unknown channel, a value that is not a number, or a time that is
            not finite (naming the channel and time).
        """
        t = float(time_s)
        if not math.isfinite(t):
            raise ValueError(f"sample time must be a finite number of seconds, got {time_s!r}")
        parsed = parse_values(t, values)
        clock, hold = self._clock, self._hold
        out: list[Estimate] = []
        faults: list[str] = []
        if not clock.started:
            clock.start(t)
        elif t < hold.latest:
            out += [self._emit_tick("") for _ in range(clock.pending_through(hold.latest))]
            faults.append(f"time went backwards from t={hold.latest:g} s to t={t:g} s (clock restarted)")
            clock.start(t)
            hold.clear()
            self._fault_k = None
        elif t - hold.latest > MAX_GAP_S:
            out += [self._emit_tick("") for _ in range(clock.pending_through(hold.latest))]
            faults.append(f"no sample for {t - hold.latest:g} s (from t={hold.latest:g} s to t={t:g} s), more "
                          f"than {MAX_GAP_S:g} s: clock restarted")
            clock.start(t)
            hold.clear()
            self._fault_k = None
        else:
            out += [self._emit_tick("") for _ in range(clock.pending_before(t))]
        for i, v in parsed:
            name = CHANNEL_NAMES[i]
            if not math.isfinite(v):
                faults.append(f"channel {name} is {v} at t={t:g} s")
            elif hold.times[i] == t:
                faults.append(f"channel {name} sent twice at t={t:g} s")
            else:
                hold.store(i, t, v)
        hold.latest = max(hold.latest, t)
        if faults:
            k = clock.k
            folded = (self._fault_k is not None and self._fault_k == k - 1
                      and clock.time(k - 1) >= t - clock.tol)
            if not folded:  # else this tick is a reset already
                self._fault_k = k
                out.append(self._emit_tick("fault", "; ".join(faults)))
        return out

    def update(self, time_s: float, values: Mapping[str, float]) -> Estimate:
        """:meth:`feed` and return its last estimate, else the latest one.

        Before the first tick completes: a ``warming_up`` estimate at ``time_s``.

        Examples
        --------
        >>> est.update(0.0, {"AVz": 0.0}).state        # doctest: +SKIP
        'warming_up'
        """
        out = self.feed(time_s, values)
        if out:
            return out[-1]
        if self._last is not None:
            return self._last
        missing = self._hold.missing()
        reason = (missing_reason(missing) if missing
                  else f"first tick at t={self._clock.next_time:g} s not complete yet")
        return self._estimate(float(time_s), _WARMING, reason, None, math.nan)

    def finish(self) -> list[Estimate]:
        """The ticks still pending at the end of a stream: those at or before the last sample time."""
        if not self._clock.started:
            return []
        return [self._emit_tick("") for _ in range(self._clock.pending_through(self._hold.latest))]

    # ---------------------------------------------------------------- batch

    def run(self, frame: pd.DataFrame, details: bool = False) -> pd.DataFrame:
        """Estimate a recorded run at once: one row per tick, columns :data:`ESTIMATE_COLUMNS`.

        Equals feeding the rows one by one through :meth:`feed` and then
        :meth:`finish` on a fresh estimator (this estimator's streaming state is
        neither used nor changed). States, surfaces, times and excitations
        are the same exactly; probabilities and mu to rounding, because the
        model predicts the windows in batches of :data:`RUN_CHUNK`, which
        may round differently from one window at a time. A frame with a NaN,
        an infinite value or a time that does not increase is estimated row by
        row through :meth:`feed` (the same result, slower).

        Parameters
        ----------
        frame : DataFrame
            ``time`` (s) and the 15 channels in thesis units; other columns
            (``mu``, ``surface``, ...) are ignored.
        details : bool
            Add :data:`DETAIL_COLUMNS`: the model's raw and the calibrated
            per-window probabilities (NaN where the tick has no full window).

        Returns
        -------
        DataFrame

        Raises
        ------
        ValueError
            ``time`` or a channel column is missing or not numeric.

        Examples
        --------
        >>> table = est.run(run.data)                      # doctest: +SKIP
        >>> table.groupby("state").size()                  # doctest: +SKIP
        """
        missing = [c for c in ("time", *CHANNEL_NAMES) if c not in frame.columns]
        if missing:
            raise ValueError(f"run frame is missing column(s) {', '.join(missing)}")
        try:
            times = frame["time"].to_numpy(dtype=np.float64)
            raw_values = frame[list(CHANNEL_NAMES)].to_numpy(dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"run frame: time and channel columns must be numeric ({exc})") from None
        if len(times) == 0:
            return self._frame([], [], [], [], [], [], details)
        steps = np.diff(times)
        clean = (np.isfinite(times).all() and np.isfinite(raw_values).all()
                 and (len(times) < 2 or bool(((steps > 0) & (steps <= MAX_GAP_S)).all())))
        if not clean:
            return self._run_by_rows(times, raw_values, details)
        return self._run_batch(times, to_si(raw_values), details)

    def _run_by_rows(self, times: npt.NDArray[np.float64], values: npt.NDArray[np.float64], details: bool) -> pd.DataFrame:
        other = self._fresh()
        other._details = details
        ests: list[Estimate] = []
        for t, row in zip(times.tolist(), values.tolist(), strict=True):
            ests += other.feed(t, dict(zip(CHANNEL_NAMES, row, strict=True)))
        ests += other.finish()
        out = pd.DataFrame([e.to_row() for e in ests], columns=list(ESTIMATE_COLUMNS))
        if details:
            d = np.asarray(other._detail_rows).reshape(-1, 2 * N_SURFACES)
            for j, c in enumerate(DETAIL_COLUMNS):
                out[c] = d[:, j]
        return out

    def _run_batch(self, times: npt.NDArray[np.float64], si: npt.NDArray[np.float64], details: bool) -> pd.DataFrame:
        W, opts = self.window, self.options
        period = self.sample_period_s
        ticks = tick_grid(float(times[0]), float(times[-1]), period)
        n = len(ticks)
        held = held_index(times, ticks, period)
        samples = si[held]
        ages = ticks - times[held]
        ok = ~(ages > opts.stale_timeout_s)
        idx = np.arange(n)
        count = idx - np.maximum.accumulate(np.where(ok, -1, idx))  # consecutive ok ticks up to each
        count[~ok] = 0
        full = count >= W
        exc = np.full(n, np.nan)
        if n >= W:
            exc[W - 1:] = excitation_series(samples, W)
        exc[~full] = np.nan
        with np.errstate(invalid="ignore"):
            need = full & (details | (exc >= opts.excitation_threshold_g))  # gain(e) > 0 iff e >= e_min
        raw_p = np.full((n, N_SURFACES), np.nan)
        win_p = np.full((n, N_SURFACES), np.nan)
        todo = np.flatnonzero(need)
        if todo.size:
            norm = self.normaliser.transform(samples)
            view = sliding_window_view(norm, W, axis=0).transpose(0, 2, 1)  # window ending at tick k: k - W + 1
            for s in range(0, todo.size, RUN_CHUNK):
                ks = todo[s:s + RUN_CHUNK]
                r, q = self._window_proba(np.ascontiguousarray(view[ks - (W - 1)]))
                raw_p[ks], win_p[ks] = r, q
        tracker = _Tracker(W, self.prior, opts, period)
        states: list[str] = []
        reasons: list[str] = []
        probas: list[list[float]] = []
        nan3 = [math.nan] * N_SURFACES
        full_l, exc_l, need_l, ok_l = full.tolist(), exc.tolist(), need.tolist(), ok.tolist()
        win_l = win_p.tolist()
        stale_t = opts.stale_timeout_s
        for k in range(n):
            if ok_l[k]:
                status, reason = "ok", ""
            else:
                status = "stale"
                reason = stale_reason(float(ticks[k]), np.full(len(CHANNEL_NAMES), ages[k]), stale_t)
            e = exc_l[k] if full_l[k] else None
            state, why, proba, _ = tracker.tick(status, reason, e, win_l[k] if need_l[k] else None)
            if (tracker.count >= W) != full_l[k]:
                raise RuntimeError(f"internal error: window count differs at tick {k}")
            states.append(state)
            reasons.append(why)
            probas.append(nan3 if proba is None else proba)
        return self._frame(ticks, states, reasons, probas, exc, (raw_p, win_p), details)

    def _frame(self, ticks: Any, states: Any, reasons: Any, P: Any, exc: Any, detail: Any, details: bool,
               confidence_threshold: float | None = None) -> pd.DataFrame:
        n = len(ticks)
        P = np.asarray(P, dtype=np.float64).reshape(n, N_SURFACES)
        st = np.asarray(states, dtype=object)
        threshold = self.options.confidence_threshold if confidence_threshold is None else confidence_threshold
        surface, mu, conf = _derive_columns(P, st.astype(str), threshold)
        out = pd.DataFrame({
            "time": np.asarray(ticks, dtype=np.float64), "surface": surface, "mu": mu, "confidence": conf,
            "excitation": np.asarray(exc, dtype=np.float64).reshape(n),
            "p_ice": P[:, 0], "p_wet": P[:, 1], "p_dry": P[:, 2], "state": st,
            "reason": np.asarray(reasons, dtype=object),
        }, columns=list(ESTIMATE_COLUMNS))
        if details:
            raw_p, win_p = detail if n else (np.zeros((0, 3)), np.zeros((0, 3)))
            for j, s in enumerate(SURFACE_NAMES):
                out[f"raw_p_{s}"] = raw_p[:, j]
            for j, s in enumerate(SURFACE_NAMES):
                out[f"win_p_{s}"] = win_p[:, j]
        return out

    def replay(self, details: pd.DataFrame, **options: Any) -> pd.DataFrame:
        """The estimates ``run`` would give with other fusion options, from its ``details=True`` output.

        The window probabilities and excitation do not depend on the fusion
        options, so tuning them (``roadsurface tune-online``) needs the model
        once per run: this replays the same per-tick state machine
        (:class:`_Tracker`) on the recorded ``win_p_*`` and ``excitation``
        columns. ``stale_timeout_s`` and ``fusion`` cannot change here (they
        decide which ticks have a window). The result equals ``run`` with the
        new options (tested).

        Parameters
        ----------
        details : DataFrame
            ``run(frame, details=True)`` of this estimator.
        **options
            :class:`OnlineOptions` fields to change.

        Returns
        -------
        DataFrame
            Columns :data:`ESTIMATE_COLUMNS` and the detail columns.
        """
        if "stale_timeout_s" in options or "fusion" in options:
            raise ValueError("replay cannot change stale_timeout_s or fusion; run the estimator again")
        opts = OnlineOptions.from_options(**{**{f.name: getattr(self.options, f.name) for f in fields(OnlineOptions)},
                                             **options})
        W = self.window
        tracker = _Tracker(W, self.prior, opts, self.sample_period_s)
        win = details[[f"win_p_{s}" for s in SURFACE_NAMES]].to_numpy(dtype=np.float64).tolist()
        exc = details["excitation"].to_numpy(dtype=np.float64).tolist()
        states: list[str] = []
        reasons: list[str] = []
        probas: list[list[float]] = []
        nan3 = [math.nan] * N_SURFACES
        for k, (state0, reason0) in enumerate(zip(details["state"].tolist(), details["reason"].tolist(), strict=True)):
            # the recorded state says what the input did: a reset (fault or newly stale channel) restarts
            # the tracker, a warming-up tick that is not filling the window had a missing or stale channel
            if state0 == _RESET:
                status = "fault"
            elif state0 == _WARMING and not str(reason0).startswith("window "):
                status = "missing"
            else:
                status = "ok"
            e = exc[k] if math.isfinite(exc[k]) else None
            q = win[k] if math.isfinite(sum(win[k])) else None
            state, why, proba, _ = tracker.tick(status, str(reason0) if status != "ok" else "", e, q)
            states.append(state)
            reasons.append(why)
            probas.append(nan3 if proba is None else proba)
        detail_cols = [c for c in details.columns if c.startswith(("raw_p_", "win_p_"))]
        out = self._frame(details["time"].to_numpy(dtype=np.float64), states, reasons, probas,
                          details["excitation"].to_numpy(dtype=np.float64), None, False, opts.confidence_threshold)
        for c in detail_cols:
            out[c] = details[c].to_numpy()
        return out

    def __repr__(self) -> str:
        return (f"OnlineEstimator({self.name or type(self.model).__name__}, window={self.window}, "
                f"period={self.sample_period_s:g} s, calibrated={self.calibrated}, {self.options})")
