"""Folders of runs: :class:`RunSet`, :func:`read_runs`, :func:`write_runs`, and keeping the manifest right.

A folder of runs has a ``manifest.json`` (:mod:`~roadsurface.data.manifest`)
listing every run with its metadata and the SHA-256 of its file, so a folder
is read as a :class:`RunSet` without guessing which files belong to it:
:func:`read_runs` reads exactly the runs the manifest lists and ignores, with a
warning, run files it does not list (:func:`add_to_manifest` lists them).
Every write is atomic and a run the manifest lists is never replaced without
``force`` (:func:`check_runs_writable`).

Crash safety of :func:`write_runs`
----------------------------------
The manifest exists before any run file is written, and lists only runs whose
files are complete; a run is added to it only after its file is in place. So a
crash or Ctrl-C half-way leaves, at worst, run files that the manifest does
not list: they are ignored on reading (with a warning) and a rerun replaces
them without ``force``. A run the manifest lists is replaced only with ``force``.

Phased writes (many tasks, many machines)
-----------------------------------------
:func:`write_runs` is three phases that may run in different processes:

1. :func:`begin_runs_write` (the client): every check of :func:`write_runs`,
   then the manifest without the runs about to be replaced; from then on a
   run file the manifest does not list is a leftover. It returns a
   :class:`RunsWrite` handle.
2. :func:`write_run_files` (any number of tasks, e.g. Dask tasks on other
   machines): writes run files atomically and returns their manifest
   entries, plain JSON-ready dicts. Idempotent: a retried task writes the
   same files again (the same bytes for the same runs) and never fails
   because they exist.
3. :func:`finish_runs_write` (the client, once every task is done): the
   manifest with the kept and the new entries, each run once.

A crash anywhere before the last phase leaves the manifest of phase 1: the
files written meanwhile are leftovers (ignored on reading, with a warning,
and replaced by the next write without ``force``).

Folders on fsspec URLs
----------------------
Every function here takes a local path or an fsspec URL (``s3://bucket/runs``
where ``s3fs`` is installed, ``memory://runs``, ``file:///data/runs``;
:func:`is_url`). A plain path runs the local code (``tempfile`` + ``os.replace``);
on a URL each file is written atomically by :func:`roadsurface._io.write_bytes_url`
(one ``pipe_file`` on object stores and the in-memory file system, where a PUT
is atomic; a temporary name in the folder and ``fs.mv`` elsewhere), a URL that
cannot be written is refused before anything is written (a probe file is
written and deleted), and reading checks each run's SHA-256 against the
manifest, as on a path. Errors name the URL.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

from .._io import FsPath, OutputExistsError, is_url, probe_writable_url
from .._warn import warn
from .manifest import (
    _FILE_RE,
    MANIFEST_NAME,
    _check_entry,
    _load_manifest,
    _location,
    _write_manifest,
)
from .run_metadata import RunFormatError
from .runs import (
    Run,
    _parse_run,
    _read_bytes,
    _read_run_file,
    _write_run,
    _write_run_url,
    read_run,
    run_path,
)

__all__ = [
    "RunSet", "RunsWrite", "add_to_manifest", "begin_runs_write", "check_runs_writable", "finish_runs_write",
    "is_url", "read_runs", "write_run_files", "write_runs",
]

_SHOW_UNLISTED = 3  # names of unlisted run files shown in the warning, then a count


def _manifest_entry(run: Run, sha256: str) -> dict[str, Any]:
    return {
        "file": f"{run.run_id}.parquet",
        "n_samples": run.n_samples,
        "duration_s": run.duration_s,
        "sha256": sha256,
        **run.meta.to_dict(),
    }


def _unlisted(root: Path | FsPath, listed: set[str]) -> list[str]:
    """Names of the ``*.parquet`` files in ``root`` that are not in ``listed``."""
    return sorted(
        p.name for p in root.glob("*.parquet")
        if p.name not in listed and not p.name.startswith(".") and p.is_file()
    )


def _listed_names(entries: list[dict[str, Any]], run_ids: Iterable[str]) -> set[str]:
    """File names of the manifest entries that hold one of ``run_ids`` (by file or run id)."""
    ids = set(run_ids)
    return {
        e["file"] for e in entries
        if e["file"] in {f"{i}.parquet" for i in ids} or e.get("run_id") in ids
    }


def check_runs_writable(folder: str | Path, run_ids: Iterable[str], force: bool = False) -> None:
    """Raise :class:`OutputExistsError` if writing ``run_ids`` into ``folder`` needs ``force``.

    A run needs ``force`` when the folder holds it: its manifest lists it, or
    (in a folder without a manifest) ``<run_id>.parquet`` exists. A run file
    that exists but is not in the manifest is a leftover of an interrupted
    write and is replaced without ``force``. Call this before long work
    (e.g. a simulation) so that a refusal comes first; :func:`write_runs`
    calls it too. A broken manifest raises :class:`RunFormatError`.

    ``folder`` may be an fsspec URL: then it is also checked, with or
    without ``force``, that a file can be written there
    (:class:`~roadsurface._io.OutputLocationError` naming the URL, e.g. a
    read-only bucket), and an unknown protocol or a missing package raises
    :class:`~roadsurface._io.UrlError`.
    """
    out = _location(folder)
    if isinstance(out, FsPath):
        probe_writable_url(out)
    if force:
        return
    _check_clashes(out, list(run_ids), _load_manifest(out) if out.is_dir() else None)


def _check_clashes(out: Path | FsPath, ids: list[str], entries: list[dict[str, Any]] | None) -> None:
    """Raise :class:`OutputExistsError` if a run of ``ids`` is one ``out`` holds (``entries``: its manifest)."""
    if entries is None:
        clash = [f"{i}.parquet" for i in ids if (out / f"{i}.parquet").exists()]
    else:
        listed = _listed_names(entries, ids)
        clash = [f"{i}.parquet" for i in ids if f"{i}.parquet" in listed]
        clash += sorted(listed - set(clash))
    if clash:
        raise OutputExistsError(
            f"{len(clash)} run(s) exist in {out} (first: {clash[0]}); pass --force to overwrite"
        )


def _adopt_existing(out: Path | FsPath, exclude: set[str]) -> list[dict[str, Any]]:
    """Manifest entries for the runs of a folder without a manifest (so they stay listed)."""
    entries: list[dict[str, Any]] = []
    for name in _unlisted(out, exclude):
        p = out / name
        try:
            data = _read_bytes(p)
            run = _parse_run(data, p)
        except (RunFormatError, OSError) as exc:
            warn(f"{p}: left out of the new {out / MANIFEST_NAME} ({exc})")
            continue
        if name != f"{run.run_id}.parquet":
            warn(f"{p}: left out of the new {out / MANIFEST_NAME}: the file name does not match "
                 f"its run id {run.run_id!r}")
            continue
        entries.append(_manifest_entry(run, hashlib.sha256(data).hexdigest()))
    return entries


def _check_unique(ids: list[str]) -> None:
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise RunFormatError(f"duplicate run ids: {', '.join(dup)}")


@dataclass(frozen=True)
class RunsWrite:
    """A write of runs into a folder in progress (:func:`begin_runs_write` .. :func:`finish_runs_write`).

    Attributes
    ----------
    folder : Path or str
        The folder: a :class:`~pathlib.Path`, or the fsspec URL (``str``);
        pass it to :func:`write_run_files` (as ``str(handle.folder)`` in a task).
    kept : tuple of dict
        The manifest entries of the runs that stay listed (those this write
        replaces are left out).
    run_ids : tuple of str
        The runs this write may add: their clashes were checked.
    created : bool
        Whether :func:`begin_runs_write` created the folder.
    """

    folder: Path | str
    kept: tuple[dict[str, Any], ...]
    run_ids: tuple[str, ...] = ()
    created: bool = False


def begin_runs_write(folder: str | Path, run_ids: Iterable[str], force: bool = False) -> RunsWrite:
    """Start writing runs ``run_ids`` into ``folder``: check, create the folder, write the manifest.

    Every check of :func:`write_runs` runs first, so a refusal writes nothing:
    no duplicate ids (:class:`RunFormatError`), no broken manifest
    (:class:`RunFormatError`), no run the folder lists unless ``force``
    (:class:`OutputExistsError`, :func:`check_runs_writable`); on a URL, that
    a file can be written there (:class:`~roadsurface._io.OutputLocationError`).
    Then the folder is created and its manifest written without the runs about
    to be replaced (in a folder that had no manifest: listing the runs already
    there), so from now on a run file the manifest does not list is a leftover.

    Returns
    -------
    RunsWrite
        The handle for :func:`finish_runs_write`; write the run files meanwhile
        with :func:`write_run_files` (in this process or in tasks).
    """
    out = _location(folder)
    ids = list(run_ids)
    _check_unique(ids)
    entries = _load_manifest(out) if out.is_dir() else None  # a broken manifest stops us before any write
    if not force:
        _check_clashes(out, ids, entries)
    if isinstance(out, FsPath):
        probe_writable_url(out)
    created = _make_folder(out)
    try:
        if entries is None:
            keep = _adopt_existing(out, {f"{i}.parquet" for i in ids})
        else:
            replaced = _listed_names(entries, ids)
            keep = [e for e in entries if e["file"] not in replaced]
        if entries is None or len(keep) != len(entries):
            _write_manifest(out, keep)  # from now on a run file the manifest does not list is a leftover
    except BaseException:
        if created:  # a folder made for this write and left empty by its failure is removed
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    return RunsWrite(out if isinstance(out, Path) else str(out), tuple(keep), tuple(ids), created)


def write_run_files(runs: Iterable[Run], folder: str | Path) -> list[dict[str, Any]]:
    """Write each run's ``<run_id>.parquet`` into ``folder`` atomically; their manifest entries.

    The middle phase of :func:`write_runs`, for tasks on other processes or
    machines (a Dask worker): only plain data comes back, one JSON-ready dict
    per run (file, samples, duration, ``sha256``, metadata) for
    :func:`finish_runs_write`. The manifest is not touched. A file is
    replaced if it exists, so a retried task writes the same run again
    (identical bytes) without an error. Local paths: a temporary file and
    ``os.replace``; URLs: :func:`roadsurface._io.write_bytes_url` (one PUT on
    object stores, a temporary name and ``fs.mv`` elsewhere).

    Raises :class:`RunFormatError` for duplicate run ids or a folder without
    a manifest (:func:`begin_runs_write` was not called: its files would be
    taken for runs before they are listed).
    """
    out = _location(folder)
    runs = list(runs)
    _check_unique([r.run_id for r in runs])
    if not (out / MANIFEST_NAME).exists():
        raise RunFormatError(
            f"{out}: has no {MANIFEST_NAME}; call begin_runs_write({str(out)!r}, run_ids) before writing run files"
        )
    entries: list[dict[str, Any]] = []
    for r in runs:
        if isinstance(out, FsPath):
            sha = _write_run_url(r, out / f"{r.run_id}.parquet")
        else:
            sha = _write_run(r, run_path(out, r.run_id), force=True)[1]  # clashes were checked by begin
        entries.append(_manifest_entry(r, sha))
    return entries


def _new_entries(out: Path | FsPath, handle: RunsWrite, entries: Iterable[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The entries to add, checked, one per file (a run written twice with the same result: once)."""
    announced = set(handle.run_ids)
    new: dict[str, dict[str, Any]] = {}
    where = f"{out / MANIFEST_NAME} (new entries)"
    for k, e in enumerate(entries, start=1):
        e = _check_entry(dict(e) if isinstance(e, dict) else e, k, where)
        name, rid = e["file"], e.get("run_id")
        if name != f"{rid}.parquet":
            raise RunFormatError(f"{where}: entry {k}: file {name!r} is not the file of run id {rid!r}")
        if rid not in announced:
            raise RunFormatError(f"{where}: entry {k}: run {rid!r} was not announced to begin_runs_write "
                                 "(its clash with the folder's runs was not checked)")
        if name in new and new[name] != e:
            raise RunFormatError(
                f"{where}: run {rid!r} was written twice with different contents (sha256 "
                f"{str(new[name].get('sha256'))[:16]}... and {str(e.get('sha256'))[:16]}...); write it again")
        new.setdefault(name, e)
    return new


def finish_runs_write(handle: RunsWrite, entries: Iterable[dict[str, Any]]) -> list[str]:
    """Finish a write: list the kept and the new runs in the manifest; the new runs' files.

    ``entries`` are what the :func:`write_run_files` calls returned, in any
    order, repeats allowed: a run written twice (a retried task) is listed
    once. Refused with :class:`RunFormatError`, before the manifest is
    written: two different results for one run id, a run not announced to
    :func:`begin_runs_write`, a file reported but missing from the folder, or
    a manifest changed since :func:`begin_runs_write` (another write into
    the same folder meanwhile).

    Returns
    -------
    list of str
        The new run files (paths, or URLs), in the order of ``entries``.
    """
    out = _location(handle.folder)
    new = _new_entries(out, handle, entries)
    current = _load_manifest(out)
    listed = {(e["file"], e.get("sha256")) for e in current} if current is not None else None
    if listed != {(e["file"], e.get("sha256")) for e in handle.kept}:
        raise RunFormatError(f"{out / MANIFEST_NAME}: changed since begin_runs_write (another write into the "
                             "same folder meanwhile?); write the runs again")
    present = {p.name for p in out.glob("*.parquet")}
    missing = [name for name in new if name not in present]
    if missing:
        raise RunFormatError(f"{out}: {len(missing)} run file(s) reported written are missing "
                             f"(first: {missing[0]}); write them again with write_run_files")
    _write_manifest(out, [*handle.kept, *new.values()])
    return [str(out / name) for name in new]


@overload
def write_runs(runs: Iterable[Run], folder: Path, force: bool = False) -> list[Path]: ...
@overload
def write_runs(runs: Iterable[Run], folder: str | Path, force: bool = False) -> list[Any]: ...
def write_runs(runs: Iterable[Run], folder: str | Path, force: bool = False) -> list[Any]:
    """Write runs into ``folder`` and add them to its manifest.

    All destinations are checked before anything is written, so a refused
    overwrite writes nothing (:func:`check_runs_writable`: a run the manifest
    lists needs ``force``; a leftover run file of an interrupted write does
    not). Crash-safe order: the manifest is written first (without the runs
    about to be replaced; in a folder that had no manifest, listing the runs
    already there), then each run file atomically, then the manifest with the
    new runs and the SHA-256 of each file: :func:`begin_runs_write`,
    :func:`write_run_files`, :func:`finish_runs_write`.

    ``folder`` may be an fsspec URL (``memory://runs``, ``s3://bucket/runs``).

    Returns
    -------
    list
        The run files, in the order of ``runs``: :class:`~pathlib.Path` for a
        local folder, URL strings for a URL.
    """
    runs = list(runs)
    handle = begin_runs_write(folder, [r.run_id for r in runs], force)
    files = finish_runs_write(handle, write_run_files(runs, handle.folder))
    if isinstance(handle.folder, Path):
        return [run_path(handle.folder, r.run_id) for r in runs]
    return files


