"""Leaderboard: Markdown and JSON content, figure, overwrite refusal, round trip, scoring of predictions."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from sklearn.metrics import f1_score, recall_score

from roadsurface._io import OutputExistsError
from roadsurface.evaluation.intervals import Interval
from roadsurface.evaluation.leaderboard import (
    LeaderboardEntry,
    by_catalog,
    read_leaderboard,
    score_entry,
    write_leaderboard,
)
from roadsurface.evaluation.probability import expected_calibration_error


def iv(est: float, lo: float, hi: float, n_runs: int = 12) -> Interval:
    return Interval(est, lo, hi, 0.95, n_runs, 2000, "run_bootstrap")


def entries() -> list[LeaderboardEntry]:
    return [
        LeaderboardEntry("nw", "nadaraya_watson", "raw", "thesis", iv(0.672, 0.42, 0.87),
                         recall={"ice": 0.5, "wet": 0.7, "dry": 0.8}, macro_f1=0.66, ece=0.30,
                         train_seconds=1.2, predict_ms_single=0.5, predict_ms_batched=0.01, storage_bytes=2_500_000),
        LeaderboardEntry("lstm", "lstm", "raw", "thesis", iv(0.951, 0.930, 0.968),
                         recall={"ice": 0.9, "wet": 0.95, "dry": 1.0}, macro_f1=0.95, ece=0.04, brier=0.08,
                         log_loss=0.2, mu_rmse=0.05, mu_coverage=0.9, train_seconds=300.0, n_seeds=3,
                         seeds=(0, 1, 2), notes="thesis | fast preset"),
        LeaderboardEntry("speed_only", "baseline", "-", "thesis", iv(0.56, 0.40, 0.70), ece=float("nan")),
        LeaderboardEntry("lstm", "lstm", "raw", "protocol", iv(0.80, 0.78, 0.82, 300), ece=0.1),
        LeaderboardEntry("gbm", "gbm", "both", "protocol", iv(0.85, 0.83, 0.87, 300), ece=0.05),
    ]


def test_markdown_and_json_content(tmp_path: Path) -> None:
    paths = write_leaderboard(entries(), tmp_path)
    md = paths["markdown"].read_text()
    # one table per catalog, in first-seen order
    assert md.index("## Thesis test runs") < md.index("## Protocol catalog test runs")
    thesis, protocol = md.split("## Protocol catalog test runs")
    rows = [line for line in thesis.splitlines() if re.match(r"\| \d+ \|", line)]
    assert [r.split("|")[2].strip() for r in rows] == ["lstm", "nw", "speed_only"]  # best accuracy first
    assert rows[0].startswith("| 1 | lstm |") and "| 95.1 % (93.0-96.8) |" in rows[0]
    assert "| 67.2 % (42.0-87.0) |" in rows[1] and "90.0 % / 95.0 % / 100.0 %" in rows[0]
    assert "2.4 MB" in rows[1] and "| 3 |" in rows[0] and "| 0.300 |" in rows[1]
    prow = [line for line in protocol.splitlines() if re.match(r"\| \d+ \|", line)]
    assert [r.split("|")[2].strip() for r in prow] == ["gbm", "lstm"]
    assert "- **lstm**: thesis | fast preset" in thesis  # notes under their catalog's table
    assert all(line.count("|") == rows[0].count("|") for line in rows + prow)

    text = paths["json"].read_text()
    doc = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert isinstance(doc, list) and len(doc) == 5
    assert all({"name", "accuracy", "catalog", "accuracy_interval"} <= set(d) for d in doc)
    lstm = next(d for d in doc if d["name"] == "lstm" and d["catalog"] == "thesis")
    assert lstm["accuracy"] == 0.951 and lstm["accuracy_interval"]["low"] == 0.93
    assert lstm["seeds"] == [0, 1, 2] and lstm["recall"] == {"ice": 0.9, "wet": 0.95, "dry": 1.0}
    assert next(d for d in doc if d["name"] == "speed_only")["ece"] is None  # NaN -> null

    data = paths["figure"].read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_refuses_to_overwrite_without_force(tmp_path: Path) -> None:
    write_leaderboard(entries()[:2], tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    (tmp_path / "other.txt").write_text("keep")
    with pytest.raises(OutputExistsError, match="leaderboard"):
        write_leaderboard(entries(), tmp_path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.name != "other.txt"} == before
    write_leaderboard(entries(), tmp_path, force=True)
    assert len(read_leaderboard(tmp_path / "leaderboard.json")) == 5
    assert (tmp_path / "other.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["leaderboard.json", "leaderboard.md", "leaderboard.png",
                                                         "other.txt"]


def test_round_trip(tmp_path: Path) -> None:
    write_leaderboard(entries(), tmp_path)
    back = read_leaderboard(tmp_path / "leaderboard.json")
    assert [e for e in back if e.name != "speed_only"] == [e for e in entries() if e.name != "speed_only"]
    speed = next(e for e in back if e.name == "speed_only")  # its ECE was NaN, and NaN != NaN
    assert speed.ece is None and speed.accuracy == iv(0.56, 0.40, 0.70)


def test_read_errors_name_the_file_and_entry(tmp_path: Path) -> None:
    path = tmp_path / "leaderboard.json"
    doc = [e.to_dict() for e in entries()[:2]]
    del doc[1]["accuracy"]
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"leaderboard\.json: entry 1 \('lstm'\): missing key 'accuracy'"):
        read_leaderboard(path)
    doc[1]["accuracy"] = 0.5  # disagrees with the interval's estimate
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"entry 1 .*accuracy 0.5 differs"):
        read_leaderboard(path)
    doc[1]["accuracy"] = 0.951
    doc[1]["recall"] = {"snow": 0.3}
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"entry 1 .*unknown surface.*snow"):
        read_leaderboard(path)
    path.write_text(json.dumps({"name": "x"}))
    with pytest.raises(ValueError, match="leaderboard.json: a leaderboard is a JSON list"):
        read_leaderboard(path)


def test_duplicate_model_in_a_catalog_is_refused(tmp_path: Path) -> None:
    es = entries() + [entries()[0]]
    with pytest.raises(ValueError, match="model 'nw' appears twice in catalog 'thesis'"):
        write_leaderboard(es, tmp_path)
    assert not any(tmp_path.iterdir())


def test_score_entry_against_sklearn() -> None:
    rng = np.random.default_rng(0)
    runs = np.repeat([f"r{i}" for i in range(8)], 20)
    y = np.repeat(rng.integers(0, 3, 8), 20)
    pred = np.where(rng.random(y.size) < 0.8, y, (y + 1) % 3)
    proba = np.full((y.size, 3), 0.1)
    proba[np.arange(y.size), pred] = 0.8
    e = score_entry("m", family="fake", features="raw", catalog="thesis", y_true=y, run_ids=runs, y_pred=pred,
                    proba=proba, mu_true=np.full(y.size, 0.5), mu_pred=np.full(y.size, 0.6),
                    mu_interval=(np.full(y.size, 0.55), np.full(y.size, 0.7)), n_boot=200, train_seconds=2.0)
    assert e.accuracy.estimate == pytest.approx(np.mean(pred == y)) and e.accuracy.n_runs == 8
    present = sorted(set(y.tolist()))
    rec = recall_score(y, pred, labels=present, average=None)
    assert [e.recall[["ice", "wet", "dry"][k]] for k in present] == pytest.approx(rec)
    assert e.macro_f1 == pytest.approx(f1_score(y, pred, labels=present, average="macro"))
    assert e.ece == pytest.approx(expected_calibration_error(proba, y))
    assert (e.mu_rmse, e.mu_coverage, e.train_seconds) == (pytest.approx(0.1), 0.0, 2.0)

    per_seed = {0: pred, 1: y.copy(), 2: pred}
    m = score_entry("m3", family="fake", features="raw", catalog="thesis", y_true=y, run_ids=runs,
                    y_pred=per_seed, n_boot=200)
    assert (m.n_seeds, m.seeds, m.accuracy.method) == (3, (0, 1, 2), "seed_run_bootstrap")
    assert m.accuracy.estimate == pytest.approx((2 * np.mean(pred == y) + 1) / 3)
    assert m.accuracy.seed_max == 1.0 and math.isfinite(m.accuracy.low)
    with pytest.raises(ValueError, match="unknown keyword"):
        score_entry("m", family="f", features="raw", catalog="t", y_true=y, run_ids=runs, y_pred=pred,
                    n_boot=10, train_secs=1.0)


def test_by_catalog_sorts_ties_by_name() -> None:
    es = [LeaderboardEntry(n, "f", "raw", "c", iv(0.9, 0.8, 0.95)) for n in ("b", "a", "c")]
    assert [e.name for e in by_catalog(es)["c"]] == ["a", "b", "c"]
