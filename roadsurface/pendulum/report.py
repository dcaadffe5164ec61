"""Outputs of the pendulum study: ``results.json``, ``report.md``, figures, data and models.

Folder layout written by :func:`write_outputs`::

    results.json                 metrics per model, baseline, thesis figures, setup
    report.md                    Tables 3.5 and 4.3 beside the thesis, figures, choices
    fig_3_10_theta.png           sample measurement data (Figures 3.10-3.12)
    fig_3_11_x.png
    fig_3_12_voltage.png
    fig_3_15_lstm.png            friction estimate against truth on the test set (Fig. 3.15)
    fig_4_6_nadaraya_watson.png  the same for Nadaraya-Watson (Fig. 4.6)
    fig_friction_training.png    friction force of the 24 training data sets
    datasets.npz                 the simulated data sets (no pickle)
    models/lstm/, models/nadaraya_watson/, models/nadaraya_watson_alternative/

Every file is written atomically; ``results.json`` is written last, so its
presence marks a complete study. An existing ``results.json`` is refused
unless ``force``.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .._io import (  # noqa: E402
    OutputExistsError,
    atomic_path,
    check_writable,
    sha256_file,
    write_json,
    write_text,
)
from .datasets import MEASUREMENT_NAMES, MEASUREMENT_UNITS  # noqa: E402
from .study import StudyResult, thesis_reference  # noqa: E402

RESULTS_FILE = "results.json"
REPORT_FILE = "report.md"
DATA_FILE = "datasets.npz"
MEASUREMENT_FIGURES = {"theta": "fig_3_10_theta.png", "x": "fig_3_11_x.png", "V": "fig_3_12_voltage.png"}
ESTIMATE_FIGURES = {"lstm": "fig_3_15_lstm.png", "nadaraya_watson": "fig_4_6_nadaraya_watson.png"}
TRAINING_FRICTION_FIGURE = "fig_friction_training.png"
FIGURE_NUMBERS = {"theta": "3.10", "x": "3.11", "V": "3.12"}
MODEL_TITLES = {"lstm": "LSTM", "nadaraya_watson": "Nadaraya-Watson", "nadaraya_watson_alternative": "Nadaraya-Watson"}


def _save_figure(fig: Figure, path: Path, force: bool) -> None:
    with atomic_path(path, force=force) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def measurement_figure(result: StudyResult, channel: str, run_index: int = 0) -> Figure:
    """Figures 3.10-3.12: one measured channel of a training data set, normalised with noise.

    The noisy, normalised samples the estimators see are dots; the noise-free
    normalised signal is the line; the right axis gives the SI value.
    """
    k = MEASUREMENT_NAMES.index(channel)
    d = result.data
    run = d.train_runs[run_index]
    norm = d.normaliser
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    ax.plot(run.t, d.train_measured[run_index, :, k], ".", ms=2.5, color="tab:blue", alpha=0.6,
            label=f"measured: normalised + N(0, {d.config.noise_variance:g}) noise")
    clean = norm.transform(d.train_raw[run_index])[:, k]
    ax.plot(run.t, clean, "-", color="black", lw=1.4, label="noise-free, normalised (eqs. 3.28-3.30)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{channel} (normalised)")
    s0 = run.initial_state
    ax.set_title(
        f"Figure {FIGURE_NUMBERS[channel]}: {channel} of training data set {run_index + 1} "
        f"({run.schedule.replace('_', '-')} friction; x0 = {s0.x:.3g}, theta0 = {s0.theta:.3g}, "
        f"xdot0 = {s0.x_dot:.3g}, thetadot0 = {s0.theta_dot:.3g})", fontsize=8,
    )
    sec = ax.secondary_yaxis(
        "right",
        functions=(lambda v: v * norm.scale_[k] + norm.max_[k], lambda y: (y - norm.max_[k]) / norm.scale_[k]),
    )
    sec.set_ylabel(f"{channel} [{MEASUREMENT_UNITS[channel]}]")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def estimate_figure(result: StudyResult, name: str) -> Figure:
    """Figures 3.15 / 4.6: the model's friction estimate against the true force on the test set."""
    d = result.data
    score = result.scores[name]
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    ax.plot(d.t_test, d.y_test, "-", color="black", lw=1.6, label="true friction force")
    ok = score.answered
    ax.plot(d.t_test[ok], score.predictions[ok], ".", ms=3, color="tab:red", label=f"{MODEL_TITLES[name]} estimate")
    if (~ok).any():
        ax.plot(d.t_test[~ok], score.predictions[~ok], "x", ms=3, color="tab:gray",
                label=f"no neighbour: training-mean fallback ({int((~ok).sum())})")
    ax.axhline(result.baseline_value, color="tab:green", lw=0.8, ls="--", label="baseline (training mean)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("friction force [N]")
    number = "3.15" if name == "lstm" else "4.6"
    ax.set_title(f"Figure {number}: friction estimation using {MODEL_TITLES[name]} "
                 f"(RMSE {score.rmse:.3f} N; baseline {result.baseline_rmse:.3f} N)", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def training_friction_figure(result: StudyResult) -> Figure:
    """Friction force [N] of every training data set and of the test run."""
    d = result.data
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for run in d.train_runs:
        ax = axes[0] if run.schedule == "constant" else axes[1]
        ax.plot(run.t, run.friction, lw=0.8, alpha=0.7)
    axes[0].plot(d.test_run.t, d.test_run.friction, color="black", lw=1.8, label="test run")
    axes[1].plot(result.time_varying_run.t, result.time_varying_run.friction, color="black", lw=1.8,
                 label="time-varying test run")
    axes[0].set_title("constant friction (eqs. 3.24-3.25)", fontsize=9)
    axes[1].set_title("time-varying friction (eqs. 3.26-3.27)", fontsize=9)
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("friction force [N]")
    fig.tight_layout()
    return fig


def _fmt_seconds(s: float) -> str:
    if s == 0:
        return "0 s"
    if s < 1e-3:
        return f"{s * 1e3:.3f} ms"
    if s < 1:
        return f"{s * 1e3:.1f} ms"
    return f"{s:.1f} s"


def _fmt_bytes(b: float) -> str:
    return f"{b / 1000:.1f} KB"


def _model_table(res: dict[str, Any], name: str, table: str) -> str:
    ours = res[name]
    th = res["thesis"][name]
    storage_what = "model folder: JSON + safetensors" if name == "lstm" else "model folder: stored training windows (.npz) + JSON"
    thesis_storage = "Architecture + Weights" if name == "lstm" else "Data Set Size"
    rows = [
        ("Error (RMSE) over the entire time interval [N]", f"{th['rmse']:.3f}", f"{ours['rmse']:.3f}"),
        ("Training time", _fmt_seconds(th["train_seconds"]), _fmt_seconds(ours["train_seconds"])),
        ("Required storage", f"{th['storage_bytes'] / 1000:.0f} KB ({thesis_storage})",
         f"{_fmt_bytes(ours['storage_bytes'])} ({storage_what})"),
        (f"Average prediction time (across all {ours['n_queries']} queries)",
         _fmt_seconds(th["mean_predict_seconds"]), _fmt_seconds(ours["mean_predict_seconds"])),
    ]
    lines = [f"**Table {table}** ({MODEL_TITLES[name]})", "", "| Feature | Thesis | This run |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def report_markdown(result: StudyResult, res: dict[str, Any]) -> str:
    """The Markdown report."""
    cfg = result.config
    d = result.data
    setup = res["setup"]
    nw, alt = res["nadaraya_watson"], res["nadaraya_watson_alternative"]
    ref = thesis_reference()
    tv = res["time_varying_test"]
    q = f" (quick run: LSTM trained for only {cfg.lstm_epochs} epochs)" if cfg.quick else ""
    init = np.asarray(setup["train_initial_states"])
    lines = [
        "# Inverted pendulum friction estimation (thesis Sections 3.5 and 4.4)" + q,
        "",
        f"Test set: one run from `[x, theta, xdot, thetadot] = [0, 0.05, 0, 0]` with "
        f"{setup['test_friction'].replace('_', '-')} friction (eqs. 3.24-3.25), "
        f"{setup['n_test_windows']} friction estimates labelled at {setup['test_label_times_s'][0]:.3f}-"
        f"{setup['test_label_times_s'][1]:.3f} s. RMSE in **newtons** (friction force on the cart).",
        "",
        "## Summary",
        "",
        "| Model | RMSE [N] | Thesis RMSE | Training time | Storage | Mean prediction time | Queries without estimate |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in ("lstm", "nadaraya_watson", "nadaraya_watson_alternative"):
        r = res[name]
        label = MODEL_TITLES[name]
        if name.startswith("nadaraya"):
            label += f" ({r['threshold_reading']} reading, radius {r['radius']:.3f})"
        th = ref[name]["rmse"] if name in ref else ref["nadaraya_watson"]["rmse"]
        lines.append(
            f"| {label} | {r['rmse']:.3f} (answered only: {r['rmse_answered']:.3f}) | {th:.3f} | "
            f"{_fmt_seconds(r['train_seconds'])} | {_fmt_bytes(r['storage_bytes'])} | "
            f"{_fmt_seconds(r['mean_predict_seconds'])} | {r['n_no_neighbour']} of {r['n_queries']} |"
        )
    lines += [
        f"| Baseline: training mean ({result.baseline_value:.3f} N) | {result.baseline_rmse:.3f} | - | 0 s | - | - | 0 |",
        "",
        _model_table(res, "lstm", "3.5"),
        "",
        _model_table(res, "nadaraya_watson", "4.3"),
        "",
        "The thesis's absolute RMSE values are not comparable one to one: its LQR weights, initial "
        "states and noise realisation are not published, and its RMSE (5.6 N and 3.8 N) exceeds the "
        f"whole range of our friction forces ({d.y_train.min():.2f} to {d.y_train.max():.2f} N in training). "
        "Compare each model with the baseline of the same run.",
        "",
        "### Time-varying test run (eqs. 3.26-3.27, same initial state)",
        "",
        "| Model | RMSE [N] |",
        "|---|---|",
        f"| LSTM | {tv['lstm_rmse']:.3f} |",
        f"| Nadaraya-Watson ({nw['threshold_reading']}) | {tv['nadaraya_watson_rmse']:.3f} "
        f"({tv['nadaraya_watson_n_no_neighbour']} queries without neighbour) |",
        f"| Nadaraya-Watson ({alt['threshold_reading']}) | {tv['nadaraya_watson_alternative_rmse']:.3f} |",
        f"| Baseline (training mean) | {tv['baseline_mean_rmse']:.3f} |",
        "",
        "## Figures",
        "",
        f"![Figure 3.15]({ESTIMATE_FIGURES['lstm']})",
        "",
        f"![Figure 4.6]({ESTIMATE_FIGURES['nadaraya_watson']})",
        "",
    ]
    lines += [f"![Figure {FIGURE_NUMBERS[c]}]({f})\n" for c, f in MEASUREMENT_FIGURES.items()]
    lines += [
        f"![Training friction]({TRAINING_FRICTION_FIGURE})",
        "",
        "## Setup and readings",
        "",
        "* Model: cart-pole with motor and friction, eqs. 3.18-3.23, Table 3.3; Stribeck law as corrected "
        "in ERRATA; static friction (eq. 3.23) inside a Karnopp stick band |xdot| < 1e-4 m/s, balancing "
        "the motor force plus the pendulum's reaction on the cart; hybrid integration with SciPy Radau "
        "(implicit, stiff; counterpart of ode23tb), events at every friction-mode switch and at the "
        "coefficient switches of eqs. 3.26-3.27, max step 1 ms.",
        f"* LQR on the frictionless linearisation, V = -K state, Q = diag{tuple(setup['lqr']['Q_diag'])}, "
        f"R = {setup['lqr']['R']}; K = {np.round(setup['lqr']['K'], 3).tolist()}; closed-loop eigenvalues "
        f"{', '.join(f'{re:.2f}{im:+.2f}j' for re, im in setup['lqr']['closed_loop_eigenvalues'])} 1/s.",
        f"* Data: {setup['n_train_sets']} training sets ({setup['n_constant']} constant, "
        f"{setup['n_time_varying']} time-varying friction) x {setup['samples_per_set']} samples at "
        f"t = {setup['sample_times_s'][0]:.3f}-{setup['sample_times_s'][1]:.3f} s; initial states from a "
        f"seeded Latin hypercube (seed {setup['seed']}) over x = 0, theta in "
        f"{tuple(setup['initial_state_box']['theta'])} rad, xdot in {tuple(setup['initial_state_box']['x_dot'])} m/s, "
        f"thetadot in {tuple(setup['initial_state_box']['theta_dot'])} rad/s "
        f"(drawn: theta {init[:, 1].min():.3f}..{init[:, 1].max():.3f}, xdot {init[:, 2].min():.3f}..{init[:, 2].max():.3f}, "
        f"thetadot {init[:, 3].min():.3f}..{init[:, 3].max():.3f}).",
        "* Measurements theta [rad], x [m], V [V] normalised with eqs. 3.28-3.30 as printed, "
        "(y - max) / (max - min), statistics from the noise-free training measurements only "
        f"(min {np.round(setup['normalisation']['min'], 4).tolist()}, max {np.round(setup['normalisation']['max'], 4).tolist()}); "
        f"then N(0, 0.02) noise, 0.02 read as the variance (std {setup['noise']['std']:.4f}).",
        f"* Windows: {setup['window']} samples, labelled with the true friction force at the next sample; "
        f"{setup['n_train_windows']} training windows.",
        f"* LSTM: Table 3.4 (10-10 ReLU LSTM, dense linear), {setup['lstm_epochs']} epochs, batch "
        f"{setup['lstm_batch_size']}, Adam 1e-3, targets standardised inside the model; training time is "
        "the model's own `train_seconds_` (the training loop only).",
        f"* Nadaraya-Watson: Gaussian kernel, sigma = {nw['bandwidth']}, threshold {nw['threshold']}. "
        f"Reported as `nadaraya_watson`: **{nw['neighbourhood']}**; beside it: {alt['neighbourhood']}. "
        "Queries with no training window inside the threshold have no estimate; they are counted, "
        "get the training-mean fallback in `rmse` and are drawn as grey crosses.",
        "* Prediction time: each of the test queries predicted alone, mean wall time; storage: bytes of "
        "the saved model folder.",
        "",
        f"Study wall time: {setup['study_seconds']:.1f} s"
        + (f"; command: `{res['command']}`." if res.get("command") else "."),
        "",
    ]
    return "\n".join(lines)


def write_outputs(
    result: StudyResult, out_dir: str | Path, force: bool = False, command: str | None = None
) -> dict[str, Any]:
    """Write every output of ``result`` into ``out_dir``; return the results dict.

    ``command`` (the command line that ran the study) is recorded in
    ``results.json`` and the report.

    The models saved by :func:`~.study.run_study` under ``result.models_dir``
    are moved to ``out_dir/models``.
    """
    out = Path(out_dir)
    check_writable(out / RESULTS_FILE, force)
    out.mkdir(parents=True, exist_ok=True)
    res = result.as_dict()
    if command:
        res = {"command": command, **res}
    for channel, fname in MEASUREMENT_FIGURES.items():
        _save_figure(measurement_figure(result, channel), out / fname, force=True)
    for name, fname in ESTIMATE_FIGURES.items():
        _save_figure(estimate_figure(result, name), out / fname, force=True)
    _save_figure(training_friction_figure(result), out / TRAINING_FRICTION_FIGURE, force=True)
    with atomic_path(out / DATA_FILE, force=True) as tmp:
        staged = tmp.with_suffix(".npz")  # NumPy insists on the .npz suffix
        try:
            result.data.save(staged)
            staged.replace(tmp)
        finally:
            staged.unlink(missing_ok=True)
    models = out / "models"
    src = Path(result.models_dir)
    if src.resolve() != models.resolve():
        models.mkdir(exist_ok=True)
        for folder in sorted(p for p in src.iterdir() if p.is_dir()):
            dest = models / folder.name
            if dest.exists():
                if not force:
                    raise OutputExistsError(f"{dest} exists; pass --force to overwrite it")
                shutil.rmtree(dest)
            shutil.move(str(folder), str(dest))
    res["files"] = {
        "report": REPORT_FILE,
        "figures": list(MEASUREMENT_FIGURES.values()) + list(ESTIMATE_FIGURES.values()) + [TRAINING_FRICTION_FIGURE],
        "datasets": DATA_FILE,
        "models": sorted(f"models/{p.name}" for p in models.iterdir() if p.is_dir()),
    }
    res["sha256"] = {DATA_FILE: sha256_file(out / DATA_FILE)}
    write_text(out / REPORT_FILE, report_markdown(result, res), force=True)
    write_json(out / RESULTS_FILE, _json_safe(res), force=True)
    return res


def _json_safe(obj: Any) -> Any:
    """Replace NaN/inf by None so that ``results.json`` is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj
