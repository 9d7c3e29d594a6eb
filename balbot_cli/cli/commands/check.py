"""``balbot check``: the CI gate that refuses a worse gain set."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from ...errors import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, BalbotError
from ..common import ConfigOption, JsonOption, StageProgress, fail, guarded, import_numerics
from ..output import check_file_target, write_file

CHECK_FORMAT = "balbot-check/1"
"""Format tag of ``balbot check --json``."""

HELP = (
    "Check every \\[requirements] limit of the config: exit 0 when all hold, 1 when any fails (or a robot "
    "falls in a scenario, or the pull request weakens the gate), 2 on a usage or config error.\n\n"
    "Runs the same pipeline as `balbot report` (design, loop analysis, every scenario). A config without "
    "\\[requirements] is held to documented defaults. With --baseline (an older config, or a saved "
    "`balbot check --json`) or --baseline-ref (the same config file, and every data file it names, at a git "
    "revision, e.g. origin/main) the stricter of the baseline's and the config's limit applies for every "
    "limit, every limit the config loosens (or removes) and every scenario it redefines or removes is listed "
    "and fails the check unless --accept-loosened is given, and the \\[requirements.regression] limits are "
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
            help="Accept limits the config loosens against the baseline and scenarios it redefines "
            "(listed and recorded in every output); without it they fail the check.",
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
            if exc.exit_code == EXIT_USAGE:
                _write_error_outputs(str(exc).replace("\n", " "), source, junit, summary)
            raise

    raise typer.Exit(guarded(run, progress="check"))


def _write_error_outputs(message: str, source: str, junit: Path | None, summary: Path | None) -> None:
    """On a config error, JUnit and Markdown files that say so (the CI steps show them)."""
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
    from ...config import load_config
    from ...gate.verdict import verdict
    from ...pipeline import run_pipeline
    from ...present.checks import junit_xml, markdown_summary, text_report

    t0 = time.perf_counter()
    cfg = load_config(config)
    progress = bar.stage if bar is not None else None
    tick = bar.tick if bar is not None else None

    base_summary = None
    base_label = None
    if baseline is not None:
        from ...gate.baseline import load_baseline

        base_summary = load_baseline(baseline)
        base_label = str(baseline)
    elif baseline_ref is not None:
        from ...gate.baseline import summary_of_config_text
        from ...gate.revision import config_at_revision

        assert config is not None
        text, base_label, folder, read_file = config_at_revision(config, baseline_ref)
        base_summary = summary_of_config_text(text, base_label, folder, progress, read_file)

    # the report shows the root loci (they need python-control, ~1 s to import) and the ideal loop too
    result = run_pipeline(cfg, progress=progress, tick=tick, loci=report is not None, ideal=report is not None)
    # with --report, the [uncertainty] sweep the report shows is the one the gate judges
    judged = verdict(
        result, base_summary, accept_loosened=accept_loosened, show_robustness=report is not None, progress=progress
    )
    gate, summ, changes = judged.gate, judged.summary, judged.changes
    elapsed = time.perf_counter() - t0

    if junit is not None:
        write_file(junit, junit_xml(gate, cfg.source, elapsed), option="--junit")
    if summary is not None:
        write_file(summary, markdown_summary(gate, cfg.source, changes, base_label), option="--summary")
    if report is not None:
        from .report import write_report_for

        write_report_for(result, judged, report, baseline=base_summary, baseline_label=base_label, option="--report")
    if json_out:
        data = {
            "format": CHECK_FORMAT,
            "verdict": "pass" if gate.passed else "fail",
            "checks": [
                {
                    "name": c.name,
                    "scope": c.scope,
                    "value": c.value,
                    "limit": c.limit,
                    "unit": c.unit,
                    "relation": c.relation,
                    "passed": c.passed,
                    "measured": c.measured,
                    "detail": c.detail,
                }
                for c in gate.checks
            ],
            "requirements_defaulted": gate.defaulted,
            "loosened": [
                {"key": lo.key, "baseline": lo.baseline, "now": lo.candidate, "applied": lo.applied, "what": lo.what}
                for lo in gate.loosened
            ],
            "changed_scenarios": [{"name": ch.name, "fields": list(ch.fields)} for ch in gate.changed_scenarios],
            "accepted_loosened": gate.accepted,
            "baseline": base_label,
            "changes": None
            if changes is None
            else [
                {
                    "group": ch.group,
                    "name": ch.name,
                    "old": ch.old,
                    "new": ch.new,
                    "unit": ch.unit,
                    "verdict": ch.verdict,
                }
                for ch in changes
                if ch.changed
            ],
            "summary": summ.to_json(),
        }
        typer.echo(json.dumps(_json_safe(data), indent=2, allow_nan=False))
    else:
        typer.echo(text_report(gate, cfg.source))
    for run_ in result.runs:
        if run_.metrics.fell:
            typer.echo(f"balbot: scenario {run_.scenario}: the robot {run_.status}", err=True)
    return EXIT_OK if gate.passed else EXIT_FAILURE


def _json_safe(obj: Any) -> Any:
    """Replace non-finite floats by None (JSON has no inf)."""
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj
