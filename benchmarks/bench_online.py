"""Benchmark: cost of the online estimator against the batch predictions of the same model.

For a Nadaraya-Watson and an LSTM model (and a constant fake model that
isolates the estimator's own cost) it measures, in one process and on one
core (BLAS, OpenMP and torch limited to one thread):

* ``batch``: ``predict_proba`` of every window of the stream, in chunks of
  4096 (the offline evaluation's cost per window);
* ``single``: ``predict_proba`` of one window at a time (median over windows);
* ``run``: :meth:`OnlineEstimator.run` on the whole stream, ticks per second
  (batched model calls on the windows that need them, then the per-tick
  state and HMM loop);
* ``update``: :meth:`OnlineEstimator.update` fed row by row, seconds per tick
  (mean over all ticks; median of the ticks that called the model, the
  ``estimating`` ones, and of those that did not, ``holding``).

Ratios are against ``batch`` of the same model on the same windows: ``run``
per tick / batch per window, and ``update`` per tick / batch per window;
and an ``estimating`` ``update`` against ``single`` (its floor: one model call). The
stream is the test runs of the ``--quick`` catalog (simulated once into the
run cache, or ``--runs DIR``), chained one after the other on one clock and
repeated to ``--ticks`` ticks. Both models are trained on the catalog's
training runs (z-score normalisation, Nadaraya-Watson sigma = 0.505, K = 10;
LSTM (32, 16), 2 epochs: timing, not accuracy). The benchmark also checks
that ``run`` equals ``update`` on the timed rows.

Usage::

    .venv/bin/python benchmarks/bench_online.py --out bench_out            # ~1-2 min once cached
    .venv/bin/python benchmarks/bench_online.py --runs RUNS --ticks 50000 --out bench_out --force

Writes ``bench_online.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from roadsurface._io import write_json
from roadsurface.data.channels import CHANNEL_NAMES, to_si
from roadsurface.data.runs import Run
from roadsurface.data.windows import Normaliser, make_windows
from roadsurface.models.calibration import class_prior, fit_calibration
from roadsurface.online import ESTIMATE_COLUMNS, OnlineEstimator, model_proba
from roadsurface.online.estimator import RUN_CHUNK


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def load_runs(args: argparse.Namespace) -> list[Run]:
    from roadsurface.data.run_folders import read_runs

    if args.runs is not None:
        return list(read_runs(args.runs))
    from roadsurface.data.catalog import Catalog
    from roadsurface.workflows.cache import apply_seed, quick_catalog, simulate_cached

    sim = simulate_cached(apply_seed(quick_catalog(Catalog.thesis()), args.seed), seed=args.seed, progress=False)
    return list(sim.runs)


def stream(test_runs: list[Run], n_ticks: int, period: float) -> pd.DataFrame:
    """The test runs one after the other on one clock (one period apart), repeated to ``n_ticks`` rows."""
    parts, t = [], 0.0
    while sum(len(p) for p in parts) < n_ticks:
        for r in test_runs:
            d = r.data[["time", *CHANNEL_NAMES]].copy()
            d["time"] = d["time"] - d["time"].iloc[0] + t
            t = float(d["time"].iloc[-1]) + period
            parts.append(d)
    return pd.concat(parts, ignore_index=True).iloc[:n_ticks].reset_index(drop=True)


def all_windows(frame: pd.DataFrame, norm: Normaliser, window: int) -> np.ndarray:
    x = norm.transform(to_si(frame[list(CHANNEL_NAMES)].to_numpy(dtype=np.float64)))
    return np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(x, window, axis=0).transpose(0, 2, 1))


class Constant:
    """A model that costs nothing: the estimator's own overhead."""

    classes_ = np.array([0, 1, 2])

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return np.tile([0.2, 0.3, 0.5], (len(X), 1))


def fit_models(train: list[Run], norm: Normaliser, window: int, args: argparse.Namespace) -> dict[str, Any]:
    from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier, nominal_mu

    ws = make_windows(train, norm, window)
    models: dict[str, Any] = {"constant": Constant()}
    t = time.perf_counter()
    models["nadaraya_watson"] = NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10).fit(
        ws.X, ws.surface, mu=nominal_mu(ws.surface))
    log(f"Nadaraya-Watson on {len(ws):,} windows ({models['nadaraya_watson'].backend_.name}), "
        f"{time.perf_counter() - t:.1f} s")
    if not args.no_lstm:
        from roadsurface.models.neural import LSTMClassifier

        t = time.perf_counter()
        models["lstm"] = LSTMClassifier(hidden_sizes=(32, 16), epochs=args.lstm_epochs, random_state=args.seed).fit(
            ws.X, ws.surface)
        log(f"LSTM (32, 16), {args.lstm_epochs} epochs, {time.perf_counter() - t:.1f} s")
    models["_prior"] = class_prior(ws.surface)
    models["_train_windows"] = ws
    return models


