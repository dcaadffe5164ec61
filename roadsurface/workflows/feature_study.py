"""``study features``: which channels carry the road, on training and validation runs only.

The thesis's Future Work asks which of the 15 channels matter (Pearson
correlation, eq. 6.1) and what derived features would add. The study:

* **eq. 6.1** - Pearson correlation of each channel's window mean with mu, on
  the training windows, for the 15 channels and the derived signals of
  :mod:`roadsurface.models.features` (wheel slips, Fx/Fz per axle, lateral
  utilisation, excitation, yaw-rate error);
* **mutual information** of the same window means with the surface;
* **permutation importance** of each raw channel for each model: the
  validation accuracy lost when the channel is shuffled across windows
  (the model fitted on the training runs);
* **channel subset** - greedy backward elimination with one model refitted on
  each subset (the dropped channels held at their training mean; the model's
  small ``quick`` settings, e.g. 40 trees, as there is one refit per subset),
  scored on the validation runs: the smallest subset that keeps the accuracy
  within 1 %.

No test run is read.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from .._io import check_output_dir
from ..data.channels import CHANNEL_NAMES
from ..data.run_folders import read_runs
from ..data.windows import WindowSet, protocol_datasets
from ..evaluation.feature_study import (
    JSON_FILE,
    FeatureStudy,
    channel_subset_search,
    mutual_information,
    pearson_channels,
    permutation_importance_windows,
    write_feature_study,
)
from ..models.features import DERIVED_CHANNELS, FeaturePipeline, raw_windows
from .benchmark import NON_TEST_SPLITS
from .fitting import DEFAULT_NORMALISATION
from .zoo import FitOptions, family, fit_family

DEFAULT_STUDY_MODELS: tuple[str, ...] = ("lightgbm", "nw")
MAX_MI_WINDOWS = 20_000
"""Training windows (a seeded subsample) the mutual information is estimated on."""


def _masked(w: WindowSet, keep: Sequence[int]) -> WindowSet:
    """``w`` with the channels not in ``keep`` set to 0 (their training mean under z-scores)."""
    samples = w.samples.copy()
    samples[:, [c for c in range(samples.shape[-1]) if c not in set(keep)]] = 0.0
    return WindowSet(samples, w.starts, w.window, w.surface, w.mu, w.run_ids, w.times)


def feature_study(
    runs_dir: str | Path,
    out: str | Path,
    *,
    models: Sequence[str] = DEFAULT_STUDY_MODELS,
    subset_model: str | None = "logistic",
    max_steps: int | None = None,
    n_repeats: int = 3,
    window: int = 10,
    val_fraction: float = 0.1,
    seed: int = 0,
    quick: bool = False,
    force: bool = False,
    progress: bool = True,
    console: Console | None = None,
) -> dict[str, Any]:
    """Run the feature study of the module docstring on ``runs_dir``; write it to ``out``.

    Returns the ``feature_study.json`` document.
    """
    con = console or Console(stderr=True)
    for name in (*models, *([subset_model] if subset_model else [])):
        family(name)
    dest = Path(out)
    check_output_dir(dest, force, JSON_FILE, inputs=(runs_dir,))
    runs = list(read_runs(runs_dir, splits=NON_TEST_SPLITS))
    if not runs:
        raise ValueError(f"{runs_dir}: holds no train/validation runs")
    data = protocol_datasets(runs, DEFAULT_NORMALISATION, window, val_fraction, seed)  # type: ignore[arg-type]
    if len(data.val) == 0:
        raise ValueError(f"{runs_dir}: no validation runs to score the models on (val_fraction {val_fraction})")
    raw = raw_windows(data.train.X, data.normaliser)
    pipe = FeaturePipeline("derived").fit(raw)
    derived = pipe.derived(raw)
    means = np.concatenate([raw.mean(axis=1), derived.mean(axis=1)], axis=1)
    names = (*CHANNEL_NAMES, *DERIVED_CHANNELS)
    con.print(f"eq. 6.1 and mutual information on {len(data.train)} training windows", highlight=False)
    pearson = pearson_channels(means, data.train.mu, names)
    rng = np.random.default_rng(seed)
    sub = rng.choice(len(means), min(len(means), MAX_MI_WINDOWS), replace=False)
    mi = mutual_information(means[sub], data.train.surface[sub], names, seed)
    options = FitOptions(seed=seed, progress=False, quick=quick)
    subset_options = FitOptions(seed=seed, progress=False, quick=True)  # one refit per subset: the small settings
    permutation = {}
    for name in models:
        con.print(f"fit {name}, permutation importance on {len(data.val)} validation windows", highlight=False)
        fm = fit_family(name, data.train, data.val, data.normaliser, options)
        permutation[name] = permutation_importance_windows(fm.model, data.val.X, data.val.surface,
                                                           n_repeats=n_repeats, seed=seed, names=CHANNEL_NAMES)
    path: list[tuple[tuple[int, ...], float]] = []
    if subset_model:
        n = len(CHANNEL_NAMES)
        steps = max_steps if max_steps is not None else n - 1
        total = sum(n - k for k in range(steps)) + 1
        with Progress(TextColumn("[bold]channel subsets[/]"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), disable=not progress, console=con) as bar:
            task = bar.add_task("", total=total)

            def fit_score(keep: tuple[int, ...]) -> float:
                fm = fit_family(subset_model, _masked(data.train, keep), _masked(data.val, keep),
                                data.normaliser, subset_options)
                bar.advance(task)
                return float(np.mean(np.asarray(fm.model.predict(_masked(data.val, keep).X)) == data.val.surface))

            path = channel_subset_search(fit_score, n, max_steps=steps)
    study = FeatureStudy(
        channels=tuple(names), pearson=pearson, mutual_info=mi, permutation={
            k: v for k, v in permutation.items()},
        subset_path=[(tuple(s), sc) for s, sc in path], subset_model=subset_model,
        meta={"runs_dir": str(runs_dir), "n_train_runs": len(data.train_ids), "n_val_runs": len(data.val_ids),
              "n_train_windows": len(data.train), "n_val_windows": len(data.val), "seed": seed,
              "normalisation": DEFAULT_NORMALISATION, "window": window, "models": list(models),
              "scored_on": "validation runs (no test run is read)"})
    write_feature_study(study, dest, force=force)
    return study.to_dict()
