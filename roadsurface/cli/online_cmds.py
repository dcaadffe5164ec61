"""Online subcommands: ``stream`` (live estimates), ``predict`` (unlabelled logs), ``evaluate-online``.

All three run :class:`roadsurface.online.OnlineEstimator`; its options are the
same flags on each (``--confidence-threshold``, ``--excitation-threshold``,
``--change-rate``, ``--evidence-weight``, ``--stale-timeout``,
``--no-fusion``, ``--no-calibration``); a flag left out keeps the model's
default. See docs/online-cli.md.
"""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path
from typing import Any

import typer

from ._common import err_console, fail, note_line, say, write_stdout

_CONF = typer.Option(None, "--confidence-threshold", min=0.0, max=1.0,
                     help="Report a surface only when the top probability reaches this (else 'unknown').")
_EXC = typer.Option(None, "--excitation-threshold", min=0.0,
                    help="Excitation in g (peak of sqrt(Ax^2 + Ay^2) over the window) below which a window "
                         "adds no evidence (state 'holding').")
_RATE = typer.Option(None, "--change-rate", min=0.0,
                     help="Prior rate of surface changes per second (the fusion's transition probability).")
_WEIGHT = typer.Option(None, "--evidence-weight", min=0.0,
                       help="Exponent on each window's likelihood (overlapping windows are not independent).")
_STALE = typer.Option(None, "--stale-timeout", min=0.0,
                      help="Seconds after which a channel that sent nothing resets the estimate.")
_NO_FUSION = typer.Option(False, "--no-fusion",
                          help="Per-window calibrated probabilities, excitation-gated, without the fusion over time.")
_NO_CAL = typer.Option(False, "--no-calibration",
                       help="Ignore the model's calibration.json (the raw model probabilities).")
_MAP = typer.Option([], "--map", help="Rename an input column (or a CAN signal, Message.Signal allowed): "
                    "NAME=CHANNEL; NAME=- drops it. Repeat for more.")
_FORCE = typer.Option(False, "--force", help="Replace an existing output.")


def _command_line() -> str:
    return "roadsurface " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _options(confidence: float | None, excitation: float | None, rate: float | None, weight: float | None,
             stale: float | None, no_fusion: bool) -> dict[str, Any]:
    return {"confidence_threshold": confidence, "excitation_threshold_g": excitation, "change_rate_per_s": rate,
            "evidence_weight": weight, "stale_timeout_s": stale, "fusion": False if no_fusion else None}


def _mapping(items: list[str]) -> dict[str, str]:
    from ..data.column_map import parse_mapping

    return parse_mapping(items)


def _stdout_emit(line: str) -> None:
    try:
        write_stdout(line)
    except BrokenPipeError:  # the reader went away (| head): stop quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        raise typer.Exit(0) from None


