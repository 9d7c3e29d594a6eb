"""What the gate decides: one requirement evaluated (:class:`Check`), and the whole gate (:class:`GateResult`).

The checks themselves are made by :mod:`.requirements` (the nominal ones),
:mod:`.regression` (against a baseline) and :mod:`.verdict` (the robust ones).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..numfmt import fmt_quantity
from ..pipeline.summary_types import Limits
from .limits import Loosening

__all__ = ["Check", "GateResult", "ScenarioChange", "at_least", "at_most", "fmt_value", "unmeasured"]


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

    def shown_value(self) -> str:
        """The value with its unit as every output shows it: ``None`` (no margin: the loop tolerates any
        change) reads ``inf``, or ``-inf`` for a size compared (a lower gain margin, negative dB), the
        margin formatting rule of :func:`~balbot_cli.numfmt.fmt_margin` in plain text."""
        if self.value is None and self.relation == "|x| >=":
            return fmt_value(-math.inf, self.unit)
        return fmt_value(self.value, self.unit)

    def describe(self) -> str:
        """What was compared, in words that agree with the verdict."""
        if not self.measured:
            return self.detail
        limit = fmt_value(self.limit, self.unit)
        if self.relation == "|x| >=":
            return f"|{self.shown_value()}| >= {limit}"
        return f"{self.shown_value()} {self.relation} {limit}"


@dataclass(frozen=True, kw_only=True)
class ScenarioChange:
    """A scenario whose definition differs from the baseline's (another experiment)."""

    name: str
    fields: tuple[str, ...]

    def describe(self) -> str:
        """One line for a reader."""
        return (
            f"scenario {self.name}: redefined ({', '.join(self.fields)}): another experiment, so its "
            "regression checks against the baseline were not run"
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
        Limits the candidate loosened against the baseline, and scenarios it removed (each
        with the value applied: the baseline's, or the candidate's when accepted).
    changed_scenarios : tuple of ScenarioChange
        Scenarios redefined against the baseline.
    accepted : bool
        The user accepted the loosenings and changed scenarios (``--accept-loosened``).
    defaulted : bool
        The config has no ``[requirements]``: the documented defaults apply.
    limits : mapping
        The flat limits that were applied.
    """

    checks: tuple[Check, ...]
    loosened: tuple[Loosening, ...] = ()
    changed_scenarios: tuple[ScenarioChange, ...] = ()
    accepted: bool = False
    defaulted: bool = False
    limits: Limits = field(default_factory=dict)

    @property
    def gate_weakened(self) -> bool:
        """The pull request loosened a limit or changed what a scenario tests."""
        return bool(self.loosened or self.changed_scenarios)

    @property
    def removed_scenarios(self) -> tuple[Loosening, ...]:
        """The baseline's scenarios the candidate removed."""
        return tuple(lo for lo in self.loosened if lo.what == "scenario removed")

    @property
    def loosened_limits(self) -> tuple[Loosening, ...]:
        """The limits the candidate loosened or removed (not the removed scenarios)."""
        return tuple(lo for lo in self.loosened if lo.what != "scenario removed")

    @property
    def passed(self) -> bool:
        """Every requirement holds, and the gate was not weakened (or that was accepted)."""
        return all(c.passed for c in self.checks) and (self.accepted or not self.gate_weakened)

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that fail."""
        return tuple(c for c in self.checks if not c.passed)


def unmeasured(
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
