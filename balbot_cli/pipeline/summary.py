"""The JSON-ready result summary of a pipeline run.

:func:`summarize` turns a :class:`~balbot_cli.pipeline.run.PipelineResult` into the
summary that ``balbot check --json`` prints, that a later check can use as its
baseline, and that the requirement checks and the report read.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

from .. import __version__
from ..analysis import LoopAnalysis
from ..analysis.kernel import stability_tolerance
from ..simulation import run_status
from .gate_spec import gate_limits, scenario_definition
from .run import PipelineResult

__all__ = [
    "LOOP_KEYS",
    "SUMMARY_FORMAT",
    "design_summary",
    "loops_summary",
    "scenario_summary",
    "summarize",
]

SUMMARY_FORMAT = "balbot-result/1"
"""Format tag of the summary; a baseline with another tag is refused."""

LOOP_KEYS = (
    "stable",
    "gain_margin_db",
    "gain_margin_lower_db",
    "phase_margin_deg",
    "delay_margin_s",
    "disk_margin",
    "peak_sensitivity_db",
    "peak_complementary_db",
    "gain_crossover_rad_s",
    "phase_crossover_rad_s",
    "phase_crossover_lower_rad_s",
)
"""Loop figures carried into the summary (from :class:`balbot_cli.analysis.Margins`)."""


def _num(v: Any) -> Any:
    """JSON-safe number: numpy scalars to float, non-finite to None."""
    if v is None or isinstance(v, bool):
        return v
    try:
        f = float(v)
    except (TypeError, ValueError):
        return v
    return f if math.isfinite(f) else None


def _loop_summary(la: LoopAnalysis) -> dict[str, Any]:
    m = la.margins
    out = {k: _num(getattr(m, k)) for k in LOOP_KEYS}
    poles = [complex(z) for z in la.poles]
    out["poles"] = [[z.real, z.imag] for z in poles]
    out["max_pole_real"] = max((z.real for z in poles), default=None)
    # growth rate of the slowest closed-loop mode, 1/s (s-plane equivalent for a sampled
    # loop) and the rate below which the analysis counts a loop as stable
    out["max_growth_rate"] = max((complex(z).real for z in la.poles_s), default=None)
    out["stability_tolerance"] = stability_tolerance(la.loop)
    return out


def firmware_summary(cfg: Any) -> dict[str, Any]:
    """How the scenarios were run: ``[firmware]``, ``[sensors]``, ``[motor]`` as plain values (SI)."""
    fw, sn, mt = cfg.firmware, cfg.sensors, cfg.motor
    return {
        "sample_time": fw.sample_time,
        "delay": fw.delay,
        "velocity_cutoff_hz": fw.velocity_cutoff_hz,
        "sensors": None
        if sn is None
        else {
            "tilt_noise": sn.tilt_noise,
            "gyro_noise": sn.gyro_noise,
            "gyro_bias": sn.gyro_bias,
            "encoder_cpr": sn.encoder_cpr,
            "yaw_rate": sn.yaw_rate,
            "seed": sn.seed,
        },
        "motor": None
        if mt is None
        else {"kt": mt.kt, "resistance": mt.resistance, "supply_voltage": mt.supply_voltage},
    }


def design_summary(cfg: Any, d: Any) -> dict[str, Any]:
    """The ``design`` part of the summary: gains, poles, yaw, outer gains, coefficients, separation."""
    o = cfg.controller.outer
    c = d.coefficients
    return {
        "k10": d.gains.k10,
        "k11": d.gains.k11,
        "k20": d.gains.k20,
        "poles": [[z.real, z.imag] for z in d.poles],
        "requested_poles": None if d.requested is None else [[complex(z).real, complex(z).imag] for z in d.requested],
        "yaw_k": d.yaw_k,
        "yaw_pole": d.yaw_pole,
        "feedforward": cfg.controller.yaw.feedforward,
        # only when on, as a0: the paper's law keeps its summary
        **({"acceleration_feedforward": True} if cfg.controller.inner.acceleration_feedforward else {}),
        # a0 only when the along-track term is on: the paper's law keeps its summary
        "outer": {"a1": o.a1, "a2": o.a2, "a3": o.a3, "d0": o.d0, **({"a0": o.a0} if o.a0 else {})},
        "coefficients": {"c0": c.c0, "c1": c.c1, "c2": c.c2, "c3": c.c3, "d1": c.d1},
        "separation": {
            "inner_rate": _num(d.separation.inner_rate),
            "outer_rate": _num(d.separation.outer_rate),
            "ratio": _num(d.separation.ratio),
            "required": d.separation.required,
            "ok": d.separation.ok,
        },
    }


def loops_summary(a: Any) -> dict[str, Any]:
    """The loop parts of the summary (``tilt_loop``, ``yaw_loop``, the sampled ones, ``cascade``) of an analysis."""
    casc = a.cascade
    return {
        "tilt_loop": _loop_summary(a.tilt),
        "yaw_loop": _loop_summary(a.yaw),
        "sample_time": a.sample_time,
        "delay": a.delay,
        "tilt_loop_sampled": None if a.tilt_sampled is None else _loop_summary(a.tilt_sampled),
        "yaw_loop_sampled": None if a.yaw_sampled is None else _loop_summary(a.yaw_sampled),
        "cascade": {
            "available": casc.available,
            "speed": _num(casc.speed),
            "eigenvalues": [[complex(z).real, complex(z).imag] for z in casc.eigenvalues],
            "marginal": [[complex(z).real, complex(z).imag] for z in casc.marginal],
            "separation": _num(casc.separation),
        },
    }


def scenario_summary(metrics: Any, duration: float, fall_deg: float) -> dict[str, Any]:
    """One scenario's metrics in the summary (from its :class:`~balbot_cli.simulation.Metrics`).

    ``duration`` is the last logged time (the fall time of a robot that fell), s. The
    summary adds the scenario's ``definition``.
    """
    m = metrics.as_dict()
    return {
        **{k: _num(v) for k, v in m.items()},
        "status": run_status(metrics),
        "fall_deg": fall_deg,
        "duration": float(duration),
    }


def summarize(result: PipelineResult) -> dict[str, Any]:
    """The JSON-ready result summary (format :data:`SUMMARY_FORMAT`).

    Keys: ``format``, ``balbot_version``, ``config``, ``design`` (gains, poles, yaw,
    outer gains, coefficients, separation), ``tilt_loop`` and ``yaw_loop`` (margins,
    poles, stability), ``tilt_loop_sampled`` and ``yaw_loop_sampled`` (the same for the
    loops sampled at ``[analysis] sample_time``, or ``None``), ``cascade`` (eigenvalues,
    separation), ``firmware`` (only for a config with ``[firmware]``: how the scenarios
    ran) and ``scenarios`` (the metrics of each run, its ``definition`` and the ``engine``
    that integrated it). Infinite or missing margins are ``None``.
    """
    cfg = result.config
    summary: dict[str, Any] = {
        "format": SUMMARY_FORMAT,
        "balbot_version": __version__,
        "config": {"source": cfg.source, "sha256": hashlib.sha256(cfg.text.encode("utf-8")).hexdigest()},
        "design": design_summary(cfg, result.design),
        **loops_summary(result.analysis),
        "limits": gate_limits(cfg),
        "requirements_defaulted": cfg.requirements.defaulted,
        "scenarios": {},
    }
    if cfg.firmware is not None:  # only then: the summary of a config without one is unchanged
        summary["firmware"] = firmware_summary(cfg)
    for run in result.runs:
        entry = scenario_summary(run.metrics, float(run.t[-1]), cfg.simulation.fall_deg)
        entry["definition"] = scenario_definition(cfg.scenario(run.scenario))
        entry["engine"] = run.engine
        summary["scenarios"][run.scenario] = entry
    return summary
