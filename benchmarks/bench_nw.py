"""Benchmark: Nadaraya-Watson query latency at the thesis's size and beyond.

Synthetic, seeded, thesis-shaped data: 134 training runs x 278 samples of 15
random-walk channels (per-channel step sizes), sliding 10-sample windows
(36,046 windows of 10 x 15 = 150 features, normalised with the thesis's
min-max formula on the training data), and 12 test runs giving 2,580 query
windows (the thesis had 2,575). Scale ``s`` multiplies the number of training
runs.

Measured in one process, so ratios are meaningful on a busy machine:

* ours: ``NadarayaWatsonClassifier(bandwidth=0.505, n_neighbors=10)`` (fitted with
  each surface's nominal mu, ``nominal_mu``) with each
  backend (``ivf`` is what ``backend="auto"`` picks at this size) -
  single-query latency (one ``predict_mu`` call per query; median and 10th
  percentile over the queries) and batched cost per query (one call on all
  queries);
* the literal max-heap reference (Algorithm 4, what the thesis ran) on a few
  queries;
* scikit-learn ``KNeighborsRegressor(n_neighbors=10)`` (plain K-NN mean);
* statsmodels ``KernelReg`` (local constant, all points, ``bw = [sigma] * 150``)
  on a 1/10 training subsample, *extrapolated* linearly to the full set
  (its cost is linear in the training size) and labelled as such;
* agreement: neighbour sets of every backend against exact ``brute``
  (HNSW: recall@10, same surface, max |mu difference|).

``--runs DIR`` replaces the synthetic set by real windows: the training and
test runs of a run folder (``split`` metadata, e.g. the cache that
``roadsurface reproduce`` simulates), z-score normalised as in reproduce.

``--auto`` benchmarks the ``backend="auto"`` choice instead: on random
windows without structure (independent uniform and normal values, 36,000 x
150 by default, ``--auto-n``) and on road windows (the synthetic set, or
``--runs DIR``) it fits ``auto``, ``brute`` and ``ivf`` and times their K = 10
neighbour search (``backend_.kneighbors``; median single-query latency and
one batch of all queries) against scikit-learn's
``NearestNeighbors(algorithm="brute")``, all in one process, in alternating
rounds (best of ``--auto-rounds``); ratios are against our ``brute``. Writes
``bench_nw_auto.json``.

Usage::

    python benchmarks/bench_nw.py --out bench_out            # 1x and 10x (< 4 min)
    python benchmarks/bench_nw.py --scales 100 --out ...      # ivf and pca only; ~10 GB RAM
    python benchmarks/bench_nw.py --scales 1 --runs RUNS_DIR  # simulated thesis runs
    python benchmarks/bench_nw.py --auto --runs RUNS_DIR --out ...   # auto vs brute, random and real (~2 min)
    python benchmarks/bench_nw.py --backends hnsw --no-baselines --out ...  # HNSW recall@10 vs brute, 1x and 10x

Writes ``bench_nw.json`` and ``bench_nw.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from roadsurface.data.surfaces import MuToSurface
from roadsurface.models.neighbors.nadaraya_watson import NadarayaWatsonClassifier, nominal_mu

THESIS_S_PER_QUERY = 0.218  # Sec. 5.4, Table 5.10
SIGMA, K = 0.505, 10
WINDOW, CHANNELS = 10, 15
# Cheaper graph for the growth runs (a 360,000-point graph with the defaults,
# M = 24 / ef_construction = 200, takes ~2 min to build on a busy 2-core machine).
HNSW_GROWTH_OPTIONS = {"M": 16, "ef_construction": 100, "ef": 256}


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def make_runs(n_runs: int, length: int, seed: int) -> list[np.ndarray]:
    """Random-walk runs (length, 15) with per-run, per-channel step sizes."""
    rng = np.random.default_rng(seed)
    return [np.cumsum(rng.normal(size=(length, CHANNELS)) * rng.uniform(0.02, 0.1, CHANNELS), axis=0)
            for _ in range(n_runs)]


def windows(runs: list[np.ndarray]) -> np.ndarray:
    parts = [np.lib.stride_tricks.sliding_window_view(r, (WINDOW, CHANNELS)).reshape(-1, WINDOW, CHANNELS)
             for r in runs]
    return np.concatenate(parts).astype(np.float32)


def dataset(scale: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Training windows (scale x 36,046) and the 2,580 test windows, normalised (eq. 5.1)."""
    X = windows(make_runs(134 * scale, 278, seed))
    lo, hi = X.min(axis=(0, 1)), X.max(axis=(0, 1))
    X -= hi  # the thesis's printed formula (x - x_max) / (x_max - x_min), range [-1, 0]
    X /= hi - lo
    Q = (windows(make_runs(12, 224, seed + 1000)) - hi) / (hi - lo)
    rng = np.random.default_rng(seed)
    run_surface = rng.integers(0, 3, 134 * scale)
    y = np.repeat(run_surface, 278 - WINDOW + 1)
    return {"X": X, "y": y, "Q": Q.astype(np.float32)}


