"""Saving and loading models without pickle.

A saved model is a folder:

* ``model.json`` - ``{"kind": ..., "format_version": 2, "software_version": ...,
  "channels": [...], "sample_period_s": 0.1, "window": 10, "config": {...},
  "files": {name: {"sha256": ..., "bytes": ...}}, ...}``: the estimator's
  class (by a registered *kind* name, never an import path), its
  ``__init__`` hyper-parameters (all of them: unknown or missing keys are
  refused on load), the data it expects, and the SHA-256 of every other file;
* array files beside it: ``.safetensors`` (torch or NumPy tensors) or ``.npz``
  read with ``allow_pickle=False``.

Files can be added to or replaced in a saved folder afterwards (a new
``calibration.json``, by ``roadsurface calibrate``) only through
:func:`replace_model_files`, which re-checksums ``model.json`` and swaps the
whole folder atomically.

Loading reads JSON and plain arrays only, so a model file cannot run code.
:func:`load_model` dispatches on ``kind`` to the class registered with
:func:`register_model`; each class implements ``_save_arrays(folder)`` and
``_from_saved(folder, doc)`` and ``_model_doc()``. ``_from_saved`` should
call :func:`check_channels` with the inputs it expects (the 15 channels of
Table 5.1 by default; the pendulum models their own three).
"""

from __future__ import annotations

import importlib
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from .. import __version__
from .._io import atomic_dir, read_json, read_npz, sha256_file, write_json, write_npz
from .._warn import warn
from ..data.channels import CHANNEL_NAMES

MODEL_FILE = "model.json"
FORMAT_VERSION = 2
"""Model folder format written: 2 adds ``files`` (SHA-256 of every file), ``sample_period_s`` and ``window``."""
MIN_FORMAT_VERSION = 1
"""Oldest format read (format 1: no checksums, sample period assumed :data:`LEGACY_SAMPLE_PERIOD_S`)."""
LEGACY_SAMPLE_PERIOD_S = 0.1

KIND_MODULES: dict[str, str] = {
    "knn_classifier": "neighbors.knn",
    "knn_regressor": "neighbors.knn",
    "nadaraya_watson": "neighbors.nadaraya_watson",
    "nadaraya_watson_classifier": "neighbors.nadaraya_watson",
    "lstm_classifier": "neural.estimators",
    "lstm_regressor": "neural.estimators",
    "slip_slope_classifier": "slip_slope",
    "logistic_window_classifier": "zoo.tabular",
    "lightgbm_classifier": "zoo.tabular",
    "cnn1d_classifier": "zoo.cnn",
    "ensemble_classifier": "zoo.ensemble",
    "majority_classifier": "zoo.baselines",
    "speed_only_classifier": "zoo.baselines",
}
"""Module of :mod:`roadsurface.models` that registers each saved model kind (imported on first load)."""


class ModelFileError(ValueError):
    """A saved model is missing, corrupt, or does not match this software."""


class SavableModel(Protocol):
    """What a model class provides to be saved and loaded."""

    def _model_doc(self) -> dict[str, Any]: ...

    def _save_arrays(self, folder: Path) -> None: ...

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> Any: ...


_REGISTRY: dict[str, type] = {}
T = TypeVar("T", bound=type)


def register_model(kind: str) -> Callable[[T], T]:
    """Class decorator: make ``kind`` loadable by :func:`load_model`."""

    def deco(cls: T) -> T:
        _REGISTRY[kind] = cls
        cls._model_kind = kind  # type: ignore[attr-defined]
        return cls

    return deco


def folder_size(folder: str | Path) -> int:
    """Bytes of all files under ``folder`` (the model's storage size)."""
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


