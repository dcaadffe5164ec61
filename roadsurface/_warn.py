"""Warnings the library raises for the user to read (the CLI prints them as ``warning:`` lines).

Library code never prints: it calls :func:`warn` with one self-contained
sentence naming the file, run, column or value; a Python caller can filter
:class:`RoadsurfaceWarning` or turn it into an error
(``warnings.simplefilter("error", RoadsurfaceWarning)``).
"""

from __future__ import annotations

import warnings


class RoadsurfaceWarning(UserWarning):
    """Something the user should know about their data or model, that does not stop the work."""


def warn(message: str) -> None:
    """Emit ``message`` as a :class:`RoadsurfaceWarning` (shown once per call site and text)."""
    warnings.warn(message, RoadsurfaceWarning, stacklevel=2)
