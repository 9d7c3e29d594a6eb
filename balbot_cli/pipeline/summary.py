"""The result summary of a pipeline run (:mod:`.summary_types`).

:func:`summarize` turns a :class:`~balbot_cli.pipeline.run.PipelineResult` into the
:class:`~balbot_cli.pipeline.summary_types.Summary` that ``balbot check --json`` prints
(``to_json``), that a later check can use as its baseline, and that the requirement
checks, the report and the tuner read; the other functions make its parts.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass

from .. import __version__
from ..analysis import Analysis, LoopAnalysis
from ..analysis.kernel import stability_tolerance
from ..config import Config, Scenario
from ..design import DesignResult
from ..identify import LogFit
from ..simulation import Metrics, run_status
from .gate_spec import gate_limits
from .run import PipelineResult
from .settings import config_settings
from .summary_types import (
    SUMMARY_FORMAT,
    CascadeSummary,
    Coefficients,
    ConfigRef,
    DesignSummary,
    FirmwareSummary,
    LoopSummary,
    ModelLogSummary,
    ModelSummary,
    MotorSummary,
    OuterSummary,
    Pole,
    ScenarioDefinition,
    ScenarioSummary,
    SensorsSummary,
    SeparationSummary,
    Summary,
)

__all__ = [
    "SUMMARY_FORMAT",
    "Loops",
    "definition_summary",
    "design_summary",
    "firmware_summary",
    "loop_summary",
    "loops_summary",
    "model_summary",
    "scenario_summary",
    "summarize",
]


def _num(v: float | None) -> float | None:
    """JSON-safe number: numpy scalars to float, non-finite to None."""
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _pole(z: complex) -> Pole:
    z = complex(z)
    return (z.real, z.imag)


def loop_summary(la: LoopAnalysis) -> LoopSummary:
    """One loop's figures (:class:`balbot_cli.analysis.Margins`), poles and stability."""
    m = la.margins
    poles = [complex(z) for z in la.poles]
    return LoopSummary(
        stable=bool(m.stable),
        gain_margin_db=_num(m.gain_margin_db),
        gain_margin_lower_db=_num(m.gain_margin_lower_db),
        phase_margin_deg=_num(m.phase_margin_deg),
        delay_margin_s=_num(m.delay_margin_s),
        disk_margin=_num(m.disk_margin),
        peak_sensitivity_db=_num(m.peak_sensitivity_db),
        peak_complementary_db=_num(m.peak_complementary_db),
        gain_crossover_rad_s=_num(m.gain_crossover_rad_s),
        phase_crossover_rad_s=_num(m.phase_crossover_rad_s),
        phase_crossover_lower_rad_s=_num(m.phase_crossover_lower_rad_s),
        poles=tuple(_pole(z) for z in poles),
        max_pole_real=max((z.real for z in poles), default=None),
        # growth rate of the slowest closed-loop mode, 1/s (s-plane equivalent for a sampled
        # loop) and the rate below which the analysis counts a loop as stable
        max_growth_rate=max((complex(z).real for z in la.poles_s), default=None),
        stability_tolerance=stability_tolerance(la.loop),
    )


def firmware_summary(cfg: Config) -> FirmwareSummary:
    """How the scenarios were run: ``[firmware]``, ``[sensors]``, ``[motor]`` as plain values (SI)."""
    fw, sn, mt = cfg.firmware, cfg.sensors, cfg.motor
    assert fw is not None
    return FirmwareSummary(
        sample_time=fw.sample_time,
        delay=fw.delay,
        velocity_cutoff_hz=fw.velocity_cutoff_hz,
        sensors=None
        if sn is None
        else SensorsSummary(
            tilt_noise=sn.tilt_noise,
            gyro_noise=sn.gyro_noise,
            gyro_bias=sn.gyro_bias,
            encoder_cpr=sn.encoder_cpr,
            yaw_rate=sn.yaw_rate,
            seed=sn.seed,
        ),
        motor=None
        if mt is None
        else MotorSummary(kt=mt.kt, resistance=mt.resistance, supply_voltage=mt.supply_voltage),
    )


def design_summary(cfg: Config, d: DesignResult) -> DesignSummary:
    """The ``design`` part of the summary: gains, poles, yaw, outer gains, coefficients, separation."""
    o = cfg.controller.outer
    c = d.coefficients
    s = d.separation
    return DesignSummary(
        k10=d.gains.k10,
        k11=d.gains.k11,
        k20=d.gains.k20,
        poles=tuple(_pole(z) for z in d.poles),
        requested_poles=None if d.requested is None else tuple(_pole(z) for z in d.requested),
        yaw_k=d.yaw_k,
        yaw_pole=d.yaw_pole,
        feedforward=cfg.controller.yaw.feedforward,
        acceleration_feedforward=cfg.controller.inner.acceleration_feedforward,
        outer=OuterSummary(a1=o.a1, a2=o.a2, a3=o.a3, d0=o.d0, a0=o.a0),
        coefficients=Coefficients(c0=c.c0, c1=c.c1, c2=c.c2, c3=c.c3, d1=c.d1),
        separation=SeparationSummary(
            inner_rate=_num(s.inner_rate),
            outer_rate=_num(s.outer_rate),
            ratio=_num(s.ratio),
            required=s.required,
            ok=s.ok,
        ),
    )


