"""``calibrate``: refit a saved model's probability calibration on runs it was not trained on.

``train`` and ``reproduce`` calibrate every model on its validation runs
(:func:`.fitting.calibrate_fitted`). ``calibrate`` fits the temperature again
on runs the user names - by default the model's own validation runs (the
``val_run_ids`` of its ``training_run.json``) found in ``--runs``, or the
runs of one ``--split`` - and replaces ``calibration.json`` in the model
folder atomically (:func:`roadsurface.models.persistence.replace_model_files`:
a staging copy, ``model.json`` re-checksummed, one rename; an interrupted
write leaves the old folder). The training record's ``calibration`` entry is
updated with it. Runs the model was trained on are refused: a model is most
confident on its own training data, so a temperature fitted there would
not correct what it does on new runs (docs/calibration.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from rich.console import Console

from .._io import read_json, write_json
from .._warn import warn
from ..data.run_folders import read_runs
from ..data.runs import Run
from ..data.surfaces import N_SURFACES
from ..data.windows import make_windows
from ..evaluation.results import to_jsonable
from ..models.calibration import (
    Calibration,
    class_prior,
    fit_calibration,
    load_calibration,
    save_calibration,
    surface_proba,
)
from ..models.persistence import replace_model_files
from .evaluate import check_run_periods
from .fitting import TRAINING_RECORD, calibration_record, calibration_scores, load_saved


def choose_calibration_runs(
    all_runs: Sequence[Run],
    split: str | None,
    record: Mapping[str, Any],
    runs_dir: str | Path,
    model_dir: str | Path,
    console: Console | None = None,
) -> list[Run]:
    """The runs ``calibrate`` fits on; never the model's training runs.

    ``split=None``: the model's validation runs (``val_run_ids`` of its
    training record) that ``runs_dir`` holds; ``"all"``: every run; another
    value: the runs of that split. Runs listed in ``train_run_ids`` are
    refused (as ``evaluate`` refuses them), naming the first; test runs are
    accepted with a warning (an evaluation on them afterwards would be
    scored on the data it was calibrated on).
    """
    train_ids = {str(i) for i in record.get("train_run_ids", ())}
    if split is None:
        val_ids = [str(i) for i in record.get("val_run_ids", ())]
        if not val_ids:
            raise ValueError(
                f"{model_dir}: its training record lists no validation runs; choose runs with --split "
                "(e.g. --split val)"
            )
        wanted = set(val_ids)
        chosen = [r for r in all_runs if r.run_id in wanted]
        if not chosen:
            raise ValueError(
                f"{runs_dir}: holds none of the model's {len(val_ids)} validation runs (first: {val_ids[0]}); "
                "give the run folder the model was trained from, or choose runs with --split"
            )
        if console is not None and len(chosen) < len(wanted):
            console.print(f"{runs_dir}: found {len(chosen)} of the model's {len(wanted)} validation runs",
                          highlight=False)
    elif split == "all":
        chosen = list(all_runs)
    else:
        chosen = [r for r in all_runs if r.meta.split == split]
    if not chosen:
        raise ValueError(f"{runs_dir}: no runs of split {split!r}")
    overlap = [r.run_id for r in chosen if r.run_id in train_ids]
    if overlap:
        raise ValueError(
            f"{len(overlap)} of the {len(chosen)} runs to calibrate on were used to train the model (first: "
            f"{overlap[0]}); a model is over-confident on its own training runs, so a temperature fitted there "
            "would not correct it: choose other runs (by default the model's validation runs)"
        )
    tests = [r.run_id for r in chosen if r.meta.split == "test"]
    if tests:
        warn(f"calibrating on {len(tests)} test run(s) (first: {tests[0]}): an evaluation on them afterwards "
             "measures calibration on the data it was fitted on")
    return chosen


def _training_prior(
    old: Calibration | None, record: Mapping[str, Any], all_runs: Sequence[Run], norm: Any, window: int,
    model_dir: str | Path,
) -> tuple[float, ...]:
    """Class prior of the training windows: from the old calibration, the record, or the training runs."""
    if old is not None:
        return old.class_prior
    rec_prior = (record.get("calibration") or {}).get("class_prior")
    if isinstance(rec_prior, list) and len(rec_prior) == N_SURFACES:
        return tuple(float(v) for v in rec_prior)
    train_ids = {str(i) for i in record.get("train_run_ids", ())}
    train_runs = [r for r in all_runs if r.run_id in train_ids]
    if train_runs:
        return class_prior(make_windows(train_runs, norm, window).surface)
    warn(f"{model_dir}: the class prior of the training windows is unknown (no earlier calibration, and the "
         "training runs are not in --runs); a uniform prior is recorded")
    return (1 / N_SURFACES,) * N_SURFACES


def calibrate(
    model_dir: str | Path,
    runs_dir: str | Path,
    *,
    split: str | None = None,
    console: Console | None = None,
) -> dict[str, Any]:
    """Fit the temperature of the model in ``model_dir`` on runs of ``runs_dir``; replace its calibration.json.

    Parameters
    ----------
    model_dir : path
        A saved model folder (from ``train`` or ``reproduce``).
    runs_dir : path
        A run folder (or one ``.parquet``).
    split : str, optional
        ``None``: the model's validation runs; ``"all"``: every run; else the runs of that split
        (:func:`choose_calibration_runs`).
    console : rich Console, optional
        Where notes go.

    Returns
    -------
    dict
        ``{"model_dir", "runs_dir", "split", "run_ids", "n_windows", "temperature",
        "previous_temperature", "nll_before", "nll_after", "ece_before", "ece_after",
        "brier_before", "brier_after", "previous": {"nll", "ece", "brier"} | None}``: before is
        the model's own probabilities, after the new calibration, previous the replaced
        calibration.json on the same windows.

    Examples
    --------
    >>> calibrate("models/lstm", "runs/")  # doctest: +SKIP
    """
    con = console or Console(stderr=True)
    model, norm, doc, record = load_saved(model_dir)
    old = load_calibration(model_dir)
    all_runs = list(read_runs(runs_dir))
    chosen = choose_calibration_runs(all_runs, split, record, runs_dir, model_dir, con)
    check_run_periods(chosen, doc, model_dir)
    window = int(doc.get("window") or record.get("window") or 10)
    windows = make_windows(chosen, norm, window)
    if len(windows) == 0:
        raise ValueError(f"{runs_dir}: the runs are shorter than one {window}-sample window")
    proba = surface_proba(model, windows.X)
    if proba is None:
        raise ValueError(f"{model_dir}: a {doc.get('kind')} model gives no surface probabilities to calibrate")
    y = windows.surface
    prior = _training_prior(old, record, all_runs, norm, window, model_dir)
    source = f"roadsurface calibrate --runs {runs_dir}" + (f" --split {split}" if split else "")
    new = replace(fit_calibration(proba, y, prior), run_ids=tuple(dict.fromkeys(str(r) for r in windows.run_ids)),
                  source=source)
    if new.method == "none":
        raise ValueError(f"{model_dir}: the model has no estimate for any of the {len(windows)} windows")
    entry = {**calibration_record(new, proba, y), "runs_dir": str(runs_dir), "split": split}
    if old is not None:
        entry["replaced"] = {"temperature": old.temperature, "source": old.source, "n_windows": old.n_windows}

    def write(tmp: Path) -> None:
        save_calibration(tmp, new)
        rec_path = tmp / TRAINING_RECORD
        if rec_path.exists():
            rec = dict(read_json(rec_path))
            rec["calibration"] = to_jsonable(entry)
            write_json(rec_path, rec, force=True)

    replace_model_files(model_dir, write, inputs=(runs_dir,))
    prev = None
    if old is not None:
        s = calibration_scores(proba, y, old)
        prev = {"nll": s["nll_after"], "ece": s["ece_after"], "brier": s["brier_after"]}
    return to_jsonable({
        "model_dir": str(model_dir),
        "runs_dir": str(runs_dir),
        "split": split,
        "run_ids": list(new.run_ids),
        "n_windows": new.n_windows,
        "temperature": new.temperature,
        "previous_temperature": None if old is None else old.temperature,
        **calibration_scores(proba, y, new),
        "previous": prev,
    })  # type: ignore[no-any-return]
