"""Fitting, saving and loading the models of a workflow: the LSTM, Nadaraya-Watson and its tuning.

Shared by ``train`` and ``reproduce``: one way to construct each model from
windows, to calibrate its probabilities on the validation windows
(:func:`calibrate_fitted`, docs/calibration.md), to record what it was
trained on (``training_run.json``) and to save it with its normaliser and
calibration in one atomic model folder.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from rich.console import Console

from .._io import write_json
from ..data.runs import Run
from ..data.windows import Normaliser, WindowSet
from ..evaluation.probability import brier_score, expected_calibration_error
from ..evaluation.results import (
    to_jsonable,
)
from ..evaluation.scoring import PipelineError
from ..models.bundle import NORMALISER_FILE, TRAINING_RECORD, load_bundle
from ..models.calibration import (
    CALIBRATION_FILE,
    Calibration,
    class_prior,
    fit_calibration,
    negative_log_likelihood,
    save_calibration,
    surface_proba,
)
from ..models.conformal import ConformalMu
from ..models.persistence import folder_size, save_model

DEFAULT_NORMALISATION = "zscore"
"""Normalisation of ``reproduce`` and ``train`` unless ``--normalisation`` says otherwise.

Eq. 5.1 as printed (``"thesis"``, onto [-1, 0]) is available, but per-channel
z-scores fitted on the training runs classified better with both models on
the full thesis catalog (seed 0, fast preset, 2575 test queries), on two
states of the simulator: LSTM 64.0 % -> 82.6 % and 58.1 % -> 84.6 %,
Nadaraya-Watson (sigma = 0.505, K = 10) 86.3 % -> 87.7 % and 57.4 % -> 62.9 %
(docs/reproduce.md).
"""


THESIS_BANDWIDTH = 0.505


THESIS_NEIGHBORS = 10


def _nw_class() -> Any:
    try:
        from ..models.neighbors.nadaraya_watson import NadarayaWatsonClassifier
    except ImportError as exc:
        raise PipelineError(f"the Nadaraya-Watson model is not available ({exc})") from None
    return NadarayaWatsonClassifier


def _lstm_class() -> Any:
    try:
        from ..models.neural import LSTMClassifier
    except ImportError as exc:
        raise PipelineError(f"the LSTM model is not available ({exc})") from None
    return LSTMClassifier


def _accepts(cls: Any, param: str) -> bool:
    try:
        return param in cls().get_params()
    except TypeError:
        return False


@dataclass
class FittedModel:
    """A fitted model, its wall-clock fit time and what to record about it.

    ``calibration`` is set by :func:`calibrate_fitted` (None: not calibrated,
    ``calibration_record`` says why) and saved as ``calibration.json``;
    ``conformal`` (mu prediction intervals, :mod:`roadsurface.models.conformal`)
    as ``conformal.npz``.
    """

    name: str
    model: Any
    train_seconds: float
    hyperparameters: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)
    calibration: Calibration | None = None
    calibration_record: dict[str, Any] = field(default_factory=dict)
    conformal: ConformalMu | None = None


def calibration_scores(proba: Any, y: Any, calibration: Calibration | None) -> dict[str, Any]:
    """NLL, ECE and Brier score of ``proba`` before and after ``calibration`` (None: identity).

    Returns
    -------
    dict
        ``{"nll_before", "nll_after", "ece_before", "ece_after", "brier_before", "brier_after"}``.
    """
    after = calibration.transform(proba) if calibration is not None else proba
    out: dict[str, Any] = {}
    for tag, p in (("before", proba), ("after", after)):
        out[f"nll_{tag}"] = negative_log_likelihood(p, y)
        out[f"ece_{tag}"] = expected_calibration_error(p, y)
        out[f"brier_{tag}"] = brier_score(p, y)
    return out


def calibrate_fitted(
    fitted: FittedModel, train: WindowSet, val: WindowSet, source: str = "validation runs"
) -> Calibration | None:
    """Fit temperature scaling of ``fitted``'s probabilities on the validation windows ``val``.

    One ``predict_proba`` over ``val`` (columns mapped to ice, wet, dry by
    :func:`~roadsurface.models.calibration.surface_proba`), then
    :func:`~roadsurface.models.calibration.fit_calibration` with the class
    prior of the ``train`` windows. Sets ``fitted.calibration`` and
    ``fitted.calibration_record`` (what ``training_run.json`` records:
    temperature, NLL / ECE / Brier before and after, the runs; or why there
    is no calibration: no validation windows, no probabilities).

    Note: the validation runs are also the LSTM's early-stopping set and the
    tuned Nadaraya-Watson's grid-search set (the protocol's only held-out
    non-test data); ``roadsurface calibrate`` refits on other runs.

    Returns
    -------
    Calibration or None
    """
    prior = class_prior(train.surface)
    proba = surface_proba(fitted.model, val.X) if len(val) else None
    return calibrate_from_proba(fitted, proba, val.surface, val.run_ids, prior, source)


def calibrate_from_proba(fitted: FittedModel, proba: Any, labels: Any, run_ids: Any, prior: Any,
                         source: str) -> Calibration | None:
    """The calibration step of :func:`calibrate_fitted` from validation probabilities already computed
    (None: the model gives none), their labels and run ids, and the training class prior."""
    fitted.calibration = None
    if len(labels) == 0:
        fitted.calibration_record = {"file": None, "reason": "no validation windows", "class_prior": list(prior)}
        return None
    if proba is None:
        fitted.calibration_record = {"file": None, "reason": "the model gives no surface probabilities",
                                     "class_prior": list(prior)}
        return None
    ids = tuple(dict.fromkeys(str(r) for r in run_ids))
    cal = replace(fit_calibration(proba, labels, prior), run_ids=ids, source=source)
    if cal.method == "none":
        fitted.calibration_record = {"file": None, "reason": "no validation window has an estimate",
                                     "class_prior": list(prior)}
        return None
    fitted.calibration = cal
    fitted.calibration_record = calibration_record(cal, proba, labels)
    return cal


def report_calibration(cal: Calibration | None, fm: FittedModel, con: Console) -> None:
    """One console line on ``fm``'s calibration: temperature, NLL and ECE before -> after, or why none."""
    rec = fm.calibration_record
    if cal is None:
        con.print(f"{fm.name}: not calibrated ({rec.get('reason', 'no calibration')})", highlight=False)
        return
    bound = (" (at the bound of the search: on these windows the model's probabilities carry almost no "
             "information)") if cal.at_bound else ""
    con.print(
        f"{fm.name}: calibrated on {rec['n_windows']} validation windows: temperature {rec['temperature']:.3g}, "
        f"NLL {rec['nll_before']:.3f} -> {rec['nll_after']:.3f}, ECE {rec['ece_before']:.3f} -> "
        f"{rec['ece_after']:.3f}{bound}",
        highlight=False,
    )


