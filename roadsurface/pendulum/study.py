"""The friction-estimation study of Sections 3.5 and 4.4: train, test and time both estimators.

One call of :func:`run_study`:

1. builds the 24 training data sets and the test set (:mod:`.datasets`);
2. fits the shared-model-code estimators on the 11,760 training windows:

   * :class:`roadsurface.models.neural.LSTMRegressor` as Table 3.4 (two
     10-unit LSTM layers with ReLU cell activation, a linear dense output;
     100 epochs, batch 15, Keras's default Adam 1e-3, final weights);
   * :class:`roadsurface.models.neighbors.nadaraya_watson.NadarayaWatsonRegressor` with
     the Gaussian kernel, ``sigma = 0.21`` and the closeness threshold 0.63
     of Sec. 4.4, over all training points within the threshold
     (Algorithm 3, no K limit);

3. scores each on the 490 test windows: RMSE of the friction force [N],
   training time [s], storage [bytes of the saved model folder] and mean
   prediction time per query [s] (each of the 490 queries predicted alone,
   as an online estimator would, Tables 3.5 and 4.3);
4. scores the baseline that always predicts the mean training label.

**Threshold reading (ERRATA, Sec. 4.4).** Algorithm 3 compares the squared
Euclidean distance with ``T``; Sec. 4.4 calls 0.63 "3 sigma", a distance.
``NadarayaWatsonRegressor.radius`` is a Euclidean distance (its docstring),
so the two readings are ``radius = sqrt(0.63)`` ("squared": ``T = 0.63`` on
the squared distance, Algorithm 3 as printed) and ``radius = 0.63``
("distance": 3 sigma). The study fits both and reports one as
``nadaraya_watson`` (default "squared") and the other as
``nadaraya_watson_alternative``. Why "squared" by default: with the noise
variance 0.02 of the ERRATA on each of the 30 window values, two windows of
the *same* motion are already about ``sqrt(30 * 2 * 0.02) = 1.1`` apart, so
the 3-sigma ball is empty for most test queries (85 % in the default
study), while the thesis's Figure 4.6 has an estimate at every query.

**Queries without a neighbour.** The model is run with ``on_empty="nan"``;
such queries are counted (``n_no_neighbour``) and listed, and are given the
training-mean fallback (the baseline's value) in ``rmse``, which is over all
490 queries; ``rmse_answered`` is over the answered ones only. Nothing is
silently set to 0.

A second test run from the same initial state with the time-varying friction
of eqs. 3.26-3.27 is scored too (``time_varying_test``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import __version__
from .datasets import (
    INITIAL_STATE_BOX,
    MEASUREMENT_NAMES,
    TEST_INITIAL_STATE,
    DataConfig,
    PendulumData,
    build_datasets,
    make_windows,
    measurements,
)
from .dynamics import PendulumParams, Trajectory, simulate
from .friction import time_varying_coefficients

FloatArray = npt.NDArray[np.float64]

NW_READINGS = ("squared", "distance")
MODEL_NAMES = ("lstm", "nadaraya_watson")


def thesis_reference() -> dict[str, Any]:
    """The thesis's pendulum figures (``roadsurface/data/reference/thesis_results.json``)."""
    import json

    text = resources.files("roadsurface.data.reference").joinpath("thesis_results.json").read_text("utf-8")
    ref = json.loads(text).get("inverted_pendulum")
    if not isinstance(ref, dict):
        raise ValueError("thesis_results.json has no 'inverted_pendulum' section")
    return ref


