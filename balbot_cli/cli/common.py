"""Helpers shared by the CLI commands: options, one-line errors, atomic writes."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from ..errors import EXIT_USAGE, BalbotError, ConfigError

ConfigOption = Annotated[
    str | None,
    typer.Option("--config", "-c", help="balbot.toml to use; default: the built-in example robot."),
]
JsonOption = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of text.")]


def fail(message: str, code: int = EXIT_USAGE) -> None:
    """Print ``balbot: error: message`` (one line) to stderr and exit with ``code``."""
    typer.echo(f"balbot: error: {message}", err=True)
    raise typer.Exit(code)


def guarded(fn: Callable[[], Any]) -> Any:
    """Run ``fn``; turn a BalbotError into one line on stderr and its exit code."""
    try:
        return fn()
    except BalbotError as exc:
        fail(str(exc).replace("\n", " "), exc.exit_code)
    except KeyboardInterrupt:
        fail("interrupted", 130)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and rename (never half-written).

    Raises
    ------
    ConfigError
        When the file cannot be written there (one line naming the path).
    """
    path = Path(os.path.realpath(path))  # write through a symlink, keep the link
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, (path.stat().st_mode & 0o777) if path.exists() else 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write: {exc.strerror}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def check_writable(option: str, path: Path | None) -> None:
    """Refuse an output path whose folder is missing or not writable, before any work.

    Raises
    ------
    ConfigError
        Naming the option and the path.
    """
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a folder, expected a file path")
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError(f"{option} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ConfigError(f"{option} {path}: folder {parent} is not writable")


def is_tty() -> bool:
    """True when stderr is an interactive terminal (progress is shown only then)."""
    return sys.stderr.isatty() and os.environ.get("CI", "").lower() not in ("1", "true", "yes")
