"""The outputs of ``balbot tune``: the search's result as JSON (format :data:`TUNE_FORMAT`) and as text."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..numfmt import NOT_APPLICABLE, fmt_complex, fmt_num, fmt_quantity
from ..tune.rank import TIER_FAILS, TIER_ROBUST, Evaluation, rank_key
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
    """The checks of ``ev`` within ``within`` (relative) of their limit, tightest first (at least one).

    A limit of 0 met by a value of 0 (``max_saturated_time = 0`` and no saturation) is met at
    the figure's own floor, not approached by the gains: it binds nothing and is left out.
    """
    rows = []
    for c in ev.all_checks:
        if c.value is None or not c.passed or isinstance(c.value, bool):
            continue
        if c.value == 0.0 and c.limit == 0.0:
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
        "model": result.model,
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
    if isinstance(v, bool):
        return str(v)
    return fmt_quantity(v, unit)


def poles_text(ev: Evaluation) -> str:
    """The candidate's inner poles (``(as configured)`` for the config's own inner loop)."""
    if ev.candidate.poles is None:
        return "(as configured)"
    return ", ".join(fmt_complex(complex(z)) for z in ev.candidate.poles)


def _row(label: str, start: str, best: str) -> str:
    """One line of the start/best table: a space between the columns however wide a cell is."""
    return f"{label:<12} {start:>23} {best:>23}"


def _engine(result: TuneResult) -> str:
    """What ran each candidate's scenarios."""
    if result.model == "firmware":
        return "batch: the compiled firmware loop" if result.engine == "batch" else "single: the firmware loop"
    return result.engine


def result_text(result: TuneResult, source: str) -> str:
    """The outcome for a human: gains and requirement tables of start and best side by side."""
    s, b = result.start, result.best
    lines = [
        f"balbot tune: {source}",
        f"searched {', '.join(result.space.names)} (seed {result.seed}, engine {_engine(result)}); "
        f"every pole left of {result.space.max_pole_real:g} 1/s",
        f"{result.evaluations} evaluations; stopped: {result.stopped}",
        "",
        _row("", "start", "best"),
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
        lines.append(_row(key, _fmt(gs[key], unit), _fmt(gb[key], unit)))
    lines.append(_row("poles", poles_text(s), poles_text(b)))
    obj_s = _fmt(s.objective) if math.isfinite(s.objective) else NOT_APPLICABLE
    obj_b = _fmt(b.objective) if math.isfinite(b.objective) else NOT_APPLICABLE
    lines.append(_row("objective J", obj_s, obj_b))
    if s.robust is not None or b.robust is not None:
        n = (s.robust or b.robust or (0, 0))[1]

        def frac(ev: Evaluation) -> str:
            # only a candidate meeting the nominal requirements is swept (the best failing one is not)
            return "not swept" if ev.robust is None else f"{ev.robust[0]} of {ev.robust[1]}"

        lines.append(_row("--robust", frac(s), frac(b)) + f"  samples meeting every requirement (of {n})")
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
                return NOT_APPLICABLE
            return f"{'PASS' if c.passed else 'FAIL'} {c.shown_value()}"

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
        lines.extend(miss_lines(s, b))
    return "\n".join(lines)


def miss_lines(start: Evaluation, best: Evaluation) -> list[str]:
    """How far the start and the best miss the requirements, when neither meets them all.

    A failing candidate ranks by how far it misses (:func:`~balbot_cli.tune.rank.rank_key`:
    the summed relative violation of its failed checks, each capped at 10), not by J, so a
    "best" can fail more requirements than the start and still miss them by less. Both are
    shown over every requirement (the confirmation judged them all; the search judged its
    candidates stage by stage), and the line says when the best is no improvement on the start.
    Nothing when the two fail in different tiers (the tier then decides).
    """
    if best.tier != start.tier or best.tier not in (TIER_ROBUST, TIER_FAILS):
        return []
    what = "robust requirements" if best.tier == TIER_ROBUST else "requirements"
    rs, rb = rank_key(start)[2], rank_key(best)[2]
    verdict = "no improvement on the start" if rb >= rs else "the best misses by less"
    return [
        f"how far each misses its {what}, over all of them: the summed relative violation (each capped "
        f"at 10) is {fmt_num(rs)} for the start and {fmt_num(rb)} for the best ({verdict})"
    ]


def timings_text(result: TuneResult) -> str:
    """Where the wall time of the search went (``--timings``, on stderr: no output carries it)."""
    rate = f"{result.evals_per_s:.3g}" if math.isfinite(result.evals_per_s) else "-"
    return f"balbot tune: {result.evaluations} evaluations in {result.elapsed:.3g} s ({rate} per s)"
