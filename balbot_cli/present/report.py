"""The HTML report of ``balbot report``: data preparation and rendering.

:func:`build_context` turns a :class:`~balbot_cli.pipeline.PipelineResult` (and an
optional baseline summary) into a dict of already-formatted strings and embedded
figures; the Jinja2 templates in ``reports/templates/`` (installed as the package data
``balbot_cli/_templates``) only lay it out. Nothing here prints, reads the clock or
the environment: the caller passes a :class:`ReportEnvironment`.

Every number goes through :func:`fmt_num` (4 significant digits), complex numbers
through :func:`fmt_complex`; the tests compare the HTML with the JSON outputs of
``balbot design/analyze/simulate`` through the same functions. Table cells that show
a figure carry a ``data-k`` attribute naming it (e.g. ``tilt_loop.phase_margin_deg``).

The output is deterministic: figures have fixed sizes, SVG ids come from a fixed
``svg.hashsalt`` and are prefixed per figure (so that inline SVGs never share an id),
and the SVG/PNG files carry no date or software metadata.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import math
import re
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

from .. import __version__
from ..config import DEFAULT_CONFIG_NAME
from ..controller import outer_law
from ..errors import BalbotError
from ..figures import LOOP_FIGURES, Figure
from ..gate.requirements import GateResult
from ..numfmt import INFINITE, NOT_APPLICABLE, fmt_complex, fmt_num

__all__ = [
    "TEMPLATE_NAMES",
    "EmbeddedFigure",
    "Report",
    "ReportEnvironment",
    "ReportError",
    "build_context",
    "embed_figure",
    "figure_data",
    "figure_workers",
    "fmt_complex",
    "fmt_num",
    "make_report",
    "render_figures",
    "render_html",
    "submit_analysis_figures",
    "template_dir",
    "verdict_line",
]

TEMPLATE_NAMES: tuple[str, ...] = (
    "base.html.j2",
    "_macros.html.j2",
    "_verdict.html.j2",
    "_robot.html.j2",
    "_design.html.j2",
    "_analysis.html.j2",
    "_simulations.html.j2",
    "_firmware.html.j2",
    "_robustness.html.j2",
    "_changes.html.j2",
    "_provenance.html.j2",
    "report.css",
)
"""Every file of the template folder (the wheel must contain all of them)."""

SVG_HASHSALT = "balbot-report"
"""Fixed ``svg.hashsalt``: matplotlib's SVG ids are then the same on every run."""


class ReportError(BalbotError):
    """The report cannot be rendered (e.g. its templates are missing)."""


# --------------------------------------------------------------------------- formatting


def _fmt_list(values: Iterable[Any]) -> str:
    out = ", ".join(fmt_complex(z) for z in values)
    return out or "none"


def _cell(key: str, value: Any, **kw: Any) -> dict[str, str]:
    return {"key": key, "text": fmt_num(value, **kw)}


# --------------------------------------------------------------------------- environment


@dataclass(frozen=True, kw_only=True)
class ReportEnvironment:
    """Everything about the world the report states (collected by the CLI).

    Attributes
    ----------
    now : datetime.datetime
        Time of the report (timezone-aware; shown in UTC).
    date_source : str
        Where ``now`` comes from, e.g. ``SOURCE_DATE_EPOCH`` or ``clock``.
    git_commit : str or None
        Commit of the config's folder, ``None`` when there is none.
    python : str
        Python version.
    libraries : tuple of (str, str)
        ``(name, version)`` of the libraries that computed the figures.
    """

    now: datetime
    date_source: str
    git_commit: str | None
    python: str
    libraries: tuple[tuple[str, str], ...]


# --------------------------------------------------------------------------- figures


_ID = re.compile(r'\bid="([^"]+)"')
_HREF = re.compile(r'(href=")#([^"]+)"')
_URL = re.compile(r"url\(#([^)]+)\)")
_METADATA = re.compile(r"<metadata>.*?</metadata>\s*", re.S)


@dataclass(frozen=True, kw_only=True)
class EmbeddedFigure:
    """A figure ready for the HTML.

    Attributes
    ----------
    id : str
        HTML id of the ``<figure>``.
    markup : markupsafe.Markup
        Inline ``<svg>`` or ``<img>`` with a data URI, with its accessible title/alt.
    caption : str
        Text of the ``<figcaption>``.
    wide : bool
        Spans the full width of the page.
    """

    id: str
    markup: Any
    caption: str
    wide: bool = False


