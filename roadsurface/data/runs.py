"""The run format: one fixed-rate time series per Parquet file, plus a folder manifest.

A *run* is what one simulation or one test drive produced:

* a table with a ``time`` column (seconds, strictly increasing, fixed period),
  the 15 channels of Table 5.1 in thesis units (see :mod:`.channels`), and
  optional extra channels such as ground truth ``mu`` and ``surface``
  (integer label, Table 5.2 order), ``throttle``, ``brake``, ``x``, ``y``;
* :class:`RunMetadata`: run id, source, maneuver, target speed, surface or mu,
  vehicle, sample period, software version.

On disk a run is ``<run_id>.parquet``; the metadata is JSON in the Parquet
schema metadata under the key ``roadsurface``. A folder of runs has a
``manifest.json`` listing every run with its metadata, so a folder is read as
a :class:`RunSet` without opening every file. Every write is atomic and an
existing file is never replaced without ``force``.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .. import __version__
from .._io import OutputExistsError, atomic_path, read_json, write_json
from .channels import CHANNEL_NAMES, to_si
from .surfaces import MuToSurface, Surface

METADATA_KEY = b"roadsurface"
MANIFEST_NAME = "manifest.json"
FORMAT_VERSION = 1
_RUN_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class RunFormatError(ValueError):
    """A run file or folder does not follow the run format."""


@dataclass
class RunMetadata:
    """Everything known about a run besides its samples.

    Parameters
    ----------
    run_id : str
        Unique name; letters, digits and ``_.+-``; also the file name.
    sample_period_s : float
        Fixed sample period of the ``time`` column.
    source : str
        ``"simulator"``, ``"carsim"``, ``"log"`` or another producer's name.
    maneuver : str, optional
        One of :data:`roadsurface.data.catalog.MANEUVERS`, when known.
    target_speed_kmh : float, optional
        Target speed of the maneuver.
    surface : str, optional
        ``"ice"``, ``"wet"`` or ``"dry"`` when the whole run is on one surface.
    mu : float, optional
        Road friction when constant over the run.
    vehicle : str, optional
        Vehicle name.
    split : str, optional
        ``"train"``, ``"val"``, ``"trainval"`` or ``"test"`` when assigned by a catalog.
    seed : int, optional
        Random seed of a simulated run.
    software_version : str
        Version of roadsurface that wrote the run.
    extra : dict
        Anything else (JSON-serialisable).
    """

    run_id: str
    sample_period_s: float = 0.1
    source: str = "unknown"
    maneuver: str | None = None
    target_speed_kmh: float | None = None
    surface: str | None = None
    mu: float | None = None
    vehicle: str | None = None
    split: str | None = None
    seed: int | None = None
    software_version: str = __version__
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not _RUN_ID_RE.match(self.run_id):
            raise RunFormatError(
                f"run id {self.run_id!r} must start with a letter or digit and hold only "
                "letters, digits and _.+-"
            )
        if not (self.sample_period_s > 0 and math.isfinite(self.sample_period_s)):
            raise RunFormatError(f"run {self.run_id}: sample period must be > 0, got {self.sample_period_s}")
        if self.surface is not None:
            self.surface = Surface.parse(self.surface).label
        if self.mu is not None and not (0.0 < float(self.mu) <= 2.0):
            raise RunFormatError(f"run {self.run_id}: mu must lie in (0, 2], got {self.mu}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunMetadata:
        """Inverse of :meth:`to_dict`; unknown keys go to ``extra``."""
        known = {f for f in cls.__dataclass_fields__}
        kwargs = {k: v for k, v in d.items() if k in known}
        extra = dict(kwargs.pop("extra", {}) or {})
        extra.update({k: v for k, v in d.items() if k not in known})
        return cls(**kwargs, extra=extra)


@dataclass
class Run:
    """One run: samples and metadata.

    Parameters
    ----------
    meta : RunMetadata
        The run's metadata.
    data : pandas.DataFrame
        ``time`` (s), the 15 channels in thesis units, optional extra columns.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from roadsurface.data.channels import CHANNEL_NAMES
    >>> df = pd.DataFrame({"time": np.arange(20) * 0.1, **{c: np.zeros(20) for c in CHANNEL_NAMES}})
    >>> run = Run(RunMetadata("demo", surface="dry"), df)
    >>> run.n_samples, round(run.duration_s, 1)
    (20, 1.9)
    """

    meta: RunMetadata
    data: pd.DataFrame

    def __post_init__(self) -> None:
        missing = [c for c in ("time", *CHANNEL_NAMES) if c not in self.data.columns]
        if missing:
            raise RunFormatError(f"run {self.meta.run_id}: missing columns {', '.join(missing)}")

    @property
    def run_id(self) -> str:
        """The run id."""
        return self.meta.run_id

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return len(self.data)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample."""
        t = self.data["time"].to_numpy()
        return float(t[-1] - t[0]) if len(t) else 0.0

    @property
    def time(self) -> npt.NDArray[np.float64]:
        """Sample times (s)."""
        return self.data["time"].to_numpy(dtype=np.float64)

    @property
    def extra_columns(self) -> list[str]:
        """Columns other than ``time`` and the 15 channels."""
        base = {"time", *CHANNEL_NAMES}
        return [c for c in self.data.columns if c not in base]

    def channels(self) -> npt.NDArray[np.float64]:
        """The 15 channels in thesis units, shape ``(n_samples, 15)``."""
        return self.data.loc[:, list(CHANNEL_NAMES)].to_numpy(dtype=np.float64)

    def channels_si(self) -> npt.NDArray[np.float64]:
        """The 15 channels in SI units, shape ``(n_samples, 15)``."""
        return to_si(self.channels())

    def mu_per_sample(self) -> npt.NDArray[np.float64]:
        """Ground-truth friction at each sample.

        From the ``mu`` column if present, else the metadata's ``mu``, else
        the nominal mu of the metadata's surface; NaN when none is known.
        """
        if "mu" in self.data.columns:
            return self.data["mu"].to_numpy(dtype=np.float64)
        if self.meta.mu is not None:
            return np.full(self.n_samples, float(self.meta.mu))
        if self.meta.surface is not None:
            return np.full(self.n_samples, Surface.parse(self.meta.surface).nominal_mu)
        return np.full(self.n_samples, np.nan)

    def surface_per_sample(self, lookup: MuToSurface | None = None) -> npt.NDArray[np.int64]:
        """Ground-truth surface label at each sample (Table 5.2 order).

        From the ``surface`` column if present, else the metadata's surface,
        else Table 5.8's lookup applied to :meth:`mu_per_sample`. Raises
        :class:`RunFormatError` naming the run when nothing is known.
        """
        if "surface" in self.data.columns:
            return self.data["surface"].to_numpy(dtype=np.int64)
        if self.meta.surface is not None:
            return np.full(self.n_samples, int(Surface.parse(self.meta.surface)), dtype=np.int64)
        mu = self.mu_per_sample()
        if np.isnan(mu).any():
            raise RunFormatError(f"run {self.run_id}: neither surface nor mu is known")
        return (lookup or MuToSurface())(mu)

    def with_meta(self, **changes: Any) -> Run:
        """A copy with metadata fields changed."""
        d = self.meta.to_dict()
        d.update(changes)
        return Run(RunMetadata.from_dict(d), self.data)


