"""Property-based tests: malformed CSV files through ``roadsurface import`` and ``validate``.

Every example starts from a valid 10 Hz CSV with the 15 channels, applies a
few random mutations (truncation, bit flips, deleted / duplicated / swapped
cells, rows and columns, random text, huge / NaN / inf numbers, another
delimiter, units rows, other encodings, empty files) and runs both commands
through typer's CliRunner. For every example:

* no traceback and no unexpected exception (``ROADSURFACE_DEBUG=1`` would
  print one), exit code 0, 1 or 2;
* every stderr line is a whole message (``error:``, ``warning:``,
  ``invalid:`` or a note naming the file), even at 40 columns;
* a failed import leaves ``--out`` absent or unchanged.

Reproducible: ``derandomize=True``. :data:`EXAMPLES_PER_RUN` examples in all.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer.main
import typer.testing
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from roadsurface.cli import app
from roadsurface.data.channels import CHANNEL_NAMES, CHANNELS

IMPORT_EXAMPLES = 180
VALIDATE_EXAMPLES = 140
EXAMPLES_PER_RUN = IMPORT_EXAMPLES + VALIDATE_EXAMPLES
"""Hypothesis examples per test run (reported; at least 300)."""

ENV = {"COLUMNS": "40", "NO_COLOR": "1", "ROADSURFACE_DEBUG": "1"}
SETTINGS = {"deadline": None, "derandomize": True, "database": None, "print_blob": True,
            "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.function_scoped_fixture]}
LINE_STARTS = ("error: ", "warning: ", "invalid: ")


def valid_csv(n: int = 40, units_row: bool = False) -> str:
    """A valid 10 Hz export: ``Time`` in s and the 15 channels in their units."""
    t = np.arange(n) / 10.0
    df = pd.DataFrame({"Time": t, **{c: np.full(n, 0.25 + 0.01 * i) for i, c in enumerate(CHANNEL_NAMES)}})
    df["Vx_SM"] = 60.0 + 5.0 * t
    df["AVz"] = 4.0 * np.sin(np.pi * t)
    df["surface"] = "wet"
    text = df.to_csv(index=False, float_format="%.10g")
    if units_row:
        lines = text.splitlines()
        text = "\n".join([lines[0], ",".join(["s", *[c.unit for c in CHANNELS], ""]), *lines[1:]]) + "\n"
    return text


WEIRD_NUMBERS = ["1e308", "-1e308", "1e400", "-1e400", "nan", "NaN", "inf", "-inf", "Infinity", "1e-320",
                 "9" * 400, "-" + "9" * 40, "0x1F", "1_000", "1,5", "", " ", "NA", "null", "+", "-", ".", "1e",
                 "[/]", "[bold]x", '"', '""', "'", "\t", "3.4", "-3.01", "450", "1.7e9"]
TEXT = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)
CELL = st.one_of(st.sampled_from(WEIRD_NUMBERS), TEXT, st.floats(allow_nan=True, allow_infinity=True).map(repr))
ROW = st.integers(0, 60)
COL = st.integers(0, 20)

MUTATION = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("bitflip"), st.floats(0.0, 1.0), st.integers(0, 7)),
    st.tuples(st.just("cell"), ROW, COL, CELL),
    st.tuples(st.sampled_from(["del_cell", "dup_cell"]), ROW, COL),
    st.tuples(st.just("swap_cells"), ROW, COL, ROW, COL),
    st.tuples(st.sampled_from(["del_row", "dup_row"]), ROW),
    st.tuples(st.just("swap_rows"), ROW, ROW),
    st.tuples(st.sampled_from(["del_col", "dup_col"]), COL),
    st.tuples(st.just("swap_cols"), COL, COL),
    st.tuples(st.just("insert_text"), st.floats(0.0, 1.0), TEXT),
    st.tuples(st.just("delimiter"), st.sampled_from([";", "\t", "|", " "]), st.booleans()),
    st.tuples(st.just("line_ends"), st.sampled_from(["\r\n", "\r", "\n\n"])),
)
ENCODING = st.sampled_from(["utf-8", "utf-8", "utf-8", "utf-8-sig", "latin-1", "utf-16", "cp1252", "utf-32"])


def mutate(text: str, mutation: tuple) -> str:  # type: ignore[type-arg]
    """``text`` with one mutation applied (positions wrap around the table's size)."""
    kind = mutation[0]
    if kind == "truncate":
        return text[: int(mutation[1] * len(text))]
    if kind == "bitflip":
        raw = bytearray(text.encode("utf-8"))
        if raw:
            raw[int(mutation[1] * (len(raw) - 1))] ^= 1 << mutation[2]
        return raw.decode("utf-8", errors="replace")
    if kind == "insert_text":
        i = int(mutation[1] * len(text))
        return text[:i] + mutation[2] + text[i:]
    if kind == "delimiter":
        out = text.replace(",", mutation[1])
        return out.replace(".", ",") if mutation[2] else out
    if kind == "line_ends":
        return text.replace("\n", mutation[1])
    lines = text.split("\n")
    rows = [line.split(",") for line in lines]
    if not rows:
        return text
    r = mutation[1] % len(rows) if kind not in ("del_col", "dup_col", "swap_cols") else 0
    if kind in ("cell", "del_cell", "dup_cell", "swap_cells"):
        cells = rows[r]
        c = mutation[2] % max(1, len(cells))
        if kind == "cell" and cells:
            cells[c] = mutation[3]
        elif kind == "del_cell" and cells:
            del cells[c]
        elif kind == "dup_cell" and cells:
            cells.insert(c, cells[c])
        elif kind == "swap_cells":
            r2 = mutation[3] % len(rows)
            c2 = mutation[4] % max(1, len(rows[r2]))
            if cells and rows[r2]:
                cells[c], rows[r2][c2] = rows[r2][c2], cells[c]
    elif kind == "del_row":
        del rows[r]
    elif kind == "dup_row":
        rows.insert(r, list(rows[r]))
    elif kind == "swap_rows":
        r2 = mutation[2] % len(rows)
        rows[r], rows[r2] = rows[r2], rows[r]
    else:
        for cells in rows:
            if not cells:
                continue
            c = mutation[1] % len(cells)
            if kind == "del_col":
                del cells[c]
            elif kind == "dup_col":
                cells.insert(c, cells[c])
            else:
                c2 = mutation[2] % len(cells)
                cells[c], cells[c2] = cells[c2], cells[c]
    return "\n".join(",".join(cells) for cells in rows)


@st.composite
def bad_csv(draw: st.DrawFn) -> bytes:
    """The bytes of a malformed (or sometimes still valid) CSV file."""
    if draw(st.integers(0, 30)) == 0:
        return draw(st.sampled_from([b"", b"\n", b"   \n\n", b"\xef\xbb\xbf", b"\x00\x00", b"Time\n"]))
    text = valid_csv(draw(st.integers(1, 45)), units_row=draw(st.booleans()))
    for m in draw(st.lists(MUTATION, min_size=1, max_size=4)):
        text = mutate(text, m)
    encoding = draw(ENCODING)
    if encoding != "utf-8" and draw(st.booleans()):
        text = text.replace("Time", "Zeit_ä", 1).replace("Vx_SM", "Vx_SM", 1) + "# ü\n"
    return text.encode(encoding, errors="replace")


def snapshot(folder: Path) -> dict[str, tuple[int, int]] | None:
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")}


def check_output(result, csv_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in out, out
    assert "rerun with --debug" not in out, out
    assert result.exit_code in (0, 1, 2), (result.exit_code, out)
    note = f"{csv_path}: "
    for line in result.stderr.splitlines():
        assert line.startswith(LINE_STARTS) or line.startswith(note), f"not a whole message: {line!r}\n{out}"
    for line in result.stderr.splitlines():
        if line.startswith("error: "):
            assert len(line) > len("error: ") + 5, line


@pytest.fixture(scope="module", autouse=True)
def _build_cli_once() -> object:
    """Build the click command once: typer's CliRunner rebuilds it on every call (20 ms each)."""
    cli = typer.main.get_command(app)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(typer.testing, "_get_command", lambda _app: cli)
        yield


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder holding one run, that failed imports must leave unchanged."""
    root = tmp_path_factory.mktemp("fuzz")
    good = root / "seed.csv"
    good.write_text(valid_csv())
    res = CliRunner().invoke(app, ["import", str(good), "--out", str(root / "runs")], env=ENV)
    assert res.exit_code == 0, res.output
    return root


@settings(max_examples=IMPORT_EXAMPLES, **SETTINGS)  # type: ignore[arg-type]
@given(data=bad_csv(), lenient=st.booleans(), existing=st.booleans(), surface=st.sampled_from([None, "dry", "wet"]))
def test_import_never_crashes_and_writes_nothing_on_failure(base: Path, data: bytes, lenient: bool, existing: bool,
                                                            surface: str | None) -> None:
    f = base / "fuzz.csv"
    f.write_bytes(data)
    out = base / "runs_copy"
    if out.exists():
        shutil.rmtree(out)
    if existing:
        shutil.copytree(base / "runs", out)
    before = snapshot(out)
    args = ["import", str(f), "--out", str(out), "--force"]
    args += ["--lenient"] if lenient else []
    args += ["--surface", surface] if surface else []
    result = CliRunner().invoke(app, args, env=ENV)
    check_output(result, f)
    if result.exit_code != 0:
        assert snapshot(out) == before, result.output  # absent, or exactly as it was
    else:
        assert (out / "fuzz.parquet").exists()


@settings(max_examples=VALIDATE_EXAMPLES, **SETTINGS)  # type: ignore[arg-type]
@given(data=bad_csv(), lenient=st.booleans())
def test_validate_never_crashes(base: Path, data: bytes, lenient: bool) -> None:
    f = base / "fuzz_v.csv"
    f.write_bytes(data)
    result = CliRunner().invoke(app, ["validate", str(f), *(["--lenient"] if lenient else [])], env=ENV)
    check_output(result, f)
    assert result.exit_code in (0, 1)  # the file exists: valid or invalid, never a usage error


def test_examples_per_run_is_reported() -> None:
    assert EXAMPLES_PER_RUN >= 300
