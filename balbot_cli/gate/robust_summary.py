"""The result of a robust sweep: what ``balbot robust`` prints, the report shows and ``min_robust_fraction`` reads.

:func:`robust_summary` turns a sweep (:class:`~balbot_cli.pipeline.robust.RobustRun`) and
its per-sample verdicts (:func:`~balbot_cli.gate.robust_checks.sample_verdicts`) into a
:class:`RobustSummary`: the fraction of samples meeting every requirement with its 95 %
Wilson interval, the fraction failing each requirement, the worst sample of each metric,
the parameters the failures correlate with, and the region of attraction. ``to_json``
gives ``balbot robust --json`` (format :data:`ROBUST_FORMAT`), keys in written order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..catalogue import limiting
from ..pipeline.robust import RobustRun
from ..pipeline.summary_part import _Part
from ..pipeline.summary_types import LoopSummary
from ..robust import failure_correlations, wilson_interval
from .check import Check, fmt_value
from .robust_checks import SampleVerdicts, nominal_failures, sample_checks, sample_verdicts

__all__ = [
    "LOOP_METRICS",
    "ROBUST_FORMAT",
    "SCENARIO_METRICS",
    "Confidence",
    "Correlation",
    "Failing",
    "Parameter",
    "RegionSummary",
    "RobustSummary",
    "WorstSample",
    "fall_limit_note",
    "robust_summary",
]

ROBUST_FORMAT = "balbot-robust/1"
"""Format tag of ``balbot robust --json``."""

SCENARIO_METRICS = (
    # (metric, worse is larger)
    ("max_tilt_deg", True),
    ("rms_error", True),
    ("final_error", True),
    ("settling_time", True),
    ("peak_torque", True),
    ("peak_torque_requested", True),
    ("min_v", False),
    ("saturated_time", True),
)
"""The scenario metrics whose worst sample is reported."""

LOOP_METRICS = (
    ("phase_margin_deg", False),
    ("gain_margin_lower_db", True),  # negative dB: closer to 0 is worse
    ("delay_margin_s", False),
    ("disk_margin", False),
    ("peak_sensitivity_db", True),
    ("peak_complementary_db", True),
    ("max_pole_real", True),
)
"""The tilt-loop figures whose worst sample is reported."""


@dataclass(frozen=True, kw_only=True)
class Parameter(_Part):
    """A varying parameter: its name, nominal value (in its unit) and distribution."""

    name: str
    nominal: float | None
    distribution: str


@dataclass(frozen=True, kw_only=True)
class Confidence(_Part):
    """The 95 % interval of the fraction of samples meeting every requirement."""

    method: str = "Wilson score"
    low: float
    high: float


@dataclass(frozen=True, kw_only=True)
class Failing(_Part):
    """The fraction of samples failing one requirement (``scope: name``)."""

    requirement: str
    fraction_failing: float


@dataclass(frozen=True, kw_only=True)
class WorstSample(_Part):
    """The worst sample of one metric: which, its value (``None``: infinite or never), its parameters.

    ``best`` is the best sample's value of the same metric (``worst == best``: every sample
    has the same value, there is no worst one: :attr:`same_for_all`); ``breaks`` the
    requirement the worst value breaks, with its limit (``"max_tilt_deg, limit <= 10 deg"``), ``None``
    when it breaks none.
    """

    _omitted = ("stable",)
    scope: str
    metric: str
    sample: int
    value: float | None
    stable: bool | None = None
    parameters: Mapping[str, float]
    best: float | None = None
    breaks: str | None = None

    @property
    def same_for_all(self) -> bool:
        """Every sample has the worst value (no saturation at all, say): no sample is worse than another."""
        return self.value == self.best


@dataclass(frozen=True, kw_only=True)
class Correlation(_Part):
    """How a parameter correlates with failing (point-biserial r) and its mean among failing and passing."""

    parameter: str
    r: float
    mean_failing: float
    mean_passing: float


@dataclass(frozen=True, kw_only=True)
class RegionSummary(_Part):
    """The region of attraction of the nominal robot (:class:`~balbot_cli.robust.RegionMap`).

    Tilts and the largest tilt recovered from rest in degrees, rates in deg/s, the speed
    in m/s, the torque limit in N m (``None``: unlimited); ``recovered[j][i]`` is 1 for
    tilt i and rate j when the robot recovered.
    """

    tilt_deg: tuple[float, ...]
    tilt_rate_deg_s: tuple[float, ...]
    speed: float
    tau_max: float | None
    recovered: tuple[tuple[int, ...], ...]
    fraction_recovered: float
    max_tilt_at_rest_deg: float
    at_fall_limit: bool
    fall_deg: float


@dataclass(frozen=True, kw_only=True)
class RobustSummary(_Part):
    """The result of a sweep (see the module notes).

    Attributes
    ----------
    config : str
        The config's source.
    samples, seed : int
    parameters : tuple of Parameter
    model : str
        ``continuous`` (batch engine) or ``firmware`` (the firmware-faithful loop).
    region_model : str
        The loop the region of attraction is mapped in (``continuous``).
    margins_checked, sampled_loops_checked, sampled_loops_skipped : bool
        Whether each sample's tilt-loop margins, and its sampled loops, were checked
        (skipped: the config has ``[analysis] sample_time`` but no ``[firmware]``).
    passed : int
        Samples meeting every requirement.
    fraction : float or None
        ``passed / samples`` (``None`` for no samples).
    confidence_95 : Confidence
    solver_failures : int
        Samples whose batch run did not finish (counted as failing).
    requirements : tuple of Failing
    worst : tuple of WorstSample
    correlations : tuple of Correlation
    region : RegionSummary or None
    nominal_failing : tuple of str
        The requirements the nominal robot itself fails, judged as the samples are
        (:func:`~.robust_checks.nominal_failures`; empty: it meets them all).
    """

    format: str = ROBUST_FORMAT
    config: str
    samples: int
    seed: int
    parameters: tuple[Parameter, ...]
    model: str
    region_model: str = "continuous"
    margins_checked: bool
    sampled_loops_checked: bool
    sampled_loops_skipped: bool
    passed: int
    fraction: float | None
    confidence_95: Confidence
    solver_failures: int
    requirements: tuple[Failing, ...]
    worst: tuple[WorstSample, ...]
    correlations: tuple[Correlation, ...]
    region: RegionSummary | None
    nominal_failing: tuple[str, ...] = ()


def fall_limit_note(at_fall_limit: bool, fall_deg: float) -> str:
    """``"; recovered up to the fall limit ..."`` when the largest recovered tilt is the fall limit itself."""
    if not at_fall_limit:
        return ""
    return (
        f"; recovered up to the fall limit itself ([simulation] fall_deg = {fall_deg:g} deg): "
        "the robot may recover from more; raise fall_deg to look further"
    )


def _num(v: float | None) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _params(run: RobustRun, i: int) -> dict[str, float]:
    return {name: float(v) for name, v in zip(run.names, run.values[i].tolist(), strict=True)}


def _worst(run: RobustRun) -> list[WorstSample]:
    out: list[WorstSample] = []
    for name, res in run.runs.items():
        for metric, larger in SCENARIO_METRICS:
            col = np.array(res.column(metric), dtype=float)
            if metric == "settling_time":
                col = np.where(np.isnan(col), np.inf, col)  # never settled is the worst
            if col.size == 0:
                continue
            i = int(np.argmax(col) if larger else np.argmin(col))
            best = _num(np.min(col) if larger else np.max(col))
            out.append(
                WorstSample(scope=f"scenario:{name}", metric=metric, sample=run.first + i, value=_num(col[i]),
                            parameters=_params(run, i), best=best)
            )  # fmt: skip
    if run.margins is not None and run.samples:
        from ..analysis.batch_margins import FIELDS

        vals = np.array(run.margins.values, dtype=float)
        for metric, larger in LOOP_METRICS:
            if metric == "max_pole_real":
                col = np.max(run.margins.poles.real, axis=1)
            else:
                col = vals[:, FIELDS.index(metric)]
                if metric == "gain_margin_lower_db":
                    col = np.where(np.isnan(col), -np.inf, col)
                elif larger:
                    col = np.where(np.isnan(col), -np.inf, col)
                else:
                    col = np.where(np.isnan(col), np.inf, col)  # no margin (infinite) is the best
            unstable = ~np.asarray(run.margins.stable)
            if metric != "max_pole_real":
                col = np.where(unstable, -np.inf if not larger else np.inf, col)
            i = int(np.argmax(col) if larger else np.argmin(col))
            best = _num(np.min(col) if larger else np.max(col))
            out.append(
                WorstSample(scope="tilt_loop", metric=metric, sample=run.first + i, value=_num(col[i]),
                            stable=bool(run.margins.stable[i]), parameters=_params(run, i), best=best)
            )  # fmt: skip
    if run.sampled is not None and run.samples:
        out.extend(_worst_sampled(run))
    return out


def _worst_sampled(run: RobustRun) -> list[WorstSample]:
    """The worst sample of each figure of the sampled tilt loop (``[firmware]`` sweeps).

    As for the continuous loop, with ``max_growth_rate`` (1/s, the s-plane growth rate of
    the slowest mode) in place of the z-plane pole; an unstable sample is the worst of
    every margin, a missing margin (infinite) the best.
    """
    assert run.sampled is not None
    loops = [s.tilt_loop_sampled for s in run.sampled]
    stable = np.array([lp.stable for lp in loops])
    out: list[WorstSample] = []
    metrics = [(m, larger) for m, larger in LOOP_METRICS if m != "max_pole_real"] + [("max_growth_rate", True)]

    def value(lp: LoopSummary, metric: str) -> float | None:
        return lp.max_growth_rate if metric == "max_growth_rate" else lp.figure(metric)

    for metric, larger in metrics:
        missing = -np.inf if larger else np.inf
        col = np.array([missing if (v := value(lp, metric)) is None else float(v) for lp in loops])
        if metric != "max_growth_rate":
            col = np.where(stable, col, np.inf if larger else -np.inf)
        i = int(np.argmax(col) if larger else np.argmin(col))
        best = _num(np.min(col) if larger else np.max(col))
        out.append(
            WorstSample(scope="tilt_loop_sampled", metric=metric, sample=run.first + i, value=_num(col[i]),
                        stable=bool(stable[i]), parameters=_params(run, i), best=best)
        )  # fmt: skip
    return out


def _breaking(run: RobustRun, worst: list[WorstSample]) -> list[WorstSample]:
    """Each worst sample with the requirement its value breaks (re-checked as the sweep checked it)."""
    checks: dict[int, tuple[Check, ...]] = {}
    out = []
    for w in worst:
        i = w.sample - run.first
        if i not in checks:
            checks[i] = sample_checks(run, i)
        names = {r.name(part) for scope in ("loop", "scenario") for r, part in limiting(w.metric, scope=scope)}
        scope = w.scope
        if w.metric == "max_pole_real":  # the design requirement of the same name (the sample's poles)
            names, scope = {"max_pole_real"}, "design"
        broken = [c for c in checks[i] if c.scope == scope and c.name in names and not c.passed]
        if broken:
            c = broken[0]
            w = dataclasses.replace(w, breaks=f"{c.name}, limit {c.relation} {fmt_value(c.limit, c.unit)}")
        out.append(w)
    return out


def robust_summary(run: RobustRun, verdicts: SampleVerdicts | None = None) -> RobustSummary:
    """The result of a sweep (format :data:`ROBUST_FORMAT`, ``to_json`` for ``balbot robust --json``)."""
    v = sample_verdicts(run) if verdicts is None else verdicts
    cfg = run.config
    assert cfg.uncertainty is not None
    n = run.samples
    passed = v.passed
    n_pass = int(passed.sum())
    lo, hi = wilson_interval(n_pass, n)
    correlations = failure_correlations(run.names, np.asarray(run.values), ~passed)
    region = None
    if run.region is not None:
        r = run.region
        region = RegionSummary(
            tilt_deg=tuple(r.tilt_deg.tolist()),
            tilt_rate_deg_s=tuple(r.tilt_rate_deg_s.tolist()),
            speed=r.speed,
            tau_max=r.tau_max,
            recovered=tuple(tuple(row) for row in r.recovered.astype(int).tolist()),
            fraction_recovered=r.fraction,
            max_tilt_at_rest_deg=r.max_tilt_at_rest_deg,
            at_fall_limit=r.at_fall_limit,
            fall_deg=cfg.simulation.fall_deg,
        )
    return RobustSummary(
        config=cfg.source,
        samples=n,
        seed=cfg.uncertainty.seed,
        parameters=tuple(
            Parameter(name=name, nominal=cfg.uncertainty.nominal(cfg.robot, name), distribution=dist.describe())
            for name, dist in cfg.uncertainty.parameters
        ),
        model=run.model,
        margins_checked=run.margins is not None,
        sampled_loops_checked=run.sampled is not None,
        sampled_loops_skipped=run.sampled is None and run.margins is not None and cfg.analysis.sample_time is not None,
        passed=n_pass,
        fraction=n_pass / n if n else None,
        confidence_95=Confidence(low=lo, high=hi),
        solver_failures=int(v.solver.sum()),
        requirements=tuple(
            Failing(requirement=lab, fraction_failing=float(v.failed[:, j].mean()) if n else 0.0)
            for j, lab in enumerate(v.labels)
        ),
        worst=tuple(_breaking(run, _worst(run))),
        correlations=tuple(
            Correlation(parameter=c.parameter, r=c.r, mean_failing=c.mean_failing, mean_passing=c.mean_passing)
            for c in correlations
        ),
        region=region,
        nominal_failing=nominal_failures(run),
    )
