"""The report: every figure written as PNG, tables beside the thesis, closing note on shortfalls."""

from __future__ import annotations

import json

import pytest

from roadsurface._io import OutputExistsError
from roadsurface.data.catalog import Catalog
from roadsurface.evaluation.formatting import fmt_duration
from roadsurface.evaluation.report import (
    closing_note,
    shortfall_notes,
    table_5_9,
    table_5_10,
    table_run_times,
    write_report,
)
from roadsurface.evaluation.results import build_results

PNG = b"\x89PNG\r\n\x1a\n"
NAMES = ("lstm", "nadaraya_watson")


@pytest.fixture
def results(synth):
    evs = synth.synthetic_evaluations({"lstm": 0.95, "nadaraya_watson": 0.80, "nadaraya_watson_tuned": 1.0})
    cov = {"double_lane_change": {"surfaces": ["dry", "ice", "wet"], "speed_kmh": [40.0, 200.0],
                                  "by_surface": {"dry": [70.0, 200.0], "ice": [40.0, 120.0], "wet": [70.0, 200.0]}}}
    return build_results(evs, synth.thesis_test_infos(), {"cpu_model": "test cpu", "usable_cores": 2},
                         {"preset": "fast", "training_coverage": cov})


def test_report_writes_every_figure_as_png(tmp_path, results, synth):
    tests = list(Catalog.thesis().filter(split="test"))
    runs = {s.run_id: synth.scenario_run(s, n=40) for s in tests[:1]}  # Appendix B for one run keeps it fast
    two = {**results, "summary": {n: results["summary"][n] for n in NAMES},
           "models": {n: results["models"][n] for n in NAMES}}
    files = write_report(tmp_path, two, runs, progress=False)
    names = {p.name for p in files.figures}
    expected = {"accuracy_per_run.png", "costs.png"}
    expected |= {f"confusion_{n}.png" for n in NAMES}
    expected |= {f"pie_{n}_{s.run_id}.png" for n in NAMES for s in tests}
    expected |= {f"measurements_{rid}.png" for rid in runs}
    assert names == expected and len(expected) == 2 + 2 + 24 + 1
    for p in files.figures:
        assert p.parent == tmp_path / "figures" and p.read_bytes()[:8] == PNG and p.stat().st_size > 2000
    assert not [p for p in (tmp_path / "figures").iterdir() if p.name.startswith(".")]  # no temp files
    text = files.report.read_text()
    for name in expected:
        assert f"figures/{name}" in text
    assert "Figure 5.5:" in text and "Figure 5.28:" in text and "Figure B.1:" in text
    with pytest.raises(OutputExistsError):
        write_report(tmp_path, two, None, progress=False)


def test_tables_put_the_thesis_beside_ours(results):
    t9 = table_5_9(results)
    assert "| 80 km/h Increasing Steer (Ice) | 321 (321) |" in t9
    assert "316/321 = 98.44 %" in t9 and "286/321 = 89.10 %" in t9  # thesis LSTM / NW cells
    assert "2321/2575 = 90.14 %" in t9
    t10 = table_5_10(results)
    assert "1979/2143 = 92.35 %" in t10 or "1979/2143 = 92.34 %" in t10
    assert "1 h 39 min 18 s" in t10 and "4,361 KB" in t10 and "0.000544 s" in t10 and "0.218 s" in t10
    assert fmt_duration(59.5) == "59.5 s"
    times = table_run_times(results)
    assert "| 80 km/h Increasing Steer (Ice) |" in times and "0.000424 s" in times and "0.293 s" in times


def test_closing_note_names_the_runs_that_fall_short(results):
    note = closing_note(results)
    nw = results["summary"]["nadaraya_watson"]
    assert f"{100 * nw['accuracy']:.2f} %" in note and "falls short of the thesis's 83.46 %" in note
    # at 80 % NW must fall short of the thesis's 100 % on 85 km/h Rollover Steer (Wet)
    line = next(ln for ln in note.splitlines() if "Nadaraya-Watson (sigma" in ln and "Rollover Steer" in ln)
    assert "against the thesis's 100.00 %" in line and "not among the training runs" in line
    assert "re-tune sigma and K" in line
    dlc = next(ln for ln in note.splitlines() if "Nadaraya-Watson (sigma" in ln and "Double Lane Change" in ln)
    assert "65 km/h is outside the trained 70-200 km/h on dry" in dlc and "neighbouring speeds" in dlc
    # a near-perfect model does not fall short anywhere
    assert not [ln for ln in note.splitlines() if ln.startswith("- **Nadaraya-Watson re-tuned")
                and "against the thesis" in ln]


def test_closing_note_explains_wet_dry_confusion_by_the_grip_the_run_used(results):
    doc = json.loads(json.dumps(results))
    run = doc["runs"][-1]  # 95 km/h S Turn with Clothoids (Dry), 369 queries
    m = run["models"]["nadaraya_watson"]
    m.update(correct=269, accuracy=269 / 369, predicted={"ice": 0, "wet": 100, "dry": 269, "none": 0})
    ice = doc["runs"][0]  # 80 km/h Increasing Steer (Ice)
    ice["models"]["nadaraya_watson"].update(correct=200, accuracy=200 / 321,
                                            predicted={"ice": 200, "wet": 121, "dry": 0, "none": 0})
    run["peak_acceleration_g"], ice["peak_acceleration_g"] = 0.33, 0.099
    notes = [n for n in shortfall_notes(doc) if n.startswith("- **Nadaraya-Watson (sigma")]
    s_turn = next(n for n in notes if "S Turn with Clothoids (Dry)" in n)
    assert "never asks for more than 0.33 g of grip, well below the friction of both dry (mu 0.9) and wet (mu 0.5)" in s_turn
    # 0.099 g on ice is at ice's limit (0.1), not far from it: no such explanation
    steer = next(n for n in notes if "Increasing Steer (Ice)" in n)
    assert "100 as wet" not in steer and "121 as wet" in steer and "grip" not in steer
