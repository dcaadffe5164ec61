"""The run format: a :class:`Run` and its single Parquet file.

A *run* is what one simulation or one test drive produced:

* a table with a ``time`` column (seconds, strictly increasing, fixed period),
  the 15 channels of Table 5.1 in thesis units (see :mod:`.channels`), and
  optional extra channels such as ground truth ``mu`` and ``surface``
  (integer label, Table 5.2 order), ``throttle``, ``brake``, ``x``, ``y``;
* :class:`~roadsurface.data.run_metadata.RunMetadata`: run id, source,
  maneuver, target speed, surface or mu, vehicle, sample period, software
  version.

On disk a run is ``<run_id>.parquet``; the metadata is JSON in the Parquet
schema metadata under the key ``roadsurface``. Every write is atomic and an
existing file is never replaced without ``force``. Folders of runs and their
``manifest.json`` are :mod:`~roadsurface.data.run_folders` and
:mod:`~roadsurface.data.manifest`; :func:`read_run` checks a file against the
checksum that the manifest beside it records.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .._io import FsPath, atomic_path, write_bytes_url
from .channels import CHANNEL_NAMES, to_si
from .manifest import MANIFEST_NAME, _listed_sha256
from .run_metadata import FORMAT_VERSION, RunFormatError, RunMetadata, _flat
from .surfaces import MuToSurface, Surface

METADATA_KEY = b"roadsurface"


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
        cols = self.data.columns
        if cols.has_duplicates:
            dup = sorted({str(c) for c in cols[cols.duplicated()]})
            raise RunFormatError(f"run {self.meta.run_id}: duplicated columns {', '.join(dup)}")
        missing = [c for c in ("time", *CHANNEL_NAMES) if c not in cols]
        if missing:
            raise RunFormatError(f"run {self.meta.run_id}: missing columns {', '.join(missing)}")
        for c in ("time", *CHANNEL_NAMES):
            if not pd.api.types.is_numeric_dtype(self.data[c].dtype):
                raise RunFormatError(f"run {self.meta.run_id}: column {c!r} must be numeric, got dtype {self.data[c].dtype}")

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
            col = self.data["surface"]
            try:
                v = col.to_numpy(dtype=np.float64, na_value=np.nan)
            except (TypeError, ValueError):
                raise RunFormatError(f"run {self.run_id}: column 'surface' must hold labels 0, 1 or 2, "
                                     f"got dtype {col.dtype}") from None
            bad = np.flatnonzero(~np.isin(v, np.arange(3)))
            if bad.size:
                i = int(bad[0])
                raise RunFormatError(
                    f"run {self.run_id}: column 'surface' is {v[i]:g} at time {self.time[i]:g} s "
                    f"(sample {i + 1}); labels must be 0, 1 or 2 (ice, wet, dry)"
                )
            return v.astype(np.int64)
        if self.meta.surface is not None:
            return np.full(self.n_samples, int(Surface.parse(self.meta.surface)), dtype=np.int64)
        mu = self.mu_per_sample()
        unknown = np.flatnonzero(~np.isfinite(mu))
        if unknown.size == mu.size and mu.size:
            raise RunFormatError(f"run {self.run_id}: neither surface nor mu is known")
        if unknown.size:
            i = int(unknown[0])
            raise RunFormatError(f"run {self.run_id}: column 'mu' is {mu[i]:g} at time {self.time[i]:g} s "
                                 f"(sample {i + 1}) and the run has no surface")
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


def _run_bytes(run: Run) -> bytes:
    """The Parquet file of ``run``, in memory."""
    table = pa.Table.from_pandas(run.data.reset_index(drop=True), preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[METADATA_KEY] = json.dumps({"format_version": FORMAT_VERSION, **run.meta.to_dict()}).encode()
    table = table.replace_schema_metadata(meta)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return bytes(sink.getvalue().to_pybytes())


def _write_run(run: Run, path: str | Path, force: bool) -> tuple[Path, str]:
    """Write ``run`` atomically; return the path and the SHA-256 of the bytes written."""
    data = _run_bytes(run)
    with atomic_path(path, force=force) as tmp:
        tmp.write_bytes(data)
    return Path(path), hashlib.sha256(data).hexdigest()


def _write_run_url(run: Run, dest: FsPath) -> str:
    """Write ``run`` to ``dest`` on an fsspec URL atomically, replacing it; the SHA-256 of the bytes.

    The bytes are those of :func:`_write_run` (the same file on a path or a URL).
    """
    data = _run_bytes(run)
    write_bytes_url(dest, data)
    return hashlib.sha256(data).hexdigest()


def write_run(run: Run, path: str | Path, force: bool = False) -> Path:
    """Write one run to a Parquet file atomically.

    To add or replace a run of a folder, use
    :func:`~roadsurface.data.run_folders.write_runs`, which also updates the
    folder's manifest (a file replaced behind the manifest's back no longer
    matches its checksum and is refused on reading).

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
    return _write_run(run, path, force)[0]


