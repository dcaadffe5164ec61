"""Saving and loading models without pickle.

A saved model is a folder:

* ``model.json`` - ``{"kind": ..., "format_version": 1, "software_version": ...,
  "channels": [...], "config": {...}, ...}``: the estimator's class (by a
  registered *kind* name, never an import path), its ``__init__``
  hyper-parameters and anything else JSON can hold;
* array files beside it: ``.safetensors`` (torch or NumPy tensors) or ``.npz``
  read with ``allow_pickle=False``.

Loading reads JSON and plain arrays only, so a model file cannot run code.
:func:`load_model` dispatches on ``kind`` to the class registered with
:func:`register_model`; each class implements ``_save_arrays(folder)`` and
``_from_saved(folder, doc)`` and ``_model_doc()``. ``_from_saved`` should
call :func:`check_channels` with the inputs it expects (the 15 channels of
Table 5.1 by default; the pendulum models their own three).
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from .. import __version__
from .._io import OutputExistsError, read_json, read_npz, write_json, write_npz
from ..data.channels import CHANNEL_NAMES

MODEL_FILE = "model.json"
FORMAT_VERSION = 1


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


def save_model(model: Any, folder: str | Path, force: bool = False) -> int:
    """Save ``model`` into ``folder`` atomically; return its storage size in bytes.

    The model is written to a temporary folder beside ``folder`` and renamed
    into place, so a crash leaves an earlier saved model intact. An existing
    ``folder`` is replaced only with ``force``.
    """
    dest = Path(folder)
    if dest.exists() and not force:
        raise OutputExistsError(f"{dest} exists; pass --force (force=True) to overwrite it")
    kind = getattr(type(model), "_model_kind", None)
    if kind is None:
        raise TypeError(f"{type(model).__name__} is not a registered model class")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        doc = {
            "kind": kind,
            "format_version": FORMAT_VERSION,
            "software_version": __version__,
            "channels": list(CHANNEL_NAMES),  # a model may override with its own inputs
            **model._model_doc(),
        }
        model._save_arrays(tmp)
        write_json(tmp / MODEL_FILE, doc, force=True)
        if dest.exists():
            old = dest.with_name(f".{dest.name}.old")
            if old.exists():
                shutil.rmtree(old)
            dest.rename(old)
            tmp.rename(dest)
            shutil.rmtree(old)
        else:
            tmp.rename(dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return folder_size(dest)


def read_model_doc(folder: str | Path, expected_kind: str | None = None) -> dict[str, Any]:
    """Read and check ``model.json``: kind, format version and channel list."""
    path = Path(folder) / MODEL_FILE
    if not path.exists():
        raise ModelFileError(f"{folder}: not a saved model (no {MODEL_FILE})")
    try:
        doc = read_json(path)
    except ValueError as exc:
        raise ModelFileError(str(exc)) from None
    if not isinstance(doc, dict) or "kind" not in doc:
        raise ModelFileError(f"{path}: has no 'kind'")
    if doc.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: format version {doc.get('format_version')!r}, this software reads {FORMAT_VERSION}"
        )
    if expected_kind is not None and doc["kind"] != expected_kind:
        raise ModelFileError(f"{path}: holds a {doc['kind']!r} model, expected {expected_kind!r}")
    return doc


def check_channels(doc: dict[str, Any], expected: list[str] | tuple[str, ...], where: str | Path) -> None:
    """Raise :class:`ModelFileError` unless the saved channel list equals ``expected``."""
    if list(doc.get("channels") or []) != list(expected):
        raise ModelFileError(
            f"{where}: model was trained on channels {doc.get('channels')}, expected {list(expected)}"
        )


def load_model(folder: str | Path) -> Any:
    """Load any registered model saved with :func:`save_model`."""
    doc = read_model_doc(folder)
    cls = _REGISTRY.get(doc["kind"])
    if cls is None:
        # Import the model modules so that their classes register themselves.
        from . import _registry_imports  # noqa: F401

        cls = _REGISTRY.get(doc["kind"])
    if cls is None:
        raise ModelFileError(f"{folder}: unknown model kind {doc['kind']!r}")
    try:
        return cls._from_saved(Path(folder), doc)  # type: ignore[attr-defined]
    except ModelFileError:
        raise
    except (KeyError, ValueError, OSError, TypeError) as exc:
        raise ModelFileError(f"{folder}: corrupt model files ({type(exc).__name__}: {exc})") from None


def save_npz(path: Path, **arrays: np.ndarray) -> None:
    """Write arrays to ``.npz`` (no object arrays: they would need pickle)."""
    write_npz(path, arrays, force=True)


def load_npz(path: Path) -> dict[str, np.ndarray]:
    """Read an ``.npz`` written by :func:`save_npz`, with ``allow_pickle=False``."""
    try:
        return read_npz(path)
    except (FileNotFoundError, ValueError) as exc:
        raise ModelFileError(str(exc)) from None
