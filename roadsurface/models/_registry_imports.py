"""Import every model module so that its classes register with :mod:`.persistence`."""

from __future__ import annotations

from . import knn, lstm, nadaraya_watson  # noqa: F401