def _metadata_from_schema(schema: pa.Schema, p: Path | FsPath) -> RunMetadata:
    raw = (schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise RunFormatError(f"{p}: Parquet file has no roadsurface metadata")
    try:
        d = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise RunFormatError(f"{p}: run metadata is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, over-long numbers, deep nesting
        raise RunFormatError(f"{p}: run metadata is not valid JSON ({_flat(exc)})") from None
    return RunMetadata.from_dict(d, where=str(p))


def read_run_metadata(path: str | Path) -> RunMetadata:
    """Read only the metadata of a run file (errors name the file, the key and the value)."""
    p = Path(path)
    try:
        schema = pq.read_schema(p)
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such run file") from None
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RunFormatError(f"{p}: not a Parquet run file ({_flat(exc)})") from None
    return _metadata_from_schema(schema, p)


def _read_bytes(p: Path | FsPath) -> bytes:
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such run file") from None
    except IsADirectoryError:
        raise RunFormatError(f"{p}: is a folder, not a run file") from None


def _check_sha256(data: bytes, p: Path | FsPath, expected: str) -> str:
    actual = hashlib.sha256(data).hexdigest()
    if actual != expected.lower():
        raise RunFormatError(
            f"{p}: changed since the manifest was written: checksum sha256 {actual[:16]}... differs from "
            f"{expected[:16]}... in {p.parent / MANIFEST_NAME}; restore the file, or write the run again "
            "(import/simulate with --force, or write_runs(..., force=True))"
        )
    return actual


def _parse_run(data: bytes, p: Path | FsPath) -> Run:
    """A run from the bytes of its Parquet file ``p`` (errors name ``p``)."""
    try:
        pf = pq.ParquetFile(pa.BufferReader(data))
        schema = pf.schema_arrow
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RunFormatError(f"{p}: not a Parquet run file ({_flat(exc)})") from None
    meta = _metadata_from_schema(schema, p)
    try:
        df = pf.read().to_pandas()
    except (pa.ArrowException, OSError, ValueError, TypeError) as exc:
        raise RunFormatError(f"{p}: cannot read the samples ({_flat(exc)})") from None
    try:
        return Run(meta, df)
    except RunFormatError as exc:
        raise RunFormatError(f"{p}: {exc}") from None


def _read_run_file(p: Path | FsPath, sha256: str | None) -> Run:
    """Read ``p`` once; check its bytes against ``sha256`` when given."""
    data = _read_bytes(p)
    if sha256 is not None:
        _check_sha256(data, p, sha256)
    return _parse_run(data, p)


def read_run(path: str | Path) -> Run:
    """Read a run file written by :func:`write_run`.

    When the file lies in a folder whose manifest records its ``sha256``, its
    bytes are checked against it (:class:`RunFormatError` "changed since the
    manifest was written" on a mismatch).
    """
    p = Path(path)
    return _read_run_file(p, _listed_sha256(p))
