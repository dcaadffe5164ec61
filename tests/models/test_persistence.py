"""Model folders: JSON + arrays, atomic replacement, no pickle, clear errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from roadsurface._io import OutputExistsError
from roadsurface.models.persistence import (
    ModelFileError,
    check_channels,
    folder_size,
    load_model,
    load_npz,
    register_model,
    save_model,
    save_npz,
)


@register_model("test_constant")
class ConstantModel:
    """A model that predicts a stored vector (test double for the registry)."""

    def __init__(self, value: float = 0.0) -> None:
        self.value = value

    def fit(self, X: np.ndarray) -> ConstantModel:
        self.mean_ = np.asarray(X, dtype=np.float64).mean(axis=0) + self.value
        return self

    def _model_doc(self) -> dict[str, Any]:
        return {"config": {"value": self.value}}

    def _save_arrays(self, folder: Path) -> None:
        save_npz(folder / "arrays.npz", mean=self.mean_)

    @classmethod
    def _from_saved(cls, folder: Path, doc: dict[str, Any]) -> ConstantModel:
        from roadsurface.data.channels import CHANNEL_NAMES

        check_channels(doc, CHANNEL_NAMES, folder)
        m = cls(**doc["config"])
        m.mean_ = load_npz(folder / "arrays.npz")["mean"]
        return m


def test_save_load_round_trip_and_size(tmp_path):
    m = ConstantModel(1.5).fit(np.arange(6.0).reshape(3, 2))
    size = save_model(m, tmp_path / "m")
    assert size == folder_size(tmp_path / "m") > 0
    back = load_model(tmp_path / "m")
    assert isinstance(back, ConstantModel) and back.value == 1.5
    np.testing.assert_array_equal(back.mean_, m.mean_)


def test_existing_folder_needs_force_and_is_replaced_whole(tmp_path):
    save_model(ConstantModel(1.0).fit(np.zeros((2, 2))), tmp_path / "m")
    with pytest.raises(OutputExistsError):
        save_model(ConstantModel(2.0).fit(np.zeros((2, 2))), tmp_path / "m")
    assert load_model(tmp_path / "m").value == 1.0
    save_model(ConstantModel(2.0).fit(np.zeros((2, 2))), tmp_path / "m", force=True)
    assert load_model(tmp_path / "m").value == 2.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]  # no temporary folders left


def test_corrupt_and_mismatched_files_give_clear_errors(tmp_path):
    save_model(ConstantModel().fit(np.zeros((2, 2))), tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    with pytest.raises(ModelFileError, match="no model.json"):
        load_model(tmp_path / "nothing")
    (tmp_path / "m" / "model.json").write_text(json.dumps({**doc, "kind": "martian"}))
    with pytest.raises(ModelFileError, match="unknown model kind 'martian'"):
        load_model(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps({**doc, "channels": ["a", "b"]}))
    with pytest.raises(ModelFileError, match="channels"):
        load_model(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps({**doc, "format_version": 99}))
    with pytest.raises(ModelFileError, match="format version"):
        load_model(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps(doc))
    (tmp_path / "m" / "arrays.npz").write_bytes(b"garbage")
    with pytest.raises(ModelFileError, match="arrays.npz"):
        load_model(tmp_path / "m")


def test_object_arrays_are_refused_so_loading_never_needs_pickle(tmp_path):
    with pytest.raises(TypeError, match="dtype object"):
        save_npz(tmp_path / "x.npz", names=np.array(["a", None], dtype=object))
