"""Fixtures of the evaluation tests: synthetic runs, catalogs and predictions (fixture ``synth``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from roadsurface.data.catalog import Catalog, Scenario
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.run_metadata import RunMetadata
from roadsurface.data.runs import Run
from roadsurface.data.surfaces import Surface

SURFACE_LEVEL = {"ice": -3.0, "wet": 0.0, "dry": 3.0}


def scenario_run(s: Scenario, n: int | None = None, noise: float = 0.3) -> Run:
    """A run for catalog row ``s``: ``N = duration / 0.1 + 1`` samples (or ``n``).

    Every channel is a slow sine plus a level that depends on the surface, so
    that the surface is learnable from a window; noise is seeded by the row.
    """
    if n is None:
        duration = s.duration_s if s.duration_s is not None else 3.0
        n = int(round(duration / 0.1)) + 1
    rng = np.random.default_rng(s.seed)
    t = np.arange(n) * 0.1
    level = SURFACE_LEVEL[s.surface]
    data: dict[str, np.ndarray] = {"time": t}
    for i, c in enumerate(CHANNEL_NAMES):
        data[c] = level + np.sin(0.3 * t + i) + rng.normal(0.0, noise, n)
    data["mu"] = np.full(n, s.mu)
    data["surface"] = np.full(n, int(Surface.parse(s.surface)), dtype=np.int64)
    meta = RunMetadata(
        s.run_id, source="test", maneuver=s.maneuver, target_speed_kmh=s.target_speed_kmh,
        surface=s.surface, mu=s.mu, split=s.split, seed=s.seed,
    )
    return Run(meta, pd.DataFrame(data))


def tiny_catalog(test_queries: int = 21) -> Catalog:
    """9 train/validation runs (3 per surface) and 3 test runs that are thesis test runs."""
    rows = []
    for surf in ("ice", "wet", "dry"):
        for k, speed in enumerate((40, 60, 80)):
            rows.append({"split": "trainval", "surface": surf, "maneuver": "double_lane_change",
                         "target_speed_kmh": speed, "duration_s": 3.0, "seed": 10 * k + len(rows)})
    rows += [
        {"split": "test", "surface": "ice", "maneuver": "brake_in_turn", "target_speed_kmh": 80, "queries": test_queries},
        {"split": "test", "surface": "wet", "maneuver": "side_drift", "target_speed_kmh": 115, "queries": test_queries},
        {"split": "test", "surface": "dry", "maneuver": "increasing_speed", "queries": test_queries},
    ]
    return Catalog.from_records(rows, "tiny")


def thesis_test_infos():
    """RunInfo of the 12 thesis test runs, Table 5.5 order."""
    from roadsurface.evaluation.results import RunInfo

    return [RunInfo(s.run_id, s.surface, s.maneuver, s.target_speed_kmh) for s in Catalog.thesis().filter(split="test")]


def synthetic_evaluations(accuracies: dict[str, float], seed: int = 0):
    """ModelEvaluations on the thesis's 2575 test queries with roughly the given accuracies."""
    from roadsurface.evaluation.results import ModelEvaluation

    rng = np.random.default_rng(seed)
    tests = list(Catalog.thesis().filter(split="test"))
    ids = np.concatenate([np.full(s.queries, s.run_id) for s in tests])
    y = np.concatenate([np.full(s.queries, int(Surface.parse(s.surface))) for s in tests])
    out = []
    for name, acc in accuracies.items():
        wrong = rng.random(y.size) > acc
        pred = np.where(wrong, (y + rng.integers(1, 3, y.size)) % 3, y)
        qs = rng.uniform(1e-4, 2e-4, y.size)
        qs[::2] = np.nan  # half of the queries timed
        proba = np.eye(3)[pred]
        kind = "lstm_classifier" if name.startswith("lstm") else "nadaraya_watson_classifier"
        hp = {"preset": "fast"} if name.startswith("lstm") else {"bandwidth": 0.505, "n_neighbors": 10}
        out.append(ModelEvaluation(name, kind, y, pred, ids, qs, 0.01, train_seconds=12.5,
                                   storage_bytes=123_456, proba=proba, hyperparameters=hp))
    return out


@pytest.fixture
def synth() -> SimpleNamespace:
    """The helpers of this module, for tests (importlib import mode cannot import conftest)."""
    return SimpleNamespace(
        scenario_run=scenario_run, tiny_catalog=tiny_catalog, thesis_test_infos=thesis_test_infos,
        synthetic_evaluations=synthetic_evaluations,
    )


@pytest.fixture
def tiny_runs() -> list[Run]:
    """Runs of :func:`tiny_catalog`."""
    return [scenario_run(s) for s in tiny_catalog()]
