"""``balbot tune``: search the gains that meet every requirement and minimise an objective.

The search (:func:`tune`) is scipy's seeded ``differential_evolution`` over a box of
gains (:class:`SearchSpace`):

* inner loop (``inner``): three poles of eq. (33), placed by eq. (39): a pair given by
  the real part ``-sigma`` of its slower member and a damping ``zeta`` (``zeta < 1``: the
  conjugate pair ``-sigma (1 +- j sqrt(1 - zeta^2)/zeta)``; ``zeta >= 1``: the real poles
  ``-sigma`` and ``-sigma (zeta + sqrt(zeta^2 - 1))^2``; both meet at ``zeta = 1``), and
  a real pole ``-sigma3``. Every ``sigma`` is at least ``-max_pole_real``, so every
  searched pole lies left of ``max_pole_real``;
* yaw loop (``yaw``): k of eq. (29), at least ``-max_pole_real``;
* outer loop (``outer``): a1, a2, a3 of eq. (25) (and the along-track gain a0 when its
  upper bound is above 0); d0 stays as configured.

Each candidate is judged by the gate itself: the candidate's config goes through the
pipeline's own design, the scenarios are simulated, and the requirement checks are those
of ``balbot check`` (``judge``, normally :func:`balbot_cli.gate.requirements.evaluate`,
passed in by the caller: the gate sits above this layer). Its fitness is lexicographic:
a candidate that fails a requirement scores ``1e6 + 1e3 x`` the summed relative
violations (so the search first looks for feasibility), one that meets all of them its
objective J (:class:`~balbot_cli.config.TuneObjective`). The evaluation is staged: the
linear analysis (margins, ~1 s) runs only for candidates that pass the design and
scenario checks, and only when the config has a loop requirement or a sample time.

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

from ..config import Config, InnerLoop
from ..controller import InnerGains, OuterLoop
from ..errors import BalbotError, ConfigError
from .from_config import analyze_config, design_of, law_from_config, scenario_initial_state, simulate_scenario
from .gate_spec import gate_limits
from .run import run_pipeline
from .summary import design_summary, loops_summary, scenario_summary, summarize

__all__ = [
    "DEFAULT_MAX_POLE_REAL",
    "ENGINES",
    "Candidate",
    "CheckLike",
    "Evaluation",
    "SearchSpace",
    "TuneResult",
    "candidate_config",
    "evaluate_candidates",
    "search_space",
    "tune",
]

DEFAULT_MAX_POLE_REAL = -0.5
"""Searched poles lie left of this (1/s) when neither [tune] nor [requirements] says."""
ENGINES = ("batch", "single")
"""Simulation engines of the evaluation."""
INFEASIBLE = 1e6
"""Fitness offset of a candidate that fails a requirement."""
ROBUST_SCALE = 1e9
"""With ``robust``: fitness ``ROBUST_SCALE (1 - fraction) + nominal fitness`` (fraction first)."""
_LOOP_LIMITS = ("min_phase_margin_deg", "min_gain_margin_db", "min_disk_margin", "min_delay_margin_s")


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
class Evaluation:
    """A judged candidate.

    Attributes
    ----------
    candidate : Candidate
    gains : InnerGains or None
        k10, k11, k20 (``None`` when the design failed).
    checks : tuple
        The requirement checks evaluated (all of them when ``complete``).
    complete : bool
        Every requirement was evaluated (the staged evaluation stops at the first stage
        that fails).
    objective : float
        J (``inf`` when the scenarios could not be run).
    fitness : float
        What the optimiser minimises (see the module notes).
    error : str
        Why the candidate could not be evaluated ("" otherwise).
    robust_fraction : float or None
        Fraction of the ``[uncertainty]`` samples meeting every requirement (``--robust``
        only; ``None`` otherwise, and for a candidate failing the nominal requirements).
    """

    candidate: Candidate
    gains: InnerGains | None
    checks: tuple[Any, ...]
    complete: bool
    objective: float
    fitness: float
    error: str = ""
    robust_fraction: float | None = None

    @property
    def passed(self) -> bool:
        """Every requirement evaluated and met."""
        return self.complete and not self.error and all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple[Any, ...]:
        """The checks that failed."""
        return tuple(c for c in self.checks if not c.passed)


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
    if config.requirements.max_pole_real is not None and config.requirements.max_pole_real < 0:
        return float(config.requirements.max_pole_real)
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
    inner = c.inner if cand.poles is None else InnerLoop(poles=tuple(cand.poles))
    controller = replace(c, inner=inner, yaw=replace(c.yaw, k=cand.yaw_k), outer=cand.outer)
    return replace(config, controller=controller)


def _needs_analysis(config: Config) -> bool:
    """Whether the gate needs the loops: a loop limit in force, or sampled loops (firmware)."""
    limits = gate_limits(config)
    return (
        any(limits.get(k) is not None for k in (*_LOOP_LIMITS, "max_sensitivity_db"))
        or bool(limits.get("analysis.sampled_loops"))
        or config.analysis.sample_time is not None
        or config.firmware is not None
    )


def objective_of(config: Config, summary: dict) -> float:
    """J: the weighted sum over the scenarios (see :class:`~balbot_cli.config.TuneObjective`)."""
    w = config.tune.objective
    total = 0.0
    for scen in config.scenarios:
        m = summary["scenarios"][scen.name]
        settle = m["settling_time"] if m["settling_time"] is not None else scen.duration
        torque = m.get("peak_torque_requested", m.get("peak_torque"))
        tilt = m["max_tilt_deg"]
        vals = (tilt, settle, torque)
        if any(v is None or not math.isfinite(v) for v in vals):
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


def _fitness(objective: float, checks: Sequence[CheckLike], complete: bool) -> float:
    if complete and all(c.passed for c in checks):
        return min(objective, INFEASIBLE / 2)
    return INFEASIBLE + 1e3 * violation(checks)


def _scenario_runs_batch(config: Config, cands: Sequence[Candidate], laws: Sequence[Any]) -> list[dict[str, dict]]:
    """Scenario summaries of each candidate on the batch engine (grouped by outer gains)."""
    from ..simulation.batch import ReferenceSpec, simulate_batch

    out: list[dict[str, dict]] = [{} for _ in cands]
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
    cache: dict[Any, dict[str, Any]] | None = None,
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
                fitness=2 * INFEASIBLE,
                error=str(exc),
            )
            continue
        designs.append(d)
        live.append(i)
    # stage 1: design and scenario checks
    runs: dict[int, dict[str, dict]] = {}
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
                    fitness=2 * INFEASIBLE,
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
                    fitness=2 * INFEASIBLE,
                    error=str(exc),
                )
    analyse = _needs_analysis(config)
    for i in runs:
        summary: dict[str, Any] = {"design": design_summary(cfgs[i], designs[i]), "scenarios": runs[i]}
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
                    fitness=2 * INFEASIBLE,
                    error=str(exc),
                )
                continue
            summary.update(loops)
            checks = tuple(judge(limits, summary))
            complete = True
        results[i] = Evaluation(
            candidate=cands[i],
            gains=designs[i].gains,
            checks=checks,
            complete=complete,
            objective=objective,
            fitness=_fitness(objective, checks, complete),
        )
    assert all(r is not None for r in results)
    return [r for r in results if r is not None]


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

    @property
    def evals_per_s(self) -> float:
        """Evaluations per second of the search."""
        return self.evaluations / self.elapsed if self.elapsed > 0 else math.inf


class _Stop(Exception):
    pass


def _full_evaluation(config: Config, cand: Candidate, judge: Judge) -> Evaluation:
    """A candidate judged as ``balbot check`` judges it (:func:`run_pipeline`, every check)."""
    cfg = candidate_config(config, cand)
    try:
        result = run_pipeline(cfg, cascade=False, loci=False)
    except BalbotError as exc:
        return Evaluation(
            candidate=cand,
            gains=None,
            checks=(),
            complete=False,
            objective=math.inf,
            fitness=2 * INFEASIBLE,
            error=str(exc),
        )
    summary = summarize(result)
    checks = tuple(judge(summary.get("limits", gate_limits(cfg)), summary))
    objective = objective_of(cfg, summary)
    return Evaluation(
        candidate=cand,
        gains=result.design.gains,
        checks=checks,
        complete=True,
        objective=objective,
        fitness=_fitness(objective, checks, True),
    )


def _with_robust(config: Config, ev: Evaluation, robust: Callable[[Config], float]) -> Evaluation:
    """``ev`` judged on the uncertainty samples too (only when it meets the nominal requirements)."""
    if not ev.passed:
        return replace(ev, fitness=ROBUST_SCALE + ev.fitness)
    frac = float(robust(candidate_config(config, ev.candidate)))
    return replace(ev, robust_fraction=frac, fitness=ROBUST_SCALE * (1.0 - frac) + ev.fitness)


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
    robust: Callable[[Config], float] | None = None,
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
    robust : callable or None
        ``robust(config) -> fraction`` of the ``[uncertainty]`` samples meeting every
        requirement (the gate's verdicts on :func:`~balbot_cli.pipeline.robust.run_robust`).
        Each candidate that meets the nominal requirements is judged on them too, and
        the fraction ranks first (``ROBUST_SCALE (1 - fraction)`` + the nominal fitness);
        the others count as fraction 0.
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
    start = _full_evaluation(
        config, Candidate(poles=None, yaw_k=config.controller.yaw.k, outer=config.controller.outer), judge
    )
    if robust is not None:
        start = _with_robust(config, start, robust)
    cache: dict[Any, dict[str, Any]] = {}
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
        evs = evaluate_candidates(config, cands, judge, engine=engine, cache=cache)
        if robust is not None:
            evs = [_with_robust(config, e, robust) for e in evs]
        seen.extend(evs)
        b = best()
        history.append(b.fitness if b else math.inf)
        if progress is not None:
            progress(len(seen), budget, b)
        f = np.full(S, 4 * INFEASIBLE)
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
        full = _full_evaluation(config, ev.candidate, judge)
        if full.passed:
            chosen, confirmed = replace(full, robust_fraction=ev.robust_fraction, fitness=ev.fitness), True
            break
    if chosen is None:
        top = ranked[0] if ranked else start
        chosen = _full_evaluation(config, top.candidate, judge) if ranked else start
        if robust is not None and ranked:
            chosen = _with_robust(config, chosen, robust)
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
    )