def _inline_svg(data: bytes, prefix: str, title: str) -> str:
    """matplotlib SVG bytes as an ``<svg>`` element for an HTML page.

    Drops the XML prolog, DOCTYPE and RDF metadata, prefixes every id and reference
    with ``prefix`` (ids are document-wide in HTML), and adds ``role="img"`` and a
    ``<title>`` for assistive technology.
    """
    from markupsafe import escape

    text = data.decode("utf-8")
    text = text[text.index("<svg") :]
    text = _METADATA.sub("", text, count=1)
    text = _ID.sub(lambda m: f'id="{prefix}{m.group(1)}"', text)
    text = _HREF.sub(lambda m: f'{m.group(1)}#{prefix}{m.group(2)}"', text)
    text = _URL.sub(lambda m: f"url(#{prefix}{m.group(1)})", text)
    end = text.index(">")
    return (
        f'{text[:end]} role="img" aria-labelledby="{prefix}title" class="plot">'
        f'<title id="{prefix}title">{escape(title)}</title>{text[end + 1 :]}'
    ).strip()


def _png_size(data: bytes) -> tuple[int, int]:
    """Pixel width and height from a PNG's IHDR chunk."""
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise ReportError("matplotlib did not produce a PNG")
    return struct.unpack(">II", data[16:24])


def figure_data(fig: Any, fmt: str) -> bytes:
    """A figure as the SVG or PNG bytes the report embeds (fixed ids, no metadata, 150 dpi)."""
    import matplotlib

    from .plots_sim import figure_bytes

    if fmt not in ("svg", "png"):
        raise ValueError(f"figure format {fmt!r}: expected 'svg' or 'png'")
    with matplotlib.rc_context({"svg.hashsalt": SVG_HASHSALT, "svg.fonttype": "path", "savefig.dpi": 150}):
        return figure_bytes(fig, fmt)


def _markup(data: bytes, fmt: str, *, prefix: str, title: str) -> str:
    """The HTML of a figure's bytes (see :func:`embed_figure`)."""
    from markupsafe import escape

    if fmt == "svg":
        return _inline_svg(data, prefix, title)
    w, h = _png_size(data)
    b64 = base64.b64encode(data).decode("ascii")
    return (
        f'<img class="plot" src="data:image/png;base64,{b64}" alt="{escape(title)}" '
        f'width="{round(w * 96 / 150)}" height="{round(h * 96 / 150)}">'
    )


def embed_figure(fig: Any, fmt: str, *, prefix: str, title: str) -> str:
    """One matplotlib figure as HTML markup: inline SVG, or a PNG data URI.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    fmt : {"svg", "png"}
        Embedding.
    prefix : str
        Prefix of the SVG's ids (unique per figure of a page).
    title : str
        Accessible name (SVG ``<title>`` / ``alt``).

    Returns
    -------
    str
        The markup (trusted: the caller marks it safe).
    """
    return _markup(figure_data(fig, fmt), fmt, prefix=prefix, title=title)


_ANALYSIS_FIGURES = (
    ("root_locus_tilt", "Root loci of the tilt/velocity loop: all gains scaled by \u03ba, then k10, k11, k20", True),
    ("bode_tilt", "Bode plot of the tilt/velocity loop broken at u2", False),
    ("nyquist_tilt", "Nyquist plot of the tilt/velocity loop broken at u2", False),
    ("bode_yaw", "Bode plot of the yaw loop broken at u1", False),
    ("nyquist_yaw", "Nyquist plot of the yaw loop broken at u1", False),
    ("root_locus_yaw", "Root locus of the yaw loop L = k/s", False),
)
_SIM_CAPTIONS = {
    "path": "path x, y: actual (red) and reference (black dashed)",
    "velocity_heading": "path velocity v and heading \u03b8 over time",
    "tilt": "tilt \u03b1 over time",
    "torque": "wheel torques: requested by the law (dashed) and applied (red)",
}


