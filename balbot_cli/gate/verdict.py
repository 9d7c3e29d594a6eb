"""Every verdict of balbot: ``check``, ``report``, ``robust`` and ``tune``'s confirmation (and what changed).

:func:`verdict` judges a pipeline result once: the summary, every check of the gate at
the limits it applies (the stricter of the baseline's and the config's,
:func:`~balbot_cli.gate.requirements.evaluate_gate`), and the robust requirements at those
same limits on the evidence they need (:func:`robustness`: the ``[uncertainty]`` sweep and
the largest tilt recovered from rest, computed here unless the caller hands in a sweep it
ran already). ``balbot check``, ``balbot report`` and ``balbot tune``'s confirmation show
the same rows and the same verdict for the same config and baseline; presentation shows a
:class:`Verdict` and never computes a check or runs a sweep.

Order of the rows: design, loops, scenarios, model, regression (the gate's), the config's
own checks (:data:`CONFIG_CHECKS`), then the robust requirements.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..analysis import Analysis
from ..catalogue import keys, requirement
from ..config import Config, Requirements
from ..errors import ConfigError
from ..pipeline import PipelineResult, Summary, law_from_config, run_pipeline, summarize
from ..pipeline import robust as sweeps
from ..pipeline.executor import Executor
from ..pipeline.robust import RobustRun
from ..pipeline.summary_types import Limits
from ..robust import RegionSettings, max_recoverable_tilt, reaches_fall_limit
from .check import Check, GateResult, at_least
from .diff import Change, summary_diff
from .firmware_target import firmware_target_checks, firmware_target_warnings
from .model_gate import model_validation_warnings
from .requirements import evaluate_gate
from .robust_checks import SampleVerdicts, sample_verdicts
from .robust_summary import RobustSummary, fall_limit_note, robust_summary

__all__ = [
    "RecoverableTilt",
    "Robustness",
    "Verdict",
    "judge_config",
    "judge_sweep",
    "robust_checks",
    "robust_limits",
    "robustness",
    "verdict",
]


@dataclass(frozen=True, kw_only=True)
class RecoverableTilt:
    """The largest initial tilt recovered from rest (degrees), whether it is the fall limit itself, that limit."""

    max_tilt_at_rest_deg: float
    at_fall_limit: bool
    fall_deg: float

    def note(self) -> str:
        """What the number means when it is the fall limit (:func:`~.robust_summary.fall_limit_note`)."""
        return fall_limit_note(self.at_fall_limit, self.fall_deg)


@dataclass(frozen=True, kw_only=True)
class Robustness:
    """What the robust requirements are judged on (and the report's robustness section shows).

    Attributes
    ----------
    run : RobustRun or None
        The ``[uncertainty]`` sweep (``None``: not run; no ``[uncertainty]``, or nothing
        asked for it).
    samples : SampleVerdicts or None
        Which sample of ``run`` meets which requirement.
    summary : RobustSummary or None
        :func:`~balbot_cli.gate.robust_summary.robust_summary` of ``run``.
    recoverable : RecoverableTilt or None
        The largest initial tilt recovered from rest (the region map's, or found alone);
        ``None`` when no requirement asks for it and the sweep mapped no region.
    """

    run: RobustRun | None = None
    samples: SampleVerdicts | None = None
    summary: RobustSummary | None = None
    recoverable: RecoverableTilt | None = None


@dataclass(frozen=True, kw_only=True)
class Verdict:
    """A judged result.

    Attributes
    ----------
    summary : Summary
        The result summary (:func:`~balbot_cli.pipeline.summarize`).
    gate : GateResult
        Every check, the robust ones included, what the candidate loosened, the limits
        applied.
    robustness : Robustness or None
        The evidence of the robust requirements (``None``: neither a robust requirement
        nor a shown sweep).
    changes : tuple of Change or None
        Every compared figure against the baseline (:func:`~balbot_cli.gate.diff.summary_diff`;
        ``None`` without one).
    warnings : tuple of str
        What the config's own checks warn about without failing it (:data:`CONFIG_WARNINGS`).
    """

    summary: Summary
    gate: GateResult
    robustness: Robustness | None = None
    changes: tuple[Change, ...] | None = None
    warnings: tuple[str, ...] = ()

    @property
    def checks(self) -> tuple[Check, ...]:
        """Every check, in the order of the module notes."""
        return self.gate.checks

    @property
    def passed(self) -> bool:
        """Every requirement holds, and the gate was not weakened (or that was accepted)."""
        return self.gate.passed


CONFIG_CHECKS: tuple[Callable[[Config], tuple[Check, ...]], ...] = (firmware_target_checks,)
"""Checks of the config itself, beyond its ``[requirements]`` (a firmware target's step time
against the sample period, say): each ``check(config) -> checks`` is judged in every verdict,
its rows before the robust ones."""

CONFIG_WARNINGS: tuple[Callable[[Config], Sequence[str]], ...] = (firmware_target_warnings, model_validation_warnings)
"""What a config's own checks warn about without failing it: each ``warn(config) -> lines``
(the verdict carries them, the commands print them on stderr)."""


def robust_limits(config: Config, limits: Limits) -> Requirements:
    """The config's requirements with its robust ones at the limits the gate applies (``limits``)."""
    robust = {k: None if (v := limits.get(k)) is None else float(v) for k in keys(scope="robust")}
    return dataclasses.replace(config.requirements, limits=config.requirements.limits.updated(**robust))


def _recoverable(config: Config, run: RobustRun | None) -> RecoverableTilt:
    """The largest tilt from rest: the sweep's region map's, else found alone (the same bisection)."""
    fall = config.simulation.fall_deg
    if run is not None and run.region is not None:
        r = run.region
        return RecoverableTilt(
            max_tilt_at_rest_deg=r.max_tilt_at_rest_deg, at_fall_limit=r.at_fall_limit, fall_deg=fall
        )
    duration = (config.region or RegionSettings()).duration
    tilt = max_recoverable_tilt(
        law_from_config(config), config.simulation, duration, firmware=sweeps.firmware_plant(config)
    )
    return RecoverableTilt(max_tilt_at_rest_deg=tilt, at_fall_limit=reaches_fall_limit(tilt, fall), fall_deg=fall)


def robustness(
    config: Config,
    requirements: Requirements | None = None,
    *,
    run: RobustRun | None = None,
    show: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Robustness | None:
    """The evidence of the robust requirements of ``requirements`` (default the config's).

    Parameters
    ----------
    config : Config
        The config judged (its gains, its ``[uncertainty]``, its ``[robust.region]``).
    requirements : Requirements or None
        The robust limits to judge (:func:`robust_limits`: the gate's).
    run : RobustRun or None
        The ``[uncertainty]`` sweep of this config when the caller ran it already.
    show : bool
        Sweep the ``[uncertainty]`` robots (and map ``[robust.region]``) even when no
        requirement needs them: the report shows them.
    progress : callable or None
        Called with ``"robust sweep"`` before a sweep is run here.

    Raises
    ------
    ConfigError
        ``min_robust_fraction`` without an ``[uncertainty]`` table.
    """
    req = config.requirements if requirements is None else requirements
    fraction, tilt = req.get("min_robust_fraction"), req.get("min_recoverable_tilt_deg")
    if fraction is not None and config.uncertainty is None:
        raise ConfigError(
            f"{config.source}: requirements.min_robust_fraction = {fraction:g}: "
            "needs an [uncertainty] table (the robots to sample)"
        )
    if run is None and config.uncertainty is not None and (fraction is not None or show):
        if progress is not None:
            progress("robust sweep")
        run = sweeps.run_robust(config, region=show or tilt is not None)
    if run is None and tilt is None:
        return None
    samples = None if run is None else sample_verdicts(run)
    summary = None if run is None else robust_summary(run, samples)
    recoverable = None
    if tilt is not None or (run is not None and run.region is not None):
        recoverable = _recoverable(config, run)
    return Robustness(run=run, samples=samples, summary=summary, recoverable=recoverable)


def robust_checks(requirements: Requirements, evidence: Robustness | None) -> tuple[Check, ...]:
    """``min_robust_fraction`` on the sweep's summary, ``min_recoverable_tilt_deg`` on the largest tilt
    recovered from rest (the evidence of :func:`robustness`). Both hold at equality; the fraction is
    the point estimate, not the confidence bound."""
    out = []
    fraction_limit = requirements.get("min_robust_fraction")
    summary = None if evidence is None else evidence.summary
    if fraction_limit is not None:
        if summary is None:
            raise ValueError("min_robust_fraction is judged on a sweep: none was given")
        frac, ci = summary.fraction, summary.confidence_95
        out.append(
            Check(
                name="min_robust_fraction",
                scope="robust",
                value=frac,
                limit=fraction_limit,
                unit=requirement("min_robust_fraction").unit,
                passed=frac is not None and at_least(frac, fraction_limit),
                relation=">=",
                detail=f"{summary.passed} of {summary.samples} samples meet every requirement "
                f"(95 % CI {ci.low:.3f}-{ci.high:.3f})",
            )
        )
    tilt_limit = requirements.get("min_recoverable_tilt_deg")
    if tilt_limit is not None:
        recoverable = None if evidence is None else evidence.recoverable
        value = None if recoverable is None else recoverable.max_tilt_at_rest_deg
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
                + ("" if recoverable is None else recoverable.note()),
            )
        )
    return tuple(out)


def verdict(
    result: PipelineResult,
    baseline: Summary | None = None,
    *,
    accept_loosened: bool = False,
    sweep: RobustRun | None = None,
    show_robustness: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Verdict:
    """The verdict of a pipeline result (see the module notes).

    Parameters
    ----------
    result : PipelineResult
        The candidate's design, analysis and runs.
    baseline : Summary or None
        The baseline's summary (:mod:`balbot_cli.gate.baseline`).
    accept_loosened : bool
        Accept the limits the candidate loosened (``--accept-loosened``).
    sweep : RobustRun or None
        The ``[uncertainty]`` sweep of the candidate's config, when the caller ran it.
    show_robustness : bool
        Sweep the ``[uncertainty]`` robots even when no requirement needs them (the
        report shows them).
    progress : callable or None
        Stage callback (``"robust sweep"``).
    """
    summary = summarize(result)
    gate = evaluate_gate(summary, baseline, accept_loosened=accept_loosened)
    req = robust_limits(result.config, gate.limits)
    evidence = robustness(result.config, req, run=sweep, show=show_robustness, progress=progress)
    own = tuple(c for check in CONFIG_CHECKS for c in check(result.config))
    gate = dataclasses.replace(gate, checks=gate.checks + own + robust_checks(req, evidence))
    changes = None if baseline is None else summary_diff(baseline, summary)
    warnings = tuple(w for warn in CONFIG_WARNINGS for w in warn(result.config))
    return Verdict(summary=summary, gate=gate, robustness=evidence, changes=changes, warnings=warnings)


def judge_config(
    config: Config,
    baseline: Summary | None = None,
    *,
    accept_loosened: bool = False,
    for_report: bool = False,
    progress: Callable[[str], None] | None = None,
    tick: Callable[[float], None] | None = None,
    analysed: Callable[[Analysis], None] | None = None,
) -> tuple[PipelineResult, Verdict]:
    """A config run through the pipeline and judged: what ``balbot check`` and ``balbot report`` compute.

    Parameters
    ----------
    config : Config
        The candidate.
    baseline : Summary or None
        The baseline's summary (:func:`~balbot_cli.gate.baseline.baseline_of`).
    accept_loosened : bool
        Accept the limits the candidate loosened (``--accept-loosened``).
    for_report : bool
        Also compute what the report shows: the root loci, the ideal loop beside a
        ``[firmware]`` one, the ``[uncertainty]`` sweep (the one the gate judges).
    progress, tick : callable or None
        Stage and fraction callbacks (:func:`~balbot_cli.pipeline.run_pipeline`).
    analysed : callable or None
        Called with the analysis before the scenarios run (the report's figures are
        drawn meanwhile).
    """
    result = run_pipeline(config, progress=progress, tick=tick, loci=for_report, ideal=for_report, analysed=analysed)
    judged = verdict(result, baseline, accept_loosened=accept_loosened, show_robustness=for_report, progress=progress)
    return result, judged


def judge_sweep(
    config: Config,
    *,
    samples: int | None = None,
    seed: int | None = None,
    chunk: int = sweeps.DEFAULT_CHUNK,
    executor: Executor | None = None,
    progress: Callable[[int], None] | None = None,
    region: bool = True,
) -> tuple[Robustness, tuple[Check, ...]]:
    """``balbot robust``: the ``[uncertainty]`` sweep (:func:`~balbot_cli.pipeline.robust.run_robust`, the
    options are its own), its evidence and the checks of the config's robust requirements on it, judged
    as ``balbot check`` judges them (the largest tilt from rest found alone without a region map)."""
    run = sweeps.run_robust(
        config, samples=samples, seed=seed, chunk=chunk, executor=executor, progress=progress, region=region
    )
    evidence = robustness(config, run=run)
    assert evidence is not None  # a sweep was run
    return evidence, robust_checks(config.requirements, evidence)
