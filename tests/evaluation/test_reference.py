"""The thesis's reference figures: counts add up, titles and figure numbers, bad files refused."""

from __future__ import annotations

from importlib import resources

import pytest

from roadsurface.data.catalog import Catalog
from roadsurface.evaluation.reference import (
    load_reference,
    parse_reference,
    run_title,
    thesis_model_key,
)

THESIS_QUERIES = [321, 241, 491, 191, 131, 121, 61, 291, 106, 191, 61, 369]


def _text(name: str) -> str:
    return resources.files("roadsurface.data").joinpath(f"reference/{name}").read_text()


def test_reference_matches_table_5_9_and_5_10():
    ref = load_reference()
    assert [r.queries for r in ref.runs] == THESIS_QUERIES
    assert ref.total_queries == 2575
    first, last = ref.runs[0], ref.runs[-1]
    assert first.title == "80 km/h Increasing Steer (Ice)"
    assert first.accuracy("lstm") == pytest.approx(0.9844, abs=5e-5)  # Table 5.9: 98.44 %
    assert first.accuracy("nadaraya_watson") == pytest.approx(0.8910, abs=5e-5)
    assert last.title == "95 km/h S Turn with Clothoids (Dry)"
    assert (first.figure("lstm"), first.figure("nw"), first.appendix_figure) == ("5.5", "5.17", "B.1")
    assert (last.figure("lstm"), last.figure("nw"), last.appendix_figure) == ("5.16", "5.28", "B.12")
    assert ref.runs[1].title == "Accelerate and Brake (Ice)"
    assert ref.runs[2].queries == 491  # ERRATA: not the 419 of the LSTM paragraph
    lstm, nw = ref.summary("lstm"), ref.summary("nadaraya_watson")
    assert (lstm["correct"], lstm["train_seconds"], lstm["mean_predict_seconds"]) == (2321, 5958.0, 0.000544)
    assert (nw["correct_excluding"], nw["queries_excluding"]) == (1979, 2143)
    assert nw["storage_bytes"] == 4361 * 1024
    assert "2.20 GHz" in ref.hardware


def test_reference_runs_match_the_shipped_catalog_test_rows():
    ref = load_reference()
    tests = list(Catalog.thesis().filter(split="test"))
    assert [ref.match(s.surface, s.maneuver, s.target_speed_kmh).index for s in tests] == list(range(1, 13))
    assert ref.match("dry", "side_drift", 115.0) is None


def test_titles_and_model_keys():
    assert run_title("accelerate_and_brake", None, "ice") == "Accelerate and Brake (Ice)"
    assert thesis_model_key("lstm_classifier") == "lstm"
    assert thesis_model_key("nadaraya_watson_tuned") == "nadaraya_watson"
    assert thesis_model_key("knn") is None


def test_inconsistent_reference_is_refused():
    csv = _text("thesis_catalog.csv").replace("test,ice,0.1,increasing_steer,80,321,316,286",
                                              "test,ice,0.1,increasing_steer,80,321,315,286")
    with pytest.raises(ValueError, match="lstm correct counts add up to 2320"):
        parse_reference(csv, _text("thesis_results.json"))
    with pytest.raises(ValueError, match="exceed"):
        parse_reference(csv.replace("321,315,286", "321,400,286"), _text("thesis_results.json"))
