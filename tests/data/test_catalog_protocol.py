"""The ``protocol`` catalog: shipped file = generator, size, balance, speed and friction spread, CLI."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.catalog import BUILTIN_CATALOGS, MANEUVERS, SPEEDLESS_MANEUVERS, Catalog
from roadsurface.data.surfaces import MuToSurface
from roadsurface.simulator import protocol
from roadsurface.simulator.protocol import (
    MU_RANGES,
    SEED_BASE,
    balance_table,
    protocol_csv,
    shipped_path,
)

ENV = {"COLUMNS": "250", "NO_COLOR": "1"}
SPLIT_SIZES = {"train": 240, "val": 60, "test": 300}


@pytest.fixture(scope="module")
def generated() -> str:
    return protocol_csv()


@pytest.fixture(scope="module")
def frame() -> pd.DataFrame:
    return Catalog.load("protocol").to_frame()


def test_shipped_csv_equals_the_generator(generated: str) -> None:
    assert shipped_path().read_text(encoding="utf-8") == generated
    assert "protocol" in BUILTIN_CATALOGS
    assert [s.run_id for s in Catalog.protocol()] == [s.run_id for s in protocol.protocol_catalog()]


def test_split_sizes_and_exact_surface_balance(frame: pd.DataFrame) -> None:
    assert frame["split"].value_counts().to_dict() == SPLIT_SIZES
    assert frame["run_id"].is_unique
    counts = frame.groupby(["split", "surface"]).size().unstack()
    for split, n in SPLIT_SIZES.items():
        assert counts.loc[split].to_numpy().tolist() == [n // 3] * 3, split
    # blocks of three: the same maneuver, speed and duration on every surface
    per = frame.groupby(["split", "maneuver", "surface"])
    for col in ("target_speed_kmh", "duration_s", "queries"):
        vals = per[col].apply(lambda s: tuple(s.fillna(-1.0)))
        wide = vals.unstack("surface")
        assert (wide["ice"] == wide["wet"]).all() and (wide["wet"] == wide["dry"]).all(), col
    test = frame[frame["split"] == "test"]
    assert set(test["maneuver"]) == set(MANEUVERS)
    assert (test.groupby("maneuver").size() == 30).all()


def test_speeds_cover_the_whole_range_on_every_surface(frame: pd.DataFrame) -> None:
    speeded = frame[~frame["maneuver"].isin(SPEEDLESS_MANEUVERS)]
    assert frame.loc[frame["maneuver"].isin(SPEEDLESS_MANEUVERS), "target_speed_kmh"].isna().all()
    for (split, surface), g in speeded.groupby(["split", "surface"]):
        v = g["target_speed_kmh"].to_numpy(float)
        assert v.min() >= 20.0 and v.max() <= 200.0
        if split == "test":  # ice too: unlike the thesis catalog (ice <= 120 km/h)
            assert v.min() < 38.0 and v.max() > 182.0, surface
            hist = np.histogram(v, bins=10, range=(20.0, 200.0))[0]
            assert hist.tolist() == [8] * 10, (surface, hist)  # stratified: 8 maneuvers x one per 18 km/h band
    t = balance_table()
    band_cols = [c for c in t.columns if c[1] != "-"]
    test = t.loc["test"]
    assert (test[band_cols].loc[[m for m in MANEUVERS if m not in SPEEDLESS_MANEUVERS]] == 2).all().all()
    assert int(t.to_numpy().sum()) == 600


def test_mu_is_continuous_and_inside_each_class(frame: pd.DataFrame) -> None:
    lookup = MuToSurface()
    assert (lookup(frame["mu"].to_numpy()) == frame["surface"].map({"ice": 0, "wet": 1, "dry": 2})).all()
    for (split, surface), g in frame.groupby(["split", "surface"]):
        lo, hi = MU_RANGES[str(surface)]
        mu = g["mu"].to_numpy(float)
        assert mu.min() >= lo and mu.max() <= hi
        assert np.unique(mu).size >= 0.9 * mu.size, (split, surface)
        if split == "test":  # spread over the band, not 0.1 / 0.5 / 0.9
            hist = np.histogram(mu, bins=5, range=(lo, hi))[0]
            assert hist.min() >= 15, (surface, hist)
    assert MU_RANGES["ice"][1] < 0.4 <= MU_RANGES["wet"][0] and MU_RANGES["wet"][1] < 0.7 <= MU_RANGES["dry"][0]
    # friction is not tied to speed within a surface
    test = frame[(frame["split"] == "test") & frame["target_speed_kmh"].notna()]
    for _, g in test.groupby("surface"):
        assert abs(np.corrcoef(g["mu"], g["target_speed_kmh"])[0, 1]) < 0.3


def test_seeds_durations_and_queries(frame: pd.DataFrame) -> None:
    assert frame["seed"].is_unique
    for split, base in SEED_BASE.items():
        seeds = frame.loc[frame["split"] == split, "seed"]
        assert seeds.min() == base and seeds.max() == base + SPLIT_SIZES[split] - 1
    thesis_seeds = {s.seed for s in Catalog.thesis()} | {s.seed for s in Catalog.transitions()}
    assert not thesis_seeds & set(frame["seed"])
    assert frame["duration_s"].between(10.0, 25.0).all()
    np.testing.assert_array_equal(frame["queries"], np.round(frame["duration_s"] / 0.1).astype(int) + 1 - 9)
    assert frame["patches"].eq("").all()


def test_balance_table_rejects_bad_bands() -> None:
    with pytest.raises(ValueError, match="increasing"):
        balance_table(bands_kmh=(20.0, 10.0))
    with pytest.raises(ValueError, match=r"run pr_test_\w+: target speed [\d.]+ km/h is outside"):
        balance_table(Catalog.protocol().filter(split="test"), bands_kmh=(20.0, 100.0))


def test_cli_catalog_protocol_prints_totals(frame: pd.DataFrame) -> None:
    res = CliRunner().invoke(app, ["catalog", "protocol", "--format", "csv"], env=ENV)
    assert res.exit_code == 0, res.stderr
    q = int(frame.loc[frame["split"] == "test", "queries"].sum())
    assert f"runs: 600 (train 240, val 60, test 300); test queries: {q}" in res.stderr
    assert len(pd.read_csv(io.StringIO(res.stdout))) == 600
    res = CliRunner().invoke(app, ["catalog", "protocol", "--split", "val"], env=ENV)
    assert res.exit_code == 0 and "runs: 60 (val 60); test queries: 0" in res.stdout


def test_main_check_and_refused_overwrite(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert protocol.main(["--check"]) == 0
    out = tmp_path / "p.csv"
    assert protocol.main(["--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == protocol_csv()
    with pytest.raises(Exception, match="exists"):
        protocol.main(["--out", str(out)])
    out.write_text("run_id\n", encoding="utf-8")
    assert protocol.main(["--out", str(out), "--check"]) == 1
    assert "differs" in capsys.readouterr().out
