"""Helpers shared by the CLI commands: options, one-line errors (files: :mod:`.output`)."""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn

import typer

from ..errors import EXIT_USAGE, BalbotError

if TYPE_CHECKING:
    from ..config import Config
    from ..pipeline.executor import Executor

ConfigOption = Annotated[
    str | None,
    typer.Option("--config", "-c", help="balbot.toml to use; default: the built-in example robot."),
]
JsonOption = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of text.")]


def fail(message: str, code: int = EXIT_USAGE) -> NoReturn:
    """Print ``balbot: error: message`` (one line) to stderr and exit with ``code``."""
    typer.echo(f"balbot: error: {message}", err=True)
    raise typer.Exit(code)


def warn(message: str) -> None:
    """Print ``balbot: warning: message`` (one line) to stderr; the command goes on."""
    typer.echo(f"balbot: warning: {message}", err=True)


def load(path: str | Path | None) -> Config:
    """The config of ``--config`` (``None``: the built-in robot), its plausibility warnings on stderr.

    Every command loads its config through here, so that a unit slip that stays inside
    every key's range (``m0 = 620`` for grams) is named by every command
    (:meth:`~balbot_cli.config.Config.plausibility`), without failing it and without
    touching stdout (``--json`` stays one JSON object).
    """
    from ..config import load_config

    cfg = load_config(path)
    for sentence in cfg.plausibility():
        warn(f"{cfg.source}: {sentence}")
    return cfg


def guarded(fn: Callable[..., Any], *, progress: str | None = None) -> Any:
    """Run ``fn``; turn a BalbotError into one line on stderr and its exit code.

    Warnings of the libraries underneath (numpy, scipy, python-control) are not shown.
    Ctrl-C and SIGTERM unwind normally (every temporary output is removed) and end in
    one line with exit 130 or 143. With ``progress`` (a label), ``fn`` is called with a
    :class:`StageProgress` (a progress bar on a terminal) or ``None``.
    """
    from .output import Terminated, terminate_cleanly

    try:
        with terminate_cleanly(), warnings.catch_warnings():
            # no library's warning reaches the user: balbot says what a result means in its
            # own words (a failed or stalled solver is a SimulationError, exit 3)
            warnings.simplefilter("ignore")
            if progress is None:
                return fn()
            with progress_display(progress) as bar:
                return fn(bar)
    except BalbotError as exc:
        fail(str(exc).replace("\n", " "), exc.exit_code)
    except KeyboardInterrupt:
        fail("interrupted", 130)
    except Terminated:
        fail("terminated", 143)


def import_numerics(*, integrate: bool = True) -> None:
    """Import the scipy subpackages a command's computation uses, from the command itself.

    Not only start-up order: CPython 3.11 keeps its frames in 16 KiB chunks and frees a
    chunk as soon as the frame that opened it returns, so a hot loop that runs across a
    chunk boundary maps and unmaps one on every call. scipy.special's import parses
    its docstrings in such a loop; first imported deep inside the analysis (scipy.linalg
    in ``_p_zeros``), that cost ``balbot analyze`` an mmap/munmap pair on every call of that loop
    (figures: ``benchmarks/bench_analyze.py``). Imported here, a few frames below the
    command, it does not.

    Parameters
    ----------
    integrate : bool
        Also scipy.integrate (the simulations; ``analyze`` does not simulate).
    """
    import scipy.linalg
    import scipy.optimize

    if integrate:
        import scipy.integrate  # noqa: F401


@contextmanager
def executor(workers: int | None, scheduler: str | None) -> Iterator[Executor]:
    """Where ``--workers N`` / ``--scheduler ADDRESS`` run the work: this process, or a Dask cluster."""
    from ..pipeline.executor import InProcess, dask_executor

    if workers is not None and scheduler is not None:
        fail("give --workers or --scheduler, not both")
    if workers is None and scheduler is None:
        yield InProcess()
        return
    with dask_executor(workers=workers, scheduler=scheduler) as ex:
        yield ex


def is_tty() -> bool:
    """True when stderr is an interactive terminal (progress is shown only then)."""
    return sys.stderr.isatty() and os.environ.get("CI", "").lower() not in ("1", "true", "yes")


class StageProgress:
    """A progress bar on stderr for a run in stages (``stage``) with fractions (``tick``).

    Made by :func:`progress_display`; each stage gets its own bar from 0 to 1.
    """

    def __init__(self, bar: Any, label: str) -> None:
        self._bar = bar
        self._label = label
        self._task = bar.add_task(label, total=1.0)

    def stage(self, name: str) -> None:
        """Start a stage: its name is shown and the bar starts at 0."""
        self._bar.update(self._task, description=f"{self._label}: {name}", completed=0.0)

    def tick(self, fraction: float) -> None:
        """The fraction (0..1) of the current stage done."""
        self._bar.update(self._task, completed=min(max(fraction, 0.0), 1.0))


@contextmanager
def progress_display(label: str) -> Iterator[StageProgress | None]:
    """A transient rich progress bar on stderr when it is a terminal (:func:`is_tty`), else ``None``.

    The bar disappears when the run ends (or is interrupted); nothing is printed when
    stderr is not a terminal or ``CI`` is set.
    """
    if not is_tty():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, SpinnerColumn, TaskProgressColumn, TextColumn, TimeElapsedColumn

    console = Console(file=sys.stderr, force_terminal=True)
    columns = (
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        TaskProgressColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=True) as bar:
        yield StageProgress(bar, label)