def run_dataset(folder: Path) -> dict[str, np.ndarray]:
    """Training and test windows of a run folder (z-score, as ``roadsurface reproduce``)."""
    from roadsurface.data.run_folders import read_runs
    from roadsurface.data.windows import protocol_datasets

    data = protocol_datasets(read_runs(folder), method="zscore")
    return {"X": data.train.X.astype(np.float32), "y": data.train.surface,
            "Q": data.test.X.astype(np.float32)}


def single_latency(fn: Any, queries: np.ndarray) -> dict[str, float]:
    fn(queries[:1])  # warm up
    ts = []
    for i in range(len(queries)):
        t = time.perf_counter()
        fn(queries[i : i + 1])
        ts.append(time.perf_counter() - t)
    a = np.array(ts)
    return {"median_s": float(np.median(a)), "p10_s": float(np.percentile(a, 10)),
            "p90_s": float(np.percentile(a, 90)), "n": len(a)}


def batched(fn: Any, queries: np.ndarray, repeats: int = 2) -> dict[str, float]:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn(queries)
        best = min(best, time.perf_counter() - t)
    return {"per_query_s": float(best / len(queries)), "total_s": float(best), "n": len(queries)}


def fmt(s: float) -> str:
    return f"{s * 1e3:9.3f} ms"


