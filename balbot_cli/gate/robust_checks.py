"""Requirements over a robust sweep: each sample checked like ``balbot check``, then the fractions.

Every sample is turned into the same result summary ``balbot check`` evaluates (its
scenario metrics, its tilt loop's margins and poles, the robot-independent yaw loop),
and :func:`balbot_cli.gate.requirements.evaluate` decides each requirement, so a sample
passes here exactly when ``balbot check`` on its exported config would pass (its design
checks aside: the sample keeps the nominal gains).

``min_robust_fraction`` compares the fraction of samples meeting every requirement
(the point estimate, not the confidence bound) with the limit; ``min_recoverable_tilt_deg``
the largest tilt recovered from rest in the region of attraction. Both hold at equality.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..catalogue import requirement, requirements
from ..config import Config, Requirements
from ..pipeline.gate_spec import limits_from
from ..pipeline.robust import RobustRun
from ..robust import ROBOT_KEYS, failure_correlations, robot_of, wilson_interval
from .requirements import Check, at_least, evaluate

__all__ = [
    "ROBUST_FORMAT",
    "SampleVerdicts",
    "fall_limit_note",
    "robust_requirement_checks",
    "robust_summary",
    "sample_limits",
    "sample_verdicts",
    "samples_csv",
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


def _num(v: float | None) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _sample_summary(run: RobustRun, i: int) -> dict[str, Any]:
    """Sample ``i`` in the form of :func:`balbot_cli.pipeline.summarize` (the parts the checks read)."""
    cfg = run.config
    scen: dict[str, Any] = {}
    for name, res in run.runs.items():
        m = res.metrics(i).as_dict()
        m["fall_deg"] = cfg.simulation.fall_deg
        scen[name] = m
    out: dict[str, Any] = {"scenarios": scen, "yaw_loop": run.yaw_loop}
    if run.margins is not None:
        row = run.margins.row(i)
        poles = [complex(z) for z in run.margins.poles[i]]
        tilt: dict[str, Any] = dict(row)
        tilt["poles"] = [[z.real, z.imag] for z in poles]
        tilt["max_pole_real"] = max(z.real for z in poles)
        out["tilt_loop"] = tilt
        out["design"] = {"poles": tilt["poles"], "yaw_pole": run.yaw_pole}
    else:
        out["design"] = {"poles": [], "yaw_pole": run.yaw_pole}
    if run.sampled is not None:
        out.update(run.sampled[i])
    return out


@dataclass(frozen=True, kw_only=True)
class SampleVerdicts:
    """Which sample meets which requirement.

    Attributes
    ----------
    labels : tuple of str
        Requirement labels (``scope: name`` of :class:`~balbot_cli.gate.requirements.Check`).
    failed : numpy.ndarray of bool, shape (n, len(labels))
        ``failed[i, j]``: sample i fails requirement j.
    solver : numpy.ndarray of bool, shape (n,)
        The batch engine could not finish a run of the sample (chattering sgn(d_v) or
        a vanishing step): counted as failing.
    """

    labels: tuple[str, ...]
    failed: np.ndarray
    solver: np.ndarray

    @property
    def passed(self) -> np.ndarray:
        """Samples meeting every requirement."""
        return np.asarray(~self.failed.any(axis=1) & ~self.solver, dtype=bool)


def sample_limits(run: RobustRun) -> dict[str, Any]:
    """The flat limits (:func:`~balbot_cli.pipeline.gate_spec.limits_from`) each sample is checked against.

    Those of the config that the catalogue judges per sample
    (:attr:`~balbot_cli.catalogue.Requirement.per_sample`: not what a sample cannot change
    or the sweep does not compute, such as the nominal design's time-scale separation and
    the robust limits themselves), no regression limits (no baseline), and only the
    scenario limits when the margins were not computed. The sampled loops are checked
    when the sweep computed them (``[firmware]``, each sample at its own delay); with only
    ``[analysis] sample_time`` they are not (the batch margins are those of the
    continuous loop).
    """
    cfg = run.config
    req = cfg.requirements
    judged = [r.key for r in requirements() if r.per_sample and (run.margins is not None or r.scope == "scenario")]
    req = Requirements(limits=req.limits.only(judged))
    sampled = run.sampled is not None
    return limits_from(req, cfg.scenarios, fall_deg=cfg.simulation.fall_deg, sampled_loops=sampled)


def sample_verdicts(run: RobustRun) -> SampleVerdicts:
    """Evaluate the config's requirements on every sample (:func:`sample_limits`)."""
    limits = sample_limits(run)
    labels: list[str] = []
    index: dict[str, int] = {}
    rows: list[list[str]] = []
    for i in range(run.samples):
        failing = []
        for c in evaluate(limits, _sample_summary(run, i)):
            if c.label not in index:
                index[c.label] = len(labels)
                labels.append(c.label)
            if not c.passed:
                failing.append(c.label)
        rows.append(failing)
    failed = np.zeros((run.samples, len(labels)), dtype=bool)
    for i, failing in enumerate(rows):
        for lab in failing:
            failed[i, index[lab]] = True
    solver = np.zeros(run.samples, dtype=bool)
    for res in run.runs.values():
        solver |= res.status != 0
    return SampleVerdicts(labels=tuple(labels), failed=failed, solver=solver)


