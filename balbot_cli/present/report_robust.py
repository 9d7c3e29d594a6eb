"""The report's robustness section (a config with ``[uncertainty]``): the sweep, its failures, the region map.

A context function for the partial ``_robustness.html.j2``; the report's embedding and
number-formatting helpers are passed in (this module does not import the report).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..catalogue import Scope, limiting
from ..config import Config, Limits, Requirements
from ..gate.verdict import Verdict
from .robust_text import worst_value

__all__ = ["robustness_context"]

_HIST = (
    # (scenario metric, label, unit)
    ("max_tilt_deg", "max |alpha|", "deg"),
    ("final_error", "final error d", "m"),
    ("settling_time", "settling time", "s"),
    ("peak_torque_requested", "peak |tau| requested", "N m"),
)
_LOOP_HIST = (
    # (margin field, label, unit)
    ("phase_margin_deg", "tilt loop: phase margin", "deg"),
    ("disk_margin", "tilt loop: disk margin", ""),
    ("peak_complementary_db", "tilt loop: peak |T|", "dB"),
)


def _limit_of(figure: str, scope: Scope, limits: Limits | Requirements) -> float | None:
    """The limit (of ``limits``) of the requirement that limits ``figure`` (the catalogue's)."""
    for r, _ in limiting(figure, scope=scope):
        return limits.get(r.key)
    return None


def robustness_context(
    config: Config, embed: Callable[[Any, str, str], Any], fmt: Callable[[Any], str], judged: Verdict
) -> dict[str, Any] | None:
    """Context of the robustness section, or ``None`` without a sweep to show.

    Shows the sweep of the verdict (:class:`~balbot_cli.gate.verdict.Verdict`: the
    ``[uncertainty]`` robots, each judged, and the region of attraction), as the gate
    judged it; nothing is computed here but the figures.
    """
    from ..analysis.batch_margins import FIELDS
    from .plots_robust import failure_scatter_figure, metric_histograms_figure, region_figure

    evidence = judged.robustness
    if evidence is None or evidence.run is None:
        return None
    run, verdicts, s = evidence.run, evidence.samples, evidence.summary
    assert verdicts is not None and s is not None  # a sweep is judged with its samples
    failed = ~verdicts.passed
    panels = []
    for name, res in run.runs.items():
        sc = config.scenario(name)
        for metric, label, unit in _HIST:
            panels.append((f"{name}: {label}", res.column(metric), _limit_of(metric, "scenario", sc.limits), unit))
    req = config.requirements
    if run.sampled is not None:  # a firmware sweep: the loops its firmware samples, each at its own delay
        for field, label, unit in _LOOP_HIST:
            values = np.array([np.nan if (v := s.tilt_loop_sampled.figure(field)) is None else v for s in run.sampled])
            panels.append(
                (label.replace("tilt loop", "tilt loop, sampled"), values, _limit_of(field, "loop", req), unit)
            )
    elif run.margins is not None:
        for field, label, unit in _LOOP_HIST:
            panels.append((label, run.margins.values[:, FIELDS.index(field)], _limit_of(field, "loop", req), unit))
    figures = [
        embed(
            metric_histograms_figure(panels),
            "rob-hist",
            "Key metrics over the samples; dashed red: the requirement's limit",
        )
    ]
    corr = s.correlations
    if len(corr) >= 1 and len(run.names) >= 2:
        a = corr[0].parameter
        b = corr[1].parameter if len(corr) > 1 else next(n for n in run.names if n != a)
        ia, ib = run.names.index(a), run.names.index(b)
        figures.append(
            embed(
                failure_scatter_figure(run.values[:, ia], run.values[:, ib], failed, a, b),
                "rob-scatter",
                f"Samples over {a} and {b}, the parameters failures correlate with most; crosses: failing",
            )
        )
    region_fig = None
    if run.region is not None:
        r = run.region
        tau = "unlimited" if r.tau_max is None else f"{r.tau_max:g} N m"
        region_fig = embed(
            region_figure(r.tilt_deg, r.tilt_rate_deg_s, r.recovered, r.max_tilt_at_rest_deg, tau),
            "rob-region",
            "Region of attraction of the nominal robot (continuous loop): recovered green, fell red",
        )
    ci = s.confidence_95
    return {
        "samples": s.samples,
        "seed": s.seed,
        "model": "the firmware-faithful loop" if s.model == "firmware" else "the continuous loop (batch engine)",
        "parameters": [{"name": p.name, "nominal": fmt(p.nominal), "dist": p.distribution} for p in s.parameters],
        "fraction": f"{100 * (s.fraction or 0.0):.1f} %",
        "passed": s.passed,
        "ci": f"{100 * ci.low:.1f}-{100 * ci.high:.1f} %",
        "all_passed": s.passed == s.samples,
        "margins_checked": s.margins_checked,
        "requirements": [
            {"label": r.requirement, "fraction": f"{100 * r.fraction_failing:.1f} %"}
            for r in sorted(s.requirements, key=lambda r: -r.fraction_failing)
            if r.fraction_failing > 0
        ],
        "correlations": [
            {
                "parameter": c.parameter,
                "r": f"{c.r:+.2f}",
                "failing": fmt(c.mean_failing),
                "passing": fmt(c.mean_passing),
            }
            for c in corr
        ],
        "worst": [
            {
                "scope": w.scope,
                "metric": w.metric,
                "value": worst_value(w),
                "sample": w.sample,
                "parameters": ", ".join(f"{k} = {fmt(v)}" for k, v in w.parameters.items()),
                "breaks": w.breaks,
            }
            for w in s.worst
            if not w.same_for_all
        ],
        "same_for_all": ", ".join(f"{w.scope}: {w.metric} = {worst_value(w)}" for w in s.worst if w.same_for_all),
        "nominal_failing": ", ".join(s.nominal_failing),
        "figures": figures,
        "region": None
        if run.region is None
        else {
            "figure": region_fig,
            "max_tilt": f"{run.region.max_tilt_at_rest_deg:.2f}",
            "at_fall_limit": run.region.at_fall_limit,
            "fall_deg": f"{config.simulation.fall_deg:g}",
            "fraction": f"{100 * run.region.fraction:.1f} %",
            "grid": f"{len(run.region.tilt_deg)} x {len(run.region.tilt_rate_deg_s)}",
        },
        "n_failed": int(np.sum(failed)),
    }
