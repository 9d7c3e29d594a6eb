"""The outputs of ``balbot tune``: the search's result as JSON (format :data:`TUNE_FORMAT`) and as text."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..tune.rank import Evaluation
from ..tune.search import TuneResult

__all__ = ["TUNE_FORMAT", "binding", "poles_text", "result_json", "result_text", "timings_text"]


TUNE_FORMAT = "balbot-tune/1"
"""Format tag of ``balbot tune --json``."""


def _gain_rows(ev: Evaluation) -> dict[str, Any]:
    g = ev.gains
    c = ev.candidate
    o = c.outer
    return {
        "k10": None if g is None else g.k10,
        "k11": None if g is None else g.k11,
        "k20": None if g is None else g.k20,
        "poles": None if c.poles is None else [[complex(z).real, complex(z).imag] for z in c.poles],
        "yaw_k": c.yaw_k,
        "a1": o.a1,
        "a2": o.a2,
        "a3": o.a3,
        "a0": o.a0,
        "d0": o.d0,
    }


def _check_dict(c: Any) -> dict[str, Any]:
    v = c.value
    return {
        "label": c.label,
        "value": None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v,
        "limit": c.limit,
        "unit": c.unit,
        "passed": c.passed,
    }


def binding(ev: Evaluation, within: float = 0.05) -> list[Any]:
    """The checks of ``ev`` within ``within`` (relative) of their limit, tightest first (at least one)."""
    rows = []
    for c in ev.all_checks:
        if c.value is None or not c.passed or isinstance(c.value, bool):
            continue
        slack = abs(c.value - c.limit) / max(abs(c.limit), 1e-9)
        rows.append((slack, c))
    rows.sort(key=lambda r: r[0])
    close = [c for s, c in rows if s <= within]
    return close or [c for _, c in rows[:1]]


def result_json(result: TuneResult, written: Path | None = None) -> str:
    """The outcome as one JSON object (format :data:`TUNE_FORMAT`)."""

    def ev_dict(ev: Evaluation) -> dict[str, Any]:
        return {
            **_gain_rows(ev),
            "objective": None if not math.isfinite(ev.objective) else ev.objective,
            "passed": ev.passed,
            "checks": [_check_dict(c) for c in ev.all_checks],
            "error": ev.error or None,
            "robust_fraction": ev.robust_fraction,
        }

    data = {
        "format": TUNE_FORMAT,
        "vary": [n for n in ("inner", "yaw", "outer") if n in _groups(result)],
        "searched": list(result.space.names),
        "bounds": [list(b) for b in result.space.bounds],
        "max_pole_real": result.space.max_pole_real,
        "seed": result.seed,
        "engine": result.engine,
        "evaluations": result.evaluations,
        "stopped": result.stopped,
        "passed": result.best.passed and result.confirmed,
        "start": ev_dict(result.start),
        "best": ev_dict(result.best),
        "binding": [c.label for c in binding(result.best)] if result.best.passed else [],
        "could_not_meet": [c.label for c in result.best.failed],
        "written": None if written is None else str(written),
    }
    return json.dumps(data, allow_nan=False)


def _groups(result: TuneResult) -> set[str]:
    names = set(result.space.names)
    out = set()
    if "sigma_pair" in names:
        out.add("inner")
    if "yaw_k" in names:
        out.add("yaw")
    if names & {"a1", "a2", "a3"}:
        out.add("outer")
    return out


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "inf"
    if isinstance(v, bool):
        return str(v)
    return f"{v:.4g}" + (f" {unit}" if unit else "")


def poles_text(ev: Evaluation) -> str:
    if ev.candidate.poles is None:
        return "(as configured)"
    out = []
    for z in ev.candidate.poles:
        z = complex(z)
        out.append(f"{z.real:.4g}" if z.imag == 0 else f"{z.real:.4g}{z.imag:+.4g}j")
    return ", ".join(out)


def result_text(result: TuneResult, source: str) -> str:
    """The outcome for a human: gains and requirement tables of start and best side by side."""
    s, b = result.start, result.best
    lines = [
        f"balbot tune: {source}",
        f"searched {', '.join(result.space.names)} (seed {result.seed}, engine {result.engine}); "
        f"every pole left of {result.space.max_pole_real:g} 1/s",
        f"{result.evaluations} evaluations; stopped: {result.stopped}",
        "",
        f"{'':<12}{'start':>24}{'best':>24}",
    ]
    gs, gb = _gain_rows(s), _gain_rows(b)
    for key, unit in (
        ("k10", "N m/rad"),
        ("k11", "N m s/rad"),
        ("k20", "N m s/m"),
        ("yaw_k", "1/s"),
        ("a1", "1/s"),
        ("a2", "rad/s"),
        ("a3", "1/s"),
        ("a0", "1/s"),
    ):
        lines.append(f"{key:<12}{_fmt(gs[key], unit):>24}{_fmt(gb[key], unit):>24}")
    lines.append(f"{'poles':<12}{poles_text(s):>24}{poles_text(b):>24}")
    obj_s = _fmt(s.objective) if math.isfinite(s.objective) else "-"
    obj_b = _fmt(b.objective) if math.isfinite(b.objective) else "-"
    lines.append(f"{'objective J':<12}{obj_s:>24}{obj_b:>24}")
    if s.robust_fraction is not None or b.robust_fraction is not None:
        rs = "-" if s.robust_fraction is None else f"{s.robust_fraction:.3f}"
        rb = "-" if b.robust_fraction is None else f"{b.robust_fraction:.3f}"
        lines.append(f"{'robust frac.':<12}{rs:>24}{rb:>24}")
    lines.append("")
    lines.append("requirements (start | best):")
    by_label = {c.label: c for c in b.all_checks}
    start_by = {c.label: c for c in s.all_checks}
    labels = list(start_by) + [lab for lab in by_label if lab not in start_by]
    width = max((len(x) for x in labels), default=10) + 2
    for label in labels:
        cs, cb = start_by.get(label), by_label.get(label)

        def cell(c: Any) -> str:
            if c is None:
                return "-"
            return f"{'PASS' if c.passed else 'FAIL'} {_fmt(c.value, c.unit)}"

        limit = cs or cb
        lim = f"{limit.op} {_fmt(limit.limit, limit.unit)}" if limit is not None else ""
        lines.append(f"  {label:<{width}}{cell(cs):>22} | {cell(cb):<22} {lim}")
    lines.append("")
    if b.passed and result.confirmed:
        lines.append("verdict: the best gains meet every requirement (re-run by the full pipeline, as balbot check)")
        lines.append("binding: " + "; ".join(f"{c.label} ({c.describe()})" for c in binding(b)))
    else:
        failed = b.failed or ()
        why = "; ".join(f"{c.label} ({c.describe()})" for c in failed) or (b.error or "not evaluated")
        lines.append(f"verdict: no candidate met every requirement; could not meet: {why}")
    return "\n".join(lines)


def timings_text(result: TuneResult) -> str:
    """Where the wall time of the search went (``--timings``, on stderr: no output carries it)."""
    rate = f"{result.evals_per_s:.3g}" if math.isfinite(result.evals_per_s) else "-"
    return f"balbot tune: {result.evaluations} evaluations in {result.elapsed:.3g} s ({rate} per s)"