def _analysis_figure(analysis: Any, name: str, fmt: str) -> bytes:
    """Job: draw one analysis figure (``root_locus_tilt``, ``bode_yaw``, ...) to bytes."""
    from .plots_analysis import make_figure

    return figure_data(make_figure(analysis, f"{name}.png"), fmt)


def _scenario_figure(run: Any, stem: str, fmt: str) -> bytes:
    """Job: draw one figure of a simulation run (``path``, ``velocity_heading``, ``tilt``) to bytes."""
    from .plots_sim import SIM_FIGURES

    return figure_data(dict(SIM_FIGURES)[stem](run), fmt)


FIGURE_WORKER_PRELOAD: tuple[str, ...] = (
    "numpy",
    "scipy.linalg",
    "scipy.optimize",
    "scipy.integrate",
    "matplotlib.figure",
    "matplotlib.backends.backend_agg",
    "matplotlib.backends.backend_svg",
    "balbot_cli.present.plots_analysis",
    "balbot_cli.present.plots_sim",
)
"""What drawing (and the pipeline) needs: imported by :func:`figure_workers` before the workers
start, so that forked workers inherit it; the first worker then imports python-control
(which builds on scipy and matplotlib) while this process computes the pipeline."""


def figure_workers(n: int) -> Any:
    """Start ``n`` worker processes for :func:`render_figures` (none for ``n < 1``).

    Imports matplotlib and the plotting modules here first, so that forked workers
    inherit them. The first worker imports python-control and draws the root loci
    (the only figures that need it, ``control.root_locus_map``). Use the result as a
    context manager, so that the workers always end.
    """
    import importlib

    from .render import FigureWorkers

    n = max(0, int(n))
    if not n:
        return FigureWorkers([])
    for name in FIGURE_WORKER_PRELOAD:  # here first: forked workers inherit them
        importlib.import_module(name)
    return FigureWorkers([(*FIGURE_WORKER_PRELOAD, "control")] + [FIGURE_WORKER_PRELOAD] * (n - 1))


def _analysis_jobs(analysis: Any, fmt: str) -> list[Any]:
    """The drawing jobs of the analysis figures; the root loci on the worker that imported python-control."""
    from .render import Job

    jobs = [
        Job(f"analysis/{stem}", _analysis_figure, (analysis, stem, fmt), 0 if stem.startswith("root_locus") else None)
        for stem, _, _ in _ANALYSIS_FIGURES
    ]
    return sorted(jobs, key=lambda job: (job.pin is None, not job.key.startswith("analysis/bode")))  # slowest first


def submit_analysis_figures(workers: Any, analysis: Any, fmt: str = "svg") -> None:
    """Hand the analysis figures to ``workers`` now, to be drawn while the scenarios run.

    Call it from ``run_pipeline(analysed=...)``; :func:`render_figures` with the same
    workers and format then collects them instead of drawing them again.
    """
    if fmt not in ("svg", "png"):
        raise ValueError(f"figure format {fmt!r}: expected 'svg' or 'png'")
    workers.submit(_analysis_jobs(analysis, fmt))


def render_figures(result: Any, fmt: str = "svg", workers: Any = None) -> dict[str, EmbeddedFigure]:
    """Every figure of the report, embedded, keyed ``analysis/<name>`` and ``scenario/<i>/<stem>``.

    Parameters
    ----------
    result : PipelineResult
        The computed pipeline.
    fmt : {"svg", "png"}
        Inline SVG (default) or PNG data URIs.
    workers : FigureWorkers or None
        Worker processes (:func:`figure_workers`) that draw alongside this process
        (the analysis figures perhaps handed over already, :func:`submit_analysis_figures`);
        ``None``: draw here. The bytes are the same either way.

    Raises
    ------
    balbot_cli.present.render.FigureError
        When a figure cannot be drawn (one line).
    """
    from markupsafe import Markup

    from .plots_sim import SIM_FIGURES
    from .render import Job, run_jobs

    if fmt not in ("svg", "png"):
        raise ValueError(f"figure format {fmt!r}: expected 'svg' or 'png'")
    entries: list[tuple[str, str, bool]] = [(f"analysis/{stem}", cap, wide) for stem, cap, wide in _ANALYSIS_FIGURES]
    jobs: list[Job] = _analysis_jobs(result.analysis, fmt)
    for i, run in enumerate(result.runs):
        for stem, _ in SIM_FIGURES:
            key = f"scenario/{i}/{stem}"
            entries.append((key, f"Scenario {run.scenario}: {_SIM_CAPTIONS.get(stem, stem)}", False))
            jobs.append(Job(key, _scenario_figure, (run, stem, fmt)))
    jobs.sort(key=lambda job: (job.pin is None, not job.key.startswith("analysis/bode")))  # slowest first
    data = run_jobs(jobs, workers)
    out: dict[str, EmbeddedFigure] = {}
    for n, (key, caption, wide) in enumerate(entries, start=1):
        markup = _markup(data[key], fmt, prefix=f"f{n}-", title=caption)
        out[key] = EmbeddedFigure(id=f"fig-{n}", markup=Markup(markup), caption=caption, wide=wide)
    return out


