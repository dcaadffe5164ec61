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
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Collection, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from .._io import OutputExistsError
from .._warn import warn
from .manifest import _FILE_RE, MANIFEST_NAME, _load_manifest, _write_manifest
from .run_metadata import RunFormatError
from .runs import Run, _parse_run, _read_bytes, _read_run_file, _write_run, read_run, run_path

_SHOW_UNLISTED = 3  # names of unlisted run files shown in the warning, then a count


def _manifest_entry(run: Run, sha256: str) -> dict[str, Any]:
    return {
        "file": f"{run.run_id}.parquet",
        "n_samples": run.n_samples,
        "duration_s": run.duration_s,
        "sha256": sha256,
        **run.meta.to_dict(),
    }


def _unlisted(root: Path, listed: set[str]) -> list[str]:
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
    """
    if force:
        return
    out = Path(folder)
    ids = list(run_ids)
    entries = _load_manifest(out) if out.is_dir() else None
    if entries is None:
        clash = [f"{i}.parquet" for i in ids if run_path(out, i).exists()]
    else:
        listed = _listed_names(entries, ids)
        clash = [f"{i}.parquet" for i in ids if f"{i}.parquet" in listed]
        clash += sorted(listed - set(clash))
    if clash:
        raise OutputExistsError(
            f"{len(clash)} run(s) exist in {out} (first: {clash[0]}); pass --force to overwrite"
        )


def _adopt_existing(out: Path, exclude: set[str]) -> list[dict[str, Any]]:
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


def write_runs(runs: Iterable[Run], folder: str | Path, force: bool = False) -> list[Path]:
    """Write runs into ``folder`` and add them to its manifest.

    All destinations are checked before anything is written, so a refused
    overwrite writes nothing (:func:`check_runs_writable`: a run the manifest
    lists needs ``force``; a leftover run file of an interrupted write does
    not). Crash-safe order: the manifest is written first (without the runs
    about to be replaced; in a folder that had no manifest, listing the runs
    already there), then each run file atomically, then the manifest with the
    new runs and the SHA-256 of each file.
    """
    out = Path(folder)
    runs = list(runs)
    ids = [r.run_id for r in runs]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise RunFormatError(f"duplicate run ids: {', '.join(dup)}")
    entries = _load_manifest(out) if out.is_dir() else None  # a broken manifest stops us before any write
    check_runs_writable(out, ids, force)
    created = _make_folder(out)
    try:
        return _write_into(out, runs, ids, entries)
    except BaseException:
        if created:  # a folder made for this write and left empty by its failure is removed
            with contextlib.suppress(OSError):
                out.rmdir()
        raise


def _make_folder(out: Path) -> bool:
    """Create ``out`` (and its parents); whether ``out`` itself is new."""
    existed = out.is_dir()
    out.mkdir(parents=True, exist_ok=True)
    return not existed


def _write_into(out: Path, runs: list[Run], ids: list[str], entries: list[dict[str, Any]] | None) -> list[Path]:
    names = {f"{i}.parquet" for i in ids}
    if entries is None:
        keep = _adopt_existing(out, names)
    else:
        replaced = _listed_names(entries, ids)
        keep = [e for e in entries if e["file"] not in replaced]
    if entries is None or len(keep) != len(entries):
        _write_manifest(out, keep)  # from now on a run file the manifest does not list is a leftover
    paths: list[Path] = []
    new: list[dict[str, Any]] = []
    for r in runs:
        path, sha = _write_run(r, run_path(out, r.run_id), force=True)  # clashes were checked above
        paths.append(path)
        new.append(_manifest_entry(r, sha))
    _write_manifest(out, keep + new)
    return paths


def add_to_manifest(folder: str | Path, names: Iterable[str] | None = None) -> list[str]:
    """List run files that are in ``folder`` but not in its manifest (default: all of them).

    Each file is read and checked first (its name must be ``<run id>.parquet``);
    its entry gets its current SHA-256. Returns the names added.
    """
    root = Path(folder)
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
    """An ordered collection of runs, usually a folder read with :func:`read_runs`."""

    def __init__(self, runs: Iterable[Run], root: Path | None = None) -> None:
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


def _unlisted_warning(root: Path, unlisted: list[str]) -> str:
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
    """
    root = Path(folder)
    if root.is_file():
        return RunSet([read_run(root)], root.parent)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such run folder or file")
    entries = _load_manifest(root)
    if entries is None and splits is not None:
        raise RunFormatError(f"{root}: has no {MANIFEST_NAME}, so its runs cannot be chosen by split")
    if entries is None:
        files = [root / n for n in _unlisted(root, set())]
        if not files:
            raise RunFormatError(f"{root}: holds no runs (no manifest.json and no *.parquet)")
        return RunSet([_read_run_file(f, None) for f in files], root)
    unlisted = _unlisted(root, {e["file"] for e in entries})
    if unlisted:
        warn(_unlisted_warning(root, unlisted))
    if not entries:
        raise RunFormatError(f"{root / MANIFEST_NAME}: lists no runs")
    if splits is not None:
        wanted = set(splits)
        entries = [e for e in entries if e.get("split") in wanted]
    runs = []
    for e in entries:
        f = root / e["file"]
        if not f.is_file():
            raise RunFormatError(f"{root / MANIFEST_NAME}: lists {e['file']}, which is missing")
        runs.append(_read_run_file(f, e.get("sha256")))
    return RunSet(runs, root)
