"""The ``[tune]`` table: what ``balbot tune`` varies, its budget, objective and bounds.

All optional; the defaults are those of :class:`TuneSettings`::

    [tune]
    vary = ["inner", "yaw", "outer"]   # which gains are searched
    budget = 300                       # candidate evaluations
    seed = 0                           # seed of the optimiser
    time_limit = 600.0                 # s
    max_pole_real = -1.0               # 1/s; default [requirements] max_pole_real, else -0.5

    [tune.objective]                   # J = sum over the scenarios of these weights times
    max_tilt_deg = 1.0                 #   max |alpha| (deg)
    settling_time = 1.0                #   settling time (s; the duration when it never settles)
    peak_torque = 1.0                  #   peak requested wheel torque (N m)

    [tune.bounds]
    inner_rate = [1.0, 20.0]   # 1/s: -Re of the slower pole of the pair and of the real pole
    zeta = [0.5, 1.5]          # damping of the pole pair (>= 1: two real poles)
    yaw_k = [1.0, 30.0]        # 1/s
    a1 = [0.1, 3.0]            # 1/s
    a2 = [0.1, 5.0]            # rad/s
    a3 = [0.2, 8.0]            # 1/s
    a0 = [0.0, 0.0]            # 1/s; an upper bound > 0 searches the along-track gain too
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import ConfigError
from .reader import Table

__all__ = ["TUNE_GROUPS", "TuneBounds", "TuneObjective", "TuneSettings", "read_tune"]

TUNE_GROUPS = ("inner", "yaw", "outer")
"""Gain groups ``balbot tune --vary`` may search."""


@dataclass(frozen=True, kw_only=True)
class TuneObjective:
    """Weights of the objective J (summed over the scenarios).

    Attributes
    ----------
    max_tilt_deg : float
        Weight on max |alpha|, 1/deg.
    settling_time : float
        Weight on the settling time, 1/s (a run that never settles counts its duration).
    peak_torque : float
        Weight on the peak requested wheel torque, 1/(N m).
    """

    max_tilt_deg: float = 1.0
    settling_time: float = 1.0
    peak_torque: float = 1.0


@dataclass(frozen=True, kw_only=True)
class TuneBounds:
    """Search bounds ``(low, high)`` of each gain (see the module notes for units)."""

    inner_rate: tuple[float, float] = (1.0, 20.0)
    zeta: tuple[float, float] = (0.5, 1.5)
    yaw_k: tuple[float, float] = (1.0, 30.0)
    a1: tuple[float, float] = (0.1, 3.0)
    a2: tuple[float, float] = (0.1, 5.0)
    a3: tuple[float, float] = (0.2, 8.0)
    a0: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True, kw_only=True)
class TuneSettings:
    """``[tune]``: defaults of ``balbot tune`` (its options override them).

    Attributes
    ----------
    vary : tuple of str
        Gain groups searched, from :data:`TUNE_GROUPS`.
    budget : int
        Most candidate evaluations.
    seed : int
        Seed of the optimiser.
    time_limit : float
        Wall-clock limit of the search, s.
    max_pole_real : float or None
        Every searched inner pole and the yaw pole lie left of this, 1/s (``None``:
        ``[requirements] max_pole_real``, else -0.5).
    objective : TuneObjective
        Weights of the objective.
    bounds : TuneBounds
        Bounds of each gain.
    """

    vary: tuple[str, ...] = TUNE_GROUPS
    budget: int = 300
    seed: int = 0
    time_limit: float = 600.0
    max_pole_real: float | None = None
    objective: TuneObjective = field(default_factory=TuneObjective)
    bounds: TuneBounds = field(default_factory=TuneBounds)


def _integer(t: Table, name: str, what: str, *, minimum: int, default: int) -> int:
    t.asked.add(name)
    if not t.has(name):
        return default
    v = t.raw(name)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise t.error(name, v, f"expected a whole number >= {minimum} ({what})")
    return v


def _range(t: Table, name: str, what: str, default: tuple[float, float], *, lowest: float) -> tuple[float, float]:
    t.asked.add(name)
    if not t.has(name):
        return default
    v = t.raw(name)
    if (
        not isinstance(v, list)
        or len(v) != 2
        or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in v)
        or not all(math.isfinite(c) for c in v)
    ):
        raise t.error(name, v, f"expected [low, high], two numbers ({what})")
    lo, hi = float(v[0]), float(v[1])
    if lo < lowest or hi < lo:
        raise t.error(name, v, f"expected {lowest:g} <= low <= high ({what})")
    return lo, hi


def parse_vary(text: str | list[str], where: str) -> tuple[str, ...]:
    """The gain groups of ``--vary`` or ``[tune] vary``; ConfigError naming ``where`` otherwise."""
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
    if not items or any(not isinstance(s, str) or s not in TUNE_GROUPS for s in items) or len(set(items)) != len(items):
        raise ConfigError(f"{where}: expected distinct groups from {', '.join(TUNE_GROUPS)} (e.g. inner,yaw)")
    return tuple(s for s in TUNE_GROUPS if s in items)


def read_tune(t: Table | None) -> TuneSettings:
    """Read ``[tune]`` (``None``: the defaults)."""
    if t is None:
        return TuneSettings()
    t.declare("vary", "budget", "seed", "time_limit", "max_pole_real", "objective", "bounds")
    d = TuneSettings()
    vary = d.vary
    if t.has("vary"):
        raw = t.raw("vary")
        if not isinstance(raw, list):
            raise t.error("vary", raw, f"expected a list of groups from {', '.join(TUNE_GROUPS)}")
        vary = parse_vary(raw, f"{t.source}: {t.key('vary')} = {raw!r}")
    budget = _integer(t, "budget", "candidate evaluations", minimum=1, default=d.budget)
    seed = _integer(t, "seed", "seed of the optimiser", minimum=0, default=d.seed)
    time_limit = t.positive("time_limit", "wall-clock limit of the search, s", default=d.time_limit)
    mpr = t.number(
        "max_pole_real",
        "searched poles lie left of this, 1/s",
        default=None,
        check=lambda v: v < 0,
        expected="< 0",
    )
    ot = t.sub("objective", required=False)
    objective = d.objective
    if ot is not None:
        o = d.objective
        objective = TuneObjective(
            max_tilt_deg=ot.number(
                "max_tilt_deg",
                "weight on max tilt, 1/deg",
                default=o.max_tilt_deg,
                check=lambda v: v >= 0,
                expected=">= 0",
            ),
            settling_time=ot.number(
                "settling_time",
                "weight on settling time, 1/s",
                default=o.settling_time,
                check=lambda v: v >= 0,
                expected=">= 0",
            ),
            peak_torque=ot.number(
                "peak_torque",
                "weight on peak torque, 1/(N m)",
                default=o.peak_torque,
                check=lambda v: v >= 0,
                expected=">= 0",
            ),
        )
        ot.finish()
    bt = t.sub("bounds", required=False)
    bounds = d.bounds
    if bt is not None:
        b = d.bounds
        bounds = TuneBounds(
            inner_rate=_range(bt, "inner_rate", "-Re of the inner poles, 1/s", b.inner_rate, lowest=1e-6),
            zeta=_range(bt, "zeta", "damping of the inner pole pair", b.zeta, lowest=0.05),
            yaw_k=_range(bt, "yaw_k", "yaw gain, 1/s", b.yaw_k, lowest=1e-6),
            a1=_range(bt, "a1", "1/s", b.a1, lowest=1e-6),
            a2=_range(bt, "a2", "rad/s", b.a2, lowest=1e-6),
            a3=_range(bt, "a3", "1/s", b.a3, lowest=1e-6),
            a0=_range(bt, "a0", "along-track gain, 1/s", b.a0, lowest=0.0),
        )
        bt.finish()
    t.finish()
    return TuneSettings(
        vary=vary,
        budget=budget,
        seed=seed,
        time_limit=float(time_limit),
        max_pole_real=mpr,
        objective=objective,
        bounds=bounds,
    )