def _make_folder(out: Path | FsPath) -> bool:
    """Create ``out`` (and its parents); whether ``out`` itself is new."""
    existed = out.is_dir()
    out.mkdir(parents=True, exist_ok=True)
    return not existed


def add_to_manifest(folder: str | Path, names: Iterable[str] | None = None) -> list[str]:
    """List run files that are in ``folder`` but not in its manifest (default: all of them).

    Each file is read and checked first (its name must be ``<run id>.parquet``);
    its entry gets its current SHA-256. Returns the names added. ``folder``
    may be an fsspec URL.
    """
    root = _location(folder)
    entries = _load_manifest(root) or []
    listed = {e["file"] for e in entries}
    todo = list(names) if names is not None else _unlisted(root, listed)
    ids = {e.get("run_id") for e in entries}
    new: list[dict[str, Any]] = []
    for name in todo:
        if name in listed:
            continue
        if not _FILE_RE.match(name):
            raise RunFormatError(f"{root}: {name!r} is not the name of a <run id>.parquet file in the folder")
        p = root / name
        data = _read_bytes(p)
        run = _parse_run(data, p)
        if name != f"{run.run_id}.parquet" or run.run_id in ids:
            why = "its run id is already listed" if run.run_id in ids else "its name does not match the run id"
            raise RunFormatError(f"{p}: cannot list it ({why} {run.run_id!r})")
        ids.add(run.run_id)
        new.append(_manifest_entry(run, hashlib.sha256(data).hexdigest()))
    if new:
        _write_manifest(root, entries + new)
    return [e["file"] for e in new]


class RunSet(Sequence[Run]):
    """An ordered collection of runs, usually a folder read with :func:`read_runs`.

    ``root`` is the folder read: a :class:`~pathlib.Path`, or the URL (``str``) of a folder on an fsspec URL.
    """

    def __init__(self, runs: Iterable[Run], root: Path | str | None = None) -> None:
        self._runs = list(runs)
        self.root = root
        ids = [r.run_id for r in self._runs]
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            where = f"{root}: " if root is not None else ""
            raise RunFormatError(f"{where}a run set cannot hold two runs with the same id ({', '.join(dup)})")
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


