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
    with pytest.raises(ModelFileError, match="model format 99.*upgrade roadsurface"):
        load_model(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps({**doc, "format_version": "1"}))
    with pytest.raises(ModelFileError, match="'format_version' must be an integer, got '1'"):
        load_model(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps([1, 2]))
    with pytest.raises(ModelFileError, match="must hold a JSON object"):
        load_model(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text(json.dumps(doc))
    (tmp_path / "m" / "arrays.npz").write_bytes(b"garbage")
    with pytest.raises(ModelFileError, match="arrays.npz: changed since the model was saved"):
        load_model(tmp_path / "m")


@pytest.mark.parametrize("damage", ["truncate", "flip", "delete"])
def test_every_array_file_is_checksummed(tmp_path, damage):
    """A truncated or bit-flipped array file is named, never a zipfile traceback (issue 11)."""
    save_model(ConstantModel().fit(np.arange(40.0).reshape(20, 2)), tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert set(doc["files"]) == {"arrays.npz"} and len(doc["files"]["arrays.npz"]["sha256"]) == 64
    f = tmp_path / "m" / "arrays.npz"
    raw = bytearray(f.read_bytes())
    if damage == "truncate":
        f.write_bytes(bytes(raw[: len(raw) // 2]))
    elif damage == "flip":
        raw[len(raw) // 2] ^= 0x10
        f.write_bytes(bytes(raw))
    else:
        f.unlink()
    with pytest.raises(ModelFileError, match=r"arrays\.npz: (changed since the model was saved|missing)"):
        load_model(tmp_path / "m")


def test_truncated_npz_without_checksum_is_a_named_error(tmp_path):
    """Format-1 models had no checksums: the reader itself must still name the file."""
    save_npz(tmp_path / "a.npz", x=np.arange(1000.0))
    raw = (tmp_path / "a.npz").read_bytes()
    (tmp_path / "a.npz").write_bytes(raw[:300])
    with pytest.raises(ModelFileError, match=r"a\.npz: not a readable"):
        load_npz(tmp_path / "a.npz")


def test_format_1_models_are_read_by_rule_with_a_warning(tmp_path):
    from roadsurface._warn import RoadsurfaceWarning
    from roadsurface.models.persistence import read_model_doc

    save_model(ConstantModel(3.0).fit(np.zeros((2, 2))), tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    old = {k: v for k, v in doc.items() if k not in ("files", "sample_period_s")}
    (tmp_path / "m" / "model.json").write_text(json.dumps({**old, "format_version": 1}))
    with pytest.warns(RoadsurfaceWarning, match="model format 1"):
        assert read_model_doc(tmp_path / "m")["sample_period_s"] == 0.1
    with pytest.warns(RoadsurfaceWarning):
        assert load_model(tmp_path / "m").value == 3.0


def test_model_files_record_period_window_and_version(tmp_path):
    from roadsurface import __version__

    save_model(ConstantModel().fit(np.zeros((2, 2))), tmp_path / "m", meta={"sample_period_s": 0.1, "window": 10})
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert (doc["sample_period_s"], doc["window"], doc["software_version"]) == (0.1, 10, __version__)


def test_unknown_or_missing_config_keys_are_named(tmp_path):
    from roadsurface.models.neighbors.knn import KNNClassifier

    rng = np.random.default_rng(0)
    X = rng.normal(size=(30, 10, 15))
    y = rng.integers(0, 3, 30)
    KNNClassifier(n_neighbors=3).fit(X, y).save(tmp_path / "knn")
    path = tmp_path / "knn" / "model.json"
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "config": {**doc["config"], "metric": "cosine"}}))
    with pytest.raises(ModelFileError, match=r"unknown config keys \['metric'\] for KNNClassifier"):
        load_model(tmp_path / "knn")
    cfg = dict(doc["config"])
    cfg.pop("n_neighbors")
    path.write_text(json.dumps({**doc, "config": cfg}))
    with pytest.raises(ModelFileError, match=r"missing config keys \['n_neighbors'\].*not filled in"):
        load_model(tmp_path / "knn")


def test_force_replaces_only_a_model_folder_and_never_an_input(tmp_path):
    from roadsurface._io import OutputLocationError

    precious = tmp_path / "precious"
    (precious / "sub").mkdir(parents=True)
    (precious / "thesis.tex").write_text("my draft")
    with pytest.raises(OutputLocationError, match="did not write there"):
        save_model(ConstantModel().fit(np.zeros((2, 2))), precious, force=True)
    assert (precious / "thesis.tex").read_text() == "my draft" and (precious / "sub").is_dir()
    runs = tmp_path / "runs"
    runs.mkdir()
    with pytest.raises(OutputLocationError, match="is, or holds, the input"):
        save_model(ConstantModel().fit(np.zeros((2, 2))), runs, force=True, inputs=(runs,))
    with pytest.raises(OutputLocationError, match="is, or holds, the input"):
        save_model(ConstantModel().fit(np.zeros((2, 2))), tmp_path, force=True, inputs=(runs,))
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputLocationError, match="is a file"):
        save_model(ConstantModel().fit(np.zeros((2, 2))), tmp_path / "afile", force=True)
    assert (tmp_path / "afile").read_text() == "x"


def test_a_crash_while_saving_keeps_the_earlier_model(tmp_path):
    save_model(ConstantModel(1.0).fit(np.zeros((2, 2))), tmp_path / "m")

    def boom(folder: Path) -> None:
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        save_model(ConstantModel(2.0).fit(np.zeros((2, 2))), tmp_path / "m", force=True, extra_files=boom)
    assert load_model(tmp_path / "m").value == 1.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]


def test_object_arrays_are_refused_so_loading_never_needs_pickle(tmp_path):
    with pytest.raises(TypeError, match="dtype object"):
        save_npz(tmp_path / "x.npz", names=np.array(["a", None], dtype=object))


def test_every_registered_kind_is_in_the_static_table():
    import importlib

    from roadsurface.models import persistence

    for module in set(persistence.KIND_MODULES.values()):
        importlib.import_module(f"roadsurface.models.{module}")
    real = {k for k, cls in persistence._REGISTRY.items() if cls.__module__.startswith("roadsurface.models.")}
    assert real == set(persistence.KIND_MODULES)


def test_loading_nadaraya_watson_does_not_import_torch(tmp_path):
    import subprocess
    import sys

    from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier

    rng = np.random.default_rng(0)
    NadarayaWatsonClassifier().fit(rng.normal(size=(20, 10, 15)), rng.integers(0, 3, 20),
                                   mu=rng.uniform(0.1, 0.9, 20)).save(tmp_path / "nw")
    code = ("import sys; from roadsurface.models import load_model; "
            f"m = load_model({str(tmp_path / 'nw')!r}); print(type(m).__name__, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["NadarayaWatsonClassifier", "False"], out.stderr
