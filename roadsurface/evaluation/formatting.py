"""Human-readable figures for reports and the command line: model names, percentages, times, sizes."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .reference import KB


def model_label(name: str, doc: Mapping[str, Any] | None = None) -> str:
    """Human name of a model key, with its Nadaraya-Watson hyper-parameters when known.

    Example
    -------
    >>> model_label("nadaraya_watson", {"hyperparameters": {"bandwidth": 0.505, "n_neighbors": 10}})
    'Nadaraya-Watson (sigma=0.505, K=10)'
    """
    hp = dict((doc or {}).get("hyperparameters") or {})
    if name.startswith("lstm"):
        parts = [f"{hp['preset']} preset"] if hp.get("preset") else []
        if hp.get("epochs") is not None:
            parts.append(f"{hp['epochs']} epochs")
        if hp.get("hidden_sizes"):
            parts.append("-".join(str(h) for h in hp["hidden_sizes"]))
        return "LSTM network" + (f" ({', '.join(parts)})" if parts else "")
    if name.startswith("nadaraya_watson") or name.startswith("nw"):
        base = "Nadaraya-Watson re-tuned" if name.endswith("tuned") else "Nadaraya-Watson"
        if "bandwidth" in hp and "n_neighbors" in hp:
            return f"{base} (sigma={hp['bandwidth']:.4g}, K={hp['n_neighbors']})"
        return base
    return name


def fmt_pct(x: float | None) -> str:
    """``0.9014 -> '90.14 %'``; ``None -> '-'``."""
    return "-" if x is None else f"{100.0 * x:.2f} %"


def fmt_seconds(x: float | None) -> str:
    """Seconds with three significant digits: ``0.000544 s``, ``12.3 s``; ``None -> '-'``."""
    if x is None:
        return "-"
    if x == 0:
        return "0 s"
    return f"{x:.3g} s"


def fmt_duration(x: float | None) -> str:
    """A training time as the thesis writes it: ``1 h 39 min 18 s`` (and seconds).

    Example
    -------
    >>> fmt_duration(5958)
    '1 h 39 min 18 s'
    """
    if x is None:
        return "-"
    if x < 60:
        return fmt_seconds(x)
    total = int(round(x))
    h, rem = divmod(total, 3600)
    m, s = divmod(rem, 60)
    return (f"{h} h " if h else "") + f"{m} min {s} s"


def fmt_kb(n: int | None) -> str:
    """Bytes as KB (1 KB = 1024 bytes, our reading of the thesis)."""
    return "-" if n is None else f"{n / KB:,.0f} KB"
