"""Run metadata: :class:`RunMetadata`, the checks of its keys, and the run format's error.

Everything known about a run besides its samples (run id, source, maneuver,
target speed, surface or mu, vehicle, sample period, software version) is a
:class:`RunMetadata`; :mod:`~roadsurface.data.runs` stores it as JSON in each
run file and :mod:`~roadsurface.data.manifest` repeats it in a folder's
manifest. This module also owns :class:`RunFormatError`, raised for a file or
folder that does not follow the run format, and :data:`FORMAT_VERSION`.

Metadata from another tool, version or hand
-------------------------------------------
:meth:`RunMetadata.from_dict` (and so
:func:`~roadsurface.data.runs.read_run_metadata`,
:func:`~roadsurface.data.runs.read_run`,
:func:`~roadsurface.data.run_folders.read_runs`) checks every known key's type and value
and raises :class:`RunFormatError` naming the file, the key and the value:
``run_id`` is a string (required); ``sample_period_s``, ``target_speed_kmh``
and ``mu`` are JSON numbers; ``seed`` is a whole number; ``source``,
``software_version``, ``maneuver``, ``vehicle`` and ``split`` are strings
(``split`` one of ``trainval``, ``train``, ``val``, ``test``); ``surface`` is
``ice``/``wet``/``dry`` or 0-2; ``extra`` is an object. The optional keys may
be ``null``. **Numeric strings are refused** (``"sample_period_s": "0.1"``): a
quoted number usually means the writer put the wrong column or unit there,
and guessing would hide it. A ``format_version`` newer than
:data:`FORMAT_VERSION` is refused with a hint to upgrade.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .. import __version__
from .catalog import SPLITS
from .surfaces import Surface

FORMAT_VERSION = 1
"""Run format version this software writes and the newest it reads (run files and manifests)."""
_RUN_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
MAX_RUN_ID_LENGTH = 200
"""Longest run id: ``<run_id>.parquet`` and its temporary name must fit a 255-byte file name."""


class RunFormatError(ValueError):
    """A run file or folder does not follow the run format."""


# ----------------------------------------------------------------------------- checks


def _kind(value: Any) -> str:
    """The JSON type of ``value`` in words."""
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, numbers.Integral):
        return "an integer"
    if isinstance(value, numbers.Real):
        return "a number"
    if isinstance(value, Mapping):
        return "an object"
    if isinstance(value, (list, tuple)):
        return "an array"
    return f"a {type(value).__name__}"


def _show(value: Any, limit: int = 60) -> str:
    """``value`` for a one-line message: its repr (shortened) and JSON type."""
    try:
        text = repr(value)
    except ValueError:  # an int too long to print
        text = "<a very long number>"
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{text} ({_kind(value)})"


def _flat(exc: BaseException, limit: int = 200) -> str:
    """An exception's text on one line, shortened."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _number(value: Any, key: str, pre: str) -> float:
    """``value`` as a finite float, else :class:`RunFormatError` naming ``key``."""
    if not _is_number(value):
        hint = "; numeric strings are not accepted: write the number without quotes" if isinstance(value, str) else ""
        raise RunFormatError(f"{pre}metadata key {key!r} must be a number, got {_show(value)}{hint}")
    try:
        x = float(value)
    except (OverflowError, ValueError):
        x = math.inf
    if not math.isfinite(x):
        raise RunFormatError(f"{pre}metadata key {key!r} must be a finite number, got {_show(value)}")
    return x


def _string(value: Any, key: str, pre: str) -> str:
    if not isinstance(value, str):
        raise RunFormatError(f"{pre}metadata key {key!r} must be a string, got {_show(value)}")
    return str(value)


def check_format_version(value: Any, where: str) -> None:
    """Raise :class:`RunFormatError` unless ``value`` is a format version this software reads."""
    pre = f"{where}: " if where else ""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or int(value) < 1:
        raise RunFormatError(f"{pre}key 'format_version' must be a whole number >= 1, got {_show(value)}")
    if int(value) > FORMAT_VERSION:
        raise RunFormatError(
            f"{pre}written in run format version {value} by a newer roadsurface; this software "
            f"(roadsurface {__version__}) reads version {FORMAT_VERSION}: upgrade roadsurface to read it"
        )


# ----------------------------------------------------------------------------- metadata


