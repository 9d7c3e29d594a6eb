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
from dataclasses import dataclass

from ..gate.check import Check, GateResult, fmt_value
from ..gate.diff import Change
from ..gate.verdict import Verdict
from ..numfmt import NOT_APPLICABLE, fmt_margin, fmt_num
from ..pipeline.summary_types import LOOPS

__all__ = [
    "CHECK_FORMAT",
    "GateSection",
    "check_json",
    "error_junit_xml",
    "error_markdown",
    "fmt_change",
    "gate_changes",
    "gate_sections",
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


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' if n != 1 else ''}"


def _and(parts: Sequence[str]) -> str:
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def gate_changes(gate: GateResult) -> str:
    """What the pull request changed in the gate itself, in words ("" when nothing):
    ``the pull request loosens 2 limits and redefines 1 scenario``."""
    parts = []
    if n := len(gate.loosened_limits):
        parts.append(f"loosens {_plural(n, 'limit')}")
    if n := len(gate.removed_scenarios):
        parts.append(f"removes {_plural(n, 'scenario')}")
    if n := len(gate.changed_scenarios):
        parts.append(f"redefines {_plural(n, 'scenario')}")
    return "the pull request " + _and(parts) if parts else ""


@dataclass(frozen=True, kw_only=True)
class GateSection:
    """One kind of change of the gate against the baseline, as every output lists it.

    Attributes
    ----------
    kind : str
        ``loosened`` (limits loosened or removed, scenarios removed) or ``redefined``.
    heading : str
        What the lines are, and whether they were accepted.
    lines : tuple of str
        One line per change (what changed, and the value the gate applies).
    note : str
        What the gate did with them, and how to accept them.
    cases : tuple of str
        The JUnit testcase of each line, named by what it checks (stable across runs).
    """

    kind: str
    heading: str
    lines: tuple[str, ...]
    note: str
    cases: tuple[str, ...]


def gate_sections(gate: GateResult) -> tuple[GateSection, ...]:
    """The loosened limits and the redefined scenarios against the baseline, each with its note.

    A loosened limit is judged at the baseline's value unless accepted; a redefined
    scenario (changed reference, options, waypoints, start or duration) is another
    experiment: nothing of the baseline's is applied to it, its regression checks are
    not run, and it fails the gate until accepted.
    """
    accepted = " (accepted with --accept-loosened)" if gate.accepted else ""
    out = []
    if gate.loosened:
        note = (
            "accepted with --accept-loosened: the config's own limits are applied"
            if gate.accepted
            else "the baseline's limits are applied; pass --accept-loosened to accept these changes "
            "(the config's own limits are then applied)"
        )
        cases = tuple(
            f"not_removed: {lo.key}" if lo.what == "scenario removed" else f"not_loosened: {lo.key}"
            for lo in gate.loosened
        )
        lines = tuple(lo.describe() for lo in gate.loosened)
        out.append(GateSection(kind="loosened", heading="loosened against the baseline" + accepted,
                               lines=lines, note=note, cases=cases))  # fmt: skip
    if gate.changed_scenarios:
        note = (
            "accepted with --accept-loosened: judged by the config's requirements"
            if gate.accepted
            else "a redefined scenario fails the gate until it is accepted: pass --accept-loosened"
        )
        out.append(
            GateSection(
                kind="redefined",
                heading="scenarios redefined against the baseline" + accepted,
                lines=tuple(ch.describe() for ch in gate.changed_scenarios),
                note=note,
                cases=tuple(f"not_redefined: scenarios.{ch.name}" for ch in gate.changed_scenarios),
            )
        )
    return tuple(out)


def verdict_line(gate: GateResult) -> str:
    """The one-line verdict."""
    checks = gate.checks
    failed = gate.failed
    parts = []
    if failed:
        parts.append(f"{len(failed)} of {len(checks)} requirements failed: " + ", ".join(c.label for c in failed))
    if gate.gate_weakened:
        parts.append(gate_changes(gate) + (" (accepted with --accept-loosened)" if gate.accepted else " (see above)"))
    if gate.passed:
        head = f"verdict: PASS ({len(checks)} requirements hold"
        if gate.gate_weakened:
            head += "; " + parts[-1]
        return head + ")"
    return "verdict: FAIL (" + "; ".join(parts) + ")"


def text_report(gate: GateResult, source: str) -> str:
    """One line per requirement (value vs limit, PASS/FAIL), what was loosened or redefined, the verdict."""
    checks = gate.checks
    width = max((len(c.label) for c in checks), default=10)
    lines = [f"balbot check: {source}"]
    if gate.defaulted:
        lines.append(f"  note: {DEFAULTS_NOTE}")
    for c in checks:
        status = "PASS" if c.passed else "FAIL"
        extra = f"  ({c.detail})" if c.detail and c.measured and not c.passed else ""
        lines.append(f"  {status}  {c.label:<{width}}  {c.describe()}{extra}")
    tag = "ACCEPTED" if gate.accepted else "FAIL"
    for section in gate_sections(gate):
        lines.append(f"{section.heading}:")
        lines += [f"  {tag}  {w}" for w in section.lines]
        lines.append(f"  ({section.note})")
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
    ``balbot.gate`` suite with one testcase per loosened limit, removed or redefined
    scenario, named by what it checks (``not_loosened: min_disk_margin``,
    ``not_redefined: scenarios.path``), so a case keeps its meaning between runs.

    The layout (``testsuites > testsuite > testcase > failure``, with ``tests``,
    ``failures``, ``errors``, ``skipped`` and ``time`` counts) is the common subset
    read by GitHub, GitLab and Jenkins.
    """
    checks = gate.checks
    weak = [w for section in gate_sections(gate) for w in section.lines]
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
                    else f"value {c.shown_value()}, limit {c.relation} {fmt_value(c.limit, c.unit)}"
                )
            else:
                out = ET.SubElement(case, "system-out")
                out.text = c.describe()
    sections = gate_sections(gate)
    if sections or gate.defaulted:
        suite = _suite(root, "balbot.gate", len(weak), weak_fail, 0, source)
        if gate.defaulted:
            ET.SubElement(suite, "system-out").text = DEFAULTS_NOTE
        for section in sections:
            for name, w in zip(section.cases, section.lines, strict=True):
                case = ET.SubElement(suite, "testcase", classname="balbot.gate", name=name, time="0.000")
                if gate.accepted:
                    ET.SubElement(case, "system-out").text = f"{w} ({section.note})"
                else:
                    kind = "GateLoosened" if section.kind == "loosened" else "ScenarioRedefined"
                    fail = ET.SubElement(case, "failure", message=w, type=kind)
                    fail.text = section.note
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


def fmt_change(value: object, change: Change, *, unit: bool = True) -> str:
    """One side of a compared figure or setting, for a reader (the summary's and the report's rule).

    ``None`` reads as what it means there: a setting not set, a margin that does not
    exist (infinite: ``fmt_margin``, ``-∞`` for a lower gain margin), a run that never
    settled, else not applicable; ``"unstable"`` (a loop without margins) as it is.
    """
    if value is None:
        if change.group == "config":
            return "not set"
        f = change.figure
        if f is not None and f.key == "settling_time":
            return "never"
        if change.group in LOOPS and f is not None:
            return fmt_margin(None, change.unit if unit else "", toward_zero=f.worse == "toward_zero")
        return NOT_APPLICABLE
    if isinstance(value, bool):
        return ("true" if value else "false") if change.group == "config" else ("yes" if value else "no")
    if isinstance(value, str):
        return value
    return fmt_value(float(value), change.unit) if unit else fmt_num(value)  # type: ignore[arg-type]


_MARK = {"better": "🟢 better", "worse": "🔴 worse", "changed": "changed", "unchanged": "unchanged"}


def _md_rows(checks: Sequence[Check]) -> list[str]:
    lines = ["| | requirement | scope | value | limit |", "|---|---|---|---|---|"]
    for c in checks:
        mark = "✅" if c.passed else "❌"
        value = c.shown_value() if c.measured else c.detail
        if c.relation == "|x| >=" and c.measured:
            value = f"|{value}|"
        lim = f"{c.relation.replace('|x| ', '')} {fmt_value(c.limit, c.unit)}"
        lines.append(f"| {mark} | {_md(c.name)} | {_md(c.scope)} | {_md(value)} | {_md(lim)} |")
    return lines


def markdown_summary(
    gate: GateResult,
    source: str,
    changes: Sequence[Change] | None = None,
    baseline_label: str | None = None,
) -> str:
    """Markdown for ``$GITHUB_STEP_SUMMARY`` or a merge-request comment.

    What a reviewer needs first comes first: the verdict, the requirements that fail,
    what the pull request loosened or redefined against the baseline, the figures that
    changed (better or worse by the figure's direction); then the requirements that hold,
    collapsed (``<details>``).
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
        lines += [f"### ❌ {len(failed)} of {len(checks)} requirements failed", ""]
        lines += _md_rows(failed)
        lines.append("")
    for section in gate_sections(gate):
        mark = "⚠️" if gate.accepted else "❌"
        title = section.heading.replace("--accept-loosened", "`--accept-loosened`")
        lines += [f"### {mark} {title[0].upper()}{title[1:]}", ""]
        lines += [f"- {_md(w)}" for w in section.lines]
        note = section.note.replace("--accept-loosened", "`--accept-loosened`")
        lines += ["", f"{note[0].upper()}{note[1:]}.", ""]
    if changes is not None:
        moved = [ch for ch in changes if ch.changed]
        lines += ["### Changes against the baseline", ""]
        if not moved:
            lines.append(f"No figure changed ({len(changes)} compared).")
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
                    f"| {_md(ch.group)} | {_md(ch.name)} | {_md(fmt_change(ch.old, ch))} | "
                    f"{_md(fmt_change(ch.new, ch))} | {_md(dtext)} | {_MARK[ch.verdict]} |"
                )
            lines.append("")
            lines.append(f"{len(changes) - len(moved)} other compared figures and settings are unchanged.")
        lines.append("")
    passing = [c for c in checks if c.passed]
    if passing:
        what = "requirement holds" if len(passing) == 1 else "requirements hold"
        lines += ["<details>", f"<summary>✅ {len(passing)} {what}</summary>", ""]
        lines += _md_rows(passing)
        lines += ["", "</details>"]
    while lines and lines[-1] == "":
        lines.pop()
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
