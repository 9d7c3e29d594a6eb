"""Requirement checks of ``balbot check``: small pure functions over result summaries.

The summary is the JSON-ready dict of :func:`balbot_cli.pipeline.summarize` (or one
loaded from a saved ``balbot check --json``), so a baseline can be a config that is run
again, a saved result, or the config at a git revision.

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
  not run (it is another experiment).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..catalogue import Requirement, limiting, requirements
from ..figures import LOOP_FIGURES, SCENARIO_FIGURES, Figure
from ..numfmt import fmt_quantity
from .limits import Loosening, tighten

__all__ = [
    "LOOPS",
    "Check",
    "GateResult",
    "ScenarioChange",
    "at_least",
    "at_most",
    "evaluate",
    "evaluate_gate",
    "fmt_value",
]

LOOPS = ("tilt_loop", "yaw_loop", "tilt_loop_sampled", "yaw_loop_sampled")
"""Loops whose margins are checked (summary keys); the sampled ones when the config
sets ``[analysis] sample_time`` (then the firmware's sampled loop must meet the limits too)."""

CHANGE_TOLERANCE = 1e-9
"""Relative size below which a change of a figure counts as unchanged (round-off)."""


def fmt_value(v: float | None, unit: str = "") -> str:
    """A figure with its unit; ``None`` (infinite) reads ``inf``."""
    return fmt_quantity(v, unit)


def at_least(value: float | None, limit: float, none_passes: bool = True) -> bool:
    """``value >= limit``; ``None`` (infinite) passes when ``none_passes``."""
    if value is None:
        return none_passes
    return value >= limit


def at_most(value: float | None, limit: float, none_passes: bool = False) -> bool:
    """``value <= limit``; ``None`` passes only when ``none_passes``."""
    if value is None:
        return none_passes
    return value <= limit


@dataclass(frozen=True, kw_only=True)
class Check:
    """One requirement evaluated on one loop or scenario.

    Attributes
    ----------
    name : str
        Requirement key, e.g. ``min_phase_margin_deg`` (with the part of a shared
        requirement in brackets: ``min_gain_margin_db (lower)``).
    scope : str
        ``tilt_loop``, ``yaw_loop``, ``design``, or ``scenario:<name>``.
    value : float or None
        Measured value (``None``: infinite margin, or never settled).
    limit : float
        The limit applied.
    unit : str
        Unit of value and limit.
    passed : bool
        Whether the requirement holds.
    relation : str
        ``>=``, ``<=``, ``<``, or ``|x| >=`` (the size of the value is compared).
    measured : bool
        False when the value could not be measured (the robot fell, the loop is
        unstable): the check fails and :attr:`detail` says why.
    detail : str
        Context (``baseline 50.8 deg -> 35.1 deg``) or the reason it was not measured.
    """

    name: str
    scope: str
    value: float | None
    limit: float
    unit: str
    passed: bool
    relation: str = "<="
    measured: bool = True
    detail: str = ""

    @property
    def label(self) -> str:
        """``scope: name``."""
        return f"{self.scope}: {self.name}"

    @property
    def op(self) -> str:
        """The relation that must hold."""
        return self.relation

    def describe(self) -> str:
        """What was compared, in words that agree with the verdict."""
        if not self.measured:
            return self.detail
        limit = fmt_value(self.limit, self.unit)
        if self.relation == "|x| >=":
            shown = f"-inf {self.unit}" if self.value is None else fmt_value(self.value, self.unit)
            return f"|{shown}| >= {limit}"
        return f"{fmt_value(self.value, self.unit)} {self.relation} {limit}"


@dataclass(frozen=True, kw_only=True)
class ScenarioChange:
    """A scenario whose definition differs from the baseline's (another experiment)."""

    name: str
    fields: tuple[str, ...]

    def describe(self) -> str:
        """One line for a reader."""
        return (
            f"scenario {self.name}: its definition changed ({', '.join(self.fields)}); "
            "it is a different experiment, so its regression checks were not run"
        )


@dataclass(frozen=True, kw_only=True)
class GateResult:
    """Everything the gate decided.

    Attributes
    ----------
    checks : tuple of Check
        Every requirement, in a stable order: design, loops, scenarios, model, regression
        (and the robust ones of :mod:`balbot_cli.gate.verdict`).
    loosened : tuple of Loosening
        Limits the candidate loosened against the baseline (the baseline's applied).
    changed_scenarios : tuple of ScenarioChange
        Scenarios redefined against the baseline.
    accepted : bool
        The user accepted the loosenings and changed scenarios (``--accept-loosened``).
    defaulted : bool
        The config has no ``[requirements]``: the documented defaults apply.
    limits : dict
        The flat limits that were applied.
    """

    checks: tuple[Check, ...]
    loosened: tuple[Loosening, ...] = ()
    changed_scenarios: tuple[ScenarioChange, ...] = ()
    accepted: bool = False
    defaulted: bool = False
    limits: Mapping[str, Any] = field(default_factory=dict)

    @property
    def gate_weakened(self) -> bool:
        """The pull request loosened a limit or changed what a scenario tests."""
        return bool(self.loosened or self.changed_scenarios)

    @property
    def passed(self) -> bool:
        """Every requirement holds, and the gate was not weakened (or that was accepted)."""
        return all(c.passed for c in self.checks) and (self.accepted or not self.gate_weakened)

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that fail."""
        return tuple(c for c in self.checks if not c.passed)


def _unmeasured(
    *,
    name: str,
    scope: str,
    limit: float,
    unit: str,
    detail: str,
    value: float | None = None,
    passed: bool = False,
    relation: str = "<=",
) -> Check:
    """A check whose value could not be measured (unstable loop, fallen robot): it says why."""
    return Check(
        name=name,
        scope=scope,
        value=value,
        limit=limit,
        unit=unit,
        passed=passed,
        relation=relation,
        measured=False,
        detail=detail,
    )


# --------------------------------------------------------------------------- loops


def _stability_check(loop: str, m: Mapping[str, Any]) -> Check:
    rate = m.get("max_growth_rate", m.get("max_pole_real"))
    tol = m.get("stability_tolerance") or 0.0
    threshold = -float(tol)
    stable = bool(m.get("stable", True))
    detail = ""
    if not stable:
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
        passed=stable,
        relation="<",
        measured=stable,
        detail=detail,
    )


def _figure_check(r: Requirement, f: Figure, limit: float, raw: Any, none_fails: bool = False) -> tuple[bool, str]:
    """(passed, relation) of one figure against the limit of requirement ``r``."""
    is_min = r.kind == "min"
    relation = ("|x| >=" if f.worse == "toward_zero" else ">=") if is_min else "<="
    if raw is None:
        return (not none_fails), relation
    v = f.magnitude(float(raw))
    assert v is not None
    return (v >= limit if is_min else v <= limit), relation


def _loop_checks(limits: Mapping[str, Any], summary: Mapping[str, Any]) -> list[Check]:
    out: list[Check] = []
    for loop in LOOPS:
        m = summary.get(loop)
        if m is None:
            continue
        stability = _stability_check(loop, m)
        out.append(stability)
        for f in LOOP_FIGURES:
            for r, part in limiting(f.key, scope="loop"):
                if limits.get(r.key) is None:
                    continue
                limit = float(limits[r.key])
                name = r.name(part)
                raw = m.get(f.key)
                if not stability.passed:
                    out.append(
                        _unmeasured(
                            name=name,
                            scope=loop,
                            limit=limit,
                            unit=r.unit,
                            detail="not measured: the closed loop is unstable",
                            relation=">=",
                        )
                    )
                    continue
                ok, relation = _figure_check(r, f, limit, raw)
                out.append(
                    Check(name=name, scope=loop, value=raw, limit=limit, unit=r.unit, passed=ok, relation=relation)
                )
    return out


def _max_pole_real(design: Mapping[str, Any]) -> float | None:
    """Largest real part over the tilt/velocity poles and the yaw pole, 1/s."""
    poles = [complex(*p) for p in design["poles"]] + [complex(design["yaw_pole"], 0.0)]
    return max(z.real for z in poles)


def _separation(design: Mapping[str, Any]) -> float | None:
    """Slowest inner decay rate / outer rate."""
    ratio: float | None = design.get("separation", {}).get("ratio")
    return ratio


DESIGN_FIGURES: dict[str, tuple[Callable[[Mapping[str, Any]], float | None], str]] = {
    "max_pole_real": (_max_pole_real, "largest real part over the tilt/velocity poles and the yaw pole"),
    "min_time_scale_separation": (_separation, "slowest inner decay rate / outer rate"),
}
"""How each design-scope requirement of the catalogue is measured on a summary's design, and what it says."""


def _design_checks(limits: Mapping[str, Any], summary: Mapping[str, Any]) -> list[Check]:
    out: list[Check] = []
    design = summary["design"]
    for r in requirements(scope="design"):
        if limits.get(r.key) is None:
            continue
        lim = float(limits[r.key])
        measure, detail = DESIGN_FIGURES[r.key]
        value = measure(design)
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


def _scenario_checks(limits: Mapping[str, Any], summary: Mapping[str, Any]) -> list[Check]:
    out: list[Check] = []
    for name, m in summary["scenarios"].items():
        scope = f"scenario:{name}"
        fall = float(limits.get("simulation.fall_deg", m.get("fall_deg", 60.0)))
        fell = bool(m["fell"])
        out.append(
            Check(
                name="stays_upright",
                scope=scope,
                value=m["max_tilt_deg"],
                limit=fall,
                unit="deg",
                passed=not fell and m["max_tilt_deg"] < fall,
                relation="<",
                measured=not fell,
                detail=f"fell at t = {fmt_value(m.get('fell_at'), 's')}: |alpha| reached the fall limit "
                f"{fmt_value(fall, 'deg')}"
                if fell
                else "",
            )
        )
        for f in SCENARIO_FIGURES:
            for r, _ in limiting(f.key, scope="scenario"):
                lim = limits.get(f"scenarios.{name}.{r.key}")
                if lim is None:
                    continue
                out.append(_scenario_check(r, f, float(lim), m, scope))
    return out


def _scenario_check(r: Requirement, f: Figure, lim: float, m: Mapping[str, Any], scope: str) -> Check:
    """Requirement ``r`` on figure ``f`` of one scenario's metrics ``m``."""
    if m["fell"]:
        return _unmeasured(
            name=r.key,
            scope=scope,
            value=m.get(f.key),
            limit=lim,
            unit=r.unit,
            detail=f"not measured: the robot fell at t = {fmt_value(m.get('fell_at'), 's')}",
        )
    raw = m.get(f.key)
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


def _model_checks(limits: Mapping[str, Any], summary: Mapping[str, Any]) -> list[Check]:
    """The model-scope requirements on the identified model's figures (``summary["model"]``).

    Without an identified model in the summary a model requirement cannot be measured:
    it fails, saying so.
    """
    out: list[Check] = []
    fit = summary.get("model")
    for r in requirements(scope="model"):
        if limits.get(r.key) is None:
            continue
        lim = float(limits[r.key])
        relation = ">=" if r.kind == "min" else "<="
        for key, part in r.figures:
            if fit is None:
                out.append(
                    _unmeasured(
                        name=r.name(part),
                        scope="model",
                        limit=lim,
                        unit=r.unit,
                        detail="not measured: the summary holds no identified model",
                        relation=relation,
                    )
                )
                continue
            value = fit.get(key)
            passed = at_least(value, lim, none_passes=False) if r.kind == "min" else at_most(value, lim)
            out.append(
                Check(
                    name=r.name(part),
                    scope="model",
                    value=value,
                    limit=lim,
                    unit=r.unit,
                    passed=passed,
                    relation=relation,
                )
            )
    return out


# --------------------------------------------------------------------------- regression


def _loss(f: Figure, old: Any, new: Any) -> float | None:
    """How much a margin shrank (old - new, in size); infinite margins count as very large."""
    if new is None:
        return 0.0 if old is None else -math.inf  # became infinite: a gain, not a loss
    if old is None:
        return math.inf  # was infinite, is finite now
    a, b = f.magnitude(float(old)), f.magnitude(float(new))
    assert a is not None and b is not None
    return a - b


def _was(old: Any, new: Any, unit: str) -> str:
    return f"baseline {fmt_value(old, unit)} -> now {fmt_value(new, unit)}"


def _regression_checks(
    limits: Mapping[str, Any], summary: Mapping[str, Any], baseline: Mapping[str, Any], skip: set[str]
) -> list[Check]:
    out: list[Check] = []
    for loop in LOOPS:
        new_loop, old_loop = summary.get(loop), baseline.get(loop)
        if new_loop is None or old_loop is None:
            continue
        for f in LOOP_FIGURES:
            for r, part in limiting(f.key, scope="loop", regression=True):
                if limits.get(f"regression.{r.key}") is None:
                    continue
                lim = float(limits[f"regression.{r.key}"])
                out.append(_loss_check(r, f, r.name(part), lim, old_loop, new_loop, loop))
    for name, m in summary["scenarios"].items():
        old = baseline.get("scenarios", {}).get(name)
        if old is None or name in skip:
            continue
        scope = f"scenario:{name}"
        for f in SCENARIO_FIGURES:
            for r, _ in limiting(f.key, scope="scenario", regression=True):
                if limits.get(f"regression.{r.key}") is None:
                    continue
                lim = float(limits[f"regression.{r.key}"])
                out.append(_increase_check(r, f, lim, old, m, scope))
    return out


def _loss_check(
    r: Requirement,
    f: Figure,
    name: str,
    lim: float,
    old_loop: Mapping[str, Any],
    new_loop: Mapping[str, Any],
    loop: str,
) -> Check:
    """How much loop figure ``f`` shrank against the baseline, judged by regression limit ``r``."""
    old, new = old_loop.get(f.key), new_loop.get(f.key)
    if not new_loop.get("stable", True):
        return _unmeasured(
            name=name, scope=loop, limit=lim, unit=r.unit, detail="not measured: the closed loop is unstable now"
        )
    if not old_loop.get("stable", True):
        return _unmeasured(
            name=name,
            scope=loop,
            limit=lim,
            unit=r.unit,
            detail="no loss to measure: the baseline's closed loop was unstable",
            passed=True,
        )
    loss = _loss(f, old, new)
    ok = loss is not None and loss <= lim
    return Check(
        name=name,
        scope=loop,
        value=loss,
        limit=lim,
        unit=r.unit,
        passed=ok,
        relation="<=",
        detail=_was(old, new, r.unit),
    )


def _increase_check(
    r: Requirement, f: Figure, lim: float, old: Mapping[str, Any], m: Mapping[str, Any], scope: str
) -> Check:
    """How much scenario figure ``f`` grew against the baseline, judged by regression limit ``r``."""
    if m["fell"]:
        return _unmeasured(
            name=r.key,
            scope=scope,
            limit=lim,
            unit=r.unit,
            detail=f"not measured: the robot fell at t = {fmt_value(m.get('fell_at'), 's')}",
        )
    inc = float(m[f.key]) - float(old[f.key])
    return Check(
        name=r.key,
        scope=scope,
        value=inc,
        limit=lim,
        unit=r.unit,
        passed=inc <= lim,
        relation="<=",
        detail=_was(old[f.key], m[f.key], r.unit),
    )


def _changed_scenarios(summary: Mapping[str, Any], baseline: Mapping[str, Any]) -> tuple[ScenarioChange, ...]:
    out = []
    for name, m in summary["scenarios"].items():
        old = baseline.get("scenarios", {}).get(name)
        if old is None:
            continue
        new_def, old_def = m.get("definition"), old.get("definition")
        if new_def is None or old_def is None:
            continue
        if new_def != old_def:
            fields = []
            for key in ("reference", "options", "initial", "duration"):
                a, b = old_def.get(key), new_def.get(key)
                if isinstance(a, dict) and isinstance(b, dict):
                    fields += [f"{key}.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
                elif a != b:
                    fields.append(key)
            out.append(ScenarioChange(name=name, fields=tuple(fields)))
    return tuple(out)


def evaluate(
    limits: Mapping[str, Any],
    summary: Mapping[str, Any],
    baseline: Mapping[str, Any] | None = None,
    *,
    skip_regression: Sequence[str] = (),
) -> tuple[Check, ...]:
    """Evaluate flat limits (:func:`balbot_cli.pipeline.gate_spec.gate_limits`) on a summary.

    Parameters
    ----------
    limits : mapping
        The limits to apply.
    summary : dict
        Result summary (:func:`balbot_cli.pipeline.summarize`).
    baseline : dict or None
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
        checks += _regression_checks(limits, summary, baseline, set(skip_regression))
    return tuple(checks)


def evaluate_gate(
    summary: Mapping[str, Any],
    baseline: Mapping[str, Any] | None = None,
    *,
    accept_loosened: bool = False,
) -> GateResult:
    """The whole gate: the stricter limits, every check, what the candidate loosened.

    Parameters
    ----------
    summary : dict
        The candidate's summary (carries its flat ``limits`` and scenario definitions).
    baseline : dict or None
        The baseline's summary. A saved result from before limits were recorded has no
        ``limits``: then only the candidate's apply.
    accept_loosened : bool
        The user accepts loosened limits and changed scenarios: the candidate's own
        limits apply (the loosenings are still listed, as accepted).
    """
    limits: dict[str, Any] = dict(summary.get("limits", {}))
    loosened: tuple[Loosening, ...] = ()
    changed: tuple[ScenarioChange, ...] = ()
    if baseline is not None:
        if baseline.get("limits") is not None:
            tightened, loosened = tighten(limits, baseline["limits"], set(summary["scenarios"]))
            if not accept_loosened:
                limits = tightened  # accepted: the candidate's own limits are the new gate
        changed = _changed_scenarios(summary, baseline)
    checks = evaluate(limits, summary, baseline, skip_regression=[c.name for c in changed])
    return GateResult(
        checks=checks,
        loosened=loosened,
        changed_scenarios=changed,
        accepted=accept_loosened,
        defaulted=bool(summary.get("requirements_defaulted", False)),
        limits=limits,
    )