def calibration_record(calibration: Calibration, proba: Any, y: Any) -> dict[str, Any]:
    """The ``calibration`` entry of ``training_run.json``: the fit and its scores on its own windows."""
    return {
        "file": CALIBRATION_FILE,
        "method": calibration.method,
        "temperature": calibration.temperature,
        "temperature_at_bound": calibration.at_bound,
        "n_windows": calibration.n_windows,
        "n_runs": len(calibration.run_ids),
        "source": calibration.source,
        "class_prior": list(calibration.class_prior),
        **calibration_scores(proba, y, calibration),
    }


def fit_lstm(
    train: WindowSet,
    val: WindowSet,
    normaliser: Normaliser,
    preset: str = "fast",
    seed: int = 0,
    epochs: int | None = None,
    hidden_sizes: Sequence[int] | None = None,
    progress: bool = True,
    name: str = "lstm",
    params: Mapping[str, Any] | None = None,
) -> FittedModel:
    """Train the LSTM classifier (Table 5.7) on ``train`` with ``val`` as validation windows.

    ``params``: more ``LSTMClassifier`` arguments (``dropout``, ``l1``,
    ``cell_activation``, ``batch_size``), e.g. from ``tune``'s best_params.json.
    """
    cls = _lstm_class()
    kwargs: dict[str, Any] = {"preset": preset, "random_state": seed, "epochs": epochs, **dict(params or {})}
    if hidden_sizes is not None:
        kwargs["hidden_sizes"] = tuple(int(h) for h in hidden_sizes)
    if _accepts(cls, "normaliser"):
        kwargs["normaliser"] = normaliser
    if _accepts(cls, "verbose"):
        kwargs["verbose"] = progress
    model = cls(**kwargs)
    validation = (val.X, val.surface) if len(val) else None
    t0 = time.perf_counter()
    model.fit(train.X, train.surface, validation_data=validation)
    seconds = time.perf_counter() - t0
    hp = {k: v for k, v in kwargs.items() if k not in ("normaliser", "verbose")}
    extra: dict[str, Any] = {}
    for attr in ("n_epochs_", "best_epoch_", "stopped_early_", "train_seconds_"):
        if hasattr(model, attr):
            v = getattr(model, attr)
            extra[attr.rstrip("_")] = v.item() if hasattr(v, "item") else v
    if getattr(model, "best_score_", None):
        extra["best_validation"] = {k: float(v) for k, v in model.best_score_.items()}
    return FittedModel(name, model, seconds, hp, extra)