# --------------------------------------------------------------------------- sections


_OPS = {">=": "\u2265", "<=": "\u2264", "<": "<", "|x| >=": "|x| \u2265"}


def _verdict(gate: GateResult) -> dict[str, Any]:
    checks = gate.checks
    failed = gate.failed
    rows = []
    for i, c in enumerate(checks):
        rows.append(
            {
                "scope": c.scope,
                "name": c.name,
                "value": _cell(f"check.{i}.value", c.value)
                if c.measured
                else {"key": f"check.{i}.value", "text": NOT_APPLICABLE},
                "op": _OPS[c.relation],
                "limit": _cell(f"check.{i}.limit", c.limit),
                "unit": c.unit,
                "passed": c.passed,
                "status": "pass" if c.passed else "FAIL",
                "detail": c.detail,
            }
        )
    if not checks:
        headline = "PASS: no requirements configured"
    elif not gate.passed:
        parts = []
        if failed:
            parts.append(f"{len(failed)} of {len(checks)} requirements fail")
        if gate.gate_weakened and not gate.accepted:
            parts.append("the config weakens the gate against the baseline")
        headline = "FAIL: " + "; ".join(parts)
    else:
        headline = f"PASS: all {len(checks)} requirements hold"
    weakened = [lo.describe() for lo in gate.loosened] + [ch.describe() for ch in gate.changed_scenarios]
    return {
        "passed": gate.passed,
        "headline": headline,
        "count": len(checks),
        "failed": [c.label for c in failed],
        "rows": rows,
        "defaulted": gate.defaulted,
        "weakened": weakened,
        "accepted": gate.accepted,
    }


def verdict_line(gate: GateResult) -> str:
    """The one-line verdict printed after the report's path."""
    from .checks import verdict_line as line

    return line(gate)


_ROBOT_ROWS = (
    ("m0", "kg", "mass of the main body"),
    ("mw", "kg", "mass of one wheel (an ideal disk)"),
    ("Jx", "kg m\u00b2", "moment of inertia of the body about its CG, forward axis x"),
    ("Jy", "kg m\u00b2", "moment of inertia of the body about its CG, axle axis y (tilt)"),
    ("Jz", "kg m\u00b2", "moment of inertia of the body about its CG, vertical axis z"),
    ("l", "m", "distance of the body's CG from the wheel axle"),
    ("r", "m", "wheel radius"),
    ("b", "m", "axle length, distance between the wheel centres"),
    ("g", "m/s\u00b2", "gravitational acceleration"),
    ("tau_max", "N m", "actuator limit per wheel (the controller saturates at it)"),
)


def _robot(cfg: Any) -> dict[str, Any]:
    rows = []
    for name, unit, what in _ROBOT_ROWS:
        rows.append(
            {
                "symbol": name,
                "value": _cell(f"robot.{name}", getattr(cfg.robot, name), none="unlimited"),
                "unit": unit,
                "description": what,
            }
        )
    return {"rows": rows}


