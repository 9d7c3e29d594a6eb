"""The ranking of ``balbot tune``'s candidates (the module notes of :mod:`balbot_cli.tune.search`, ``docs/tune.md``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from ..controller import InnerGains
from ..gate.check import Check
from .space import Candidate

__all__ = [
    "TIER_ERROR",
    "TIER_FAILS",
    "TIER_PASSES",
    "TIER_ROBUST",
    "Evaluation",
    "fitness",
    "rank_key",
    "scored",
    "violation",
]

TIER_PASSES, TIER_ROBUST, TIER_FAILS, TIER_ERROR = 0, 1, 2, 3
"""Tiers of the ranking (see the module notes)."""


@dataclass(frozen=True, kw_only=True)
class Evaluation:
    """A judged candidate.

    Attributes
    ----------
    candidate : Candidate
    gains : InnerGains or None
        k10, k11, k20 (``None`` when the design failed).
    checks : tuple
        The nominal requirement checks evaluated (all of them when ``complete``).
    complete : bool
        Every nominal requirement was evaluated (the staged evaluation stops at the
        first stage that fails).
    objective : float
        J (``inf`` when the scenarios could not be run).
    fitness : float
        What the optimiser minimises (see the module notes).
    error : str
        Why the candidate could not be evaluated ("" otherwise).
    robust : tuple of (int, int) or None
        ``(samples meeting every requirement, samples)`` of the ``[uncertainty]`` sweep
        with this candidate's gains (``robust`` only, and only for a candidate meeting
        every requirement nominally, or the starting gains; ``None`` otherwise).
    robust_checks : tuple or None
        The checks of the robust requirements (:data:`ROBUST_REQUIREMENTS`, judged as
        ``balbot check`` judges them, only for a candidate meeting every nominal
        requirement); ``None`` when the config sets one and it was not judged, ``()``
        when it sets none.
    """

    candidate: Candidate
    gains: InnerGains | None
    checks: tuple[Check, ...]
    complete: bool
    objective: float
    fitness: float = math.nan
    error: str = ""
    robust: tuple[int, int] | None = None
    robust_checks: tuple[Check, ...] | None = ()

    @property
    def nominal_passed(self) -> bool:
        """Every nominal requirement evaluated and met."""
        return self.complete and not self.error and all(c.passed for c in self.checks)

    @property
    def passed(self) -> bool:
        """Every requirement evaluated and met, the robust ones included (what ``balbot check`` asks)."""
        return self.nominal_passed and self.robust_checks is not None and all(c.passed for c in self.robust_checks)

    @property
    def tier(self) -> int:
        """:data:`TIER_PASSES`, :data:`TIER_ROBUST`, :data:`TIER_FAILS` or :data:`TIER_ERROR`."""
        if self.error:
            return TIER_ERROR
        if not self.nominal_passed:
            return TIER_FAILS
        return TIER_PASSES if self.passed else TIER_ROBUST

    @property
    def all_checks(self) -> tuple[Check, ...]:
        """The nominal checks, then the robust ones."""
        return self.checks + (self.robust_checks or ())

    @property
    def robust_fraction(self) -> float | None:
        """Fraction of the samples meeting every requirement (``None`` without ``robust``)."""
        if self.robust is None:
            return None
        passed, total = self.robust
        return passed / total if total else 0.0

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that failed (nominal, then robust)."""
        return tuple(c for c in self.all_checks if not c.passed)


def violation(checks: Sequence[Check]) -> float:
    """Summed relative distance of the failed checks from their limits (each capped at 10)."""
    total = 0.0
    for c in checks:
        if c.passed:
            continue
        if c.value is None or not math.isfinite(c.value):
            total += 10.0
            continue
        scale = max(abs(c.limit), 1e-3)
        total += min(10.0, abs(c.value - c.limit) / scale + 1e-3)
    return total


def rank_key(ev: Evaluation, samples: int = 0) -> tuple[int, int, float]:
    """The ranking of ``ev``, lexicographic, smaller is better (see the module notes).

    Parameters
    ----------
    ev : Evaluation
        A judged candidate.
    samples : int
        Samples of the ``[uncertainty]`` sweep (0: nominal ranking); a feasible
        candidate without a sweep (``ev.robust is None``) counts all of them as failing.

    Returns
    -------
    tuple of (int, int, float)
        ``(tier, samples failing, r)``: the samples count in tier 0 only (0 in the
        others); r is J for tier 0, the summed relative violations of the failed robust
        checks for tier 1 (infinite when they were not judged), of the failed nominal
        checks for tier 2, 0 for tier 3.
    """
    tier = ev.tier
    failing = 0
    if samples and tier == TIER_PASSES:
        failing = samples if ev.robust is None else ev.robust[1] - ev.robust[0]
    if tier == TIER_PASSES:
        r = ev.objective
    elif tier == TIER_ROBUST:
        r = math.inf if ev.robust_checks is None else violation(ev.robust_checks)
    elif tier == TIER_FAILS:
        r = violation(ev.checks)
    else:
        r = 0.0
    return tier, failing, r


def fitness(key: tuple[int, int, float], samples: int = 0) -> float:
    """The float the optimiser minimises: :func:`rank_key` ``key`` encoded in its order.

    ``2 (tier (samples + 1) + failing) + r / (1 + r)``: the integer part is exact (up to
    2^52), ``r / (1 + r)`` lies in [0, 1) and grows with r (an infinite r gives 1), so
    ``fitness(a) < fitness(b)`` exactly when ``a`` ranks before ``b`` (up to r's round-off).
    """
    tier, failing, r = key
    if not 0 <= failing <= samples:
        raise ValueError(f"failing = {failing} outside [0, {samples}]")
    r01 = r / (1.0 + r) if math.isfinite(r) else 1.0
    return 2.0 * (tier * (samples + 1) + failing) + r01


def scored(ev: Evaluation, samples: int = 0) -> Evaluation:
    return replace(ev, fitness=fitness(rank_key(ev, samples), samples))
