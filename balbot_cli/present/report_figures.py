"""The report's figures: drawn (here or in worker processes) and embedded as inline SVG or PNG.

:func:`render_figures` draws every figure of a pipeline result, keyed
``analysis/<name>`` and ``scenario/<i>/<stem>``, as :class:`EmbeddedFigure`;
:func:`figure_workers` starts the worker processes that draw alongside the report's
own process and :func:`submit_analysis_figures` hands them the analysis figures as
soon as the analysis is done. The bytes are deterministic: fixed sizes, SVG ids from a
fixed ``svg.hashsalt`` and prefixed per figure (inline SVGs never share an id), no date
or software metadata; which process draws a figure does not change them.
"""

from __future__ import annotations

import base64
import re
import struct
from dataclasses import dataclass
from typing import Any

from ..pipeline import PipelineResult
from .report_common import ReportError

__all__ = [
    "FIGURE_WORKER_PRELOAD",
    "SVG_HASHSALT",
    "EmbeddedFigure",
    "embed_figure",
    "figure_data",
    "figure_workers",
    "render_figures",
    "submit_analysis_figures",
]

SVG_HASHSALT = "balbot-report"
"""Fixed ``svg.hashsalt``: matplotlib's SVG ids are then the same on every run."""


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


ANALYSIS_FIGURES = (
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
        for stem, _, _ in ANALYSIS_FIGURES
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


def render_figures(result: PipelineResult, fmt: str = "svg", workers: Any = None) -> dict[str, EmbeddedFigure]:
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
    from .render import Job, drawing_gc, run_jobs

    if fmt not in ("svg", "png"):
        raise ValueError(f"figure format {fmt!r}: expected 'svg' or 'png'")
    entries: list[tuple[str, str, bool]] = [(f"analysis/{stem}", cap, wide) for stem, cap, wide in ANALYSIS_FIGURES]
    jobs: list[Job] = _analysis_jobs(result.analysis, fmt)
    for i, run in enumerate(result.runs):
        for stem, _ in SIM_FIGURES:
            key = f"scenario/{i}/{stem}"
            entries.append((key, f"Scenario {run.scenario}: {_SIM_CAPTIONS.get(stem, stem)}", False))
            jobs.append(Job(key, _scenario_figure, (run, stem, fmt)))
    jobs.sort(key=lambda job: (job.pin is None, not job.key.startswith("analysis/bode")))  # slowest first
    with drawing_gc():
        data = run_jobs(jobs, workers)
    out: dict[str, EmbeddedFigure] = {}
    for n, (key, caption, wide) in enumerate(entries, start=1):
        markup = _markup(data[key], fmt, prefix=f"f{n}-", title=caption)
        out[key] = EmbeddedFigure(id=f"fig-{n}", markup=Markup(markup), caption=caption, wide=wide)
    return out
