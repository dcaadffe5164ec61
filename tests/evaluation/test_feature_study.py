"""Feature study: eq. 6.1 against scipy, mutual information, permutation importance, subset search, output."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import pearsonr
from sklearn.feature_selection import mutual_info_classif

from roadsurface._io import OutputExistsError
from roadsurface._warn import RoadsurfaceWarning
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.evaluation.feature_study import (
    FeatureStudy,
    PermutationImportance,
    channel_subset_search,
    mutual_information,
    pearson_channels,
    permutation_importance_windows,
    smallest_keeping,
    write_feature_study,
)


@pytest.fixture(scope="module")
def windows() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """300 windows of 10 samples and 15 channels; channel 3 follows mu, channel 7 follows it negatively."""
    rng = np.random.default_rng(0)
    mu = rng.choice([0.1, 0.5, 0.9], 300) + rng.normal(0, 0.03, 300)
    X = rng.normal(0, 1, (300, 10, 15))
    X[:, :, 3] += 4 * mu[:, None]
    X[:, :, 7] -= 2 * mu[:, None]
    labels = np.digitize(mu, [0.3, 0.7])
    return X, mu, labels


def test_pearson_matches_scipy(windows: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    X, mu, _ = windows
    r = pearson_channels(X, mu)
    assert list(r) == list(CHANNEL_NAMES)
    means = X.mean(axis=1)
    for j, name in enumerate(CHANNEL_NAMES):
        assert r[name] == pytest.approx(pearsonr(means[:, j], mu).statistic, abs=1e-12)
    assert r[CHANNEL_NAMES[3]] > 0.9 and r[CHANNEL_NAMES[7]] < -0.8
    # invariant to units and z-scoring, as eq. 6.1 is
    r2 = pearson_channels(3.6 * X + 10.0, mu)
    assert r2[CHANNEL_NAMES[3]] == pytest.approx(r[CHANNEL_NAMES[3]], abs=1e-12)


def test_pearson_constant_channel_and_bad_input(windows: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    X, mu, _ = windows
    Xc = X.copy()
    Xc[:, :, 5] = 0.25
    with pytest.warns(RoadsurfaceWarning, match=f"channel {CHANNEL_NAMES[5]} is constant"):
        r = pearson_channels(Xc, mu)
    assert np.isnan(r[CHANNEL_NAMES[5]]) and np.isfinite(r[CHANNEL_NAMES[4]])
    with pytest.raises(ValueError, match="mu is constant"):
        pearson_channels(X, np.full(len(X), 0.5))
    with pytest.raises(ValueError, match="mu has shape"):
        pearson_channels(X, mu[:-1])
    Xn = X.copy()
    Xn[4, 2, 6] = np.nan
    with pytest.raises(ValueError, match="non-finite value in window 4, channel 6"):
        pearson_channels(Xn, mu)
    with pytest.raises(ValueError, match="2 names for 15 channels"):
        pearson_channels(X, mu, ["a", "b"])


def test_mutual_information(windows: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    X, _, labels = windows
    mi = mutual_information(X, labels, seed=3)
    ref = mutual_info_classif(X.mean(axis=1), labels, discrete_features=False, random_state=3)
    assert list(mi.values()) == pytest.approx(ref.tolist())
    top = sorted(mi, key=mi.get, reverse=True)[:2]
    assert set(top) == {CHANNEL_NAMES[3], CHANNEL_NAMES[7]}
    noise = [mi[c] for j, c in enumerate(CHANNEL_NAMES) if j not in (3, 7)]
    assert max(noise) < 0.1 < mi[CHANNEL_NAMES[3]]
    with pytest.raises(ValueError, match="one class only"):
        mutual_information(X, np.zeros(len(X)))


class OnlyChannel3:
    """A fake classifier that reads only channel 3 (threshold on its window mean)."""

    def predict(self, X: np.ndarray) -> np.ndarray:
        return np.digitize(X[:, :, 3].mean(axis=1), [1.2, 2.8])


def test_permutation_importance_sees_only_the_used_channel(
    windows: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> None:
    X, _, labels = windows
    model = OnlyChannel3()
    X_before = X.copy()
    imp = permutation_importance_windows(model, X, labels, n_repeats=3, seed=1)
    assert imp.baseline > 0.9
    assert imp.drops.shape == (15, 3)
    mean = imp.mean
    assert mean[CHANNEL_NAMES[3]] > 0.4  # shuffled: about chance (1/3) instead of > 90 %
    assert all(mean[c] == 0.0 for j, c in enumerate(CHANNEL_NAMES) if j != 3)
    np.testing.assert_array_equal(X, X_before)  # the caller's windows are untouched
    # groups are permuted together; a group without channel 3 loses nothing
    g = permutation_importance_windows(model, X, labels, {"wheels": [0, 1, 2], "3+4": [3, 4]}, n_repeats=2)
    assert g.names == ("wheels", "3+4") and g.mean["wheels"] == 0.0 and g.mean["3+4"] > 0.4
    same = permutation_importance_windows(model, X, labels, n_repeats=3, seed=1)
    np.testing.assert_array_equal(same.drops, imp.drops)  # seeded
    with pytest.raises(ValueError, match="channel group 'bad' names channel"):
        permutation_importance_windows(model, X, labels, {"bad": [15]})
    with pytest.raises(ValueError, match=r"X must be windows \(n, W, C\)"):
        permutation_importance_windows(model, X[:, 0, :], labels)


def test_subset_search_on_a_synthetic_score() -> None:
    # channels 1 and 4 are useful (channel 1 more), 0 hurts a little, 2 and 3 do nothing
    weight = {0: -0.02, 1: 0.5, 2: 0.0, 3: 0.0, 4: 0.3}
    calls: list[tuple[int, ...]] = []

    def fit_score(s: tuple[int, ...]) -> float:
        calls.append(s)
        return 0.3 + sum(weight[c] for c in s)

    path = channel_subset_search(fit_score, 5)
    subsets = [p[0] for p in path]
    assert subsets == [(0, 1, 2, 3, 4), (1, 2, 3, 4), (1, 3, 4), (1, 4), (1,)]  # ties drop the lower channel
    assert [p[1] for p in path] == pytest.approx([1.08, 1.1, 1.1, 1.1, 0.8])
    assert len(calls) == len(set(calls)) == 1 + 5 + 4 + 3 + 2  # each subset scored once
    assert smallest_keeping(path, tolerance=0.01) == ((1, 4), pytest.approx(1.1))
    assert len(channel_subset_search(fit_score, 5, max_steps=2)) == 3
    with pytest.raises(ValueError, match=r"fit_score returned nan for channels \(0, 1\)"):
        channel_subset_search(lambda s: float("nan"), 2)


def study(X: np.ndarray, mu: np.ndarray, labels: np.ndarray) -> FeatureStudy:
    imp = permutation_importance_windows(OnlyChannel3(), X, labels, n_repeats=2)
    grp = permutation_importance_windows(OnlyChannel3(), X, labels, {"wheels": [0, 1, 2, 3]}, n_repeats=2)
    path = channel_subset_search(lambda s: 0.9 if 3 in s else 0.4, 15, max_steps=3)
    return FeatureStudy(tuple(CHANNEL_NAMES), pearson_channels(X, mu), mutual_information(X, labels),
                        {"fake": imp, "grouped": grp}, path, subset_model="fake", meta={"windows": len(X)})


def test_write_feature_study(tmp_path: Path, windows: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    result = study(*windows)
    out = tmp_path / "study"
    paths = write_feature_study(result, out)
    md = paths["markdown"].read_text()
    row = next(line for line in md.splitlines() if line.startswith(f"| {CHANNEL_NAMES[3]} |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[1]) == pytest.approx(result.pearson[CHANNEL_NAMES[3]], abs=5e-4) and cells[2] == "1"
    assert cells[4].startswith("+") and float(cells[4].split()[0]) > 40  # percentage points
    assert "| wheels | AVy_L1, AVy_L2, AVy_R1, AVy_R2 | +" in md and "Smallest subset within 0.01" in md
    assert "perm. grouped" not in md  # a model scored on channel groups has its own table
    doc = json.loads(paths["json"].read_text())
    assert doc["channels"] == list(CHANNEL_NAMES)
    assert doc["pearson_mu"][CHANNEL_NAMES[3]] == pytest.approx(result.pearson[CHANNEL_NAMES[3]])
    back = PermutationImportance.from_dict(doc["permutation_importance"]["fake"])
    np.testing.assert_allclose(back.drops, result.permutation["fake"].drops)
    assert len(doc["subset_search"]["path"]) == 4 and len(doc["subset_search"]["smallest_keeping"]["indices"]) == 12
    assert paths["figure"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in out.iterdir()) == ["feature_study.json", "feature_study.md", "feature_study.png"]
    with pytest.raises(OutputExistsError):
        write_feature_study(result, out)
    tiny = FeatureStudy(("a", "b"), {"a": 0.5, "b": float("nan")}, {"a": 0.1, "b": 0.0})
    write_feature_study(tiny, out, force=True)
    doc = json.loads(paths["json"].read_text())
    assert doc["channels"] == ["a", "b"] and doc["pearson_mu"]["b"] is None and doc["subset_search"] is None
    # a folder of other files is never replaced
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match="never replaced"):
        write_feature_study(result, other, force=True)
    assert (other / "notes.txt").read_text() == "keep"
