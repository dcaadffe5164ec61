"""Import test-drive logs: ASAM MDF4 files and CAN logs decoded with a DBC.

Besides CSV (:mod:`roadsurface.data.importer`), ``roadsurface import`` reads

* **MDF** (``.mf4``, ``.mdf``; MDF 4, and MDF 3 as asammdf reads it) with
  ``asammdf``: every channel that is not a group's time channel is a signal,
  on its own group's time base (s) and at its own rate;
* **CAN logs** (``.blf``, ``.asc``, ``.trc``, and candump ``.log``) with
  python-can's :class:`can.LogReader`, decoded with ``cantools`` from a CAN
  database (``--dbc``; default :data:`DEFAULT_DBC`, the shipped
  ``roadsurface.dbc`` whose signal names are the channel names, in the
  channel units). Every signal of a message is a time series at that
  message's own period, timed from the log's first frame (the log's start
  timestamp is kept in the run's metadata). Error and remote frames are
  skipped; frames whose id is not in the database, or that do not decode
  (wrong length ...), are counted and reported in one warning. A required
  channel whose message has no decodable frame in the log is an error.

Signals are matched to channels (and to the extra columns ``mu``,
``surface`` ...) by, in this order, the column map (``--map NAME=CHANNEL``,
``--map-file``; ``NAME=-`` drops a signal), the exact channel name, the
channel name in any case (one signal; two are a ``duplicate_channel``; not
for the extras, so that a logger's ``Brake`` pressure is no ``brake``). A
required channel that nothing gives is a ``missing_channel`` error listing
the signals the file (or the DBC) has. In a DBC a signal name used by several
messages is written ``Message.Signal``.

Then :func:`~roadsurface.data.importer.import_signals` does what the CSV path
does: unit check (a unit :func:`~roadsurface.data.units.unit_factor`
converts, such as ``m/s`` for ``km/h``, is converted; another is refused),
every check of :mod:`roadsurface.data.column_checks` on each signal's raw samples
(``row`` = the signal's sample number), ``--lenient`` repair, and resampling
onto the run grid over the time all signals share, each signal by its own
rate (box average when at least 2x faster than the run, else interpolation).

The libraries are imported when a file of their kind is read, so the CLI
starts without them.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .._warn import warn
from . import importer
from .channels import CHANNEL_NAMES
from .column_map import DROP, EXTRA_COLUMNS
from .ground_truth import RunInfo
from .importer import ImportResult, LogSignal, import_csv, import_signals
from .problems import Problem, ValidationReport
from .runs import Run
from .samples import ImportOptions
from .surfaces import Surface

CSV_SUFFIXES = (".csv", ".txt", ".tsv", ".dat")
MDF_SUFFIXES = (".mf4", ".mdf")
CAN_SUFFIXES = (".blf", ".asc", ".trc", ".log")
SUFFIXES = (*CSV_SUFFIXES, *MDF_SUFFIXES, *CAN_SUFFIXES)
"""File suffixes ``roadsurface import`` reads (case-insensitive; the first four are CSV text)."""

DEFAULT_DBC = Path(__file__).parent / "reference" / "roadsurface.dbc"
"""The shipped CAN database: the 15 channels in five messages, signal names = channel names."""

MAX_LISTED = 20
"""At most this many signal names are listed in a ``missing_channel`` message."""


class LogFormatError(ValueError):
    """A CAN database (``--dbc``) that cannot be used; names the file."""


def _listing(names: Sequence[str], limit: int = MAX_LISTED) -> str:
    shown = ", ".join(repr(n) for n in names[:limit])
    if len(names) > limit:
        shown += f", ... ({len(names)} in all)"
    return shown or "none"


def match_signals(
    names: Sequence[str],
    mapping: Mapping[str, str],
    file: str,
    available: str,
    aliases: Mapping[str, str] | None = None,
) -> tuple[dict[str, str], list[Problem], list[str]]:
    """Match a file's signal names to channels and extra columns.

    Parameters
    ----------
    names : sequence of str
        The signals there are, in file order (each once).
    mapping : mapping
        ``--map`` / ``--map-file``: signal name -> channel, extra, or ``-``.
    file : str
        For the problems.
    available : str
        What ``names`` are, for the messages (``"the file's signals"``).
    aliases : mapping, optional
        More names a map may use -> the name in ``names`` they stand for
        (a DBC's ``Message.Signal``).

    Returns
    -------
    dict, list of Problem, list of str
        Target -> signal name, the problems (``mapping``,
        ``duplicate_channel``, ``missing_channel``) and notes (case-insensitive
        matches).
    """
    known = set(names)
    alias = dict(aliases or {})
    problems: list[Problem] = []
    notes: list[str] = []
    sources: dict[str, list[str]] = defaultdict(list)
    mapped: set[str] = set()
    lower_all = {n.lower(): n for n in names}
    for name, target in mapping.items():
        real = name if name in known else alias.get(name)
        if real is None:
            near = lower_all.get(name.lower())
            hint = f"; did you mean {near!r}?" if near else ""
            problems.append(Problem(file, "mapping", f"--map {name}={target}: {available} include no {name!r}"
                                    f"{hint}", name))
            continue
        mapped.add(real)
        if target == "time":
            problems.append(Problem(file, "mapping", f"--map {name}=time: a log's time is each signal's own time "
                                    "base (the MDF time channel, the frames' timestamps); map signals to channels",
                                    name))
        elif target != DROP:
            sources[target].append(real)
    free = [n for n in names if n not in mapped]
    exact = set(free)
    by_lower: dict[str, list[str]] = defaultdict(list)
    for n in free:
        by_lower[n.lower()].append(n)
    duplicated: set[str] = set()
    for target in (*CHANNEL_NAMES, *EXTRA_COLUMNS):
        if target in exact:
            sources[target].append(target)
        elif not sources.get(target) and target in CHANNEL_NAMES:  # an extra only by its exact name
            cands = by_lower.get(target.lower(), [])
            if len(cands) == 1:
                sources[target].append(cands[0])
                notes.append(f"signal {cands[0]!r} taken as {target} (names match but for case)")
            elif len(cands) > 1:
                duplicated.add(target)
                problems.append(Problem(file, "duplicate_channel", f"signals {' and '.join(map(repr, cands))} "
                                        f"both match {target} but for case; pick one with --map NAME={target} "
                                        "(and drop the other with --map NAME=-)", ", ".join(cands)))
    out: dict[str, str] = {}
    for target, srcs in sources.items():
        if len(srcs) > 1:
            duplicated.add(target)
            problems.append(Problem(file, "duplicate_channel", f"signals {' and '.join(map(repr, srcs))} both "
                                    f"give {target}; drop one with --map NAME=-", ", ".join(srcs)))
        elif srcs:
            out[target] = srcs[0]
    unused = [n for n in names if n not in mapped and n not in out.values()]
    for c in CHANNEL_NAMES:
        if c in out or c in duplicated:
            continue
        problems.append(Problem(file, "missing_channel", f"required channel {c} is missing; {available} not "
                                f"given to a channel: {_listing(unused)}; map one with --map NAME={c} or --map-file",
                                c))
    return out, problems, notes


def _surface_codes(samples: np.ndarray) -> np.ndarray:
    """Text surface labels (``b"ice"``, ``"dry"`` ...) as 0 / 1 / 2; NaN where not a label."""
    out = np.full(len(samples), np.nan)
    for i, x in enumerate(samples):
        word = x.decode("utf-8", "replace") if isinstance(x, bytes) else str(x)
        try:
            out[i] = float(int(Surface.parse(word.strip("\x00 "))))
        except ValueError:
            pass
    return out


def _unreadable(report: ValidationReport, message: str) -> tuple[None, ValidationReport]:
    report.extend([Problem(report.file, "unreadable", message)])
    return None, report


def _check_file(p: Path, report: ValidationReport) -> bool:
    if not p.exists():
        _unreadable(report, "no such file")
        return False
    if p.is_dir():
        _unreadable(report, "is a folder, not a file")
        return False
    return True


# ----------------------------------------------------------------------------- MDF


def read_mdf(path: str | Path, options: ImportOptions | None = None) -> tuple[
        list[LogSignal] | None, ValidationReport, dict[str, Any]]:
    """Read the signals of an MDF file that give channels (and extras).

    Returns
    -------
    list of LogSignal or None, ValidationReport, dict
        The matched signals (``None`` when the file cannot be read), what was
        found, and metadata for the run (format, MDF version, start time).
    """
    opts = options or ImportOptions()
    p = Path(path)
    file = str(path)
    report = ValidationReport(file, lenient=opts.lenient)
    if not _check_file(p, report):
        return None, report, {}
    from asammdf import MDF

    try:
        mdf = MDF(p)
    except Exception as exc:  # asammdf raises MdfException and a variety of struct/IO errors
        _unreadable(report, f"cannot read the file as MDF ({' '.join(str(exc).split()) or type(exc).__name__})")
        return None, report, {}
    with mdf:
        masters: dict[int, int] = dict(mdf.masters_db)
        groups: list[Any] = list(mdf.groups)
        where: dict[str, list[tuple[int, int]]] = defaultdict(list)
        for gi, group in enumerate(groups):
            for ci, ch in enumerate(group.channels):
                if masters.get(gi) == ci:
                    continue
                where[ch.name].append((gi, ci))
        names = list(where)
        targets, problems, notes = match_signals(names, opts.mapping, file, "the file's signals")
        report.extend(problems)
        report.notes.extend(notes)
        signals: list[LogSignal] = []
        for target, name in targets.items():
            places = where[name]
            if len(places) > 1:
                in_groups = " and ".join(str(g) for g, _ in places)
                report.extend([Problem(file, "duplicate_channel", f"signal {name!r} is in groups {in_groups}; a "
                                       "channel needs one (export one group, or rename one)", name)])
                continue
            gi, ci = places[0]
            label = name if name == target else f"{name} (-> {target})"
            if gi not in masters:
                report.extend([Problem(file, "unreadable", f"signal {name!r} (group {gi}) has no time channel in "
                                       "its group", label)])
                continue
            sync = getattr(groups[gi].channels[masters[gi]], "sync_type", 1)
            if sync not in (0, 1):  # 2 angle, 3 distance, 4 index
                report.extend([Problem(file, "unreadable", f"signal {name!r} (group {gi}) is sampled over angle, "
                                       "distance or index, not time", label)])
                continue
            try:
                sig = mdf.get(name, group=gi, index=ci)
            except Exception as exc:  # a channel asammdf cannot decode
                report.extend([Problem(file, "unreadable", f"cannot read signal {name!r} (group {gi}): "
                                       f"{' '.join(str(exc).split())}", label)])
                continue
            samples = np.asarray(sig.samples)
            if target == "surface" and samples.ndim == 1 and samples.dtype.kind in "SUO":
                samples = _surface_codes(samples)  # ice / wet / dry as text; unknown words are NaN
            if samples.ndim != 1 or samples.dtype.kind not in "biuf":
                report.extend([Problem(file, "non_numeric", f"signal {name!r} (group {gi}) holds "
                                       f"{samples.dtype} samples, not numbers", label)])
                continue
            values = samples.astype(np.float64)
            invalid = getattr(sig, "invalidation_bits", None)
            if invalid is not None:
                values[np.asarray(invalid, dtype=bool)] = np.nan  # invalid samples are missing values
            signals.append(LogSignal(name, target, np.asarray(sig.timestamps, dtype=np.float64), values,
                                     str(sig.unit or ""), f"group {gi}"))
        start = getattr(mdf.header, "start_time", None)
        extra = {"input_format": "mdf", "mdf_version": str(mdf.version),
                 **({"mdf_start_time": start.isoformat()} if start is not None else {})}
    return signals, report, extra


def import_mdf(path: str | Path, options: ImportOptions | None = None,
               info: RunInfo | None = None) -> tuple[Run | None, ValidationReport]:
    """Read, check, (when lenient) repair and resample one MDF file into a run (see the module docstring)."""
    signals, report, extra = read_mdf(path, options)
    if signals is None:
        return None, report
    return import_signals(path, signals, options, info, report, extra)


# ----------------------------------------------------------------------------- CAN


@lru_cache(maxsize=8)
def _load_db(path: str, mtime_ns: int, size: int) -> Any:
    import cantools

    try:
        db = cantools.database.load_file(path, strict=False)  # real DBCs often have overlapping signals
    except Exception as exc:  # cantools raises parse errors of several kinds
        raise LogFormatError(f"--dbc {path}: cannot read the CAN database ({' '.join(str(exc).split())})") from None
    if not isinstance(db, cantools.database.can.Database):
        raise LogFormatError(f"--dbc {path}: not a CAN database")
    if not db.messages:
        raise LogFormatError(f"--dbc {path}: the database has no messages")
    return db


def load_dbc(path: str | Path | None = None) -> Any:
    """The cantools database of ``path`` (default :data:`DEFAULT_DBC`); cached while the file is unchanged.

    Raises ``FileNotFoundError`` when the file does not exist and
    :class:`LogFormatError` (a ``ValueError``) naming it when it is not a
    usable CAN database (``.dbc``, or any format cantools reads: ``.kcd``,
    ``.sym``, ``.arxml``).
    """
    p = Path(path) if path is not None else DEFAULT_DBC
    st = p.stat()  # FileNotFoundError names the file
    if p.is_dir():
        raise LogFormatError(f"--dbc {p}: is a folder, not a CAN database")
    return _load_db(str(p), st.st_mtime_ns, st.st_size)


@dataclass
class FrameCounts:
    """What a CAN log held, for the warning about frames that did not decode."""

    total: int = 0
    skipped: int = 0
    """Error and remote frames."""
    unknown: Counter[int] = field(default_factory=Counter)
    """Frame id -> frames whose id (or id format) is not in the database."""
    failed: Counter[int] = field(default_factory=Counter)
    """Frame id -> frames that did not decode."""
    reasons: dict[int, str] = field(default_factory=dict)
    """Frame id -> why its first frame did not decode."""

    @property
    def n_unknown(self) -> int:
        return sum(self.unknown.values())

    @property
    def n_failed(self) -> int:
        return sum(self.failed.values())


def dbc_signals(db: Any) -> tuple[list[str], dict[str, str], dict[str, tuple[Any, Any]]]:
    """The signals of a CAN database by the names a column map uses.

    A signal is named by its plain name where only one message has it, else
    ``Message.Signal``; ``Message.Signal`` is always accepted as an alias.

    Returns
    -------
    names : list of str
        One name per signal, in the database's order.
    aliases : dict
        ``Message.Signal`` -> name, for the signals named plainly.
    lookup : dict
        Name -> ``(message, signal)``.
    """
    owners: dict[str, list[Any]] = defaultdict(list)
    for msg in db.messages:
        for sig in msg.signals:
            owners[sig.name].append(msg)
    names: list[str] = []
    aliases: dict[str, str] = {}
    lookup: dict[str, tuple[Any, Any]] = {}
    for msg in db.messages:
        for sig in msg.signals:
            qualified = f"{msg.name}.{sig.name}"
            key = sig.name if len(owners[sig.name]) == 1 else qualified
            if key in lookup:  # two messages of one name: the first counts
                continue
            names.append(key)
            lookup[key] = (msg, sig)
            if key != qualified:
                aliases[qualified] = key
    return names, aliases, lookup


def frame_ids(counts: Counter[int], limit: int = 5) -> str:
    """The most frequent frame ids of ``counts`` as text, e.g. ``"0x100 x3, 0x7FF x1"``."""
    parts = [f"0x{i:X} x{n}" for i, n in counts.most_common(limit)]
    if len(counts) > limit:
        parts.append(f"... {len(counts)} ids in all")
    return ", ".join(parts)


def read_can_log(path: str | Path, options: ImportOptions | None = None) -> tuple[
        list[LogSignal] | None, ValidationReport, dict[str, Any]]:
    """Read a CAN log, decode it with the DBC of ``options.dbc`` and return the signals that give channels.

    Raises ``FileNotFoundError`` / :class:`LogFormatError` for a DBC that
    cannot be used (one error for every file); problems with the log itself
    go into the report. Frames that do not decode are reported in one
    warning (:mod:`roadsurface._warn`).
    """
    opts = options or ImportOptions()
    p = Path(path)
    file = str(path)
    report = ValidationReport(file, lenient=opts.lenient)
    db = load_dbc(opts.dbc)
    dbc_path = Path(opts.dbc) if opts.dbc is not None else DEFAULT_DBC
    if not _check_file(p, report):
        return None, report, {}
    names, aliases, lookup = dbc_signals(db)
    targets, problems, notes = match_signals(names, opts.mapping, file, f"the signals of {dbc_path.name}",
                                             aliases)
    report.extend(problems)
    report.notes.extend(notes)

    import can

    times: dict[int, list[float]] = defaultdict(list)
    payloads: dict[int, list[bytes]] = defaultdict(list)
    extended: dict[int, list[bool]] = defaultdict(list)
    counts = FrameCounts()
    first: float | None = None
    try:
        with can.LogReader(p) as reader:
            for frame in reader:
                counts.total += 1
                if first is None:
                    first = float(frame.timestamp)
                if frame.is_error_frame or frame.is_remote_frame:
                    counts.skipped += 1
                    continue
                times[frame.arbitration_id].append(float(frame.timestamp))
                payloads[frame.arbitration_id].append(bytes(frame.data))
                extended[frame.arbitration_id].append(bool(frame.is_extended_id))
    except Exception as exc:  # the readers raise parse errors of many kinds on a damaged file
        kind = p.suffix.lower().lstrip(".").upper()
        return (*_unreadable(report, f"cannot read the file as a {kind} CAN log "
                             f"({' '.join(str(exc).split()) or type(exc).__name__})"), {})
    if counts.total == 0 or first is None:
        return (*_unreadable(report, "the log holds no CAN frames"), {})

    by_id = {msg.frame_id: msg for msg in db.messages}
    needed: dict[int, list[str]] = defaultdict(list)  # frame id -> targets it gives
    for target, key in targets.items():
        needed[lookup[key][0].frame_id].append(target)
    decoded: dict[str, tuple[list[float], list[float]]] = {t: ([], []) for t in targets}
    for fid, ts in times.items():
        msg = by_id.get(fid)
        ext = extended[fid]
        if msg is None:
            counts.unknown[fid] += len(ts)
            continue
        wanted = [(t, lookup[targets[t]][1].name) for t in needed.get(fid, [])]
        for stamp, data, is_ext in zip(ts, payloads[fid], ext, strict=True):
            if is_ext != msg.is_extended_frame:
                counts.unknown[fid] += 1
                continue
            try:
                values = msg.decode(data, decode_choices=False, scaling=True)
            except Exception as exc:  # cantools: DecodeError, bitstruct errors on short data ...
                counts.failed[fid] += 1
                counts.reasons.setdefault(fid, " ".join(str(exc).split()) or type(exc).__name__)
                continue
            for target, sig_name in wanted:
                v = values.get(sig_name)  # absent in a multiplexed frame of another mux value
                if v is not None:
                    decoded[target][0].append(stamp - first)
                    decoded[target][1].append(float(v))
    n_bad = counts.n_unknown + counts.n_failed
    if n_bad:
        parts = []
        if counts.n_unknown:
            parts.append(f"{counts.n_unknown} with an id not in {dbc_path.name} ({frame_ids(counts.unknown)})")
        if counts.n_failed:
            fid0 = counts.failed.most_common(1)[0][0]
            parts.append(f"{counts.n_failed} that did not decode ({frame_ids(counts.failed)}; "
                         f"0x{fid0:X} {by_id[fid0].name}: {counts.reasons[fid0]})")
        warn(f"{file}: {n_bad} of {counts.total} CAN frame(s) were not decoded with {dbc_path.name}: "
             + "; ".join(parts))
    signals: list[LogSignal] = []
    for target, key in targets.items():
        msg, sig = lookup[key]
        ts, vs = decoded[target]
        label = key if key == target else f"{key} (-> {target})"
        at = f"message {msg.name} (0x{msg.frame_id:X})"
        if not ts:
            why = ""
            if counts.failed[msg.frame_id]:
                why = (f"; its {counts.failed[msg.frame_id]} frame(s) did not decode: "
                       f"{counts.reasons[msg.frame_id]}")
            elif counts.unknown[msg.frame_id]:
                why = f"; its {counts.unknown[msg.frame_id]} frame(s) have the wrong id format (standard/extended)"
            report.extend([Problem(file, "missing_channel", f"no decodable frame of {at} in the log for {target} "
                                   f"(signal {key!r}){why}", label)])
            continue
        signals.append(LogSignal(key, target, np.asarray(ts), np.asarray(vs), str(sig.unit or ""), at))
    extra = {
        "input_format": p.suffix.lower().lstrip("."),
        "dbc": dbc_path.name,
        "log_start_timestamp": first,
        "can_frames": counts.total,
        "undecoded_frames": n_bad,
        "skipped_frames": counts.skipped,
    }
    return signals, report, extra


def import_can_log(path: str | Path, options: ImportOptions | None = None,
                   info: RunInfo | None = None) -> tuple[Run | None, ValidationReport]:
    """Read, decode, check, (when lenient) repair and resample one CAN log into a run."""
    signals, report, extra = read_can_log(path, options)
    if signals is None:
        return None, report
    return import_signals(path, signals, options, info, report, extra)


# ----------------------------------------------------------------------------- dispatch


def import_file(path: str | Path, options: ImportOptions | None = None,
                info: RunInfo | None = None) -> tuple[Run | None, ValidationReport]:
    """Import one file with the reader of its suffix (:data:`SUFFIXES`).

    ``.csv``: :func:`~roadsurface.data.importer.import_csv`; ``.mf4`` /
    ``.mdf``: :func:`import_mdf`; ``.blf`` / ``.asc`` / ``.trc`` / ``.log``:
    :func:`import_can_log`. Another suffix is an ``unreadable`` problem.
    """
    suffix = Path(path).suffix.lower()
    if suffix in CSV_SUFFIXES:
        return import_csv(path, options, info)
    if suffix in MDF_SUFFIXES:
        return import_mdf(path, options, info)
    if suffix in CAN_SUFFIXES:
        return import_can_log(path, options, info)
    report = ValidationReport(str(path), lenient=(options or ImportOptions()).lenient)
    return _unreadable(report, f"unknown file type {suffix or '(no suffix)'!r}; roadsurface imports "
                       f"{', '.join(SUFFIXES)}")


def import_files(
    files: Sequence[str | Path],
    out: str | Path,
    options: ImportOptions | None = None,
    info: RunInfo | None = None,
    force: bool = False,
    iterate: Callable[[Sequence[str | Path]], Iterable[str | Path]] | None = None,
) -> ImportResult:
    """Import CSV files, MDF files and CAN logs into the run folder ``out``: all or nothing.

    :func:`roadsurface.data.importer.import_files` (every file checked first,
    nothing written when any has an error, existing runs refused without
    ``force``) with each file read by :func:`import_file`.
    """
    return importer.import_files(files, out, options, info, force=force, iterate=iterate, read=import_file)
