"""``balbot check``: the CI gate that refuses a worse gain set."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from ...errors import EXIT_FAILURE, EXIT_OK
from ..common import ConfigOption, JsonOption, fail, guarded, is_tty
from ..output import check_file_target, write_file

CHECK_FORMAT = "balbot-check/1"
"""Format tag of ``balbot check --json``."""

HELP = (
    "Check every \\[requirements] limit of the config: exit 0 when all hold, 1 when any fails (or a robot "
    "falls in a scenario), 2 on a usage or config error.\n\n"
    "Runs the same pipeline as `balbot report` (design, loop analysis, every scenario). With --baseline "
    "(an older config, or a saved `balbot check --json`) or --baseline-ref (the same config file at a git "
    "revision, e.g. origin/main) the \\[requirements.regression] limits are checked too and --summary shows "
    "what changed. --junit writes JUnit XML (one testcase per requirement), --summary Markdown for "
    "$GITHUB_STEP_SUMMARY or a merge-request comment, --report the HTML report of the same run."
)


def check(
    config: ConfigOption = None,
    baseline: Annotated[
        Path | None,
        typer.Option("--baseline", "-b", help="Older config (.toml) or saved `balbot check --json` to compare with."),
    ] = None,
    baseline_ref: Annotated[
        str | None,
        typer.Option("--baseline-ref", help="Git revision whose version of the --config file is the baseline."),
    ] = None,
    junit: Annotated[Path | None, typer.Option("--junit", help="Write JUnit XML here.")] = None,
    summary: Annotated[Path | None, typer.Option("--summary", help="Write a Markdown summary here.")] = None,
    report: Annotated[Path | None, typer.Option("--report", help="Also write the HTML report of this run.")] = None,
    json_out: JsonOption = False,
) -> None:
    def run() -> int:
        from ...config import load_config
        from ...gate.diff import summary_diff
        from ...gate.requirements import evaluate
        from ...pipeline import run_pipeline, summarize
        from ...present.checks import junit_xml, markdown_summary, text_report, verdict

        if baseline is not None and baseline_ref is not None:
            fail("give --baseline or --baseline-ref, not both")
        if baseline_ref is not None and config is None:
            fail("--baseline-ref needs --config: the file to read at that revision")
        for opt, p in (("--junit", junit), ("--summary", summary), ("--report", report)):
            check_file_target(opt, p)
        t0 = time.perf_counter()
        cfg = load_config(config)
        progress = (lambda stage: typer.echo(f"balbot: {stage} ...", err=True)) if is_tty() else None

        base_summary = None
        base_label = None
        if baseline is not None:
            from ...gate.baseline import load_baseline

            base_summary = load_baseline(baseline)
            base_label = str(baseline)
        elif baseline_ref is not None:
            from ...gate.baseline import summary_of_config_text
            from ...gate.revision import config_at_revision

            assert config is not None  # refused above without --config
            text, base_label, folder = config_at_revision(config, baseline_ref)
            base_summary = summary_of_config_text(text, base_label, folder, progress)

        # the report shows the root loci (they need python-control, ~1 s to import) and the ideal loop too
        result = run_pipeline(cfg, progress=progress, loci=report is not None, ideal=report is not None)
        summ = summarize(result)
        checks = evaluate(cfg.requirements, cfg.scenarios, summ, base_summary)
        ok = verdict(checks)
        changes = summary_diff(base_summary, summ) if base_summary is not None else None
        elapsed = time.perf_counter() - t0

        if junit is not None:
            write_file(junit, junit_xml(checks, cfg.source, elapsed), option="--junit")
        if summary is not None:
            write_file(summary, markdown_summary(checks, cfg.source, changes, base_label), option="--summary")
        if report is not None:
            from .report import write_report_for

            write_report_for(result, report, baseline=base_summary, baseline_label=base_label, option="--report")
        if json_out:
            data = {
                "format": CHECK_FORMAT,
                "verdict": "pass" if ok else "fail",
                "checks": [
                    {
                        "name": c.name,
                        "scope": c.scope,
                        "value": c.value,
                        "limit": c.limit,
                        "unit": c.unit,
                        "passed": c.passed,
                        "detail": c.detail,
                    }
                    for c in checks
                ],
                "baseline": base_label,
                "changes": None
                if changes is None
                else [
                    {"group": ch.group, "name": ch.name, "old": ch.old, "new": ch.new, "unit": ch.unit}
                    for ch in changes
                    if ch.changed
                ],
                "summary": summ,
            }
            typer.echo(json.dumps(_json_safe(data), indent=2, allow_nan=False))
        else:
            typer.echo(text_report(checks, cfg.source))
        for run_ in result.runs:
            if run_.metrics.fell:
                typer.echo(f"balbot: scenario {run_.scenario}: the robot {run_.status}", err=True)
        return EXIT_OK if ok else EXIT_FAILURE

    raise typer.Exit(guarded(run))


def _json_safe(obj):
    """Replace non-finite floats by None (JSON has no inf)."""
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj
