"""The report's verdict (every requirement and the gate) and its "what changed" section."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..gate.check import GateResult
from ..gate.diff import Change
from ..numfmt import INFINITE, NOT_APPLICABLE, fmt_num
from ..pipeline.summary_types import Summary
from .checks import gate_changes, gate_sections
from .report_common import cell

__all__ = ["changes_section", "verdict_line", "verdict_section"]


_OPS = {">=": "\u2265", "<=": "\u2264", "<": "<", "|x| >=": "|x| \u2265"}


def verdict_section(gate: GateResult) -> dict[str, Any]:
    """The verdict section: the headline and one row per requirement checked."""
    checks = gate.checks
    failed = gate.failed
    rows = []
    for i, c in enumerate(checks):
        rows.append(
            {
                "scope": c.scope,
                "name": c.name,
                "value": cell(f"check.{i}.value", c.value)
                if c.measured
                else {"key": f"check.{i}.value", "text": NOT_APPLICABLE},
                "op": _OPS[c.relation],
                "limit": cell(f"check.{i}.limit", c.limit),
                "unit": c.unit,
                "passed": c.passed,
                "status": "pass" if c.passed else "FAIL",
                "detail": c.detail,
            }
        )
    if not checks:
        headline = "PASS: no requirements configured"
    elif not gate.passed:
        parts = []
        if failed:
            parts.append(f"{len(failed)} of {len(checks)} requirements fail")
        if gate.gate_weakened and not gate.accepted:
            parts.append(gate_changes(gate).replace("the pull request", "the config") + " against the baseline")
        headline = "FAIL: " + "; ".join(parts)
    else:
        headline = f"PASS: all {len(checks)} requirements hold"
    sections = [
        {"heading": sec.heading, "lines": list(sec.lines), "note": sec.note, "kind": sec.kind}
        for sec in gate_sections(gate)
    ]
    return {
        "passed": gate.passed,
        "headline": headline,
        "count": len(checks),
        "failed": [c.label for c in failed],
        "rows": rows,
        "defaulted": gate.defaulted,
        "against_baseline": sections,
        "accepted": gate.accepted,
    }


def verdict_line(gate: GateResult) -> str:
    """The one-line verdict printed after the report's path."""
    from .checks import verdict_line as line

    return line(gate)


_GROUP_TITLES = {
    "gains": "gains",
    "poles": "tilt/velocity poles",
    "tilt_loop": "tilt/velocity loop margins",
    "yaw_loop": "yaw loop margins",
}


def _fmt_change(value: Any, group: str, name: str) -> str:
    if value is None:
        if group in ("tilt_loop", "yaw_loop"):
            return INFINITE
        return "never" if name == "settling_time" else NOT_APPLICABLE
    if isinstance(value, str):
        return value
    return fmt_num(value)


def changes_section(changes: Sequence[Change], baseline: Summary, label: str) -> dict[str, Any]:
    """The "what changed" section: every compared figure against the baseline, by group."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for i, ch in enumerate(changes):
        delta = ch.delta
        if delta is None or not ch.changed:
            dtext = ""
        else:
            dtext = ("+" if delta > 0 else "") + fmt_num(delta)
        groups.setdefault(ch.group, []).append(
            {
                "name": ch.name,
                "old": {"key": f"change.{i}.old", "text": _fmt_change(ch.old, ch.group, ch.name)},
                "new": {"key": f"change.{i}.new", "text": _fmt_change(ch.new, ch.group, ch.name)},
                "delta": dtext,
                "unit": ch.unit,
                "changed": ch.changed,
                "verdict": ch.verdict,
            }
        )
    n_changed = sum(1 for ch in changes if ch.changed)
    bconf = baseline.config
    return {
        "label": label,
        "source": "unknown" if bconf is None else bconf.source,
        "sha256": "unknown" if bconf is None else bconf.sha256,
        "version": baseline.balbot_version or "unknown",
        "headline": f"{n_changed} of {len(changes)} compared figures changed",
        "changed": n_changed,
        "groups": [
            {"title": _GROUP_TITLES.get(g, g.replace("scenario:", "scenario ")), "rows": rows}
            for g, rows in groups.items()
        ],
    }
