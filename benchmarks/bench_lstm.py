"""Benchmark of the Table 5.7 LSTM: training presets, single-query latency, throughput.

Run (a few minutes on a quiet 2-core machine; longer when shared):

    .venv/bin/python benchmarks/bench_lstm.py                 # synthetic thesis-sized set
    .venv/bin/python benchmarks/bench_lstm.py --runs RUNS/    # real simulated runs
    .venv/bin/python benchmarks/bench_lstm.py --quick         # smoke run, small set

Figures (all measured in this process, ratios against a baseline measured
alongside it, interleaved so machine noise hits both):

1. Seconds per epoch with the thesis preset (batch 15), extrapolated from a
   timed fraction of an epoch, for the custom ReLU cell and for the fused
   ``torch.nn.LSTM`` (tanh) baseline of the same shape.
2. Thesis preset trained for ``--thesis-epochs`` epochs (not 100: that takes
   an hour or more here); its best validation accuracy is the target.
3. The fast preset trained in full; time until its validation accuracy first
   reaches the target, compared with the thesis's 99 minutes and with the
   thesis preset's own (extrapolated) 100-epoch time.
4. Single-query latency: PyTorch (``inference_mode``), the pure-NumPy
   forward pass, ONNX Runtime, and ``predict_proba`` on one window (its
   small-batch path runs ONNX Runtime); ratio to the thesis's 0.544 ms.
5. Batched throughput (windows per second), PyTorch and ONNX Runtime.

The synthetic sets follow the thesis's protocol: 134 runs (ice / wet / dry)
of 280 samples at 10 Hz -> 36,314 windows of 10 x 15, a run-wise 90/10
split, eq. 5.1 normalisation fitted on the training runs. ``templates``
(default, :func:`template_runs`) gives each surface a pattern whose strength
varies per run, so weak runs are ambiguous and accuracy stays below 100 %.
``vehicle`` (:func:`synthetic_runs`) follows a crude vehicle model; its
surface signal is so subtle that the thesis preset (L1 1e-4 with Adam, dropout
0.5) drives the input kernels to zero and stays at chance, which makes it
useless as a target.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.run_folders import read_runs
from roadsurface.data.run_metadata import RunMetadata
from roadsurface.data.runs import Run
from roadsurface.data.windows import protocol_datasets
from roadsurface.models.neural import (
    PRESETS,
    LSTMClassifier,
    LSTMNetwork,
    numpy_forward,
    numpy_weights,
)
from roadsurface.models.onnx_export import export_onnx, onnx_session

THESIS_TRAIN_MIN = 99.0  # Sec. 5.2: about 1 h 40 min (we use 99 min, the figure)
THESIS_QUERY_MS = 0.544  # Table 5.10 / Sec. 5.4 average prediction time
TABLE_5_7 = (130, 30, 125, 115)
G = 9.80665


def synthetic_runs(n_runs: int = 134, n_samples: int = 280, seed: int = 0, noise: float = 1.0,
                   excitation: float = 1.0) -> list[Run]:
    """Thesis-sized synthetic runs with surface-dependent dynamics (see module docstring)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) * 0.1
    runs = []
    for k in range(n_runs):
        surface = ("ice", "wet", "dry")[k % 3]
        mu = {"ice": 0.1, "wet": 0.5, "dry": 0.9}[surface] * rng.uniform(0.85, 1.15)
        v = rng.uniform(30, 200) / 3.6 * (1 + 0.15 * np.sin(2 * np.pi * t / rng.uniform(8, 30) + rng.uniform(0, 6)))
        steer_rw = excitation * rng.uniform(0.0, 0.06) * (np.sin(2 * np.pi * rng.uniform(0.05, 0.5) * t + rng.uniform(0, 6))
                                             + 0.5 * np.sin(2 * np.pi * rng.uniform(0.1, 1.0) * t))
        torque = excitation * rng.uniform(0, 1500) * np.sin(2 * np.pi * rng.uniform(0.03, 0.3) * t + rng.uniform(0, 6))
        ay_d = v**2 * steer_rw / 2.7
        ax_d = torque / (1400 * 0.31)
        ay = mu * G * np.tanh(ay_d / (mu * G))
        ax = mu * G * np.tanh(ax_d / (mu * G))
        yaw = ay / np.maximum(v, 1.0)
        slip = 0.02 * ax_d / (mu * G)
        omega = v / 0.31
        beta = 0.05 * np.tanh(ay_d / (mu * G)) * (1.5 - mu)
        sat = np.tanh(ay_d / (mu * G))
        cols = {
            "AVy_L1": omega * (1 + slip - yaw * 0.8 / np.maximum(v, 1)) * 60 / (2 * np.pi),
            "AVy_L2": omega * (1 - yaw * 0.8 / np.maximum(v, 1)) * 60 / (2 * np.pi),
            "AVy_R1": omega * (1 + slip + yaw * 0.8 / np.maximum(v, 1)) * 60 / (2 * np.pi),
            "AVy_R2": omega * (1 + yaw * 0.8 / np.maximum(v, 1)) * 60 / (2 * np.pi),
            "AVz": np.degrees(yaw),
            "Ax_SM": ax / G,
            "Ay_SM": ay / G,
            "My_WC_L1": torque / 2,
            "My_WC_L2": -np.abs(torque) * 0.05,
            "My_WC_R1": torque / 2,
            "My_WC_R2": -np.abs(torque) * 0.05,
            "My_SW": 3.0 * mu * sat + 0.5 * steer_rw,
            "Steer_SW": np.degrees(steer_rw * 16),
            "Vx_SM": v * 3.6,
            "Vy_SM": beta * v * 3.6,
        }
        scale = {"AVy": 2.0, "AVz": 0.3, "Ax_SM": 0.01, "Ay_SM": 0.01, "My_WC": 20.0, "My_SW": 0.3,
                 "Steer_SW": 0.5, "Vx_SM": 0.3, "Vy_SM": 0.2}
        data = {"time": t}
        for name in CHANNEL_NAMES:
            sd = next(v for key, v in scale.items() if name.startswith(key))
            data[name] = cols[name] + rng.normal(0, sd * noise, n_samples)
        runs.append(Run(RunMetadata(f"syn{k:03d}", surface=surface, split="trainval", source="synthetic"),
                        pd.DataFrame(data)))
    return runs


