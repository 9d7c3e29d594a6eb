"""The output of ``balbot robust``: one screen of the sweep's result."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from ..gate.check import Check
from ..gate.robust_summary import RobustSummary, WorstSample
from ..numfmt import NOT_APPLICABLE, fmt_margin, fmt_num, fmt_quantity

if TYPE_CHECKING:
    from ..config import Config

__all__ = ["checks_text", "compile_notice_text", "robust_json", "summary_text", "timings_text", "worst_value"]


def compile_notice_text(cfg: Config, *, samples: int, in_process: bool) -> str | None:
    """The progress line to print before a sweep whose kernel is not compiled yet, else ``None``.

    Only a sweep run in this process (``in_process``: Dask workers compile, or load, their
    own) of at least one sample waits for a compilation here; its scenarios run the firmware
    kernel with ``[firmware]``, the continuous one without
    (:func:`~balbot_cli.simulation.firmware_batch.compile_notice`: nothing is compiled or loaded).
    """
    if not in_process or samples <= 0:
        return None
    from ..simulation.firmware_batch import compile_notice

    return compile_notice(firmware=cfg.firmware is not None)


def summary_text(s: RobustSummary) -> str:
    """One screen of results."""
    from ..gate.robust_summary import fall_limit_note

    ci = s.confidence_95
    frac = s.fraction
    lines = [
        f"balbot robust: {s.config}: {s.samples} samples (seed {s.seed}), nominal gains",
        "  varying: " + ", ".join(f"{p.name} ({p.distribution})" for p in s.parameters),
        f"  meet every requirement: {s.passed} of {s.samples} = {100 * (frac or 0):.1f} % "
        f"(95 % {ci.method} interval {100 * ci.low:.1f}-{100 * ci.high:.1f} %)",
    ]
    if s.nominal_failing:
        lines.append(
            "  the nominal robot itself fails: " + ", ".join(s.nominal_failing) + " (judged as every sample is)"
        )
    if s.model == "firmware":
        lines.append(
            "  scenarios: the firmware-faithful loop of [firmware], compiled; region of attraction: the continuous loop"
        )
    if not s.margins_checked:
        lines.append("  (no loop limits in [requirements]: margins not computed)")
    elif s.sampled_loops_checked:
        lines.append("  loops: continuous, and sampled at the firmware's sample time with each sample's own delay")
    elif s.sampled_loops_skipped:
        lines.append(
            "  loops: continuous only per sample (the sampled loops of [analysis] sample_time are checked per sample "
            "only with [firmware])"
        )
    if s.solver_failures:
        lines.append(f"  batch engine could not finish {s.solver_failures} samples (counted as failing)")
    failing = [f for f in s.requirements if f.fraction_failing > 0]
    if failing:
        lines.append("  failing:")
        for f in sorted(failing, key=lambda f: -f.fraction_failing):
            lines.append(f"    {100 * f.fraction_failing:5.1f} %  {f.requirement}")
    if s.correlations:
        lines.append("  failures correlate with:")
        for c in s.correlations[:5]:
            lines.append(
                f"    {c.parameter:<8} r = {c.r:+.2f}  (mean {c.mean_failing:.4g} failing, "
                f"{c.mean_passing:.4g} passing)"
            )
    shown = [w for w in s.worst if not w.same_for_all]
    if shown:
        lines.append("  worst samples (FAILS: the value breaks a requirement):")
    for w in shown:
        params = ", ".join(f"{k}={fmt_num(v)}" for k, v in w.parameters.items())
        mark = f"  FAILS {w.breaks}" if w.breaks else ""
        lines.append(f"    {w.scope}: {w.metric} = {worst_value(w)} (sample {w.sample}: {params}){mark}")
    same = [w for w in s.worst if w.same_for_all]
    if same:
        lines.append(
            "  the same in every sample: " + ", ".join(f"{w.scope}: {w.metric} = {worst_value(w)}" for w in same)
        )
    r = s.region
    if r is not None:
        tau = "unlimited" if r.tau_max is None else f"{r.tau_max:g} N m"
        lines.append(
            f"  region of attraction (torque {tau}): {100 * r.fraction_recovered:.1f} % of the grid recovered; "
            f"largest tilt recovered from rest {r.max_tilt_at_rest_deg:.2f} deg"
            + fall_limit_note(r.at_fall_limit, r.fall_deg)
        )
    return "\n".join(lines)


def worst_value(w: WorstSample) -> str:
    """A worst sample's value with its unit (``never`` for a run that never settled, ``∞`` for no margin)."""
    from ..figures import figure, scenario_figure

    if w.scope.startswith("scenario:"):
        f = scenario_figure(w.metric)
        if w.value is None:
            return f.none_text or NOT_APPLICABLE
        return fmt_quantity(w.value, f.unit)
    if w.metric in ("max_pole_real", "max_growth_rate"):
        return fmt_quantity(w.value, "1/s")
    f = figure(w.metric)
    if w.value is None:
        return fmt_margin(None, f.unit, toward_zero=f.worse == "toward_zero")
    return fmt_quantity(w.value, f.unit)


def checks_text(checks: Sequence[Check]) -> str:
    """The robust requirements' lines under the summary (``PASS  min_robust_fraction: ...``)."""
    return "\n".join(f"  {'PASS' if c.passed else 'FAIL'}  {c.name}: {c.describe()}  ({c.detail})" for c in checks)


def robust_json(summary: RobustSummary, checks: Sequence[Check]) -> str:
    """``balbot robust --json`` (and ``robust.json``): the summary and the robust requirements' checks."""
    data = summary.to_json()
    data["checks"] = [
        {"name": c.name, "value": c.value, "limit": c.limit, "passed": c.passed, "detail": c.detail} for c in checks
    ]
    return json.dumps(data, indent=2, allow_nan=False)


def timings_text(timings: Mapping[str, float]) -> str:
    """Where the wall time of a sweep went (``--timings``, on stderr: no output carries it)."""
    t = timings
    return (
        f"balbot robust: time: sweep {t['sweep']:.2f} s (simulation {t['simulation']:.2f} s, "
        f"margins {t['margins']:.2f} s), region {t['region']:.2f} s"
    )
