"""Requirements over a robust sweep: each sample checked like ``balbot check``, then the fractions.

Every sample is turned into the same result summary ``balbot check`` evaluates (its
scenario metrics, its tilt loop's margins and poles, the robot-independent yaw loop),
and :func:`balbot_cli.gate.requirements.evaluate` decides each requirement, so a sample
passes here exactly when ``balbot check`` on its exported config would pass (its design
checks aside: the sample keeps the nominal gains).

The fractions are :mod:`.robust_summary`'s; ``min_robust_fraction`` and
``min_recoverable_tilt_deg`` are judged in :mod:`.verdict`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..catalogue import requirements
from ..config import Config, Requirements
from ..pipeline.gate_spec import limits_from
from ..pipeline.robust import RobustRun
from ..pipeline.summary_types import DesignSummary, Limits, LoopSummary, ScenarioSummary, Summary
from ..simulation import Metrics
from .check import Check
from .requirements import evaluate

__all__ = [
    "SampleVerdicts",
    "judge_sample",
    "nominal_failures",
    "sample_checks",
    "sample_limits",
    "sample_summary",
    "sample_verdicts",
    "samples_csv",
]


def _sample_scenario(m: Metrics, fall_deg: float) -> ScenarioSummary:
    """A sample's run as the checks read it (its metrics as the batch engine gave them)."""
    return ScenarioSummary(
        max_tilt_deg=m.max_tilt_deg,
        rms_error=m.rms_error,
        final_error=m.final_error,
        settling_time=m.settling_time,
        peak_torque=m.peak_torque,
        peak_torque_requested=m.peak_torque_requested,
        min_v=m.min_v,
        saturated_time=m.saturated_time,
        fell=m.fell,
        fell_at=m.fell_at,
        switches=m.switches,
        fall_deg=fall_deg,
    )


def sample_summary(run: RobustRun, i: int) -> Summary:
    """Sample ``i`` as a :class:`~balbot_cli.pipeline.Summary` (the parts the checks read)."""
    fall = run.config.simulation.fall_deg
    scenarios = {name: _sample_scenario(res.metrics(i), fall) for name, res in run.runs.items()}
    g = run.law.gains
    tilt = None
    poles: tuple[tuple[float, float], ...] = ()
    if run.margins is not None:
        row = run.margins.row(i)
        zs = [complex(z) for z in run.margins.poles[i]]
        poles = tuple((z.real, z.imag) for z in zs)
        figures = {k: v for k, v in row.items() if k != "stable" and not isinstance(v, bool)}
        tilt = LoopSummary(stable=bool(row["stable"]), poles=poles, max_pole_real=max(z.real for z in zs), **figures)
    design = DesignSummary(k10=g.k10, k11=g.k11, k20=g.k20, poles=poles, yaw_k=run.law.yaw.k, yaw_pole=run.yaw_pole)
    sampled = None if run.sampled is None else run.sampled[i]
    return Summary(
        design=design,
        scenarios=scenarios,
        tilt_loop=tilt,
        yaw_loop=run.yaw_loop,
        tilt_loop_sampled=None if sampled is None else sampled.tilt_loop_sampled,
        yaw_loop_sampled=None if sampled is None else sampled.yaw_loop_sampled,
    )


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


def sample_limits(run: RobustRun) -> Limits:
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
        for c in evaluate(limits, sample_summary(run, i)):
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


def sample_checks(run: RobustRun, i: int) -> tuple[Check, ...]:
    """Every check of sample ``i`` (a row of ``run.values``), as :func:`sample_verdicts` judges it."""
    return tuple(evaluate(sample_limits(run), sample_summary(run, i)))


def judge_sample(
    config: Config, k: int, *, samples: int | None = None, seed: int | None = None
) -> tuple[RobustRun, tuple[Check, ...]]:
    """Sample ``k`` of the ``[uncertainty]`` sweep alone (``balbot robust --export-sample K``): its run,
    as the whole sweep runs it (each sample has its own seeded stream), and its checks.

    Raises
    ------
    ConfigError
        No ``[uncertainty]``, or ``k`` outside the ``samples`` (checked before any run).
    """
    from ..pipeline.robust import run_robust

    run = run_robust(config, samples=samples, seed=seed, only=k)
    return run, sample_checks(run, 0)


def nominal_failures(run: RobustRun) -> tuple[str, ...]:
    """What the nominal robot itself fails, judged as every sample is (the sweep's engine,
    the same limits): the labels of the checks it fails, and ``solver`` when a run of it
    did not finish. Empty when it meets every requirement (or the sweep has no nominal run)."""
    if run.nominal is None:
        return ()
    one = run.of(run.nominal)
    failed = [c.label for c in sample_checks(one, 0) if not c.passed]
    if any(int(res.status[0]) != 0 for res in one.runs.values()):
        failed.append("solver")
    return tuple(failed)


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
        row = [str(run.first + i), *(repr(float(x)) for x in run.values[i]), "1" if passed[i] else "0", f'"{failing}"']
        row += ["" if math.isnan(float(c[i])) else repr(float(c[i])) for c in cols]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"
