"""Atomic, non-clobbering file output shared by every sub-package.

Every file the project writes goes through :func:`atomic_write`: the content is
written to a temporary file in the destination folder and renamed into place,
so a crash half-way leaves the earlier file (or no file) intact, never a torn
one. An existing destination is refused unless ``force=True``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np


class OutputExistsError(FileExistsError):
    """An output exists and ``force`` was not given."""


class OutputLocationError(ValueError):
    """An output location cannot be used: wrong type, not writable, or an input of the command."""


def check_writable(path: Path, force: bool) -> None:
    """Raise :class:`OutputExistsError` if ``path`` exists and ``force`` is false."""
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; pass --force to overwrite it")


def current_umask() -> int:
    """The process's umask, read without changing it where the OS allows (Linux ``/proc``)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def apply_umask(path: Path, directory: bool = False) -> None:
    """Give ``path`` the permissions a plain ``open``/``mkdir`` would (0666 / 0777 less the umask).

    ``tempfile.mkstemp`` / ``mkdtemp`` create private (0600 / 0700) entries; a
    result renamed from one would stay private whatever the user's umask.
    """
    os.chmod(path, (0o777 if directory else 0o666) & ~current_umask())


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path, option: str) -> None:
    """Raise :class:`OutputLocationError` unless a file can be created in ``folder`` (checks read-only mounts too)."""
    if not folder.is_dir():
        raise OutputLocationError(f"{option} {folder}: not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".roadsurface-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputLocationError(f"{option} {folder}: cannot write there ({exc.strerror})") from None


def check_output_file(path: str | os.PathLike[str], force: bool, option: str = "--out") -> Path:
    """Check, before any work, that the file ``path`` can be written.

    Raises :class:`OutputLocationError` when ``path`` is a folder or its
    folder cannot be created or written, :class:`OutputExistsError` when it
    exists and ``force`` is false.
    """
    dest = Path(path)
    if dest.is_dir():
        raise OutputLocationError(f"{option} {dest} is a folder; give a file name")
    check_writable(dest, force)
    anchor = _nearest_existing(dest.parent)
    if not anchor.is_dir():
        raise OutputLocationError(f"{option} {dest}: {anchor} is a file, not a folder")
    _probe_writable(anchor, option)
    return dest


def check_output_dir(
    path: str | os.PathLike[str],
    force: bool,
    marker: str | None,
    option: str = "--out",
    inputs: tuple[str | os.PathLike[str], ...] = (),
) -> Path:
    """Check, before any work, that a command may write its result folder ``path``.

    * a file at ``path``, an unwritable location, or a folder that is (or
      holds) one of ``inputs`` is refused (:class:`OutputLocationError`);
    * a non-empty folder is replaced only when it holds ``marker`` (a file
      this command writes, e.g. ``model.json``), and only with ``force``
      (:class:`OutputExistsError` otherwise); a folder without the marker
      is never replaced (the user's other files stay safe).
    * ``marker=None``: the command adds to the folder (a run folder), so only
      the type and writability are checked.
    """
    dest = Path(path)
    if dest.exists() and not dest.is_dir():
        raise OutputLocationError(f"{option} {dest} is a file; give a folder")
    resolved = dest.resolve()
    for src in inputs:
        s = Path(src).resolve()
        if s == resolved or resolved in s.parents:
            raise OutputLocationError(f"{option} {dest} is, or holds, the input {src}; choose another folder")
    # a result folder is staged beside ``dest``; a run folder is written into
    anchor = _nearest_existing(dest if marker is None else dest.parent)
    if not anchor.is_dir():
        raise OutputLocationError(f"{option} {dest}: {anchor} is a file, not a folder")
    _probe_writable(anchor, option)
    if marker is not None and dest.is_dir() and any(dest.iterdir()):
        if not (dest / marker).exists():
            raise OutputLocationError(
                f"{option} {dest} holds files that roadsurface did not write there (no {marker}); "
                "it is never replaced: choose a new or empty folder"
            )
        if not force:
            raise OutputExistsError(f"{dest} exists (an earlier result, {marker}); pass --force to replace it")
    return dest


@contextlib.contextmanager
def atomic_dir(
    path: str | os.PathLike[str],
    force: bool = False,
    marker: str | None = None,
    option: str = "--out",
    inputs: tuple[str | os.PathLike[str], ...] = (),
) -> Iterator[Path]:
    """Yield a fresh staging folder beside ``path``; on success it replaces ``path`` in one rename.

    The checks of :func:`check_output_dir` run first. Until the enclosed block
    completes, ``path`` is untouched: a crash or Ctrl-C half-way leaves the
    earlier result (or nothing) and no staging folder. The new folder gets the
    umask's permissions. An earlier folder is moved aside, the new one renamed
    into place, then the old one deleted.
    """
    dest = check_output_dir(path, force, marker, option, inputs)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    apply_umask(tmp, directory=True)
    try:
        yield tmp
        if marker is not None and not (tmp / marker).exists():
            raise RuntimeError(f"internal: {marker} was not written into {dest}")
        check_output_dir(dest, force, marker, option, inputs)  # nothing changed under us meanwhile
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".old", dir=dest.parent))
            os.replace(dest, old / dest.name)
            os.replace(tmp, dest)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], force: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched.
    """
    dest = Path(path)
    if dest.is_dir():
        raise OutputLocationError(f"{dest} is a folder; give a file name")
    check_writable(dest, force)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    apply_umask(tmp)
    try:
        yield tmp
        os.replace(tmp, dest)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write(
    path: str | os.PathLike[str], writer: Callable[[Path], Any], force: bool = False
) -> Path:
    """Call ``writer(tmp_path)`` and move the result onto ``path`` atomically."""
    with atomic_path(path, force=force) as tmp:
        writer(tmp)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str, force: bool = False) -> Path:
    """Write ``text`` atomically."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"), force=force)


def write_json(path: str | os.PathLike[str], obj: Any, force: bool = False) -> Path:
    """Write ``obj`` as indented JSON atomically."""
    return write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n", force=force)


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON file; errors name the file."""
    p = Path(path)
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such file") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON ({exc})") from None


def write_npz(path: str | os.PathLike[str], arrays: dict[str, Any], force: bool = False) -> Path:
    """Write ``arrays`` to a compressed ``.npz`` atomically (no object arrays: they would need pickle)."""
    for k, a in arrays.items():
        if np.asarray(a).dtype == object:
            raise TypeError(f"array {k!r} has dtype object; store strings as fixed-width str")

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:  # a file object: np.savez would append ".npz" to a name
            np.savez_compressed(fh, **arrays)

    return atomic_write(path, writer, force=force)


def read_npz(
    path: str | os.PathLike[str], what: str = "array file", sha256: str | None = None
) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` with ``allow_pickle=False``.

    Raises ``FileNotFoundError`` (``"PATH: no such WHAT"``) or ``ValueError``
    (``"PATH: not a readable WHAT (...)"``, or ``"PATH: changed since ..."``
    when ``sha256``, the checksum recorded beside it, does not match).
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such {what}")
    if sha256 is not None and sha256_file(p) != sha256:
        raise ValueError(f"{p}: changed since it was written (SHA-256 differs from its manifest): corrupt or edited")
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise ValueError(f"{p}: not a readable {what} ({type(exc).__name__}: {exc})") from None
