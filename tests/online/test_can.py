"""Live CAN input: python-can's virtual bus in-process, frames encoded with the shipped DBC by cantools."""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

can = pytest.importorskip("can")
from can.interfaces import virtual  # noqa: E402

from roadsurface.cli import app  # noqa: E402
from roadsurface.data.channels import CHANNEL_NAMES, CHANNELS  # noqa: E402
from roadsurface.data.logformats import DEFAULT_DBC, load_dbc  # noqa: E402
from roadsurface.data.run_folders import write_runs  # noqa: E402
from roadsurface.data.run_metadata import RunMetadata  # noqa: E402
from roadsurface.data.runs import Run  # noqa: E402
from roadsurface.online.can_source import CanCounters, can_samples, channel_signals  # noqa: E402

LEVEL = {"ice": -3.0, "wet": 0.0, "dry": 3.0}
BASE = 1000.0  # the bus's clock at the first frame (s): times are relative to it
_names = itertools.count()


def run_on(surface: str, run_id: str, seconds: float, seed: int, split: str = "trainval") -> Run:
    """A 10 Hz run at a surface-dependent level inside every channel's DBC range."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds / 0.1))
    t = np.round(np.arange(n) * 0.1, 10)
    data = {"time": t}
    for i, c in enumerate(CHANNELS):
        scale = min(abs(c.physical_range[0]), abs(c.physical_range[1])) / 8
        data[c.name] = scale * (LEVEL[surface] + 0.5 * np.sin(0.3 * t + i) + rng.normal(0.0, 0.2, n))
    return Run(RunMetadata(run_id, source="test", surface=surface, split=split, seed=seed), pd.DataFrame(data))


def bus_name() -> str:
    return f"roadsurface-test-{time.monotonic_ns()}-{next(_names)}"


def frames_of(run: Run, db) -> list[tuple[float, int, bytes]]:
    """(timestamp, id, payload) of every message of every sample, in time order."""
    out = []
    for _, row in run.data.iterrows():
        for msg in db.messages:
            payload = msg.encode({s.name: float(row[s.name]) for s in msg.signals})
            out.append((BASE + float(row["time"]), msg.frame_id, bytes(payload)))
    return out


def quantised(run: Run, db) -> pd.DataFrame:
    """The run as the DBC's scaling carries it (what a receiver decodes)."""
    df = run.data.copy()
    for msg in db.messages:
        for i, row in df.iterrows():
            values = msg.decode(msg.encode({s.name: float(row[s.name]) for s in msg.signals}))
            for name, v in values.items():
                df.at[i, name] = v
    return df


def sender(channel: str, frames: list[tuple[float, int, bytes]], receivers: int = 1) -> threading.Thread:
    """A thread that waits until ``receivers`` other buses are on ``channel``, then sends ``frames``."""
    def send() -> None:
        with can.Bus(interface="virtual", channel=channel, preserve_timestamps=True) as tx:
            deadline = time.monotonic() + 60
            while len(virtual.channels.get(channel, [])) < receivers + 1 and time.monotonic() < deadline:
                time.sleep(0.005)
            for stamp, fid, data in frames:
                tx.send(can.Message(timestamp=stamp, arbitration_id=fid, data=data, is_extended_id=False))

    th = threading.Thread(target=send, daemon=True)
    th.start()
    return th


def test_channel_signals_of_the_shipped_dbc_and_a_map():
    db = load_dbc()
    sig = channel_signals(db)
    assert sorted(sig) == [0x100, 0x110, 0x120, 0x130, 0x140]
    assert sorted(c for pairs in sig.values() for _, c in pairs) == sorted(CHANNEL_NAMES)


def test_a_dbc_without_a_channel_is_refused_naming_it(tmp_path):
    text = DEFAULT_DBC.read_text()
    lacking = tmp_path / "lacking.dbc"
    lacking.write_text("\n".join(line for line in text.splitlines() if "Vx_SM" not in line and "AVz" not in line))
    with pytest.raises(ValueError, match=r"--dbc lacking.dbc: no signal gives channel\(s\) AVz, Vx_SM"):
        channel_signals(load_dbc(lacking), where="--dbc lacking.dbc")
    renamed = tmp_path / "renamed.dbc"
    renamed.write_text(text.replace("AVz", "YawRate"))
    db = load_dbc(renamed)
    with pytest.raises(ValueError, match="AVz"):
        channel_signals(db)
    for name in ("YawRate", "Dynamics.YawRate"):  # a signal, or Message.Signal
        sig = channel_signals(db, {name: "AVz"})
        assert ("YawRate", "AVz") in sig[0x120]
    with pytest.raises(ValueError, match="include no 'Nope'"):
        channel_signals(load_dbc(), {"Nope": "AVz"})