def save_model(
    model: Any,
    folder: str | Path,
    force: bool = False,
    meta: Mapping[str, Any] | None = None,
    extra_files: Callable[[Path], None] | None = None,
    inputs: tuple[str | Path, ...] = (),
) -> int:
    """Save ``model`` into ``folder`` atomically; return its storage size in bytes.

    Everything (arrays, ``extra_files(staging_folder)``, then ``model.json``
    with the SHA-256 of every other file) is written to a staging folder beside
    ``folder`` and renamed into place, so a crash leaves an earlier saved model
    intact. ``force`` replaces only an earlier *model* folder (one holding
    ``model.json``), never another folder nor one of ``inputs``.

    Parameters
    ----------
    model : estimator
        A fitted model of a registered class.
    folder : path
        Destination folder.
    force : bool
        Replace an earlier model folder.
    meta : mapping, optional
        Extra top-level ``model.json`` entries, e.g. ``sample_period_s`` and
        ``window`` (the data the model expects, checked on use).
    extra_files : callable, optional
        ``extra_files(staging)`` writes more files into the staging folder
        (a normaliser, a training record); they are checksummed too.
    inputs : tuple of paths
        Folders the command read (e.g. ``--runs``): refused as ``folder``.
    """
    kind = getattr(type(model), "_model_kind", None)
    if kind is None:
        raise TypeError(f"{type(model).__name__} is not a registered model class")
    dest = Path(folder)
    with atomic_dir(dest, force=force, marker=MODEL_FILE, inputs=inputs) as tmp:
        doc = {
            "kind": kind,
            "format_version": FORMAT_VERSION,
            "software_version": __version__,
            "channels": list(CHANNEL_NAMES),  # a model may override with its own inputs
            **model._model_doc(),
            **dict(meta or {}),
        }
        model._save_arrays(tmp)
        if extra_files is not None:
            extra_files(tmp)
        doc["files"] = _checksums(tmp)
        write_json(tmp / MODEL_FILE, doc, force=True)
    return folder_size(dest)


def _checksums(folder: Path) -> dict[str, dict[str, Any]]:
    """``{relative name: {"sha256", "bytes"}}`` of every file under ``folder`` but ``model.json``."""
    return {
        f.relative_to(folder).as_posix(): {"sha256": sha256_file(f), "bytes": f.stat().st_size}
        for f in sorted(folder.rglob("*")) if f.is_file() and f.relative_to(folder).as_posix() != MODEL_FILE
    }


def replace_model_files(
    folder: str | Path,
    write: Callable[[Path], None],
    inputs: tuple[str | Path, ...] = (),
) -> dict[str, Any]:
    """Add or replace files in a saved model folder atomically; return the new ``model.json``.

    The folder is checked first (:func:`read_model_doc`: a corrupt or edited
    file is refused, never re-checksummed), copied into a staging folder
    beside it, ``write(staging)`` adds or overwrites files there, and
    ``model.json``'s ``files`` is recomputed over every file; then the
    staging folder replaces ``folder`` in one rename (``_io.atomic_dir``).
    An exception or a crash before the rename leaves ``folder`` as it was.
    ``model.json`` itself is rewritten only for ``files``; anything ``write``
    puts there is overwritten from the original.

    Parameters
    ----------
    folder : path
        A saved model folder (holding ``model.json``).
    write : callable
        ``write(staging)`` writes the new files into the staging folder.
    inputs : tuple of paths
        Folders the command reads (e.g. ``--runs``): refused if ``folder`` is or holds one.

    Returns
    -------
    dict
        The rewritten ``model.json``.

    Examples
    --------
    >>> replace_model_files("models/lstm", lambda tmp: (tmp / "notes.txt").write_text("hi"))  # doctest: +SKIP
    """
    src = Path(folder)
    read_model_doc(src)  # kind, format and every checksum, before anything is copied
    original = read_json(src / MODEL_FILE)
    with atomic_dir(src, force=True, marker=MODEL_FILE, option="--model", inputs=inputs) as tmp:
        for f in sorted(src.rglob("*")):
            dest = tmp / f.relative_to(src)
            if f.is_dir():
                dest.mkdir(parents=True, exist_ok=True)
            elif f.is_file():
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, dest)
        write(tmp)
        doc = dict(original)
        doc["files"] = _checksums(tmp)
        write_json(tmp / MODEL_FILE, doc, force=True)
    return doc