@dataclass(frozen=True)
class StudyConfig:
    """Settings of one study run.

    Parameters
    ----------
    data : DataConfig
        Data protocol (24 sets, 1 ms, 0.5 s, noise variance 0.02, ...).
    lstm_epochs, lstm_batch_size : int
        Table 3.4 training: 100 epochs, batch 15.
    nw_bandwidth : float
        Gaussian bandwidth sigma (0.21).
    nw_threshold : float
        Closeness threshold of Sec. 4.4 (0.63).
    nw_reading : {"squared", "distance"}
        Which reading of the threshold is reported as ``nadaraya_watson``
        (see the module docstring); the other is reported beside it.
    torch_threads : int
        Torch threads for the LSTM (1: the 10-unit network does not gain
        from more and the machine is shared).
    quick : bool
        Marks a quick run in the outputs.
    """

    data: DataConfig = field(default_factory=DataConfig)
    lstm_epochs: int = 100
    lstm_batch_size: int = 15
    nw_bandwidth: float = 0.21
    nw_threshold: float = 0.63
    nw_reading: str = "squared"
    torch_threads: int = 1
    quick: bool = False

    def __post_init__(self) -> None:
        if self.nw_reading not in NW_READINGS:
            raise ValueError(f"nw_reading must be one of {', '.join(NW_READINGS)}, got {self.nw_reading!r}")
        if self.lstm_epochs < 1 or self.lstm_batch_size < 1:
            raise ValueError(f"LSTM epochs and batch size must be >= 1, got {self.lstm_epochs}, {self.lstm_batch_size}")
        if not (self.nw_bandwidth > 0 and self.nw_threshold > 0):
            raise ValueError(f"bandwidth and threshold must be > 0, got {self.nw_bandwidth}, {self.nw_threshold}")

    @classmethod
    def quick_config(cls, **overrides: Any) -> StudyConfig:
        """The ``--quick`` settings: all data, 2 LSTM epochs (well under a minute)."""
        return replace(cls(lstm_epochs=2, quick=True), **overrides)

    def radius_for(self, reading: str) -> float:
        """``NadarayaWatsonRegressor.radius`` (a Euclidean distance) for a threshold reading."""
        if reading == "squared":
            return math.sqrt(self.nw_threshold)
        if reading == "distance":
            return self.nw_threshold
        raise ValueError(f"unknown threshold reading {reading!r}; choose {', '.join(NW_READINGS)}")


#: Progress callback: (stage, done, total). Stages: "simulate", "lstm", "predict".
Progress = Callable[[str, int, int], None]


@dataclass
class ModelScore:
    """One estimator on the test set.

    Attributes
    ----------
    name : str
        ``"lstm"``, ``"nadaraya_watson"`` or ``"nadaraya_watson_alternative"``.
    predictions : ndarray, shape (490,)
        Estimate of the friction force [N] per query (fallback applied).
    answered : ndarray of bool, shape (490,)
        Whether the model gave its own estimate (False: no neighbour).
    rmse, rmse_answered : float
        [N], over all queries / the answered ones.
    train_seconds, mean_predict_seconds : float
        Fit time and mean time of a single-query prediction [s].
    storage_bytes : int
        Size of the saved model folder.
    details : dict
        Hyper-parameters and readings, JSON-ready.
    """

    name: str
    predictions: FloatArray
    answered: npt.NDArray[np.bool_]
    rmse: float
    rmse_answered: float
    train_seconds: float
    mean_predict_seconds: float
    storage_bytes: int
    details: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        n = int(self.answered.size)
        n_ans = int(self.answered.sum())
        return {
            "rmse": self.rmse,
            "train_seconds": self.train_seconds,
            "storage_bytes": self.storage_bytes,
            "mean_predict_seconds": self.mean_predict_seconds,
            "rmse_answered": self.rmse_answered,
            "n_queries": n,
            "n_answered": n_ans,
            "n_no_neighbour": n - n_ans,
            "no_neighbour_queries": np.flatnonzero(~self.answered).tolist(),
            **self.details,
        }


@dataclass
class StudyResult:
    """Everything :func:`run_study` measured (the report is built from it)."""

    config: StudyConfig
    data: PendulumData
    baseline_value: float
    baseline_rmse: float
    scores: dict[str, ModelScore]
    time_varying: dict[str, Any]
    time_varying_run: Trajectory
    time_varying_predictions: dict[str, FloatArray]
    models_dir: Path
    seconds: float

    def as_dict(self) -> dict[str, Any]:
        """The content of ``results.json``."""
        ref = thesis_reference()
        d = self.data
        thesis = {
            name: {
                "rmse": ref[name]["rmse"],
                "train_seconds": ref[name]["train_seconds"],
                "storage_bytes": int(ref[name]["storage_kb"] * 1000),
                "mean_predict_seconds": ref[name]["mean_predict_seconds"],
            }
            for name in MODEL_NAMES
        }
        out: dict[str, Any] = {
            "study": "inverted pendulum friction estimation (thesis Sec. 3.5, 4.4)",
            "software_version": __version__,
            "quick": self.config.quick,
            "rmse_units": "N (friction force on the cart)",
            "baseline_mean_rmse": self.baseline_rmse,
            "baseline_mean_value_N": self.baseline_value,
        }
        for name, score in self.scores.items():
            out[name] = score.as_dict()
        out["thesis"] = thesis
        out["time_varying_test"] = self.time_varying
        out["setup"] = {
            "n_train_sets": d.n_train_sets,
            "n_constant": d.config.n_constant,
            "n_time_varying": d.config.n_time_varying,
            "samples_per_set": int(d.train_raw.shape[1]),
            "sample_period_s": d.config.dt,
            "sample_times_s": [float(d.test_run.t[0]), float(d.test_run.t[-1])],
            "window": d.config.window,
            "n_train_windows": int(len(d.y_train)),
            "n_test_windows": int(len(d.y_test)),
            "test_label_times_s": [float(d.t_test[0]), float(d.t_test[-1])],
            "test_initial_state": dict(TEST_INITIAL_STATE._asdict()),
            "test_friction": d.config.test_schedule,
            "measurements": list(MEASUREMENT_NAMES),
            "normalisation": d.normaliser.as_dict(),
            "noise": {"variance": d.config.noise_variance, "std": math.sqrt(d.config.noise_variance),
                      "reading": "N(0, 0.02): 0.02 is the variance (ERRATA)"},
            "initial_state_box": {k: list(v) for k, v in INITIAL_STATE_BOX.items()},
            "train_initial_states": d.info["initial_states"],
            "seed": d.config.seed,
            "lqr": d.lqr.as_dict(),
            "lstm_epochs": self.config.lstm_epochs,
            "lstm_batch_size": self.config.lstm_batch_size,
            "nw_reading": self.config.nw_reading,
            "study_seconds": self.seconds,
        }
        return out