_COEFFICIENTS = (
    ("c0", "N m", "-m0 l g", "34"),
    ("c1", "kg m", "-(m0 l + (m0 + 3 mw) r)", "34"),
    ("c2", "kg m\u00b2", "Jy + m0 l\u00b2 + m0 l r", "35"),
    ("c3", "kg\u00b2 m\u00b3", "((Jy + m0 l\u00b2)(m0 + 3 mw) - (m0 l)\u00b2) r", "35"),
    ("d1", "kg\u00b2 m\u00b3/s\u00b2", "-m0 l g r (m0 + 3 mw)", "36"),
)
_GAINS = (
    ("k10", "N m/rad", "tilt"),
    ("k11", "N m s/rad", "tilt rate"),
    ("k20", "N m s/m", "velocity error"),
)
_OUTER = (
    ("a0", "1/s", "d_v \u2192 v_d, along-track term (not in the paper; as in Kanayama's law)"),
    ("a1", "1/s", "e1 \u2192 v_d, eq. (23)"),
    ("a2", "rad/s", "e2 \u2192 \u03b8'_d, eq. (25)"),
    ("a3", "1/s", "e3 \u2192 \u03b8'_d, eq. (25)"),
    ("d0", "m", "distance scale of the weights w1, w2, eq. (24)"),
)


def _a0(design_summary: dict) -> float:
    """The along-track gain a0 of a summary's design (absent: 0, the paper's law), 1/s."""
    return float(design_summary["outer"].get("a0", 0.0))


def _design(result: Any, summary: dict) -> dict[str, Any]:
    from ..design import pole_info

    d = result.design
    sd = summary["design"]
    coeffs = [
        {"name": k, "value": _cell(f"design.coefficients.{k}", sd["coefficients"][k]), "unit": u, "formula": f, "eq": e}
        for k, u, f, e in _COEFFICIENTS
    ]
    gains = [{"name": k, "value": _cell(f"design.{k}", sd[k]), "unit": u, "what": w} for k, u, w in _GAINS]
    poles = [
        {
            "pole": {"key": f"design.poles.{i}", "text": fmt_complex(p.pole)},
            "wn": _cell(f"design.wn.{i}", p.wn),
            "zeta": _cell(f"design.zeta.{i}", p.zeta),
            "stable": p.pole.real < 0,
        }
        for i, p in enumerate(pole_info(d.poles))
    ]
    requested = None if d.requested is None else _fmt_list(d.requested)
    outer = [
        {"name": k, "value": _cell(f"design.outer.{k}", sd["outer"][k]), "unit": u, "what": w}
        for k, u, w in _OUTER
        if k in sd["outer"]
    ]
    s = sd["separation"]
    separation = {
        "inner_rate": _cell("design.separation.inner_rate", s["inner_rate"]),
        "outer_rate": _cell("design.separation.outer_rate", s["outer_rate"]),
        "ratio": _cell("design.separation.ratio", s["ratio"]),
        "required": _cell("design.separation.required", s["required"]),
        "ok": bool(s["ok"]),
    }
    return {
        "source": "poles placed by eq. (39)"
        if d.requested is not None
        else (f"LQR on eq. (31), {d.lqr.text()}" if d.lqr is not None else "gains given in the config"),
        "requested": requested,
        "coefficients": coeffs,
        "gains": gains,
        "poles": poles,
        "yaw_k": _cell("design.yaw_k", sd["yaw_k"]),
        "yaw_pole": _cell("design.yaw_pole", sd["yaw_pole"]),
        "feedforward": "yes" if sd["feedforward"] else "no",
        "outer": outer,
        # the paper's law keeps the heading "eqs. (23)-(25)" alone (and its report as it was)
        "outer_law": None if _a0(sd) == 0 else outer_law(_a0(sd)),
        "separation": separation,
        "unstable": d.unstable,
    }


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
    return fmt_num(f.shown(value))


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


