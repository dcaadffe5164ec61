"""The run cache: simulate a catalog once per (catalog, simulator, seed) and reuse the runs.

Simulated runs are kept under ``CACHE/runs/<key>/`` where ``CACHE`` is
``--cache-dir``, else ``$ROADSURFACE_CACHE_DIR``, else
``$XDG_CACHE_HOME/roadsurface`` (``~/.cache/roadsurface``). ``key`` is the
SHA-256 of the catalog's content (every column of every row, after the seed
offset), :data:`roadsurface.simulator.SIMULATOR_VERSION`, a SHA-256 of the
simulator package's source files and the seed, so a changed catalog,
simulator or seed simulates afresh. A cache folder is used
only when its ``cache.json`` (written last) is present and names the same
key. ``--quick``'s reduced catalog (:func:`quick_catalog`) is defined here too.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from .._io import read_json, write_json
from ..data.catalog import Catalog, Scenario
from ..data.run_folders import RunSet, read_runs, write_runs
from ..evaluation.scoring import PipelineError

CACHE_ENV = "ROADSURFACE_CACHE_DIR"


CACHE_MARKER = "cache.json"


QUICK_TRAINVAL_PER_GROUP = 1
"""``--quick`` keeps this many train/validation runs per (surface, maneuver), spread over its speeds."""


QUICK_TRAINVAL_DURATION_S = 8.0
"""``--quick`` cuts every train/validation run to this many seconds (None: the maneuver's own length)."""


QUICK_TEST_PER_SURFACE = 2
"""``--quick`` keeps the this many shortest test runs of each surface (None: all 12)."""


QUICK_EPOCHS = 2
"""``--quick`` trains the LSTM for this many epochs."""


QUICK_HIDDEN_SIZES: tuple[int, ...] = (32, 16)
"""``--quick`` LSTM layers (the thesis's 130-30-125-115 is too slow for a 3-minute smoke run)."""


def apply_seed(catalog: Catalog, seed: int) -> Catalog:
    """The catalog with ``seed`` added to every row's simulation seed (``seed = 0``: unchanged)."""
    if seed == 0:
        return catalog
    return Catalog([dataclasses.replace(s, seed=s.seed + int(seed)) for s in catalog], catalog.name)


def catalog_sha256(catalog: Catalog) -> str:
    """SHA-256 of the catalog's content: every field of every row, in order."""
    rows = [s.to_dict() for s in catalog]
    text = json.dumps(rows, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def simulator_source_sha256() -> str:
    """SHA-256 over the simulator package's files (code and vehicle data), by relative path.

    Part of the run-cache key beside :data:`SIMULATOR_VERSION`, so that a
    changed simulator never serves runs cached from its earlier code, even if
    its version was not bumped.
    """
    root = Path(__file__).resolve().parent.parent / "simulator"
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".py", ".json", ".tir", ".csv", ".toml")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def run_cache_key(catalog: Catalog, simulator_version: str, seed: int, simulator_source: str = "") -> str:
    """Cache key of the simulated runs of ``catalog`` (first 20 hex digits of a SHA-256).

    Parameters
    ----------
    catalog : Catalog
        Its full content is hashed (:func:`catalog_sha256`).
    simulator_version : str
        :data:`roadsurface.simulator.SIMULATOR_VERSION`.
    seed : int
        The pipeline's seed.
    simulator_source : str
        :func:`simulator_source_sha256` (empty: not part of the key).

    Example
    -------
    >>> cat = Catalog.thesis()
    >>> run_cache_key(cat, "1", 0) == run_cache_key(cat, "1", 0) != run_cache_key(cat, "2", 0)
    True
    """
    doc = {"catalog": catalog_sha256(catalog), "simulator_version": str(simulator_version), "seed": int(seed),
           "simulator_source": simulator_source}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def default_cache_dir() -> Path:
    """``$ROADSURFACE_CACHE_DIR``, else ``$XDG_CACHE_HOME/roadsurface``, else ``~/.cache/roadsurface``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "roadsurface"


def quick_catalog(
    catalog: Catalog,
    per_group: int = QUICK_TRAINVAL_PER_GROUP,
    trainval_duration_s: float | None = QUICK_TRAINVAL_DURATION_S,
    test_per_surface: int | None = QUICK_TEST_PER_SURFACE,
) -> Catalog:
    """The reduced catalog of ``--quick``.

    Train/validation runs: per (surface, maneuver) ``per_group`` runs spread
    evenly over its target speeds (the middle one for 1), each cut to
    ``trainval_duration_s``. Test runs: the ``test_per_surface`` shortest of
    each surface at their full length (their query counts stay the thesis's),
    or all of them for ``None``.
    """
    groups: dict[tuple[str, str], list[Scenario]] = {}
    tests: dict[str, list[Scenario]] = {}
    for s in catalog:
        if s.split == "test":
            tests.setdefault(s.surface, []).append(s)
        else:
            groups.setdefault((s.surface, s.maneuver), []).append(s)
    keep: set[str] = set()
    for rows in tests.values():
        rows = sorted(rows, key=lambda s: (s.queries or 0, s.run_id))
        keep.update(s.run_id for s in (rows if test_per_surface is None else rows[:test_per_surface]))
    for rows in groups.values():
        rows = sorted(rows, key=lambda s: (s.target_speed_kmh or 0.0, s.run_id))
        if len(rows) <= per_group:
            keep.update(s.run_id for s in rows)
            continue
        if per_group == 1:
            idx = np.array([(len(rows) - 1) // 2])
        else:
            idx = np.unique(np.round(np.linspace(0, len(rows) - 1, per_group)).astype(int))
        keep.update(rows[i].run_id for i in idx)
    out = []
    for s in catalog:
        if s.run_id not in keep:
            continue
        if s.split != "test" and trainval_duration_s is not None:
            s = dataclasses.replace(s, duration_s=float(trainval_duration_s), queries=None)
        out.append(s)
    return Catalog(out, f"{catalog.name} (quick)")


@dataclass
class SimulatedRuns:
    """Runs of a catalog, from the simulator or the cache."""

    runs: RunSet
    folder: Path
    key: str
    from_cache: bool
    failures: dict[str, str]
    seconds: float
    simulator_version: str = ""


def _simulator() -> tuple[Callable[..., Any], str]:
    try:
        from ..simulator import SIMULATOR_VERSION, simulate_catalog
    except ImportError as exc:
        raise PipelineError(f"the simulator is not available ({exc})") from None
    return simulate_catalog, str(SIMULATOR_VERSION)


def simulate_cached(
    catalog: Catalog,
    seed: int = 0,
    cache_dir: Path | None = None,
    jobs: int = 1,
    progress: bool = True,
    use_cache: bool = True,
    console: Console | None = None,
) -> SimulatedRuns:
    """Simulate ``catalog`` (seed offset applied by the caller) or reuse its cached runs.

    Raises
    ------
    PipelineError
        When a test run fails to simulate (the comparison with the thesis
        needs all of them) or nothing could be simulated.
    """
    con = console or Console(stderr=True)
    simulate_catalog, version = _simulator()
    source = simulator_source_sha256()
    key = run_cache_key(catalog, version, seed, source)
    root = (cache_dir or default_cache_dir()) / "runs" / key
    marker = root / CACHE_MARKER
    t0 = time.perf_counter()
    if use_cache and marker.exists():
        doc = read_json(marker)
        if doc.get("key") == key:
            con.print(f"[bold]simulate[/]: reusing {doc.get('n_runs')} cached runs in {root}")
            runs = read_runs(root)
            return SimulatedRuns(runs, root, key, True, dict(doc.get("failures") or {}), time.perf_counter() - t0,
                                 version)
    con.print(f"[bold]simulate[/]: {len(catalog)} runs (simulator {version}) -> {root}")
    result = simulate_catalog(catalog, jobs=jobs, progress=progress)
    failures = {str(k): str(v) for k, v in dict(result.failures).items()}
    simulated = list(result.runs)
    test_ids = {s.run_id for s in catalog if s.split == "test"}
    failed_tests = sorted(set(failures) & test_ids)
    if failed_tests:
        raise PipelineError(
            "test run(s) failed to simulate: "
            + "; ".join(f"{rid}: {failures[rid]}" for rid in failed_tests)
        )
    if not simulated:
        raise PipelineError("no run could be simulated")
    if root.exists():  # an older or interrupted simulation under this key: start the folder afresh
        shutil.rmtree(root)
    write_runs(simulated, root)
    write_json(
        marker,
        {
            "key": key,
            "catalog": catalog.name,
            "catalog_sha256": catalog_sha256(catalog),
            "simulator_version": version,
            "simulator_source_sha256": source,
            "seed": int(seed),
            "n_runs": len(simulated),
            "failures": failures,
        },
        force=True,
    )
    return SimulatedRuns(read_runs(root), root, key, False, failures, time.perf_counter() - t0, version)
