"""``evaluate``: a saved model on a folder of runs, written as one result folder.

On a Dask cluster (``scheduler``, :mod:`roadsurface._cluster`) the model's
predictions are computed by tasks, one per shard of whole runs, each loading
the saved model and reading its runs itself
(:func:`roadsurface.evaluation.scoring.cluster_predictions`): the model
folder and the run folder must be at a path every worker reaches. The rest
(baselines, calibration, intervals, single-query timing, metrics, report)
runs here as without a cluster.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Console

from .._cluster import connect, n_workers
from .._io import atomic_dir, check_output_dir
from .._warn import warn
from ..data.run_folders import read_runs
from ..data.runs import Run
from ..data.windows import make_windows
from ..evaluation.machine import machine_info
from ..evaluation.report import write_report
from ..evaluation.results import (
    PREDICTIONS_FILE,
    RESULTS_FILE,
    build_results,
    record_files,
    save_predictions,
    write_results,
)
from ..evaluation.scoring import (
    TASK_WINDOWS,
    PredictRequest,
    cluster_predictions,
    evaluate_model,
    ordered_run_infos,
    shard_runs,
)
from ..models.calibration import load_calibration
from ..models.conformal import load_conformal_mu
from .fitting import load_saved, model_storage_bytes
from .zoo import fit_baselines

if TYPE_CHECKING:
    from distributed import Client


def check_run_periods(runs: Sequence[Run], doc: Mapping[str, Any], where: str | Path) -> None:
    """Refuse runs whose sample period differs from the one the model was trained on.

    A window of 10 samples is 1 s at the thesis's 0.1 s and 0.2 s at 0.02 s:
    a model applied to another period sees different physics and scores
    near zero without any other sign.
    """
    period = doc.get("sample_period_s")
    if period is None:
        warn(f"{where}: the model records no sample period; assuming the runs match the training runs")
        return
    bad = [r for r in runs if not math.isclose(float(r.meta.sample_period_s), float(period), rel_tol=1e-6)]
    if bad:
        r = bad[0]
        raise ValueError(
            f"run {r.run_id} has a sample period of {r.meta.sample_period_s:g} s, but the model {where} was "
            f"trained on {float(period):g} s samples ({len(bad)} run(s) differ); resample the runs with "
            f"roadsurface import --period {float(period):g}"
        )


def choose_evaluation_runs(
    all_runs: Sequence[Run],
    split: str | None,
    record: Mapping[str, Any],
    runs_dir: str | Path,
    allow_train_runs: bool = False,
    console: Console | None = None,
) -> list[Run]:
    """The runs ``evaluate`` scores, never silently the model's own training runs.

    ``split="auto"``: the runs marked ``test``; when there are none, the runs
    the model was neither trained nor validated on (said on the console).
    ``None``: every run; another value: the runs of that split. Runs listed
    in the model's training record (``train_run_ids``, ``val_run_ids``) are
    refused unless ``allow_train_runs`` (then a warning): scoring a model on
    its own training data overstates its accuracy.
    """
    used = {str(i) for i in (*record.get("train_run_ids", ()), *record.get("val_run_ids", ()))}
    if split == "auto":
        chosen = [r for r in all_runs if r.meta.split == "test"]
        if not chosen:
            chosen = [r for r in all_runs if r.run_id not in used]
            if not chosen:
                raise ValueError(
                    f"{runs_dir}: no runs marked 'test', and every run was used to train or validate the "
                    "model; give other runs, or --split all --allow-train-runs to score the training runs"
                )
            if console is not None:
                console.print(f"{runs_dir}: no runs marked 'test'; evaluating the {len(chosen)} of "
                              f"{len(all_runs)} runs the model was not trained on", highlight=False)
    elif split is None:
        chosen = list(all_runs)
    else:
        chosen = [r for r in all_runs if r.meta.split == split]
    if not chosen:
        raise ValueError(f"{runs_dir}: no runs of split {split!r}")
    overlap = [r.run_id for r in chosen if r.run_id in used]
    if overlap:
        text = (f"{len(overlap)} of the {len(chosen)} runs to evaluate were used to train or validate the "
                f"model (first: {overlap[0]})")
        if not allow_train_runs:
            raise ValueError(f"{text}; their accuracy would overstate the model's: leave them out, or pass "
                             "--allow-train-runs to score them anyway")
        warn(f"{text}; they are scored as asked (--allow-train-runs), which overstates accuracy")
    return chosen


def baseline_evaluations(
    all_runs: Sequence[Run], record: Mapping[str, Any], norm: Any, window: int, windows: Any
) -> list[Any]:
    """The speed-only and majority baselines, fitted on the model's own training runs, scored on ``windows``.

    Empty when the run folder does not hold the runs of the model's training
    record (``train_run_ids``): the baselines must see what the model saw.
    """
    by_id = {r.run_id: r for r in all_runs}
    train_ids = [str(i) for i in record.get("train_run_ids", ())]
    if not train_ids or any(i not in by_id for i in train_ids):
        return []
    val_ids = [str(i) for i in record.get("val_run_ids", ()) if str(i) in by_id]
    train = make_windows([by_id[i] for i in train_ids], norm, window)
    val = make_windows([by_id[i] for i in val_ids], norm, window)
    return [evaluate_model(fm.model, fm.name, windows, kind=fm.name.split()[0], train_seconds=fm.train_seconds,
                           storage_bytes=None, latency_sample=1, progress=False,
                           hyperparameters=fm.hyperparameters, calibration=fm.calibration)
            for fm in fit_baselines(train, val, norm)]


def evaluate(
    model_dir: str | Path,
    runs_dir: str | Path,
    out: str | Path,
    *,
    split: str | None = "auto",
    name: str | None = None,
    latency_sample: int | None = None,
    allow_train_runs: bool = False,
    force: bool = False,
    progress: bool = True,
    console: Console | None = None,
    command: str | None = None,
    measurement_plots: bool = True,
    scheduler: str | None = None,
    task_windows: int = TASK_WINDOWS,
) -> dict[str, Any]:
    """Evaluate a saved model on runs; write ``results.json``, ``predictions.npz`` and the report.

    Runs are chosen by :func:`choose_evaluation_runs` (``split="auto"``: the
    ``test`` runs, else those the model never saw) and must have the model's
    sample period (:func:`check_run_periods`). ``out`` is checked before any
    work and written as a whole (a staging folder renamed into place):
    an earlier result folder is replaced only with ``force``, stale figures
    included. ``measurement_plots=False`` leaves the Appendix B plots out of
    the report (about a second per run).

    ``scheduler`` (``local:N`` or a Dask scheduler address): the model's
    predictions are computed on that cluster, one task per ``task_windows``
    windows of whole runs (module docstring); the numbers equal those of a
    run without it, only the timings differ (the batched time is the tasks'
    summed predict time, the single-query times are measured here).
    ``config`` then records the scheduler, tasks and workers.
    """
    with contextlib.ExitStack() as stack:
        client = None
        if scheduler is not None:
            check_output_dir(Path(out), force, RESULTS_FILE, inputs=(runs_dir, model_dir))
            client = stack.enter_context(connect(scheduler))
        return _evaluate(model_dir, runs_dir, out, split=split, name=name, latency_sample=latency_sample,
                         allow_train_runs=allow_train_runs, force=force, progress=progress, console=console,
                         command=command, measurement_plots=measurement_plots, client=client,
                         scheduler=scheduler, task_windows=task_windows)
    raise AssertionError("unreachable")  # pragma: no cover


def _evaluate(
    model_dir: str | Path,
    runs_dir: str | Path,
    out: str | Path,
    *,
    split: str | None,
    name: str | None,
    latency_sample: int | None,
    allow_train_runs: bool,
    force: bool,
    progress: bool,
    console: Console | None,
    command: str | None,
    measurement_plots: bool,
    client: Client | None,
    scheduler: str | None,
    task_windows: int,
) -> dict[str, Any]:
    con = console or Console(stderr=True)
    t_start = time.perf_counter()
    dest = Path(out)
    check_output_dir(dest, force, RESULTS_FILE, inputs=(runs_dir, model_dir))
    model, norm, doc, record = load_saved(model_dir)
    calibration = load_calibration(model_dir)
    all_runs = list(read_runs(runs_dir))
    chosen = choose_evaluation_runs(all_runs, split, record, runs_dir, allow_train_runs, con)
    if calibration is not None:
        seen = sorted(set(calibration.run_ids) & {r.run_id for r in chosen})
        if seen:
            warn(f"{model_dir}: its calibration.json was fitted on {len(seen)} of the runs evaluated (first: "
                 f"{seen[0]}); their calibrated probability scores overstate the calibration")
    check_run_periods(chosen, doc, model_dir)
    window = int(doc.get("window") or record.get("window") or 10)
    windows = make_windows(chosen, norm, window)
    if len(windows) == 0:
        raise ValueError(f"{runs_dir}: the runs are shorter than one {window}-sample window")
    mname = name or record.get("name") or Path(model_dir).name
    storage = model_storage_bytes(model_dir)
    train_s = record.get("train_seconds", (doc.get("training") or {}).get("train_seconds"))
    predictions = None
    cluster: dict[str, Any] | None = None
    if client is not None:
        t0 = time.perf_counter()
        n_tasks = len(shard_runs(chosen, window, task_windows))
        con.print(f"{mname}: scoring {len(windows)} windows of {len(chosen)} runs in {n_tasks} task(s) on "
                  f"{n_workers(client)} worker(s) ({scheduler})", highlight=False)
        predictions = cluster_predictions(
            client, [PredictRequest(model_dir, runs_dir, chosen, windows, str(mname))], task_windows)[0]
        cluster = {"scheduler": scheduler, "tasks": n_tasks, "workers": n_workers(client),
                   "task_windows": task_windows, "seconds": time.perf_counter() - t0}
    ev = evaluate_model(
        model, str(mname), windows, kind=str(doc["kind"]), train_seconds=train_s, storage_bytes=storage,
        latency_sample=latency_sample, progress=progress,
        hyperparameters=record.get("hyperparameters") or dict(doc.get("config") or {}),
        extra=record.get("extra") or {}, model_dir=str(model_dir), calibration=calibration,
        conformal=load_conformal_mu(model_dir), predictions=predictions,
    )
    con.print(f"{mname}: accuracy {np.mean(ev.y_pred == ev.y_true):.4f} on {len(windows)} queries")
    baselines = baseline_evaluations(all_runs, record, norm, window, windows)
    for b in baselines:
        con.print(f"{b.name}: accuracy {np.mean(b.y_pred == b.y_true):.4f}", highlight=False)
    if not baselines:
        con.print("no baselines: the model's training runs are not in this run folder", highlight=False)
    config = {
        "command": command,
        "model_dir": str(model_dir),
        "runs_dir": str(runs_dir),
        "split": split,
        "allow_train_runs": allow_train_runs,
        "normalisation": norm.method,
        "window": window,
        "sample_period_s": doc.get("sample_period_s"),
        "n_test_runs": len(chosen),
        "n_test_windows": len(windows),
        "latency_sample": latency_sample,
        "training_coverage": record.get("training_coverage"),
        "calibrated": calibration is not None,
    }
    if cluster is not None:
        config["cluster"] = cluster
    res = build_results([ev, *baselines], ordered_run_infos(chosen), machine_info(), config,
                        timings={"total": time.perf_counter() - t_start})
    with atomic_dir(dest, force=force, marker=RESULTS_FILE, inputs=(runs_dir, model_dir)) as stage:
        save_predictions(stage / PREDICTIONS_FILE, [ev, *baselines], force=True)
        record_files(res, stage, [PREDICTIONS_FILE])
        write_results(stage / RESULTS_FILE, res, force=True)
        write_report(stage, res, {r.run_id: r for r in chosen} if measurement_plots else None, force=True,
                     progress=progress)
    return res