def _params(run: RobustRun, i: int) -> dict[str, float]:
    return {name: float(v) for name, v in zip(run.names, run.values[i].tolist(), strict=True)}


def _worst(run: RobustRun) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for name, res in run.runs.items():
        for metric, larger in SCENARIO_METRICS:
            col = np.array(res.column(metric), dtype=float)
            if metric == "settling_time":
                col = np.where(np.isnan(col), np.inf, col)  # never settled is the worst
            if col.size == 0:
                continue
            i = int(np.argmax(col) if larger else np.argmin(col))
            out.append(
                {
                    "scope": f"scenario:{name}",
                    "metric": metric,
                    "sample": i,
                    "value": _num(col[i]),
                    "parameters": _params(run, i),
                }
            )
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
            out.append(
                {
                    "scope": "tilt_loop",
                    "metric": metric,
                    "sample": i,
                    "value": _num(col[i]),
                    "stable": bool(run.margins.stable[i]),
                    "parameters": _params(run, i),
                }
            )
    if run.sampled is not None and run.samples:
        out.extend(_worst_sampled(run))
    return out


def _worst_sampled(run: RobustRun) -> list[dict[str, Any]]:
    """The worst sample of each figure of the sampled tilt loop (``[firmware]`` sweeps).

    As for the continuous loop, with ``max_growth_rate`` (1/s, the s-plane growth rate of
    the slowest mode) in place of the z-plane pole; an unstable sample is the worst of
    every margin, a missing margin (infinite) the best.
    """
    assert run.sampled is not None
    loops = [s["tilt_loop_sampled"] for s in run.sampled]
    stable = np.array([bool(lp["stable"]) for lp in loops])
    out: list[dict[str, Any]] = []
    metrics = [(m, larger) for m, larger in LOOP_METRICS if m != "max_pole_real"] + [("max_growth_rate", True)]
    for metric, larger in metrics:
        missing = -np.inf if larger else np.inf
        col = np.array([missing if lp[metric] is None else float(lp[metric]) for lp in loops])
        if metric != "max_growth_rate":
            col = np.where(stable, col, np.inf if larger else -np.inf)
        i = int(np.argmax(col) if larger else np.argmin(col))
        out.append(
            {
                "scope": "tilt_loop_sampled",
                "metric": metric,
                "sample": i,
                "value": _num(col[i]),
                "stable": bool(stable[i]),
                "parameters": _params(run, i),
            }
        )
    return out


def robust_summary(run: RobustRun, verdicts: SampleVerdicts | None = None) -> dict[str, Any]:
    """The JSON-ready result of a sweep (format :data:`ROBUST_FORMAT`)."""
    v = sample_verdicts(run) if verdicts is None else verdicts
    cfg = run.config
    assert cfg.uncertainty is not None
    n = run.samples
    passed = v.passed
    n_pass = int(passed.sum())
    lo, hi = wilson_interval(n_pass, n)
    failed_any = ~passed
    correlations = failure_correlations(run.names, np.asarray(run.values), failed_any)
    region = None
    if run.region is not None:
        r = run.region
        region = {
            "tilt_deg": r.tilt_deg.tolist(),
            "tilt_rate_deg_s": r.tilt_rate_deg_s.tolist(),
            "speed": r.speed,
            "tau_max": r.tau_max,
            "recovered": r.recovered.astype(int).tolist(),
            "fraction_recovered": r.fraction,
            "max_tilt_at_rest_deg": r.max_tilt_at_rest_deg,
            "at_fall_limit": r.at_fall_limit,
            "fall_deg": cfg.simulation.fall_deg,
        }
    return {
        "format": ROBUST_FORMAT,
        "config": cfg.source,
        "samples": n,
        "seed": cfg.uncertainty.seed,
        "parameters": [
            {"name": name, "nominal": cfg.uncertainty.nominal(cfg.robot, name), "distribution": dist.describe()}
            for name, dist in cfg.uncertainty.parameters
        ],
        "model": run.model,
        "region_model": "continuous",
        "margins_checked": run.margins is not None,
        "sampled_loops_checked": run.sampled is not None,
        "sampled_loops_skipped": run.sampled is None
        and run.margins is not None
        and cfg.analysis.sample_time is not None,
        "passed": n_pass,
        "fraction": n_pass / n if n else None,
        "confidence_95": {"method": "Wilson score", "low": lo, "high": hi},
        "solver_failures": int(v.solver.sum()),
        "requirements": [
            {"requirement": lab, "fraction_failing": float(v.failed[:, j].mean()) if n else 0.0}
            for j, lab in enumerate(v.labels)
        ],
        "worst": _worst(run),
        "correlations": [
            {"parameter": c.parameter, "r": c.r, "mean_failing": c.mean_failing, "mean_passing": c.mean_passing}
            for c in correlations
        ],
        "region": region,
        "seconds": run.seconds,
    }


