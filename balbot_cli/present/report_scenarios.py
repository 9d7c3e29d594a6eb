"""The report's simulations section: each scenario's definition, metrics and figures."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..catalogue import requirement
from ..gate.check import Check
from ..numfmt import NOT_APPLICABLE, fmt_num
from ..pipeline import PipelineResult
from .report_common import cell
from .report_figures import EmbeddedFigure

__all__ = ["failed_requirements", "scenarios_section"]


def failed_requirements(checks: Sequence[Check], scenario: str) -> list[str]:
    """The names of the requirements of scope ``scenario:<scenario>`` that fail, in order."""
    scope = f"scenario:{scenario}"
    return [c.name for c in checks if c.scope == scope and not c.passed]


_METRICS = (
    ("max |\u03b1|", "max_tilt_deg", "deg"),
    ("RMS tracking error d", "rms_error", "m"),
    ("final tracking error d", "final_error", "m"),
    ("settling time (d stays below 5 cm)", "settling_time", "s"),
    ("peak |\u03c4| per wheel, applied", "peak_torque", "N m"),
    ("peak |\u03c4| per wheel, requested by the law", "peak_torque_requested", "N m"),
    ("minimum path velocity v", "min_v", "m/s"),
    ("time at the torque limit", "saturated_time", "s"),
    ("sgn(d_v) switches", "switches", ""),
)
_INITIAL = (
    ("x", "m"),
    ("y", "m"),
    ("theta", "rad"),
    ("alpha", "rad"),
    ("v", "m/s"),
    ("theta_dot", "rad/s"),
    ("alpha_dot", "rad/s"),
)


_OPTION_UNITS = {"radius": "m", "center": "m", "speed": "m/s", "start": "m", "heading": "rad", "size": "m",
                 "period": "s"}  # fmt: skip


def _fmt_option(name: str, value: Any) -> str:
    unit = _OPTION_UNITS.get(name, "")
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return fmt_num(value)
    if isinstance(value, int | float):
        text = f"{fmt_num(value)} {unit}".strip()
        if name == "heading":
            text += f" ({fmt_num(math.degrees(value))} deg)"
        return text
    if isinstance(value, Sequence):
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            return f"({', '.join(fmt_num(v) for v in value)}) {unit}".strip()
        return f"{len(value)} waypoints"
    return str(value)


def scenarios_section(
    result: PipelineResult, figures: Mapping[str, EmbeddedFigure], checks: Sequence[Check] = ()
) -> list[dict[str, Any]]:
    """The simulations section: per scenario its definition, metrics and figures.

    ``checks`` are the gate's (:attr:`~balbot_cli.gate.GateResult.checks`): a scenario
    whose own requirements fail is badged with them (``fails max_tilt_deg``), not ``ok``,
    which only says that the robot did not fall.
    """
    from .plots_sim import SIM_FIGURES
    from .simulate_text import engine_text

    cfg = result.config
    out = []
    for i, run in enumerate(result.runs):
        scen = cfg.scenario(run.scenario)
        m = run.metrics
        name = run.scenario
        rows = []
        for label, field, unit in _METRICS:
            none = "never" if field == "settling_time" else NOT_APPLICABLE
            rows.append({"label": label, "value": cell(f"scenario.{name}.{field}", getattr(m, field), none=none),
                         "unit": unit})  # fmt: skip
        rows.append(
            {
                "label": "fell over",
                "value": {
                    "key": f"scenario.{name}.fell",
                    "text": f"yes, at t = {fmt_num(m.fell_at)} s" if m.fell else "no",
                },
                "unit": "",
            }
        )
        rows.append({"label": "simulated time", "value": cell(f"scenario.{name}.duration", float(run.t[-1])),
                     "unit": "s"})  # fmt: skip
        rows.append({"label": "right-hand-side evaluations", "value": cell(f"scenario.{name}.nfev", run.nfev),
                     "unit": ""})  # fmt: skip
        options = [{"name": k, "value": _fmt_option(k, v)} for k, v in scen.options]
        initial = ", ".join(f"{k} = {fmt_num(getattr(scen.initial, k))} {u}" for k, u in _INITIAL)
        limits = [f"{k} = {fmt_num(v)} {requirement(k).unit}" for k, v in scen.limits.values]
        out.append(
            {
                "id": f"scenario-{i + 1}",
                "name": name,
                "status": run.status,
                "fell": m.fell,
                "failed": failed_requirements(checks, name),
                "reference": scen.reference,
                "options": options,
                "initial": initial,
                "duration": fmt_num(scen.duration),
                "limits": ", ".join(limits) or "none",
                "engine": engine_text(cfg, run.engine, firmware=cfg.firmware is not None),
                "metrics": rows,
                "figures": [
                    figures[f"scenario/{i}/{stem}"] for stem, _ in SIM_FIGURES if f"scenario/{i}/{stem}" in figures
                ],
            }
        )
    return out
