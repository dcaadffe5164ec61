"""Import every model module so that its classes register with :mod:`.persistence`."""

from __future__ import annotations

import importlib

for _name in ("knn", "nadaraya_watson", "lstm"):
    try:
        importlib.import_module(f"roadsurface.models.{_name}")
    except ModuleNotFoundError as exc:  # a module not built yet
        if exc.name != f"roadsurface.models.{_name}":
            raise
