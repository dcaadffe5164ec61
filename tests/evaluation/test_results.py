"""results.json: built from prediction arrays, validated, written atomically, never clobbered."""

from __future__ import annotations

import json

import numpy as np
import pytest

from roadsurface._io import OutputExistsError
from roadsurface.evaluation.results import (
    ModelEvaluation,
    ResultsSchemaError,
    RunInfo,
    build_results,
    load_predictions,
    read_results,
    save_predictions,
    validate_results,
    write_results,
)

MACHINE = {"cpu_model": "test cpu", "usable_cores": 2, "logical_cores": 2}


@pytest.fixture
def doc(synth):
    evs = synth.synthetic_evaluations({"lstm": 0.9, "nadaraya_watson": 0.8, "nadaraya_watson_tuned": 0.85})
    return evs, build_results(evs, synth.thesis_test_infos(), MACHINE, {"preset": "fast"})


def test_runs_and_summary_follow_the_issue_schema(doc):
    evs, d = doc
    validate_results(d)
    assert [r["queries"] for r in d["runs"]] == [321, 241, 491, 191, 131, 121, 61, 291, 106, 191, 61, 369]
    run = d["runs"][0]
    for key in ("run_id", "surface", "maneuver", "target_speed_kmh", "queries"):
        assert key in run
    assert (run["surface"], run["maneuver"], run["target_speed_kmh"]) == ("ice", "increasing_steer", 80.0)
    lstm = run["models"]["lstm"]
    ev = evs[0]
    mask = ev.run_ids == run["run_id"]
    assert lstm["correct"] == int(np.sum(ev.y_pred[mask] == ev.y_true[mask]))
    assert lstm["accuracy"] == pytest.approx(lstm["correct"] / 321)
    assert lstm["mean_predict_seconds"] == pytest.approx(np.nanmean(ev.query_seconds[mask]))
    assert (lstm["thesis_correct"], lstm["thesis_figure"]) == (316, "5.5")
    assert run["models"]["nadaraya_watson_tuned"]["thesis_correct"] == 286
    s = d["summary"]["lstm"]
    for key in ("accuracy", "accuracy_excluding", "train_seconds", "storage_bytes", "mean_predict_seconds"):
        assert key in s
    assert s["correct"] == int(np.sum(ev.y_pred == ev.y_true)) and s["queries"] == 2575
    keep = ~np.isin(ev.run_ids, [r["run_id"] for r in d["runs"] if r["maneuver"] in ("brake_in_turn", "accelerate_and_brake")])
    assert s["queries_excluding"] == 2143 == int(keep.sum())
    assert s["accuracy_excluding"] == pytest.approx(np.mean(ev.y_pred[keep] == ev.y_true[keep]))
    assert s["mean_predict_seconds_batched"] == pytest.approx(0.01 / 2575)
    assert s["timed_queries"] == 1287
    assert s["thesis"]["accuracy"] == 0.9014 and d["summary"]["nadaraya_watson"]["thesis"]["correct"] == 2149
    assert np.asarray(s["confusion_matrix"]).sum() == 2575


def test_schema_errors_name_the_key(doc):
    _, d = doc
    bad = json.loads(json.dumps(d))
    bad["runs"][3]["models"]["lstm"]["correct"] += 1
    with pytest.raises(ResultsSchemaError, match=r"runs\[3\].models.lstm.accuracy"):
        validate_results(bad)
    bad = json.loads(json.dumps(d))
    del bad["summary"]["nadaraya_watson"]["storage_bytes"]
    with pytest.raises(ResultsSchemaError, match="summary.nadaraya_watson: missing key 'storage_bytes'"):
        validate_results(bad)
    bad = json.loads(json.dumps(d))
    bad["summary"]["lstm"]["correct"] -= 1
    with pytest.raises(ResultsSchemaError, match="do not add up"):
        validate_results(bad)


def test_write_is_atomic_and_refuses_to_overwrite(tmp_path, doc):
    evs, d = doc
    path = tmp_path / "results.json"
    write_results(path, d)
    assert read_results(path)["summary"]["lstm"]["correct"] == d["summary"]["lstm"]["correct"]
    with pytest.raises(OutputExistsError):
        write_results(path, d)
    bad = dict(d, runs="nope")
    with pytest.raises(ResultsSchemaError):
        write_results(path, bad, force=True)
    assert read_results(path) == json.loads(path.read_text())  # the good file survived
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # no temporary left behind
    save_predictions(tmp_path / "p.npz", evs)
    arr = load_predictions(tmp_path / "p.npz")
    np.testing.assert_array_equal(arr["lstm/y_pred"], evs[0].y_pred)
    np.testing.assert_array_equal(arr["run_ids"], evs[0].run_ids)
    assert arr["models"].tolist() == ["lstm", "nadaraya_watson", "nadaraya_watson_tuned"]


def test_models_on_different_queries_are_refused():
    a = ModelEvaluation("lstm", "lstm", [0, 1], [0, 1], ["r", "r"], [1e-3, 1e-3], 1e-3)
    b = ModelEvaluation("nw", "nw", [0, 0], [0, 1], ["r", "r"], [1e-3, 1e-3], 1e-3)
    with pytest.raises(ValueError, match="different queries"):
        build_results([a, b], [RunInfo("r", "ice", None, None)], MACHINE)


def test_run_not_in_the_thesis_has_null_thesis_figures():
    a = ModelEvaluation("lstm", "lstm", [2, 2], [2, 1], ["mine", "mine"], [np.nan, np.nan], 1e-3)
    d = build_results([a], [RunInfo("mine", "dry", "straight", 50.0)], MACHINE)
    validate_results(d)
    m = d["runs"][0]["models"]["lstm"]
    assert d["runs"][0]["thesis"] is None and m["thesis_accuracy"] is None and m["mean_predict_seconds"] is None
    assert d["summary"]["lstm"]["thesis"]["correct"] == 2321  # the model is still the thesis's LSTM
