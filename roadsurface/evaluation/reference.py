"""The thesis's reference figures for the road-surface experiment, side by side with ours.

Two files of ``roadsurface/data/reference`` are read:

* ``thesis_catalog.csv`` - the 12 test runs of Table 5.5 with their query
  counts and the thesis's correct counts (Table 5.9 as counts, Sections 5.2
  and 5.3);
* ``thesis_results.json`` - the summary figures of Table 5.10 and the setup
  (hardware, bandwidth, K, LSTM architecture).

The thesis's per-run mean prediction times are given only in the running text
of Sections 5.2 (LSTM, Figures 5.5-5.16) and 5.3 (Nadaraya-Watson, Figures
5.17-5.28); they are tabulated in :data:`THESIS_RUN_PREDICT_SECONDS` below in
the order of Table 5.5.

Readings (see ``ERRATA.md``): Straight Driving at 240 km/h has 491 queries
(the LSTM paragraph's 419 does not add up to 2575); Rollover Steer (Wet) is at
85 km/h; Figure 5.28's queries were classified as Dry. Storage is given in
KB; we read 1 KB = 1024 bytes.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

import pandas as pd

from .metrics import DRASTICALLY_DIFFERENT_MANEUVERS

THESIS_MODELS: tuple[str, ...] = ("lstm", "nadaraya_watson")
"""The thesis's two estimators, by the key used in ``results.json``."""

MANEUVER_TITLES: dict[str, str] = {
    "double_lane_change": "Double Lane Change",
    "sine_sweep_steer": "Sine Sweep Steer",
    "rollover_steer": "Rollover Steer",
    "s_turn_clothoids": "S Turn with Clothoids",
    "straight": "Straight Driving",
    "side_drift": "Side Drift",
    "increasing_steer": "Increasing Steer",
    "increasing_speed": "Increasing Speed",
    "brake_in_turn": "Brake In Turn",
    "accelerate_and_brake": "Accelerate and Brake",
}
"""Maneuver names as the thesis prints them (Appendix A)."""

# Mean prediction time per query (s) of each test run, in Table 5.5 order:
# (LSTM, Section 5.2 text beside Figures 5.5-5.16; Nadaraya-Watson, Section 5.3
# text beside Figures 5.17-5.28).
THESIS_RUN_PREDICT_SECONDS: tuple[tuple[float, float], ...] = (
    (0.000424, 0.293),  # 80 km/h Increasing Steer (Ice)
    (0.000483, 0.262),  # Accelerate and Brake (Ice)
    (0.000409, 0.275),  # 240 km/h Straight Driving (Ice)
    (0.000474, 0.282),  # 80 km/h Brake In Turn (Ice)
    (0.000689, 0.265),  # 85 km/h Rollover Steer (Wet)
    (0.000833, 0.269),  # 220 km/h S Turn with Clothoids (Wet)
    (0.000969, 0.256),  # 115 km/h Side Drift (Wet)
    (0.000456, 0.256),  # 145 km/h Sine Sweep Steer (Wet)
    (0.000723, 0.263),  # 65 km/h Double Lane Change (Dry)
    (0.000548, 0.234),  # Increasing Speed (Dry)
    (0.000976, 0.254),  # 135 km/h Side Drift (Dry)
    (0.000416, 0.260),  # 95 km/h S Turn with Clothoids (Dry)
)

KB = 1024
"""Bytes per KB in the thesis's storage figures (our reading)."""


def run_title(maneuver: str | None, target_speed_kmh: float | None, surface: str | None) -> str:
    """A run's name as Table 5.9 prints it, e.g. ``80 km/h Increasing Steer (Ice)``.

    Example
    -------
    >>> run_title("increasing_steer", 80.0, "ice")
    '80 km/h Increasing Steer (Ice)'
    """
    name = MANEUVER_TITLES.get(maneuver or "", (maneuver or "unknown maneuver").replace("_", " "))
    speed = "" if target_speed_kmh is None else f"{target_speed_kmh:g} km/h "
    surf = f" ({surface.capitalize()})" if surface else ""
    return f"{speed}{name}{surf}"


def thesis_model_key(name: str) -> str | None:
    """The thesis estimator a model of ours is compared with, by name or kind.

    ``lstm*`` -> ``"lstm"``; ``nadaraya_watson*`` / ``nw*`` -> ``"nadaraya_watson"``;
    anything else -> ``None``.

    Example
    -------
    >>> thesis_model_key("nadaraya_watson_tuned")
    'nadaraya_watson'
    """
    n = name.lower()
    if "lstm" in n:
        return "lstm"
    if n.startswith("nadaraya") or n.startswith("nw") or "nadaraya_watson" in n:
        return "nadaraya_watson"
    return None


@dataclass(frozen=True)
class ThesisTestRun:
    """One test run of Table 5.5 with the thesis's results on it."""

    index: int
    surface: str
    mu: float
    maneuver: str
    target_speed_kmh: float | None
    queries: int
    lstm_correct: int
    nw_correct: int
    lstm_mean_predict_seconds: float
    nw_mean_predict_seconds: float

    @property
    def title(self) -> str:
        """Name as in Table 5.9."""
        return run_title(self.maneuver, self.target_speed_kmh, self.surface)

    def correct(self, model: str) -> int:
        """Correct queries of ``model`` (``"lstm"`` or ``"nadaraya_watson"``)."""
        return self.lstm_correct if _key(model) == "lstm" else self.nw_correct

    def accuracy(self, model: str) -> float:
        """Accuracy of ``model`` on this run."""
        return self.correct(model) / self.queries

    def mean_predict_seconds(self, model: str) -> float:
        """The thesis's mean prediction time per query of ``model`` on this run."""
        return self.lstm_mean_predict_seconds if _key(model) == "lstm" else self.nw_mean_predict_seconds

    def figure(self, model: str) -> str:
        """The thesis's pie-chart figure number: 5.5-5.16 (LSTM), 5.17-5.28 (NW)."""
        return f"5.{self.index + 4}" if _key(model) == "lstm" else f"5.{self.index + 16}"

    @property
    def appendix_figure(self) -> str:
        """The Appendix B measurement figure number, B.1-B.12."""
        return f"B.{self.index}"

    def matches(self, surface: str | None, maneuver: str | None, target_speed_kmh: float | None) -> bool:
        """True for a run of the same surface, maneuver and target speed."""
        if surface != self.surface or maneuver != self.maneuver:
            return False
        if self.target_speed_kmh is None or target_speed_kmh is None:
            return self.target_speed_kmh is None and target_speed_kmh is None
        return math.isclose(self.target_speed_kmh, target_speed_kmh, abs_tol=1e-6)


def _key(model: str) -> str:
    key = thesis_model_key(model)
    if key is None:
        raise ValueError(f"the thesis has no model like {model!r}; expected lstm or nadaraya_watson")
    return key


@dataclass(frozen=True)
class ThesisReference:
    """The thesis's road-surface figures: 12 test runs and two model summaries."""

    runs: tuple[ThesisTestRun, ...]
    road_surface: dict[str, Any]
    hardware: str

    @property
    def total_queries(self) -> int:
        """2575."""
        return sum(r.queries for r in self.runs)

    def match(
        self, surface: str | None, maneuver: str | None, target_speed_kmh: float | None
    ) -> ThesisTestRun | None:
        """The thesis test run with this surface, maneuver and speed, if any."""
        for r in self.runs:
            if r.matches(surface, maneuver, target_speed_kmh):
                return r
        return None

    def summary(self, model: str) -> dict[str, Any]:
        """Table 5.10 for ``model`` in the units of ``results.json``.

        Keys: ``correct``, ``queries``, ``accuracy``, ``correct_excluding``,
        ``queries_excluding``, ``accuracy_excluding``, ``train_seconds``,
        ``storage_bytes``, ``mean_predict_seconds`` (and ``storage_note``).
        """
        key = _key(model)
        doc = self.road_surface[key]
        kept = [r for r in self.runs if r.maneuver not in DRASTICALLY_DIFFERENT_MANEUVERS]
        c_ex = sum(r.correct(key) for r in kept)
        q_ex = sum(r.queries for r in kept)
        out: dict[str, Any] = {
            "correct": int(doc["correct"]),
            "queries": int(self.road_surface["test_queries"]),
            "accuracy": float(doc["accuracy"]),
            "correct_excluding": c_ex,
            "queries_excluding": q_ex,
            "accuracy_excluding": float(doc.get("accuracy_without_brake_in_turn_and_accelerate_and_brake", c_ex / q_ex)),
            "train_seconds": float(doc["train_seconds"]),
            "storage_bytes": int(round(float(doc["storage_kb"]) * KB)),
            "mean_predict_seconds": float(doc["mean_predict_seconds"]),
        }
        if "storage_note" in doc:
            out["storage_note"] = doc["storage_note"]
        if "train_setup" in doc:
            out["train_setup"] = doc["train_setup"]
        return out


def _read_text(name: str) -> str:
    return resources.files("roadsurface.data").joinpath(f"reference/{name}").read_text(encoding="utf-8")


def _blank(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v.strip())


def parse_reference(catalog_csv: str, results_json: str, where: str = "reference") -> ThesisReference:
    """Build a :class:`ThesisReference` from the texts of the two reference files."""
    df = pd.read_csv(io.StringIO(catalog_csv), dtype=str, keep_default_na=False)
    need = {"split", "surface", "mu", "maneuver", "target_speed_kmh", "queries", "thesis_lstm_correct", "thesis_nw_correct"}
    missing = need - set(df.columns)
    if missing:
        raise ValueError(f"{where}: thesis_catalog.csv lacks column(s) {', '.join(sorted(missing))}")
    test = df[df["split"] == "test"].reset_index(drop=True)
    if len(test) != len(THESIS_RUN_PREDICT_SECONDS):
        raise ValueError(f"{where}: expected {len(THESIS_RUN_PREDICT_SECONDS)} test runs, found {len(test)}")
    runs = []
    for i, row in enumerate(test.to_dict("records")):
        try:
            speed = None if _blank(row["target_speed_kmh"]) else float(row["target_speed_kmh"])
            q, lc, nc = int(row["queries"]), int(row["thesis_lstm_correct"]), int(row["thesis_nw_correct"])
        except ValueError as exc:
            raise ValueError(f"{where}: thesis_catalog.csv test row {i + 1}: {exc}") from None
        if not (0 <= lc <= q and 0 <= nc <= q):
            raise ValueError(f"{where}: test row {i + 1}: correct counts exceed {q} queries")
        lt, nt = THESIS_RUN_PREDICT_SECONDS[i]
        runs.append(
            ThesisTestRun(
                index=i + 1, surface=row["surface"], mu=float(row["mu"]), maneuver=row["maneuver"],
                target_speed_kmh=speed, queries=q, lstm_correct=lc, nw_correct=nc,
                lstm_mean_predict_seconds=lt, nw_mean_predict_seconds=nt,
            )
        )
    doc = json.loads(results_json)
    rs = doc["road_surface"]
    total = sum(r.queries for r in runs)
    if total != int(rs["test_queries"]):
        raise ValueError(f"{where}: test queries add up to {total}, thesis_results.json says {rs['test_queries']}")
    for key, attr in (("lstm", "lstm_correct"), ("nadaraya_watson", "nw_correct")):
        s = sum(getattr(r, attr) for r in runs)
        if s != int(rs[key]["correct"]):
            raise ValueError(f"{where}: {key} correct counts add up to {s}, summary says {rs[key]['correct']}")
    hardware = str(doc.get("_about", "")).partition("Hardware for all timings:")[2].strip() or "unknown"
    return ThesisReference(runs=tuple(runs), road_surface=rs, hardware=hardware)


@lru_cache(maxsize=1)
def load_reference() -> ThesisReference:
    """The thesis's figures shipped with the package (checked: counts add up to 2575 / 2321 / 2149).

    Example
    -------
    >>> ref = load_reference()
    >>> ref.total_queries, ref.summary("lstm")["correct"]
    (2575, 2321)
    """
    return parse_reference(_read_text("thesis_catalog.csv"), _read_text("thesis_results.json"), "roadsurface/data/reference")
