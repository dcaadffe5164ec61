"""Property-based tests: run files and folders from other tools, versions or hands.

Random run metadata (random JSON for the known keys, non-objects, truncated
text, random bytes, bit flips) and random manifests (bit flips, truncation,
wrong types, missing keys, entries outside the folder, duplicates) go through
``roadsurface inspect`` and ``roadsurface validate``. Whatever the input, the
commands must end with exit code 0, 1 or 2, print no traceback, raise no
unexpected exception (TypeError, AttributeError, ...: the CLI would say
"rerun with --debug"), and print each error on one line naming the input.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import typer
import typer.main
import typer.testing
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.channels import CHANNEL_NAMES
from roadsurface.data.manifest import MANIFEST_NAME
from roadsurface.data.run_folders import write_runs
from roadsurface.data.run_metadata import RunMetadata
from roadsurface.data.runs import METADATA_KEY, Run

MAX_EXAMPLES = 100
"""Examples per property: 3 properties, 300 examples in all, each through inspect and validate
(about 20 s on a shared 2-core machine)."""

FUZZ = settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
ENV = {"COLUMNS": "250", "NO_COLOR": "1"}
LINE_PREFIXES = ("error:", "warning:", "invalid:")


def _frame(n: int = 12) -> pd.DataFrame:
    t = np.arange(n) * 0.1
    df = pd.DataFrame({"time": t, **{c: np.full(n, 0.5) for c in CHANNEL_NAMES}})
    df["Vx_SM"] = 60.0 + t
    return df


FRAME = _frame()
TABLE = pa.Table.from_pandas(FRAME, preserve_index=False)
GOOD_META: dict[str, Any] = {
    "format_version": 1, "run_id": "r1", "sample_period_s": 0.1, "source": "other-tool", "maneuver": "straight",
    "target_speed_kmh": 60.0, "surface": "dry", "mu": None, "vehicle": "car", "split": "test", "seed": 3,
    "software_version": "0.0.1", "extra": {"k": 1},
}
KNOWN_KEYS = sorted(GOOD_META)

json_scalars = (
    st.none() | st.booleans() | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12)
    | st.sampled_from(["0.1", "ice", "wet", "DRY", "r1", "../x", "", "1", "nan", "trainval", "val"])
)
json_values = st.recursive(
    json_scalars,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)
# the known keys, each either left out, good, or a random JSON value
metadata_dicts = st.lists(st.sampled_from(KNOWN_KEYS), unique=True).flatmap(
    lambda keys: st.fixed_dictionaries(
        {k: st.one_of(st.just(GOOD_META[k]), json_values) for k in keys},
        optional={"unknown_key": json_values},
    )
)


def _flip(data: bytes, positions: list[int]) -> bytes:
    b = bytearray(data)
    for p in positions:
        if b:
            b[p % len(b)] ^= 1 << (p % 8)
    return bytes(b)


@st.composite
def metadata_payloads(draw: st.DrawFn) -> bytes:
    """Bytes stored under the ``roadsurface`` key of a run file."""
    kind = draw(st.sampled_from(["dict", "non-object", "truncated", "bytes", "bit flips"]))
    if kind == "dict":
        return json.dumps(draw(metadata_dicts)).encode()
    if kind == "non-object":
        return json.dumps(draw(json_values)).encode()
    good = json.dumps(GOOD_META).encode()
    if kind == "truncated":
        return good[: draw(st.integers(0, len(good) - 1))]
    if kind == "bytes":
        return draw(st.binary(max_size=60))
    return _flip(good, draw(st.lists(st.integers(0, 10**6), min_size=1, max_size=4)))


def _write_injected(path: Path, payload: bytes) -> None:
    table = TABLE.replace_schema_metadata({**(TABLE.schema.metadata or {}), METADATA_KEY: payload})
    pq.write_table(table, path)


_TEMPLATE: Path | None = None


def _template() -> Path:
    """A folder of two good runs with a manifest, written once per session."""
    global _TEMPLATE
    if _TEMPLATE is None:
        root = Path(tempfile.mkdtemp(prefix="roadsurface-fuzz-template-"))
        runs = [Run(RunMetadata(f"r{i}", surface=s, split="test", source="fuzz"), _frame(12 + i))
                for i, s in enumerate(["ice", "dry"])]
        write_runs(runs, root)
        _TEMPLATE = root
    return _TEMPLATE


def _set(obj: Any, key: Any, value: Any) -> None:
    if isinstance(obj, dict):
        obj[key] = value
    elif isinstance(obj, list) and obj:
        obj[key % len(obj)] = value


@st.composite
def manifest_payloads(draw: st.DrawFn) -> bytes:
    """Bytes of a damaged or hand-edited manifest.json of the template folder."""
    good_text = (_template() / MANIFEST_NAME).read_bytes()
    kind = draw(st.sampled_from(["bit flips", "truncated", "structure", "structure", "structure"]))
    if kind == "bit flips":
        return _flip(good_text, draw(st.lists(st.integers(0, 10**6), min_size=1, max_size=6)))
    if kind == "truncated":
        return good_text[: draw(st.integers(0, len(good_text) - 1))]
    doc = json.loads(good_text)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(
            ["entry value", "drop entry key", "entry", "runs", "top key", "drop top key", "file", "duplicate"]
        ))
        runs = doc.get("runs") if isinstance(doc, dict) else None
        entries = runs if isinstance(runs, list) and runs else None
        i = draw(st.integers(0, 5))
        if op == "entry value" and entries is not None and isinstance(entries[i % len(entries)], dict):
            key = draw(st.sampled_from(["file", "run_id", "n_samples", "duration_s", "sha256", "surface", "extra"]))
            _set(entries[i % len(entries)], key, draw(json_values))
        elif op == "drop entry key" and entries is not None and isinstance(entries[i % len(entries)], dict):
            entries[i % len(entries)].pop(draw(st.sampled_from(["file", "run_id", "sha256", "n_samples"])), None)
        elif op == "entry" and entries is not None:
            _set(entries, i, draw(json_values))
        elif op == "runs" and isinstance(doc, dict):
            doc["runs"] = draw(json_values)
        elif op == "top key" and isinstance(doc, dict):
            doc[draw(st.sampled_from(["format_version", "software_version", "other"]))] = draw(json_values)
        elif op == "drop top key" and isinstance(doc, dict):
            doc.pop(draw(st.sampled_from(["runs", "format_version"])), None)
        elif op == "file" and entries is not None and isinstance(entries[i % len(entries)], dict):
            entries[i % len(entries)]["file"] = draw(st.sampled_from(
                ["../r0.parquet", "/tmp/r0.parquet", "sub/r0.parquet", "r1.parquet", "r9.parquet", "r0", ".", ""]
            ))
        elif op == "duplicate" and entries is not None:
            entries.append(entries[i % len(entries)])
    return json.dumps(doc).encode()


def _check(res: Any, target: Path, command: str) -> None:
    """The invariants of every example."""
    out = res.stdout + res.stderr
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in out, out
    assert res.exit_code in (0, 1, 2), (res.exit_code, out)
    assert "rerun with --debug" not in res.stderr, res.stderr  # an unexpected exception type
    lines = res.stderr.splitlines()
    errors = [ln for ln in lines if ln.startswith("error:")]
    if res.exit_code != 0:
        assert errors, res.stderr
    # every stderr line is a whole message: error/warning/invalid, or a note that starts with a path
    for ln in lines:
        assert ln.startswith(LINE_PREFIXES) or ln.startswith(str(target)), (ln, res.stderr)
    for ln in errors:
        assert str(target) in ln, (ln, res.stderr)  # names the file or folder
    if command == "inspect":
        assert res.exit_code in (0, 2), (res.exit_code, out)
        assert len(errors) == (1 if res.exit_code else 0), res.stderr


_CLICK_COMMAND = typer.main.get_command(app)


def _run_both(target: Path) -> None:
    runner = CliRunner()
    # typer rebuilds the click command from the app on every invoke (about 0.1 s); build it once
    cached = (mock.patch.object(typer.testing, "_get_command", lambda _app: _CLICK_COMMAND)
              if hasattr(typer.testing, "_get_command") else contextlib.nullcontext())
    with cached:
        for command in ("inspect", "validate"):
            res = runner.invoke(app, [command, str(target)], env=ENV)
            _check(res, target, command)


@FUZZ
@given(payload=metadata_payloads())
def test_random_run_metadata_never_crashes_inspect_or_validate(payload: bytes) -> None:
    with tempfile.TemporaryDirectory(prefix="roadsurface-fuzz-") as tmp:
        path = Path(tmp) / "r1.parquet"
        _write_injected(path, payload)
        _run_both(path)


@FUZZ
@given(payload=metadata_payloads(), listed=st.booleans())
def test_random_run_metadata_in_a_folder(payload: bytes, listed: bool) -> None:
    """A folder of a good run and an injected one, listed in the manifest (with its checksum) or not."""
    with tempfile.TemporaryDirectory(prefix="roadsurface-fuzz-") as tmp:
        root = Path(tmp)
        shutil.copy(_template() / "r0.parquet", root / "r0.parquet")
        _write_injected(root / "r1.parquet", payload)
        if listed:
            doc = json.loads((_template() / MANIFEST_NAME).read_text())
            for e in doc["runs"]:
                e["sha256"] = hashlib.sha256((root / e["file"]).read_bytes()).hexdigest()
            (root / MANIFEST_NAME).write_text(json.dumps(doc))
        _run_both(root)


@FUZZ
@given(payload=manifest_payloads(), extra_file=st.booleans())
def test_random_manifests_never_crash_inspect_or_validate(payload: bytes, extra_file: bool) -> None:
    with tempfile.TemporaryDirectory(prefix="roadsurface-fuzz-") as tmp:
        root = Path(tmp)
        for name in ("r0.parquet", "r1.parquet"):
            shutil.copy(_template() / name, root / name)
        if extra_file:  # a run the manifest does not list
            shutil.copy(_template() / "r0.parquet", root / "r5.parquet")
        (root / MANIFEST_NAME).write_bytes(payload)
        _run_both(root)
