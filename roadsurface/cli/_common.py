"""Helpers shared by the command modules: console, error exits."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import NoReturn

import typer
from rich.console import Console

console = Console()
err_console = Console(stderr=True)

EXIT_INVALID = 1
EXIT_USAGE = 2
EXIT_FAILED = 3


def fail(message: str, code: int = EXIT_USAGE) -> NoReturn:
    """Print ``message`` in red on stderr and exit with ``code``."""
    err_console.print(f"[bold red]error:[/] {message}", highlight=False)
    raise typer.Exit(code)


@contextmanager
def user_errors(code: int = EXIT_USAGE) -> Iterator[None]:
    """Turn the expected error types into a clean message and exit code."""
    try:
        yield
    except (ValueError, KeyError, FileNotFoundError, FileExistsError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        fail(str(msg), code)

