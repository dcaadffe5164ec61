"""Helpers shared by the command modules: consoles, error exits, the command group.

Output never depends on the terminal: both consoles soft-wrap (a message is
one line in a pipe, a log or a 40-column terminal, never broken mid-sentence),
and every message goes through :func:`fail` / :func:`warn_line`, which print
paths and values literally (Rich markup escaped).

Exit codes (also in ``roadsurface --help``):

* 0 - success;
* 1 - the work failed or found the data invalid (``validate`` found problems,
  a run went unstable, a pipeline stage failed, an unexpected error);
* 2 - bad input or usage (a bad file, option, value or output location, a
  refused overwrite).
"""

from __future__ import annotations

import os
import sys
import traceback
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.measure import Measurement
from rich.table import Table
from rich.text import Text
from typer.core import TyperGroup
from typer.exceptions import TyperException

console = Console(soft_wrap=True)
err_console = Console(stderr=True, soft_wrap=True)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INVALID = 1
EXIT_USAGE = 2

DEBUG_ENV = "ROADSURFACE_DEBUG"
"""Set to 1 (or pass ``roadsurface --debug``) to show the traceback of an unexpected error."""

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, KeyError, OSError, LookupError)
"""Exceptions that mean bad input (exit 2): files, values, output locations."""


def debug_enabled() -> bool:
    """Whether tracebacks are shown (``--debug`` or ``$ROADSURFACE_DEBUG``)."""
    return os.environ.get(DEBUG_ENV, "").strip() not in ("", "0", "false", "no")


def one_line(text: str) -> str:
    """``text`` with its line breaks folded into single spaces (a message stays one line)."""
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def error_message(exc: BaseException) -> str:
    """The user-facing text of ``exc``: the message, the file named by an ``OSError``."""
    if isinstance(exc, KeyError) and exc.args:
        return str(exc.args[0])
    if isinstance(exc, OSError) and exc.strerror:
        name = exc.filename if exc.filename is not None else ""
        other = f" -> {exc.filename2}" if getattr(exc, "filename2", None) else ""
        return f"{name}{other}: {exc.strerror}" if name else exc.strerror
    return str(exc) or type(exc).__name__


def fail(message: str, code: int = EXIT_USAGE) -> NoReturn:
    """Print ``error: message`` on stderr, literally and on one line, and exit with ``code``."""
    err_console.print(f"[bold red]error:[/] {escape(one_line(message))}", highlight=False)
    raise typer.Exit(code)


def say(message: str) -> None:
    """Print ``message`` on stdout literally (paths with ``[`` are not read as markup)."""
    console.print(escape(str(message)), highlight=False)


def show_table(table: Table, con: Console | None = None) -> None:
    """Print ``table`` when it fits the width; otherwise one ``column: value`` line per cell.

    A Rich table narrower than its content folds every cell into fragments
    (``spee`` / ``d``) that no one can read or grep; as records, every value
    stays whole at any width.
    """
    con = con or console
    natural = Measurement.get(con, con.options.update_width(100_000), table).maximum
    if natural <= con.width:
        con.print(table)
        return
    if table.title:
        con.print(table.title, highlight=False)  # Rich markup, as the table would have shown it
    headers = [str(col.header) for col in table.columns]
    cells = [list(col.cells) for col in table.columns]
    for i in range(table.row_count):
        for j, head in enumerate(headers):
            value = cells[j][i] if i < len(cells[j]) else ""
            # a str cell is Rich markup (as the table would render it): print its plain text
            text = value.plain if isinstance(value, Text) else Text.from_markup(str(value)).plain
            con.print(f"{'- ' if j == 0 else '  '}{escape(head)}: {escape(text)}", highlight=False)


def warn_line(message: str) -> None:
    """Print ``warning: message`` on stderr, literally and on one line."""
    err_console.print(f"[yellow]warning:[/] {escape(one_line(message))}", highlight=False)


def note_line(message: str, style: str = "") -> None:
    """Print ``message`` on stderr, literally (optionally in a Rich ``style``)."""
    text = escape(one_line(message))
    err_console.print(f"[{style}]{text}[/]" if style else text, highlight=False)


def _show_warning(message: Any, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    if debug_enabled():
        warn_line(f"{message} ({category.__name__}, {filename}:{lineno})")
    else:
        warn_line(str(message))


@contextmanager
def user_errors(code: int = EXIT_USAGE) -> Iterator[None]:
    """Turn the expected error types into a clean message and exit ``code``."""
    try:
        yield
    except USER_ERRORS as exc:
        if debug_enabled():
            traceback.print_exc()
        fail(error_message(exc), code)


class RoadsurfaceGroup(TyperGroup):
    """The command group: every subcommand's unexpected exception becomes one error line.

    Bad input (:data:`USER_ERRORS`) exits 2, anything else 1 with a hint to
    rerun with ``--debug``; Python warnings print as ``warning:`` lines.
    Subcommands keep their insertion order in ``--help`` (the workflow's).
    """

    def invoke(self, ctx: Any) -> Any:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            warnings.simplefilter("default")
            try:
                return super().invoke(ctx)
            except (typer.Exit, typer.Abort, TyperException):
                raise
            except KeyboardInterrupt:
                err_console.print("interrupted; nothing half-written was kept", highlight=False)
                raise typer.Exit(130) from None
            except USER_ERRORS as exc:
                if debug_enabled():
                    traceback.print_exc()
                fail(error_message(exc), EXIT_USAGE)
            except Exception as exc:  # noqa: BLE001 - the last line of defence: never a raw traceback
                if debug_enabled():
                    traceback.print_exc()
                    fail(f"{type(exc).__name__}: {error_message(exc)}", EXIT_FAILED)
                fail(f"{error_message(exc)} ({type(exc).__name__}; rerun with --debug for the traceback)",
                     EXIT_FAILED)


SCHEDULER_HELP = ("Dask scheduler: local:N (a local cluster of N worker processes) or a scheduler address "
                  "(tcp://host:8786); default: run on this machine as before (docs/cluster.md).")
"""The help of every command's ``--scheduler`` option."""


def scheduler_spec(text: str | None) -> Any:
    """``--scheduler`` read with :func:`roadsurface._cluster.parse_scheduler` (None when not given);
    a malformed value is a one-line usage error (exit 2)."""
    if text is None:
        return None
    from .._cluster import ClusterError, parse_scheduler

    try:
        return parse_scheduler(text)
    except ClusterError as exc:
        fail(str(exc))


def write_stdout(text: str) -> None:
    """Write ``text`` to stdout unchanged (no Rich processing), flushed."""
    sys.stdout.write(text)
    sys.stdout.flush()
