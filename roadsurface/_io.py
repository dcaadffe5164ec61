"""Atomic, non-clobbering file output shared by every sub-package.

Every file the project writes goes through :func:`atomic_write`: the content is
written to a temporary file in the destination folder and renamed into place,
so a crash half-way leaves the earlier file (or no file) intact, never a torn
one. An existing destination is refused unless ``force=True``.

Outputs that may live on an fsspec URL (run folders) use :func:`is_url`,
:func:`url_fs`, :class:`FsPath`, :func:`write_bytes_url` (atomic there too)
and :func:`probe_writable_url`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import tempfile
import uuid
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


# ----------------------------------------------------------------------------- fsspec URLs
#
# Run folders (and any other output that says so) may live on an fsspec URL
# (``s3://bucket/runs``, ``memory://runs``, ``file:///data/runs``): ``is_url``
# tells a URL from a plain path, ``url_fs`` is the one place that turns a URL
# into ``(file system, path)``, and ``FsPath`` gives the few ``pathlib.Path``
# methods that the run folder code uses, so that code is the same for both.

_URL_RE = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]+(://|::)")

ATOMIC_PUT_PROTOCOLS = frozenset({"memory", "s3", "s3a", "gs", "gcs", "az", "abfs", "abfss"})
"""File systems whose single-request write (``fs.pipe_file``, one PUT on an object store) makes the
whole object appear at once or not at all: a file is written there in one ``pipe_file``. On every
other file system a file is written under a temporary name in its folder and moved onto its name
with ``fs.mv`` (on the local file system, one ``rename``)."""

_NO_FOLDER_PROTOCOLS = ATOMIC_PUT_PROTOCOLS - {"memory"}
"""Object stores: a "folder" is a key prefix, which exists once a key under it does."""


class UrlError(OutputLocationError):
    """An fsspec URL cannot be used: unknown protocol, or the package of its file system is missing."""


def is_url(x: object) -> bool:
    """Whether ``x`` is a string with an fsspec protocol (``s3://...``, ``memory://...``, ``file://...``).

    Plain paths (``str`` without a protocol, :class:`~pathlib.Path`) are not
    URLs and keep the local code; a one-letter "protocol" (``C:/``) is a drive.

    >>> is_url("s3://bucket/runs"), is_url("memory://runs"), is_url("runs/test"), is_url(Path("x"))
    (True, True, False, False)
    """
    return isinstance(x, str) and _URL_RE.match(x) is not None


def url_fs(url: str) -> tuple[Any, str]:
    """The fsspec file system of ``url`` and the path on it (``fsspec.core.url_to_fs``).

    Raises :class:`UrlError`, one line naming the URL, for an unknown
    protocol or a file system whose package is not installed (``s3://``
    without ``s3fs``). Options of the file system (credentials, endpoint)
    come from fsspec's configuration (``FSSPEC_S3_ENDPOINT_URL``-style
    environment variables or ``~/.config/fsspec``) and the file system's own
    defaults (``AWS_*`` variables for ``s3fs``).
    """
    import fsspec.core
    from fsspec.registry import known_implementations

    protocol = url.split("::", 1)[0].split("://", 1)[0]
    try:
        return fsspec.core.url_to_fs(url)
    except ImportError:
        known = known_implementations.get(protocol, {})
        package = str(known.get("class", protocol)).split(".")[0]
        raise UrlError(f"{url}: needs the {package} package (pip install {package})") from None
    except ValueError as exc:
        if "Protocol not known" in str(exc):
            raise UrlError(
                f"{url}: unknown file system protocol {protocol!r} (fsspec.available_protocols() lists the known ones)"
            ) from None
        raise


def _protocols(fs: Any) -> set[str]:
    proto = fs.protocol
    return {proto} if isinstance(proto, str) else set(proto)


def _error_detail(exc: BaseException) -> str:
    return (exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)) or type(exc).__name__


class FsPath:
    """A file or folder on an fsspec file system, with the ``pathlib.Path`` methods the run folders use.

    ``str()`` is the URL as the user wrote it (errors name it); ``path`` is the
    path on ``fs``. A path from :meth:`glob` remembers whether it is a file,
    so filtering a listing costs no request per file.
    """

    __slots__ = ("_kind", "fs", "path", "url")

    def __init__(self, fs: Any, path: str, url: str, kind: str | None = None) -> None:
        self.fs = fs
        self.path = path
        self.url = url
        self._kind = kind

    @classmethod
    def from_url(cls, url: str) -> FsPath:
        """The location ``url`` names (:func:`url_fs`; a trailing ``/`` is dropped).

        Listings the file system cached (``s3fs`` does) are dropped for it, so
        that the files other machines wrote meanwhile are seen.
        """
        fs, path = url_fs(url)
        fs.invalidate_cache(path)
        while url.endswith("/") and not url.endswith("://"):
            url = url[:-1]
        return cls(fs, path.rstrip("/") or path, url)

    def __str__(self) -> str:
        return self.url

    def __repr__(self) -> str:
        return f"FsPath({self.url!r})"

    def __truediv__(self, name: str) -> FsPath:
        sep_url = "" if self.url.endswith("/") else "/"
        sep_path = "" if self.path.endswith("/") else "/"
        return FsPath(self.fs, f"{self.path}{sep_path}{name}", f"{self.url}{sep_url}{name}")

    @property
    def name(self) -> str:
        """The last part of the path."""
        return self.path.rstrip("/").rsplit("/", 1)[-1]

    @property
    def parent(self) -> FsPath:
        """The folder holding this path."""
        url = self.url.rsplit("/", 1)[0] if "/" in self.url.split("://", 1)[-1] else self.url
        return FsPath(self.fs, self.fs._parent(self.path), url)

    @property
    def atomic_put(self) -> bool:
        """Whether one ``pipe_file`` writes a whole file atomically here (:data:`ATOMIC_PUT_PROTOCOLS`)."""
        return bool(_protocols(self.fs) & ATOMIC_PUT_PROTOCOLS)

    @property
    def has_folders(self) -> bool:
        """Whether folders exist on their own here (not on an object store, where they are key prefixes)."""
        return not _protocols(self.fs) & _NO_FOLDER_PROTOCOLS

    def exists(self) -> bool:
        """Whether a file or folder is there."""
        return bool(self.fs.exists(self.path))

    def is_dir(self) -> bool:
        """Whether a folder (or, on an object store, a non-empty prefix) is there."""
        return bool(self.fs.isdir(self.path))

    def is_file(self) -> bool:
        """Whether a file is there."""
        if self._kind is not None:
            return self._kind == "file"
        return bool(self.fs.isfile(self.path))

    def read_bytes(self) -> bytes:
        """The file's bytes (``FileNotFoundError`` / ``IsADirectoryError`` naming the URL)."""
        try:
            return bytes(self.fs.cat_file(self.path))
        except (FileNotFoundError, IsADirectoryError):
            if self.is_dir():
                raise IsADirectoryError(f"{self}: is a folder") from None
            raise FileNotFoundError(f"{self}: no such file") from None

    def glob(self, pattern: str) -> list[FsPath]:
        """The entries of this folder whose name matches ``pattern`` (one listing; none if no folder)."""
        import fnmatch

        self.fs.invalidate_cache(self.path)  # files written by other machines since the last listing
        try:
            listing = self.fs.ls(self.path, detail=True)
        except (FileNotFoundError, NotADirectoryError):
            return []
        found = []
        for info in listing:
            child = self / str(info["name"]).rstrip("/").rsplit("/", 1)[-1]
            if fnmatch.fnmatchcase(child.name, pattern):
                child._kind = str(info.get("type", ""))
                found.append(child)
        return sorted(found, key=lambda p: p.name)

    def mkdir(self, parents: bool = True, exist_ok: bool = True) -> None:
        """Create the folder (nothing to do on an object store)."""
        if self.has_folders:
            self.fs.makedirs(self.path, exist_ok=exist_ok)

    def rmdir(self) -> None:
        """Remove the folder if empty (``OSError`` otherwise; nothing to do on an object store)."""
        if self.has_folders:
            if self.fs.ls(self.path):
                raise OSError(f"{self}: folder not empty")
            self.fs.rmdir(self.path)


