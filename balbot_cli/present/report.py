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

The sections are built in modules of their own: :mod:`.report_gate` (verdict, what
changed), :mod:`.report_design` (robot, design), :mod:`.report_loops` (analysis),
:mod:`.report_scenarios` (simulations), :mod:`.report_firmware`, :mod:`.report_robust`;
the figures in :mod:`.report_figures`. This module puts them together and renders.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

from .. import __version__
from ..config import DEFAULT_CONFIG_NAME
from ..gate.check import Check, GateResult
from ..gate.verdict import Verdict
from ..numfmt import fmt_complex, fmt_num
from ..pipeline import PipelineResult
from ..pipeline.summary_types import Summary
from .report_common import ReportError
from .report_design import design_section, robot_section
from .report_figures import (
    SVG_HASHSALT,
    EmbeddedFigure,
    embed_figure,
    figure_data,
    figure_workers,
    render_figures,
    submit_analysis_figures,
)
from .report_gate import changes_section, verdict_line, verdict_section
from .report_loops import analysis_section
from .report_scenarios import scenarios_section

__all__ = [
    "SVG_HASHSALT",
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
    "_model.html.j2",
    "_robustness.html.j2",
    "_changes.html.j2",
    "_provenance.html.j2",
    "report.css",
)
"""Every file of the template folder (the wheel must contain all of them)."""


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


class _DrawnOnFirstUse(Mapping[str, EmbeddedFigure]):
    """The report's figures, drawn when a section first looks one up.

    The sections are built in order and each computes its tables before it lists its
    figures, so everything before the first figure (the verdict, the analysis tables
    with the cascade's margins, the firmware section) is done before the drawing
    starts: with worker processes, while they draw the figures handed to them.
    """

    def __init__(self, draw: Callable[[], Mapping[str, EmbeddedFigure]]) -> None:
        self._draw = draw
        self._figures: Mapping[str, EmbeddedFigure] | None = None

    def _get(self) -> Mapping[str, EmbeddedFigure]:
        if self._figures is None:
            self._figures = self._draw()
        return self._figures

    def __getitem__(self, key: str) -> EmbeddedFigure:
        return self._get()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


# --------------------------------------------------------------------------- provenance


def _provenance(
    result: PipelineResult, env: ReportEnvironment, baseline_label: str | None, baseline: Summary | None
) -> dict[str, Any]:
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
        bconf = None if baseline is None else baseline.config
        rows.append(("baseline", baseline_label))
        rows.append(("baseline config SHA-256", "unknown" if bconf is None else bconf.sha256))
    s = cfg.simulation
    rows.append(("solver", f"solve_ivp {s.method}, rtol = {fmt_num(s.rtol)}, atol = {fmt_num(s.atol)}"))
    rows.append(("python", env.python))
    rows += [(name, version) for name, version in sorted(env.libraries)]
    rows.append(("date", f"{when} ({env.date_source})"))
    return {"rows": [{"label": k, "value": v} for k, v in rows], "date": when}


# --------------------------------------------------------------------------- context


def _firmware_section(
    result: PipelineResult, figure_format: str, checks: Sequence[Check] = ()
) -> dict[str, Any] | None:
    """The firmware partial's context (:func:`~balbot_cli.present.report_firmware.firmware_context`)."""
    from markupsafe import Markup

    from .report_firmware import firmware_context

    def embed(fig: Any, key: str, caption: str) -> EmbeddedFigure:
        markup = embed_figure(fig, figure_format, prefix=f"{key}-", title=caption)
        return EmbeddedFigure(id=f"fig-{key}", markup=Markup(markup), caption=caption)

    return firmware_context(result, embed, fmt_num, checks)


def _model_section(result: PipelineResult, judged: Verdict, figure_format: str) -> dict[str, Any] | None:
    """The "Model vs robot" partial's context (:func:`~balbot_cli.present.report_model.model_context`)."""
    from markupsafe import Markup

    from .report_model import model_context

    def embed(fig: Any, key: str, caption: str, wide: bool) -> EmbeddedFigure:
        markup = embed_figure(fig, figure_format, prefix=f"{key}-", title=caption)
        return EmbeddedFigure(id=f"fig-{key}", markup=Markup(markup), caption=caption, wide=wide)

    return model_context(result, judged, embed, fmt_num)


def _robustness_section(result: PipelineResult, judged: Verdict, figure_format: str) -> dict[str, Any] | None:
    """The robustness partial's context (:func:`~balbot_cli.present.report_robust.robustness_context`)."""
    from markupsafe import Markup

    from .report_robust import robustness_context

    def embed(fig: Any, key: str, caption: str) -> EmbeddedFigure:
        markup = embed_figure(fig, figure_format, prefix=f"{key}-", title=caption)
        return EmbeddedFigure(id=f"fig-{key}", markup=Markup(markup), caption=caption, wide=True)

    return robustness_context(result.config, embed, fmt_num, judged)


