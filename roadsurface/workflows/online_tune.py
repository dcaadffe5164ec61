"""``tune-online``: choose a model's online-estimator options on its validation runs.

The fusion options of :class:`roadsurface.online.OnlineOptions` are choices
that must not be made on test runs. This workflow runs the estimator once per
validation run (the window probabilities do not depend on them), replays the
filter (:meth:`~roadsurface.online.OnlineEstimator.replay`) for every point of
a grid, and keeps:

1. ``evidence_weight``, ``change_rate_per_s`` and ``excitation_threshold_g``
   that minimise the **log loss of the fused belief** over the validation
   ticks that have one (a proper scoring rule: it rewards a belief that is
   right and as sure as it should be, so it also calibrates the fused output);
2. then, among the thresholds of :data:`CONFIDENCE_GRID` that leave a surface
   reported on at least :data:`MIN_COVERAGE` of the validation ticks, the
   smallest whose confident ticks reach ``target_accuracy``; when none does,
   the most accurate of them (an estimator that answers on 5 % of the ticks
   is not useful however accurate; when no threshold has that coverage,
   the lowest of the grid).

The choice is written to the model folder as ``online_options.json``
(checksummed in ``model.json``), which :meth:`OnlineEstimator.load` then uses
as its defaults; options given on the command line still win.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from .._io import read_json, write_json
from ..data.run_folders import read_runs
from ..data.surfaces import SURFACE_NAMES
from ..evaluation import online_metrics as om
from ..models.bundle import TRAINING_RECORD
from ..models.persistence import replace_model_files
from ..online.estimator import ONLINE_OPTIONS_FILE, OnlineEstimator
from .calibrate import choose_calibration_runs
from .online_eval import truth_at_ticks

EVIDENCE_WEIGHTS: tuple[float, ...] = (0.02, 0.05, 0.1, 0.2, 0.4)
CHANGE_RATES_PER_S: tuple[float, ...] = (1 / 300, 1 / 60, 1 / 20)
EXCITATION_THRESHOLDS_G: tuple[float, ...] = (0.03, 0.06, 0.1, 0.15)
"""Candidate excitation thresholds (g). None is 0: a window with no lateral or longitudinal
acceleration carries no friction information (on the transitions validation runs the LSTM's
windows under 0.03 g were right 51 % of the time, about chance, against 88-90 % from 0.03 to 0.2 g;
``excitation_bins`` of the result), and a zero threshold would let them move the belief."""
EXCITATION_BINS_G: tuple[float, ...] = (0.0, 0.03, 0.06, 0.1, 0.2, 0.4, 0.7, math.inf)
CONFIDENCE_GRID: tuple[float, ...] = (0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.97, 0.99, 0.995, 0.999)
MIN_COVERAGE = 0.2
"""A confidence threshold must leave a surface reported on at least this share of the validation ticks."""
TARGET_ACCURACY = 0.98
"""Accuracy the confident estimates should reach on the validation runs (issue 12's goal)."""


def _fused_log_loss(frames: Sequence[Any], truths: Sequence[np.ndarray]) -> tuple[float, int]:
    losses, n = 0.0, 0
    for df, y in zip(frames, truths, strict=True):
        P = df[[f"p_{s}" for s in SURFACE_NAMES]].to_numpy(dtype=np.float64)
        ok = np.isfinite(P).all(axis=1) & (y >= 0)
        if ok.any():
            p = np.clip(P[ok, y[ok]], 1e-12, 1.0)
            losses += float(-np.log(p).sum())
            n += int(ok.sum())
    return (losses / n if n else math.inf), n


def _selective(frames: Sequence[Any], truths: Sequence[np.ndarray], threshold: float) -> tuple[float, float]:
    """(accuracy, coverage) of the ticks whose fused confidence reaches ``threshold``."""
    right = covered = total = 0
    for df, y in zip(frames, truths, strict=True):
        live = df["state"].isin(("estimating", "holding")).to_numpy()
        conf = df["confidence"].to_numpy(dtype=np.float64)
        P = df[[f"p_{s}" for s in SURFACE_NAMES]].to_numpy(dtype=np.float64)
        pick = live & (conf >= threshold) & (y >= 0)
        total += int((y >= 0).sum())
        covered += int(pick.sum())
        if pick.any():
            right += int((np.argmax(P[pick], axis=1) == y[pick]).sum())
    return (right / covered if covered else math.nan), (covered / total if total else 0.0)


def excitation_bins(details: Sequence[Any], truths: Sequence[np.ndarray]) -> list[dict[str, Any]]:
    """Share of windows and accuracy of the calibrated window estimate per excitation band (:data:`EXCITATION_BINS_G`)."""
    e = np.concatenate([d["excitation"].to_numpy(dtype=np.float64) for d in details]) if details else np.zeros(0)
    q = (np.concatenate([d[[f"win_p_{s}" for s in SURFACE_NAMES]].to_numpy(dtype=np.float64) for d in details])
         if details else np.zeros((0, 3)))
    y = np.concatenate(list(truths)) if truths else np.zeros(0, dtype=np.int64)
    ok = np.isfinite(e) & np.isfinite(q).all(axis=1) & (y >= 0)
    e, q, y = e[ok], q[ok], y[ok]
    out = []
    for lo, hi in itertools.pairwise(EXCITATION_BINS_G):
        m = (e >= lo) & (e < hi)
        out.append({"from_g": lo, "to_g": hi, "share": float(m.mean()) if e.size else 0.0,
                    "accuracy": float((np.argmax(q[m], axis=1) == y[m]).mean()) if m.any() else None,
                    "mean_confidence": float(q[m].max(axis=1).mean()) if m.any() else None})
    return out


def tune_online(
    model_dir: str | Path,
    runs_dir: str | Path,
    *,
    split: str | None = None,
    target_accuracy: float = TARGET_ACCURACY,
    write: bool = True,
    progress: bool = True,
    console: Console | None = None,
) -> dict[str, Any]:
    """Grid-search the online options on validation runs; write them into the model folder.

    Parameters
    ----------
    model_dir : path
        A saved, preferably calibrated, model folder.
    runs_dir : path
        Runs holding the model's validation runs (``split=None``, the default)
        or runs of ``split``; training runs are refused.
    split : str, optional
        As ``calibrate``'s ``--split``.
    target_accuracy : float
        Accuracy the confident ticks should reach (module docstring).
    write : bool
        Write ``online_options.json`` into ``model_dir`` (atomically).
    progress : bool
        Show a progress bar.
    console : Console, optional
        Where to print.

    Returns
    -------
    dict
        ``options`` (the choice), ``validation`` (its log loss, accuracy and
        coverage of the confident ticks, false changes per hour), ``grid``
        (every point's log loss) and ``run_ids``.

    Examples
    --------
    >>> tune_online("models/lstm", "runs/")["options"]["evidence_weight"]   # doctest: +SKIP
    0.1
    """
    con = console or Console(stderr=True)
    if not 0.0 < target_accuracy <= 1.0:
        raise ValueError(f"target accuracy must lie in (0, 1], got {target_accuracy}")
    base = OnlineEstimator.load(model_dir)
    rec_path = Path(model_dir) / TRAINING_RECORD
    record: dict[str, Any] = dict(read_json(rec_path)) if rec_path.exists() else {}
    runs = choose_calibration_runs(list(read_runs(runs_dir)), split, record, runs_dir, model_dir, con)
    period = base.sample_period_s
    details, truths = [], []
    for run in runs:
        base.reset()
        d = base.run(run.data, details=True)
        details.append(d)
        truths.append(truth_at_ticks(run, d["time"].to_numpy(dtype=np.float64), period)[0])
    grid = list(itertools.product(EVIDENCE_WEIGHTS, CHANGE_RATES_PER_S, EXCITATION_THRESHOLDS_G))
    scores: list[dict[str, Any]] = []
    with Progress(TextColumn("[bold]tune-online[/] {task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), disable=not progress) as bar:
        task = bar.add_task(f"{len(grid)} option sets on {len(runs)} validation runs", total=len(grid))
        for w, rate, thr in grid:
            frames = [base.replay(d, evidence_weight=w, change_rate_per_s=rate, excitation_threshold_g=thr)
                      for d in details]
            loss, n = _fused_log_loss(frames, truths)
            scores.append({"evidence_weight": w, "change_rate_per_s": rate, "excitation_threshold_g": thr,
                           "log_loss": loss, "ticks": n})
            bar.advance(task)
    best = min(scores, key=lambda s: (s["log_loss"], -s["excitation_threshold_g"]))
    chosen = {k: best[k] for k in ("evidence_weight", "change_rate_per_s", "excitation_threshold_g")}
    frames = [base.replay(d, **chosen) for d in details]
    sweep = []
    for c in CONFIDENCE_GRID:
        acc, cov = _selective(frames, truths, c)
        sweep.append({"confidence_threshold": c, "accuracy": acc, "coverage": cov})
    usable = [s for s in sweep if not math.isnan(s["accuracy"]) and s["coverage"] >= MIN_COVERAGE]
    reaching = [s for s in usable if s["accuracy"] >= target_accuracy]
    if reaching:
        pick = reaching[0]
    elif usable:
        pick = max(usable, key=lambda s: s["accuracy"])
    else:
        pick = sweep[0]
    chosen["confidence_threshold"] = pick["confidence_threshold"]
    final = [base.replay(d, **chosen) for d in details]
    fc = om.FalseChanges(0, 0, 0.0)
    for df, y in zip(final, truths, strict=True):
        t = df["time"].to_numpy(dtype=np.float64)
        fc = fc + om.false_changes(t, y, om.surface_codes(df["surface"].tolist()), om.DEFAULT_SETTLE_S)
    result: dict[str, Any] = {
        "options": chosen,
        "target_accuracy": target_accuracy,
        "reached_target": bool(reaching),
        "validation": {"log_loss": best["log_loss"], "ticks": best["ticks"], "accuracy": pick["accuracy"],
                       "coverage": pick["coverage"], "false_changes": fc.to_dict()},
        "confidence_sweep": sweep,
        "excitation_bins": excitation_bins(details, truths),
        "grid": scores,
        "run_ids": [r.run_id for r in runs],
        "calibrated": base.calibrated,
    }
    con.print(
        f"chosen on {len(runs)} validation runs: evidence weight {chosen['evidence_weight']:g}, change rate "
        f"{chosen['change_rate_per_s']:.4g}/s, excitation threshold {chosen['excitation_threshold_g']:g} g, "
        f"confidence threshold {chosen['confidence_threshold']:g} (fused log loss {best['log_loss']:.3f}; "
        f"confident ticks {pick['coverage']:.1%} at accuracy {pick['accuracy']:.1%})", highlight=False)
    if not reaching:
        con.print(f"no confidence threshold reaches {target_accuracy:.0%} on the validation runs with at "
                  f"least {MIN_COVERAGE:.0%} of the ticks reported; the most accurate such one is kept",
                  highlight=False)
    if write:
        def put(tmp: Path) -> None:
            write_json(tmp / ONLINE_OPTIONS_FILE, result, force=True)

        replace_model_files(model_dir, put, inputs=(runs_dir,))
        con.print(f"wrote {Path(model_dir) / ONLINE_OPTIONS_FILE}", highlight=False)
    return result
