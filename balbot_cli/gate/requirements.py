"""Requirement checks of ``balbot check``: small pure functions over result summaries.

The summary is the :class:`~balbot_cli.pipeline.summary_types.Summary` of
:func:`balbot_cli.pipeline.summarize` (or one loaded from a saved ``balbot check --json``),
so a baseline can be a config that is run again, a saved result, or the config at a git
revision. Which requirement limits which figure is the catalogue's
(:mod:`balbot_cli.catalogue`); this module measures them.

Rules (written down because CI depends on them):

* A limit holds when the value equals it: ``min_*`` limits hold for ``value >= limit``,
  ``max_*`` for ``value <= limit``, on the unrounded value.
* A margin that does not exist because the loop tolerates any change (``None``:
  infinite) meets every minimum; a figure's missing value is its best one unless the
  schema says it means failure (never settled). An unstable closed loop fails its
  stability check and every margin requirement of that loop.
* The lower gain margin is negative in dB; ``min_gain_margin_db`` limits its size.
* A robot that fell fails ``stays_upright``, and the other requirements of that scenario
  are not measured (they fail, saying so, instead of showing a comparison that holds).
* With a baseline, the limits applied are the stricter of the baseline's and the
  candidate's for every key (:func:`balbot_cli.gate.limits.tighten`); a loosened limit, a
  removed scenario and a scenario whose definition changed fail the gate unless the
  user accepts them (``--accept-loosened``: then the candidate's own limits apply, and
  every output says what was accepted), and a changed scenario's regression checks are
  not run (it is another experiment, :mod:`.regression`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from ..catalogue import Requirement, limiting, requirements
from ..figures import LOOP_FIGURES, SCENARIO_FIGURES, Figure
from ..pipeline.summary_types import LOOPS, DesignSummary, Limits, LoopSummary, ScenarioSummary, Summary
from .check import Check, GateResult, ScenarioChange, at_least, at_most, fmt_value, unmeasured
from .limits import Loosening, tighten
from .regression import changed_scenarios, regression_checks

__all__ = ["DESIGN_FIGURES", "evaluate", "evaluate_gate"]


def _limit(limits: Limits, key: str) -> float | None:
    value = limits.get(key)
    return None if value is None else float(value)


# --------------------------------------------------------------------------- loops


def _stability_check(loop: str, m: LoopSummary) -> Check:
    rate = m.max_growth_rate if m.max_growth_rate is not None else m.max_pole_real
    threshold = -float(m.stability_tolerance or 0.0)
    detail = ""
    if not m.stable:
        detail = (
            f"unstable: the slowest closed-loop mode grows at {fmt_value(rate, '1/s')} "
            f"(stable needs < {fmt_value(threshold, '1/s')}); no margin exists"
        )
    return Check(
        name="closed_loop_stable",
        scope=loop,
        value=rate,
        limit=threshold,
        unit="1/s",
        passed=m.stable,
        relation="<",
        measured=m.stable,
        detail=detail,
    )


def _figure_check(
    r: Requirement, f: Figure, limit: float, raw: float | None, none_fails: bool = False
) -> tuple[bool, str]:
    """(passed, relation) of one figure against the limit of requirement ``r``."""
    is_min = r.kind == "min"
    relation = ("|x| >=" if f.worse == "toward_zero" else ">=") if is_min else "<="
    if raw is None:
        return (not none_fails), relation
    v = f.magnitude(float(raw))
    assert v is not None
    return (v >= limit if is_min else v <= limit), relation


def _loop_checks(limits: Limits, summary: Summary) -> list[Check]:
    out: list[Check] = []
    for loop in LOOPS:
        m = summary.loop(loop)
        if m is None:
            continue
        stability = _stability_check(loop, m)
        out.append(stability)
        for f in LOOP_FIGURES:
            for r, part in limiting(f.key, scope="loop"):
                limit = _limit(limits, r.key)
                if limit is None:
                    continue
                name = r.name(part)
                if not stability.passed:
                    out.append(
                        unmeasured(
                            name=name,
                            scope=loop,
                            limit=limit,
                            unit=r.unit,
                            detail="not measured: the closed loop is unstable",
                            relation=">=",
                        )
                    )
                    continue
                raw = m.figure(f.key)
                ok, relation = _figure_check(r, f, limit, raw)
                out.append(
                    Check(name=name, scope=loop, value=raw, limit=limit, unit=r.unit, passed=ok, relation=relation)
                )
    return out


# --------------------------------------------------------------------------- design


def _separation(design: DesignSummary) -> float | None:
    return None if design.separation is None else design.separation.ratio


def _max_pole_real(design: DesignSummary) -> float | None:
    return design.max_pole_real


DESIGN_FIGURES: dict[str, tuple[Callable[[DesignSummary], float | None], str]] = {
    "max_pole_real": (_max_pole_real, "largest real part over the tilt/velocity poles and the yaw pole"),
    "min_time_scale_separation": (_separation, "slowest inner decay rate / outer rate"),
}
"""How each design-scope requirement of the catalogue is measured on a summary's design, and what it says."""