def template_runs(n_runs: int = 134, n_samples: int = 280, seed: int = 0, strength: tuple[float, float] = (0.1, 1.0)) -> list[Run]:
    """Thesis-sized runs of controlled difficulty: a per-surface pattern of weak, run-specific strength.

    Channel ``c`` of a run on surface ``s`` is ``a (m[s, c] + sin(w[s, c] t + phi)) + b + noise``
    with ``a`` drawn per run from ``strength`` (weak runs are ambiguous), a run offset ``b`` and
    unit white noise; ``m``, ``w`` are fixed per surface and channel. Not physics: a set on which
    the thesis's regularised network does learn (compare :func:`synthetic_runs`).
    """
    rng = np.random.default_rng(seed)
    fixed = np.random.default_rng(1234)
    m = fixed.normal(size=(3, 15))
    w = fixed.uniform(0.2, 1.5, size=(3, 15))
    t = np.arange(n_samples) * 0.1
    runs = []
    for k in range(n_runs):
        s = k % 3
        a = rng.uniform(*strength)
        x = a * (m[s] + np.sin(w[s] * t[:, None] * 10 + rng.uniform(0, 2 * np.pi, 15)))
        x = x + rng.normal(0, 0.5, 15) + rng.normal(0, 1.0, (n_samples, 15))
        data = {"time": t, **{name: x[:, c] for c, name in enumerate(CHANNEL_NAMES)}}
        runs.append(Run(RunMetadata(f"tpl{k:03d}", surface=("ice", "wet", "dry")[s], split="trainval",
                                    source="synthetic"), pd.DataFrame(data)))
    return runs


def time_train_batches(net: LSTMNetwork, X: torch.Tensor, y: torch.Tensor, batch: int, n_batches: int) -> float:
    """Seconds per training batch (Adam, CE + L1), median of ``n_batches`` after a warm-up."""
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    kernels = net.input_kernels()
    net.train()
    times = []
    for k in range(n_batches + 3):
        idx = torch.randint(0, len(X), (batch,))
        t0 = time.perf_counter()
        loss = torch.nn.functional.cross_entropy(net(X[idx]), y[idx]) + 1e-4 * sum(w.abs().sum() for w in kernels)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if k >= 3:
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def latency_ms(fn, n: int = 400) -> float:  # type: ignore[no-untyped-def]
    """Median milliseconds of ``fn()`` over ``n`` calls after a warm-up."""
    for _ in range(30):
        fn()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out) * 1e3


