"""Every verdict of balbot: ``check``, ``report``, ``robust`` and ``tune``'s confirmation (and what changed).

:func:`verdict` judges a pipeline result once: the summary, every check of the gate at
the limits it applies (the stricter of the baseline's and the config's,
:func:`~balbot_cli.gate.requirements.evaluate_gate`), and the robust requirements at those
same limits on the evidence they need (:func:`robustness`: the ``[uncertainty]`` sweep and
the largest tilt recovered from rest, computed here unless the caller hands in a sweep it
ran already). ``balbot check``, ``balbot report`` and ``balbot tune``'s confirmation show
the same rows and the same verdict for the same config and baseline; presentation shows a
:class:`Verdict` and never computes a check or runs a sweep.

Order of the rows: design, loops, scenarios, model, regression (the gate's), then the
robust requirements.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ..catalogue import keys
from ..config import Config, Requirements
from ..errors import ConfigError
from ..pipeline import PipelineResult, law_from_config, summarize
from ..pipeline import robust as sweeps
from ..pipeline.robust import RobustRun
from ..robust import RegionSettings, max_recoverable_tilt, reaches_fall_limit
from .diff import Change, summary_diff
from .requirements import Check, GateResult, evaluate_gate
from .robust_checks import SampleVerdicts, robust_requirement_checks, robust_summary, sample_verdicts

__all__ = ["Robustness", "Verdict", "robust_limits", "robustness", "verdict"]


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
    summary : dict or None
        :func:`~balbot_cli.gate.robust_checks.robust_summary` of ``run``.
    recoverable : dict or None
        The largest initial tilt recovered from rest: ``max_tilt_at_rest_deg``,
        ``at_fall_limit``, ``fall_deg`` (the region map's, or found alone); ``None`` when
        no requirement asks for it and the sweep mapped no region.
    """

    run: RobustRun | None = None
    samples: SampleVerdicts | None = None
    summary: dict[str, Any] | None = None
    recoverable: dict[str, Any] | None = None


@dataclass(frozen=True, kw_only=True)
class Verdict:
    """A judged result.

    Attributes
    ----------
    summary : dict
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
    """

    summary: dict[str, Any]
    gate: GateResult
    robustness: Robustness | None = None
    changes: tuple[Change, ...] | None = None

    @property
    def checks(self) -> tuple[Check, ...]:
        """Every check, in the order of the module notes."""
        return self.gate.checks

    @property
    def passed(self) -> bool:
        """Every requirement holds, and the gate was not weakened (or that was accepted)."""
        return self.gate.passed


def robust_limits(config: Config, limits: Mapping[str, Any]) -> Requirements:
    """The config's requirements with its robust ones at the limits the gate applies (``limits``)."""
    robust = {k: limits.get(k) for k in keys(scope="robust")}
    return dataclasses.replace(config.requirements, limits=config.requirements.limits.updated(**robust))


def _recoverable(config: Config, run: RobustRun | None) -> dict[str, Any]:
    """The largest tilt from rest: the sweep's region map's, else found alone (the same bisection)."""
    fall = config.simulation.fall_deg
    if run is not None and run.region is not None:
        r = run.region
        return {"max_tilt_at_rest_deg": r.max_tilt_at_rest_deg, "at_fall_limit": r.at_fall_limit, "fall_deg": fall}
    duration = (config.region or RegionSettings()).duration
    tilt = max_recoverable_tilt(law_from_config(config), config.simulation, duration)
    return {"max_tilt_at_rest_deg": tilt, "at_fall_limit": reaches_fall_limit(tilt, fall), "fall_deg": fall}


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
    """The checks of the robust requirements on their evidence (:func:`robustness`)."""
    if evidence is None:
        return ()
    return robust_requirement_checks(requirements, evidence.summary, evidence.recoverable)


def verdict(
    result: PipelineResult,
    baseline: Mapping[str, Any] | None = None,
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
    baseline : dict or None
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
    gate = dataclasses.replace(gate, checks=gate.checks + robust_checks(req, evidence))
    changes = None if baseline is None else summary_diff(dict(baseline), summary)
    return Verdict(summary=summary, gate=gate, robustness=evidence, changes=changes)