def _nw_fit_kwargs(cls: Any, windows: WindowSet) -> dict[str, Any]:
    import inspect

    params = inspect.signature(cls.fit).parameters
    kw: dict[str, Any] = {}
    if "mu" in params:
        kw["mu"] = windows.mu
    if "run_ids" in params:
        kw["run_ids"] = windows.run_ids
    if "times" in params:
        kw["times"] = windows.times
    return kw


def fit_nw(
    train: WindowSet,
    normaliser: Normaliser,
    bandwidth: float = THESIS_BANDWIDTH,
    n_neighbors: int = THESIS_NEIGHBORS,
    name: str = "nadaraya_watson",
    extra: Mapping[str, Any] | None = None,
    backend: str = "auto",
) -> FittedModel:
    """Fit Nadaraya-Watson (Algorithm 4 + eq. 4.9, Table 5.8 lookup) on the training windows.

    ``backend`` is the neighbour search (``roadsurface.models.neighbors``);
    every exact one gives the same predictions.
    """
    cls = _nw_class()
    kwargs: dict[str, Any] = {"bandwidth": float(bandwidth), "n_neighbors": int(n_neighbors),
                              "backend": backend}
    if _accepts(cls, "normaliser"):
        kwargs["normaliser"] = normaliser
    model = cls(**kwargs)
    t0 = time.perf_counter()
    model.fit(train.X, train.surface, **_nw_fit_kwargs(cls, train))
    seconds = time.perf_counter() - t0
    hp = {"bandwidth": float(bandwidth), "n_neighbors": int(n_neighbors)}
    if hasattr(model, "get_params"):
        hp.update({k: v for k, v in model.get_params().items()
                   if k not in ("normaliser",) and isinstance(v, (int, float, str, bool, type(None)))})
    return FittedModel(name, model, seconds, hp, dict(extra or {}))


def tune_nw(
    train: WindowSet,
    val: WindowSet,
    bandwidths: Sequence[float] | None = None,
    ks: Sequence[int] | None = None,
) -> dict[str, Any]:
    """Grid search of sigma and K on the validation windows (the thesis's "trial and error").

    ``None`` grids are those of :func:`roadsurface.models.tuning_nw.tune_nadaraya_watson`
    (21 log-spaced bandwidths 0.05-5 plus 0.505; K in 1-50); K values above the
    number of training windows are dropped.
    """
    try:
        from ..models.tuning_nw import tune_nadaraya_watson
    except ImportError as exc:
        raise PipelineError(f"Nadaraya-Watson tuning is not available ({exc})") from None
    if len(val) == 0:
        raise PipelineError("no validation windows to tune Nadaraya-Watson on")
    if ks is not None:
        ks = [k for k in ks if k <= len(train)] or [len(train)]
    elif len(train) < 50:
        ks = sorted({1, 2, 3, 5, 7, 10, len(train)} & set(range(1, len(train) + 1)))
    t0 = time.perf_counter()
    out = dict(
        tune_nadaraya_watson(
            train.X, train.surface, val.X, val.surface, mu_tr=train.mu,
            bandwidths=None if bandwidths is None else list(bandwidths), ks=None if ks is None else list(ks),
        )
    )
    out["tuning_seconds"] = time.perf_counter() - t0
    return out