def samples_csv(run: RobustRun, verdicts: SampleVerdicts) -> str:
    """One row per sample: index, parameters, pass, failed requirements, every scenario metric (and margins)."""
    from ..analysis.batch_margins import FIELDS

    head = ["sample", *run.names, "passed", "failed"]
    cols = []
    for name, res in run.runs.items():
        for metric in res.columns:
            if metric in ("status", "nfev"):
                continue
            head.append(f"{name}.{metric}")
            cols.append(res.column(metric))
    if run.margins is not None:
        head.append("tilt_loop.stable")
        cols.append(np.asarray(run.margins.stable, dtype=float))
        head.append("tilt_loop.max_pole_real")
        cols.append(np.max(run.margins.poles.real, axis=1))
        for j, f in enumerate(FIELDS):
            head.append(f"tilt_loop.{f}")
            cols.append(run.margins.values[:, j])
    lines = [",".join(head)]
    passed = verdicts.passed
    for i in range(run.samples):
        failing = ";".join(lab for j, lab in enumerate(verdicts.labels) if verdicts.failed[i, j])
        if verdicts.solver[i]:
            failing = ";".join(x for x in (failing, "solver") if x)
        row = [str(i), *(repr(float(x)) for x in run.values[i]), "1" if passed[i] else "0", f'"{failing}"']
        row += ["" if math.isnan(float(c[i])) else repr(float(c[i])) for c in cols]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def robust_requirement_checks(
    limits: Requirements, summary: dict[str, Any] | None, recoverable: dict[str, Any] | None
) -> tuple[Check, ...]:
    """``min_robust_fraction`` on a sweep's :func:`robust_summary`, ``min_recoverable_tilt_deg``
    on the largest tilt recovered from rest (``recoverable``: ``max_tilt_at_rest_deg``,
    ``at_fall_limit``, ``fall_deg``; :func:`balbot_cli.gate.verdict.robustness` finds both)."""
    out = []
    fraction_limit = limits.get("min_robust_fraction")
    if fraction_limit is not None:
        if summary is None:
            raise ValueError("min_robust_fraction is judged on a sweep: none was given")
        frac = summary["fraction"]
        ci = summary["confidence_95"]
        out.append(
            Check(
                name="min_robust_fraction",
                scope="robust",
                value=frac,
                limit=fraction_limit,
                unit=requirement("min_robust_fraction").unit,
                passed=frac is not None and at_least(frac, fraction_limit),
                relation=">=",
                detail=f"{summary['passed']} of {summary['samples']} samples meet every requirement "
                f"(95 % CI {ci['low']:.3f}-{ci['high']:.3f})",
            )
        )
    tilt_limit = limits.get("min_recoverable_tilt_deg")
    if tilt_limit is not None:
        value = None if recoverable is None else recoverable["max_tilt_at_rest_deg"]
        out.append(
            Check(
                name="min_recoverable_tilt_deg",
                scope="robust",
                value=value,
                limit=tilt_limit,
                unit=requirement("min_recoverable_tilt_deg").unit,
                passed=value is not None and at_least(value, tilt_limit),
                relation=">=",
                detail="largest initial tilt recovered from rest (region of attraction, nominal robot)"
                + fall_limit_note(recoverable),
            )
        )
    return tuple(out)


def fall_limit_note(region: dict[str, Any] | None) -> str:
    """``"; every tilt below the fall limit ..."`` when the largest recovered tilt is the fall limit."""
    if not region or not region.get("at_fall_limit"):
        return ""
    return (
        f"; recovered up to the fall limit itself ([simulation] fall_deg = {region['fall_deg']:g} deg): "
        "the robot may recover from more; raise fall_deg to look further"
    )


def sample_robot_values(run: RobustRun, i: int, config: Config) -> dict[str, Any]:
    """The full robot of sample ``i`` (every [robot] key) for reports."""
    robot = robot_of(config.robot, run.names, run.values[i])
    return {k: getattr(robot, k) for k in ROBOT_KEYS}