# ----------------------------------------------------------------------------- files


def run_path(folder: str | Path, run_id: str) -> Path:
    """Path of run ``run_id`` inside ``folder``."""
    return Path(folder) / f"{run_id}.parquet"


def write_run(run: Run, path: str | Path, force: bool = False) -> Path:
    """Write one run to a Parquet file atomically.

    Parameters
    ----------
    run : Run
        The run.
    path : path
        Destination ``.parquet`` file.
    force : bool
        Replace an existing file.

    Returns
    -------
    Path
        The written file.
    """
    table = pa.Table.from_pandas(run.data.reset_index(drop=True), preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[METADATA_KEY] = json.dumps({"format_version": FORMAT_VERSION, **run.meta.to_dict()}).encode()
    table = table.replace_schema_metadata(meta)
    with atomic_path(path, force=force) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return Path(path)


def read_run_metadata(path: str | Path) -> RunMetadata:
    """Read only the metadata of a run file."""
    p = Path(path)
    try:
        schema = pq.read_schema(p)
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such run file") from None
    except (pa.ArrowInvalid, OSError) as exc:
        raise RunFormatError(f"{p}: not a Parquet run file ({exc})") from None
    raw = (schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise RunFormatError(f"{p}: Parquet file has no roadsurface metadata")
    d = json.loads(raw)
    d.pop("format_version", None)
    return RunMetadata.from_dict(d)


def read_run(path: str | Path) -> Run:
    """Read a run file written by :func:`write_run`."""
    p = Path(path)
    meta = read_run_metadata(p)
    df = pq.read_table(p).to_pandas()
    try:
        return Run(meta, df)
    except RunFormatError as exc:
        raise RunFormatError(f"{p}: {exc}") from None


def _manifest_entry(run: Run) -> dict[str, Any]:
    return {
        "file": f"{run.run_id}.parquet",
        "n_samples": run.n_samples,
        "duration_s": run.duration_s,
        **run.meta.to_dict(),
    }


def read_manifest(folder: str | Path) -> list[dict[str, Any]]:
    """Entries of a folder's manifest (empty if there is none)."""
    path = Path(folder) / MANIFEST_NAME
    if not path.exists():
        return []
    doc = read_json(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("runs"), list):
        raise RunFormatError(f"{path}: manifest must be an object with a 'runs' list")
    return list(doc["runs"])


def _write_manifest(folder: Path, entries: list[dict[str, Any]]) -> None:
    entries = sorted(entries, key=lambda e: e["run_id"])
    write_json(
        folder / MANIFEST_NAME,
        {"format_version": FORMAT_VERSION, "software_version": __version__, "runs": entries},
        force=True,
    )


def write_runs(runs: Iterable[Run], folder: str | Path, force: bool = False) -> list[Path]:
    """Write runs into ``folder`` and add them to its manifest.

    All destinations are checked before anything is written, so a refused
    overwrite writes nothing. Each file is written atomically; the manifest
    is rewritten atomically after the runs.
    """
    out = Path(folder)
    runs = list(runs)
    ids = [r.run_id for r in runs]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise RunFormatError(f"duplicate run ids: {', '.join(dup)}")
    if not force:
        clash = [run_path(out, i) for i in ids if run_path(out, i).exists()]
        if clash:
            raise OutputExistsError(
                f"{len(clash)} run file(s) exist in {out} (first: {clash[0].name}); "
                "pass --force (force=True) to overwrite"
            )
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_run(r, run_path(out, r.run_id), force=force) for r in runs]
    entries = {e["run_id"]: e for e in read_manifest(out)}
    entries.update({r.run_id: _manifest_entry(r) for r in runs})
    _write_manifest(out, list(entries.values()))
    return paths


class RunSet(Sequence[Run]):
    """An ordered collection of runs, usually a folder read with :func:`read_runs`."""

    def __init__(self, runs: Iterable[Run], root: Path | None = None) -> None:
        self._runs = list(runs)
        self.root = root
        ids = [r.run_id for r in self._runs]
        if len(set(ids)) != len(ids):
            raise RunFormatError("a run set cannot hold two runs with the same id")
        self._by_id = {r.run_id: r for r in self._runs}

    def __len__(self) -> int:
        return len(self._runs)

    def __getitem__(self, i: int) -> Run:  # type: ignore[override]
        return self._runs[i]

    def __iter__(self) -> Iterator[Run]:
        return iter(self._runs)

    @property
    def run_ids(self) -> list[str]:
        """Run ids in order."""
        return [r.run_id for r in self._runs]

    def get(self, run_id: str) -> Run:
        """The run called ``run_id``."""
        try:
            return self._by_id[run_id]
        except KeyError:
            raise KeyError(f"no run {run_id!r} in this run set") from None

    def filter(self, split: str | None = None, ids: Iterable[str] | None = None) -> RunSet:
        """Runs of a split (``"train"`` also matches ``"trainval"``) and/or with given ids."""
        keep = self._runs
        if split is not None:
            keep = [r for r in keep if r.meta.split == split or (split == "trainval" and r.meta.split in ("train", "val"))]
        if ids is not None:
            wanted = set(ids)
            keep = [r for r in keep if r.run_id in wanted]
        return RunSet(keep, self.root)

    @property
    def n_samples(self) -> int:
        """Total samples over all runs."""
        return sum(r.n_samples for r in self._runs)


def read_runs(folder: str | Path) -> RunSet:
    """Read every run of a folder (by its manifest, else every ``*.parquet``).

    A single ``.parquet`` file is read as a one-run set.
    """
    root = Path(folder)
    if root.is_file():
        return RunSet([read_run(root)], root.parent)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such run folder or file")
    entries = read_manifest(root)
    if entries:
        files = []
        for e in entries:
            f = root / e["file"]
            if not f.exists():
                raise RunFormatError(f"{root / MANIFEST_NAME}: lists {e['file']}, which is missing")
            files.append(f)
    else:
        files = sorted(root.glob("*.parquet"))
    if not files:
        raise RunFormatError(f"{root}: holds no runs (no manifest.json and no *.parquet)")
    return RunSet([read_run(f) for f in files], root)
