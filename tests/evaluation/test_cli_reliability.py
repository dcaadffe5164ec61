"""Issue 11 on `train`, `evaluate`, `export`, `plot-run`, `tune`: no data loss, no tracebacks, no silent wrong answers.

Each test reproduces one finding of the reliability review: it failed on the
code before the fix and passes now.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.run_folders import read_runs, write_runs

runner = CliRunner()


def invoke(*args: str, env: dict[str, str] | None = None):  # type: ignore[no-untyped-def]
    return runner.invoke(app, list(args), env={"NO_COLOR": "1", **(env or {})})


def no_traceback(r) -> None:  # type: ignore[no-untyped-def]
    assert "Traceback" not in r.output, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)


def error_lines(r) -> list[str]:  # type: ignore[no-untyped-def]
    return [line for line in r.output.splitlines() if line.startswith("error:")]


@pytest.fixture
def run_dir(tmp_path, tiny_runs):
    write_runs(tiny_runs, tmp_path / "runs")
    return tmp_path / "runs"


@pytest.fixture
def nw_model(tmp_path, run_dir):
    out = tmp_path / "nw"
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(out), "--no-progress")
    assert r.exit_code == 0, r.output
    return out


def tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# ----------------------------------------------------------------------------- --force never deletes user data


def test_train_force_never_deletes_a_folder_it_did_not_write(tmp_path, run_dir):
    precious = tmp_path / "precious"
    (precious / "sub").mkdir(parents=True)
    (precious / "thesis.tex").write_text("my thesis draft")
    (precious / "sub" / "data.txt").write_text("x")
    before = tree(precious)
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(precious), "--force", "--no-progress")
    assert r.exit_code == 2 and "did not write there" in r.output
    assert tree(precious) == before
    runs_before = tree(run_dir)
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(run_dir), "--force", "--no-progress")
    assert r.exit_code == 2 and "the input" in r.output
    assert tree(run_dir) == runs_before and len(read_runs(run_dir)) == 12


def test_train_force_replaces_an_earlier_model_only_once_the_new_one_is_complete(tmp_path, run_dir, nw_model,
                                                                                  monkeypatch):
    from roadsurface.workflows import zoo as pipeline

    before = tree(nw_model)

    def crash(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise RuntimeError("out of memory")

    monkeypatch.setattr(pipeline, "fit_nw", crash)
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(nw_model), "--force", "--no-progress")
    assert r.exit_code == 1 and "out of memory" in r.output
    no_traceback(r)
    assert tree(nw_model) == before  # the old model survives a failed retrain
    monkeypatch.undo()
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(nw_model), "--force",
               "--bandwidth", "0.7", "--no-progress")
    assert r.exit_code == 0, r.output
    assert json.loads((nw_model / "model.json").read_text())["config"]["bandwidth"] == 0.7
    assert sorted(p.name for p in nw_model.parent.iterdir() if p.name.startswith(".")) == []


# ----------------------------------------------------------------------------- corrupt models


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_corrupt_train_npz_is_one_named_error(tmp_path, run_dir, nw_model, damage):
    f = nw_model / "train.npz"
    raw = bytearray(f.read_bytes())
    if damage == "truncate":
        f.write_bytes(bytes(raw[:3000]))
    else:
        raw[len(raw) // 3] ^= 0xFF
        f.write_bytes(bytes(raw))
    out = tmp_path / "ev"
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(out), "--no-progress")
    assert r.exit_code == 2 and "train.npz: changed since the model was saved" in r.output
    no_traceback(r)
    assert len(error_lines(r)) == 1 and not out.exists()
    r = invoke("export", str(nw_model), "--out", str(tmp_path / "m.onnx"))
    assert r.exit_code == 2 and "train.npz" in r.output
    no_traceback(r)


def test_models_of_other_versions_are_named_not_called_corrupt(tmp_path, run_dir, nw_model):
    path = nw_model / "model.json"
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "config": {**doc["config"], "metric": "cosine"}}))
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(tmp_path / "e"))
    assert r.exit_code == 2 and "unknown config keys ['metric']" in r.output and "corrupt" not in r.output
    path.write_text(json.dumps({**doc, "format_version": 3, "software_version": "7.3.0"}))
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(tmp_path / "e"))
    assert r.exit_code == 2 and "written by roadsurface 7.3.0" in r.output and "upgrade" in r.output
    assert doc["sample_period_s"] == 0.1 and doc["window"] == 10


# ----------------------------------------------------------------------------- output locations


def test_wrong_type_outputs_are_refused_before_the_work(tmp_path, run_dir, nw_model, monkeypatch):
    from roadsurface.workflows import train as pipeline

    afile = tmp_path / "afile"
    afile.write_text("keep me")
    calls: list[str] = []
    from roadsurface.workflows import evaluate as evaluate_workflow

    def work(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append("work")
        raise AssertionError("the work ran before the output check")

    monkeypatch.setattr(pipeline, "protocol_datasets", work)
    monkeypatch.setattr(evaluate_workflow, "make_windows", work)
    for args in (["train", "--model", "nw", "--runs", str(run_dir), "--out", str(afile), "--force"],
                 ["evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(afile), "--force"],
                 ["simulate", "--only", "x", "--out", str(afile)],
                 ["tune", "--runs", str(run_dir), "--out", str(afile)]):
        r = invoke(*args)
        assert r.exit_code == 2 and "afile is a file" in r.output, (args, r.output)
        no_traceback(r)
    assert calls == [] and afile.read_text() == "keep me"
    folder = tmp_path / "p2"
    folder.mkdir()
    run_file = next(run_dir.glob("*.parquet"))
    for args in (["plot-run", str(run_file), "--out", str(folder), "--force"],
                 ["export", str(nw_model), "--out", str(folder), "--force"]):
        r = invoke(*args)
        assert r.exit_code == 2 and "p2 is a folder; give a file name" in r.output, (args, r.output)
        no_traceback(r)


def test_unwritable_outputs_are_one_error_line_before_the_work(tmp_path, run_dir, nw_model, monkeypatch):
    import tempfile

    real = tempfile.mkstemp

    def deny(*args, **kwargs):  # type: ignore[no-untyped-def]
        if kwargs.get("prefix", "").startswith(".roadsurface-probe"):
            raise PermissionError(13, "Permission denied")
        return real(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", deny)
    for args in (["train", "--model", "nw", "--runs", str(run_dir), "--out", str(tmp_path / "ro" / "m")],
                 ["evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(tmp_path / "ro" / "e")],
                 ["plot-run", str(next(run_dir.glob("*.parquet"))), "--out", str(tmp_path / "ro" / "p.png")],
                 ["export", str(nw_model), "--out", str(tmp_path / "ro" / "x.onnx")]):
        r = invoke(*args)
        assert r.exit_code == 2 and "cannot write there (Permission denied)" in r.output, (args, r.output)
        assert len(error_lines(r)) == 1
        no_traceback(r)
    assert not (tmp_path / "ro").exists()


def test_plot_run_writes_the_format_its_name_says(tmp_path, run_dir):
    run_file = next(run_dir.glob("*.parquet"))
    r = invoke("plot-run", str(run_file), "--out", str(tmp_path / "run.pdf"))
    assert r.exit_code == 0, r.output
    assert (tmp_path / "run.pdf").read_bytes()[:5] == b"%PDF-"
    r = invoke("plot-run", str(run_file), "--out", str(tmp_path / "run.jpgx"))
    assert r.exit_code == 2 and "unknown figure format .jpgx" in r.output


def test_outputs_follow_the_umask(tmp_path, run_dir):
    old = os.umask(0o022)
    try:
        out = tmp_path / "m"
        r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(out), "--no-progress")
        assert r.exit_code == 0, r.output
        ev = tmp_path / "ev"
        r = invoke("evaluate", "--model", str(out), "--runs", str(run_dir), "--out", str(ev), "--no-progress",
                   "--no-measurement-plots")
        assert r.exit_code == 0, r.output
    finally:
        os.umask(old)
    for folder in (out, ev, ev / "figures"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o755, folder
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (*out.iterdir(), *ev.rglob("*.*"))}
    assert set(modes.values()) == {0o644}, modes


def test_evaluate_force_leaves_no_stale_figures(tmp_path, run_dir, nw_model):
    ev = tmp_path / "ev"
    assert invoke("evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(ev),
                  "--no-progress", "--no-measurement-plots").exit_code == 0
    pies = sorted(p.name for p in (ev / "figures").glob("pie_*.png"))
    assert len(pies) == 3
    wet = [r for r in read_runs(run_dir) if r.meta.split == "test" and r.meta.surface == "wet"]
    sub = tmp_path / "wet_only"
    write_runs(wet, sub)
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(sub), "--out", str(ev), "--force",
               "--no-progress", "--no-measurement-plots")
    assert r.exit_code == 0, r.output
    assert len(list((ev / "figures").glob("pie_*.png"))) == len(wet) < len(pies)
    assert json.loads((ev / "results.json").read_text())["files"]["predictions.npz"]["sha256"]


# ----------------------------------------------------------------------------- silent wrong answers


def test_period_mismatch_is_refused(tmp_path, tiny_runs, nw_model):
    fast = [r.with_meta(sample_period_s=0.02) for r in tiny_runs if r.meta.split == "test"]
    for r in fast:
        r.data["time"] = np.arange(len(r.data)) * 0.02
    write_runs(fast, tmp_path / "fast")
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(tmp_path / "fast"), "--out", str(tmp_path / "e"))
    assert r.exit_code == 2 and "sample period of 0.02 s" in r.output and "trained on 0.1 s" in r.output
    assert "--period 0.1" in r.output and not (tmp_path / "e").exists()


def test_training_runs_are_refused_unless_allowed(tmp_path, run_dir, nw_model):
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(tmp_path / "e"),
               "--split", "all", "--no-progress")
    assert r.exit_code == 2 and "were used to train or validate the model" in r.output
    assert "--allow-train-runs" in r.output and not (tmp_path / "e").exists()
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(run_dir), "--out", str(tmp_path / "e"),
               "--split", "all", "--allow-train-runs", "--no-progress", "--no-measurement-plots")
    assert r.exit_code == 0, r.output
    assert "warning:" in r.output and "overstates accuracy" in r.output


def test_split_auto_never_falls_back_to_training_runs(tmp_path, tiny_runs, nw_model):
    rec = json.loads((nw_model / "training_run.json").read_text())
    used = set(rec["train_run_ids"]) | set(rec["val_run_ids"])
    # no run marked test: auto takes the runs the model never saw, and says so
    unseen = [r.with_meta(split=None) for r in tiny_runs if r.run_id not in used]
    seen = [r.with_meta(split=None) for r in tiny_runs if r.run_id in used]
    write_runs(unseen + seen[:2], tmp_path / "mixed")
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(tmp_path / "mixed"), "--out", str(tmp_path / "e"),
               "--no-progress", "--no-measurement-plots")
    assert r.exit_code == 0, r.output
    assert f"evaluating the {len(unseen)} of {len(unseen) + 2} runs the model was not trained on" in r.output
    doc = json.loads((tmp_path / "e" / "results.json").read_text())
    assert {run["run_id"] for run in doc["runs"]} == {r.run_id for r in unseen}
    write_runs(seen, tmp_path / "seen")
    r = invoke("evaluate", "--model", str(nw_model), "--runs", str(tmp_path / "seen"), "--out", str(tmp_path / "e2"))
    assert r.exit_code == 2 and "every run was used to train or validate" in r.output


# ----------------------------------------------------------------------------- tune -> train, defaults, help


def test_train_takes_tunes_best_params(tmp_path, run_dir):
    best = tmp_path / "best_params.json"
    best.write_text(json.dumps({"hidden_sizes": [6, 4], "dropout": 0.25, "l1": 1e-5, "cell_activation": "tanh",
                                "normalisation": "minmax", "max_epochs": 2, "batch_size": 32,
                                "val_accuracy": 0.9, "trial": 3, "study": "lstm", "trials": {"complete": 1}}))
    out = tmp_path / "lstm"
    r = invoke("train", "--model", "lstm", "--runs", str(run_dir), "--out", str(out), "--params", str(best),
               "--l1", "2e-5", "--no-progress")
    assert r.exit_code == 0, r.output
    cfg = json.loads((out / "model.json").read_text())["config"]
    assert (cfg["hidden_sizes"], cfg["dropout"], cfg["cell_activation"], cfg["batch_size"], cfg["epochs"]) == \
        ([6, 4], 0.25, "tanh", 32, 2)
    assert cfg["l1"] == 2e-5  # the flag wins over the file
    assert json.loads((out / "training_run.json").read_text())["normalisation"] == "minmax"
    best.write_text(json.dumps({"hidden_sizes": [4], "bidirectional": True}))
    r = invoke("train", "--model", "lstm", "--runs", str(run_dir), "--out", str(tmp_path / "x"), "--params", str(best))
    assert r.exit_code == 2 and "unknown keys ['bidirectional']" in r.output


def test_one_default_normalisation_everywhere():
    import inspect

    from roadsurface.cli.lstm_cmds import tune_cmd
    from roadsurface.workflows.fitting import DEFAULT_NORMALISATION
    from roadsurface.workflows.reproduce import ReproduceOptions
    from roadsurface.workflows.train import train

    assert inspect.signature(tune_cmd).parameters["normalisation"].default.default.value == DEFAULT_NORMALISATION
    assert inspect.signature(train).parameters["normalisation"].default == DEFAULT_NORMALISATION
    assert ReproduceOptions(out=Path("x")).normalisation == DEFAULT_NORMALISATION


def test_version_and_help_teach():
    from roadsurface import __version__

    r = invoke("--version")
    assert r.exit_code == 0 and r.output.strip() == f"roadsurface {__version__}"
    r = invoke("--help", env={"COLUMNS": "80"})
    assert "roadsurface train --model nw --runs runs/ --out models/nw" in r.output  # examples, unbroken
    assert "Exit codes:" in r.output
    r = invoke("train", "--help", env={"COLUMNS": "80"})
    assert "--force" in r.output and "<bool>" not in r.output and "--params" in r.output
    r = invoke("reproduce", "--help", env={"COLUMNS": "200"})
    assert "2 shortest test runs per surface (6 of the 12)" in " ".join(r.output.split())


# ----------------------------------------------------------------------------- errors: one line, literal, no traceback


LONG = "d" * 110


@pytest.mark.parametrize("columns", ["40", "80", "200", None])
def test_errors_are_one_literal_line_at_any_width(tmp_path, run_dir, columns):
    env = {"COLUMNS": columns} if columns else {}
    if columns is None:
        env["COLUMNS"] = ""
    missing = tmp_path / LONG / "missing[x]"
    r = invoke("evaluate", "--model", str(missing), "--runs", str(run_dir), "--out", str(tmp_path / "e"), env=env)
    assert r.exit_code == 2
    assert error_lines(r) == [f"error: {missing}: not a saved model (no model.json)"], r.output
    weird = tmp_path / "nosuch[/]dir[bold]"
    r = invoke("inspect", str(weird), env=env)
    assert r.exit_code == 2 and error_lines(r) == [f"error: {weird}: no such run folder or file"], r.output
    no_traceback(r)


def test_paths_with_brackets_work(tmp_path, run_dir):
    odd = tmp_path / "runs[x]"
    run_dir.rename(odd)
    r = invoke("train", "--model", "nw", "--runs", str(odd), "--out", str(tmp_path / "m[/]"), "--no-progress")
    assert r.exit_code == 0, r.output
    assert f"saved {tmp_path / 'm[/]'}" in r.output


def test_unexpected_errors_are_one_line_and_debug_shows_the_traceback(tmp_path, run_dir, monkeypatch):
    from roadsurface.workflows import zoo as pipeline

    def bug(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise ZeroDivisionError("division by zero in a kernel")

    monkeypatch.setattr(pipeline, "fit_nw", bug)
    monkeypatch.delenv("ROADSURFACE_DEBUG", raising=False)
    r = invoke("train", "--model", "nw", "--runs", str(run_dir), "--out", str(tmp_path / "m"))
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert error_lines(r) == ["error: division by zero in a kernel (ZeroDivisionError; rerun with --debug for the "
                              "traceback)"]
    r = invoke("--debug", "train", "--model", "nw", "--runs", str(run_dir), "--out", str(tmp_path / "m"))
    assert r.exit_code == 1 and "Traceback" in r.output and "ZeroDivisionError" in r.output
    os.environ.pop("ROADSURFACE_DEBUG", None)


def test_cli_in_a_pipe_under_a_long_temporary_path(tmp_path):
    """Today's CI failure: Rich wrapped "not\\na saved model" at 80 columns under a long path."""
    deep = tmp_path / ("t" * 60) / ("u" * 60) / "model"
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    res = subprocess.run([sys.executable, "-m", "roadsurface.cli", "evaluate", "--model", str(deep), "--runs",
                          str(tmp_path), "--out", str(tmp_path / "e")], capture_output=True, text=True, env=env,
                         timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [f"error: {deep}: not a saved model (no model.json)"]


def test_docs_cite_only_files_that_exist():
    """ERRATA.md was cited five times but absent: it is shipped in docs/ now, and every link resolves."""
    import re

    root = Path(__file__).resolve().parents[2]
    docs = [*root.joinpath("docs").glob("*.md"), root / "README.md"]
    assert any("ERRATA.md" in d.read_text() for d in docs)
    for d in docs:
        for target in re.findall(r"\]\(([^)#:]+\.md)(?:#[^)]*)?\)", d.read_text()):
            assert (d.parent / target).is_file(), f"{d.name} links to missing {target}"
