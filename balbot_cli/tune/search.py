"""``balbot tune``: search the gains that meet every requirement and minimise an objective.

The search (:func:`tune`) is scipy's seeded ``differential_evolution`` over a box of
gains (:class:`~balbot_cli.tune.space.SearchSpace`, its module notes: the inner
poles, the yaw k, the outer a1, a2, a3 and a0; every searched pole left of
``max_pole_real``).

Each candidate is judged by the gate itself (:mod:`.evaluate`; the search sits above the
gate): the candidate's config goes through the pipeline's own design, the scenarios are
simulated, and the requirement checks are those of ``balbot check``
(:func:`balbot_cli.gate.requirements.evaluate`). The evaluation is staged: the linear
analysis (margins, ~1 s) runs only for candidates that pass the design and scenario
checks, and only when the config has a loop requirement or a sample time.

Ranking (:func:`rank_key`, :func:`fitness`; ``docs/tune.md``): lexicographic, smaller is
better, the feasibility rules of constrained evolutionary search with the robust
fraction in the objective:

1. the tier: 0 meets every requirement, 1 meets the nominal ones but fails a robust one
   (``min_robust_fraction``, ``min_recoverable_tilt_deg``, judged by the gate's
   :func:`~balbot_cli.gate.verdict.robustness` as ``balbot check`` judges them, only for
   candidates meeting every nominal requirement), 2 fails a nominal one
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
``parts`` contiguous parts, each evaluated by :func:`~.evaluate.evaluate_part` through an
executor (:mod:`balbot_cli.pipeline.executor`: in this process by default, or on a Dask
cluster, the executor of ``balbot robust`` too). A candidate's evaluation depends on
nothing but the candidate (the batch engine's rows are independent, the loop cache is a
memo), so the result is the same, bit for bit, for any ``parts`` and any executor.

Simulation engines (:data:`ENGINES`): ``batch`` runs the scenarios on a compiled batch
engine, many candidates with the same outer gains in one call: the ideal continuous loop
(:mod:`balbot_cli.simulation.batch`) or, for a ``[firmware]`` config, the firmware-faithful
loop (:mod:`balbot_cli.simulation.firmware_batch`, the kernel of ``balbot robust``);
``single`` uses :func:`~balbot_cli.pipeline.simulate_scenario` one candidate at a time.
The best candidates are finally confirmed by the gate's verdict of the full
pipeline (:func:`~.evaluate.confirmed`: exactly what ``balbot check`` runs and judges)
and the first that passes there is the result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..pipeline.executor import Executor, InProcess
from .evaluate import (
    ENGINES,
    TuneJob,
    confirmed,
    count_passing,
    evaluate_candidates,
    evaluate_part,
    split_parts,
    with_design_rules,
)
from .rank import TIER_ERROR, TIER_FAILS, TIER_PASSES, TIER_ROBUST, Evaluation, fitness, rank_key, scored
from .space import DEFAULT_MAX_POLE_REAL, Candidate, SearchSpace, candidate_config, pair_and_real, search_space

__all__ = [
    "DEFAULT_MAX_POLE_REAL",
    "ENGINES",
    "TIER_ERROR",
    "TIER_FAILS",
    "TIER_PASSES",
    "TIER_ROBUST",
    "Candidate",
    "Evaluation",
    "Executor",
    "SearchSpace",
    "TuneResult",
    "candidate_config",
    "evaluate_candidates",
    "evaluate_part",
    "fitness",
    "pair_and_real",
    "rank_key",
    "search_space",
    "split_parts",
    "tune",
]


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
        ``best`` passed when confirmed by the full pipeline and the gate's verdict (what ``balbot check`` runs).
    evaluations : int
        Candidates evaluated by the search.
    elapsed : float
        Wall-clock time of the search, s: not part of the result (not compared, in no
        output but ``balbot tune --timings``).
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
    model : str
        The loop the scenarios ran in: ``continuous``, or ``firmware`` (a ``[firmware]``
        config: the compiled firmware kernel with ``batch``, the Python loop with ``single``).
    """

    start: Evaluation
    best: Evaluation
    confirmed: bool
    evaluations: int
    elapsed: float = field(compare=False)
    stopped: str
    space: SearchSpace
    seed: int
    engine: str
    history: tuple[float, ...] = field(default=())
    model: str = "continuous"
    fitnesses: tuple[float, ...] = field(default=())

    @property
    def evals_per_s(self) -> float:
        """Evaluations per second of the search."""
        return self.evaluations / self.elapsed if self.elapsed > 0 else math.inf


class _Stop(Exception):
    pass


