"""The report's firmware section: how the firmware runs the controller, and its runs beside the ideal ones.

A small context function for the partial ``_firmware.html.j2``; the report's own
formatting and embedding helpers are passed in (this module does not import the report).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from ..gate.check import Check
from ..pipeline import PipelineResult

__all__ = ["FIRMWARE_METRICS", "firmware_context"]

FIRMWARE_METRICS = (
    ("max |\u03b1|", "max_tilt_deg", "deg"),
    ("RMS tracking error d", "rms_error", "m"),
    ("final tracking error d", "final_error", "m"),
    ("settling time (5 cm)", "settling_time", "s"),
    ("peak |\u03c4| requested", "peak_torque_requested", "N m"),
    ("peak |\u03c4| applied", "peak_torque", "N m"),
    ("time at a torque limit", "saturated_time", "s"),
    ("sgn(d_v) switches", "switches", ""),
)
"""(label, metric, unit) of the comparison table."""


def _settings_rows(cfg: Any, fmt: Callable[[Any], str]) -> list[dict[str, str]]:
    from .simulate_text import excitation_text

    fw, sn, mt = cfg.firmware, cfg.sensors, cfg.motor
    rows = [
        ("controller period (ZOH)", f"{fmt(fw.sample_time)} s ({fmt(1.0 / fw.sample_time)} Hz)"),
        ("sensor-to-torque delay", f"{fmt(fw.delay)} s"),
        (
            "velocity filter",
            "none" if fw.velocity_cutoff_hz is None else f"first order, cut-off {fmt(fw.velocity_cutoff_hz)} Hz",
        ),
    ]
    if sn is None:
        rows.append(("sensors", "exact state at each sample"))
    else:
        rows += [
            ("tilt estimate noise (sd)", f"{fmt(math.degrees(sn.tilt_noise))} deg"),
            ("gyro noise (sd) / bias", f"{fmt(math.degrees(sn.gyro_noise))} / {fmt(math.degrees(sn.gyro_bias))} deg/s"),
            ("wheel encoders", "exact angles" if sn.encoder_cpr is None else f"{sn.encoder_cpr} counts/rev"),
            ("yaw rate from", sn.yaw_rate),
            ("noise seed", str(sn.seed)),
        ]
    if fw.excitation is not None:  # in every torque of the runs below
        rows.append(("identification excitation", excitation_text(fw)))
    if mt is None:
        rows.append(("motors", "no torque-speed limit"))
    else:
        rows.append(
            (
                "motors (torque-speed line)",
                f"kt {fmt(mt.kt)} N m/A, {fmt(mt.resistance)} \u03a9, {fmt(mt.supply_voltage)} V: "
                f"stall {fmt(mt.stall_torque)} N m, no load {fmt(mt.no_load_speed)} rad/s",
            )
        )
    return [{"label": k, "value": v} for k, v in rows]


def firmware_context(
    result: PipelineResult,
    embed: Callable[[Any, str, str], Any],
    fmt: Callable[[Any], str],
    checks: Sequence[Check] = (),
) -> dict[str, Any] | None:
    """Context of the firmware section, or ``None`` for a config without ``[firmware]``.

    Parameters
    ----------
    result : PipelineResult
        With ``runs`` as the firmware runs them and, when computed, ``ideal_runs``.
    embed : callable
        ``embed(figure, key, caption) -> EmbeddedFigure`` of the report.
    fmt : callable
        The report's number formatter.
    checks : sequence of Check
        The gate's checks: a run breaking its scenario's requirements is badged with them.
    """
    from .plots_sim import firmware_comparison_figure
    from .report_scenarios import failed_requirements
    from .simulate_text import engine_text

    cfg = result.config
    if cfg.firmware is None:
        return None
    ideal = {r.scenario: r for r in result.ideal_runs}
    scenarios = []
    for i, run in enumerate(result.runs):
        other = ideal.get(run.scenario)
        rows = []
        for label, key, unit in FIRMWARE_METRICS:
            fw_v = getattr(run.metrics, key)
            id_v = None if other is None else getattr(other.metrics, key)
            rows.append(
                {
                    "label": label,
                    "firmware": "never" if fw_v is None else fmt(fw_v),
                    "ideal": "\u2013" if other is None else ("never" if id_v is None else fmt(id_v)),
                    "unit": unit,
                }
            )
        figure = None
        if other is not None:
            figure = embed(
                firmware_comparison_figure(run, other),
                f"fw{i}",
                f"Scenario {run.scenario}: tilt and tracking error, firmware loop (red) and ideal loop (black dashed)",
            )
        scenarios.append(
            {
                "name": run.scenario,
                "status": run.status,
                "ideal_status": None if other is None else other.status,
                "ideal_engine": None if other is None else engine_text(cfg, other.engine, firmware=False),
                "fell": run.metrics.fell,
                "failed": failed_requirements(checks, run.scenario),
                "rows": rows,
                "figure": figure,
            }
        )
    return {"settings": _settings_rows(cfg, fmt), "scenarios": scenarios, "has_ideal": bool(ideal)}
