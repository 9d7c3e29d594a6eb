"""``balbot report``: one self-contained HTML file with the verdict, design, analysis and runs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ...errors import EXIT_OK
from ..common import ConfigOption, StageProgress, guarded, import_numerics, load
from ..reporting import DEFAULT_OUT, check_out, figure_workers, report_time, write_report_for

__all__ = ["report"]

HELP = (
    "Write one self-contained HTML report of a config: the verdict of every requirement, the robot, "
    "the design (coefficients of eqs. 34-36, gains, poles, separation), the loop analysis (margins, root "
    "loci, Bode and Nyquist plots, cascade eigenvalues), the paper's three figures and the metrics of every "
    "scenario, with --baseline what changed, and the provenance.\n\n"
    "The file inlines its CSS and every figure and makes no external request: it opens offline, mailed or "
    "as a CI artifact, on a laptop or a phone, and prints. SOURCE_DATE_EPOCH (seconds since 1970, UTC) "
    "sets the report's date, so that the same input gives a byte-identical file; without it the current "
    "UTC time is used.\n\n"
    "Prints the path, then a one-line verdict. On a terminal the stages are shown on stderr.\n\n"
    "Exit code: 0 whenever the report was written, also when requirements fail (the report and the verdict "
    "line say so; use `balbot check` to gate CI); 2 on a usage or config error (bad --config, --baseline or "
    "--out, or SOURCE_DATE_EPOCH), when nothing is written. The file is written atomically: a failure never "
    "leaves a half-written report."
)


# --------------------------------------------------------------------------- environment


# --------------------------------------------------------------------------- writing


def report(
    config: ConfigOption = None,
    out: Annotated[
        Path,
        typer.Option("--out", "-o", help="The HTML file to write (missing folders are created)."),
    ] = DEFAULT_OUT,
    baseline: Annotated[
        Path | None,
        typer.Option(
            "--baseline",
            "-b",
            help="Compare with an older config (.toml, run too) or a saved `balbot check --json` (.json).",
        ),
    ] = None,
) -> None:
    def run(bar: StageProgress | None) -> int:
        from ...gate.baseline import baseline_of
        from ...gate.verdict import judge_config
        from ...present.report import submit_analysis_figures, verdict_line

        target = check_out(out)
        report_time()  # a bad SOURCE_DATE_EPOCH is a usage error: fail before computing
        progress = bar.stage if bar is not None else None
        cfg = load(config)
        import_numerics()  # here, before the workers fork (they inherit it)
        with figure_workers() as workers:  # they import matplotlib and python-control meanwhile
            base_progress = (lambda stage: bar.stage(f"baseline {stage}")) if bar is not None else None
            base, label = baseline_of(path=baseline, progress=base_progress)
            result, judged = judge_config(
                cfg,
                base,
                for_report=True,
                progress=progress,
                tick=bar.tick if bar is not None else None,
                analysed=lambda analysis: submit_analysis_figures(workers, analysis),  # drawn while the runs go on
            )
            for w in judged.warnings:
                typer.echo(f"balbot: warning: {w}", err=True)
            rep = write_report_for(
                result, judged, target, baseline=base, baseline_label=label, progress=progress, workers=workers
            )
        typer.echo(str(target))
        typer.echo(verdict_line(rep.gate))
        return EXIT_OK

    raise typer.Exit(guarded(run, progress="report"))
