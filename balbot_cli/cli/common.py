"""Helpers shared by the CLI commands: options, one-line errors (files: :mod:`.output`)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Annotated, Any, NoReturn

import typer

from ..errors import EXIT_USAGE, BalbotError

ConfigOption = Annotated[
    str | None,
    typer.Option("--config", "-c", help="balbot.toml to use; default: the built-in example robot."),
]
JsonOption = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of text.")]


def fail(message: str, code: int = EXIT_USAGE) -> NoReturn:
    """Print ``balbot: error: message`` (one line) to stderr and exit with ``code``."""
    typer.echo(f"balbot: error: {message}", err=True)
    raise typer.Exit(code)


def guarded(fn: Callable[[], Any]) -> Any:
    """Run ``fn``; turn a BalbotError into one line on stderr and its exit code.

    Ctrl-C and SIGTERM unwind normally (every temporary output is removed) and end in
    one line with exit 130 or 143.
    """
    from .output import Terminated, terminate_cleanly

    try:
        with terminate_cleanly():
            return fn()
    except BalbotError as exc:
        fail(str(exc).replace("\n", " "), exc.exit_code)
    except KeyboardInterrupt:
        fail("interrupted", 130)
    except Terminated:
        fail("terminated", 143)


def is_tty() -> bool:
    """True when stderr is an interactive terminal (progress is shown only then)."""
    return sys.stderr.isatty() and os.environ.get("CI", "").lower() not in ("1", "true", "yes")
