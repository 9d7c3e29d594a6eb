"""How ``balbot tune`` judges a candidate: by the gate itself (see :mod:`balbot_cli.tune.search`'s module notes).

The staged evaluation (:func:`evaluate_candidates`: the design and scenario checks on the
batch engine, the loops only for candidates passing those), the robust requirements and
``--robust``'s count on the nominally feasible ones (:func:`judge_robust`), one unit of
work of a generation (:func:`evaluate_part`, what an executor runs) and the confirmation
of the best candidates by the gate's verdict of the full pipeline (:func:`confirm`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..catalogue import keys, requirement
from ..config import Config
from ..controller import OuterLoop
from ..errors import BalbotError
from ..gate.requirements import evaluate
from ..gate.robust_checks import sample_verdicts
from ..gate.verdict import robust_checks, robustness, verdict
from ..pipeline import robust as sweeps
from ..pipeline.from_config import analyze_config, design_of, law_from_config, scenario_initial_state, simulate_scenario
from ..pipeline.gate_spec import gate_limits
from ..pipeline.run import run_pipeline
from ..pipeline.summary import Loops, design_summary, loops_summary, scenario_summary
from ..pipeline.summary_types import ScenarioSummary, Summary
from .rank import Evaluation, scored
from .space import Candidate, candidate_config

__all__ = [
    "DESIGN_RULES",
    "ENGINES",
    "ROBUST_REQUIREMENTS",
    "TuneJob",
    "confirmed",
    "count_passing",
    "evaluate_candidates",
    "evaluate_part",
    "judge_robust",
    "objective_of",
    "robust_requirements",
    "split_parts",
    "with_design_rules",
]

ENGINES = ("batch", "single")
"""Simulation engines of the evaluation."""
ROBUST_REQUIREMENTS = keys(scope="robust")
"""The ``[requirements]`` judged on more than the nominal run (:func:`judge_robust`)."""


@dataclass(frozen=True)
class TuneJob:
    """What every unit of the search needs besides its candidates (sent once to each Dask worker).

    Attributes
    ----------
    config : Config
        The config being tuned.
    engine : str
        ``batch`` or ``single`` (:data:`ENGINES`).
    samples : int or None
        ``--robust``: every nominally feasible candidate is counted on this many
        ``[uncertainty]`` samples (``None``: not counted).
    memo : dict
        Loop summaries by (k10, k11, k20, k): the loops depend on nothing else, so a
        search that leaves the inner and yaw gains alone analyses them once (per process).
    """

    config: Config
    engine: str = "batch"
    samples: int | None = None
    memo: dict[tuple[float, float, float, float], Loops] = field(default_factory=dict, compare=False, repr=False)


DESIGN_RULES = ("min_time_scale_separation",)
"""The rules ``balbot design`` warns about that the poles' box does not already hold (every
searched pole lies left of ``max_pole_real``, :mod:`.space`): as requirements at their
catalogue defaults (the inner loop 3x faster than the outer), unless the config sets them."""


def with_design_rules(config: Config) -> Config:
    """``config`` with :data:`DESIGN_RULES` as requirements, at their defaults, where it sets none of
    its own; a config that writes one (``min_time_scale_separation = 1.5``, say) relaxes it explicitly."""
    missing = {k: requirement(k).default for k in DESIGN_RULES if config.requirements.get(k) is None}
    if not missing:
        return config
    limits = config.requirements.limits.updated(**missing)
    return replace(config, requirements=replace(config.requirements, limits=limits))


def robust_requirements(config: Config) -> tuple[str, ...]:
    """The robust requirements (:data:`ROBUST_REQUIREMENTS`) ``config`` sets."""
    return tuple(k for k in ROBUST_REQUIREMENTS if config.requirements.get(k) is not None)


def _needs_analysis(config: Config) -> bool:
    """Whether the gate needs the loops: a loop limit in force, or sampled loops (firmware)."""
    limits = gate_limits(config)
    return (
        any(limits.get(k) is not None for k in keys(scope="loop"))
        or bool(limits.get("analysis.sampled_loops"))
        or config.analysis.sample_time is not None
        or config.firmware is not None
    )


def objective_of(config: Config, summary: Summary) -> float:
    """J: the weighted sum over the scenarios (see :class:`~balbot_cli.config.TuneObjective`)."""
    w = config.tune.objective
    total = 0.0
    for scen in config.scenarios:
        m = summary.scenarios[scen.name]
        settle = m.settling_time if m.settling_time is not None else scen.duration
        torque, tilt = m.peak_torque_requested, m.max_tilt_deg
        if torque is None or not all(math.isfinite(v) for v in (tilt, settle, torque)):
            return math.inf
        total += w.max_tilt_deg * tilt + w.settling_time * settle + w.peak_torque * torque
    return total


def _scenario_runs_batch(
    config: Config, cands: Sequence[Candidate], laws: Sequence[Any]
) -> list[dict[str, ScenarioSummary]]:
    """Scenario summaries of each candidate on a compiled batch engine (grouped by outer gains): the
    continuous loop's, or with ``[firmware]`` the firmware loop's (the kernel ``balbot robust`` runs,
    :func:`~balbot_cli.simulation.firmware_batch.simulate_firmware_batch`: the sampled controller, its
    delay, the sensors and the motor, each row as the single firmware run to 1e-6)."""
    from ..simulation.batch import ReferenceSpec, simulate_batch
    from ..simulation.firmware_batch import simulate_firmware_batch

    def run(ls: list[Any], spec: ReferenceSpec, x0: np.ndarray, duration: float) -> Any:
        if config.firmware is None:
            return simulate_batch(laws=ls, reference=spec, x0=x0, duration=duration, settings=config.simulation)
        return simulate_firmware_batch(
            laws=ls, reference=spec, x0=x0, duration=duration, settings=config.simulation,
            firmware=config.firmware, sensors=config.sensors, motor=config.motor,
        )  # fmt: skip

    out: list[dict[str, ScenarioSummary]] = [{} for _ in cands]
    groups: dict[OuterLoop, list[int]] = {}
    for i, c in enumerate(cands):
        groups.setdefault(c.outer, []).append(i)
    for scen in config.scenarios:
        spec = ReferenceSpec(kind=scen.reference, options=scen.options)
        x0 = scenario_initial_state(config, scen)
        for idx in groups.values():
            res = run([laws[i] for i in idx], spec, np.repeat(x0[None, :], len(idx), axis=0), scen.duration)
            for row, i in enumerate(idx):
                if int(res.status[row]) != 0:
                    raise _EngineFailure(
                        i, f"scenario {scen.name}: the batch engine stopped (status {res.status[row]})"
                    )
                m = res.metrics(row)
                duration = m.fell_at if m.fell and m.fell_at is not None else scen.duration
                out[i][scen.name] = scenario_summary(m, duration, config.simulation.fall_deg)
    return out


class _EngineFailure(Exception):
    def __init__(self, index: int, message: str):
        super().__init__(message)
        self.index = index


def evaluate_candidates(
    config: Config,
    cands: Sequence[Candidate],
    *,
    engine: str = "batch",
    cache: dict[tuple[float, float, float, float], Loops] | None = None,
) -> list[Evaluation]:
    """Judge candidates by the gate's requirement checks (staged; see the module notes).

    The checks are the gate's (:func:`balbot_cli.gate.requirements.evaluate` at the
    config's :func:`~balbot_cli.pipeline.gate_spec.gate_limits`), on the candidate's
    design and scenarios first, then, for a candidate passing those, on its loops.

    Parameters
    ----------
    config : Config
        The config being tuned.
    cands : sequence of Candidate
        The candidates.
    engine : str
        ``batch`` or ``single`` (:data:`ENGINES`); with ``[firmware]`` ``batch`` is the
        compiled firmware loop, ``single`` the Python one.
    cache : dict or None
        Loop summaries by (k10, k11, k20, k): the loops of :func:`analyze_config` depend
        on nothing else, so a search that leaves the inner and yaw gains alone analyses
        them once.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    # the model requirements judge the config's robot against its logs, which no candidate's gains
    # change: the confirmation's verdict judges them (its pipeline replays the logs)
    model = set(keys(scope="model"))
    limits = {k: v for k, v in gate_limits(config).items() if k not in model}
    scens = config.scenarios
    results: list[Evaluation | None] = [None] * len(cands)
    cfgs: list[Config] = []
    designs: list[Any] = []
    live: list[int] = []
    for i, cand in enumerate(cands):
        cfg = candidate_config(config, cand)
        cfgs.append(cfg)
        try:
            d = design_of(cfg)
        except BalbotError as exc:
            designs.append(None)
            results[i] = Evaluation(
                candidate=cand,
                gains=None,
                checks=(),
                complete=False,
                objective=math.inf,
                error=str(exc),
            )
            continue
        designs.append(d)
        live.append(i)
    # stage 1: design and scenario checks
    runs: dict[int, dict[str, ScenarioSummary]] = {}
    if engine == "batch" and live:
        laws = [law_from_config(cfgs[i]) for i in live]
        pending = list(live)
        while pending:
            try:
                got = _scenario_runs_batch(config, [cands[i] for i in pending], [laws[live.index(i)] for i in pending])
            except _EngineFailure as exc:
                bad = pending[exc.index]
                results[bad] = Evaluation(
                    candidate=cands[bad],
                    gains=designs[bad].gains,
                    checks=(),
                    complete=False,
                    objective=math.inf,
                    error=str(exc),
                )
                pending.remove(bad)
                continue
            runs.update(zip(pending, got, strict=True))
            pending = []
    else:
        for i in live:
            try:
                rs = {}
                for scen in scens:
                    r = simulate_scenario(cfgs[i], scen.name)
                    rs[scen.name] = scenario_summary(r.metrics, float(r.t[-1]), config.simulation.fall_deg)
                runs[i] = rs
            except BalbotError as exc:
                results[i] = Evaluation(
                    candidate=cands[i],
                    gains=designs[i].gains,
                    checks=(),
                    complete=False,
                    objective=math.inf,
                    error=str(exc),
                )
    analyse = _needs_analysis(config)
    for i in runs:
        summary = Summary(design=design_summary(cfgs[i], designs[i]), scenarios=runs[i])
        checks = evaluate(limits, summary)
        objective = objective_of(config, summary)
        complete = not analyse
        if analyse and all(c.passed for c in checks):
            # stage 2: the linear analysis, only for candidates that pass everything else
            g = designs[i].gains
            key = (g.k10, g.k11, g.k20, cands[i].yaw_k)
            try:
                loops = cache.get(key) if cache is not None else None
                if loops is None:
                    loops = loops_summary(analyze_config(cfgs[i], gains=g, cascade=False, loci=False))
                    if cache is not None:
                        cache[key] = loops
            except BalbotError as exc:
                results[i] = Evaluation(
                    candidate=cands[i],
                    gains=designs[i].gains,
                    checks=checks,
                    complete=False,
                    objective=objective,
                    error=str(exc),
                )
                continue
            summary = loops.into(summary)
            checks = evaluate(limits, summary)
            complete = True
        results[i] = Evaluation(
            candidate=cands[i],
            gains=designs[i].gains,
            checks=checks,
            complete=complete,
            objective=objective,
        )
    assert all(r is not None for r in results)
    unjudged = None if robust_requirements(config) else ()  # judged by evaluate_part's robust stage
    return [scored(replace(r, robust_checks=unjudged)) for r in results if r is not None]


