"""``balbot tune``: search the gains that meet every requirement and minimise an objective.

The search (:func:`tune`) is scipy's seeded ``differential_evolution`` over a box of
gains (:class:`~balbot_cli.tune.space.SearchSpace`, its module notes: the inner
poles, the yaw k, the outer a1, a2, a3 and a0; every searched pole left of
``max_pole_real``).

Each candidate is judged by the gate itself: the candidate's config goes through the
pipeline's own design, the scenarios are simulated, and the requirement checks are those
of ``balbot check`` (``judge``, normally :func:`balbot_cli.gate.requirements.evaluate`,
passed in by the caller: the gate sits above this layer). The evaluation is staged: the
linear analysis (margins, ~1 s) runs only for candidates that pass the design and
scenario checks, and only when the config has a loop requirement or a sample time.

Ranking (:func:`rank_key`, :func:`fitness`; ``docs/tune.md``): lexicographic, smaller is
better, the feasibility rules of constrained evolutionary search with the robust
fraction in the objective:

1. the tier: 0 meets every requirement, 1 meets the nominal ones but fails a robust one
   (:data:`ROBUST_REQUIREMENTS`, judged by ``robust_gate`` as ``balbot check`` judges
   them, only for candidates meeting every nominal requirement), 2 fails a nominal one
   (or was stopped by a failing stage), 3 could not be evaluated (the design or the
   engine failed);
2. tier 0 with ``robust``: the number of ``[uncertainty]`` samples failing a requirement
   (each nominally feasible candidate is judged on all of them, with its own gains; the
   sweep of ``min_robust_fraction`` when it is the same one);
3. tier 0: the objective J (:class:`~balbot_cli.config.TuneObjective`); tier 1: the
   summed relative violations of the failed robust checks, tier 2 of the failed nominal
   checks (:func:`violation`).

So the tuned gains never trade robustness for nominal speed (among feasible candidates
the fraction comes before J), and a candidate that fails nominally, however many samples
it would pass, ranks as every nominal failure, by its violation, and is not swept: it
cannot be the result (``balbot check`` judges the nominal robot), and its violation is
what leads the search to feasible gains. Ranking nominal failures by their fraction
first was tried and made the robust search miss feasible gains that the nominal search
finds (``docs/tune.md``); with this ranking both searches are the same until the first
feasible candidate. The optimiser minimises the float :func:`fitness`, which encodes
the key exactly: ``2 (tier (N + 1) + failing) + r / (1 + r)`` with N the number of
samples (0 without ``robust``), ``r`` the third component (>= 0; ``r / (1 + r)`` < 1 is
strictly increasing, and the factor 2 keeps its round-off away from the next integer).

Parallel evaluation: differential evolution runs with ``updating="deferred"`` and
``vectorized=True``, so each generation is one call of the objective with the whole
population (scipy's ``workers=`` map does the same with ``deferred`` updating; the
vectorised call is used because it lets the batch engine run many candidates in one
call and keeps the budget and time limit in one place). A generation is cut into
``parts`` contiguous parts, each evaluated by :func:`evaluate_part` through an
``executor`` (in this process by default; a Dask cluster with
:func:`balbot_cli.tune.dask.dask_tune_executor`). A candidate's evaluation
depends on nothing but the candidate (the batch engine's rows are independent, the
loop cache is a memo), so the result is the same, bit for bit, for any ``parts`` and
any executor.

Simulation engines (:data:`ENGINES`): ``batch`` runs the scenarios on the compiled batch
engine (:mod:`balbot_cli.simulation.batch`, the ideal continuous loop, many candidates
with the same outer gains in one call); ``single`` uses :func:`simulate_scenario` (also
the firmware-faithful loop of a ``[firmware]`` config, which the batch engine does not
model). The best candidates are finally re-run by :func:`run_pipeline` (exactly what
``balbot check`` runs) and the first that passes there is the result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from ..catalogue import keys
from ..config import Config
from ..controller import InnerGains, OuterLoop
from ..errors import BalbotError, ConfigError
from ..gate.verdict import verdict
from ..pipeline import robust as sweeps
from ..pipeline.from_config import analyze_config, design_of, law_from_config, scenario_initial_state, simulate_scenario
from ..pipeline.gate_spec import gate_limits
from ..pipeline.run import run_pipeline
from ..pipeline.summary import Loops, design_summary, loops_summary, scenario_summary
from ..pipeline.summary_types import ScenarioSummary, Summary
from .space import DEFAULT_MAX_POLE_REAL, Candidate, SearchSpace, candidate_config, pair_and_real, search_space

__all__ = [
    "DEFAULT_MAX_POLE_REAL",
    "ENGINES",
    "TIER_ERROR",
    "TIER_FAILS",
    "TIER_PASSES",
    "TIER_ROBUST",
    "Candidate",
    "CheckLike",
    "Evaluation",
    "Executor",
    "RobustGate",
    "RobustJudge",
    "SearchSpace",
    "TuneResult",
    "candidate_config",
    "evaluate_candidates",
    "evaluate_part",
    "fitness",
    "in_process",
    "pair_and_real",
    "rank_key",
    "robust_requirements",
    "search_space",
    "split_parts",
    "tune",
]

ENGINES = ("batch", "single")
"""Simulation engines of the evaluation."""
TIER_PASSES, TIER_ROBUST, TIER_FAILS, TIER_ERROR = 0, 1, 2, 3
"""Tiers of the ranking (see the module notes)."""
ROBUST_REQUIREMENTS = keys(scope="robust")
"""The ``[requirements]`` judged on more than the nominal run (:class:`RobustGate`)."""


class CheckLike(Protocol):
    """What the search reads of a requirement check (:class:`balbot_cli.gate.requirements.Check`)."""

    name: str
    scope: str
    value: float | None
    limit: float
    passed: bool

    @property
    def label(self) -> str: ...


Judge = Callable[..., Sequence[Any]]
"""``judge(limits, summary) -> checks`` (:func:`balbot_cli.gate.requirements.evaluate`)."""


class RobustJudge(Protocol):
    """How ``--robust`` judges a candidate on the ``[uncertainty]`` samples.

    :class:`balbot_cli.tune.judges.RobustCount` (the sweep of ``balbot robust``
    judged by its per-sample verdicts; the gate sits above this layer).
    """

    def size(self, config: Config) -> int:
        """Number of samples each candidate is judged on."""
        ...

    def __call__(self, config: Config) -> int:
        """Number of samples meeting every requirement with the gains of ``config``."""
        ...


class RobustGate(Protocol):
    """How a candidate is judged on the robust requirements (:data:`ROBUST_REQUIREMENTS`).

    :class:`balbot_cli.tune.judges.RobustRequirements` (``balbot check``'s robust
    gate with the candidate's gains; the gate sits above this layer).
    """

    def __call__(self, config: Config, count: RobustJudge | None = None) -> tuple[int | None, Sequence[Any]]:
        """The checks of the robust requirements of ``config`` (with its gains), and the
        samples ``count`` would count as passing when the requirements ran its very
        sweep (``None`` otherwise: ``count`` runs its own)."""
        ...


def robust_requirements(config: Config) -> tuple[str, ...]:
    """The robust requirements (:data:`ROBUST_REQUIREMENTS`) ``config`` sets."""
    return tuple(k for k in ROBUST_REQUIREMENTS if config.requirements.get(k) is not None)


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
        every requirement nominally; ``None`` otherwise).
    robust_checks : tuple or None
        The checks of the robust requirements (:data:`ROBUST_REQUIREMENTS`, judged as
        ``balbot check`` judges them, only for a candidate meeting every nominal
        requirement); ``None`` when the config sets one and it was not judged, ``()``
        when it sets none.
    """

    candidate: Candidate
    gains: InnerGains | None
    checks: tuple[Any, ...]
    complete: bool
    objective: float
    fitness: float = math.nan
    error: str = ""
    robust: tuple[int, int] | None = None
    robust_checks: tuple[Any, ...] | None = ()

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
    def all_checks(self) -> tuple[Any, ...]:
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
    def failed(self) -> tuple[Any, ...]:
        """The checks that failed (nominal, then robust)."""
        return tuple(c for c in self.all_checks if not c.passed)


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


def violation(checks: Sequence[CheckLike]) -> float:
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


def _scored(ev: Evaluation, samples: int = 0) -> Evaluation:
    return replace(ev, fitness=fitness(rank_key(ev, samples), samples))


def _scenario_runs_batch(
    config: Config, cands: Sequence[Candidate], laws: Sequence[Any]
) -> list[dict[str, ScenarioSummary]]:
    """Scenario summaries of each candidate on the batch engine (grouped by outer gains)."""
    from ..simulation.batch import ReferenceSpec, simulate_batch

    out: list[dict[str, ScenarioSummary]] = [{} for _ in cands]
    groups: dict[OuterLoop, list[int]] = {}
    for i, c in enumerate(cands):
        groups.setdefault(c.outer, []).append(i)
    for scen in config.scenarios:
        spec = ReferenceSpec(kind=scen.reference, options=scen.options)
        x0 = scenario_initial_state(config, scen)
        for idx in groups.values():
            res = simulate_batch(
                laws=[laws[i] for i in idx],
                reference=spec,
                x0=np.repeat(x0[None, :], len(idx), axis=0),
                duration=scen.duration,
                settings=config.simulation,
            )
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
    judge: Judge,
    *,
    engine: str = "batch",
    cache: dict[Any, Loops] | None = None,
) -> list[Evaluation]:
    """Judge candidates by the gate's requirement checks (staged; see the module notes).

    Parameters
    ----------
    config : Config
        The config being tuned.
    cands : sequence of Candidate
        The candidates.
    judge : callable
        ``judge(limits, summary) -> checks`` (:func:`balbot_cli.gate.requirements.evaluate`;
        the limits are :func:`~balbot_cli.pipeline.gate_spec.gate_limits` of the config).
    engine : str
        ``batch`` or ``single`` (:data:`ENGINES`); a ``[firmware]`` config always runs
        ``single`` (the batch engine runs the ideal continuous loop only).
    cache : dict or None
        Loop summaries by (k10, k11, k20, k): the loops of :func:`analyze_config` depend
        on nothing else, so a search that leaves the inner and yaw gains alone analyses
        them once.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if config.firmware is not None:
        engine = "single"
    limits, scens = gate_limits(config), config.scenarios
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
        checks = tuple(judge(limits, summary))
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
            checks = tuple(judge(limits, summary))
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
    return [_scored(replace(r, robust_checks=unjudged)) for r in results if r is not None]


@dataclass(frozen=True, kw_only=True)
class TuneResult:
    """The outcome of a search.

    Attributes
    ----------
    start : Evaluation
        The config's own gains, judged the same way (by the full pipeline).
    best : Evaluation
        The best candidate (confirmed by the full pipeline when it passed).
    confirmed : bool
        ``best`` passed when re-run by :func:`run_pipeline` (what ``balbot check`` runs).
    evaluations : int
        Candidates evaluated by the search.
    elapsed : float
        Wall-clock time of the search, s.
    stopped : str
        ``budget``, ``time limit`` or ``converged``.
    space : SearchSpace
        What was searched.
    seed : int
    engine : str
    history : tuple of float
        Best fitness after each evaluation batch (a generation of the optimiser).
    fitnesses : tuple of float
        The fitness of every candidate evaluated, in the order of evaluation (the
        fingerprint of the search: equal, bit for bit, for any executor and parts).
    """

    start: Evaluation
    best: Evaluation
    confirmed: bool
    evaluations: int
    elapsed: float
    stopped: str
    space: SearchSpace
    seed: int
    engine: str
    history: tuple[float, ...] = field(default=())
    fitnesses: tuple[float, ...] = field(default=())

    @property
    def evals_per_s(self) -> float:
        """Evaluations per second of the search."""
        return self.evaluations / self.elapsed if self.elapsed > 0 else math.inf


class _Stop(Exception):
    pass


def _confirmed(config: Config, cand: Candidate, count: RobustJudge | None = None) -> Evaluation:
    """A candidate judged as ``balbot check`` judges it: :func:`run_pipeline` and the gate's
    :func:`~balbot_cli.gate.verdict.verdict` (every check, the robust ones included).

    With ``count`` (``--robust``) the candidate is also counted on the ``[uncertainty]``
    samples; when the count sweeps the samples the verdict's ``min_robust_fraction``
    sweeps, one sweep serves both.
    """
    cfg = candidate_config(config, cand)
    n = 0 if count is None else int(count.size(cfg))
    try:
        result = run_pipeline(cfg, cascade=False, loci=False)
        sweep = None
        if count is not None and cfg.uncertainty is not None and n == cfg.uncertainty.samples:
            if cfg.requirements.get("min_robust_fraction") is not None:
                sweep = sweeps.run_robust(cfg, region=False)
        judged = verdict(result, sweep=sweep)
    except BalbotError as exc:
        return Evaluation(
            candidate=cand,
            gains=None,
            checks=(),
            complete=False,
            objective=math.inf,
            error=str(exc),
        )
    checks = tuple(c for c in judged.checks if c.scope != "robust")
    robust_checks = tuple(c for c in judged.checks if c.scope == "robust")
    ev = Evaluation(
        candidate=cand,
        gains=result.design.gains,
        checks=checks,
        complete=True,
        objective=objective_of(cfg, judged.summary),
        robust_checks=robust_checks,
    )
    if count is None or not ev.nominal_passed:  # only a nominally feasible candidate is counted
        return _scored(ev, n)
    evidence = judged.robustness
    if sweep is not None and evidence is not None and evidence.summary is not None:
        passed = evidence.summary.passed
    else:
        passed = int(count(cfg))
    return _scored(replace(ev, robust=(passed, n)), n)


def _with_robust(config: Config, ev: Evaluation, robust: RobustJudge | None, gate: RobustGate | None) -> Evaluation:
    """``ev`` judged on the robust requirements (``gate``) and the ``[uncertainty]`` samples
    (``robust``) too, when it meets every nominal requirement; one sweep when ``gate``
    runs ``robust``'s."""
    cfg = candidate_config(config, ev.candidate)
    n = 0 if robust is None else int(robust.size(cfg))
    if not ev.nominal_passed:
        return _scored(replace(ev, robust=None), n)
    counted: int | None = None
    checks = ev.robust_checks
    if gate is not None and robust_requirements(config):
        counted, got = gate(cfg, robust)
        checks = tuple(got)
    if robust is None:
        return _scored(replace(ev, robust_checks=checks), n)
    passed = int(robust(cfg)) if counted is None else int(counted)
    if not 0 <= passed <= n:
        raise ValueError(f"robust judge: {passed} of {n} samples passed")
    return _scored(replace(ev, robust=(passed, n), robust_checks=checks), n)


