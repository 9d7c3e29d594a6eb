"""The ``balbot`` command line: a thin shell over the pure core.

Heavy modules (scipy, control, matplotlib) are imported inside the commands, so that
``balbot --help`` starts fast.
"""

from __future__ import annotations

import os
import sys
from typing import Annotated

import typer

from .. import __version__
from ..errors import BalbotError

app = typer.Typer(
    name="balbot",
    help=(
        "Design, analyse, simulate and gate the cascade controller of a two-wheeled "
        "self-balancing robot (Hamel-model, pole-placement inner loop, kinematic outer loop)."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # help texts are plain text: square brackets ("[uncertainty] samples", "balbot[distributed]")
    # are words, not rich markup
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"balbot {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """balbot: exact, scriptable analysis of a balancing robot's controller."""


SHORT_HELP: dict[str, str] = {
    "validate": "Load a config: its first error (exit 2), else a summary.",
    "design": "Place the tilt/velocity poles (eq. 39) and judge the cascade.",
    "simulate": "Run one scenario on the nonlinear model.",
    "analyze": "Margins, |S|, |T|, poles and root loci of the loops.",
    "report": "Write the self-contained HTML report of a config.",
    "check": "Gate the config: exit 0 when every requirement holds, 1 if not.",
    "robust": "Sweep the [uncertainty] robots with the nominal gains.",
    "tune": "Search gains that meet every requirement.",
    "identify": "Fit robot keys to the robot's own telemetry logs.",
    "export": "Export the controller for the robot's firmware (C99).",
}
"""The one line ``balbot --help`` lists for each command (click would cut the help text at
its first full stop, "by eq." say, or at a fixed width with "...")."""


def _register() -> None:
    """Add every subcommand; the command functions live at module level in ``commands``."""
    from .commands import analyze, check, design, identify, report, robust, simulate, tune, validate

    for module, fn in (
        (validate, validate.validate),
        (design, design.design),
        (simulate, simulate.simulate),
        (analyze, analyze.analyze),
        (report, report.report),
        (check, check.check),
        (robust, robust.robust),
        (tune, tune.tune),
        (identify, identify.identify),
    ):
        app.command(help=getattr(module, "HELP", None), short_help=SHORT_HELP[fn.__name__])(fn)


_register()


def _register_groups() -> None:
    """Add the command groups (``balbot export c``)."""
    from .commands import export

    app.add_typer(export.app, name="export", help=export.HELP, short_help=SHORT_HELP["export"])


_register_groups()


def _single_threaded_blas() -> None:
    """One BLAS thread, unless the user set it (before numpy is imported by a command).

    balbot's matrices are tiny (n <= 12); threaded BLAS only adds start-up and hand-off
    costs, and on a busy CI runner a multi-threaded ``(2000, 6) @ (6,)`` takes orders of
    magnitude longer than a single-threaded one (figures: CHANGELOG). The results are the same
    either way.
    """
    for var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _click_errors() -> tuple[type[Exception], type[Exception]]:
    """click's ``UsageError`` and ``ClickException`` of the click that typer runs on (its
    own copy in recent typer, click itself before), found from ``typer.BadParameter``."""
    mro = typer.BadParameter.__mro__
    usage = next(c for c in mro if c.__name__ == "UsageError")
    base = next(c for c in mro if c.__name__ == "ClickException")
    return usage, base


def main() -> None:
    """Console-script entry point.

    A usage error click finds (an unknown option or command, an option without its value,
    a value of the wrong type) is one line on stderr, exit 2, like every other error of
    balbot: ``balbot: error: balbot analyze: No such option: --lqr (see balbot analyze
    -h)``, not click's four-line usage block. The help shown for a command
    given without its subcommand (``balbot``, ``balbot export``) stays as click shows it.
    """
    _single_threaded_blas()
    usage_error, click_error = _click_errors()
    try:
        code = app(standalone_mode=False, prog_name="balbot")
    except typer.Abort:
        typer.echo("balbot: aborted", err=True)
        sys.exit(1)
    except BalbotError as exc:  # pragma: no cover - commands guard themselves
        typer.echo(f"balbot: error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except Exception as exc:
        if not isinstance(exc, click_error):
            raise
        status = int(getattr(exc, "exit_code", 1))
        if isinstance(exc, usage_error) and type(exc).__name__ != "NoArgsIsHelpError":
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "balbot"
            message = exc.format_message()  # type: ignore[attr-defined]
            typer.echo(f"balbot: error: {where}: {message} (see {where} -h)", err=True)
        else:
            exc.show()  # type: ignore[attr-defined]
        sys.exit(status)
    sys.exit(code if isinstance(code, int) else 0)