@dataclass(frozen=True, kw_only=True)
class Loops:
    """The loop parts of a summary: the loops, the sampled ones (with their sample time and delay, s), the cascade."""

    tilt_loop: LoopSummary
    yaw_loop: LoopSummary
    sample_time: float | None
    delay: float | None
    tilt_loop_sampled: LoopSummary | None
    yaw_loop_sampled: LoopSummary | None
    cascade: CascadeSummary

    def into(self, summary: Summary) -> Summary:
        """``summary`` with these loops (the tuner adds them to a candidate judged without them)."""
        return dataclasses.replace(
            summary,
            tilt_loop=self.tilt_loop,
            yaw_loop=self.yaw_loop,
            sample_time=self.sample_time,
            delay=self.delay,
            tilt_loop_sampled=self.tilt_loop_sampled,
            yaw_loop_sampled=self.yaw_loop_sampled,
            cascade=self.cascade,
        )


def loops_summary(a: Analysis) -> Loops:
    """The loop parts of the summary of an analysis."""
    casc = a.cascade
    return Loops(
        tilt_loop=loop_summary(a.tilt),
        yaw_loop=loop_summary(a.yaw),
        sample_time=a.sample_time,
        delay=a.delay,
        tilt_loop_sampled=None if a.tilt_sampled is None else loop_summary(a.tilt_sampled),
        yaw_loop_sampled=None if a.yaw_sampled is None else loop_summary(a.yaw_sampled),
        cascade=CascadeSummary(
            available=casc.available,
            speed=_num(casc.speed),
            eigenvalues=tuple(_pole(z) for z in casc.eigenvalues),
            marginal=tuple(_pole(z) for z in casc.marginal),
            separation=_num(casc.separation),
        ),
    )


def scenario_summary(metrics: Metrics, duration: float, fall_deg: float) -> ScenarioSummary:
    """One scenario's metrics in the summary (from its :class:`~balbot_cli.simulation.Metrics`).

    ``duration`` is the last logged time (the fall time of a robot that fell), s. The
    summary adds the scenario's ``definition`` and ``engine``.
    """
    m = metrics
    return ScenarioSummary(
        max_tilt_deg=float(m.max_tilt_deg),
        rms_error=_num(m.rms_error),
        final_error=float(m.final_error),
        settling_time=_num(m.settling_time),
        peak_torque=_num(m.peak_torque),
        peak_torque_requested=_num(m.peak_torque_requested),
        min_v=_num(m.min_v),
        saturated_time=_num(m.saturated_time),
        fell=bool(m.fell),
        fell_at=_num(m.fell_at),
        switches=float(m.switches),
        status=run_status(metrics),
        fall_deg=fall_deg,
        duration=float(duration),
    )


def _jsonable(v: object) -> object:
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, complex):
        return [v.real, v.imag]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def definition_summary(scenario: Scenario) -> ScenarioDefinition:
    """What makes a scenario the experiment it is: reference, its options, start, duration.

    Its limits are not part of it (they are compared as limits).
    """
    return ScenarioDefinition(
        reference=scenario.reference,
        options={k: _jsonable(v) for k, v in scenario.options},
        initial={k: float(v) for k, v in dataclasses.asdict(scenario.initial).items()},
        duration=scenario.duration,
    )


def model_summary(fits: tuple[LogFit, ...], horizon: float) -> ModelSummary:
    """The model part of the summary: each replayed log's overall and channel fits (%; ``None``: diverged)."""
    return ModelSummary(
        horizon=float(horizon),
        logs={
            f.file: ModelLogSummary(
                fit=_num(f.overall),
                channels={c: _num(v) for c, v in zip(f.channels, f.fit, strict=True)},
                samples=f.samples,
                sample_time=float(f.sample_time),
            )
            for f in fits
        },
    )


def summarize(result: PipelineResult) -> Summary:
    """The result summary (format :data:`SUMMARY_FORMAT`).

    Parts: ``design`` (gains, poles, yaw, outer gains, coefficients, separation),
    ``tilt_loop`` and ``yaw_loop`` (margins, poles, stability), ``tilt_loop_sampled`` and
    ``yaw_loop_sampled`` (the same for the loops sampled at ``[analysis] sample_time``, or
    ``None``), ``cascade`` (eigenvalues, separation), ``limits`` (the gate's), ``firmware``
    (only for a config with ``[firmware]``: how the scenarios ran), ``scenarios`` (the
    metrics of each run, its ``definition`` and the ``engine`` that integrated it) and
    ``model`` (only for a config with ``[model_validation]``: the fit of each log) and
    ``settings`` (every setting of the config, :func:`~.settings.config_settings`).
    Infinite or missing margins are ``None``.
    """
    cfg = result.config
    scenarios = {
        run.scenario: dataclasses.replace(
            scenario_summary(run.metrics, float(run.t[-1]), cfg.simulation.fall_deg),
            definition=definition_summary(cfg.scenario(run.scenario)),
            engine=run.engine,
        )
        for run in result.runs
    }
    summary = Summary(
        balbot_version=__version__,
        config=ConfigRef(source=cfg.source, sha256=hashlib.sha256(cfg.text.encode("utf-8")).hexdigest()),
        design=design_summary(cfg, result.design),
        limits=gate_limits(cfg),
        requirements_defaulted=cfg.requirements.defaulted,
        scenarios=scenarios,
        firmware=None if cfg.firmware is None else firmware_summary(cfg),
        model=None if cfg.model_validation is None else model_summary(result.model_fits, cfg.model_validation.horizon),
        settings=config_settings(cfg),
    )
    return loops_summary(result.analysis).into(summary)
