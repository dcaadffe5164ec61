"""Shared test fixtures: synthetic runs in the project run format."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from roadsurface.data.channels import CHANNEL_NAMES  # noqa: E402
from roadsurface.data.run_metadata import RunMetadata  # noqa: E402
from roadsurface.data.runs import Run  # noqa: E402


def synthetic_run(
    run_id: str = "r1",
    n: int = 50,
    surface: str | None = "dry",
    split: str | None = "trainval",
    seed: int = 0,
    offset: float = 0.0,
    mu_column: np.ndarray | None = None,
) -> Run:
    """A run of ``n`` samples at 10 Hz with smooth random channels."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    data = {"time": t}
    for i, c in enumerate(CHANNEL_NAMES):
        data[c] = offset + np.cumsum(rng.normal(0, 1, n)) + i
    if mu_column is not None:
        data["mu"] = mu_column
    return Run(RunMetadata(run_id, surface=surface, split=split, source="test"), pd.DataFrame(data))


@pytest.fixture
def make_run():
    """Factory of synthetic runs."""
    return synthetic_run


@pytest.fixture(scope="module")
def cluster():
    """A Dask LocalCluster of two worker processes (one thread each), shared by a test module's tests;
    its scheduler address (``tcp://127.0.0.1:PORT``), for ``--scheduler`` and ``_cluster.connect``."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as lc:
        yield lc.scheduler_address