def write_bytes_url(dest: FsPath, data: bytes) -> None:
    """Write ``data`` to ``dest`` atomically, replacing it if it exists.

    Where one write is atomic (:data:`ATOMIC_PUT_PROTOCOLS`: object stores and
    the in-memory file system) it is one ``pipe_file``; elsewhere ``data`` is
    written to a hidden temporary file in the same folder
    (``.NAME.<random>.tmp``), then ``fs.mv`` moves it onto ``dest`` (the local
    file system: one ``rename``, atomic), and a failed write removes the
    temporary file. Errors: :class:`OutputLocationError`, one line naming the URL.
    """
    fs = dest.fs
    try:
        if dest.atomic_put:
            fs.pipe_file(dest.path, data)
            return
        tmp = dest.parent / f".{dest.name}.{uuid.uuid4().hex}.tmp"
        try:
            fs.pipe_file(tmp.path, data)
            fs.mv(tmp.path, dest.path)
        except BaseException:
            with contextlib.suppress(Exception):
                fs.rm_file(tmp.path)
            raise
    except OSError as exc:
        raise OutputLocationError(f"{dest}: cannot write it ({_error_detail(exc)})") from None


def probe_writable_url(folder: FsPath) -> None:
    """Raise :class:`OutputLocationError` unless a file can be written into ``folder`` (a URL).

    Like the local probe: a small hidden file is written and deleted, in
    ``folder`` or, when it does not exist yet, in its nearest existing parent
    (an object store has no folders: right under the prefix). Nothing is left
    behind. A file where a folder should be is refused too.
    """
    fs = folder.fs
    where = folder.path
    try:
        if folder.has_folders:
            while not fs.isdir(where):
                if fs.isfile(where):
                    what = "is a file" if where == folder.path else f"{where} is a file"
                    raise OutputLocationError(f"{folder}: {what}, not a folder")
                parent = fs._parent(where)
                if parent == where:
                    break
                where = parent
        probe = f"{where.rstrip('/')}/.roadsurface-probe.{uuid.uuid4().hex}"
        fs.pipe_file(probe, b"")
        fs.rm_file(probe)
    except OutputLocationError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of the probe means "cannot write there"
        raise OutputLocationError(f"{folder}: cannot write there ({type(exc).__name__}: {_error_detail(exc)})") from None