def register(app: typer.Typer) -> None:
    """Add ``stream``, ``predict`` and ``evaluate-online`` to ``app``."""

    @app.command("stream")
    def stream_cmd(
        model: Path = typer.Option(..., "--model", "-m", help="A saved model folder (from `train`)."),
        input_: str | None = typer.Option(None, "--input", "-i", help="A run file (.parquet, or .csv: time and "
                                          "channel columns in run units), or - for CSV lines on standard input."),
        out: Path | None = typer.Option(None, "--out", "-o", help="Write the estimates to this CSV file (complete "
                                        "at the end of input; default: standard output, one flushed line per tick)."),
        force: bool = _FORCE,
        map_: list[str] = _MAP,
        can_channel: str | None = typer.Option(None, "--can", help="Read a live CAN bus on this channel "
                                               "(e.g. can0, vcan0) instead of --input."),
        dbc: Path | None = typer.Option(None, "--dbc", help="CAN database decoding the frames (default: the "
                                        "shipped roadsurface.dbc, signal names = channel names)."),
        interface: str = typer.Option("socketcan", "--interface", help="python-can interface: socketcan, virtual, "
                                      "pcan, kvaser, vector ..."),
        bitrate: int | None = typer.Option(None, "--bitrate", min=1, help="Bus bitrate, for interfaces that set it."),
        idle_timeout: float = typer.Option(5.0, "--idle-timeout", min=0.0, help="Stop after this many seconds "
                                           "without a CAN frame (0: never; Ctrl-C stops)."),
        max_frames: int | None = typer.Option(None, "--max-frames", min=1, help="Stop after this many CAN frames."),
        confidence: float | None = _CONF,
        excitation: float | None = _EXC,
        rate: float | None = _RATE,
        weight: float | None = _WEIGHT,
        stale: float | None = _STALE,
        no_fusion: bool = _NO_FUSION,
        no_calibration: bool = _NO_CAL,
    ) -> None:
        """Estimate the surface live, one CSV line per tick, from a file, standard input or a CAN bus.

        Every sample goes to the online estimator as it arrives; each tick
        (the model's sample period) gives one line: time, surface (ice, wet,
        dry or unknown), mu, confidence, excitation, p_ice, p_wet, p_dry,
        state (warming_up, estimating, holding, reset) and reason. On
        standard input the first line is the header (time and the 15
        channel names; other columns such as mu or surface are ignored); a
        line may leave channels empty (not in this message). A line that is
        not numbers gives a 'reset' line naming its line and column, and the
        stream goes on. A channel missing from the header is an error
        before streaming (exit 2).

        \b
        Examples:
          roadsurface stream --model models/nw --input runs/dlc_120_wet.parquet
          my_logger | roadsurface stream --model models/nw --input - --out live.csv
          roadsurface stream --model models/nw --can can0 --dbc car.dbc --map YawRate=AVz
        """
        from ..workflows import online_eval as ow

        if (input_ is None) == (can_channel is None):
            fail("give exactly one of --input FILE|- and --can CHANNEL")
        if can_channel is None and (dbc is not None or max_frames is not None):
            fail("--dbc and --max-frames apply to --can")
        mapping = _mapping(map_)
        if out is not None:
            from .._io import check_output_file

            check_output_file(out, force)
        opts = _options(confidence, excitation, rate, weight, stale, no_fusion)
        close = None
        counters = None
        bus = None
        try:
            if can_channel is not None:
                from ..data.logformats import load_dbc
                from ..online.can_source import CanCounters, can_samples, channel_signals, open_bus

                db = load_dbc(dbc)
                signals = channel_signals(db, mapping, f"--dbc {dbc or 'roadsurface.dbc'}")
                est = ow.load_estimator(model, calibrate=not no_calibration, **opts)
                bus = open_bus(interface, can_channel, bitrate)
                counters = CanCounters()
                samples: Any = can_samples(bus, db, signals, idle_timeout_s=idle_timeout, max_frames=max_frames,
                                           counters=counters)
                where = f"CAN {interface}:{can_channel}"
            else:
                assert input_ is not None
                ignored, samples, close = ow.open_stream_input(input_, sys.stdin, mapping)
                where = "standard input" if input_ == "-" else input_
                if ignored:
                    note_line(f"{where}: not channels, ignored: {', '.join(ignored)}")
                est = ow.load_estimator(model, calibrate=not no_calibration, **opts)
            if out is not None:
                stats = ow.stream_to_file(out, force, lambda emit: ow.stream_estimates(est, samples, emit))
            else:
                _stdout_emit(ow.header_line())
                stats = ow.stream_estimates(est, samples, _stdout_emit)
        finally:
            if close is not None:
                close()
            if bus is not None:
                bus.shutdown()
        line = f"stream: {stats.summary()}"
        if counters is not None:
            line += f"; {counters.summary()}"
        note_line(line + (f" -> {out}" if out is not None else ""))

    @app.command("predict")
    def predict_cmd(
        model: Path = typer.Option(..., "--model", "-m", help="A saved model folder (from `train`)."),
        input_: Path = typer.Option(..., "--input", "-i", help="A run folder, one .parquet run, or one .csv "
                                    "table (time and the 15 channels); labels are not needed."),
        out: Path = typer.Option(..., "--out", "-o", help="Output table: .csv or .parquet (by its suffix)."),
        fused: bool = typer.Option(False, "--fused", help="The fused online estimate per tick (the stream "
                                   "columns) instead of the per-window estimates."),
        force: bool = _FORCE,
        map_: list[str] = _MAP,
        confidence: float | None = _CONF,
        excitation: float | None = _EXC,
        rate: float | None = _RATE,
        weight: float | None = _WEIGHT,
        stale: float | None = _STALE,
        no_fusion: bool = _NO_FUSION,
        no_calibration: bool = _NO_CAL,
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    ) -> None:
        """Estimate the surface of logs without labels, per window or fused, into one table.

        Per window (default): columns run_id, time, surface, mu, confidence,
        excitation, p_ice, p_wet, p_dry - the calibrated probabilities of
        each 10-sample window; surface is 'unknown' below the confidence or
        the excitation threshold. --fused: the online estimator's output per
        tick (run_id and the stream columns). Runs must have the model's
        sample period.

        \b
        Examples:
          roadsurface import drive.blf --out imported/
          roadsurface predict --model models/nw --input imported/ --out surfaces.csv
          roadsurface predict --model models/nw --input log.csv --out fused.parquet --fused
        """
        from ..workflows.online_eval import predict

        res = predict(model, input_, out, fused=fused, force=force, mapping=_mapping(map_), progress=progress,
                      calibrate=not no_calibration,
                      **_options(confidence, excitation, rate, weight, stale, no_fusion))
        shares = ", ".join(f"{k} {v}" for k, v in sorted(res["surfaces"].items()))
        say(f"wrote {out}: {res['rows']} row(s) from {len(res['runs'])} run(s) ({shares or 'no rows'})")

    @app.command("evaluate-online")
    def evaluate_online_cmd(
        model: Path = typer.Option(..., "--model", "-m", help="A saved model folder (from `train`)."),
        runs: Path = typer.Option(..., "--runs", help="Run folder (or one .parquet) with the true surface "
                                  "(a per-sample 'surface' column: simulated runs have one)."),
        out: Path = typer.Option(..., "--out", "-o", help="Folder for online.json, report.md and figures/."),
        split: str = typer.Option("auto", help="Runs to score: 'auto' (the 'test' runs; if none, the runs the "
                                  "model was not trained on), 'all', or a split name such as 'test'."),
        allow_train_runs: bool = typer.Option(False, "--allow-train-runs", help="Score runs the model was "
                                              "trained or validated on (refused otherwise)."),
        timelines: int = typer.Option(12, "--timelines", min=0, help="Runs drawn as a timeline in the report "
                                      "(the first ones; all are scored in online.json)."),
        min_dwell: float = typer.Option(3.0, "--min-dwell", min=0.0, help="Seconds a new true surface must hold "
                                        "to count as a surface change."),
        settle: float = typer.Option(5.0, "--settle", min=0.0, help="Longest settling margin (s) after a change "
                                     "before a wrong reported change counts as false."),
        force: bool = _FORCE,
        confidence: float | None = _CONF,
        excitation: float | None = _EXC,
        rate: float | None = _RATE,
        weight: float | None = _WEIGHT,
        stale: float | None = _STALE,
        no_fusion: bool = _NO_FUSION,
        no_calibration: bool = _NO_CAL,
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
    ) -> None:
        """Score the online estimator on runs with ground truth: delays, false changes, calibration.

        Writes online.json (every metric, per run and pooled) and report.md
        with figures: a timeline per run (true and estimated mu, the fused
        probabilities, excitation, state), reliability diagrams before and
        after calibration and of the fused output, the risk-coverage curve
        and the detection delays. OUT is written whole once complete;
        --force replaces an earlier result.

        Example: roadsurface evaluate-online --model models/nw --runs runs/ --out online_eval/
        """
        from ..workflows.online_eval import OnlineEvalSettings, evaluate_online

        doc = evaluate_online(
            model, runs, out, split=None if split == "all" else split, allow_train_runs=allow_train_runs,
            max_timelines=timelines, settings=OnlineEvalSettings(min_dwell_s=min_dwell, settle_s=settle),
            force=force, progress=progress, console=err_console, command=_command_line(),
            calibrate=not no_calibration, **_options(confidence, excitation, rate, weight, stale, no_fusion),
        )
        s = doc["summary"]
        d = s["detection_delay_s"]

        def pct(x: float | None) -> str:
            return "-" if x is None else f"{100 * x:.1f} %"

        def sec(x: float | None) -> str:
            return "-" if x is None else f"{x:.2f} s"

        say(f"accuracy {pct(s['accuracy_all'])} of {s['ticks']} ticks; coverage {pct(s['selective']['coverage'])}, "
            f"selective accuracy {pct(s['selective']['accuracy'])}; delay median {sec(d['median_s'])} over "
            f"{d['changes']} change(s); false changes {s['false_changes']['count']}; "
            f"ECE fused {'-' if s['ece']['fused'] is None else format(s['ece']['fused'], '.3f')}")
        say(f"report: {out / 'report.md'}  results: {out / 'online.json'}")

    @app.command("tune-online")
    def tune_online_cmd(
        model: Path = typer.Option(..., "--model", "-m", help="A saved model folder (from `train`); "
                                   "online_options.json is written into it."),
        runs: Path = typer.Option(..., "--runs", help="Run folder holding the model's validation runs."),
        split: str | None = typer.Option(None, "--split", help="Runs to tune on instead of the model's "
                                         "validation runs: 'all' or a split name (training runs are refused)."),
        target: float = typer.Option(0.98, "--target-accuracy", min=0.0, max=1.0,
                                     help="Accuracy the confident estimates should reach on these runs."),
        dry_run: bool = typer.Option(False, "--dry-run", help="Print the choice; write nothing."),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    ) -> None:
        """Choose the online estimator's options on validation runs and store them with the model.

        Runs the model once on each validation run and replays the fusion
        filter for a grid of evidence weights, change rates and excitation
        thresholds; keeps the set with the lowest log loss of the fused
        belief, then the smallest confidence threshold whose confident
        estimates reach --target-accuracy. `stream`, `predict` and
        `evaluate-online` then use these options unless told otherwise.

        Example: roadsurface tune-online --model models/lstm --runs runs/
        """
        from ..workflows.online_tune import tune_online

        tune_online(model, runs, split=split, target_accuracy=target, write=not dry_run, progress=progress,
                    console=err_console)
