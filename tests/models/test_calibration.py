"""Calibration: temperature scaling against theory, calibration.json, train / calibrate store it atomically."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from roadsurface.models.calibration import (
    CALIBRATION_FILE,
    TEMPERATURE_BOUNDS,
    Calibration,
    apply_temperature,
    class_prior,
    fit_calibration,
    load_calibration,
    negative_log_likelihood,
    save_calibration,
    surface_proba,
)
from roadsurface.models.persistence import ModelFileError, read_model_doc, replace_model_files


def _softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def test_temperature_scaling_matches_the_formula_and_keeps_the_argmax():
    p = np.array([[0.7, 0.2, 0.1], [0.1, 0.3, 0.6], [np.nan] * 3])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an all-NaN row must not warn
        q = apply_temperature(p, 2.0)
    expected = np.sqrt(p[:2]) / np.sqrt(p[:2]).sum(axis=1, keepdims=True)  # p^(1/T) renormalised
    np.testing.assert_allclose(q[:2], expected, rtol=1e-12)
    assert np.isnan(q[2]).all()
    np.testing.assert_array_equal(q[:2].argmax(axis=1), p[:2].argmax(axis=1))
    # a one-hot output: top probability 1 / (1 + 2 eps^(1/T)) with eps = 1e-6
    top = apply_temperature([[1.0, 0.0, 0.0]], 3.0)[0, 0]
    assert top == pytest.approx(1 / (1 + 2 * 1e-6 ** (1 / 3)), rel=1e-12)
    with pytest.raises(ValueError, match="temperature"):
        apply_temperature(p, 0.0)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        apply_temperature([[0.5, 0.5]], 1.0)


def test_fit_recovers_the_temperature_that_generated_the_labels():
    rng = np.random.default_rng(1)
    logits = rng.normal(0.0, 3.0, size=(6000, 3))
    true_t = 2.5  # labels drawn from softmax(logits / 2.5): the model softmax(logits) is over-confident
    truth = _softmax(logits / true_t)
    y = (rng.random(6000)[:, None] > np.cumsum(truth, axis=1)).sum(axis=1)
    cal = fit_calibration(_softmax(logits), y, prior=(0.2, 0.3, 0.5))
    assert cal.method == "temperature" and cal.temperature == pytest.approx(true_t, rel=0.08)
    assert cal.nll_after < cal.nll_before
    assert cal.nll_before == pytest.approx(negative_log_likelihood(_softmax(logits), y))
    assert cal.nll_after == pytest.approx(negative_log_likelihood(cal.transform(_softmax(logits)), y))
    assert cal.class_prior == (0.2, 0.3, 0.5) and cal.n_windows == 6000
    # under-confident: T < 1 sharpens
    y2 = _softmax(logits * 2.0).argmax(axis=1)
    assert fit_calibration(_softmax(logits * 0.3), y2).temperature < 1.0


def test_fit_leaves_out_nan_rows_and_keeps_t_one_on_a_flat_optimum():
    p = np.eye(3)[[0, 1, 2, 0]].astype(float)
    p = np.vstack([p, [[np.nan] * 3]])
    cal = fit_calibration(p, [0, 1, 2, 0, 1])
    assert cal.n_windows == 4 and cal.temperature == 1.0  # all right and sure: nothing to correct
    assert not cal.at_bound
    wrong = fit_calibration(np.eye(3)[[1, 2, 0]], [0, 1, 2])  # always sure, always wrong: as flat as allowed
    assert wrong.at_bound and wrong.temperature == pytest.approx(TEMPERATURE_BOUNDS[1], rel=1e-3)
    none = fit_calibration(np.full((2, 3), np.nan), [0, 1])
    assert none.method == "none" and none.n_windows == 0
    np.testing.assert_array_equal(none.transform([[0.2, 0.3, 0.5]]), [[0.2, 0.3, 0.5]])
    with pytest.raises(ValueError, match="one label per row"):
        fit_calibration(np.full((2, 3), 1 / 3), [0])


def test_class_prior_and_calibration_file_round_trip(tmp_path):
    assert class_prior([0, 0, 1, 2, 2, 2, 2, 2]) == (0.25, 0.125, 0.625)
    assert class_prior([]) == (1 / 3, 1 / 3, 1 / 3)
    cal = Calibration("temperature", 1.7, (0.5, 0.25, 0.25), 40, 0.9, 0.6, ("run_a", "run_b"), "test")
    path = save_calibration(tmp_path, cal)
    assert path == tmp_path / CALIBRATION_FILE and load_calibration(tmp_path) == cal
    assert load_calibration(tmp_path / "nothing") is None
    path.write_text(json.dumps({**cal.to_dict(), "colour": "red"}))
    with pytest.raises(ValueError, match=rf"{CALIBRATION_FILE}: unknown keys \['colour'\]"):
        load_calibration(tmp_path)
    path.write_text(json.dumps({**cal.to_dict(), "class_prior": [0.5, 0.6, 0.1]}))
    with pytest.raises(ValueError, match="class_prior must be 3 shares summing to 1"):
        load_calibration(tmp_path)
    path.write_text(json.dumps({**cal.to_dict(), "temperature": -1}))
    with pytest.raises(ValueError, match=f"{CALIBRATION_FILE}.*temperature must be a positive number"):
        load_calibration(tmp_path)


class _Model:
    def __init__(self, classes, proba):
        self.classes_ = np.asarray(classes)
        self._p = np.asarray(proba, dtype=float)

    def predict_proba(self, X):
        return self._p


def test_surface_proba_maps_columns_by_classes():
    X = np.zeros((2, 10, 15))
    p = surface_proba(_Model([0, 2], [[0.25, 0.75], [np.nan, np.nan]]), X)
    np.testing.assert_array_equal(p[0], [0.25, 0.0, 0.75])
    assert np.isnan(p[1]).all()
    named = surface_proba(_Model(["dry", "ice", "wet"], [[0.5, 0.3, 0.2]] * 2), X)
    np.testing.assert_array_equal(named[0], [0.3, 0.2, 0.5])
    assert surface_proba(_Model(["a", "b", "c"], [[0.5, 0.3, 0.2]] * 2), X) is None
    assert surface_proba(_Model([0, 1, 5], [[0.5, 0.3, 0.2]] * 2), X) is None
    assert surface_proba(object(), X) is None


def _nw_folder(tmp_path: Path) -> Path:
    from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier
    from roadsurface.models.persistence import save_model

    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 10, 15)).astype(np.float32)
    model = NadarayaWatsonClassifier(bandwidth=1.0, n_neighbors=5).fit(X, rng.integers(0, 3, 60))
    save_model(model, tmp_path / "m", extra_files=lambda tmp: (tmp / "training_run.json").write_text("{}"))
    return tmp_path / "m"


def test_replace_model_files_rechecksums_and_an_interrupted_write_leaves_the_old_folder(tmp_path):
    folder = _nw_folder(tmp_path)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    doc = replace_model_files(folder, lambda tmp: save_calibration(tmp, Calibration(temperature=2.0)))
    assert CALIBRATION_FILE in doc["files"] and "model.json" not in doc["files"]
    assert read_model_doc(folder)["files"] == doc["files"]  # verifies every checksum
    assert load_calibration(folder).temperature == 2.0
    assert all((folder / n).read_bytes() == b for n, b in before.items() if n != "model.json")

    state = {p.name: p.read_bytes() for p in folder.iterdir()}

    def crash(tmp: Path) -> None:
        save_calibration(tmp, Calibration(temperature=5.0))
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        replace_model_files(folder, crash)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == state
    assert [p.name for p in tmp_path.iterdir()] == ["m"]  # no staging folder left
    (folder / CALIBRATION_FILE).write_text("{}")  # edited by hand: refused, never re-checksummed
    with pytest.raises(ModelFileError, match="changed since the model was saved"):
        replace_model_files(folder, lambda tmp: None)


@pytest.fixture
def run_dir(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("eval_conftest", Path(__file__).parents[1] / "evaluation" / "conftest.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from roadsurface.data.run_folders import write_runs

    write_runs([mod.scenario_run(s, noise=8.0) for s in mod.tiny_catalog()], tmp_path / "runs")
    return tmp_path / "runs"


def test_train_stores_calibration_and_calibrate_replaces_it(tmp_path, run_dir):
    from roadsurface.cli import app

    runner = CliRunner()
    model = tmp_path / "nw"
    r = runner.invoke(app, ["train", "--model", "nw", "--runs", str(run_dir), "--out", str(model), "--no-progress"])
    assert r.exit_code == 0, r.output
    rec = json.loads((model / "training_run.json").read_text())
    cal = load_calibration(model)
    assert CALIBRATION_FILE in json.loads((model / "model.json").read_text())["files"]
    assert rec["calibration"]["temperature"] == cal.temperature and cal.run_ids == tuple(rec["val_run_ids"])
    # noisy runs: Nadaraya-Watson's kernel shares are over-confident, softened by T > 1
    assert cal.temperature > 1 and rec["calibration"]["nll_after"] < rec["calibration"]["nll_before"]
    assert rec["calibration"]["ece_after"] < rec["calibration"]["ece_before"]
    assert f"temperature {cal.temperature:.3g}" in r.output
    assert cal.class_prior == pytest.approx(rec["calibration"]["class_prior"])

    r = runner.invoke(app, ["calibrate", "--model", str(model), "--runs", str(run_dir), "--split", "all"])
    assert r.exit_code == 2 and "were used to train the model" in r.output
    r = runner.invoke(app, ["calibrate", "--model", str(model), "--runs", str(run_dir), "--split", "test"])
    assert r.exit_code == 0, r.output
    assert "calibrating on 3 test run(s)" in r.output and "previous calibration" in r.output
    new = load_calibration(model)
    assert new.n_windows == 63 and len(new.run_ids) == 3 and new.source.endswith("--split test")
    assert new.class_prior == cal.class_prior  # the training windows' prior is kept
    rec = json.loads((model / "training_run.json").read_text())
    assert rec["calibration"]["temperature"] == new.temperature and rec["calibration"]["replaced"]["temperature"] == cal.temperature
    read_model_doc(model)  # every checksum still holds

    r = runner.invoke(app, ["train", "--model", "nw", "--runs", str(run_dir), "--out", str(tmp_path / "noval"),
                            "--val-fraction", "0", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "noval" / CALIBRATION_FILE).exists()
    rec = json.loads((tmp_path / "noval" / "training_run.json").read_text())
    assert rec["calibration"] == {"file": None, "reason": "no validation windows", "class_prior": rec["calibration"]["class_prior"]}
    r = runner.invoke(app, ["calibrate", "--model", str(tmp_path / "noval"), "--runs", str(run_dir)])
    assert r.exit_code == 2 and "lists no validation runs" in r.output
