"""The machine that timings are measured on: CPU model, cores, memory, library versions.

The thesis states its hardware with every timing (an Intel Xeon, two cores at
2.20 GHz, 13 GB RAM; Section 5.2). :func:`machine_info` gathers the same facts
for this machine so that ``results.json`` and the report say where our
training and prediction times come from.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any

from .. import __version__


def _cpu_model() -> str:
    """CPU model name from ``/proc/cpuinfo`` (Linux), else :func:`platform.processor`."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Hardware", "Processor") and value.strip():
                return value.strip()
    return platform.processor() or platform.machine() or "unknown"


def _cpu_mhz() -> float | None:
    """Current clock of the first core in MHz, when the OS reports it."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "cpu MHz":
                try:
                    return float(value)
                except ValueError:
                    return None
    return None


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity), else ``os.cpu_count()``."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _memory_bytes() -> int | None:
    """Total physical memory in bytes."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def _version(module: str) -> str | None:
    mod = sys.modules.get(module)
    if mod is None:
        try:
            mod = __import__(module)
        except ImportError:
            return None
    return str(getattr(mod, "__version__", "unknown"))


def machine_info() -> dict[str, Any]:
    """Facts about this machine for ``results.json``.

    Returns
    -------
    dict
        ``cpu_model``, ``cpu_mhz``, ``logical_cores`` (``os.cpu_count()``),
        ``usable_cores`` (affinity), ``torch_threads``, ``memory_bytes``,
        ``platform``, ``python`` and the versions of roadsurface, numpy and torch.

    Example
    -------
    >>> info = machine_info()
    >>> info["usable_cores"] >= 1
    True
    """
    torch_threads: int | None = None
    if "torch" in sys.modules:
        torch_threads = int(sys.modules["torch"].get_num_threads())
    return {
        "cpu_model": _cpu_model(),
        "cpu_mhz": _cpu_mhz(),
        "logical_cores": os.cpu_count() or 1,
        "usable_cores": usable_cores(),
        "torch_threads": torch_threads,
        "memory_bytes": _memory_bytes(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "roadsurface": __version__,
        "numpy": _version("numpy"),
        "torch": _version("torch"),
    }


def describe(info: dict[str, Any]) -> str:
    """One line for the report, e.g. ``Intel Xeon, 2 cores usable (2 logical), 7.8 GiB RAM``."""
    parts = [str(info.get("cpu_model", "unknown CPU"))]
    parts.append(f"{info.get('usable_cores', '?')} cores usable ({info.get('logical_cores', '?')} logical)")
    mem = info.get("memory_bytes")
    if mem:
        parts.append(f"{mem / 2**30:.1f} GiB RAM")
    if info.get("torch_threads"):
        parts.append(f"torch threads {info['torch_threads']}")
    parts.append(f"Python {info.get('python', '?')}")
    return ", ".join(parts)