def test_can_samples_decode_frames_and_count_what_does_not_decode():
    db = load_dbc()
    name = bus_name()
    dyn = db.get_message_by_name("Dynamics")
    vel = db.get_message_by_name("Velocity")
    frames = [
        (BASE, vel.frame_id, bytes(vel.encode({"Vx_SM": 50.0, "Vy_SM": -1.0}))),
        (BASE + 0.05, 0x7FF, b"\x00" * 8),                      # not in the database
        (BASE + 0.10, dyn.frame_id, b"\x01\x02"),               # 2 bytes of a 6-byte message
        (BASE + 0.15, dyn.frame_id, b"\x01"),                   # again: counted, not warned twice
        (BASE + 0.20, dyn.frame_id, bytes(dyn.encode({"AVz": 4.0, "Ax_SM": 0.25, "Ay_SM": -0.5}))),
    ]
    counters = CanCounters()
    with can.Bus(interface="virtual", channel=name) as rx:
        sender(name, frames).join(10)  # every frame waits in rx's queue
        with pytest.warns(UserWarning, match=r"CAN frame 0x120 \(Dynamics\) at t=0.1 s did not decode") as rec:
            got = list(can_samples(rx, db, idle_timeout_s=0.3, counters=counters))
    assert len([w for w in rec if "did not decode" in str(w.message)]) == 1
    assert [round(t, 9) for t, _ in got] == [0.0, 0.2]
    assert got[0][1] == {"Vx_SM": 50.0, "Vy_SM": -1.0}
    assert got[1][1] == pytest.approx({"AVz": 4.0, "Ax_SM": 0.25, "Ay_SM": -0.5})
    assert counters.total == 5 and counters.decoded == 2
    assert dict(counters.unknown) == {0x7FF: 1} and dict(counters.failed) == {0x120: 2}
    assert "0x7FF x1" in counters.summary() and "2 that did not decode (0x120 x2)" in counters.summary()


def test_can_samples_stop_after_max_frames_or_idle_time():
    db = load_dbc()
    vel = db.get_message_by_name("Velocity")
    payload = bytes(vel.encode({"Vx_SM": 30.0, "Vy_SM": 0.0}))
    name = bus_name()
    with can.Bus(interface="virtual", channel=name) as rx:
        sender(name, [(BASE + 0.1 * k, vel.frame_id, payload) for k in range(10)]).join(10)
        assert len(list(can_samples(rx, db, max_frames=4, idle_timeout_s=5.0))) == 4
        t0 = time.monotonic()
        assert len(list(can_samples(rx, db, idle_timeout_s=0.3))) == 6  # the rest, then 0.3 s of silence
        assert 0.3 <= time.monotonic() - t0 < 3.0


@pytest.fixture(scope="module")
def can_model(tmp_path_factory):
    from roadsurface.workflows.train import train

    root = tmp_path_factory.mktemp("can_model")
    runs = [run_on(s, f"{s}{k}", 4.0, seed=10 * k + j) for j, s in enumerate(("ice", "wet", "dry")) for k in range(3)]
    write_runs(runs, root / "runs")
    with pytest.MonkeyPatch.context() as mp:  # the record's machine description imports torch: not needed here
        mp.setattr("roadsurface.workflows.train.machine_info", dict, raising=False)
        train("nw", root / "runs", root / "nw", progress=False)
    return root / "nw"


def test_stream_from_a_virtual_can_bus(can_model, tmp_path):
    """The CLI reads the bus, decodes with the shipped DBC, and answers like the estimator on the decoded run;
    a garbage frame and a foreign id on the bus do not stop it."""
    from roadsurface.online import OnlineEstimator

    db = load_dbc()
    run = run_on("dry", "live", 3.0, seed=7, split="test")
    frames = frames_of(run, db)
    dyn = db.get_message_by_name("Dynamics").frame_id
    frames[40:40] = [(frames[40][0], dyn, b"\xff\xff"), (frames[40][0], 0x7FF, b"\x00")]
    name = bus_name()
    th = sender(name, frames)
    out = tmp_path / "live.csv"
    r = CliRunner().invoke(app, ["stream", "--model", str(can_model), "--can", name, "--interface", "virtual",
                                 "--max-frames", str(len(frames)), "--idle-timeout", "20", "--out", str(out)])
    th.join(10)
    assert r.exit_code == 0, r.output
    assert r.stderr.count("warning: CAN frame 0x120 (Dynamics)") == 1 and "did not decode" in r.stderr
    assert f"{len(frames)} CAN frame(s): {len(frames) - 2} decoded, 1 with an id not in the database" in r.stderr
    got = pd.read_csv(out, keep_default_na=False, na_values=["nan"])
    want = OnlineEstimator.load(can_model).run(quantised(run, db))
    assert len(got) == len(want) == run.n_samples
    np.testing.assert_allclose(got["time"], want["time"], atol=1e-9)
    assert got["state"].tolist() == want["state"].tolist()
    assert got["surface"].tolist() == want["surface"].tolist()
    assert (got["surface"].iloc[-10:] == "dry").all()


def test_stream_can_errors_are_one_line(can_model, tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["stream", "--model", str(can_model), "--can", "x", "--interface", "no-such-interface",
                            "--idle-timeout", "0.1"])
    assert r.exit_code == 2 and "cannot open the CAN bus" in r.stderr and "no-such-interface" in r.stderr
    r = runner.invoke(app, ["stream", "--model", str(can_model), "--input", "-", "--dbc", str(DEFAULT_DBC)],
                      input="time\n")
    assert r.exit_code == 2 and "--dbc and --max-frames apply to --can" in r.stderr
    r = runner.invoke(app, ["stream", "--model", str(can_model), "--can", "x", "--dbc", str(Path(tmp_path) / "no.dbc")])
    assert r.exit_code == 2 and "no.dbc" in r.stderr
