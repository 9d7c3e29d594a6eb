"""``balbot check``: the CI gate that refuses a worse gain set."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from ...errors import EXIT_FAILURE, EXIT_NUMERICAL, EXIT_OK, EXIT_USAGE, BalbotError
from ..common import ConfigOption, JsonOption, StageProgress, fail, guarded, import_numerics, load, warn
from ..output import check_file_target, write_file
from ..reporting import write_report_for

HELP = (
    "Check every [requirements] limit of the config: exit 0 when all hold, 1 when any fails (or a robot "
    "falls in a scenario, or the pull request loosens a limit or redefines a scenario), 2 on a usage or config "
    "error, 3 on a numerical failure.\n\n"
    "Runs the same pipeline as `balbot report` (design, loop analysis, every scenario). A config without "
    "[requirements] is held to documented defaults. With --baseline (an older config, or a saved "
    "`balbot check --json`) or --baseline-ref (the same config file, and every data file it names, at a git "
    "revision, e.g. origin/main) the stricter of the baseline's and the config's limit applies for every "
    "limit, every limit the config loosens (or removes) and every scenario it redefines or removes is listed "
    "and fails the check unless --accept-loosened is given, and the [requirements.regression] limits are "
    "checked. --junit writes JUnit XML (one testcase per requirement), --summary Markdown for "
    "$GITHUB_STEP_SUMMARY or a merge-request comment, --report the HTML report of the same run; on a config "
    "error the JUnit and Markdown files state the error."
)


def check(
    config: ConfigOption = None,
    baseline: Annotated[
        Path | None,
        typer.Option("--baseline", "-b", help="Older config (.toml) or saved `balbot check --json` to compare with."),
    ] = None,
    baseline_ref: Annotated[
        str | None,
        typer.Option(
            "--baseline-ref",
            help="Git revision whose version of the --config file (and its data files) is the baseline.",
        ),
    ] = None,
    accept_loosened: Annotated[
        bool,
        typer.Option(
            "--accept-loosened",
            help="Accept the limits the config loosens (or removes) against the baseline and the scenarios it "
            "redefines: the config's own limits are then applied, and every output lists what was accepted. "
            "Without it they fail the check and the baseline's limits are applied.",
        ),
    ] = False,
    junit: Annotated[Path | None, typer.Option("--junit", help="Write JUnit XML here.")] = None,
    summary: Annotated[Path | None, typer.Option("--summary", help="Write a Markdown summary here.")] = None,
    report: Annotated[Path | None, typer.Option("--report", help="Also write the HTML report of this run.")] = None,
    json_out: JsonOption = False,
) -> None:
    source = str(config) if config is not None else "<built-in default>"

    def run(bar: StageProgress | None) -> int:
        if baseline is not None and baseline_ref is not None:
            fail("give --baseline or --baseline-ref, not both")
        if baseline_ref is not None and config is None:
            fail("--baseline-ref needs --config: the file to read at that revision")
        for opt, p in (("--junit", junit), ("--summary", summary), ("--report", report)):
            check_file_target(opt, p)
        import_numerics()
        try:
            return _check(config, baseline, baseline_ref, accept_loosened, junit, summary, report, json_out, bar)
        except BalbotError as exc:
            if exc.exit_code in (EXIT_USAGE, EXIT_NUMERICAL):
                _write_error_outputs(str(exc).replace("\n", " "), source, junit, summary)
            raise

    raise typer.Exit(guarded(run, progress="check"))


def _write_error_outputs(message: str, source: str, junit: Path | None, summary: Path | None) -> None:
    """On a config error or a numerical failure, JUnit and Markdown files that say so (the CI steps show them)."""
    from ...present.checks import error_junit_xml, error_markdown

    text = f"balbot: error: {message}"
    for path, option, content in (
        (junit, "--junit", lambda: error_junit_xml(text, source)),
        (summary, "--summary", lambda: error_markdown(text, source)),
    ):
        if path is None:
            continue
        try:
            write_file(path, content, option=option)
        except BalbotError:
            pass  # the original error is the one to report


def _check(
    config: str | None,
    baseline: Path | None,
    baseline_ref: str | None,
    accept_loosened: bool,
    junit: Path | None,
    summary: Path | None,
    report: Path | None,
    json_out: bool,
    bar: StageProgress | None = None,
) -> int:
    from ...gate.baseline import baseline_of
    from ...gate.verdict import judge_config
    from ...present.checks import check_json, junit_xml, markdown_summary, text_report

    t0 = time.perf_counter()
    cfg = load(config)
    if cfg.firmware is not None and cfg.firmware.excitation is not None:
        warn(
            f"{cfg.source}: [firmware.excitation] is on: every scenario the gate judges runs with the "
            "identification PRBS in its torques (keep it in a copy of the config for logging, docs/identify.md)"
        )
    progress = bar.stage if bar is not None else None
    # a saved result or an older config (run with its stages shown), or the config at a git revision
    base, label = baseline_of(
        path=baseline,
        ref=baseline_ref,
        config=config,
        progress=progress if baseline_ref else None,
        notice=lambda line: typer.echo(f"balbot: note: {line}", err=True),
    )
    # with --report: the root loci, the ideal loop, and the [uncertainty] sweep the gate judges
    result, judged = judge_config(
        cfg,
        base,
        accept_loosened=accept_loosened,
        for_report=report is not None,
        progress=progress,
        tick=bar.tick if bar is not None else None,
    )
    elapsed = time.perf_counter() - t0
    for w in judged.warnings:
        typer.echo(f"balbot: warning: {w}", err=True)
    if junit is not None:
        write_file(junit, junit_xml(judged.gate, cfg.source, elapsed), option="--junit")
    if summary is not None:
        write_file(summary, markdown_summary(judged.gate, cfg.source, judged.changes, label), option="--summary")
    if report is not None:
        write_report_for(result, judged, report, baseline=base, baseline_label=label, option="--report")
    typer.echo(check_json(judged, label) if json_out else text_report(judged.gate, cfg.source))
    for run_ in result.runs:
        if run_.metrics.fell:
            typer.echo(f"balbot: scenario {run_.scenario}: the robot {run_.status}", err=True)
    return EXIT_OK if judged.passed else EXIT_FAILURE
