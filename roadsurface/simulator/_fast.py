"""Small numeric helpers for the hot loop (NumPy's ``clip`` costs twice ``minimum(maximum())``)."""

from __future__ import annotations

from typing import Any

import numpy as np


def clip(x: Any, lo: Any, hi: Any) -> Any:
    """``min(max(x, lo), hi)`` elementwise."""
    return np.minimum(np.maximum(x, lo), hi)
