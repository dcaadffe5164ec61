"""Which input column gives which channel: the target names, ``--map`` / ``--map-file``, the header.

A column of a CSV file (or a signal of a log) gives the channel of its exact
name, ``time`` when it is called ``Time``, ``time`` or ``TIME``
(:data:`TIME_NAMES`; ``T`` only when none of those is present), an extra
column of :data:`EXTRA_COLUMNS`, or what the column map says
(:func:`parse_mapping` for ``--map NAME=CHANNEL``, :func:`load_mapping_file`
for ``--map-file``; ``NAME=-`` drops a column).
"""

from __future__ import annotations

import json
import tomllib
from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .channels import CHANNEL_BY_NAME, CHANNEL_NAMES
from .problems import Problem

TIME_NAMES = ("Time", "time", "TIME")
"""Header names read as the time column (CarSim writes ``Time``)."""
TIME_FALLBACK = "T"
"""Read as time only when no name of :data:`TIME_NAMES` is present."""
EXTRA_COLUMNS: tuple[str, ...] = ("mu", "surface", "throttle", "brake", "x", "y")
"""Optional columns kept in the run besides time and the 15 channels."""
LABEL_COLUMNS = frozenset({"mu", "surface"})
"""Extra columns resampled by sample-and-hold, never averaged."""
DROP = "-"
"""Column-map target that drops a column (``--map NAME=-``)."""


def parse_mapping(items: Iterable[str]) -> dict[str, str]:
    """Parse ``NAME=CHANNEL`` column-map items.

    ``NAME`` is a column of the input file; ``CHANNEL`` one of the 15
    channels, ``time``, an extra column (:data:`EXTRA_COLUMNS`) or ``-`` to
    drop the column.

    Examples
    --------
    >>> parse_mapping(["yaw_rate=AVz", "t=time"])
    {'yaw_rate': 'AVz', 't': 'time'}
    """
    allowed = {"time", *CHANNEL_NAMES, *EXTRA_COLUMNS, DROP}
    out: dict[str, str] = {}
    for item in items:
        name, sep, target = item.partition("=")
        name, target = name.strip(), target.strip()
        if not sep or not name or not target:
            raise ValueError(f"--map {item!r}: expected NAME=CHANNEL, e.g. yaw_rate=AVz")
        if target not in allowed:
            raise ValueError(
                f"--map {item!r}: {target!r} is not a channel; use one of time, "
                f"{', '.join(CHANNEL_NAMES)}, {', '.join(EXTRA_COLUMNS)} or - (drop)"
            )
        if name in out:
            raise ValueError(f"--map: column {name!r} is mapped twice")
        out[name] = target
    return out


def load_mapping_file(path: str | Path) -> dict[str, str]:
    """Read a column / signal map from a JSON or TOML file: ``{"signal name": "channel"}``.

    The targets are those of :func:`parse_mapping` (a channel, ``time``, an
    extra column or ``-``). Raises ``OSError`` when the file cannot be read and
    ``ValueError`` naming the file and the entry when it is not such a map.

    Examples
    --------
    >>> import tempfile, os
    >>> f = os.path.join(tempfile.mkdtemp(), "map.toml")
    >>> _ = open(f, "w").write('"yaw rate" = "AVz"\\nspeed = "Vx_SM"\\n')
    >>> load_mapping_file(f)
    {'yaw rate': 'AVz', 'speed': 'Vx_SM'}
    """
    p = Path(path)
    text = p.read_text(encoding="utf-8-sig")
    suffix = p.suffix.lower()
    doc: Any
    try:
        if suffix == ".json":
            doc = json.loads(text)
        elif suffix == ".toml":
            doc = tomllib.loads(text)
        else:
            raise ValueError(f"--map-file {p}: expected a .json or .toml file")
    except json.JSONDecodeError as exc:
        raise ValueError(f"--map-file {p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"--map-file {p}: not valid TOML ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"--map-file {p}: expected an object of \"signal name\": \"channel\" pairs")
    items = []
    for name, target in doc.items():
        if not isinstance(target, str):
            raise ValueError(f"--map-file {p}: entry {name!r} maps to {target!r}; expected a channel name "
                             "(a string)")
        items.append(f"{name}={target}")
    try:
        return parse_mapping(items)
    except ValueError as exc:
        raise ValueError(f"--map-file {p}: {str(exc).removeprefix('--map ')}") from None


def merge_mappings(file_map: Mapping[str, str], cli_map: Mapping[str, str]) -> dict[str, str]:
    """A ``--map-file`` map with the ``--map`` items on top (``--map`` wins for a name in both)."""
    return {**file_map, **cli_map}


def resolve_columns(
    header: list[str], mapping: Mapping[str, str], file: str
) -> tuple[dict[str, list[int]], list[str], list[Problem]]:
    """Target name -> header indices, ignored names, problems (mapping, missing, duplicate)."""
    problems: list[Problem] = []
    for name in mapping:
        if name not in header:
            problems.append(Problem(file, "mapping", f"--map {name}={mapping[name]}: the file has no column {name!r}",
                                    name, 1, None))
    targets: dict[str, list[int]] = defaultdict(list)
    ignored: list[str] = []
    has_time = any(h in TIME_NAMES and h not in mapping for h in header) or "time" in mapping.values()
    for j, h in enumerate(header):
        if h in mapping:
            tgt = mapping[h]
        elif h in CHANNEL_BY_NAME or h in EXTRA_COLUMNS:
            tgt = h
        elif h in TIME_NAMES or (h == TIME_FALLBACK and not has_time):
            tgt = "time"
        else:
            tgt = DROP
        if tgt == DROP:
            if h and h not in mapping:
                ignored.append(h)
        else:
            targets[tgt].append(j)

    def label(j: int) -> str:
        h = header[j]
        return f"{h} (-> {mapping[h]})" if h in mapping else h

    for tgt, cols in targets.items():
        if len(cols) > 1:
            listed = " and ".join(f"{header[j]!r} (column {j + 1})" for j in cols)
            problems.append(Problem(file, "duplicate_channel", f"columns {listed} both give {tgt}",
                                    ", ".join(dict.fromkeys(label(j) for j in cols)), 1, None))
    unused_lower = {h.lower(): h for h in ignored}
    for name in ("time", *CHANNEL_NAMES):
        if name not in targets:
            hint = ""
            if name == "time":
                hint = f"; name it {' / '.join(TIME_NAMES)} or map it (--map NAME=time)"
            elif name.lower() in unused_lower:
                near = unused_lower[name.lower()]
                hint = f"; did you mean {near!r}? (--map {near}={name})"
            else:
                hint = f"; rename a column with --map NAME={name}"
            problems.append(Problem(file, "missing_channel", f"required channel {name} is missing{hint}",
                                    name, 1, None))
    return dict(targets), ignored, problems
