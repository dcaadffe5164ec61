"""The study's data: 24 training data sets, one test set, normalisation, noise, windows (Sec. 3.5).

Protocol (thesis Sec. 3.5, with the readings this project takes):

* **Runs.** Each data set is a 0.5 s closed-loop simulation
  (:func:`roadsurface.pendulum.dynamics.simulate`) sampled every 1 ms at
  ``t = 0.001, ..., 0.500`` s (500 samples; ``t = 0`` is the initial state
  and not a sample). Data sets 1-12 use the constant friction of eqs.
  3.24-3.25, data sets 13-24 the time-varying friction of eqs. 3.26-3.27.
* **Initial states.** "A diverse range of pendulum angles, cart velocities
  and pendulum velocities": for each half (constant / time-varying) a seeded
  Latin hypercube of 12 points over the box :data:`INITIAL_STATE_BOX`
  (``x = 0``, ``theta`` +-0.1 rad, ``x_dot`` +-0.05 m/s, ``theta_dot``
  +-0.2 rad/s), so every variable is spread evenly over its range in each
  half. The thesis varies "pendulum angles, cart velocities, and pendulum
  velocities", so every run starts at ``x = 0``. The box is sized so that the
  test run (``theta`` 0.05 rad, at rest) lies inside the training range and
  fills a useful part of the normalised range: with the heavy noise (std
  0.14 on a [-1, 0] scale), a box several times wider (e.g. ``x_dot`` +-0.3
  m/s, ``theta_dot`` +-0.5 rad/s) squeezes the test signals into a small
  part of the range and no estimator then beats the training mean. The test
  state ``[0, 0.05, 0, 0]`` is not among the training states.
* **Test set.** One run from ``[x, theta, x_dot, theta_dot] = [0, 0.05, 0, 0]``
  with the constant friction of eqs. 3.24-3.25 (the thesis says only "in the
  same manner"; constant is the natural reading, and
  :func:`build_datasets` can also make the time-varying one).
* **Measurements.** ``theta`` [rad], ``x`` [m], ``V`` [V] (Table 3.2),
  normalised per channel with eqs. 3.28-3.30 exactly as printed,
  ``(y - y_max) / (y_max - y_min)`` (range [-1, 0]; ERRATA), with ``y_min``
  and ``y_max`` taken from the noise-free training measurements only, then
  Gaussian noise ``N(0, 0.02)`` added to every normalised value. The 0.02 is
  read as the *variance* (ERRATA), so the standard deviation is
  ``sqrt(0.02) = 0.1414``. Training and test sets get independent seeded noise.
* **Windows.** 10 consecutive samples ``i-9 .. i`` (shape ``(10, 3)``,
  channels ``theta, x, V``) labelled with the true (noise-free) friction force
  [N] at sample ``i+1``, for ``i = 10 .. 499``: 490 windows per data set,
  11,760 for training and 490 test estimates labelled at 0.011-0.500 s
  (made from windows ending at 0.010-0.499 s).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.stats import qmc

from ..models.persistence import load_npz, save_npz
from .dynamics import N_STATES, STATE_NAMES, PendulumParams, State, Trajectory, simulate
from .friction import SCHEDULES, constant_coefficients, time_varying_coefficients
from .lqr import LQRDesign, lqr_gain

FloatArray = npt.NDArray[np.float64]

#: Measured channels (Table 3.2) in window order, and their units.
MEASUREMENT_NAMES: tuple[str, ...] = ("theta", "x", "V")
MEASUREMENT_UNITS: dict[str, str] = {"theta": "rad", "x": "m", "V": "V"}

#: Box the training initial states are drawn from: (low, high) per state variable.
INITIAL_STATE_BOX: dict[str, tuple[float, float]] = {
    "x": (0.0, 0.0),  # m: every run starts at the track origin, like the test run
    "theta": (-0.10, 0.10),  # rad
    "x_dot": (-0.05, 0.05),  # m/s
    "theta_dot": (-0.20, 0.20),  # rad/s
}
TEST_INITIAL_STATE = State(x=0.0, theta=0.05, x_dot=0.0, theta_dot=0.0)
NOISE_VARIANCE = 0.02  # N(0, 0.02): variance (ERRATA); std = sqrt(0.02)
WINDOW = 10


@dataclass(frozen=True)
class DataConfig:
    """How the study's data sets are made.

    Parameters
    ----------
    n_constant, n_time_varying : int
        Training data sets with constant (eqs. 3.24-3.25) and time-varying
        (eqs. 3.26-3.27) friction; 12 and 12 in the thesis.
    duration, dt : float
        Run length and sample period [s].
    window : int
        Samples per window.
    noise_variance : float
        Variance of the Gaussian noise on normalised measurements.
    test_schedule : {"constant", "time_varying"}
        Friction of the test run.
    seed : int
        Seeds the initial states (``seed``) and the noise (``seed + 1`` for
        training, ``seed + 2`` for the test).
    """

    n_constant: int = 12
    n_time_varying: int = 12
    duration: float = 0.5
    dt: float = 1e-3
    window: int = WINDOW
    noise_variance: float = NOISE_VARIANCE
    test_schedule: str = "constant"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n_constant < 0 or self.n_time_varying < 0 or self.n_constant + self.n_time_varying < 1:
            raise ValueError(
                f"need at least one training data set, got n_constant={self.n_constant}, "
                f"n_time_varying={self.n_time_varying}"
            )
        if self.window < 1:
            raise ValueError(f"window must be >= 1 sample, got {self.window}")
        if self.noise_variance < 0:
            raise ValueError(f"noise_variance must be >= 0, got {self.noise_variance}")
        if self.test_schedule not in SCHEDULES:
            raise ValueError(f"test_schedule must be one of {', '.join(SCHEDULES)}, got {self.test_schedule!r}")


def initial_states(n: int, seed: int, box: dict[str, tuple[float, float]] | None = None) -> FloatArray:
    """``n`` initial states (rows in :data:`~.dynamics.STATE_NAMES` order) from a seeded Latin hypercube.

    Examples
    --------
    >>> initial_states(12, seed=0).shape
    (12, 4)
    """
    b = box or INITIAL_STATE_BOX
    if n == 0:
        return np.zeros((0, N_STATES))
    missing = [name for name in STATE_NAMES if name not in b]
    if missing:
        raise ValueError(f"initial state box lacks {', '.join(missing)}")
    lo = np.array([b[name][0] for name in STATE_NAMES])
    hi = np.array([b[name][1] for name in STATE_NAMES])
    unit = qmc.LatinHypercube(d=N_STATES, seed=np.random.default_rng(seed)).random(n)
    if np.any(hi < lo):
        raise ValueError(f"initial state box has low > high: {b}")
    return np.asarray(lo + unit * (hi - lo), dtype=float)


def measurements(traj: Trajectory) -> FloatArray:
    """The measured channels ``theta [rad], x [m], V [V]`` of a run, shape ``(n, 3)`` (Table 3.2)."""
    return np.column_stack([traj.column("theta"), traj.column("x"), traj.voltage])


class MeasurementNormaliser:
    """Eqs. 3.28-3.30 as printed: ``(y - y_max) / (y_max - y_min)`` per channel (range [-1, 0]).

    Fitted on training measurements only. A constant channel gets a scale of
    1 instead of a division by zero.

    Attributes
    ----------
    min_, max_ : ndarray, shape (3,)
        Per-channel training extremes (``theta, x, V``; SI units).

    Examples
    --------
    >>> norm = MeasurementNormaliser().fit(np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 4.0]]))
    >>> norm.transform(np.array([[1.0, 0.5, 2.0]])).tolist()
    [[-0.5, -0.5, -0.5]]
    """

    def fit(self, samples: npt.ArrayLike) -> MeasurementNormaliser:
        """Fit on an array of measurements, shape ``(..., 3)``."""
        y = np.asarray(samples, dtype=float).reshape(-1, len(MEASUREMENT_NAMES))
        if y.shape[0] == 0 or not np.all(np.isfinite(y)):
            raise ValueError("normaliser needs a non-empty, finite set of training measurements")
        self.min_ = y.min(axis=0)
        self.max_ = y.max(axis=0)
        return self

    @property
    def scale_(self) -> FloatArray:
        """``y_max - y_min`` per channel (1 where the channel is constant)."""
        span = self.max_ - self.min_
        return np.where(span > 0, span, 1.0)

    def transform(self, samples: npt.ArrayLike) -> FloatArray:
        """Normalise ``(..., 3)`` measurements."""
        if not hasattr(self, "max_"):
            raise RuntimeError("MeasurementNormaliser is not fitted; call fit() first")
        y = np.asarray(samples, dtype=float)
        if y.shape[-1] != len(MEASUREMENT_NAMES):
            raise ValueError(f"measurements need {len(MEASUREMENT_NAMES)} channels ({MEASUREMENT_NAMES}), got shape {y.shape}")
        return np.asarray((y - self.max_) / self.scale_, dtype=float)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready statistics."""
        return {
            "formula": "(y - y_max) / (y_max - y_min)  (eqs. 3.28-3.30)",
            "channels": list(MEASUREMENT_NAMES),
            "min": self.min_.tolist(),
            "max": self.max_.tolist(),
        }


