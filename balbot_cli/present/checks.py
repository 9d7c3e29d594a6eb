"""Outputs of ``balbot check``: terminal lines, JUnit XML and a Markdown summary.

Pure string builders over the evaluated :class:`~balbot_cli.requirements.Check`
tuple (and, with a baseline, the :func:`~balbot_cli.diff.summary_diff` changes).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

from ..gate.diff import Change
from ..gate.requirements import Check, fmt_value

__all__ = ["junit_xml", "markdown_summary", "text_report", "verdict"]


def verdict(checks: Sequence[Check]) -> bool:
    """True when every requirement holds (an empty set of checks holds)."""
    return all(c.passed for c in checks)


def _failed(checks: Sequence[Check]) -> list[Check]:
    return [c for c in checks if not c.passed]


def text_report(checks: Sequence[Check], source: str) -> str:
    """One line per requirement (value vs limit, PASS/FAIL), then the verdict."""
    width = max((len(c.label) for c in checks), default=10)
    lines = [f"balbot check: {source}"]
    for c in checks:
        status = "PASS" if c.passed else "FAIL"
        extra = f"  ({c.detail})" if c.detail and not c.passed else ""
        lines.append(f"  {status}  {c.label:<{width}}  {c.describe()}{extra}")
    failed = _failed(checks)
    if not checks:
        lines.append("verdict: PASS (no requirements configured)")
    elif failed:
        names = ", ".join(c.label for c in failed)
        lines.append(f"verdict: FAIL ({len(failed)} of {len(checks)} requirements failed: {names})")
    else:
        lines.append(f"verdict: PASS ({len(checks)} requirements hold)")
    return "\n".join(lines)


def _message(c: Check) -> str:
    text = f"{c.label}: {c.describe()} does not hold"
    return text + (f" ({c.detail})" if c.detail else "")


def junit_xml(checks: Sequence[Check], source: str, elapsed_s: float = 0.0) -> str:
    """JUnit XML: one testsuite per scope, one testcase per requirement.

    The layout (``testsuites > testsuite > testcase > failure``, with ``tests``,
    ``failures``, ``errors``, ``skipped`` and ``time`` counts) is the common subset
    read by GitHub, GitLab and Jenkins.
    """
    root = ET.Element(
        "testsuites",
        name="balbot check",
        tests=str(len(checks)),
        failures=str(len(_failed(checks))),
        errors="0",
        time=f"{elapsed_s:.3f}",
    )
    scopes: dict[str, list[Check]] = {}
    for c in checks:
        scopes.setdefault(c.scope, []).append(c)
    for scope, items in scopes.items():
        suite = ET.SubElement(
            root,
            "testsuite",
            name=f"balbot.{scope}",
            tests=str(len(items)),
            failures=str(len(_failed(items))),
            errors="0",
            skipped="0",
            time="0.000",
        )
        ET.SubElement(ET.SubElement(suite, "properties"), "property", name="config", value=source)
        for c in items:
            case = ET.SubElement(suite, "testcase", classname=f"balbot.{scope}", name=c.name, time="0.000")
            if not c.passed:
                fail = ET.SubElement(case, "failure", message=_message(c), type="RequirementFailed")
                fail.text = f"value {fmt_value(c.value, c.unit)}, limit {fmt_value(c.limit, c.unit)}"
            else:
                out = ET.SubElement(case, "system-out")
                out.text = c.describe()
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _md(text: object) -> str:
    return str(text).replace("|", "\\|")


def _fmt_change_value(v: object, unit: str) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool) or isinstance(v, str):
        return str(v)
    return fmt_value(float(v), unit)  # type: ignore[arg-type]  # a number here


def markdown_summary(
    checks: Sequence[Check],
    source: str,
    changes: Sequence[Change] | None = None,
    baseline_label: str | None = None,
) -> str:
    """Markdown for ``$GITHUB_STEP_SUMMARY`` or a merge-request comment.

    The verdict, the requirement table and, with a baseline, the table of what changed
    (only the figures that changed; gains first).
    """
    ok = verdict(checks)
    failed = _failed(checks)
    head = "✅ PASS" if ok else "❌ FAIL"
    lines = [f"## balbot check: {head}", "", f"Config: `{_md(source)}`"]
    if baseline_label:
        lines.append(f"Baseline: `{_md(baseline_label)}`")
    lines.append("")
    if failed:
        lines.append(
            f"**{len(failed)} of {len(checks)} requirements failed:** " + ", ".join(f"`{_md(c.label)}`" for c in failed)
        )
        lines.append("")
    lines += ["| | requirement | scope | value | limit |", "|---|---|---|---|---|"]
    for c in checks:
        mark = "✅" if c.passed else "❌"
        lines.append(
            f"| {mark} | {_md(c.name)} | {_md(c.scope)} | {_md(fmt_value(c.value, c.unit))} | "
            f"{_md(c.op)} {_md(fmt_value(c.limit, c.unit))} |"
        )
    if changes is not None:
        moved = [ch for ch in changes if ch.changed]
        lines += ["", "### Changes against the baseline", ""]
        if not moved:
            lines.append("No figure changed.")
        else:
            lines += ["| group | figure | baseline | now | change |", "|---|---|---|---|---|"]
            for ch in moved:
                delta = ch.delta
                dtext = "" if delta is None else f"{delta:+.4g}" + (f" {ch.unit}" if ch.unit else "")
                lines.append(
                    f"| {_md(ch.group)} | {_md(ch.name)} | {_md(_fmt_change_value(ch.old, ch.unit))} | "
                    f"{_md(_fmt_change_value(ch.new, ch.unit))} | {_md(dtext)} |"
                )
    return "\n".join(lines) + "\n"
