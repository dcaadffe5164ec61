"""The leaderboard: every model on the same windows, with intervals, in Markdown, JSON and a figure.

One :class:`LeaderboardEntry` is one model scored on one catalog's test runs
(``"thesis"``: the thesis's 12 test runs; ``"protocol"``: the protocol
catalog's). :func:`write_leaderboard` writes, atomically and never over an
existing file without ``force``:

* ``leaderboard.md`` - one Markdown table per catalog, sorted by accuracy
  (best first), the accuracy written with its 95 % run-bootstrap interval as
  ``95.1 % (93.0-96.8)`` (:mod:`roadsurface.evaluation.intervals`), beside
  per-surface recall, macro F1, ECE, Brier score, log loss, mu RMSE and
  interval coverage, training time, single and batched prediction time per
  window and storage;
* ``leaderboard.json`` - a list with one object per model and catalog
  (:meth:`LeaderboardEntry.to_dict`): ``name``, ``catalog``, ``accuracy``
  (the point estimate), ``accuracy_interval`` (the :class:`Interval`) and the
  rest, JSON-safe (NaN written as null); :func:`read_leaderboard` reads it back;
* ``leaderboard.png`` - accuracy with its interval per model and catalog, and
  the ECE in a second panel.

Units: seconds for training, milliseconds per window for prediction (the
single path: one window per call; batched: one call over all windows, divided
by their number, as :mod:`roadsurface.evaluation.scoring` times them), bytes
for storage.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from .._io import atomic_path, check_output_file, read_json, write_json, write_text  # noqa: E402
from ..data.surfaces import SURFACE_NAMES  # noqa: E402
from .intervals import (  # noqa: E402
    DEFAULT_LEVEL,
    DEFAULT_N_BOOT,
    Interval,
    bootstrap_runs,
    bootstrap_runs_and_seeds,
    mu_metrics,
)
from .probability import (  # noqa: E402
    brier_score,
    expected_calibration_error,
    log_loss,
    macro_f1,
    per_surface_recall,
)

MARKDOWN_FILE = "leaderboard.md"
JSON_FILE = "leaderboard.json"
FIGURE_FILE = "leaderboard.png"

CATALOG_TITLES = {"thesis": "Thesis test runs (Table 5.5)", "protocol": "Protocol catalog test runs"}
"""Headings of the catalogs the benchmark knows; any other catalog is titled by its name."""


def _opt_float(v: Any, where: str, key: str) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{where}: {key} must be a number or null, got {v!r}")
    return float(v)


def _json_num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass(frozen=True)
class LeaderboardEntry:
    """One model on one catalog's test runs.

    Attributes
    ----------
    name : str
        Model key (``"lstm"``, ``"lightgbm_both"``, ``"slip_slope"``, ...).
    family : str
        Model family (``"lstm"``, ``"nadaraya_watson"``, ``"gbm"``, ``"baseline"``, ...).
    features : str
        Feature set (``"raw"``, ``"derived"``, ``"both"``; ``"-"`` where it does not apply).
    catalog : str
        Catalog whose test runs were scored (``"thesis"``, ``"protocol"``).
    accuracy : Interval
        Accuracy with its run (or seed-and-run) bootstrap interval.
    recall : mapping surface -> float or None
        Per-surface recall (``ice``, ``wet``, ``dry``).
    macro_f1, ece, brier, log_loss : float or None
        Macro F1 over the surfaces present; probability metrics (None without probabilities).
    mu_rmse, mu_coverage : float or None
        Friction-coefficient RMSE and prediction-interval coverage (None without mu).
    train_seconds : float or None
        Wall time of ``fit``.
    predict_ms_single, predict_ms_batched : float or None
        Prediction time per window in milliseconds, one window per call and batched.
    storage_bytes : int or None
        Size of the saved model folder.
    n_seeds : int
        Training seeds pooled.
    seeds : tuple of int
        Those seeds.
    notes : str
        Free text (shown under the table).
    """

    name: str
    family: str
    features: str
    catalog: str
    accuracy: Interval
    recall: Mapping[str, float | None] = field(default_factory=dict)
    macro_f1: float | None = None
    ece: float | None = None
    brier: float | None = None
    log_loss: float | None = None
    mu_rmse: float | None = None
    mu_coverage: float | None = None
    train_seconds: float | None = None
    predict_ms_single: float | None = None
    predict_ms_batched: float | None = None
    storage_bytes: int | None = None
    n_seeds: int = 1
    seeds: tuple[int, ...] = ()
    notes: str = ""

    def __post_init__(self) -> None:
        where = f"leaderboard entry {self.name!r} ({self.catalog})"
        if not self.name or not isinstance(self.name, str):
            raise ValueError(f"leaderboard entry: name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.accuracy, Interval):
            raise ValueError(f"{where}: accuracy must be an Interval, got {type(self.accuracy).__name__}")
        unknown = set(self.recall) - set(SURFACE_NAMES)
        if unknown:
            raise ValueError(f"{where}: recall has unknown surface(s) {sorted(unknown)}; use {list(SURFACE_NAMES)}")
        if self.n_seeds < 1:
            raise ValueError(f"{where}: n_seeds must be >= 1, got {self.n_seeds}")
        object.__setattr__(self, "recall", {k: self.recall.get(k) for k in SURFACE_NAMES})
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if self.seeds and len(self.seeds) != self.n_seeds:
            raise ValueError(f"{where}: {len(self.seeds)} seeds listed but n_seeds is {self.n_seeds}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form: ``accuracy`` is the point estimate, ``accuracy_interval`` the interval."""
        return {
            "name": self.name, "family": self.family, "features": self.features, "catalog": self.catalog,
            "accuracy": _json_num(self.accuracy.estimate),
            "accuracy_interval": self.accuracy.to_dict(),
            "recall": {k: _json_num(self.recall.get(k)) for k in SURFACE_NAMES},
            "macro_f1": _json_num(self.macro_f1), "ece": _json_num(self.ece),
            "brier": _json_num(self.brier), "log_loss": _json_num(self.log_loss),
            "mu_rmse": _json_num(self.mu_rmse), "mu_coverage": _json_num(self.mu_coverage),
            "train_seconds": _json_num(self.train_seconds),
            "predict_ms_single": _json_num(self.predict_ms_single),
            "predict_ms_batched": _json_num(self.predict_ms_batched),
            "storage_bytes": None if self.storage_bytes is None else int(self.storage_bytes),
            "n_seeds": int(self.n_seeds), "seeds": [int(s) for s in self.seeds], "notes": self.notes,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "leaderboard entry") -> LeaderboardEntry:
        """Inverse of :meth:`to_dict`; a ValueError names ``where`` and the key."""
        if not isinstance(d, Mapping):
            raise ValueError(f"{where}: expected an object, got {type(d).__name__}")
        for key in ("name", "accuracy", "accuracy_interval", "catalog"):
            if key not in d:
                raise ValueError(f"{where}: missing key {key!r}")
        acc = Interval.from_dict(d["accuracy_interval"], f"{where}: accuracy_interval")
        point = _opt_float(d["accuracy"], where, "accuracy")
        if point is not None and not math.isclose(point, acc.estimate, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(f"{where}: accuracy {point} differs from accuracy_interval.estimate {acc.estimate}")
        recall = d.get("recall") or {}
        if not isinstance(recall, Mapping):
            raise ValueError(f"{where}: recall must be an object, got {recall!r}")
        seeds = d.get("seeds") or []
        if not isinstance(seeds, list) or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
            raise ValueError(f"{where}: seeds must be a list of integers, got {seeds!r}")
        storage = d.get("storage_bytes")
        if storage is not None and (isinstance(storage, bool) or not isinstance(storage, int)):
            raise ValueError(f"{where}: storage_bytes must be an integer or null, got {storage!r}")
        n_seeds = d.get("n_seeds", 1)
        if isinstance(n_seeds, bool) or not isinstance(n_seeds, int):
            raise ValueError(f"{where}: n_seeds must be an integer, got {n_seeds!r}")
        try:
            return cls(
                name=str(d["name"]), family=str(d.get("family", "")), features=str(d.get("features", "-")),
                catalog=str(d["catalog"]), accuracy=acc,
                recall={str(k): _opt_float(v, where, f"recall.{k}") for k, v in recall.items()},
                **{k: _opt_float(d.get(k), where, k) for k in (
                    "macro_f1", "ece", "brier", "log_loss", "mu_rmse", "mu_coverage", "train_seconds",
                    "predict_ms_single", "predict_ms_batched")},
                storage_bytes=storage, n_seeds=n_seeds, seeds=tuple(seeds), notes=str(d.get("notes", "")),
            )
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None


# ------------------------------------------------------------------------------------ building


def _mean_or_none(values: Sequence[float | None]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


def score_entry(
    name: str,
    *,
    family: str,
    features: str,
    catalog: str,
    y_true: npt.ArrayLike,
    run_ids: npt.ArrayLike,
    y_pred: npt.ArrayLike | Mapping[int, npt.ArrayLike],
    proba: npt.ArrayLike | Mapping[int, npt.ArrayLike] | None = None,
    mu_true: npt.ArrayLike | None = None,
    mu_pred: npt.ArrayLike | Mapping[int, npt.ArrayLike] | None = None,
    mu_interval: tuple[npt.ArrayLike, npt.ArrayLike] | Mapping[int, tuple[npt.ArrayLike, npt.ArrayLike]] | None = None,
    n_boot: int = DEFAULT_N_BOOT,
    level: float = DEFAULT_LEVEL,
    seed: int = 0,
    **costs: Any,
) -> LeaderboardEntry:
    """Score one model's predictions into a :class:`LeaderboardEntry`.

    Predictions are one array (one trained model) or a mapping training seed
    -> array (one model per seed, all on the same windows). The accuracy
    interval is :func:`~roadsurface.evaluation.intervals.bootstrap_runs`
    (one model) or :func:`~roadsurface.evaluation.intervals.bootstrap_runs_and_seeds`;
    the other metrics are the mean over seeds of each seed's value on all windows.

    Parameters
    ----------
    name, family, features, catalog : str
        As in :class:`LeaderboardEntry`.
    y_true : array of int, shape (n,)
        True surfaces (0 ice, 1 wet, 2 dry).
    run_ids : array of str, shape (n,)
        Run of each window.
    y_pred : array of int, shape (n,), or mapping seed -> array
        Predicted surfaces (NO_ESTIMATE -1 counts as wrong).
    proba : array, shape (n, 3), or mapping seed -> array, optional
        Probabilities (for ECE, Brier, log loss).
    mu_true : array of float, shape (n,), optional
        True mu of each window.
    mu_pred : array of float, shape (n,), or mapping seed -> array, optional
        Predicted mu.
    mu_interval : (lower, upper), or mapping seed -> (lower, upper), optional
        mu prediction interval.
    n_boot, level, seed
        Of the accuracy interval.
    **costs
        ``train_seconds``, ``predict_ms_single``, ``predict_ms_batched``,
        ``storage_bytes``, ``notes`` (passed to the entry).

    Returns
    -------
    LeaderboardEntry

    Examples
    --------
    >>> e = score_entry("m", family="fake", features="raw", catalog="thesis", y_true=[0, 1, 2, 2],
    ...                 run_ids=["a", "a", "b", "b"], y_pred=[0, 1, 2, 0], n_boot=100)
    >>> e.accuracy.estimate, e.recall["dry"]
    (0.75, 0.5)
    """
    def per_seed(x: Any) -> dict[int, Any] | None:
        if x is None:
            return None
        return {int(k): v for k, v in x.items()} if isinstance(x, Mapping) else {0: x}

    preds = per_seed(y_pred)
    assert preds is not None
    multi = isinstance(y_pred, Mapping)
    seeds = tuple(preds)
    y = np.asarray(y_true)
    if multi:
        acc = bootstrap_runs_and_seeds("accuracy", y, preds, run_ids, n_boot=n_boot, level=level, seed=seed)
    else:
        acc = bootstrap_runs("accuracy", y, preds[0], run_ids, n_boot=n_boot, level=level, seed=seed)
    recalls = [per_surface_recall(y, p) for p in preds.values()]
    recall = {k: _mean_or_none([r[k] for r in recalls]) for k in SURFACE_NAMES}
    out: dict[str, Any] = {"macro_f1": _mean_or_none([macro_f1(y, p) for p in preds.values()])}
    probas = per_seed(proba)
    if probas is not None:
        out["ece"] = _mean_or_none([expected_calibration_error(p, y) for p in probas.values()])
        out["brier"] = _mean_or_none([brier_score(p, y) for p in probas.values()])
        out["log_loss"] = _mean_or_none([log_loss(p, y) for p in probas.values()])
    mus = per_seed(mu_pred)
    if mus is not None:
        if mu_true is None:
            raise ValueError(f"model {name!r}: mu_pred given without mu_true")
        ivs = per_seed(mu_interval) or {}
        ms = [mu_metrics(mu_true, m, *(ivs[s] if s in ivs else (None, None))) for s, m in mus.items()]
        out["mu_rmse"] = _mean_or_none([m["rmse"] for m in ms])
        if ivs:
            out["mu_coverage"] = _mean_or_none([m["coverage"] for m in ms])
    allowed = {"train_seconds", "predict_ms_single", "predict_ms_batched", "storage_bytes", "notes"}
    extra = set(costs) - allowed
    if extra:
        raise ValueError(f"model {name!r}: unknown keyword(s) {sorted(extra)}; use {sorted(allowed)}")
    return LeaderboardEntry(
        name=name, family=family, features=features, catalog=catalog, accuracy=acc, recall=recall,
        n_seeds=len(seeds), seeds=seeds if multi else (), **out, **costs,
    )


# ------------------------------------------------------------------------------------ writing


def _check_unique(entries: Sequence[LeaderboardEntry]) -> None:
    seen: set[tuple[str, str]] = set()
    for e in entries:
        key = (e.catalog, e.name)
        if key in seen:
            raise ValueError(f"leaderboard: model {e.name!r} appears twice in catalog {e.catalog!r}")
        seen.add(key)


def by_catalog(entries: Sequence[LeaderboardEntry]) -> dict[str, list[LeaderboardEntry]]:
    """Entries per catalog (catalogs in first-seen order), each sorted by accuracy, best first (ties by name)."""
    out: dict[str, list[LeaderboardEntry]] = {}
    for e in entries:
        out.setdefault(e.catalog, []).append(e)

    def key(e: LeaderboardEntry) -> tuple[float, str]:
        a = e.accuracy.estimate
        return (-a if math.isfinite(a) else math.inf, e.name)

    return {c: sorted(v, key=key) for c, v in out.items()}


def _cell(x: float | None, fmt: str = "{:.3f}") -> str:
    return "-" if x is None or not math.isfinite(x) else fmt.format(x)


def _pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.1f} %"


def _storage(n: int | None) -> str:
    if n is None:
        return "-"
    for unit, size in (("GB", 1024**3), ("MB", 1024**2), ("KB", 1024)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} B"


def _md_escape(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def leaderboard_markdown(entries: Sequence[LeaderboardEntry], title: str = "Leaderboard") -> str:
    """The Markdown of :data:`MARKDOWN_FILE` (one table per catalog, best accuracy first)."""
    _check_unique(entries)
    lines = [f"# {title}", ""]
    if entries:
        iv = entries[0].accuracy
        lines += [
            f"Accuracy with its {100 * iv.level:.0f} % percentile bootstrap interval over test runs "
            f"({iv.n_boot} resamples; over training seeds too where a model has several), "
            "sorted best first. Recall per surface (ice / wet / dry), macro F1, expected calibration "
            "error (10 bins), multi-class Brier score and log loss; mu RMSE and the coverage of the mu "
            "prediction interval; training time; prediction time per window, one window per call and "
            "batched; size of the saved model.", "",
        ]
    head = ("| # | Model | Family | Features | Accuracy (95 % CI) | Recall ice / wet / dry | Macro F1 | ECE "
            "| Brier | Log loss | mu RMSE | mu coverage | Train | Predict 1 (ms) | Predict batch (ms) "
            "| Storage | Seeds |")
    rule = "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"
    for catalog, rows in by_catalog(entries).items():
        lines += [f"## {CATALOG_TITLES.get(catalog, catalog)}", "", head, rule]
        notes = []
        for i, e in enumerate(rows, 1):
            rec = " / ".join(_pct(e.recall.get(k)) for k in SURFACE_NAMES)
            lines.append(
                f"| {i} | {_md_escape(e.name)} | {_md_escape(e.family)} | {_md_escape(e.features)} "
                f"| {e.accuracy.format()} | {rec} | {_cell(e.macro_f1)} | {_cell(e.ece)} | {_cell(e.brier)} "
                f"| {_cell(e.log_loss)} | {_cell(e.mu_rmse)} | {_pct(e.mu_coverage)} "
                f"| {_cell(e.train_seconds, '{:.3g} s')} | {_cell(e.predict_ms_single, '{:.3g}')} "
                f"| {_cell(e.predict_ms_batched, '{:.3g}')} | {_storage(e.storage_bytes)} | {e.n_seeds} |"
            )
            if e.notes:
                notes.append(f"- **{_md_escape(e.name)}**: {e.notes.strip()}")
        n_runs = sorted({e.accuracy.n_runs for e in rows})
        lines += ["", f"{len(rows)} models on {', '.join(map(str, n_runs))} test runs."]
        if notes:
            lines += ["", *notes]
        lines.append("")
    return "\n".join(lines)


def plot_leaderboard(entries: Sequence[LeaderboardEntry], path: str | os.PathLike[str], force: bool = False) -> Path:
    """Accuracy with its interval per model and catalog (left) and the ECE (right), to ``path`` (PNG)."""
    groups = by_catalog(entries)
    order: list[str] = []
    for rows in groups.values():
        order += [e.name for e in rows if e.name not in order]
    ypos = {name: i for i, name in enumerate(order)}
    n_cat = max(len(groups), 1)
    offs = np.linspace(-0.25, 0.25, n_cat) if n_cat > 1 else np.zeros(1)
    colours = plt.get_cmap("tab10")
    fig, (ax_acc, ax_ece) = plt.subplots(
        1, 2, figsize=(11.0, 1.2 + 0.42 * max(len(order), 1)), sharey=True, gridspec_kw={"width_ratios": [3, 2]})
    try:
        for j, (catalog, rows) in enumerate(groups.items()):
            label = CATALOG_TITLES.get(catalog, catalog)
            ys = np.array([ypos[e.name] + offs[j] for e in rows])
            est = np.array([100 * e.accuracy.estimate for e in rows])
            lo = np.array([100 * e.accuracy.low for e in rows])
            hi = np.array([100 * e.accuracy.high for e in rows])
            err = np.vstack([np.clip(est - lo, 0, None), np.clip(hi - est, 0, None)])
            err = np.nan_to_num(err)
            ax_acc.errorbar(est, ys, xerr=err, fmt="o", capsize=3, color=colours(j), label=label)
            ece = np.array([np.nan if e.ece is None else e.ece for e in rows], dtype=float)
            ok = np.isfinite(ece)
            ax_ece.barh(ys[ok], ece[ok], height=0.5 / n_cat, color=colours(j), label=label)
        ax_acc.set_yticks(range(len(order)), order)
        ax_acc.invert_yaxis()
        ax_acc.set_xlabel("accuracy (%), 95 % run-bootstrap interval")
        ax_acc.grid(axis="x", alpha=0.3)
        ax_ece.set_xlabel("expected calibration error (10 bins)")
        ax_ece.grid(axis="x", alpha=0.3)
        if groups:
            ax_acc.legend(loc="lower left", fontsize=8)
        fig.suptitle("Leaderboard")
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")
    finally:
        plt.close(fig)
    return Path(path)


def write_leaderboard(
    entries: Sequence[LeaderboardEntry], out_dir: str | os.PathLike[str], force: bool = False,
    title: str = "Leaderboard",
) -> dict[str, Path]:
    """Write ``leaderboard.md``, ``leaderboard.json`` and ``leaderboard.png`` into ``out_dir``.

    ``out_dir`` may hold other files (it is ``docs/`` for the published
    board); the three files are checked before anything is written and each
    is written atomically.

    Parameters
    ----------
    entries : sequence of LeaderboardEntry
        The models (one entry per model and catalog).
    out_dir : path
        Folder (created if missing).
    force : bool
        Replace existing leaderboard files; otherwise an existing one raises
        :class:`~roadsurface._io.OutputExistsError` and nothing is written.
    title : str
        Heading of the Markdown file.

    Returns
    -------
    dict
        ``{"markdown": path, "json": path, "figure": path}``.
    """
    entries = list(entries)
    for e in entries:
        if not isinstance(e, LeaderboardEntry):
            raise ValueError(f"leaderboard: expected LeaderboardEntry, got {type(e).__name__}")
    _check_unique(entries)
    d = Path(out_dir)
    paths = {"markdown": d / MARKDOWN_FILE, "json": d / JSON_FILE, "figure": d / FIGURE_FILE}
    for p in paths.values():
        check_output_file(p, force)
    text = leaderboard_markdown(entries, title)
    doc = [e.to_dict() for e in entries]
    write_json(paths["json"], doc, force=force)
    write_text(paths["markdown"], text, force=force)
    plot_leaderboard(entries, paths["figure"], force=force)
    return paths


def read_leaderboard(path: str | os.PathLike[str]) -> list[LeaderboardEntry]:
    """Read and validate a ``leaderboard.json``; a ValueError names the file and the entry.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from roadsurface.evaluation.intervals import Interval
    >>> e = LeaderboardEntry("m", "fake", "raw", "thesis", Interval(0.9, 0.8, 0.95, 0.95, 12, 2000, "run_bootstrap"))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = write_leaderboard([e], d)
    ...     read_leaderboard(pathlib.Path(d) / "leaderboard.json") == [e]
    True
    """
    p = Path(path)
    doc = read_json(p)
    if not isinstance(doc, list):
        raise ValueError(f"{p}: a leaderboard is a JSON list of model entries, got {type(doc).__name__}")
    out = []
    for i, d in enumerate(doc):
        label = f"{p}: entry {i}" + (f" ({d['name']!r})" if isinstance(d, Mapping) and "name" in d else "")
        out.append(LeaderboardEntry.from_dict(d, label))
    try:
        _check_unique(out)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None
    return out


__all__ = [
    "CATALOG_TITLES", "FIGURE_FILE", "JSON_FILE", "MARKDOWN_FILE", "LeaderboardEntry", "by_catalog",
    "leaderboard_markdown", "plot_leaderboard", "read_leaderboard", "score_entry", "write_leaderboard",
]
