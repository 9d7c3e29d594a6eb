"""Requirement checks of ``balbot check``: tiny pure functions over a result summary.

The summary is the JSON-ready dict produced by :func:`balbot_cli.pipeline.summarize`
(or loaded from a saved ``balbot check --json``), so a baseline can be either a config
that is run again or a saved result.

Boundary rule (written down because CI depends on it): a limit holds when the value
equals it. ``min_*`` limits hold for ``value >= limit``, ``max_*`` limits for
``value <= limit``; the comparison is on the unrounded value. A margin that does not
exist because the loop tolerates any change (``None`` in the summary: infinite) meets
every ``min_*`` margin limit. A settling time of ``None`` (never settled) fails any
settling limit, and a robot that fell fails every scenario requirement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..config import Requirements, Scenario

__all__ = ["LOOPS", "Check", "evaluate"]

STRICT = ("closed_loop_stable", "stays_upright")
"""Checks whose relation is strict: a pole on the axis is not stable, |alpha| = fall limit has fallen."""

LOOPS = ("tilt_loop", "yaw_loop", "tilt_loop_sampled", "yaw_loop_sampled")
"""Loops whose margins are checked (summary keys); the sampled ones when the config
sets ``[analysis] sample_time`` (then the firmware's sampled loop must meet the limits too)."""


@dataclass(frozen=True, kw_only=True)
class Check:
    """One requirement evaluated on one loop or scenario.

    Attributes
    ----------
    name : str
        Requirement key, e.g. ``min_phase_margin_deg``.
    scope : str
        ``tilt_loop``, ``yaw_loop``, ``design``, or ``scenario:<name>``.
    value : float or None
        Measured value (``None``: infinite margin, or not settled).
    limit : float
        The configured limit.
    unit : str
        Unit of value and limit.
    passed : bool
        Whether the requirement holds.
    detail : str
        Explanation for a failure (or extra context).
    """

    name: str
    scope: str
    value: float | None
    limit: float
    unit: str
    passed: bool
    detail: str = ""

    @property
    def label(self) -> str:
        """``scope: name``."""
        return f"{self.scope}: {self.name}"

    @property
    def op(self) -> str:
        """The relation that must hold: ``>=`` for ``min_*``, ``<`` for the strict
        stability and fall checks, ``<=`` otherwise."""
        if self.name.startswith("min_"):
            return ">="
        if self.name in STRICT:
            return "<"
        return "<="

    def describe(self) -> str:
        """``value vs limit`` in words, e.g. ``42.1 deg >= 35 deg``."""
        return f"{fmt_value(self.value, self.unit)} {self.op} {fmt_value(self.limit, self.unit)}"


def fmt_value(v: float | None, unit: str = "") -> str:
    """Format a figure; ``None`` is shown as ``inf``."""
    if v is None:
        return "inf" + (f" {unit}" if unit else "")
    if isinstance(v, bool):
        return str(v)
    text = f"{v:.4g}"
    return text + (f" {unit}" if unit else "")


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


_LOOP_LIMITS = (
    # (requirement, summary key, label, unit, lower-is-better, compare |value|)
    ("min_phase_margin_deg", "phase_margin_deg", None, "deg", False, False),
    ("min_gain_margin_db", "gain_margin_db", "upper", "dB", False, True),
    ("min_gain_margin_db", "gain_margin_lower_db", "lower", "dB", False, True),
    ("min_disk_margin", "disk_margin", None, "", False, False),
    ("min_delay_margin_s", "delay_margin_s", None, "s", False, False),
    ("max_sensitivity_db", "peak_sensitivity_db", "|S|", "dB", True, False),
    ("max_sensitivity_db", "peak_complementary_db", "|T|", "dB", True, False),
)
"""How each loop requirement reads the summary. The lower gain margin is negative in
dB (a gain reduction); its size is compared with the positive limit."""


def _loop_checks(req: Requirements, summary: dict) -> list[Check]:
    out: list[Check] = []
    for loop in LOOPS:
        m = summary.get(loop)
        if m is None:
            continue
        stable = bool(m.get("stable", True))
        if not stable:
            # an unstable closed loop has no margins: every margin requirement fails
            out.append(
                Check(
                    name="closed_loop_stable",
                    scope=loop,
                    value=m.get("max_pole_real"),
                    limit=0.0,
                    unit="1/s",
                    passed=False,
                    detail="the nominal closed loop is unstable: no margin exists",
                )
            )
        for req_name, key, label, unit, is_max, magnitude in _LOOP_LIMITS:
            limit = getattr(req, req_name)
            if limit is None:
                continue
            raw = m.get(key)
            v = abs(raw) if (magnitude and raw is not None) else raw
            ok = at_most(v, limit) if is_max else at_least(v, limit)
            detail = f"gain may change by {raw:+.3g} dB before instability" if magnitude and raw is not None else ""
            out.append(
                Check(
                    name=req_name if label is None else f"{req_name} ({label})",
                    scope=loop,
                    value=v,
                    limit=limit,
                    unit=unit,
                    passed=stable and ok,
                    detail=detail,
                )
            )
    return out


def _pole_checks(req: Requirements, summary: dict) -> list[Check]:
    if req.max_pole_real is None:
        return []
    poles = [complex(*p) for p in summary["design"]["poles"]] + [complex(summary["design"]["yaw_pole"], 0.0)]
    worst = max(z.real for z in poles)
    return [
        Check(
            name="max_pole_real",
            scope="design",
            value=worst,
            limit=req.max_pole_real,
            unit="1/s",
            passed=at_most(worst, req.max_pole_real),
            detail="largest real part over the tilt/velocity poles and the yaw pole",
        )
    ]


_SCEN = (
    ("max_tilt_deg", "max_tilt_deg", "deg"),
    ("max_final_error", "final_error", "m"),
    ("max_settling_time", "settling_time", "s"),
    ("max_torque", "peak_torque_requested", "N m"),
    ("max_saturated_time", "saturated_time", "s"),
)


def _scenario_checks(scenarios: tuple[Scenario, ...], summary: dict) -> list[Check]:
    out: list[Check] = []
    for scen in scenarios:
        m = summary["scenarios"][scen.name]
        scope = f"scenario:{scen.name}"
        if m["fell"]:
            out.append(
                Check(
                    name="stays_upright",
                    scope=scope,
                    value=m["max_tilt_deg"],
                    limit=m.get("fall_deg", 60.0),
                    unit="deg",
                    passed=False,
                    detail=f"the robot fell at t = {m['fell_at']:.3f} s",
                )
            )
        for key, metric, unit in _SCEN:
            limit = getattr(scen.limits, key)
            if limit is None:
                continue
            v = m[metric]
            ok = at_most(v, limit) and not m["fell"]
            detail = ""
            if m["fell"]:
                detail = "the robot fell"
            elif v is None:
                detail = "never settled within 5 cm"
            out.append(Check(name=key, scope=scope, value=v, limit=limit, unit=unit, passed=ok, detail=detail))
    return out


def _regression_checks(req: Requirements, summary: dict, baseline: dict) -> list[Check]:
    reg = req.regression
    out: list[Check] = []
    for loop in LOOPS:
        new_loop, old_loop = summary.get(loop), baseline.get(loop)
        if new_loop is None or old_loop is None:
            continue
        for key, label, limit, unit in (
            ("phase_margin_deg", None, reg.max_phase_margin_loss_deg, "deg"),
            ("gain_margin_db", "upper", reg.max_gain_margin_loss_db, "dB"),
            ("gain_margin_lower_db", "lower", reg.max_gain_margin_loss_db, "dB"),
        ):
            if limit is None:
                continue
            name = "max_phase_margin_loss_deg" if label is None else f"max_gain_margin_loss_db ({label})"
            old, new = old_loop.get(key), new_loop.get(key)
            if not new_loop.get("stable", True):
                loss, ok, detail = math.inf, False, "the closed loop is unstable now"
            elif not old_loop.get("stable", True):
                loss, ok, detail = None, True, "the baseline's closed loop was unstable: nothing to lose"
            else:
                if key != "phase_margin_deg":
                    old, new = (None if old is None else abs(old)), (None if new is None else abs(new))
                loss = _loss(old, new)
                ok, detail = at_most(loss, limit), _was(old, new, unit)
            out.append(Check(name=name, scope=loop, value=loss, limit=limit, unit=unit, passed=ok, detail=detail))
    for name, m in summary["scenarios"].items():
        old = baseline.get("scenarios", {}).get(name)
        if old is None:
            continue
        scope = f"scenario:{name}"
        for req_name, metric, unit in (
            ("max_tilt_increase_deg", "max_tilt_deg", "deg"),
            ("max_final_error_increase", "final_error", "m"),
        ):
            limit = getattr(reg, req_name)
            if limit is None:
                continue
            inc = m[metric] - old[metric]
            out.append(
                Check(
                    name=req_name,
                    scope=scope,
                    value=inc,
                    limit=limit,
                    unit=unit,
                    passed=at_most(inc, limit),
                    detail=_was(old[metric], m[metric], unit),
                )
            )
    return out


def _loss(old: float | None, new: float | None) -> float | None:
    """How much a margin shrank (old - new); infinite margins count as very large."""
    if new is None:
        return 0.0 if old is None else -math.inf  # became infinite: a gain, not a loss
    if old is None:
        return math.inf  # was infinite, is finite now
    return old - new


def _was(old, new, unit: str) -> str:
    return f"baseline {fmt_value(old, unit)} -> {fmt_value(new, unit)}"


def evaluate(
    requirements: Requirements,
    scenarios: tuple[Scenario, ...],
    summary: dict,
    baseline: dict | None = None,
) -> tuple[Check, ...]:
    """Evaluate every configured requirement on a result summary.

    Parameters
    ----------
    requirements : Requirements
        Limits from the config.
    scenarios : tuple of Scenario
        The config's scenarios (each carries its own scenario-level limits).
    summary : dict
        Result summary (:func:`balbot_cli.pipeline.summarize`).
    baseline : dict or None
        Summary of the baseline; enables the ``[requirements.regression]`` checks.

    Returns
    -------
    tuple of Check
        In a stable order: design, loops, scenarios, regression.
    """
    checks = _pole_checks(requirements, summary) + _loop_checks(requirements, summary)
    checks += _scenario_checks(scenarios, summary)
    if baseline is not None:
        checks += _regression_checks(requirements, summary, baseline)
    return tuple(checks)