def rmse(pred: npt.ArrayLike, truth: npt.ArrayLike) -> float:
    """Root-mean-square error (in the units of ``truth``)."""
    p, t = np.asarray(pred, dtype=float), np.asarray(truth, dtype=float)
    if p.shape != t.shape or p.size == 0:
        raise ValueError(f"need equal, non-empty shapes, got {p.shape} and {t.shape}")
    return float(np.sqrt(np.mean((p - t) ** 2)))


def _time_single_queries(predict: Callable[[Any], Any], X: npt.NDArray[Any], expect_error: npt.NDArray[np.bool_]) -> float:
    """Mean wall time [s] of ``predict`` on each window alone.

    A query known (from the batch prediction) to have no estimate may raise
    ``ValueError`` on its own; it is still timed.
    """
    total = 0.0
    for i in range(len(X)):
        q = X[i : i + 1]
        t0 = time.perf_counter()
        try:
            predict(q)
        except ValueError:
            if not expect_error[i]:
                raise
        total += time.perf_counter() - t0
    return total / len(X)


def extra_test_windows(run: Trajectory, data: PendulumData, seed_offset: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Windows of an extra test run, normalised with the training statistics and with fresh noise."""
    raw = measurements(run)
    std = math.sqrt(data.config.noise_variance)
    noisy = data.normaliser.transform(raw) + np.random.default_rng(data.config.seed + seed_offset).normal(0.0, std, raw.shape)
    return make_windows(noisy, run.friction, run.t, data.config.window)


def run_study(
    config: StudyConfig | None = None,
    models_dir: str | Path = "models",
    progress: Progress | None = None,
    params: PendulumParams | None = None,
) -> StudyResult:
    """Run the whole study; save the fitted models under ``models_dir`` (replacing them).

    Parameters
    ----------
    config : StudyConfig, optional
        Thesis settings by default; :meth:`StudyConfig.quick_config` for a short run.
    models_dir : path
        Folder for ``lstm/`` and ``nadaraya_watson*/`` (their sizes are the storage figures).
    progress : callable(stage, done, total), optional
    params : PendulumParams, optional

    Returns
    -------
    StudyResult
    """
    from ..models.neighbors.nadaraya_watson import NadarayaWatsonRegressor
    from ..models.neural import LSTMRegressor

    cfg = config or StudyConfig()
    t_start = time.perf_counter()
    mdir = Path(models_dir)
    mdir.mkdir(parents=True, exist_ok=True)

    def report(stage: str, done: int, total: int) -> None:
        if progress is not None:
            progress(stage, done, total)

    data = build_datasets(cfg.data, params=params, on_run=lambda i, n: report("simulate", i, n + 1))
    tv_run = simulate(TEST_INITIAL_STATE, data.lqr.K, time_varying_coefficients(), params,
                      duration=cfg.data.duration, dt=cfg.data.dt)
    report("simulate", data.n_train_sets + 2, data.n_train_sets + 2)
    X_tv, y_tv, _ = extra_test_windows(tv_run, data, seed_offset=3)

    X_train = data.X_train.astype(np.float32)
    X_test = data.X_test.astype(np.float32)
    y_test = data.y_test
    baseline_value = float(np.mean(data.y_train))
    baseline_rmse = rmse(np.full_like(y_test, baseline_value), y_test)
    n_q = len(y_test)
    scores: dict[str, ModelScore] = {}
    tv_pred: dict[str, FloatArray] = {}

    # ---- LSTM (Table 3.4)
    lstm = LSTMRegressor(
        hidden_sizes=(10, 10), cell_activation="relu", dropout=0.0, l1=0.0, preset="thesis",
        epochs=cfg.lstm_epochs, batch_size=cfg.lstm_batch_size, random_state=cfg.data.seed,
        feature_names=list(MEASUREMENT_NAMES), num_threads=cfg.torch_threads,
    )

    def on_epoch(epoch: int, _history: dict[str, list[float]]) -> bool:
        report("lstm", epoch, cfg.lstm_epochs)
        return False

    lstm.fit(X_train, data.y_train, epoch_callback=on_epoch)
    pred = np.asarray(lstm.predict(X_test), dtype=float)
    answered = np.ones(n_q, dtype=bool)
    report("predict", 0, 3 * n_q)
    per_query = _time_single_queries(lstm.predict, X_test, ~answered)
    report("predict", n_q, 3 * n_q)
    storage = lstm.save(mdir / "lstm", force=True)
    scores["lstm"] = ModelScore(
        "lstm", pred, answered, rmse(pred, y_test), rmse(pred, y_test), float(lstm.train_seconds_),
        per_query, int(storage),
        {"architecture": "LSTM 10 (ReLU) - LSTM 10 (ReLU) - Dense 1 (linear), Table 3.4",
         "epochs": cfg.lstm_epochs, "batch_size": cfg.lstm_batch_size,
         "optimiser": "Adam, learning rate 1e-3 (Keras default)",
         "target_scaling": "standardised inside the model"},
    )
    tv_pred["lstm"] = np.asarray(lstm.predict(X_tv.astype(np.float32)), dtype=float)

    # ---- Nadaraya-Watson (Algorithm 3, Sec. 4.4), both readings of the threshold
    other = "distance" if cfg.nw_reading == "squared" else "squared"
    for k, (name, reading) in enumerate((("nadaraya_watson", cfg.nw_reading), ("nadaraya_watson_alternative", other))):
        radius = cfg.radius_for(reading)
        nw = NadarayaWatsonRegressor(
            bandwidth=cfg.nw_bandwidth, radius=radius, n_neighbors=None, kernel="gaussian",
            feature_names=list(MEASUREMENT_NAMES), on_empty="nan",
        )
        t0 = time.perf_counter()
        nw.fit(X_train, data.y_train)
        fit_s = time.perf_counter() - t0
        raw_pred = np.asarray(nw.predict(X_test), dtype=float)
        answered = np.isfinite(raw_pred)
        pred = np.where(answered, raw_pred, baseline_value)
        per_query = _time_single_queries(nw.predict, X_test, ~answered)
        report("predict", (2 + k) * n_q, 3 * n_q)
        storage = nw.save(mdir / name, force=True)
        rm_ans = rmse(raw_pred[answered], y_test[answered]) if answered.any() else float("nan")
        tv_raw = np.asarray(nw.predict(X_tv.astype(np.float32)), dtype=float)
        tv_pred[name] = np.where(np.isfinite(tv_raw), tv_raw, baseline_value)
        scores[name] = ModelScore(
            name, pred, answered, rmse(pred, y_test), rm_ans, fit_s, per_query, int(storage),
            {"bandwidth": cfg.nw_bandwidth, "threshold": cfg.nw_threshold, "threshold_reading": reading,
             "radius": radius,
             "neighbourhood": (f"squared Euclidean distance < {cfg.nw_threshold} (Algorithm 3 as printed)"
                               if reading == "squared" else
                               f"Euclidean distance < {cfg.nw_threshold} (= 3 sigma, Sec. 4.4)"),
             "kernel": "gaussian (eq. 4.12)",
             "fallback": "training-mean label for queries with no neighbour (counted, included in rmse)",
             "tv_n_no_neighbour": int((~np.isfinite(tv_raw)).sum())},
        )

    tv_baseline = rmse(np.full_like(y_tv, baseline_value), y_tv)
    time_varying = {
        "friction": "time-varying, eqs. 3.26-3.27",
        "initial_state": dict(TEST_INITIAL_STATE._asdict()),
        "baseline_mean_rmse": tv_baseline,
        **{f"{name}_rmse": rmse(p, y_tv) for name, p in tv_pred.items()},
        "nadaraya_watson_n_no_neighbour": scores["nadaraya_watson"].details["tv_n_no_neighbour"],
    }
    for s in scores.values():
        s.details.pop("tv_n_no_neighbour", None)
    return StudyResult(
        config=cfg, data=data, baseline_value=baseline_value, baseline_rmse=baseline_rmse, scores=scores,
        time_varying=time_varying, time_varying_run=tv_run, time_varying_predictions=tv_pred,
        models_dir=mdir, seconds=time.perf_counter() - t_start,
    )
