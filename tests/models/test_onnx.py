"""ONNX export of the LSTM estimators: ONNX Runtime must reproduce PyTorch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from roadsurface._io import OutputExistsError
from roadsurface.models.neural import LSTMClassifier, LSTMRegressor
from roadsurface.models.onnx_export import export_onnx, onnx_session


@pytest.fixture(autouse=True)
def one_thread():  # type: ignore[no-untyped-def]
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _windows(n: int, c: int = 15) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(n, 10, c)).astype(np.float32)
    return X, rng.integers(0, 3, n)


@pytest.mark.parametrize("act", ["relu", "tanh"])
def test_classifier_onnx_matches_pytorch(tmp_path: Path, act: str) -> None:
    X, y = _windows(64)
    clf = LSTMClassifier(hidden_sizes=(12, 5, 9), cell_activation=act, epochs=2, batch_size=16,
                         patience=None).fit(X, y)
    path = export_onnx(clf, tmp_path / "m.onnx")
    proto = onnx.load(str(path))
    lstm_nodes = [n for n in proto.graph.node if n.op_type == "LSTM"]
    assert len(lstm_nodes) == 3
    acts = [a for a in lstm_nodes[0].attribute if a.name == "activations"][0].strings
    assert [s.decode() for s in acts] == ["Sigmoid", act.capitalize(), act.capitalize()]
    sess = onnx_session(path)
    for batch in (X, X[:1]):  # batched and single query (dynamic batch axis)
        got = sess.run(None, {"windows": batch})[0]
        with torch.inference_mode():
            ref = torch.softmax(clf.network_(torch.from_numpy(batch)), dim=1).numpy()
        np.testing.assert_allclose(got, ref, atol=1e-5, rtol=0)
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["cell_activation"] == act and meta["classes"] == "0,1,2"
    with pytest.raises(OutputExistsError):
        export_onnx(clf, path)


def test_regressor_onnx_matches_pytorch(tmp_path: Path) -> None:
    X, _ = _windows(50, c=3)
    y = 40.0 * X[:, -1, 0] + 7.0
    reg = LSTMRegressor(epochs=2, feature_names=["theta", "x", "V"]).fit(X, y)
    sess = onnx_session(export_onnx(reg, tmp_path / "r.onnx"))
    got = sess.run(None, {"windows": X})[0][:, 0]
    np.testing.assert_allclose(got, reg.predict(X), atol=1e-5 * 40, rtol=1e-5)


def test_export_command(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from roadsurface.cli import app

    X, y = _windows(40)
    LSTMClassifier(hidden_sizes=(6,), epochs=1, patience=None).fit(X, y).save(tmp_path / "m")
    out = tmp_path / "m.onnx"
    res = CliRunner().invoke(app, ["export", str(tmp_path / "m"), "--format", "onnx", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "max difference" in res.output and out.stat().st_size > 0
    res = CliRunner().invoke(app, ["export", str(tmp_path / "m"), "--out", str(out)])
    assert res.exit_code == 2 and "exists" in res.output
    res = CliRunner().invoke(app, ["export", str(tmp_path / "missing"), "--out", str(tmp_path / "x.onnx")])
    assert res.exit_code == 2 and "not a saved model" in " ".join(res.output.split())


def test_exporter_and_estimators_do_not_import_each_other(tmp_path: Path) -> None:
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import roadsurface.models.onnx_export\n"
        "assert not any(m.startswith('roadsurface.models.neural') for m in sys.modules), 'exporter imports neural'\n"
        "import roadsurface.models.neural\n"
        "del sys.modules['roadsurface.models.onnx_export']\n"
        "import numpy as np\n"
        "from roadsurface.models.neural import LSTMClassifier\n"
        "LSTMClassifier(hidden_sizes=(3,), epochs=1, patience=None).fit(np.zeros((6, 2, 3)), [0, 1] * 3)\n"
        "assert 'roadsurface.models.onnx_export' not in sys.modules, 'fit imports the exporter'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr


def test_export_from_plain_spec(tmp_path: Path) -> None:
    X, y = _windows(30)
    clf = LSTMClassifier(hidden_sizes=(5,), epochs=1, patience=None).fit(X, np.array(["a", "b", "c"])[y])
    spec = clf.lstm_spec()
    assert spec.hidden_sizes == (5,) and spec.classes == ("a", "b", "c")
    assert isinstance(spec.head_weight, np.ndarray) and spec.layers[0][0].shape == (20, 15)
    sess = onnx_session(export_onnx(spec, tmp_path / "s.onnx"))
    np.testing.assert_allclose(sess.run(None, {"windows": X})[0], clf.predict_proba(X), atol=1e-6)
    meta = {p.key: p.value for p in onnx.load(str(tmp_path / "s.onnx")).metadata_props}
    assert meta["classes"] == "a,b,c"


@pytest.mark.parametrize("method", ["zscore", "thesis"])
def test_export_folds_the_normaliser_so_the_graph_takes_raw_thesis_units(tmp_path: Path, method: str) -> None:
    from roadsurface.data.channels import CHANNEL_NAMES, CHANNELS, from_si, to_si
    from roadsurface.data.windows import Normaliser
    from roadsurface.models.onnx_export import RAW_INPUT_NAME, check_onnx_export

    rng = np.random.default_rng(0)
    # magnitudes of real runs in SI: wheel speeds ~ 60 rad/s, torques ~ 500 N m, speed ~ 30 m/s
    centre = np.array([60.0] * 4 + [0.1, 1.0, 2.0] + [500.0] * 4 + [2.0, 0.3, 30.0, 0.2])
    spread = np.array([5.0] * 4 + [0.2, 2.0, 2.0] + [300.0] * 4 + [1.0, 0.5, 5.0, 0.3])
    si = centre + spread * rng.normal(size=(60, 10, 15))
    norm = Normaliser(method).fit_array(si.reshape(-1, 15))
    clf = LSTMClassifier(hidden_sizes=(4,), epochs=1, patience=None, normaliser=norm).fit(
        norm.transform(si), rng.integers(0, 3, 60))
    path = export_onnx(clf, tmp_path / "raw.onnx")
    proto = onnx.load(str(path))
    assert [i.name for i in proto.graph.input] == [RAW_INPUT_NAME]
    assert [n.op_type for n in proto.graph.node[:3]] == ["Sub", "Mul", "Transpose"]
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["input_name"] == RAW_INPUT_NAME and meta["input_shape"] == "batch,10,15"
    assert meta["input_units"] == "thesis" and meta["normalisation"] == method
    assert meta["channels"].split(",") == list(CHANNEL_NAMES)
    assert meta["channel_units"].split(",") == [c.unit for c in CHANNELS]
    assert meta["channel_units"].startswith("rpm,rpm,rpm,rpm,deg/s,g,g,Nm") and meta["surfaces"] == "ice,wet,dry"
    raw = from_si(si).astype(np.float32)  # what a run file carries
    got = onnx_session(path).run(None, {RAW_INPUT_NAME: raw})[0]
    ref = clf.predict_proba(norm.transform(to_si(raw.astype(np.float64))))
    np.testing.assert_allclose(got, ref, atol=1e-5, rtol=0)
    assert check_onnx_export(path, clf) < 1e-5
    # without the normaliser folded in: the estimators' own normalised input
    plain = onnx.load(str(export_onnx(clf, tmp_path / "plain.onnx", normalise=False)))
    assert [i.name for i in plain.graph.input] == ["windows"]
    assert {p.key: p.value for p in plain.metadata_props}["input_units"] == "normalised"
    assert check_onnx_export(tmp_path / "plain.onnx", clf) < 1e-5