def _analysis(result: Any, figures: Mapping[str, EmbeddedFigure]) -> dict[str, Any]:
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
            "text": _fmt_list(la.poles),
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
            "nominal": _cell(f"locus.{rl.name}.nominal", rl.nominal_gain),
            "stable": stable,
            "lower": _cell(f"locus.{rl.name}.lower", lo, none="0"),
            "upper": _cell(f"locus.{rl.name}.upper", hi),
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
                "speed": _cell("cascade.speed", c.speed),
                "eigenvalues": {"key": "cascade.eigenvalues", "text": _fmt_list(c.eigenvalues)},
                "inner": {"key": "cascade.inner_poles", "text": _fmt_list(c.inner_poles)},
                "outer": {"key": "cascade.outer_poles", "text": _fmt_list(c.outer_poles)},
                "marginal": {"key": "cascade.marginal", "text": _fmt_list(c.marginal)},
                "separation": _cell("cascade.separation", c.separation, none="n/a (an unstable mode)"),
                "states": list(c.states),
            }
        )
    fig_keys = [k for k, _, _ in _ANALYSIS_FIGURES]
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
_LIMITS = (
    ("max_tilt_deg", "deg"),
    ("max_final_error", "m"),
    ("max_settling_time", "s"),
    ("max_torque", "N m"),
    ("max_saturated_time", "s"),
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


def _scenarios(result: Any, figures: Mapping[str, EmbeddedFigure]) -> list[dict[str, Any]]:
    from .plots_sim import SIM_FIGURES

    cfg = result.config
    out = []
    for i, run in enumerate(result.runs):
        scen = cfg.scenario(run.scenario)
        m = run.metrics
        name = run.scenario
        rows = []
        for label, field, unit in _METRICS:
            none = "never" if field == "settling_time" else NOT_APPLICABLE
            rows.append({"label": label, "value": _cell(f"scenario.{name}.{field}", getattr(m, field), none=none),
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
        rows.append({"label": "simulated time", "value": _cell(f"scenario.{name}.duration", float(run.t[-1])),
                     "unit": "s"})  # fmt: skip
        rows.append({"label": "right-hand-side evaluations", "value": _cell(f"scenario.{name}.nfev", run.nfev),
                     "unit": ""})  # fmt: skip
        options = [{"name": k, "value": _fmt_option(k, v)} for k, v in scen.options]
        initial = ", ".join(f"{k} = {fmt_num(getattr(scen.initial, k))} {u}" for k, u in _INITIAL)
        limits = [
            f"{k} = {fmt_num(getattr(scen.limits, k))} {u}" for k, u in _LIMITS if getattr(scen.limits, k) is not None
        ]
        out.append(
            {
                "id": f"scenario-{i + 1}",
                "name": name,
                "status": run.status,
                "fell": m.fell,
                "reference": scen.reference,
                "options": options,
                "initial": initial,
                "duration": fmt_num(scen.duration),
                "limits": ", ".join(limits) or "none",
                "metrics": rows,
                "figures": [
                    figures[f"scenario/{i}/{stem}"] for stem, _ in SIM_FIGURES if f"scenario/{i}/{stem}" in figures
                ],
            }
        )
    return out


_GROUP_TITLES = {
    "gains": "gains",
    "poles": "tilt/velocity poles",
    "tilt_loop": "tilt/velocity loop margins",
    "yaw_loop": "yaw loop margins",
}


def _fmt_change(value: Any, group: str, name: str) -> str:
    if value is None:
        if group in ("tilt_loop", "yaw_loop"):
            return INFINITE
        return "never" if name == "settling_time" else NOT_APPLICABLE
    if isinstance(value, str):
        return value
    return fmt_num(value)


def _changes(changes: Sequence[Any], baseline: dict, label: str) -> dict[str, Any]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for i, ch in enumerate(changes):
        delta = ch.delta
        if delta is None or not ch.changed:
            dtext = ""
        else:
            dtext = ("+" if delta > 0 else "") + fmt_num(delta)
        groups.setdefault(ch.group, []).append(
            {
                "name": ch.name,
                "old": {"key": f"change.{i}.old", "text": _fmt_change(ch.old, ch.group, ch.name)},
                "new": {"key": f"change.{i}.new", "text": _fmt_change(ch.new, ch.group, ch.name)},
                "delta": dtext,
                "unit": ch.unit,
                "changed": ch.changed,
                "verdict": ch.verdict,
            }
        )
    n_changed = sum(1 for ch in changes if ch.changed)
    bconf = baseline.get("config") or {}
    return {
        "label": label,
        "source": str(bconf.get("source", "unknown")),
        "sha256": str(bconf.get("sha256", "unknown")),
        "version": str(baseline.get("balbot_version", "unknown")),
        "headline": f"{n_changed} of {len(changes)} compared figures changed",
        "changed": n_changed,
        "groups": [
            {"title": _GROUP_TITLES.get(g, g.replace("scenario:", "scenario ")), "rows": rows}
            for g, rows in groups.items()
        ],
    }


def _provenance(result: Any, env: ReportEnvironment, baseline_label: str | None, baseline: dict | None) -> dict:
    cfg = result.config
    sha = hashlib.sha256(cfg.text.encode("utf-8")).hexdigest()
    source = cfg.source
    if source == DEFAULT_CONFIG_NAME:
        source += " (identical to examples/robot.toml)"
    when = env.now.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    rows = [
        ("balbot version", __version__),
        ("config", source),
        ("config SHA-256", sha),
        ("git commit", env.git_commit or "none"),
    ]
    if baseline_label is not None:
        bconf = (baseline or {}).get("config") or {}
        rows.append(("baseline", baseline_label))
        rows.append(("baseline config SHA-256", str(bconf.get("sha256", "unknown"))))
    s = cfg.simulation
    rows.append(("solver", f"solve_ivp {s.method}, rtol = {fmt_num(s.rtol)}, atol = {fmt_num(s.atol)}"))
    rows.append(("python", env.python))
    rows += [(name, version) for name, version in sorted(env.libraries)]
    rows.append(("date", f"{when} ({env.date_source})"))
    return {"rows": [{"label": k, "value": v} for k, v in rows], "date": when}


# --------------------------------------------------------------------------- context


def _firmware_section(result: Any, figure_format: str) -> dict[str, Any] | None:
    """The firmware partial's context (:func:`~balbot_cli.present.report_firmware.firmware_context`)."""
    from markupsafe import Markup

    from .report_firmware import firmware_context

    def embed(fig: Any, key: str, caption: str) -> EmbeddedFigure:
        markup = embed_figure(fig, figure_format, prefix=f"{key}-", title=caption)
        return EmbeddedFigure(id=f"fig-{key}", markup=Markup(markup), caption=caption)

    return firmware_context(result, embed, fmt_num)


def _robustness_section(result: Any, figure_format: str) -> dict[str, Any] | None:
    """The robustness partial's context (:func:`~balbot_cli.present.report_robust.robustness_context`)."""
    from markupsafe import Markup

    from .report_robust import robustness_context

    def embed(fig: Any, key: str, caption: str) -> EmbeddedFigure:
        markup = embed_figure(fig, figure_format, prefix=f"{key}-", title=caption)
        return EmbeddedFigure(id=f"fig-{key}", markup=Markup(markup), caption=caption, wide=True)

    return robustness_context(result.config, embed, fmt_num)


def build_context(
    result: Any,
    env: ReportEnvironment,
    *,
    baseline: dict | None = None,
    baseline_label: str | None = None,
    figure_format: str = "svg",
    figures: Mapping[str, EmbeddedFigure] | None = None,
    gate: GateResult | None = None,
) -> dict[str, Any]:
    """The template context of a report: formatted strings and embedded figures.

    Parameters
    ----------
    result : PipelineResult
        Design, analysis and runs of the config.
    env : ReportEnvironment
        Date, git commit and versions to state.
    baseline : dict or None
        Summary (:func:`~balbot_cli.pipeline.summarize`) to compare with; enables the
        regression requirements and the "what changed" section.
    baseline_label : str or None
        How the baseline is named (its path).
    figure_format : {"svg", "png"}
        How figures are embedded.
    figures : mapping or None
        Pre-rendered figures (:func:`render_figures`); rendered here when ``None``.
    gate : GateResult or None
        The gate's verdict when the caller has it (``balbot check --report``);
        evaluated here otherwise.

    Returns
    -------
    dict
        Keys ``title``, ``version``, ``date``, ``sections``, ``verdict``, ``robot``,
        ``design``, ``analysis``, ``scenarios``, ``changes`` (``None`` without a
        baseline), ``provenance``, ``checks`` (the :class:`~balbot_cli.requirements.Check`
        tuple).
    """
    from ..gate.diff import summary_diff
    from ..gate.requirements import evaluate_gate
    from ..pipeline import summarize

    cfg = result.config
    summary = summarize(result)
    robustness = _robustness_section(result, figure_format)
    if gate is None:
        gate = evaluate_gate(summary, baseline)
        if robustness is not None:  # the gate of `balbot check --report` has them already
            gate = dataclasses.replace(gate, checks=gate.checks + tuple(robustness["checks"]))
    checks = gate.checks
    if figures is None:
        figures = render_figures(result, figure_format)
    changes = None
    if baseline is not None:
        changes = _changes(summary_diff(baseline, summary), baseline, baseline_label or "baseline")
    prov = _provenance(result, env, baseline_label, baseline)
    sections = [
        ("verdict", "Verdict"),
        ("robot", "Robot"),
        ("design", "Design"),
        ("analysis", "Analysis"),
        ("simulations", "Simulations"),
    ]
    firmware = _firmware_section(result, figure_format)
    if firmware is not None:
        sections.append(("firmware", "Firmware"))
    if robustness is not None:
        sections.append(("robustness", "Robustness"))
    if changes is not None:
        sections.append(("changes", "Changes"))
    sections.append(("provenance", "Provenance"))
    return {
        "title": f"balbot report: {cfg.source}",
        "source": cfg.source,
        "version": __version__,
        "date": prov["date"],
        "sections": [{"id": i, "title": t} for i, t in sections],
        "verdict": _verdict(gate),
        "robot": _robot(cfg),
        "design": _design(result, summary),
        "analysis": _analysis(result, figures),
        "scenarios": _scenarios(result, figures),
        "changes": changes,
        "firmware": firmware,
        "firmware_number": next((i + 1 for i, (k, _) in enumerate(sections) if k == "firmware"), None),
        "robustness": robustness,
        "robustness_number": next((i + 1 for i, (k, _) in enumerate(sections) if k == "robustness"), None),
        "provenance": prov,
        "checks": checks,
        "gate": gate,
    }


# --------------------------------------------------------------------------- rendering


def template_dir() -> Path:
    """Folder of the report templates.

    The installed package data ``balbot_cli/_templates`` (a wheel maps the repository's
    ``reports/templates`` there, see ``pyproject.toml``) comes first; in a source tree
    or an editable install the repository's ``reports/templates`` is used.

    Raises
    ------
    ReportError
        When neither holds ``base.html.j2``.
    """
    installed = resources.files("balbot_cli").joinpath("_templates")
    candidates = [Path(str(installed)), Path(__file__).resolve().parents[2] / "reports" / "templates"]
    for folder in candidates:
        if (folder / "base.html.j2").is_file():
            return folder
    where = " or ".join(str(c) for c in candidates)
    raise ReportError(f"the report templates are missing (looked in {where}); reinstall balbot")


def render_html(context: Mapping[str, Any], templates: Path | None = None) -> str:
    """Render the report's HTML from a :func:`build_context` dict (autoescaping on).

    Parameters
    ----------
    context : mapping
        The context.
    templates : pathlib.Path or None
        Template folder; default :func:`template_dir`.
    """
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates or template_dir())),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    try:
        return env.get_template("base.html.j2").render(**context)
    except jinja2.TemplateError as exc:
        raise ReportError(f"cannot render the report: {exc}") from None


@dataclass(frozen=True, kw_only=True)
class Report:
    """A rendered report.

    Attributes
    ----------
    html : str
        The whole self-contained page.
    checks : tuple of Check
        The evaluated requirements (for the one-line verdict).
    """

    html: str
    checks: tuple
    gate: GateResult

    @property
    def passed(self) -> bool:
        """Every requirement holds and the gate was not weakened."""
        return self.gate.passed


def make_report(
    result: Any,
    env: ReportEnvironment,
    *,
    baseline: dict | None = None,
    baseline_label: str | None = None,
    figure_format: str = "svg",
    progress: Callable[[str], None] | None = None,
    gate: GateResult | None = None,
    workers: Any = None,
) -> Report:
    """Build the context and render the page (see :func:`build_context`).

    Parameters
    ----------
    progress : callable or None
        Called with ``"rendering"`` before the figures are drawn.
    workers : FigureWorkers or None
        Worker processes that draw figures (:func:`render_figures`).
    """
    if progress is not None:
        progress("rendering")
    figures = None if workers is None else render_figures(result, figure_format, workers)
    ctx = build_context(
        result,
        env,
        baseline=baseline,
        baseline_label=baseline_label,
        figure_format=figure_format,
        figures=figures,
        gate=gate,
    )
    return Report(html=render_html(ctx), checks=tuple(ctx["checks"]), gate=ctx["gate"])