def tune(
    config: Config,
    *,
    vary: Sequence[str] | None = None,
    budget: int | None = None,
    seed: int | None = None,
    time_limit: float | None = None,
    engine: str = "batch",
    progress: Callable[[int, int, Evaluation | None], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    confirm: int = 5,
    robust: bool = False,
    samples: int | None = None,
    executor: Executor | None = None,
    parts: int | None = None,
) -> TuneResult:
    """Search the gains of ``config`` (see the module notes).

    Parameters
    ----------
    config : Config
        The config to tune (its ``[tune]`` table gives the defaults of the options below).
        The design rules ``balbot design`` warns about hold as requirements
        (:func:`~.evaluate.with_design_rules`: the time-scale separation >= 3 unless
        ``[requirements]`` sets ``min_time_scale_separation`` itself).
        Its robust requirements (``min_robust_fraction``, ``min_recoverable_tilt_deg``)
        are judged as ``balbot check`` judges them on every candidate meeting the
        nominal ones: a candidate failing one is not feasible, it ranks after every
        feasible candidate and before every nominal failure, by its robust violation.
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
    robust : bool
        Judge every candidate that meets the requirements nominally also on the
        ``[uncertainty]`` samples (:func:`~balbot_cli.tune.evaluate.count_passing`).
        Ranking (module notes): nominal tier first (meets every requirement / fails one
        / could not be evaluated); among the feasible, the number of samples failing a
        requirement, then J; among the failures, their violations (a candidate failing
        nominally but passing most samples ranks as any nominal failure). The result
        passes nominally (``balbot check``) and is the most robust seen, J deciding
        between equals. When the count sweeps the samples ``min_robust_fraction``
        sweeps, the sweep runs once per candidate.
    samples : int or None
        With ``robust``: samples per candidate (default ``[uncertainty] samples``).
    executor : Executor or None
        Runs the parts of each generation (default
        :class:`~balbot_cli.pipeline.executor.InProcess`; a Dask cluster:
        :func:`~balbot_cli.pipeline.executor.dask_executor`).
    parts : int or None
        Parts each generation is cut into (:func:`split_parts`; default 1 in this
        process, two per worker of the executor); the result does not depend on it, nor
        on the executor.
    """
    from scipy.optimize import differential_evolution

    config = with_design_rules(config)  # the rules balbot design warns about hold, unless the config relaxes them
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
    counted: int | None = None
    if robust:
        if config.uncertainty is None:
            raise ConfigError(f"{config.source}: no [uncertainty] table: nothing varies (see balbot robust --help)")
        counted = int(config.uncertainty.samples if samples is None else samples)
    n = counted or 0
    # the starting gains' count is shown beside the best even when they fail nominally
    as_configured = Candidate(poles=None, yaw_k=config.controller.yaw.k, outer=config.controller.outer)
    start = confirmed(config, as_configured, counted, always=True)
    run_parts = executor if executor is not None else InProcess()
    parts = (1 if run_parts.workers == 1 else 2 * run_parts.workers) if parts is None else parts
    if parts < 1:
        raise ValueError(f"parts must be >= 1, got {parts}")
    job = TuneJob(config=config, engine=engine, samples=counted)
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
        evs = [e for got in run_parts.map(evaluate_part, job, split_parts(cands, parts)) for e in got]
        if len(evs) != n:
            raise RuntimeError(f"the executor returned {len(evs)} evaluations for {n} candidates")
        seen.extend(evs)
        b = best()
        history.append(b.fitness if b else math.inf)
        if progress is not None:
            progress(len(seen), budget, b)
        f = np.full(S, fitness((TIER_ERROR, n, 0.0), n))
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
    passed_confirmation = False
    for ev in [e for e in ranked if e.passed][: max(1, confirm)]:
        full = confirmed(config, ev.candidate)
        if full.passed:
            # the count depends on the candidate's config only: the search's stands
            chosen = replace(full, robust=ev.robust, fitness=ev.fitness)
            passed_confirmation = True
            break
    if chosen is None and ranked:
        top = ranked[0]
        chosen = confirmed(config, top.candidate)
        if counted is not None:
            count = top.robust if chosen.nominal_passed else None
            if count is None and chosen.nominal_passed:
                count = (count_passing(candidate_config(config, top.candidate), counted), counted)
            chosen = scored(replace(chosen, robust=count), n)
    if chosen is None:
        chosen = start
    if start.passed and (not passed_confirmation or start.fitness <= chosen.fitness):
        chosen, passed_confirmation = start, True  # nothing found beats the starting gains
    return TuneResult(
        start=start,
        best=chosen,
        confirmed=passed_confirmation,
        evaluations=len(seen),
        elapsed=elapsed,
        stopped=stopped,
        space=space,
        seed=seed,
        engine=engine,
        model="continuous" if config.firmware is None else "firmware",
        history=tuple(history),
        fitnesses=tuple(e.fitness for e in seen),
    )