def _design_checks(limits: Limits, summary: Summary) -> list[Check]:
    out: list[Check] = []
    for r in requirements(scope="design"):
        lim = _limit(limits, r.key)
        if lim is None:
            continue
        measure, detail = DESIGN_FIGURES[r.key]
        value = measure(summary.design)
        passed = at_least(value, lim) if r.kind == "min" else at_most(value, lim)
        relation = ">=" if r.kind == "min" else "<="
        out.append(
            Check(
                name=r.key,
                scope="design",
                value=value,
                limit=lim,
                unit=r.unit,
                passed=passed,
                relation=relation,
                detail=detail,
            )
        )
    return out


# --------------------------------------------------------------------------- scenarios


def _scenario_checks(limits: Limits, summary: Summary) -> list[Check]:
    out: list[Check] = []
    for name, m in summary.scenarios.items():
        scope = f"scenario:{name}"
        fall = _limit(limits, "simulation.fall_deg")
        if fall is None:
            fall = 60.0 if m.fall_deg is None else m.fall_deg
        out.append(
            Check(
                name="stays_upright",
                scope=scope,
                value=m.max_tilt_deg,
                limit=fall,
                unit="deg",
                passed=not m.fell and m.max_tilt_deg < fall,
                relation="<",
                measured=not m.fell,
                detail=f"fell at t = {fmt_value(m.fell_at, 's')}: |alpha| reached the fall limit "
                f"{fmt_value(fall, 'deg')}"
                if m.fell
                else "",
            )
        )
        for f in SCENARIO_FIGURES:
            for r, _ in limiting(f.key, scope="scenario"):
                lim = _limit(limits, f"scenarios.{name}.{r.key}")
                if lim is not None:
                    out.append(_scenario_check(r, f, lim, m, scope))
    return out


def _scenario_check(r: Requirement, f: Figure, lim: float, m: ScenarioSummary, scope: str) -> Check:
    """Requirement ``r`` on figure ``f`` of one scenario's metrics ``m``."""
    raw = m.figure(f.key)
    if m.fell:
        return unmeasured(
            name=r.key,
            scope=scope,
            value=raw,
            limit=lim,
            unit=r.unit,
            detail=f"not measured: the robot fell at t = {fmt_value(m.fell_at, 's')}",
        )
    never = raw is None and f.none_text == "never"
    ok, relation = _figure_check(r, f, lim, raw, none_fails=f.none_text == "never")
    return Check(
        name=r.key,
        scope=scope,
        value=raw,
        limit=lim,
        unit=r.unit,
        passed=ok,
        relation=relation,
        measured=not never,
        detail="never settled: d did not stay below 5 cm" if never else "",
    )


# --------------------------------------------------------------------------- model


