"""A saved model folder loaded whole: the model, its normaliser, ``model.json``, record and calibration.

A model folder (:mod:`.persistence`) holds ``model.json`` (kind, config,
checksums, ``sample_period_s`` and ``window`` of the training data), the
model's arrays, ``normaliser.json`` (unless the model keeps its normaliser
itself), ``training_run.json`` (what it was trained on; optional) and
``calibration.json`` (:mod:`.calibration`; optional). :func:`load_bundle` reads
all of them in one place so that every user of a saved model (the workflows,
:mod:`roadsurface.online`) loads it the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._io import read_json
from ..data.windows import Normaliser
from .calibration import Calibration, load_calibration
from .persistence import load_model, read_model_doc

NORMALISER_FILE = "normaliser.json"
"""File name of a model's normaliser inside its folder."""

TRAINING_RECORD = "training_run.json"
"""File name of a model's training record inside its folder."""


@dataclass
class ModelBundle:
    """Everything a model folder holds.

    Attributes
    ----------
    model : estimator
        The loaded model (:func:`~.persistence.load_model`).
    normaliser : Normaliser
        The normalisation its windows went through (SI samples in).
    doc : dict
        ``model.json`` (checked: kind, format, checksums).
    record : dict
        ``training_run.json``, or ``{}`` when the folder has none.
    calibration : Calibration or None
        ``calibration.json``, or None when the folder has none (or it was not asked for).
    folder : Path
        Where it was loaded from.
    """

    model: Any
    normaliser: Normaliser
    doc: dict[str, Any]
    record: dict[str, Any]
    calibration: Calibration | None
    folder: Path

    def as_tuple(self) -> tuple[Any, Normaliser, dict[str, Any], dict[str, Any]]:
        """``(model, normaliser, doc, record)``: what ``workflows.fitting.load_saved`` returns."""
        return self.model, self.normaliser, self.doc, self.record


def load_bundle(folder: str | Path, calibration: bool = True) -> ModelBundle:
    """Load a model folder: model, normaliser, ``model.json``, training record and calibration.

    Parameters
    ----------
    folder : path
        A folder written by :func:`~.persistence.save_model` (e.g. by ``roadsurface train``).
    calibration : bool, default True
        Read ``calibration.json`` when present; False leaves
        :attr:`ModelBundle.calibration` None without reading it.

    Returns
    -------
    ModelBundle

    Raises
    ------
    ModelFileError
        ``model.json`` or a model file is missing, corrupt or of another version.
    FileNotFoundError
        The model keeps no normaliser and the folder has no ``normaliser.json``.
    ValueError
        ``normaliser.json``, ``training_run.json`` or ``calibration.json`` is not valid
        (naming the file).

    Examples
    --------
    >>> b = load_bundle("models/nw")                           # doctest: +SKIP
    >>> b.doc["window"], b.calibration is not None             # doctest: +SKIP
    (10, True)
    """
    path = Path(folder)
    doc = read_model_doc(path)
    model = load_model(path)
    norm = getattr(model, "normaliser", None)
    if not isinstance(norm, Normaliser):
        npath = path / NORMALISER_FILE
        if not npath.exists():
            raise FileNotFoundError(f"{path}: no {NORMALISER_FILE}; the windows' normalisation is unknown")
        norm = Normaliser.load(npath)
    rec_path = path / TRAINING_RECORD
    record: dict[str, Any] = {}
    if rec_path.exists():
        raw = read_json(rec_path)
        if not isinstance(raw, dict):
            raise ValueError(f"{rec_path}: must hold a JSON object, got {type(raw).__name__}")
        record = dict(raw)
    cal = load_calibration(path) if calibration else None
    return ModelBundle(model, norm, doc, record, cal, path)