def run_scale(scale: int, args: argparse.Namespace, res: dict[str, Any]) -> None:
    t0 = time.perf_counter()
    data = run_dataset(args.runs) if args.runs else dataset(scale, args.seed)
    X, y, Q = data["X"], data["y"], data["Q"]
    log(f"scale {scale}x: {len(X):,} training windows {X.shape[1:]}, {len(Q):,} queries "
        f"(data {time.perf_counter() - t0:.1f} s)")
    n_single = args.single if scale == 1 else max(20, args.single // 4)
    n_batch = len(Q) if scale == 1 else 256
    q_single = Q[:: max(1, len(Q) // n_single)][:n_single]
    q_batch = Q[:n_batch]
    out: dict[str, Any] = {"n_train": int(len(X)), "backends": {}}
    backends = ["brute", "ivf", "pca", "faiss", "hnsw"] + (["sklearn"] if scale == 1 else [])
    if scale > args.hnsw_max_scale:
        backends.remove("hnsw")
    if scale >= 100:
        backends = ["ivf", "pca"]  # memory: the other exact indexes would copy the 2 GB of windows
    if args.backends:  # the first one is the agreement reference: keep brute (exact) first
        wanted = ["brute", *(b for b in args.backends.split(",") if b != "brute")]
        backends = [b for b in wanted if b in backends]
    exact_idx = None
    exact_mu = exact_surface = None
    for name in backends:
        opts = HNSW_GROWTH_OPTIONS if (name == "hnsw" and scale > 1) else None
        t = time.perf_counter()
        clf = NadarayaWatsonClassifier(bandwidth=SIGMA, n_neighbors=K, backend=name,
                                       backend_options=opts).fit(X, y, mu=nominal_mu(y))
        fit_s = time.perf_counter() - t
        entry: dict[str, Any] = {"fit_s": fit_s}
        slow = name == "sklearn"  # a ball tree in 150 dimensions: measure on fewer queries
        qs_, qb_ = (q_single[:50], q_batch[:256]) if slow else (q_single, q_batch)
        entry["single"] = single_latency(clf.predict_mu, qs_)
        entry["batch"] = batched(clf.predict_mu, qb_, repeats=1 if slow or scale > 1 else 2)
        _, idx = clf.backend_.kneighbors(qb_.reshape(len(qb_), -1).astype(np.float64), K)
        full = np.array(getattr(clf.backend_, "full_distances_", [np.nan]))  # of this one batch
        mu = clf.predict_mu(qb_)
        surface = MuToSurface()(mu)
        if exact_idx is None:
            exact_idx, exact_mu, exact_surface = idx, mu, surface
            entry["reference_for_agreement"] = True
        m = len(qb_)
        entry["identical_neighbours"] = float(np.mean(np.all(idx == exact_idx[:m], axis=1)))
        entry["recall_at_10"] = float(np.mean([len(set(a) & set(b)) / K for a, b in zip(idx, exact_idx[:m], strict=True)]))
        entry["same_surface"] = float(np.mean(surface == exact_surface[:m]))
        entry["max_abs_mu_diff"] = float(np.max(np.abs(mu - exact_mu[:m])))
        extra = ""
        if name == "hnsw":
            entry["options"] = opts or "defaults"
            entry["n_components"] = int(clf.backend_.n_components_)
            extra = f" (approximate, graph on p={entry['n_components']})"
        if name in ("pca", "ivf"):
            entry["n_components"] = int(clf.backend_.n_components_)
            entry["fallbacks"] = int(clf.backend_.n_fallbacks)
            extra = f" p={entry['n_components']} fallbacks={entry['fallbacks']}"
        if name == "ivf":
            entry["n_cells"] = int(clf.backend_.n_cells_)
            entry["median_full_distances"] = float(np.median(full))
            extra += f" cells={entry['n_cells']} full distances/query={entry['median_full_distances']:.0f}"
        out["backends"][name] = entry
        log(f"  {name:8s} fit {entry['fit_s']:6.2f} s | single median {fmt(entry['single']['median_s'])}"
            f" (p10 {fmt(entry['single']['p10_s'])}) | batch {fmt(entry['batch']['per_query_s'])}/query"
            f" | recall {entry['recall_at_10']:.4f} same surface {entry['same_surface']:.4f}{extra}")
        del clf
    if scale == 1 and not args.no_baselines:
        out["baselines"] = baselines(X, y, Q, q_single, args)
    res["scales"][str(scale)] = out


def baselines(X: np.ndarray, y: np.ndarray, Q: np.ndarray, q_single: np.ndarray,
              args: argparse.Namespace) -> dict[str, Any]:
    from sklearn.neighbors import KNeighborsRegressor
    from statsmodels.nonparametric.kernel_regression import KernelReg

    X2 = X.reshape(len(X), -1)
    mu = nominal_mu(y)
    base: dict[str, Any] = {}

    heap = NadarayaWatsonClassifier(bandwidth=SIGMA, n_neighbors=K, backend="heap").fit(X, y, mu=mu)
    hq = q_single[: args.heap_queries]
    base["heap"] = single_latency(heap.predict_mu, hq)
    log(f"  heap reference (Algorithm 4, {len(hq)} queries): median {fmt(base['heap']['median_s'])}")

    skl = KNeighborsRegressor(n_neighbors=K).fit(X2, mu)
    base["sklearn_knn"] = {
        "single": single_latency(lambda q: skl.predict(q.reshape(len(q), -1)), q_single),
        "batch": batched(lambda q: skl.predict(q.reshape(len(q), -1)), Q),
        "algorithm": str(skl._fit_method),
    }
    log(f"  sklearn KNeighborsRegressor ({base['sklearn_knn']['algorithm']}): single median "
        f"{fmt(base['sklearn_knn']['single']['median_s'])} | batch "
        f"{fmt(base['sklearn_knn']['batch']['per_query_s'])}/query")

    frac = 10
    sub = slice(None, None, frac)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kr = KernelReg(endog=mu[sub], exog=X2[sub].astype(np.float64), var_type="c" * X2.shape[1],
                       reg_type="lc", bw=[SIGMA] * X2.shape[1])
        kq = q_single[: args.kernelreg_queries].reshape(-1, X2.shape[1]).astype(np.float64)
        kr.fit(kq[:1])
        t = time.perf_counter()
        kr.fit(kq)
        per = (time.perf_counter() - t) / len(kq)
    ours_all = NadarayaWatsonClassifier(bandwidth=SIGMA, n_neighbors=None).fit(X[sub], y[sub], mu=mu[sub])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check = kr.fit(kq)[0]
    agree = float(np.max(np.abs(ours_all.predict_mu(kq) - check) / np.abs(check)))
    base["kernelreg"] = {
        "measured_per_query_s": per, "measured_n_train": int(len(X2[sub])), "queries": len(kq),
        "extrapolated_per_query_s": per * frac, "extrapolated_to_n_train": int(len(X2)),
        "max_rel_diff_vs_ours_all_points": agree,
    }
    log(f"  statsmodels KernelReg (all points) on {len(X2[sub]):,} windows: {fmt(per)}/query; "
        f"EXTRAPOLATED x{frac} to {len(X2):,}: {fmt(per * frac)}/query (ours all-points agrees to {agree:.1e})")
    return base


def summary(res: dict[str, Any]) -> None:
    if "1" not in res["scales"] or "baselines" not in res["scales"]["1"]:
        for sc, e in res["scales"].items():
            print(f"\n=== {sc}x ({e['n_train']:,} training windows), K = {K} ===")
            for n, b in e["backends"].items():
                print(f"NW {n:8s} single {fmt(b['single']['median_s'])} batch {fmt(b['batch']['per_query_s'])}"
                      f"/query | recall@10 {b['recall_at_10']:.4f} identical {b['identical_neighbours']:.4f}"
                      f" same surface {b['same_surface']:.4f} max |mu diff| {b['max_abs_mu_diff']:.3g}")
        return
    s1 = res["scales"]["1"]
    base = s1["baselines"]
    heap = base["heap"]["median_s"]
    print(f"\n=== 1x set ({s1['n_train']:,} x 150{', ' + res['runs'] if res.get('runs') else ''}), "
          "K = 10: ratios (higher = faster) ===")
    print(f"{'method':28s} {'single':>12s} {'batched/q':>12s} {'vs heap':>9s} {'vs thesis':>10s} {'vs sklearn':>10s}")
    sk_single = base["sklearn_knn"]["single"]["median_s"]
    sk_batch = base["sklearn_knn"]["batch"]["per_query_s"]
    for name, e in s1["backends"].items():
        single, batch = e["single"]["median_s"], e["batch"]["per_query_s"]
        print(f"NW {name:25s} {fmt(single)} {fmt(batch)} {heap / single:9.0f} "
              f"{THESIS_S_PER_QUERY / single:10.0f} {sk_single / single:10.1f}")
    print(f"{'heap reference (Alg. 4)':28s} {fmt(heap)} {'':>12s} {1:9.0f} {THESIS_S_PER_QUERY / heap:10.1f}")
    print(f"{'sklearn KNeighborsRegressor':28s} {fmt(sk_single)} {fmt(sk_batch)} {heap / sk_single:9.0f}")
    kr = base["kernelreg"]["extrapolated_per_query_s"]
    print(f"{'KernelReg (EXTRAPOLATED)':28s} {fmt(kr)} {'':>12s} {heap / kr:9.2f}")
    print(f"thesis (Sec. 5.4): {THESIS_S_PER_QUERY * 1e3:.0f} ms per query")
    print("goals: single <= 1 ms, batched <= 0.1 ms per query")
    if len(res["scales"]) > 1:
        print("\n=== growth (median single / batched per query) ===")
        for sc, e in res["scales"].items():
            row = ", ".join(f"{n} {b['single']['median_s'] * 1e3:.2f}/{b['batch']['per_query_s'] * 1e3:.3f} ms"
                            + (f" recall {b['recall_at_10']:.3f}" if n == "hnsw" else "")
                            for n, b in e["backends"].items())
            print(f"{sc:>4s}x n={e['n_train']:>9,}: {row}")


def figure(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s1 = res["scales"]["1"]
    base = s1["baselines"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    names, single, batch = [], [], []
    for n, e in s1["backends"].items():
        names.append(f"NW {n}")
        single.append(e["single"]["median_s"])
        batch.append(e["batch"]["per_query_s"])
    names += ["sklearn KNN", "heap (Alg. 4)", "KernelReg\n(extrapolated)", "thesis"]
    single += [base["sklearn_knn"]["single"]["median_s"], base["heap"]["median_s"],
               base["kernelreg"]["extrapolated_per_query_s"], THESIS_S_PER_QUERY]
    batch += [base["sklearn_knn"]["batch"]["per_query_s"], np.nan, np.nan, np.nan]
    x = np.arange(len(names))
    ax1.bar(x - 0.2, np.array(single) * 1e3, 0.4, label="single query (median)")
    ax1.bar(x + 0.2, np.array(batch) * 1e3, 0.4, label="batched, per query")
    ax1.axhline(1.0, color="r", ls="--", lw=0.8, label="goal single 1 ms")
    ax1.axhline(0.1, color="m", ls=":", lw=0.8, label="goal batched 0.1 ms")
    ax1.set_yscale("log")
    ax1.set_xticks(x, names, rotation=35, ha="right", fontsize=8)
    ax1.set_ylabel("ms per query")
    ax1.set_title(f"K = 10 query cost, {s1['n_train']:,} windows x 150")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3, axis="y")
    colours = plt.get_cmap("tab10").colors
    for j, name in enumerate(sorted({b for e in res["scales"].values() for b in e["backends"]})):
        pts = [(e["n_train"], e["backends"][name]) for e in res["scales"].values() if name in e["backends"]]
        n = [p[0] for p in pts]
        c = colours[j % len(colours)]
        ax2.plot(n, [p[1]["single"]["median_s"] * 1e3 for p in pts], "o-", color=c, label=f"{name} single")
        ax2.plot(n, [p[1]["batch"]["per_query_s"] * 1e3 for p in pts], "s--", color=c, label=f"{name} batched")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("training windows")
    ax2.set_ylabel("ms per query")
    ax2.axhline(0.1, color="m", ls=":", lw=0.8)
    ax2.set_title("growth with the training set (solid: single, dashed: batched; hnsw approximate)",
                  fontsize=10)
    ax2.legend(fontsize=7, ncol=2)
    ax2.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def auto_datasets(args: argparse.Namespace) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, training windows, query windows): random without structure, then road windows."""
    rng = np.random.default_rng(args.seed)
    n, nq = args.auto_n, args.auto_queries
    shape = (WINDOW, CHANNELS)
    out = []
    for kind in args.auto_data.split(","):
        if kind == "uniform":
            out.append(("random uniform", rng.uniform(size=(n, *shape)), rng.uniform(size=(nq, *shape))))
        elif kind == "normal":
            out.append(("random normal", rng.normal(size=(n, *shape)), rng.normal(size=(nq, *shape))))
        elif kind == "windows":
            data = run_dataset(args.runs) if args.runs else dataset(1, args.seed)
            Q = data["Q"]
            name = f"windows of {args.runs}" if args.runs else "synthetic road windows"
            out.append((name, data["X"], Q[:: max(1, len(Q) // nq)][:nq]))
        else:
            raise SystemExit(f"--auto-data: unknown data set {kind!r} (uniform, normal, windows)")
    return out


def time_search(fn: Any, Q: np.ndarray, n_single: int) -> dict[str, float]:
    """Median single-query latency and batched cost per query of ``fn(Q) -> neighbours``."""
    return {"single_s": single_latency(fn, Q[:: max(1, len(Q) // n_single)][:n_single])["median_s"],
            "batch_s": batched(fn, Q, repeats=1)["per_query_s"]}


AUTO_METHODS = ("brute", "auto", "ivf", "sklearn brute force")


def run_auto(args: argparse.Namespace) -> dict[str, Any]:
    """``backend="auto"`` against brute force on random and on road windows (module docstring).

    Every method is fitted first, then timed in ``--auto-rounds`` rounds, one
    method after the other in each; a method's time is its best round (the
    machine's other load only ever adds time).
    """
    from sklearn.neighbors import NearestNeighbors

    res: dict[str, Any] = {"python": sys.version.split()[0], "k": K, "rounds": args.auto_rounds, "datasets": {}}
    for name, X, Qw in auto_datasets(args):
        X2 = np.ascontiguousarray(X.reshape(len(X), -1), dtype=np.float32)
        Q = np.ascontiguousarray(Qw.reshape(len(Qw), -1), dtype=np.float64)
        y = np.arange(len(X2)) % 3
        log(f"{name}: {len(X2):,} x {X2.shape[1]} training, {len(Q)} queries")
        entry: dict[str, Any] = {"n_train": int(len(X2)), "dim": int(X2.shape[1]), "n_queries": int(len(Q))}
        fns: dict[str, Any] = {}
        ref = None
        for method in AUTO_METHODS:
            t = time.perf_counter()
            e: dict[str, Any] = {}
            if method == "sklearn brute force":
                nn = NearestNeighbors(n_neighbors=K, algorithm="brute").fit(X2)
                # float32 queries like its float32 training windows (mixed dtypes make
                # scikit-learn copy the training set to float64 at every call: 10x slower)
                fns[method] = lambda q, nn=nn: nn.kneighbors(q.astype(np.float32), n_neighbors=K)[1]
                e["resolved"] = "sklearn"
            else:
                clf = NadarayaWatsonClassifier(bandwidth=SIGMA, n_neighbors=K, backend=method).fit(
                    X2, y, mu=nominal_mu(y))
                fns[method] = lambda q, b=clf.backend_: b.kneighbors(q, K)[1]
                e["resolved"] = clf.backend_.name
                if clf.backend_.auto_choice:
                    e["reason"] = clf.backend_.auto_choice["reason"]
            e["fit_s"] = time.perf_counter() - t
            idx = fns[method](Q)
            ref = idx if ref is None else ref
            # sklearn computes float32 distances: near-ties may swap (ours are exact, float64)
            e["same_neighbours"] = float(np.mean(np.all(np.sort(idx, axis=1) == np.sort(ref, axis=1), axis=1)))
            entry[method] = e
            log(f"  {method:20s} -> {e['resolved']:7s} fit {e['fit_s']:6.2f} s"
                + (f" | {e['reason']}" if "reason" in e else ""))
        for r in range(args.auto_rounds):
            for method in AUTO_METHODS:
                time.sleep(0.3)  # let the BLAS/OpenMP threads of the previous method go idle
                t = time_search(fns[method], Q, args.single)
                e = entry[method]
                for key in ("single_s", "batch_s"):
                    e[key] = min(e.get(key, np.inf), t[key])
                    e.setdefault(f"{key}_rounds", []).append(t[key])
            log(f"  round {r + 1}: " + ", ".join(
                f"{m} {entry[m]['single_s_rounds'][-1] * 1e3:.3f}/{entry[m]['batch_s_rounds'][-1] * 1e3:.3f} ms"
                for m in AUTO_METHODS))
        b = entry["brute"]
        for method in AUTO_METHODS:
            e = entry[method]
            e["single_vs_brute"] = e["single_s"] / b["single_s"]
            e["batch_vs_brute"] = e["batch_s"] / b["batch_s"]
            log(f"  {method:20s} -> {e['resolved']:7s} single {fmt(e['single_s'])} | batch {fmt(e['batch_s'])}/query"
                f" | vs brute {e['single_vs_brute']:.2f} / {e['batch_vs_brute']:.2f}"
                f" | same neighbours {e['same_neighbours']:.3f}")
        res["datasets"][name] = entry
    print("\n=== backend='auto' (time / our brute's time, same process; < 1 is faster) ===")
    print(f"{'data':32s} {'auto ->':8s} {'auto single':>11s} {'auto batch':>10s} {'ivf single':>10s}"
          f" {'ivf batch':>9s} {'sk single':>9s} {'sk batch':>8s} {'brute single/batch':>20s}")
    for name, e in res["datasets"].items():
        a, i, sk = e["auto"], e["ivf"], e["sklearn brute force"]
        print(f"{name[:32]:32s} {a['resolved']:8s} {a['single_vs_brute']:11.2f} {a['batch_vs_brute']:10.2f}"
              f" {i['single_vs_brute']:10.2f} {i['batch_vs_brute']:9.2f} {sk['single_vs_brute']:9.2f}"
              f" {sk['batch_vs_brute']:8.2f} {e['brute']['single_s'] * 1e3:9.3f} / {e['brute']['batch_s'] * 1e3:.3f} ms")
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scales", default="1,10", help="training-set multiples of 36,046 (default 1,10; "
                   "the baselines and the figure need 1)")
    p.add_argument("--single", type=int, default=200, help="queries for single-query latency at 1x "
                   "(a quarter of them, at least 20, at larger scales; batches there use 256 queries)")
    p.add_argument("--heap-queries", type=int, default=3)
    p.add_argument("--kernelreg-queries", type=int, default=5)
    p.add_argument("--hnsw-max-scale", type=int, default=10)
    p.add_argument("--backends", default=None, help="comma list of backends to run (brute, the "
                   "agreement reference, is always run first), e.g. 'hnsw' for the HNSW recall alone")
    p.add_argument("--no-baselines", action="store_true", help="skip the heap, scikit-learn and "
                   "KernelReg baselines at 1x (and the figure, which needs them)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs", type=Path, default=None, help="run folder: benchmark its real windows "
                   "instead of the synthetic set (scale 1 only)")
    p.add_argument("--out", type=Path, default=Path("bench_out"))
    p.add_argument("--auto", action="store_true", help="benchmark backend='auto' against brute force on "
                   "random and on road windows (--runs or the synthetic set) instead")
    p.add_argument("--auto-n", type=int, default=36_000, help="random training windows for --auto")
    p.add_argument("--auto-data", default="uniform,normal,windows", help="data sets for --auto")
    p.add_argument("--auto-rounds", type=int, default=3, help="timing rounds for --auto (best counts)")
    p.add_argument("--auto-queries", type=int, default=256, help="queries per data set for --auto "
                   "(single-query latency on --single of them)")
    args = p.parse_args(argv)
    if args.auto:
        t0 = time.perf_counter()
        res = run_auto(args)
        res["total_s"] = time.perf_counter() - t0
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_nw_auto.json").write_text(json.dumps(res, indent=2) + "\n")
        log(f"total {res['total_s']:.0f} s; wrote {args.out / 'bench_nw_auto.json'}")
        return 0
    scales = [int(s) for s in args.scales.split(",")]
    if args.runs and scales != [1]:
        p.error("--runs needs --scales 1")
    res: dict[str, Any] = {"python": sys.version.split()[0], "sigma": SIGMA, "k": K, "scales": {},
                           "runs": str(args.runs) if args.runs else None}
    t0 = time.perf_counter()
    for sc in scales:
        run_scale(sc, args, res)
    res["total_s"] = time.perf_counter() - t0
    summary(res)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_nw.json").write_text(json.dumps(res, indent=2) + "\n")
    wrote = [args.out / "bench_nw.json"]
    if "baselines" in res["scales"].get("1", {}):
        figure(res, args.out / "bench_nw.png")
        wrote.append(args.out / "bench_nw.png")
    log(f"total {res['total_s']:.0f} s; wrote {' and '.join(str(w) for w in wrote)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