def _model_checks(limits: Limits, summary: Summary) -> list[Check]:
    """The model-scope requirements on each ``[model_validation]`` log replayed on the robot (``summary.model``).

    One row per log (scope ``model:<log>``): the lowest fit fails when any does. Without
    replayed logs (no ``[model_validation]``: a baseline's limit on a config that dropped
    it) a model requirement cannot be measured: it fails, saying so.
    """
    out: list[Check] = []
    model = summary.model
    for r in requirements(scope="model"):
        lim = _limit(limits, r.key)
        if lim is None:
            continue
        relation = ">=" if r.kind == "min" else "<="
        if model is None or not model.logs:
            out.append(
                unmeasured(
                    name=r.key,
                    scope="model",
                    limit=lim,
                    unit=r.unit,
                    detail="not measured: the config has no [model_validation] logs to replay on its robot",
                    relation=relation,
                )
            )
            continue
        for name, log in model.logs.items():
            value = log.fit
            passed = at_least(value, lim, none_passes=False) if r.kind == "min" else at_most(value, lim)
            fits = ", ".join(f"{c} {fmt_value(v, r.unit) if v is not None else '-'}" for c, v in log.channels.items())
            detail = (
                "the robot's prediction diverged: it explains nothing of the log"
                if value is None
                else f"{fmt_value(model.horizon, 's')} prediction: {fits}"
            )
            out.append(
                Check(name=r.key, scope=f"model:{name}", value=value, limit=lim, unit=r.unit, passed=passed,
                      relation=relation, measured=value is not None, detail=detail)
            )  # fmt: skip
    return out


# --------------------------------------------------------------------------- the gate


def evaluate(
    limits: Limits,
    summary: Summary,
    baseline: Summary | None = None,
    *,
    skip_regression: Sequence[str] = (),
) -> tuple[Check, ...]:
    """Evaluate flat limits (:func:`balbot_cli.pipeline.gate_spec.gate_limits`) on a summary.

    Parameters
    ----------
    limits : mapping
        The limits to apply.
    summary : Summary
        Result summary (:func:`balbot_cli.pipeline.summarize`); a partial one is judged
        on what it has (a candidate of ``balbot tune`` before its loops are analysed).
    baseline : Summary or None
        Summary of the baseline; enables the ``regression.*`` checks.
    skip_regression : sequence of str
        Scenarios whose regression checks are not run (redefined ones).

    Returns
    -------
    tuple of Check
        In a stable order: design, loops, scenarios, model, regression.
    """
    checks = (
        _design_checks(limits, summary)
        + _loop_checks(limits, summary)
        + _scenario_checks(limits, summary)
        + _model_checks(limits, summary)
    )
    if baseline is not None:
        checks += regression_checks(limits, summary, baseline, set(skip_regression))
    return tuple(checks)


def evaluate_gate(summary: Summary, baseline: Summary | None = None, *, accept_loosened: bool = False) -> GateResult:
    """The whole gate: the stricter limits, every check, what the candidate loosened.

    Parameters
    ----------
    summary : Summary
        The candidate's summary (carries its flat ``limits`` and scenario definitions).
    baseline : Summary or None
        The baseline's summary. A saved result from before limits were recorded has no
        ``limits``: then only the candidate's apply.
    accept_loosened : bool
        The user accepts loosened limits and changed scenarios: the candidate's own
        limits apply (the loosenings are still listed, as accepted).
    """
    limits: dict[str, float | bool] = dict(summary.limits or {})
    loosened: tuple[Loosening, ...] = ()
    changed: tuple[ScenarioChange, ...] = ()
    if baseline is not None:
        if baseline.limits is not None:
            tightened, loosened = tighten(limits, baseline.limits, set(summary.scenarios))
            if accept_loosened:  # the candidate's own limits are the new gate
                loosened = tuple(lo.accepted for lo in loosened)
            else:
                limits = tightened
        changed = changed_scenarios(summary, baseline)
    checks = evaluate(limits, summary, baseline, skip_regression=[c.name for c in changed])
    return GateResult(
        checks=checks,
        loosened=loosened,
        changed_scenarios=changed,
        accepted=accept_loosened,
        defaulted=summary.requirements_defaulted,
        limits=limits,
    )
