"""Chapter 4 examples as commands: Table 4.1 / Figure 4.1 and Figures 4.3-4.5."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.models.examples import parabola, parabola_training
from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonRegressor

PNG = b"\x89PNG\r\n\x1a\n"


def test_knn_example_command(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["examples", "knn", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "Blue" in res.output
    assert (tmp_path / "figure_4_1_knn.png").read_bytes()[:8] == PNG
    doc = json.loads((tmp_path / "knn_example.json").read_text())
    assert doc["prediction"] == "Blue" and doc["votes"] == {"Blue": 3, "Green": 1, "Red": 1}
    again = runner.invoke(app, ["examples", "knn", "--out", str(tmp_path)])
    assert again.exit_code == 2
    assert runner.invoke(app, ["examples", "knn", "--out", str(tmp_path), "--force"]).exit_code == 0


def test_nw_parabola_command_figures_and_numbers(tmp_path):
    res = CliRunner().invoke(app, ["examples", "nw-parabola", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "nw_parabola.json").read_text())
    figs = doc["figures"]
    assert {f: figs[f]["bandwidth"] for f in figs} == {"4.3": 1.9, "4.4": 0.5, "4.5": 4.0}
    for st in figs.values():
        assert (tmp_path / st["figure"]).read_bytes()[:8] == PNG
        assert len(st["x"]) == 25 and st["x"][0] == -50 and st["x"][-1] == 50
    # overfitting (0.5) and underfitting (4) are both worse than 1.9 inside the domain
    assert figs["4.3"]["rmse_interior"] < figs["4.4"]["rmse_interior"]
    assert figs["4.3"]["rmse_interior"] < figs["4.5"]["rmse_interior"]
    # sigma = 4: the curvature bias sigma^2 f''/2 = -16 dominates the noise
    assert figs["4.5"]["mean_error_central"] == pytest.approx(-16.0, abs=3.0)


@pytest.mark.parametrize("sigma", [1.9, 4.0])
def test_noise_free_bias_equals_theory(sigma):
    # On a unit grid the Gaussian-weighted mean of (x_i - x)^2 is sigma^2 (to e^(-2 pi^2 sigma^2)),
    # so for f = x - x^2 the local-constant estimate is f(x) - sigma^2 away from the ends.
    x, y = parabola_training(noise_std=0.0)
    xq = np.linspace(-50 + 5 * sigma, 50 - 5 * sigma, 17)
    pred = NadarayaWatsonRegressor(bandwidth=sigma, n_neighbors=None).fit(x[:, None], y).predict(xq[:, None])
    np.testing.assert_allclose(pred - parabola(xq), -(sigma**2), atol=2e-3)
