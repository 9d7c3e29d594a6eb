"""The checks against a baseline: how much a figure got worse, and which scenarios were redefined.

The ``[requirements.regression]`` limits of the catalogue (:mod:`balbot_cli.catalogue`)
limit the loss of a loop figure (a margin that shrank, in size) and the increase of a
scenario figure; a scenario whose definition changed is another experiment, so it is
named (:class:`~balbot_cli.gate.check.ScenarioChange`) and its regression checks are
not run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from ..catalogue import Requirement, limiting
from ..figures import LOOP_FIGURES, SCENARIO_FIGURES, Figure
from ..pipeline.summary_types import LOOPS, Limits, LoopSummary, ScenarioSummary, Summary
from .check import Check, ScenarioChange, fmt_value, unmeasured

__all__ = ["changed_scenarios", "regression_checks"]


def _loss(f: Figure, old: float | None, new: float | None) -> float:
    """How much a margin shrank (old - new, in size); infinite margins count as very large."""
    if new is None:
        return 0.0 if old is None else -math.inf  # became infinite: a gain, not a loss
    if old is None:
        return math.inf  # was infinite, is finite now
    a, b = f.magnitude(old), f.magnitude(new)
    assert a is not None and b is not None
    return a - b


def _was(old: float | None, new: float | None, unit: str) -> str:
    return f"baseline {fmt_value(old, unit)} -> now {fmt_value(new, unit)}"


def _limit(limits: Limits, key: str) -> float | None:
    value = limits.get(f"regression.{key}")
    return None if value is None else float(value)


def _loss_check(
    r: Requirement, f: Figure, name: str, lim: float, old_loop: LoopSummary, new_loop: LoopSummary, loop: str
) -> Check:
    """How much loop figure ``f`` shrank against the baseline, judged by regression limit ``r``."""
    if not new_loop.stable:
        return unmeasured(
            name=name, scope=loop, limit=lim, unit=r.unit, detail="not measured: the closed loop is unstable now"
        )
    if not old_loop.stable:
        return unmeasured(
            name=name,
            scope=loop,
            limit=lim,
            unit=r.unit,
            detail="no loss to measure: the baseline's closed loop was unstable",
            passed=True,
        )
    old, new = old_loop.figure(f.key), new_loop.figure(f.key)
    loss = _loss(f, old, new)
    return Check(
        name=name, scope=loop, value=loss, limit=lim, unit=r.unit, passed=loss <= lim, relation="<=",
        detail=_was(old, new, r.unit),
    )  # fmt: skip


def _increase_check(
    r: Requirement, f: Figure, lim: float, old: ScenarioSummary, m: ScenarioSummary, scope: str
) -> Check:
    """How much scenario figure ``f`` grew against the baseline, judged by regression limit ``r``."""
    if m.fell:
        return unmeasured(
            name=r.key,
            scope=scope,
            limit=lim,
            unit=r.unit,
            detail=f"not measured: the robot fell at t = {fmt_value(m.fell_at, 's')}",
        )
    a, b = old.figure(f.key), m.figure(f.key)
    assert a is not None and b is not None  # the regression limits compare figures every run has
    inc = b - a
    return Check(
        name=r.key, scope=scope, value=inc, limit=lim, unit=r.unit, passed=inc <= lim, relation="<=",
        detail=_was(a, b, r.unit),
    )  # fmt: skip


def regression_checks(limits: Limits, summary: Summary, baseline: Summary, skip: set[str]) -> list[Check]:
    """The regression limits of ``limits`` on ``summary`` against ``baseline`` (not on the scenarios ``skip``)."""
    out: list[Check] = []
    for loop in LOOPS:
        new_loop, old_loop = summary.loop(loop), baseline.loop(loop)
        if new_loop is None or old_loop is None:
            continue
        for f in LOOP_FIGURES:
            for r, part in limiting(f.key, scope="loop", regression=True):
                lim = _limit(limits, r.key)
                if lim is not None:
                    out.append(_loss_check(r, f, r.name(part), lim, old_loop, new_loop, loop))
    for name, m in summary.scenarios.items():
        old = baseline.scenarios.get(name)
        if old is None or name in skip:
            continue
        for f in SCENARIO_FIGURES:
            for r, _ in limiting(f.key, scope="scenario", regression=True):
                lim = _limit(limits, r.key)
                if lim is not None:
                    out.append(_increase_check(r, f, lim, old, m, f"scenario:{name}"))
    return out


def _differs(a: object, b: object, key: str) -> list[str]:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return [f"{key}.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    return [key] if a != b else []


def changed_scenarios(summary: Summary, baseline: Summary) -> tuple[ScenarioChange, ...]:
    """The scenarios of both whose definitions differ, with the fields that changed."""
    out = []
    for name, m in summary.scenarios.items():
        old = baseline.scenarios.get(name)
        if old is None or m.definition is None or old.definition is None or m.definition == old.definition:
            continue
        fields: list[str] = []
        for f in dataclasses.fields(m.definition):
            fields += _differs(getattr(old.definition, f.name), getattr(m.definition, f.name), f.name)
        out.append(ScenarioChange(name=name, fields=tuple(fields)))
    return tuple(out)