def evaluate_part(
    config: Config,
    cands: Sequence[Candidate],
    judge: Judge,
    engine: str = "batch",
    robust: RobustJudge | None = None,
    cache: dict[Any, Loops] | None = None,
    gate: RobustGate | None = None,
) -> list[Evaluation]:
    """One unit of work of the search: :func:`evaluate_candidates`, then ``gate`` and ``robust`` on each.

    What a Dask worker runs (:mod:`balbot_cli.tune.dask`); every argument is
    picklable and the result depends on the candidates only (``cache`` is a memo).
    Only candidates meeting every nominal requirement are judged by ``gate`` (the
    robust requirements) and ``robust`` (the samples).
    """
    evs = evaluate_candidates(config, cands, judge, engine=engine, cache=cache)
    if robust is not None or gate is not None:
        evs = [_with_robust(config, e, robust, gate) for e in evs]
    return evs


Executor = Callable[
    [Config, Sequence[Sequence[Candidate]], Judge, str, RobustJudge | None, RobustGate | None],
    list[list[Evaluation]],
]
"""``(config, parts, judge, engine, robust, gate) -> evaluations of each part, in order``
(:func:`evaluate_part` of each)."""


def in_process(cache: dict[Any, Loops] | None = None) -> Executor:
    """The default executor: the parts one after the other in this process (sharing ``cache``)."""

    def run(
        config: Config,
        parts: Sequence[Sequence[Candidate]],
        judge: Judge,
        engine: str,
        robust: RobustJudge | None,
        gate: RobustGate | None,
    ) -> list[list[Evaluation]]:
        return [evaluate_part(config, part, judge, engine, robust, cache, gate) for part in parts]

    return run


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


