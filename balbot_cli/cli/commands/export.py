"""``balbot export c``: the verified sampled controller as freestanding C99 for the firmware."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from ...errors import EXIT_FAILURE, EXIT_OK
from ..common import ConfigOption, fail, guarded, load
from ..output import check_folder_target, write_folder

HELP = "Export the controller for the robot's firmware (balbot export c)."

app = typer.Typer(
    name="export",
    help=HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


class Precision(StrEnum):
    """The C type of the export."""

    double = "double"
    float = "float"


@app.command("c", short_help="Write the sampled controller as C99 (a header and its source).")
def export_c(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for balbot_controller.h and balbot_controller.c.")],
    config: ConfigOption = None,
    float_: Annotated[
        Precision,
        typer.Option("--float", help="C type throughout: double, or float for MCUs without a double-precision FPU."),
    ] = Precision.double,
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Write nothing; exit 1 (naming the differing lines) when the files in --out are not what the "
            "config generates.",
        ),
    ] = False,
) -> None:
    r"""Write the sampled controller of the config as C99: balbot_controller.h and .c.

    The controller is the one the firmware-faithful simulation runs ([firmware] table):
    velocity filter, sgn(d_v) switching with hysteresis, outer law, yaw law, tilt law,
    saturation; plus a reference generator for each circle, line and figure-8 scenario.
    No heap, no globals, only <math.h>. The header carries the balbot version, the
    config's SHA-256, the gains and the sample time.
    """

    def run() -> int:
        from ...export import check_folder, render_c

        if not check:
            check_folder_target("--out", out)
        cfg = load(config)
        export = render_c(cfg, float_.value)
        if check:
            if out.exists() and not out.is_dir():
                fail(f"--out {out}: exists and is not a folder")
            report = check_folder(export, out, cfg.source, float_.value)
            for line in report.lines:
                typer.echo(line)
            typer.echo(report.message if report.ok else f"balbot: {report.message}", err=not report.ok)
            return EXIT_OK if report.ok else EXIT_FAILURE
        write_folder(out, dict(export.files), option="--out")
        names = ", ".join(f"balbot_ref_{r.cname}" for r in export.references) or "none"
        typer.echo(f"wrote {out}/balbot_controller.h and balbot_controller.c ({float_.value}; references: {names})")
        for note in export.skipped:
            typer.echo(f"balbot: note: {note}", err=True)
        return EXIT_OK

    raise typer.Exit(guarded(run))


def export() -> None:  # pragma: no cover - the group's callback
    """Export the controller."""
