"""The box ``balbot tune`` searches, and how a point of it becomes a set of gains.

* inner loop (``inner``): three poles of eq. (33), placed by eq. (39): a pair given by
  the real part ``-sigma`` of its slower member and a damping ``zeta`` (``zeta < 1``: the
  conjugate pair ``-sigma (1 +- j sqrt(1 - zeta^2)/zeta)``; ``zeta >= 1``: the real poles
  ``-sigma`` and ``-sigma (zeta + sqrt(zeta^2 - 1))^2``; both meet at ``zeta = 1``), and
  a real pole ``-sigma3``. Every ``sigma`` is at least ``-max_pole_real``, so every
  searched pole lies left of ``max_pole_real``;
* yaw loop (``yaw``): k of eq. (29), at least ``-max_pole_real``;
* outer loop (``outer``): a1, a2, a3 of eq. (25) (and the along-track gain a0 when its
  upper bound is above 0); d0 stays as configured.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..config import Config, InnerLoop
from ..controller import OuterLoop
from ..errors import ConfigError

__all__ = ["DEFAULT_MAX_POLE_REAL", "Candidate", "SearchSpace", "candidate_config", "pair_and_real", "search_space"]

DEFAULT_MAX_POLE_REAL = -0.5
"""Searched poles lie left of this (1/s) when neither [tune] nor [requirements] says."""


@dataclass(frozen=True, kw_only=True)
class Candidate:
    """One set of gains.

    Attributes
    ----------
    poles : tuple of complex or None
        Inner poles placed by eq. (39), 1/s (``None``: the config's inner loop as it is).
    yaw_k : float
        Yaw gain of eq. (29), 1/s.
    outer : OuterLoop
        Outer gains.
    """

    poles: tuple[complex, ...] | None
    yaw_k: float
    outer: OuterLoop


@dataclass(frozen=True, kw_only=True)
class SearchSpace:
    """The box the optimiser searches and how a point becomes a :class:`Candidate`.

    Attributes
    ----------
    names : tuple of str
        One per coordinate: ``sigma_pair``, ``zeta``, ``sigma3`` (1/s, -, 1/s), ``yaw_k``
        (1/s), ``a1``, ``a2``, ``a3``, ``a0``.
    bounds : tuple of (float, float)
        The box.
    base : Candidate
        The gains that are not varied.
    max_pole_real : float
        Every searched pole is left of this, 1/s.
    """

    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    base: Candidate
    max_pole_real: float

    def decode(self, x: Sequence[float] | np.ndarray) -> Candidate:
        """The candidate at point ``x``."""
        v = dict(zip(self.names, (float(c) for c in x), strict=True))
        poles = self.base.poles
        if "sigma_pair" in v:
            poles = pair_and_real(v["sigma_pair"], v["zeta"], v["sigma3"])
        outer = self.base.outer
        changes = {k: v[k] for k in ("a1", "a2", "a3", "a0") if k in v}
        if changes:
            outer = replace(outer, **changes)
        return Candidate(poles=poles, yaw_k=v.get("yaw_k", self.base.yaw_k), outer=outer)


def pair_and_real(sigma: float, zeta: float, sigma3: float) -> tuple[complex, complex, complex]:
    """Three poles (1/s): a pair whose slower member has real part ``-sigma`` and damping ``zeta``, and ``-sigma3``."""
    if zeta < 1.0:
        im = sigma * math.sqrt(1.0 - zeta * zeta) / zeta
        return complex(-sigma, im), complex(-sigma, -im), complex(-sigma3)
    fast = sigma * (zeta + math.sqrt(zeta * zeta - 1.0)) ** 2
    return complex(-sigma), complex(-fast), complex(-sigma3)


def _max_pole_real(config: Config) -> float:
    t = config.tune
    if t.max_pole_real is not None:
        return float(t.max_pole_real)
    limit = config.requirements.get("max_pole_real")
    if limit is not None and limit < 0:
        return float(limit)
    return DEFAULT_MAX_POLE_REAL


def search_space(config: Config, vary: Sequence[str]) -> SearchSpace:
    """The search box of a config for the gain groups ``vary`` (``[tune.bounds]``).

    Raises
    ------
    ConfigError
        When a bound lies right of ``max_pole_real`` entirely, or nothing is varied.
    """
    c = config.controller
    b = config.tune.bounds
    mpr = _max_pole_real(config)
    base = Candidate(poles=None, yaw_k=c.yaw.k, outer=c.outer)
    names: list[str] = []
    bounds: list[tuple[float, float]] = []

    def rate(key: str, lo_hi: tuple[float, float]) -> tuple[float, float]:
        lo, hi = max(lo_hi[0], -mpr), lo_hi[1]
        if hi < lo:
            raise ConfigError(
                f"{config.source}: tune.bounds.{key} = {list(lo_hi)!r}: its upper bound must be >= "
                f"-max_pole_real = {-mpr:g} 1/s (every searched pole lies left of max_pole_real)"
            )
        return lo, hi

    if "inner" in vary:
        r = rate("inner_rate", b.inner_rate)
        names += ["sigma_pair", "zeta", "sigma3"]
        bounds += [r, b.zeta, r]
    if "yaw" in vary:
        names.append("yaw_k")
        bounds.append(rate("yaw_k", b.yaw_k))
    if "outer" in vary:
        names += ["a1", "a2", "a3"]
        bounds += [b.a1, b.a2, b.a3]
        if b.a0[1] > 0.0:
            names.append("a0")
            bounds.append(b.a0)
    if not names:
        raise ConfigError("tune: nothing to vary")
    return SearchSpace(names=tuple(names), bounds=tuple(bounds), base=base, max_pole_real=mpr)


def candidate_config(config: Config, cand: Candidate) -> Config:
    """The config with a candidate's gains (the text and everything else unchanged)."""
    c = config.controller
    inner = (
        c.inner
        if cand.poles is None
        else InnerLoop(poles=tuple(cand.poles), acceleration_feedforward=c.inner.acceleration_feedforward)
    )
    controller = replace(c, inner=inner, yaw=replace(c.yaw, k=cand.yaw_k), outer=cand.outer)
    return replace(config, controller=controller)
