"""Outputs of ``balbot check``: terminal lines, JUnit XML and a Markdown summary.

Pure string builders over a :class:`~balbot_cli.gate.requirements.GateResult` (and,
with a baseline, the :func:`~balbot_cli.gate.diff.summary_diff` changes). Every output
lists the same things: each requirement with its value, relation and limit; every
limit the pull request loosened and every scenario it redefined (and whether the user
accepted that); and, when the config has no ``[requirements]``, that the defaults
applied. :func:`error_junit_xml` and :func:`error_markdown` state a config error, so the
CI steps that publish these files show why the gate did not run.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence

from ..gate.check import Check, GateResult, fmt_value
from ..gate.diff import Change
from ..gate.verdict import Verdict
from ..numfmt import fmt_num

__all__ = [
    "CHECK_FORMAT",
    "check_json",
    "error_junit_xml",
    "error_markdown",
    "junit_xml",
    "markdown_summary",
    "text_report",
    "verdict",
    "verdict_line",
]

CHECK_FORMAT = "balbot-check/1"
"""Format tag of ``balbot check --json``."""

DEFAULTS_NOTE = (
    "no [requirements] in the config: the documented defaults apply (stable loops, |GM| >= 6 dB up and down, "
    "PM >= 35 deg, delay margin >= 20 ms, peak |S|, |T| <= 6 dB, time-scale separation >= 3, no fall)"
)


def verdict(checks: Sequence[Check]) -> bool:
    """True when every requirement holds (an empty set of checks holds)."""
    return all(c.passed for c in checks)


def _weakened_lines(gate: GateResult) -> list[str]:
    lines = [lo.describe() for lo in gate.loosened] + [ch.describe() for ch in gate.changed_scenarios]
    return lines


def verdict_line(gate: GateResult) -> str:
    """The one-line verdict."""
    checks = gate.checks
    failed = gate.failed
    parts = []
    if failed:
        parts.append(f"{len(failed)} of {len(checks)} requirements failed: " + ", ".join(c.label for c in failed))
    if gate.gate_weakened:
        n = len(gate.loosened) + len(gate.changed_scenarios)
        what = f"the pull request weakens the gate in {n} place{'s' if n != 1 else ''}"
        parts.append(what + (" (accepted with --accept-loosened)" if gate.accepted else " (see above)"))
    if gate.passed:
        head = f"verdict: PASS ({len(checks)} requirements hold"
        if gate.gate_weakened:
            head += "; " + parts[-1]
        return head + ")"
    return "verdict: FAIL (" + "; ".join(parts) + ")"


def text_report(gate: GateResult, source: str) -> str:
    """One line per requirement (value vs limit, PASS/FAIL), what was loosened, the verdict."""
    checks = gate.checks
    width = max((len(c.label) for c in checks), default=10)
    lines = [f"balbot check: {source}"]
    if gate.defaulted:
        lines.append(f"  note: {DEFAULTS_NOTE}")
    for c in checks:
        status = "PASS" if c.passed else "FAIL"
        extra = f"  ({c.detail})" if c.detail and c.measured and not c.passed else ""
        lines.append(f"  {status}  {c.label:<{width}}  {c.describe()}{extra}")
    weak = _weakened_lines(gate)
    if weak:
        tag = "ACCEPTED" if gate.accepted else "FAIL"
        lines.append("the pull request weakens the gate:")
        lines += [f"  {tag}  {w}" for w in weak]
        if not gate.accepted:
            lines.append("  (the baseline's limits were applied; pass --accept-loosened to accept these changes)")
        else:
            lines.append("  (accepted with --accept-loosened: the config's own limits were applied)")
    lines.append(verdict_line(gate))
    return "\n".join(lines)


def _message(c: Check) -> str:
    if not c.measured:
        return f"{c.label}: {c.detail}"
    text = f"{c.label}: {c.describe()} does not hold"
    return text + (f" ({c.detail})" if c.detail else "")


def _root(tests: int, failures: int, errors: int, elapsed_s: float) -> ET.Element:
    return ET.Element(
        "testsuites",
        name="balbot check",
        tests=str(tests),
        failures=str(failures),
        errors=str(errors),
        time=f"{elapsed_s:.3f}",
    )


def _suite(root: ET.Element, name: str, tests: int, failures: int, errors: int, source: str) -> ET.Element:
    suite = ET.SubElement(
        root,
        "testsuite",
        name=name,
        tests=str(tests),
        failures=str(failures),
        errors=str(errors),
        skipped="0",
        time="0.000",
    )
    ET.SubElement(ET.SubElement(suite, "properties"), "property", name="config", value=source)
    return suite


def _xml(root: ET.Element) -> str:
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def junit_xml(gate: GateResult, source: str, elapsed_s: float = 0.0) -> str:
    """JUnit XML: one testsuite per scope, one testcase per requirement, and a
    ``balbot.gate`` suite with one testcase per loosened limit or redefined scenario.

    The layout (``testsuites > testsuite > testcase > failure``, with ``tests``,
    ``failures``, ``errors``, ``skipped`` and ``time`` counts) is the common subset
    read by GitHub, GitLab and Jenkins.
    """
    checks = gate.checks
    weak = _weakened_lines(gate)
    weak_fail = 0 if gate.accepted else len(weak)
    failed = [c for c in checks if not c.passed]
    root = _root(len(checks) + len(weak), len(failed) + weak_fail, 0, elapsed_s)
    scopes: dict[str, list[Check]] = {}
    for c in checks:
        scopes.setdefault(c.scope, []).append(c)
    for scope, items in scopes.items():
        suite = _suite(root, f"balbot.{scope}", len(items), sum(not c.passed for c in items), 0, source)
        for c in items:
            case = ET.SubElement(suite, "testcase", classname=f"balbot.{scope}", name=c.name, time="0.000")
            if not c.passed:
                fail = ET.SubElement(case, "failure", message=_message(c), type="RequirementFailed")
                fail.text = (
                    c.detail
                    if not c.measured
                    else f"value {fmt_value(c.value, c.unit)}, limit {c.relation} {fmt_value(c.limit, c.unit)}"
                )
            else:
                out = ET.SubElement(case, "system-out")
                out.text = c.describe()
    if weak or gate.defaulted:
        suite = _suite(root, "balbot.gate", len(weak), weak_fail, 0, source)
        if gate.defaulted:
            ET.SubElement(suite, "system-out").text = DEFAULTS_NOTE
        for i, w in enumerate(weak):
            case = ET.SubElement(suite, "testcase", classname="balbot.gate", name=f"gate_not_weakened.{i + 1}")
            if gate.accepted:
                ET.SubElement(case, "system-out").text = f"accepted with --accept-loosened: {w}"
            else:
                fail = ET.SubElement(case, "failure", message=w, type="GateWeakened")
                fail.text = "the baseline's limit was applied; pass --accept-loosened to accept this change"
    return _xml(root)


def error_junit_xml(message: str, source: str) -> str:
    """JUnit XML for a run that could not be checked: one ``error`` testcase."""
    root = _root(1, 0, 1, 0.0)
    suite = _suite(root, "balbot.config", 1, 0, 1, source)
    case = ET.SubElement(suite, "testcase", classname="balbot.config", name="config_is_valid", time="0.000")
    err = ET.SubElement(case, "error", message=message, type="ConfigError")
    err.text = message
    return _xml(root)


def _md(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _fmt_change_value(v: object, unit: str) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool) or isinstance(v, str):
        return str(v)
    return fmt_value(float(v), unit)  # type: ignore[arg-type]


_MARK = {"better": "🟢 better", "worse": "🔴 worse", "changed": "changed", "unchanged": "unchanged"}


def markdown_summary(
    gate: GateResult,
    source: str,
    changes: Sequence[Change] | None = None,
    baseline_label: str | None = None,
) -> str:
    """Markdown for ``$GITHUB_STEP_SUMMARY`` or a merge-request comment.

    The verdict, what the pull request loosened, the requirement table and, with a
    baseline, the table of what changed (better or worse by the figure's direction).
    """
    checks = gate.checks
    failed = gate.failed
    head = "✅ PASS" if gate.passed else "❌ FAIL"
    lines = [f"## balbot check: {head}", "", f"Config: `{_md(source)}`"]
    if baseline_label:
        lines.append(f"Baseline: `{_md(baseline_label)}`")
    lines.append("")
    if gate.defaulted:
        lines += [f"> **Note:** {_md(DEFAULTS_NOTE)}", ""]
    if failed:
        lines.append(
            f"**{len(failed)} of {len(checks)} requirements failed:** " + ", ".join(f"`{_md(c.label)}`" for c in failed)
        )
        lines.append("")
    weak = _weakened_lines(gate)
    if weak:
        if gate.accepted:
            lines.append("### ⚠️ The pull request weakens the gate (accepted with `--accept-loosened`)")
        else:
            lines.append("### ❌ The pull request weakens the gate")
        lines.append("")
        lines += [f"- {_md(w)}" for w in weak]
        if not gate.accepted:
            lines += ["", "The baseline's limits were applied. Pass `--accept-loosened` to accept these changes."]
        lines.append("")
    lines += ["| | requirement | scope | value | limit |", "|---|---|---|---|---|"]
    for c in checks:
        mark = "✅" if c.passed else "❌"
        value = fmt_value(c.value, c.unit) if c.measured else c.detail
        if c.relation == "|x| >=" and c.measured:
            value = f"|{value}|"
        lim = f"{c.relation.replace('|x| ', '')} {fmt_value(c.limit, c.unit)}"
        lines.append(f"| {mark} | {_md(c.name)} | {_md(c.scope)} | {_md(value)} | {_md(lim)} |")
    if changes is not None:
        moved = [ch for ch in changes if ch.changed]
        lines += ["", "### Changes against the baseline", ""]
        if not moved:
            lines.append("No figure changed.")
        else:
            lines += ["| group | figure | baseline | now | change | |", "|---|---|---|---|---|---|"]
            for ch in moved:
                delta = ch.delta
                dtext = (
                    ""
                    if delta is None
                    else ("+" if delta > 0 else "") + fmt_num(delta) + (f" {ch.unit}" if ch.unit else "")
                )
                lines.append(
                    f"| {_md(ch.group)} | {_md(ch.name)} | {_md(_fmt_change_value(ch.old, ch.unit))} | "
                    f"{_md(_fmt_change_value(ch.new, ch.unit))} | {_md(dtext)} | {_MARK[ch.verdict]} |"
                )
    return "\n".join(lines) + "\n"


def error_markdown(message: str, source: str) -> str:
    """Markdown for a run that could not be checked (a config or usage error)."""
    return (
        "## balbot check: ❌ ERROR\n\n"
        f"Config: `{_md(source)}`\n\n"
        "The gate could not run: the config (or an option) is invalid.\n\n"
        f"```\n{message}\n```\n"
    )


def check_json(judged: Verdict, baseline_label: str | None = None) -> str:
    """``balbot check --json``: the verdict, every check, what was loosened, what changed, the summary."""
    gate, changes = judged.gate, judged.changes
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
        "baseline": baseline_label,
        "changes": None
        if changes is None
        else [
            {"group": ch.group, "name": ch.name, "old": ch.old, "new": ch.new, "unit": ch.unit, "verdict": ch.verdict}
            for ch in changes
            if ch.changed
        ],
        "summary": judged.summary.to_json(),
    }
    return json.dumps(_json_safe(data), indent=2, allow_nan=False)


def _json_safe(obj: object) -> object:
    """Replace non-finite floats by None (JSON has no inf)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj
