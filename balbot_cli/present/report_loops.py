"""The report's analysis section: every loop's margins, poles, root-locus ranges and the cascade."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..figures import LOOP_FIGURES, Figure
from ..numfmt import NOT_APPLICABLE, fmt_margin, fmt_num
from ..pipeline import PipelineResult
from .report_common import cell, fmt_list
from .report_figures import ANALYSIS_FIGURES, EmbeddedFigure

__all__ = ["analysis_section"]


_MARGIN_ROWS: tuple[tuple[str, Figure], ...] = tuple(
    (("\u2003" if f.parent else "") + f.label, f) for f in LOOP_FIGURES
)
"""The analysis table's rows: every loop figure of the schema, qualifiers indented."""


def _margin_text(m: Any, f: Figure) -> str:
    value = getattr(m, f.key)
    if f.worse == "none" and f.parent is not None:  # a crossover frequency
        if getattr(m, f.parent) is None:
            return NOT_APPLICABLE  # the margin it belongs to does not exist
        return fmt_num(value, none=NOT_APPLICABLE)
    return fmt_margin(f.shown(value), toward_zero=f.worse == "toward_zero")  # the rule analyze's table follows


def _loops(a: Any) -> list[tuple[str, str, Any]]:
    """(key, heading, LoopAnalysis) of every analysed loop, in a fixed order."""
    out = [("tilt_loop", "tilt/velocity @u2", a.tilt), ("yaw_loop", "yaw @u1", a.yaw)]
    if a.tilt_sampled is not None:
        out.append(("tilt_sampled", "tilt sampled", a.tilt_sampled))
    if a.yaw_sampled is not None:
        out.append(("yaw_sampled", "yaw sampled", a.yaw_sampled))
    if a.cascade.available:
        for la in a.cascade.loops:
            where = la.loop.name.removeprefix("cascade-")
            out.append((f"cascade_{where}", f"whole cascade @{where}", la))
    return out


def _locus_name(rl: Any) -> tuple[str, str]:
    names = {
        "tilt": ("all tilt gains \u00d7 \u03ba", ""),
        "k10": ("k10", "N m/rad"),
        "k11": ("k11", "N m s/rad"),
        "k20": ("k20", "N m s/m"),
        "yaw": ("yaw gain k", "1/s"),
    }
    return names.get(rl.name, (rl.name, ""))


def analysis_section(result: PipelineResult, figures: Mapping[str, EmbeddedFigure]) -> dict[str, Any]:
    """The analysis section: the margins table of every loop, poles, root-locus ranges, cascade, figures."""
    a = result.analysis
    loops = _loops(a)
    header = [{"key": key, "title": title, "description": la.loop.description} for key, title, la in loops]
    rows = [
        {
            "label": "closed loop",
            "unit": "",
            "bad": not all(la.margins.stable for _, _, la in loops),
            "cells": [
                {"key": f"{key}.stable", "text": "stable" if la.margins.stable else "UNSTABLE"} for key, _, la in loops
            ],
        }
    ]
    for label, f in _MARGIN_ROWS:
        cells = []
        for key, _, la in loops:
            m = la.margins
            text = _margin_text(m, f) if m.stable else NOT_APPLICABLE
            cells.append({"key": f"{key}.{f.shown_key}", "text": text})
        rows.append({"label": label, "unit": f.shown_unit, "bad": False, "cells": cells})
    rows.append(
        {
            "label": "Nyquist: ccw encirclements of -1 / unstable open-loop poles",
            "unit": "",
            "bad": False,
            "cells": [
                {
                    "key": f"{key}.encirclements",
                    "text": f"{la.margins.encirclements} / {la.margins.open_loop_unstable_poles}",
                }
                for key, _, la in loops
            ],
        }
    )
    poles = [
        {
            "key": f"{key}.poles",
            "title": title,
            "domain": "z" if la.loop.discrete else "s",
            "text": fmt_list(la.poles),
        }
        for key, title, la in loops
    ]
    loci = []
    for rl in a.loci:
        name, unit = _locus_name(rl)
        dp = [complex(z) for z in rl.design_poles]
        stable = all(abs(z) < 1.0 for z in dp) if rl.discrete else all(z.real < 0.0 for z in dp)
        lo = None if rl.lower is None else rl.lower.kappa
        hi = None if rl.upper is None else rl.upper.kappa
        row = {
            "name": name,
            "unit": unit,
            "nominal": cell(f"locus.{rl.name}.nominal", rl.nominal_gain),
            "stable": stable,
            "lower": cell(f"locus.{rl.name}.lower", lo, none="0"),
            "upper": cell(f"locus.{rl.name}.upper", hi),
            "gain_lower": fmt_num(None if lo is None else lo * rl.nominal_gain, none="0"),
            "gain_upper": fmt_num(None if hi is None else hi * rl.nominal_gain),
            "crossings": len(rl.crossings),
        }
        if not stable:  # no stable interval around the design
            row["lower"] = {"key": f"locus.{rl.name}.lower", "text": NOT_APPLICABLE}
            row["upper"] = {"key": f"locus.{rl.name}.upper", "text": NOT_APPLICABLE}
            row["gain_lower"] = row["gain_upper"] = NOT_APPLICABLE
        loci.append(row)
    c = a.cascade
    cascade: dict[str, Any] = {"available": c.available, "reason": c.reason}
    if c.available:
        cascade.update(
            {
                "speed": cell("cascade.speed", c.speed),
                "eigenvalues": {"key": "cascade.eigenvalues", "text": fmt_list(c.eigenvalues)},
                "inner": {"key": "cascade.inner_poles", "text": fmt_list(c.inner_poles)},
                "outer": {"key": "cascade.outer_poles", "text": fmt_list(c.outer_poles)},
                "marginal": {"key": "cascade.marginal", "text": fmt_list(c.marginal)},
                "separation": cell("cascade.separation", c.separation, none="n/a (an unstable mode)"),
                "states": list(c.states),
            }
        )
    fig_keys = [k for k, _, _ in ANALYSIS_FIGURES]
    return {
        "gains_line": (
            f"k10 = {fmt_num(a.gains.k10)} N m/rad, k11 = {fmt_num(a.gains.k11)} N m s/rad, "
            f"k20 = {fmt_num(a.gains.k20)} N m s/m, yaw k = {fmt_num(a.yaw_k)} 1/s"
        ),
        "v0": fmt_num(a.v0),
        "sampled": None
        if a.sample_time is None
        else f"Ts = {fmt_num(a.sample_time)} s, plant-input delay {fmt_num(a.delay)} s (ZOH)",
        "notes": list(a.notes),
        "header": header,
        "rows": rows,
        "poles": poles,
        "loci": loci,
        "cascade": cascade,
        "figures": [figures[f"analysis/{k}"] for k in fig_keys if f"analysis/{k}" in figures],
    }