def _version_tuple(text: Any) -> tuple[int, ...]:
    parts = []
    for piece in str(text).split("."):
        digits = "".join(ch for ch in piece if ch.isdigit())
        parts.append(int(digits) if digits else 0)
    return tuple(parts)


def read_model_doc(folder: str | Path, expected_kind: str | None = None) -> dict[str, Any]:
    """Read and check ``model.json``: kind, format version, channel list and file checksums.

    Format rule: this software writes format :data:`FORMAT_VERSION` and reads
    formats ``1`` to it. A newer format is refused (upgrade roadsurface); a
    format-1 model (before checksums and the sample period were recorded) is
    read with a warning, its sample period taken as the thesis's 0.1 s.
    """
    path = Path(folder) / MODEL_FILE
    if Path(folder).is_file():
        raise ModelFileError(f"{folder}: is a file, not a saved model folder")
    if not path.exists():
        raise ModelFileError(f"{folder}: not a saved model (no {MODEL_FILE})")
    try:
        doc = read_json(path)
    except ValueError as exc:
        raise ModelFileError(str(exc)) from None
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot be read ({exc.strerror})") from None
    if not isinstance(doc, dict):
        raise ModelFileError(f"{path}: must hold a JSON object, got {type(doc).__name__}")
    if not isinstance(doc.get("kind"), str):
        raise ModelFileError(f"{path}: has no 'kind' (a string naming the model class)")
    fv = doc.get("format_version")
    if not isinstance(fv, int) or isinstance(fv, bool):
        raise ModelFileError(f"{path}: 'format_version' must be an integer, got {fv!r}")
    written_by = doc.get("software_version", "an unknown version")
    if fv > FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: model format {fv}, written by roadsurface {written_by}; this roadsurface "
            f"{__version__} reads formats {MIN_FORMAT_VERSION}-{FORMAT_VERSION}: upgrade roadsurface"
        )
    if fv < MIN_FORMAT_VERSION:
        raise ModelFileError(f"{path}: model format {fv} is older than any this software reads")
    if fv < FORMAT_VERSION:
        warn(f"{path}: model format {fv} (roadsurface {written_by}) records no checksums and no sample "
             f"period; read with the thesis's {LEGACY_SAMPLE_PERIOD_S} s assumed. Train it again to upgrade.")
        doc.setdefault("sample_period_s", LEGACY_SAMPLE_PERIOD_S)
    elif _version_tuple(written_by) > _version_tuple(__version__):
        warn(f"{path}: written by a newer roadsurface ({written_by}, this is {__version__}); "
             f"read as model format {fv}")
    if expected_kind is not None and doc["kind"] != expected_kind:
        raise ModelFileError(f"{path}: holds a {doc['kind']!r} model, expected {expected_kind!r}")
    if fv >= 2:
        verify_files(Path(folder), doc)
    return doc


def verify_files(folder: Path, doc: Mapping[str, Any]) -> None:
    """Check every file listed in ``doc["files"]`` against its recorded SHA-256."""
    files = doc.get("files")
    where = folder / MODEL_FILE
    if not isinstance(files, dict) or not files:
        raise ModelFileError(f"{where}: has no 'files' list of checksums")
    for name, entry in files.items():
        f = folder / str(name)
        if not isinstance(entry, dict) or not isinstance(entry.get("sha256"), str):
            raise ModelFileError(f"{where}: files[{name!r}] must be an object with a 'sha256' string")
        if ".." in Path(str(name)).parts or Path(str(name)).is_absolute():
            raise ModelFileError(f"{where}: files[{name!r}] points outside the model folder")
        if not f.is_file():
            raise ModelFileError(f"{f}: missing (listed in {MODEL_FILE})")
        if sha256_file(f) != entry["sha256"]:
            raise ModelFileError(
                f"{f}: changed since the model was saved (SHA-256 differs from {MODEL_FILE}): "
                "the file is corrupt or was edited"
            )