@dataclass
class RunMetadata:
    """Everything known about a run besides its samples.

    Every field's type and value is checked on construction (see the module
    docstring); a bad one raises :class:`RunFormatError` naming the key and value.

    Parameters
    ----------
    run_id : str
        Unique name; letters, digits and ``_.+-``; also the file name.
    sample_period_s : float
        Fixed sample period of the ``time`` column.
    source : str
        ``"simulator"``, ``"carsim"``, ``"log"`` or another producer's name.
    maneuver : str, optional
        One of :data:`roadsurface.data.catalog.MANEUVERS`, when known.
    target_speed_kmh : float, optional
        Target speed of the maneuver.
    surface : str, optional
        ``"ice"``, ``"wet"`` or ``"dry"`` when the whole run is on one surface.
    mu : float, optional
        Road friction when constant over the run.
    vehicle : str, optional
        Vehicle name.
    split : str, optional
        ``"train"``, ``"val"``, ``"trainval"`` or ``"test"`` when assigned by a catalog.
    seed : int, optional
        Random seed of a simulated run.
    software_version : str
        Version of roadsurface that wrote the run.
    extra : dict
        Anything else (JSON-serialisable).
    """

    run_id: str
    sample_period_s: float = 0.1
    source: str = "unknown"
    maneuver: str | None = None
    target_speed_kmh: float | None = None
    surface: str | None = None
    mu: float | None = None
    vehicle: str | None = None
    split: str | None = None
    seed: int | None = None
    software_version: str = __version__
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.run_id, str) or not _RUN_ID_RE.match(self.run_id):
            raise RunFormatError(
                "run id (metadata key 'run_id') must be a string that starts with a letter or digit "
                f"and holds only letters, digits and _.+-, got {_show(self.run_id)}"
            )
        if len(self.run_id) > MAX_RUN_ID_LENGTH:
            raise RunFormatError(
                f"run id {self.run_id[:40]}... is {len(self.run_id)} characters long; at most "
                f"{MAX_RUN_ID_LENGTH} (it is also the file name, and file systems allow 255 bytes)"
            )
        pre = f"run {self.run_id}: "
        period = _number(self.sample_period_s, "sample_period_s", pre)
        if period <= 0:
            raise RunFormatError(f"{pre}metadata key 'sample_period_s' must be > 0, got {_show(self.sample_period_s)}")
        self.sample_period_s = period
        self.source = _string(self.source, "source", pre)
        self.software_version = _string(self.software_version, "software_version", pre)
        for key in ("maneuver", "vehicle", "split"):
            value = getattr(self, key)
            if value is not None:
                setattr(self, key, _string(value, key, pre))
        if self.split is not None and self.split not in SPLITS:
            raise RunFormatError(f"{pre}metadata key 'split' must be one of {', '.join(SPLITS)}, got {_show(self.split)}")
        if self.target_speed_kmh is not None:
            self.target_speed_kmh = _number(self.target_speed_kmh, "target_speed_kmh", pre)
        if self.surface is not None:
            if not isinstance(self.surface, (str, Surface)) and not (
                isinstance(self.surface, numbers.Integral) and not isinstance(self.surface, (bool, np.bool_))
            ):
                raise RunFormatError(
                    f"{pre}metadata key 'surface' must be ice, wet, dry or 0-2, got {_show(self.surface)}"
                )
            try:
                self.surface = Surface.parse(self.surface).label  # type: ignore[arg-type]
            except ValueError:
                raise RunFormatError(
                    f"{pre}metadata key 'surface' must be ice, wet, dry or 0-2, got {_show(self.surface)}"
                ) from None
        if self.mu is not None:
            mu = _number(self.mu, "mu", pre)
            if not 0.0 < mu <= 2.0:
                raise RunFormatError(f"{pre}metadata key 'mu' must lie in (0, 2], got {_show(self.mu)}")
            self.mu = mu
        if self.seed is not None:
            if isinstance(self.seed, (bool, np.bool_)) or not isinstance(self.seed, numbers.Integral):
                raise RunFormatError(f"{pre}metadata key 'seed' must be a whole number, got {_show(self.seed)}")
            self.seed = int(self.seed)
        if not isinstance(self.extra, Mapping):
            raise RunFormatError(f"{pre}metadata key 'extra' must be an object, got {_show(self.extra)}")
        self.extra = dict(self.extra)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Any, where: str | None = None) -> RunMetadata:
        """Inverse of :meth:`to_dict`; unknown keys go to ``extra``.

        Anything but a well-formed object (see the module docstring) raises
        :class:`RunFormatError` naming ``where`` (e.g. the file), the key and
        the value; never ``TypeError``. A ``format_version`` key is checked
        and dropped.
        """
        pre = f"{where}: " if where else ""
        if not isinstance(d, Mapping):
            raise RunFormatError(f"{pre}run metadata must be a JSON object, got {_show(d)}")
        d = dict(d)
        if "format_version" in d:
            check_format_version(d.pop("format_version"), where or "")
        if "run_id" not in d:
            raise RunFormatError(f"{pre}run metadata has no 'run_id' key (keys: {_show(sorted(map(str, d)))})")
        known = set(cls.__dataclass_fields__) - {"extra"}
        kwargs = {k: v for k, v in d.items() if k in known}
        extra_in = d.get("extra")
        if extra_in is not None and not isinstance(extra_in, Mapping):
            raise RunFormatError(f"{pre}metadata key 'extra' must be an object, got {_show(extra_in)}")
        extra = dict(extra_in or {})
        extra.update({k: v for k, v in d.items() if k not in known and k != "extra"})
        try:
            return cls(**kwargs, extra=extra)
        except RunFormatError as exc:
            raise RunFormatError(f"{pre}{exc}") from None