def tune(
    config: Config,
    *,
    judge: Judge,
    vary: Sequence[str] | None = None,
    budget: int | None = None,
    seed: int | None = None,
    time_limit: float | None = None,
    engine: str = "batch",
    progress: Callable[[int, int, Evaluation | None], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    confirm: int = 5,
    robust: RobustJudge | None = None,
    executor: Executor | None = None,
    parts: int = 1,
    robust_gate: RobustGate | None = None,
) -> TuneResult:
    """Search the gains of ``config`` (see the module notes).

    Parameters
    ----------
    config : Config
        The config to tune (its ``[tune]`` table gives the defaults of the options below).
    judge : callable
        ``judge(limits, summary) -> checks``: the gate's
        :func:`~balbot_cli.gate.requirements.evaluate`.
    vary : sequence of str or None
        Gain groups to search (``inner``, ``yaw``, ``outer``).
    budget : int or None
        Most evaluations of the search.
    seed : int or None
        Seed of the optimiser (same seed, same result when the time limit is not hit).
    time_limit : float or None
        Wall-clock limit, s.
    engine : str
        ``batch`` or ``single``.
    progress : callable or None
        ``progress(evaluations, budget, best)`` after each batch of evaluations.
    clock : callable
        Monotonic clock, s (passed in for tests).
    confirm : int
        How many of the best feasible candidates are re-run by the full pipeline, best
        first, until one passes there.
    robust : RobustJudge or None
        Judge every candidate that meets the requirements nominally also on the
        ``[uncertainty]`` samples (:class:`~balbot_cli.tune.judges.RobustCount`).
        Ranking (module notes): nominal tier first (meets every requirement / fails one
        / could not be evaluated); among the feasible, the number of samples failing a
        requirement, then J; among the failures, their violations (a candidate failing
        nominally but passing most samples ranks as any nominal failure). The result
        passes nominally (``balbot check``) and is the most robust seen, J deciding
        between equals.
    executor : Executor or None
        Runs the parts of each generation (default :func:`in_process`; a Dask cluster:
        :func:`~balbot_cli.tune.dask.dask_tune_executor`).
    parts : int
        Parts each generation is cut into (:func:`split_parts`); the result does not
        depend on it, nor on the executor.
    robust_gate : RobustGate or None
        Judges the robust requirements (``min_robust_fraction``,
        ``min_recoverable_tilt_deg``) of every candidate meeting the nominal ones
        (:class:`~balbot_cli.tune.judges.RobustRequirements`); required when the
        config sets one. A candidate failing one is not feasible: it ranks after every
        feasible candidate and before every nominal failure, by its robust violation.
        With ``robust`` sweeping the same samples, the sweep runs once per candidate.
    """
    from scipy.optimize import differential_evolution

    t = config.tune
    vary = tuple(t.vary if vary is None else vary)
    budget = int(t.budget if budget is None else budget)
    seed = int(t.seed if seed is None else seed)
    limit = float(t.time_limit if time_limit is None else time_limit)
    if budget < 1:
        raise ConfigError(f"tune: budget = {budget}: expected a whole number >= 1")
    if not config.scenarios:
        raise ConfigError(f"{config.source}: tune needs at least one scenario (the objective is taken from them)")
    space = search_space(config, vary)
    needed = robust_requirements(config)
    if needed and robust_gate is None:
        raise ValueError(f"{config.source}: requirements.{needed[0]} is set: tune needs a robust_gate")
    gate = robust_gate if needed else None
    start = _confirmed(
        config, Candidate(poles=None, yaw_k=config.controller.yaw.k, outer=config.controller.outer), robust
    )
    if parts < 1:
        raise ValueError(f"parts must be >= 1, got {parts}")
    run_parts = executor if executor is not None else in_process({})
    samples = 0 if robust is None else int(robust.size(config))
    seen: list[Evaluation] = []
    history: list[float] = []
    t0 = clock()
    stopped = "converged"

    def best() -> Evaluation | None:
        return min(seen, key=lambda e: e.fitness) if seen else None

    def objective(X: np.ndarray) -> np.ndarray:
        nonlocal stopped
        X = np.atleast_2d(np.asarray(X, dtype=float).T).T  # (N, S)
        S = X.shape[1]
        left = budget - len(seen)
        if left <= 0:
            stopped = "budget"
            raise _Stop
        if clock() - t0 >= limit:
            stopped = "time limit"
            raise _Stop
        n = min(S, left)
        cands = [space.decode(X[:, j]) for j in range(n)]
        evs = [e for got in run_parts(config, split_parts(cands, parts), judge, engine, robust, gate) for e in got]
        if len(evs) != n:
            raise RuntimeError(f"the executor returned {len(evs)} evaluations for {n} candidates")
        seen.extend(evs)
        b = best()
        history.append(b.fitness if b else math.inf)
        if progress is not None:
            progress(len(seen), budget, b)
        f = np.full(S, fitness((TIER_ERROR, samples, 0.0), samples))
        f[:n] = [e.fitness for e in evs]
        if n < S:
            stopped = "budget"
            raise _Stop
        return f

    dim = len(space.names)
    pop = max(2, math.ceil(max(10, 4 * dim) / dim))  # scipy's popsize is a multiplier of dim
    try:
        differential_evolution(
            objective,  # type: ignore[arg-type]  # vectorized: (N, S) -> (S,)
            bounds=list(space.bounds),  # type: ignore[arg-type]
            rng=seed,
            popsize=pop,
            maxiter=10**6,
            tol=0.0,
            atol=0.0,
            polish=False,
            vectorized=True,
            updating="deferred",
            init="latinhypercube",
        )
    except _Stop:
        pass
    elapsed = clock() - t0
    ranked = sorted(seen, key=lambda e: e.fitness)
    chosen: Evaluation | None = None
    confirmed = False
    for ev in [e for e in ranked if e.passed][: max(1, confirm)]:
        full = _confirmed(config, ev.candidate)
        if full.passed:
            # the count depends on the candidate's config only: the search's stands
            chosen = replace(full, robust=ev.robust, fitness=ev.fitness)
            confirmed = True
            break
    if chosen is None and ranked:
        top = ranked[0]
        chosen = _confirmed(config, top.candidate)
        if robust is not None:
            counted = top.robust if chosen.nominal_passed else None
            if counted is None and chosen.nominal_passed:
                counted = (int(robust(candidate_config(config, top.candidate))), samples)
            chosen = _scored(replace(chosen, robust=counted), samples)
    if chosen is None:
        chosen = start
    if start.passed and (not confirmed or start.fitness <= chosen.fitness):
        chosen, confirmed = start, True  # nothing found beats the starting gains
    return TuneResult(
        start=start,
        best=chosen,
        confirmed=confirmed,
        evaluations=len(seen),
        elapsed=elapsed,
        stopped=stopped,
        space=space,
        seed=seed,
        engine="single" if config.firmware is not None else engine,
        history=tuple(history),
        fitnesses=tuple(e.fitness for e in seen),
    )
