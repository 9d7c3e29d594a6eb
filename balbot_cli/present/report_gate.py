"""The report's verdict (every requirement and the gate) and its "what changed" section."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..gate.check import GateResult
from ..gate.diff import Change
from ..numfmt import NOT_APPLICABLE, fmt_num
from ..pipeline.summary_types import Summary
from .checks import fmt_change, gate_changes, gate_sections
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
    "config": "config settings that changed",
    "gains": "gains",
    "poles": "tilt/velocity poles",
    "tilt_loop": "tilt/velocity loop margins",
    "yaw_loop": "yaw loop margins",
}


def changes_section(changes: Sequence[Change], baseline: Summary, label: str) -> dict[str, Any]:
    """The "what changed" section: every compared figure against the baseline, by group, and
    the config settings that changed (the unchanged ones are counted, not listed)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    same_settings = sum(1 for ch in changes if ch.group == "config" and not ch.changed)
    for i, ch in enumerate(changes):
        if ch.group == "config" and not ch.changed:
            continue
        delta = ch.delta
        if delta is None or not ch.changed:
            dtext = ""
        else:
            dtext = ("+" if delta > 0 else "") + fmt_num(delta)
        groups.setdefault(ch.group, []).append(
            {
                "name": ch.name,
                "old": {"key": f"change.{i}.old", "text": fmt_change(ch.old, ch, unit=False)},
                "new": {"key": f"change.{i}.new", "text": fmt_change(ch.new, ch, unit=False)},
                "delta": dtext,
                "unit": ch.unit,
                "changed": ch.changed,
                "verdict": ch.verdict,
            }
        )
    figures = [ch for ch in changes if ch.group != "config"]
    n_changed = sum(1 for ch in figures if ch.changed)
    n_settings = sum(1 for ch in changes if ch.group == "config" and ch.changed)
    bconf = baseline.config
    return {
        "label": label,
        "source": "unknown" if bconf is None else bconf.source,
        "sha256": "unknown" if bconf is None else bconf.sha256,
        "version": baseline.balbot_version or "unknown",
        "headline": f"{n_changed} of {len(figures)} compared figures changed"
        + (f", {n_settings} config setting{'s' if n_settings != 1 else ''} changed" if n_settings else ""),
        "changed": n_changed,
        "groups": [
            {"title": _GROUP_TITLES.get(g, g.replace("scenario:", "scenario ")), "rows": rows}
            for g, rows in groups.items()
        ],
        "settings_unchanged": same_settings,
    }