def count_passing(config: Config, samples: int) -> int:
    """``--robust``'s count: how many of ``samples`` ``[uncertainty]`` robots meet every requirement
    with the gains of ``config`` (the sweep of ``balbot robust`` without the region map, each sample
    judged by the gate's :func:`~balbot_cli.gate.robust_checks.sample_verdicts`)."""
    run = sweeps.run_robust(config, samples=samples, region=False)
    return int(np.count_nonzero(sample_verdicts(run).passed))


def judge_robust(job: TuneJob, ev: Evaluation) -> Evaluation:
    """``ev`` judged on the robust requirements (as the gate judges them, :func:`~balbot_cli.gate.verdict.robustness`)
    and counted on ``job.samples`` samples, when it meets every nominal requirement.

    When the count sweeps the samples ``min_robust_fraction`` sweeps, one sweep serves both;
    the largest tilt from rest is found by its bisection alone (the figure the region map
    would give).
    """
    n = job.samples or 0
    if not ev.nominal_passed:
        return scored(replace(ev, robust=None), n)
    cfg = candidate_config(job.config, ev.candidate)
    run = None
    checks = ev.robust_checks
    if robust_requirements(cfg):
        if cfg.requirements.get("min_robust_fraction") is not None and cfg.uncertainty is not None:
            run = sweeps.run_robust(cfg, region=False)
        checks = robust_checks(cfg.requirements, robustness(cfg, run=run))
    if job.samples is None:
        return scored(replace(ev, robust_checks=checks), n)
    if run is not None and run.samples == n:
        passed = int(np.count_nonzero(sample_verdicts(run).passed))
    else:
        passed = count_passing(cfg, n)
    return scored(replace(ev, robust=(passed, n), robust_checks=checks), n)