def measure(name: str, model: Any, norm: Normaliser, frame: pd.DataFrame, windows: np.ndarray, cal: Any,
            args: argparse.Namespace, period: float, window: int) -> dict[str, Any]:
    est = OnlineEstimator(model, norm, window=window, sample_period_s=period, calibration=cal)
    res: dict[str, Any] = {"ticks": int(len(frame)), "windows": int(len(windows))}
    # batch predict_proba of every window (the offline cost)
    best = np.inf
    for _ in range(args.repeats):
        t = time.perf_counter()
        for s in range(0, len(windows), RUN_CHUNK):
            model_proba(model, windows[s:s + RUN_CHUNK])
        best = min(best, time.perf_counter() - t)
    res["batch_s_per_window"] = best / len(windows)
    # one window at a time
    idx = np.linspace(0, len(windows) - 1, min(args.single, len(windows))).astype(int)
    model_proba(model, windows[:1])
    ts = []
    for i in idx:
        t = time.perf_counter()
        model_proba(model, windows[i:i + 1])
        ts.append(time.perf_counter() - t)
    res["single_s_median"] = float(np.median(ts))
    # run(): the whole stream at once
    best = np.inf
    for _ in range(args.repeats):
        t = time.perf_counter()
        table = est.run(frame)
        best = min(best, time.perf_counter() - t)
    res["run_s"] = best
    res["run_ticks_per_s"] = len(table) / best
    res["run_s_per_tick"] = best / len(table)
    res["excited_share"] = float((table["state"] == "estimating").mean())
    res["states"] = {str(k): int(v) for k, v in table["state"].value_counts().items()}
    # update(): row by row
    n_upd = min(args.update_ticks, len(frame))
    sub = frame.iloc[:n_upd]
    vals = sub[list(CHANNEL_NAMES)].to_numpy(dtype=np.float64).tolist()
    times = sub["time"].tolist()
    est.reset()
    per: list[float] = []
    kinds: list[str] = []
    got = []
    for tm, v in zip(times, vals, strict=True):
        row = dict(zip(CHANNEL_NAMES, v, strict=True))
        t = time.perf_counter()
        out = est.feed(tm, row)
        per.append(time.perf_counter() - t)
        kinds.append(out[-1].state if out else "")
        got += out
    got += est.finish()
    a = np.asarray(per[window:])  # after the window filled
    k = np.asarray(kinds[window:])
    res["update_rows"] = n_upd
    res["update_s_median"] = float(np.median(a))
    res["update_s_mean"] = float(np.mean(a))
    res["update_ticks_per_s"] = 1.0 / float(np.mean(a))
    for state in ("estimating", "holding"):
        sel = a[k == state]
        res[f"update_s_median_{state}"] = float(np.median(sel)) if sel.size else None
    # ratios against the batch cost of the same model on the same windows
    b = res["batch_s_per_window"]
    res["run_per_tick_over_batch_per_window"] = res["run_s_per_tick"] / b
    res["update_per_tick_over_batch_per_window"] = res["update_s_mean"] / b
    est_med = res["update_s_median_estimating"]
    res["update_estimating_over_single_window"] = None if est_med is None else est_med / res["single_s_median"]
    # run == update on the timed rows
    fed = pd.DataFrame([e.to_row() for e in got], columns=list(ESTIMATE_COLUMNS))
    ran = est.run(sub)
    res["run_equals_update_states"] = bool(ran["state"].tolist() == fed["state"].tolist()
                                           and ran["surface"].tolist() == fed["surface"].tolist())
    p = ["p_ice", "p_wet", "p_dry"]
    res["run_vs_update_max_abs_p_diff"] = float(np.nanmax(np.abs(ran[p].to_numpy() - fed[p].to_numpy()),
                                                          initial=0.0))
    log(f"{name:16s} batch {b * 1e3:8.4f} ms/window | single {res['single_s_median'] * 1e3:7.3f} ms | "
        f"run {res['run_ticks_per_s']:9,.0f} ticks/s ({res['run_per_tick_over_batch_per_window']:.2f}x batch) | "
        f"update {res['update_s_mean'] * 1e3:7.3f} ms mean ({res['update_per_tick_over_batch_per_window']:.1f}x "
        f"batch), estimating {est_med * 1e3:7.3f} ms median ({res['update_estimating_over_single_window']:.2f}x "
        f"single), holding {res['update_s_median_holding'] * 1e3:7.3f} ms | excited {res['excited_share']:.0%} | "
        f"run == update: {res['run_equals_update_states']} (max |dp| {res['run_vs_update_max_abs_p_diff']:.1e})")
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=Path, default=None, help="run folder with split metadata (default: the "
                   "--quick catalog, simulated once into the run cache)")
    p.add_argument("--ticks", type=int, default=20_000, help="rows (10 Hz ticks) of the chained test stream")
    p.add_argument("--update-ticks", type=int, default=3_000, help="rows fed through update() one by one")
    p.add_argument("--single", type=int, default=300, help="windows timed one at a time")
    p.add_argument("--repeats", type=int, default=2, help="timings of batch and run (the best counts)")
    p.add_argument("--lstm-epochs", type=int, default=2)
    p.add_argument("--no-lstm", action="store_true")
    p.add_argument("--model", type=Path, action="append", default=[],
                   help="a saved model folder to measure instead of the small models trained here "
                        "(repeatable; its own normaliser and calibration are used)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("bench_out"))
    p.add_argument("--force", action="store_true", help="replace an existing bench_online.json")
    args = p.parse_args(argv)
    out = args.out / "bench_online.json"
    if out.exists() and not args.force:
        p.error(f"{out} exists; pass --force to replace it")
    t0 = time.perf_counter()
    with threadpool_limits(1):
        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:
            pass
        runs = load_runs(args)
        train = [r for r in runs if r.meta.split in ("train", "trainval", "val", None)]
        test = [r for r in runs if r.meta.split == "test"]
        if not train or not test:
            p.error("the runs need training (train/trainval) and test runs (split metadata)")
        period = float(train[0].meta.sample_period_s)
        window = 10
        norm = Normaliser("zscore").fit(train)
        frame = stream(test, args.ticks, period)
        windows = all_windows(frame, norm, window)
        log(f"{len(train)} training runs, stream of {len(frame):,} ticks from {len(test)} test runs, "
            f"{len(windows):,} windows")
        res: dict[str, Any] = {"python": sys.version.split()[0], "threads": 1, "period_s": period,
                               "window": window, "models": {}}
        if args.model:
            from roadsurface.models.bundle import load_bundle

            for folder in args.model:
                b = load_bundle(folder)
                w = int(b.doc.get("window") or window)
                res["models"][folder.name] = measure(folder.name, b.model, b.normaliser, frame,
                                                     all_windows(frame, b.normaliser, w), b.calibration, args,
                                                     period, w)
                res["models"][folder.name]["n_train_windows"] = b.record.get("n_train_windows")
        else:
            models = fit_models(train, norm, window, args)
            ws = models.pop("_train_windows")
            prior = models.pop("_prior")
            res["n_train_windows"] = len(ws)
            for name, model in models.items():
                cal = fit_calibration(model_proba(model, ws.X), ws.surface, prior)  # timing only: fit on train
                res["models"][name] = measure(name, model, norm, frame, windows, cal, args, period, window)
    res["total_s"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(out, res, force=args.force)
    print("\n=== online estimator (one core; ratios against batch predict_proba of the same model) ===")
    print(f"{'model':16s} {'batch ms/win':>12s} {'single ms':>10s} {'run ticks/s':>12s} {'run/batch':>10s} "
          f"{'update ms':>10s} {'update/batch':>12s} {'upd est. ms':>11s} {'est./single':>11s}")
    for name, r in res["models"].items():
        print(f"{name:16s} {r['batch_s_per_window'] * 1e3:12.4f} {r['single_s_median'] * 1e3:10.3f} "
              f"{r['run_ticks_per_s']:12,.0f} {r['run_per_tick_over_batch_per_window']:10.2f} "
              f"{r['update_s_mean'] * 1e3:10.3f} {r['update_per_tick_over_batch_per_window']:12.1f} "
              f"{r['update_s_median_estimating'] * 1e3:11.3f} {r['update_estimating_over_single_window']:11.2f}")
    log(f"total {res['total_s']:.0f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