def check_channels(doc: dict[str, Any], expected: list[str] | tuple[str, ...], where: str | Path) -> None:
    """Raise :class:`ModelFileError` unless the saved channel list equals ``expected``."""
    if list(doc.get("channels") or []) != list(expected):
        raise ModelFileError(
            f"{where}: model was trained on channels {doc.get('channels')}, expected {list(expected)}"
        )


def check_config(doc: Mapping[str, Any], cls: type, where: str | Path) -> None:
    """Check ``doc["config"]`` against ``cls``'s ``__init__`` parameters by name.

    Unknown keys (a model from another version) and missing keys (loading
    would fill in today's defaults, silently changing the model) are refused,
    naming them. Parameters a class stores outside ``config`` are listed in
    its ``_config_excluded`` attribute.
    """
    config = doc.get("config")
    if not isinstance(config, dict):
        raise ModelFileError(f"{where}: 'config' must be an object of hyper-parameters, got {config!r}")
    get_names = getattr(cls, "_get_param_names", None)
    if get_names is None:
        return
    known = set(get_names())
    excluded = set(getattr(cls, "_config_excluded", ()))
    unknown = sorted(set(config) - known)
    missing = sorted(known - excluded - set(config))
    written_by = doc.get("software_version", "an unknown version")
    if unknown:
        raise ModelFileError(
            f"{where}: unknown config keys {unknown} for {cls.__name__} (written by roadsurface "
            f"{written_by}, this is {__version__})"
        )
    if missing:
        raise ModelFileError(
            f"{where}: missing config keys {missing} for {cls.__name__} (written by roadsurface "
            f"{written_by}, this is {__version__}); defaults are not filled in"
        )


def load_model(folder: str | Path) -> Any:
    """Load any registered model saved with :func:`save_model` (checksums and config checked)."""
    doc = read_model_doc(folder)
    cls = _REGISTRY.get(doc["kind"])
    if cls is None and doc["kind"] in KIND_MODULES:
        # import only the module of this kind (loading Nadaraya-Watson never imports PyTorch)
        importlib.import_module(f"{__package__}.{KIND_MODULES[doc['kind']]}")
        cls = _REGISTRY.get(doc["kind"])
    if cls is None:
        raise ModelFileError(f"{folder}: unknown model kind {doc['kind']!r}")
    check_config(doc, cls, Path(folder) / MODEL_FILE)
    try:
        return cls._from_saved(Path(folder), doc)  # type: ignore[attr-defined]
    except ModelFileError:
        raise
    except (KeyError, ValueError, OSError, TypeError, AttributeError, IndexError) as exc:
        raise ModelFileError(f"{folder}: corrupt model files ({type(exc).__name__}: {exc})") from None


def save_npz(path: Path, **arrays: np.ndarray) -> None:
    """Write arrays to ``.npz`` (no object arrays: they would need pickle)."""
    write_npz(path, arrays, force=True)


def load_npz(path: Path, sha256: str | None = None) -> dict[str, np.ndarray]:
    """Read an ``.npz`` written by :func:`save_npz`, with ``allow_pickle=False`` (checked against ``sha256``)."""
    try:
        return read_npz(path, sha256=sha256)
    except (FileNotFoundError, ValueError) as exc:
        raise ModelFileError(str(exc)) from None


def labels_to_json(classes: np.ndarray) -> list[Any]:
    """Class labels as JSON values (int, float, str or bool)."""
    out = []
    for c in classes:
        v = c.item() if isinstance(c, np.generic) else c
        if not isinstance(v, (int, float, str, bool)):
            raise ValueError(f"class label {v!r} cannot be saved: labels must be numbers, strings or booleans")
        out.append(v)
    return out


def labels_from_json(values: list[Any]) -> np.ndarray:
    """Inverse of :func:`labels_to_json`: int64 for integer labels (as every saved surface model)."""
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    return np.array(values)