def first_reach(history: dict[str, list[float]], target: float) -> tuple[int | None, float | None]:
    """(epoch, seconds) at which validation accuracy first reaches ``target``."""
    for k, (acc, sec) in enumerate(zip(history["val_accuracy"], history["seconds"], strict=True)):
        if acc >= target - 1e-12:
            return k + 1, sec
    return None, None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=Path, help="Run folder to use instead of the synthetic set.")
    ap.add_argument("--synthetic", choices=("templates", "vehicle"), default="templates",
                    help="Synthetic set: 'templates' (default; the thesis preset learns on it) or "
                    "'vehicle' (a crude vehicle model; too subtle: the thesis preset stays at chance).")
    ap.add_argument("--thesis-epochs", type=int, default=2, help="Epochs of the thesis preset actually trained.")
    ap.add_argument("--timing-batches", type=int, default=60, help="Batches timed per epoch estimate.")
    ap.add_argument("--threads", type=int, default=1,
                    help="Torch threads (1: on a shared machine more threads spin against each other).")
    ap.add_argument("--quick", action="store_true", help="Small set and few epochs (smoke test).")
    ap.add_argument("--json", type=Path, help="Write the figures as JSON here.")
    ap.add_argument("--skip-training", action="store_true", help="Only epoch timings and inference.")
    ap.add_argument("--only-inference", action="store_true", help="Only latency and throughput (a 1-epoch model).")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads")
    results: dict[str, object] = {"threads": args.threads}

    # ---- data
    t0 = time.perf_counter()
    if args.runs:
        run_set = list(read_runs(args.runs))
        source = str(args.runs)
    else:
        make = template_runs if args.synthetic == "templates" else synthetic_runs
        run_set = make(n_runs=24 if args.quick else 134, n_samples=120 if args.quick else 280)
        source = f"synthetic ({args.synthetic})"
    data = protocol_datasets(run_set, method="thesis", val_fraction=0.1, seed=0)
    Xtr, ytr = data.train.X, data.train.surface
    Xva, yva = data.val.X, data.val.surface
    print(f"data ({source}): {len(Xtr)} training / {len(Xva)} validation windows of {Xtr.shape[1:]} "
          f"from {len(data.train_ids)} / {len(data.val_ids)} runs ({time.perf_counter() - t0:.1f} s)")
    results.update(source=source, n_train=len(Xtr), n_val=len(Xva))

    if not args.only_inference:
        # ---- 1. seconds per epoch, thesis preset (batch 15), custom ReLU cell vs fused nn.LSTM
        thesis = PRESETS["thesis"]
        Xt, yt = torch.from_numpy(Xtr), torch.from_numpy(ytr)
        per_batch: dict[str, list[float]] = {"relu": [], "tanh": []}
        torch.manual_seed(0)
        nets = {a: LSTMNetwork(15, TABLE_5_7, 3, a, 0.5) for a in per_batch}
        for _ in range(3):  # interleave so that load changes hit both
            for a, net in nets.items():
                per_batch[a].append(time_train_batches(net, Xt, yt, thesis.batch_size, args.timing_batches // 3))
        batches_per_epoch = int(np.ceil(len(Xtr) / thesis.batch_size))
        s_epoch = {a: statistics.median(v) * batches_per_epoch for a, v in per_batch.items()}
        print("\n[1] thesis preset, seconds per epoch (extrapolated from "
              f"{args.timing_batches} timed batches of {thesis.batch_size}; {batches_per_epoch} batches/epoch)")
        print(f"    custom ReLU cell : {s_epoch['relu']:7.1f} s/epoch  -> 100 epochs ~ {s_epoch['relu'] * 100 / 60:.1f} min")
        print(f"    nn.LSTM tanh     : {s_epoch['tanh']:7.1f} s/epoch  (baseline)")
        print(f"    ratio ReLU/tanh  : {s_epoch['relu'] / s_epoch['tanh']:.2f}")
        results["thesis_s_per_epoch"] = s_epoch
        big = {a: statistics.median([time_train_batches(n, Xt, yt, 256, 4) for _ in range(2)]) for a, n in nets.items()}
        print(f"    batch 256: ReLU {big['relu'] * np.ceil(len(Xtr) / 256):.1f} s/epoch, "
              f"tanh {big['tanh'] * np.ceil(len(Xtr) / 256):.1f} s/epoch (ratio {big['relu'] / big['tanh']:.2f})")
        results["b256_s_per_epoch"] = {a: v * float(np.ceil(len(Xtr) / 256)) for a, v in big.items()}

    clf: LSTMClassifier | None = None
    if not (args.skip_training or args.only_inference):
        # ---- 2. thesis preset for a few epochs: the target accuracy
        th_epochs = 1 if args.quick else args.thesis_epochs
        th = LSTMClassifier(preset="thesis", epochs=th_epochs, random_state=0, verbose=True)
        th.fit(Xtr, ytr, validation_data=(Xva, yva))
        target = max(th.history_["val_accuracy"])
        print(f"\n[2] thesis preset, {th_epochs} of 100 epochs: val accuracy per epoch "
              f"{[round(a, 4) for a in th.history_['val_accuracy']]}, {th.train_seconds_:.0f} s "
              f"({th.train_seconds_ / th_epochs:.1f} s/epoch measured)")
        print(f"    target = best thesis-preset val accuracy = {target:.4f}")
        results["thesis_run"] = {"epochs": th_epochs, "val_accuracy": th.history_["val_accuracy"],
                                 "seconds": th.train_seconds_, "target": target}

        # ---- 3. fast preset in full
        fast = LSTMClassifier(preset="fast", random_state=0, verbose=True)
        if args.quick:
            fast.set_params(epochs=4)
        fast.fit(Xtr, ytr, validation_data=(Xva, yva))
        ep, sec = first_reach(fast.history_, target)
        p = fast.resolved_training()
        print(f"\n[3] fast preset ({p.epochs} epochs max, batch {p.batch_size}, one-cycle peak lr "
              f"{p.learning_rate:g}, patience {p.patience}): ran {fast.n_epochs_} epochs in "
              f"{fast.train_seconds_:.0f} s, best val accuracy {fast.best_score_['val_accuracy']:.4f} "
              f"(epoch {fast.best_epoch_})")
        print(f"    val accuracy per epoch {[round(a, 4) for a in fast.history_['val_accuracy']]}")
        if ep is None:
            print(f"    did NOT reach the target {target:.4f}")
        else:
            thesis_100 = s_epoch["relu"] * 100
            print(f"    reached target {target:.4f} at epoch {ep} after {sec:.0f} s = {sec / 60:.2f} min")
            print(f"    vs thesis 99 min: {THESIS_TRAIN_MIN * 60 / sec:.1f}x sooner (goal >= 20x); "
                  f"vs this machine's thesis preset (100 epochs ~ {thesis_100 / 60:.0f} min): "
                  f"{thesis_100 / sec:.1f}x; full fast run {fast.train_seconds_ / 60:.2f} min")
        results["fast_run"] = {"val_accuracy": fast.history_["val_accuracy"], "seconds": fast.history_["seconds"],
                               "reached_epoch": ep, "reached_seconds": sec, "train_seconds": fast.train_seconds_,
                               "best": fast.best_score_}
        clf = fast
    if clf is None:
        clf = LSTMClassifier(preset="fast", epochs=1, patience=None, random_state=0).fit(Xtr[:2000], ytr[:2000])

    # ---- 4. single-query latency (1 thread, as a deployed query would run)
    torch.set_num_threads(1)
    x1 = Xva[:1].copy()
    x1t = torch.from_numpy(x1)
    net = clf.network_
    with tempfile.TemporaryDirectory() as tmp:
        path = export_onnx(clf, Path(tmp) / "m.onnx")
        sess = onnx_session(path, threads=1)
        base = LSTMNetwork(15, TABLE_5_7, 3, "tanh").eval()

        def torch_query() -> None:
            with torch.inference_mode():
                net(x1t)

        def base_query() -> None:
            with torch.inference_mode():
                base(x1t)

        layers, head = numpy_weights(net)
        lat = {
            "torch_relu": latency_ms(torch_query),
            "torch_tanh_fused_baseline": latency_ms(base_query),
            "numpy_forward": latency_ms(lambda: numpy_forward(layers, head, x1, "relu")),
            "onnxruntime": latency_ms(lambda: sess.run(None, {"windows": x1})),
            "clf.predict_proba(1 window)": latency_ms(lambda: clf.predict_proba(x1)),
        }
        print("\n[4] single-query latency (median, 1 thread)")
        for k, v in lat.items():
            print(f"    {k:28s} {v:7.3f} ms   thesis/this = {THESIS_QUERY_MS / v:5.2f}x   "
                  f"vs fused-torch baseline {v / lat['torch_tanh_fused_baseline']:.2f}")
        results["latency_ms"] = lat

        # ---- 5. batched throughput
        xb = np.ascontiguousarray(Xva[:4096] if len(Xva) >= 4096 else np.resize(Xva, (4096, *Xva.shape[1:])))
        torch.set_num_threads(args.threads)
        sess_b = onnx_session(path, threads=args.threads)
        thr = {}
        xbt = torch.from_numpy(xb)

        def torch_batch() -> None:
            with torch.inference_mode():
                net(xbt)

        for name, fn in (("torch", torch_batch), ("onnxruntime", lambda: sess_b.run(None, {"windows": xb})),
                         ("clf.predict_proba", lambda: clf.predict_proba(xb))):
            fn()
            t0 = time.perf_counter()
            reps = 3
            for _ in range(reps):
                fn()
            thr[name] = reps * len(xb) / (time.perf_counter() - t0)
        print(f"\n[5] batched throughput (4096 windows, {args.threads} threads): "
              + ", ".join(f"{k} {v:,.0f} windows/s" for k, v in thr.items())
              + f"; ORT/torch = {thr['onnxruntime'] / thr['torch']:.2f}")
        results["throughput_windows_per_s"] = thr
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
