"""The folder manifest: ``manifest.json``, which lists the runs of a folder and their checksums.

A folder of runs has a ``manifest.json`` listing every run with its metadata
and the SHA-256 of its file. This module reads and checks it
(:func:`read_manifest`), writes it, and looks up the checksum it records for
one run file (what :func:`~roadsurface.data.runs.read_run` checks); reading
and writing whole folders is :mod:`~roadsurface.data.run_folders`.

The manifest is the truth
-------------------------
When a folder has a ``manifest.json``, :func:`~roadsurface.data.run_folders.read_runs`
reads exactly the runs it lists (each entry an object with a ``file`` that
names a ``.parquet`` file inside the folder; no entry twice). A ``*.parquet``
file in the folder that the manifest does not list is ignored with a
:class:`~roadsurface._warn.RoadsurfaceWarning` saying how to list it
(:func:`~roadsurface.data.run_folders.add_to_manifest`). A listed file whose
bytes no longer match the ``sha256`` recorded in its entry is refused
("changed since the manifest was written"); entries without ``sha256`` (older
manifests) are read unchecked. :func:`~roadsurface.data.runs.read_run` makes
the same check when the file lies in a folder whose manifest lists it.

Folders on fsspec URLs
----------------------
A folder is a local path or an fsspec URL (``s3://bucket/runs``,
``memory://runs``, ``file:///data/runs``; :func:`~roadsurface._io.is_url`).
:func:`_location` is the one place that turns it into what the code reads and
writes: a :class:`~pathlib.Path`, or a :class:`~roadsurface._io.FsPath` on the
URL's file system (:func:`~roadsurface._io.url_fs`). The manifest is written
atomically on both (:func:`~roadsurface._io.write_bytes_url`).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from .. import __version__
from .._io import FsPath, is_url, write_bytes_url, write_json
from .run_metadata import (
    FORMAT_VERSION,
    RunFormatError,
    _flat,
    _is_number,
    _show,
    check_format_version,
)

MANIFEST_NAME = "manifest.json"
_FILE_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*\.parquet$")
_SHA256_RE = re.compile(r"^[0-9a-fA-F]{64}$")


def _location(folder: str | Path) -> Path | FsPath:
    """Where ``folder`` is: a local :class:`~pathlib.Path`, or an :class:`~roadsurface._io.FsPath` for a URL.

    A URL with an unknown protocol or a missing file system package raises
    :class:`~roadsurface._io.UrlError` naming it.
    """
    if is_url(folder):
        return FsPath.from_url(str(folder))
    return Path(folder)


def _check_entry(e: Any, k: int, where: object) -> dict[str, Any]:
    """Manifest entry number ``k`` (1-based), checked; errors name the manifest, entry, key and value."""
    pre = f"{where}: entry {k}"
    if not isinstance(e, dict):
        raise RunFormatError(f"{pre} must be an object, got {_show(e)}")
    if "file" not in e:
        raise RunFormatError(f"{pre} has no 'file' key (keys: {_show(sorted(e))})")
    name = e["file"]
    if not isinstance(name, str) or not _FILE_RE.match(name):
        raise RunFormatError(
            f"{pre}: 'file' must name a <run id>.parquet file inside the folder "
            f"(no folders, no '..'), got {_show(name)}"
        )
    if "run_id" in e and not isinstance(e["run_id"], str):
        raise RunFormatError(f"{pre} ({name}): 'run_id' must be a string, got {_show(e['run_id'])}")
    n = e.get("n_samples")
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 0):
        raise RunFormatError(f"{pre} ({name}): 'n_samples' must be a whole number >= 0, got {_show(n)}")
    dur = e.get("duration_s")
    if dur is not None and not _is_number(dur):
        raise RunFormatError(f"{pre} ({name}): 'duration_s' must be a number, got {_show(dur)}")
    sha = e.get("sha256")
    if "sha256" in e and not (isinstance(sha, str) and _SHA256_RE.match(sha)):
        raise RunFormatError(f"{pre} ({name}): 'sha256' must be 64 hexadecimal digits, got {_show(sha)}")
    return e


def _load_manifest(folder: Path | FsPath) -> list[dict[str, Any]] | None:
    """The checked entries of ``folder``'s manifest; None when it has none."""
    path = folder / MANIFEST_NAME
    if not path.exists():
        return None
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RunFormatError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except IsADirectoryError:
        raise RunFormatError(f"{path}: is a folder, not a manifest") from None
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise RunFormatError(f"{path}: not valid JSON ({_flat(exc)})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("runs"), list):
        got = _show(doc) if not isinstance(doc, dict) else f"'runs' = {_show(doc.get('runs'))}"
        raise RunFormatError(f"{path}: manifest must be an object with a 'runs' list, got {got}")
    if "format_version" in doc:
        check_format_version(doc["format_version"], str(path))
    entries = [_check_entry(e, k + 1, path) for k, e in enumerate(doc["runs"])]
    seen_file: dict[str, int] = {}
    seen_id: dict[str, int] = {}
    for k, e in enumerate(entries, start=1):
        name = e["file"]
        if name in seen_file:
            raise RunFormatError(f"{path}: entries {seen_file[name]} and {k} both list {name!r}; remove one")
        seen_file[name] = k
        rid = e.get("run_id")
        if rid is not None:
            if rid in seen_id:
                raise RunFormatError(f"{path}: entries {seen_id[rid]} and {k} both have run id {rid!r}; remove one")
            seen_id[rid] = k
    return entries


def read_manifest(folder: str | Path) -> list[dict[str, Any]]:
    """Entries of a folder's manifest (empty if there is none), checked.

    Raises :class:`RunFormatError` naming the manifest, the entry, the key and
    the value for a manifest that is not JSON, not an object with a ``runs``
    list, from a newer format version, or has an entry that is not an object,
    lacks ``file``, names a path outside the folder, or repeats a file or run id.
    ``folder`` may be an fsspec URL (``memory://runs``, ``s3://bucket/runs``).
    """
    return list(_load_manifest(_location(folder)) or [])


def _write_manifest(folder: Path | FsPath, entries: list[dict[str, Any]]) -> None:
    """Write ``folder``'s manifest atomically (entries sorted by run id; the same bytes on a path or a URL)."""
    entries = sorted(entries, key=lambda e: (str(e.get("run_id", "")), str(e["file"])))
    doc = {"format_version": FORMAT_VERSION, "software_version": __version__, "runs": entries}
    if isinstance(folder, FsPath):
        write_bytes_url(folder / MANIFEST_NAME, (json.dumps(doc, indent=2, sort_keys=False) + "\n").encode("utf-8"))
    else:
        write_json(folder / MANIFEST_NAME, doc, force=True)


_CHECKSUMS: dict[tuple[str, int, int, int], dict[str, str]] = {}


def _listed_sha256(p: Path) -> str | None:
    """The ``sha256`` the manifest beside ``p`` records for it (None when none is known).

    Cached per manifest version (path, mtime, size, inode), so checking every
    file of a folder reads the manifest once. An unreadable manifest gives
    None here: the folder's own readers report it.
    """
    manifest = p.parent / MANIFEST_NAME
    try:
        st = manifest.stat()
    except OSError:
        return None
    key = (str(manifest.absolute()), st.st_mtime_ns, st.st_size, st.st_ino)
    table = _CHECKSUMS.get(key)
    if table is None:
        try:
            entries = _load_manifest(p.parent) or []
        except (OSError, ValueError):
            entries = []
        table = {e["file"]: str(e["sha256"]) for e in entries if "sha256" in e}
        if len(_CHECKSUMS) >= 32:
            _CHECKSUMS.clear()
        _CHECKSUMS[key] = table
    return table.get(p.name)