def best_of_tuning(tuning: Mapping[str, Any]) -> tuple[float, int]:
    for bkey, kkey in (("bandwidth", "n_neighbors"), ("best_bandwidth", "best_n_neighbors"), ("sigma", "k")):
        if bkey in tuning and kkey in tuning:
            return float(tuning[bkey]), int(tuning[kkey])
    if "best" in tuning and isinstance(tuning["best"], Mapping):
        return best_of_tuning(tuning["best"])
    raise PipelineError(f"tuning result has no best bandwidth / n_neighbors: keys {sorted(tuning)}")


def model_storage_bytes(folder: str | Path) -> int:
    """Bytes a saved model needs to predict: its folder without :data:`TRAINING_RECORD`."""
    path = Path(folder)
    record = path / TRAINING_RECORD
    return folder_size(path) - (record.stat().st_size if record.exists() else 0)


def common_sample_period(runs: Sequence[Run], what: str) -> float:
    """The one sample period of ``runs``; a ``ValueError`` naming two runs that differ."""
    if not runs:
        raise ValueError(f"no {what} runs")
    first = runs[0]
    p0 = float(first.meta.sample_period_s)
    for r in runs[1:]:
        if not math.isclose(float(r.meta.sample_period_s), p0, rel_tol=1e-6):
            raise ValueError(
                f"{what} runs have different sample periods: {first.run_id} {p0:g} s, "
                f"{r.run_id} {r.meta.sample_period_s:g} s; resample them to one period "
                "(roadsurface import --period)"
            )
    return p0


def save_fitted(
    fitted: FittedModel,
    folder: Path,
    normaliser: Normaliser,
    record: Mapping[str, Any],
    force: bool,
    inputs: tuple[str | Path, ...] = (),
) -> int:
    """Save the model, its normaliser (if the model did not), calibration and training record, atomically.

    All files are written into a staging folder and checksummed in
    ``model.json`` (:func:`roadsurface.models.persistence.save_model`), which
    also records the sample period and window of the training data.
    ``calibration.json`` is written when ``fitted.calibration`` is set
    (:func:`calibrate_fitted`); the record's ``calibration`` entry says what
    it holds, or why there is none.

    Returns
    -------
    int
        :func:`model_storage_bytes` of the folder.
    """

    def extra_files(tmp: Path) -> None:
        if not (tmp / NORMALISER_FILE).exists():
            normaliser.save(tmp / NORMALISER_FILE)
        if fitted.calibration is not None:
            save_calibration(tmp, fitted.calibration)
        if fitted.conformal is not None:
            fitted.conformal.save(tmp)
        cal_rec = fitted.calibration_record or {"file": None, "reason": "not calibrated"}
        write_json(tmp / TRAINING_RECORD, to_jsonable({
            "name": fitted.name,
            "train_seconds": fitted.train_seconds,
            "hyperparameters": fitted.hyperparameters,
            "extra": fitted.extra,
            **record,
            "calibration": cal_rec,
        }), force=True)

    meta = {k: record[k] for k in ("sample_period_s", "window") if record.get(k) is not None}
    save_model(fitted.model, folder, force=force, meta=meta, extra_files=extra_files, inputs=inputs)
    return model_storage_bytes(folder)


def load_saved(folder: str | Path) -> tuple[Any, Normaliser, dict[str, Any], dict[str, Any]]:
    """Load a model folder: (model, normaliser, model.json, training record or {}).

    :func:`roadsurface.models.bundle.load_bundle` does the reading (one loader
    for the workflows and :mod:`roadsurface.online`).
    """
    return load_bundle(folder, calibration=False).as_tuple()