def _unlisted_warning(root: Path | FsPath, unlisted: list[str]) -> str:
    names = ", ".join(unlisted[:_SHOW_UNLISTED])
    if len(unlisted) > _SHOW_UNLISTED:
        names += f" and {len(unlisted) - _SHOW_UNLISTED} more"
    return (
        f"{root}: {len(unlisted)} run file(s) not listed in {MANIFEST_NAME} are ignored ({names}); "
        "the manifest decides which runs a folder holds. To use them, rerun the command that wrote "
        f"them (no --force needed) or list them as they are with "
        f"roadsurface.data.run_folders.add_to_manifest({str(root)!r}); else delete them"
    )


def read_runs(folder: str | Path, splits: Collection[str | None] | None = None) -> RunSet:
    """Read every run of a folder: those its manifest lists, else every ``*.parquet``.

    ``splits``: read only the runs whose manifest ``split`` is one of these
    (``None`` in it: runs without a split), without opening the other run
    files, so that a workflow can prove it read no test run before its final
    evaluation; the folder must then have a manifest.

    A single ``.parquet`` file is read as a one-run set. With a manifest, each
    listed file is read once and checked against the manifest's ``sha256``
    (when recorded); run files the manifest does not list are ignored with
    one :class:`~roadsurface._warn.RoadsurfaceWarning` naming them.

    ``folder`` may be an fsspec URL (``memory://runs``, ``s3://bucket/runs``):
    the same checks, errors naming the URL; the set's ``root`` is then the URL.
    """
    root = _location(folder)
    if root.is_file():
        if isinstance(root, FsPath):
            return RunSet([_read_run_file(root, _sha256_beside(root))], str(root.parent))
        return RunSet([read_run(root)], root.parent)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such run folder or file")
    entries = listed_entries(root, splits)
    if entries is None:
        return RunSet([_read_run_file(f, None) for f in unlisted_run_files(root)], _root_value(root))
    runs = []
    for e in entries:
        f = root / e["file"]
        if isinstance(f, FsPath):  # no request per file to test it: reading it tells
            try:
                runs.append(_read_run_file(f, e.get("sha256")))
            except FileNotFoundError:
                raise RunFormatError(f"{root / MANIFEST_NAME}: lists {e['file']}, which is missing") from None
            continue
        if not f.is_file():
            raise RunFormatError(f"{root / MANIFEST_NAME}: lists {e['file']}, which is missing")
        runs.append(_read_run_file(f, e.get("sha256")))
    return RunSet(runs, _root_value(root))


def listed_entries(root: Path | FsPath, splits: Collection[str | None] | None = None) -> list[dict[str, Any]] | None:
    """The manifest entries of the run folder ``root`` to read, those of ``splits`` when given; None without a
    manifest (then :func:`unlisted_run_files` are the runs).

    Warns about run files the manifest does not list; raises :class:`RunFormatError` for a manifest that
    lists no runs, or for ``splits`` asked of a folder without a manifest.
    """
    entries = _load_manifest(root)
    if entries is None:
        if splits is not None:
            raise RunFormatError(f"{root}: has no {MANIFEST_NAME}, so its runs cannot be chosen by split")
        return None
    unlisted = _unlisted(root, {e["file"] for e in entries})
    if unlisted:
        warn(_unlisted_warning(root, unlisted))
    if not entries:
        raise RunFormatError(f"{root / MANIFEST_NAME}: lists no runs")
    if splits is not None:
        wanted = set(splits)
        entries = [e for e in entries if e.get("split") in wanted]
    return entries


def unlisted_run_files(root: Path | FsPath) -> list[Any]:
    """The run files of a folder without a manifest (raises :class:`RunFormatError` when there are none)."""
    files = [root / n for n in _unlisted(root, set())]
    if not files:
        raise RunFormatError(f"{root}: holds no runs (no manifest.json and no *.parquet)")
    return files


def _root_value(root: Path | FsPath) -> Path | str:
    return root if isinstance(root, Path) else str(root)


def _sha256_beside(p: FsPath) -> str | None:
    """The ``sha256`` the manifest beside the run file ``p`` (a URL) records for it; None when none is known."""
    try:
        entries = _load_manifest(p.parent) or []
    except (OSError, ValueError):
        return None
    return next((str(e["sha256"]) for e in entries if e["file"] == p.name and "sha256" in e), None)