def evaluate_part(job: TuneJob, cands: Sequence[Candidate]) -> list[Evaluation]:
    """One unit of work of the search: :func:`evaluate_candidates`, then :func:`judge_robust` on each.

    What an :class:`~balbot_cli.pipeline.executor.Executor` runs (``fn(job, part)``); the
    result depends on the candidates only (the job's memo saves work, nothing else).
    """
    evs = evaluate_candidates(job.config, cands, engine=job.engine, cache=job.memo)
    if job.samples is not None or robust_requirements(job.config):
        evs = [judge_robust(job, e) for e in evs]
    return evs


def confirmed(config: Config, cand: Candidate, samples: int | None = None, *, always: bool = False) -> Evaluation:
    """A candidate judged as ``balbot check`` judges it: :func:`run_pipeline` and the gate's
    :func:`~balbot_cli.gate.verdict.verdict` (every check, the robust ones included).

    With ``samples`` (``--robust``) a nominally feasible candidate is also counted on that
    many ``[uncertainty]`` samples, and with ``always`` a failing one too (the starting
    gains, shown beside the best: the count ranks nothing outside tier 0); when they are
    the samples the verdict's ``min_robust_fraction`` sweeps, one sweep serves both.
    """
    cfg = candidate_config(config, cand)
    n = samples or 0
    try:
        result = run_pipeline(cfg, cascade=False, loci=False)
        sweep = None
        if samples is not None and cfg.uncertainty is not None and n == cfg.uncertainty.samples:
            if cfg.requirements.get("min_robust_fraction") is not None:
                sweep = sweeps.run_robust(cfg, region=False)
        judged = verdict(result, sweep=sweep)
    except BalbotError as exc:
        return Evaluation(candidate=cand, gains=None, checks=(), complete=False, objective=math.inf, error=str(exc))
    ev = Evaluation(
        candidate=cand,
        gains=result.design.gains,
        checks=tuple(c for c in judged.checks if c.scope != "robust"),
        complete=True,
        objective=objective_of(cfg, judged.summary),
        robust_checks=tuple(c for c in judged.checks if c.scope == "robust"),
    )
    if samples is None or not (ev.nominal_passed or always):  # a nominally feasible candidate is counted
        return scored(ev, n)
    evidence = judged.robustness
    if sweep is not None and evidence is not None and evidence.summary is not None:
        passed = evidence.summary.passed
    else:
        passed = count_passing(cfg, n)
    return scored(replace(ev, robust=(passed, n)), n)


def split_parts(items: Sequence[Any], parts: int) -> list[list[Any]]:
    """``items`` cut into at most ``parts`` contiguous, non-empty parts of near-equal size (order kept)."""
    n = len(items)
    k = max(1, min(int(parts), n))
    size, extra = divmod(n, k)
    out: list[list[Any]] = []
    i = 0
    for j in range(k):
        m = size + (1 if j < extra else 0)
        if m:
            out.append(list(items[i : i + m]))
        i += m
    return out