def make_windows(
    series: FloatArray, labels: FloatArray, times: FloatArray, window: int = WINDOW
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Windows of one run labelled with the next step's friction (Figure 3.13).

    Parameters
    ----------
    series : ndarray, shape (n, 3)
        Normalised, noisy measurements.
    labels : ndarray, shape (n,)
        Friction force [N] at each sample.
    times : ndarray, shape (n,)
        Sample times [s].
    window : int
        Samples per window.

    Returns
    -------
    X : ndarray, shape (n - window, window, 3)
        ``X[j] = series[j : j + window]``.
    y : ndarray, shape (n - window,)
        ``labels[j + window]``: the friction one step after the window.
    t : ndarray, shape (n - window,)
        Time of each label [s].

    Examples
    --------
    >>> X, y, t = make_windows(np.zeros((500, 3)), np.arange(500.0), np.arange(500.0), 10)
    >>> X.shape, float(y[0]), float(y[-1])
    ((490, 10, 3), 10.0, 499.0)
    """
    s = np.asarray(series, dtype=float)
    lab = np.asarray(labels, dtype=float)
    n = s.shape[0]
    if lab.shape != (n,) or np.shape(times) != (n,):
        raise ValueError(f"labels and times must have one entry per sample ({n}), got {lab.shape}, {np.shape(times)}")
    if n <= window:
        raise ValueError(f"a run of {n} samples has no window of {window} samples with a next-step label")
    idx = np.arange(n - window)[:, None] + np.arange(window)[None, :]
    return s[idx], lab[window:], np.asarray(times, dtype=float)[window:]


@dataclass
class PendulumData:
    """Everything the study trains and tests on.

    Attributes
    ----------
    train_runs, test_run : Trajectory
        The simulations (noise-free).
    train_raw, test_raw : ndarray, shapes (24, 500, 3) and (500, 3)
        Measurements ``theta, x, V`` in SI units.
    train_measured, test_measured : ndarray
        Normalised (eqs. 3.28-3.30) plus noise: what the estimators see.
    X_train, y_train : ndarray, shapes (11760, 10, 3) and (11760,)
        Training windows and friction labels [N].
    X_test, y_test, t_test : ndarray, shapes (490, 10, 3), (490,), (490,)
        Test windows, labels [N] and label times [s].
    normaliser : MeasurementNormaliser
    lqr : LQRDesign
    config : DataConfig
    """

    train_runs: list[Trajectory]
    test_run: Trajectory
    train_raw: FloatArray
    test_raw: FloatArray
    train_measured: FloatArray
    test_measured: FloatArray
    X_train: FloatArray
    y_train: FloatArray
    X_test: FloatArray
    y_test: FloatArray
    t_test: FloatArray
    normaliser: MeasurementNormaliser
    lqr: LQRDesign
    config: DataConfig
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_train_sets(self) -> int:
        """Number of training data sets."""
        return len(self.train_runs)

    def save(self, path: str | Path) -> None:
        """Write the data sets to ``.npz`` (no pickle); overwrites ``path`` (callers write atomically)."""
        save_npz(
            Path(path),
            train_t=np.stack([r.t for r in self.train_runs]),
            train_states=np.stack([r.states for r in self.train_runs]),
            train_friction=np.stack([r.friction for r in self.train_runs]),
            train_raw=self.train_raw,
            train_measured=self.train_measured,
            train_schedule=np.array([r.schedule for r in self.train_runs]),
            train_initial_states=np.array([r.initial_state for r in self.train_runs]),
            test_t=self.test_run.t,
            test_states=self.test_run.states,
            test_friction=self.test_run.friction,
            test_raw=self.test_raw,
            test_measured=self.test_measured,
            test_initial_state=np.array(self.test_run.initial_state),
            state_names=np.array(STATE_NAMES),
            measurement_names=np.array(MEASUREMENT_NAMES),
            normaliser_min=self.normaliser.min_,
            normaliser_max=self.normaliser.max_,
        )


def load_saved_arrays(path: str | Path, sha256: str | None = None) -> dict[str, np.ndarray]:
    """Read a file written by :meth:`PendulumData.save` (``allow_pickle=False``).

    ``sha256``: the checksum recorded in the study's ``results.json``
    (``sha256["datasets.npz"]``); a file that differs is refused, named.
    """
    return load_npz(Path(path), sha256=sha256)


def build_datasets(
    config: DataConfig | None = None,
    params: PendulumParams | None = None,
    lqr: LQRDesign | None = None,
    on_run: Callable[[int, int], None] | None = None,
    train_states: Sequence[Sequence[float]] | None = None,
) -> PendulumData:
    """Simulate, normalise, add noise and window the study's data sets.

    Parameters
    ----------
    config : DataConfig, optional
        Protocol settings (the thesis's by default).
    params : PendulumParams, optional
        Table 3.3 by default.
    lqr : LQRDesign, optional
        The controller; :func:`~.lqr.lqr_gain` by default.
    on_run : callable(done, total), optional
        Progress callback after each simulated run.
    train_states : sequence of 4-sequences, optional
        Explicit training initial states (constant-friction ones first);
        default :func:`initial_states`.

    Returns
    -------
    PendulumData

    Examples
    --------
    >>> data = build_datasets(DataConfig(n_constant=1, n_time_varying=1))
    >>> data.train_raw.shape, data.X_train.shape, data.X_test.shape
    ((2, 500, 3), (980, 10, 3), (490, 10, 3))
    """
    cfg = config or DataConfig()
    p = params or PendulumParams()
    design = lqr or lqr_gain(p)
    n_train = cfg.n_constant + cfg.n_time_varying
    if train_states is None:
        states = np.vstack(
            [initial_states(cfg.n_constant, cfg.seed), initial_states(cfg.n_time_varying, cfg.seed + 1000)]
        )
    else:
        states = np.asarray(train_states, dtype=float)
        if states.shape != (n_train, N_STATES):
            raise ValueError(f"train_states must have shape ({n_train}, {N_STATES}), got {states.shape}")
    schedules = [constant_coefficients()] * cfg.n_constant + [time_varying_coefficients()] * cfg.n_time_varying
    total = n_train + 1
    runs: list[Trajectory] = []
    for i, (s0, sched) in enumerate(zip(states, schedules, strict=True)):
        runs.append(simulate(s0, design.K, sched, p, duration=cfg.duration, dt=cfg.dt))
        if on_run:
            on_run(i + 1, total)
    test = simulate(TEST_INITIAL_STATE, design.K, SCHEDULES[cfg.test_schedule](), p, duration=cfg.duration, dt=cfg.dt)
    if on_run:
        on_run(total, total)

    train_raw = np.stack([measurements(r) for r in runs])
    test_raw = measurements(test)
    norm = MeasurementNormaliser().fit(train_raw)
    std = float(np.sqrt(cfg.noise_variance))
    train_measured = norm.transform(train_raw) + np.random.default_rng(cfg.seed + 1).normal(0.0, std, train_raw.shape)
    test_measured = norm.transform(test_raw) + np.random.default_rng(cfg.seed + 2).normal(0.0, std, test_raw.shape)

    parts = [make_windows(train_measured[i], runs[i].friction, runs[i].t, cfg.window) for i in range(n_train)]
    X_train = np.concatenate([x for x, _, _ in parts])
    y_train = np.concatenate([y for _, y, _ in parts])
    X_test, y_test, t_test = make_windows(test_measured, test.friction, test.t, cfg.window)
    return PendulumData(
        train_runs=runs, test_run=test, train_raw=train_raw, test_raw=test_raw,
        train_measured=train_measured, test_measured=test_measured,
        X_train=X_train, y_train=y_train, X_test=X_test, y_test=y_test, t_test=t_test,
        normaliser=norm, lqr=design, config=cfg,
        info={"noise_std": std, "initial_states": states.tolist()},
    )