def build_context(
    result: PipelineResult,
    judged: Verdict,
    env: ReportEnvironment,
    *,
    baseline: Summary | None = None,
    baseline_label: str | None = None,
    figure_format: str = "svg",
    figures: Mapping[str, EmbeddedFigure] | None = None,
    workers: Any = None,
) -> dict[str, Any]:
    """The template context of a report: formatted strings and embedded figures.

    Parameters
    ----------
    result : PipelineResult
        Design, analysis and runs of the config.
    judged : Verdict
        Its verdict (:func:`balbot_cli.gate.verdict.verdict`, with the baseline): every
        check and the robust sweep the report shows; the report computes none itself.
    env : ReportEnvironment
        Date, git commit and versions to state.
    baseline : Summary or None
        Summary (:func:`~balbot_cli.pipeline.summarize`) to compare with: the "what
        changed" section.
    baseline_label : str or None
        How the baseline is named (its path).
    figure_format : {"svg", "png"}
        How figures are embedded.
    figures : mapping or None
        Pre-rendered figures (:func:`render_figures`); when ``None`` they are drawn
        here, once the first section that shows one needs them (the tables before).
    workers : FigureWorkers or None
        Worker processes that draw alongside this process (:func:`render_figures`).

    Returns
    -------
    dict
        Keys ``title``, ``version``, ``date``, ``sections``, ``verdict``, ``robot``,
        ``design``, ``analysis``, ``scenarios``, ``changes`` (``None`` without a
        baseline), ``provenance``, ``checks`` (the :class:`~balbot_cli.requirements.Check`
        tuple).
    """
    cfg = result.config
    summary = judged.summary
    gate = judged.gate
    robustness = _robustness_section(result, judged, figure_format)
    checks = gate.checks
    if figures is None:
        figures = _DrawnOnFirstUse(lambda: render_figures(result, figure_format, workers))
    changes = None
    if baseline is not None and judged.changes is not None:
        changes = changes_section(judged.changes, baseline, baseline_label or "baseline")
    prov = _provenance(result, env, baseline_label, baseline)
    sections = [
        ("verdict", "Verdict"),
        ("robot", "Robot"),
        ("design", "Design"),
        ("analysis", "Analysis"),
        ("simulations", "Simulations"),
    ]
    firmware = _firmware_section(result, figure_format, checks)
    if firmware is not None:
        sections.append(("firmware", "Firmware"))
    model = _model_section(result, judged, figure_format)
    if model is not None:
        sections.append(("model", "Model vs robot"))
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
        "verdict": verdict_section(gate),
        "robot": robot_section(cfg),
        "design": design_section(result, summary),
        "analysis": analysis_section(result, figures),
        "scenarios": scenarios_section(result, figures, checks),
        "changes": changes,
        "firmware": firmware,
        "firmware_number": next((i + 1 for i, (k, _) in enumerate(sections) if k == "firmware"), None),
        "model": model,
        "model_number": next((i + 1 for i, (k, _) in enumerate(sections) if k == "model"), None),
        "robustness": robustness,
        "robustness_number": next((i + 1 for i, (k, _) in enumerate(sections) if k == "robustness"), None),
        "changes_number": next((i + 1 for i, (k, _) in enumerate(sections) if k == "changes"), None),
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

    try:
        html: str = _environment(str(templates or template_dir())).get_template("base.html.j2").render(**context)
        return html
    except jinja2.TemplateError as exc:
        raise ReportError(f"cannot render the report: {exc}") from None


@functools.lru_cache(maxsize=4)
def _environment(folder: str) -> Any:
    """The Jinja2 environment of a template folder (one per folder: it keeps the compiled templates)."""
    import jinja2

    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(folder),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def _compile_templates() -> None:
    """Compile the report's templates now (kept by :func:`_environment`); errors show in :func:`render_html`."""
    import jinja2

    try:
        _environment(str(template_dir())).get_template("base.html.j2")
    except (jinja2.TemplateError, ReportError, OSError):
        pass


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
    checks: tuple[Check, ...]
    gate: GateResult

    @property
    def passed(self) -> bool:
        """Every requirement holds and the gate was not weakened."""
        return self.gate.passed


def make_report(
    result: PipelineResult,
    judged: Verdict,
    env: ReportEnvironment,
    *,
    baseline: Summary | None = None,
    baseline_label: str | None = None,
    figure_format: str = "svg",
    progress: Callable[[str], None] | None = None,
    workers: Any = None,
) -> Report:
    """Build the context and render the page (see :func:`build_context`).

    Parameters
    ----------
    progress : callable or None
        Called with ``"rendering"`` before the figures are drawn.
    workers : FigureWorkers or None
        Worker processes that draw figures (:func:`render_figures`); meanwhile this
        process compiles the templates and builds the tables.
    """
    if progress is not None:
        progress("rendering")
    if workers is not None:
        _compile_templates()  # while the workers draw
    ctx = build_context(
        result,
        judged,
        env,
        baseline=baseline,
        baseline_label=baseline_label,
        figure_format=figure_format,
        workers=workers,
    )
    return Report(html=render_html(ctx), checks=tuple(ctx["checks"]), gate=ctx["gate"])
