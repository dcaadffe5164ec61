"""`roadsurface stream`, `predict` and `evaluate-online` on a tiny Nadaraya-Watson model and synthetic runs."""

from __future__ import annotations

import io
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.channels import CHANNEL_NAMES, CHANNELS
from roadsurface.data.run_folders import write_runs
from roadsurface.data.run_metadata import RunFormatError, RunMetadata
from roadsurface.data.runs import Run
from roadsurface.data.surfaces import Surface
from roadsurface.data.windows import UNLABELLED, Normaliser, make_windows

runner = CliRunner()
PNG = b"\x89PNG\r\n\x1a\n"
LEVEL = {"ice": -3.0, "wet": 0.0, "dry": 3.0}
ESTIMATE_COLUMNS = ["time", "surface", "mu", "confidence", "excitation", "p_ice", "p_wet", "p_dry", "state", "reason"]


def synthetic_run(run_id: str, segments: list[tuple[str, float]], split: str | None = "trainval", seed: int = 0,
                  labels: bool = True) -> Run:
    """A 10 Hz run whose channels sit at a surface-dependent level (inside every channel's
    physical range, so that the shipped DBC can encode them), with a per-sample ``surface``."""
    rng = np.random.default_rng(seed)
    surf = np.concatenate([np.full(int(round(d / 0.1)), int(Surface.parse(s))) for s, d in segments])
    n = surf.size
    t = np.round(np.arange(n) * 0.1, 10)
    level = np.array([LEVEL[Surface(int(k)).label] for k in surf])
    data: dict[str, np.ndarray] = {"time": t}
    for i, c in enumerate(CHANNELS):
        scale = min(abs(c.physical_range[0]), abs(c.physical_range[1])) / 8
        data[c.name] = scale * (level + 0.5 * np.sin(0.3 * t + i) + rng.normal(0.0, 0.2, n))
    if labels:
        data["surface"] = surf
        data["mu"] = np.array([Surface(int(k)).nominal_mu for k in surf])
    one = segments[0][0] if labels and len(segments) == 1 else None
    return Run(RunMetadata(run_id, source="test", surface=one, split=split, seed=seed), pd.DataFrame(data))


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A run folder (9 training runs, one test run with two surface changes) and an NW model trained on it."""
    from roadsurface.workflows.train import train

    root = tmp_path_factory.mktemp("online_cli")
    runs = [synthetic_run(f"{s}{k}", [(s, 4.0)], seed=10 * k + j)
            for j, s in enumerate(("ice", "wet", "dry")) for k in range(3)]
    change = synthetic_run("change1", [("ice", 5.0), ("dry", 5.0), ("wet", 5.0)], split="test", seed=99)
    write_runs([*runs, change], root / "runs")
    with pytest.MonkeyPatch.context() as mp:  # the record's machine description imports torch: seconds, not needed
        mp.setattr("roadsurface.workflows.train.machine_info", dict, raising=False)
        train("nw", root / "runs", root / "nw", progress=False)
    return SimpleNamespace(root=root, runs=root / "runs", model=root / "nw", change=change)


def estimator(world):
    from roadsurface.online import OnlineEstimator

    return OnlineEstimator.load(world.model)


def invoke(*args: str, input: str | None = None):
    return runner.invoke(app, [str(a) for a in args], input=input)


def table(text: str) -> pd.DataFrame:
    return pd.read_csv(io.StringIO(text), keep_default_na=False, na_values=["nan"])


def assert_same_estimates(got: pd.DataFrame, want: pd.DataFrame) -> None:
    assert list(got.columns) == ESTIMATE_COLUMNS
    assert len(got) == len(want)
    np.testing.assert_allclose(got["time"], want["time"], atol=1e-9)
    assert got["surface"].tolist() == want["surface"].tolist()
    assert got["state"].tolist() == want["state"].tolist()
    for c in ("mu", "confidence", "p_ice", "p_wet", "p_dry"):  # 6 significant digits in the CSV
        np.testing.assert_allclose(got[c].to_numpy(float), want[c].to_numpy(float), rtol=1e-5, atol=1e-6)


def test_stream_a_csv_file_gives_the_estimates_of_run(world, tmp_path):
    src = tmp_path / "change1.csv"
    world.change.data.to_csv(src, index=False)  # with mu and surface columns, which are not channels
    r = invoke("stream", "--model", world.model, "--input", src)
    assert r.exit_code == 0, r.output
    got = table(r.stdout)
    want = estimator(world).run(world.change.data)
    assert_same_estimates(got, want)
    assert "ignored: surface, mu" in r.stderr and "150 sample(s)" in r.stderr
    # the estimate follows the road: the last second of each 5 s segment reports its surface
    for lo, surface in ((4.0, "ice"), (9.0, "dry"), (14.0, "wet")):
        assert set(got.loc[(got["time"] >= lo) & (got["time"] < lo + 0.95), "surface"]) == {surface}
    assert (got["state"].iloc[:9] == "warming_up").all() and got["confidence"].iloc[0] == 0.0


def test_stream_stdin_with_lines_holding_only_some_channels(world):
    """Each sample split over two lines at the same time (two CAN messages) gives the same estimates."""
    data = world.change.data.iloc[:60]
    order = ["gear", *reversed(CHANNEL_NAMES), "time"]  # any column order; gear is not a channel
    first, second = set(CHANNEL_NAMES[:7]), set(CHANNEL_NAMES[7:])
    lines = [",".join(order)]
    for _, row in data.iterrows():
        for part in (first, second):
            cells = [repr(float(row["time"])) if c == "time" else "3" if c == "gear"
                     else (repr(float(row[c])) if c in part else "") for c in order]
            lines.append(",".join(cells))
    r = invoke("stream", "--model", world.model, "--input", "-", input="\n".join(lines) + "\n")
    assert r.exit_code == 0, r.output
    assert_same_estimates(table(r.stdout), estimator(world).run(data))
    assert "120 sample(s)" in r.stderr and "ignored: gear" in r.stderr


def test_stream_reports_bad_lines_as_resets_and_goes_on(world):
    data = world.change.data.iloc[:40]
    head = "time," + ",".join(CHANNEL_NAMES)
    rows = [",".join([repr(float(v["time"])), *(repr(float(v[c])) for c in CHANNEL_NAMES)]) for _, v in data.iterrows()]
    ax = CHANNEL_NAMES.index("Ax_SM") + 1
    bad = rows[20].split(",")
    bad[ax] = "x"
    lines = [head, *rows[:20], ",".join(bad), *rows[21:30], "1.0," + ",".join(["1"] * 3), *rows[30:35],
             rows[10], *rows[35:]]  # line 22: 'x'; line 32: 4 cells; then 1.0 s again: time backwards
    r = invoke("stream", "--model", world.model, "--input", "-", input="\n".join(lines) + "\n")
    assert r.exit_code == 0, r.output
    got = table(r.stdout)
    resets = got[got["state"] == "reset"]
    reasons = resets["reason"].tolist()
    assert reasons[0] == "line 22 of standard input, column Ax_SM: 'x' is not a number"
    assert resets["time"].iloc[0] == pytest.approx(2.0) and resets["surface"].iloc[0] == "unknown"
    assert reasons[1] == "line 32 of standard input has 4 cells, the header 16"
    assert any("backwards" in x for x in reasons[2:])
    assert got["time"].iloc[-1] == pytest.approx(3.9)  # the stream went on to the last line
    after = got.iloc[resets.index[0] + 1]
    assert after["state"] == "warming_up"  # the estimator was reset at the bad line


def test_stream_refuses_an_input_without_a_channel(world, tmp_path):
    cols = ["time", *(c for c in CHANNEL_NAMES if c not in ("AVz", "Vy_SM"))]
    r = invoke("stream", "--model", world.model, "--input", "-", input=",".join(cols) + "\n0," + ",".join(["0"] * 13))
    assert r.exit_code == 2
    assert "lacks channel(s) AVz, Vy_SM" in r.stderr and r.stdout == ""
    r = invoke("stream", "--model", world.model, "--input", "-", input="")
    assert r.exit_code == 2 and "no header line" in r.stderr
    r = invoke("stream", "--model", world.model)
    assert r.exit_code == 2 and "exactly one of --input" in r.stderr
    r = invoke("stream", "--model", world.model, "--input", tmp_path / "missing.csv")
    assert r.exit_code == 2 and "missing.csv: no such file" in r.stderr


def test_stream_a_parquet_run_into_a_file_written_atomically(world, tmp_path, monkeypatch):
    out = tmp_path / "est.csv"
    parquet = world.runs / "change1.parquet"
    r = invoke("stream", "--model", world.model, "--input", parquet, "--out", out)
    assert r.exit_code == 0, r.output
    assert r.stdout == ""
    assert_same_estimates(table(out.read_text()), estimator(world).run(world.change.data))
    before = out.read_bytes()
    r = invoke("stream", "--model", world.model, "--input", parquet, "--out", out)
    assert r.exit_code == 2 and "--force" in r.stderr and out.read_bytes() == before
    assert invoke("stream", "--model", world.model, "--input", parquet, "--out", out, "--force").exit_code == 0

    from roadsurface.online import OnlineEstimator

    real = OnlineEstimator.feed
    calls = {"n": 0}

    def failing(self, t, values):
        calls["n"] += 1
        if calls["n"] > 50:
            raise RuntimeError("sensor driver crashed")
        return real(self, t, values)

    monkeypatch.setattr(OnlineEstimator, "feed", failing)
    crashed = tmp_path / "crashed.csv"
    r = invoke("stream", "--model", world.model, "--input", parquet, "--out", crashed)
    assert r.exit_code == 1 and "sensor driver crashed" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est.csv"]  # no torn file, no temporary file


def test_make_windows_and_predict_on_a_run_without_labels(world, tmp_path):
    run = synthetic_run("drive_2024", [("dry", 4.0)], split=None, seed=5, labels=False)
    norm = Normaliser("zscore").fit([run])
    with pytest.raises(RunFormatError, match="drive_2024: neither surface nor mu"):
        make_windows([run], norm)
    ws = make_windows([run], norm, require_labels=False)
    assert len(ws) == 31 and (ws.surface == UNLABELLED).all() and np.isnan(ws.mu).all()
    write_runs([run], tmp_path / "imported")

    out = tmp_path / "surfaces.csv"
    r = invoke("predict", "--model", world.model, "--input", tmp_path / "imported", "--out", out, "--no-progress")
    assert r.exit_code == 0, r.output
    got = pd.read_csv(out, keep_default_na=False, na_values=["nan"])
    assert list(got.columns) == ["run_id", "time", "surface", "mu", "confidence", "excitation", "p_ice", "p_wet",
                                 "p_dry"]
    assert len(got) == 31 and set(got["run_id"]) == {"drive_2024"}  # one row per full window: N - 9
    np.testing.assert_allclose(got["time"], run.time[9:], atol=1e-9)
    p = got[["p_ice", "p_wet", "p_dry"]].to_numpy()
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(got["confidence"], p.max(axis=1), rtol=1e-6)
    np.testing.assert_allclose(got["mu"], p @ [0.1, 0.5, 0.9], rtol=1e-6)
    est = estimator(world)
    known = (got["confidence"] >= est.options.confidence_threshold) & (
        got["excitation"] >= est.options.excitation_threshold_g)
    assert ((got["surface"] != "unknown") == known).all()
    assert (got.loc[known, "surface"] == "dry").mean() > 0.9
    want_p = est.run(run.data, details=True)[["win_p_ice", "win_p_wet", "win_p_dry"]].to_numpy()[9:]
    np.testing.assert_allclose(p, want_p, rtol=1e-6, atol=1e-9)

    fused = tmp_path / "fused.parquet"
    r = invoke("predict", "--model", world.model, "--input", tmp_path / "imported" / "drive_2024.parquet",
               "--out", fused, "--fused", "--no-progress")
    assert r.exit_code == 0, r.output
    f = pd.read_parquet(fused)
    assert list(f.columns) == ["run_id", *ESTIMATE_COLUMNS] and len(f) == run.n_samples
    assert f["surface"].tolist() == est.run(run.data)["surface"].tolist()

    r = invoke("predict", "--model", world.model, "--input", tmp_path / "imported", "--out", out, "--no-progress")
    assert r.exit_code == 2 and "--force" in r.stderr
    r = invoke("predict", "--model", world.model, "--input", tmp_path / "imported", "--out", tmp_path / "x.json")
    assert r.exit_code == 2 and ".csv or .parquet" in r.stderr


def test_predict_reads_a_csv_table(world, tmp_path):
    src = tmp_path / "log 1.csv"
    world.change.data.drop(columns=["surface", "mu"]).rename(columns={"time": "Time"}).to_csv(src, index=False)
    out = tmp_path / "p.csv"
    r = invoke("predict", "--model", world.model, "--input", src, "--out", out, "--no-progress")
    assert r.exit_code == 0, r.output
    got = pd.read_csv(out)
    assert set(got["run_id"]) == {"log_1"} and len(got) == world.change.n_samples - 9


def test_evaluate_online_writes_online_json_report_and_figures(world, tmp_path):
    from roadsurface.evaluation import online_metrics as om

    out = tmp_path / "ev"
    r = invoke("evaluate-online", "--model", world.model, "--runs", world.runs, "--out", out, "--no-progress")
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "online.json").read_text())
    assert [x["run_id"] for x in doc["runs"]] == ["change1"]  # the test split only
    s = doc["summary"]
    d = s["detection_delay_s"]
    assert d["changes"] == 2 and d["detected"] == 2 and 0 < d["median_s"] < 3
    assert [(c["before"], c["after"], c["time_s"]) for c in doc["changes"]] == [("ice", "dry", 5.0),
                                                                                 ("dry", "wet", 10.0)]
    # the pooled numbers are those of the metric functions on the estimator's ticks and the run's truth
    ticks = estimator(world).run(world.change.data)
    y = world.change.data["surface"].to_numpy()
    rep = om.surface_codes(ticks["surface"])
    sel = om.selective_scores(y, rep)
    assert s["accuracy_all"] == pytest.approx(sel["accuracy_all"])
    assert s["selective"]["coverage"] == pytest.approx(sel["coverage"])
    fc = om.false_changes(ticks["time"], y, rep)
    assert s["false_changes"]["count"] == fc.count and s["false_changes"]["hours"] == pytest.approx(fc.hours)
    p = ticks[["p_ice", "p_wet", "p_dry"]].to_numpy()
    assert s["ece"]["fused"] == pytest.approx(om.expected_calibration_error(y, p))
    assert set(doc["reliability"]) == {"raw_window", "calibrated_window", "fused"}
    assert doc["config"]["estimator"]["calibrated"] is True
    for name in ("reliability", "risk_coverage", "delays", "timeline_change1"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:8] == PNG
    report = (out / "report.md").read_text()
    assert "figures/timeline_change1.png" in report and "false changes per hour" in report

    r = invoke("evaluate-online", "--model", world.model, "--runs", world.runs, "--out", out, "--no-progress")
    assert r.exit_code == 2 and "--force" in r.stderr
    r = invoke("evaluate-online", "--model", world.model, "--runs", world.runs, "--out", tmp_path / "e2",
               "--split", "all", "--no-progress")
    assert r.exit_code == 2 and "--allow-train-runs" in r.stderr and not (tmp_path / "e2").exists()


def test_evaluate_online_names_a_run_without_ground_truth(world, tmp_path):
    run = synthetic_run("unlabelled", [("wet", 3.0)], split="test", labels=False)
    write_runs([run], tmp_path / "runs")
    r = invoke("evaluate-online", "--model", world.model, "--runs", tmp_path / "runs", "--out", tmp_path / "ev",
               "--no-progress")
    assert r.exit_code == 2
    assert "unlabelled" in r.stderr and "roadsurface predict" in r.stderr
    assert not Path(tmp_path / "ev").exists()


def test_help_lists_the_online_commands_in_workflow_order():
    r = invoke("--help")
    assert r.exit_code == 0
    text = r.stdout
    pos = [text.index(f"  {name} ") for name in ("evaluate", "evaluate-online", "predict", "stream", "export")]
    assert pos == sorted(pos)
    assert "roadsurface stream --model models/nw --input -" in text
    r = invoke("stream", "--help")
    assert "--confidence-threshold" in r.stdout and "--can" in r.stdout


def test_tune_online_stores_options_that_load_uses(world, tmp_path):
    import shutil

    from roadsurface.models.persistence import read_model_doc
    from roadsurface.online import OnlineEstimator

    model = tmp_path / "nw"
    shutil.copytree(world.model, model)
    record = json.loads((model / "training_run.json").read_text())
    assert record["val_run_ids"]  # tuned on the model's validation runs
    r = invoke("tune-online", "--model", model, "--runs", world.runs, "--no-progress")
    assert r.exit_code == 0, r.output
    saved = json.loads((model / "online_options.json").read_text())
    assert saved["run_ids"] == record["val_run_ids"]
    best = min(saved["grid"], key=lambda s: s["log_loss"])
    assert saved["options"]["evidence_weight"] == best["evidence_weight"]
    assert "online_options.json" in read_model_doc(model)["files"]  # checksummed with the model
    assert saved["options"]["excitation_threshold_g"] > 0  # an unexcited window never counts as evidence
    assert sum(b["share"] for b in saved["excitation_bins"]) == pytest.approx(1.0)
    est = OnlineEstimator.load(model)
    assert est.options.confidence_threshold == saved["options"]["confidence_threshold"]
    assert est.options.evidence_weight == saved["options"]["evidence_weight"]
    assert OnlineEstimator.load(model, evidence_weight=0.77).options.evidence_weight == 0.77  # flags win
    # training runs are refused
    r = invoke("tune-online", "--model", model, "--runs", world.runs, "--split", "trainval", "--no-progress")
    assert r.exit_code == 2 and "used to train" in r.output
