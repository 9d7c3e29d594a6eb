"""Writing the HTML report, for ``balbot report`` and ``balbot check --report``.

The CLI layer collects what the pure :mod:`balbot_cli.present.report` must not read
itself: the date (``SOURCE_DATE_EPOCH`` or the clock), the git commit of the config's
folder and the library versions; the report is written atomically (:mod:`.output`).
Heavy modules are imported inside the functions.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError
from .output import check_file_target, write_file

if TYPE_CHECKING:
    from datetime import datetime

    from ..gate.verdict import Verdict
    from ..pipeline import PipelineResult, Summary
    from ..present.report import Report, ReportEnvironment

__all__ = ["DEFAULT_OUT", "check_out", "environment", "figure_workers", "git_commit", "report_time", "write_report_for"]


DEFAULT_OUT = Path("balbot-report.html")
"""Where the report goes without ``--out`` (the current folder)."""


LIBRARIES = ("numpy", "scipy", "control", "matplotlib", "jinja2")
"""Libraries whose versions the provenance section states."""


def report_time(environ: dict[str, str] | None = None) -> tuple[datetime, str]:
    """The report's date: ``SOURCE_DATE_EPOCH`` when set, else the current UTC time.

    Returns
    -------
    (datetime, str)
        Aware UTC time and where it comes from (``SOURCE_DATE_EPOCH`` or ``clock``).

    Raises
    ------
    ConfigError
        When ``SOURCE_DATE_EPOCH`` is not a whole number of seconds.
    """
    from datetime import UTC, datetime

    env = os.environ if environ is None else environ
    raw = env.get("SOURCE_DATE_EPOCH")
    if raw is None or raw.strip() == "":
        return datetime.now(UTC).replace(microsecond=0), "clock"
    text = raw.strip()
    if not re.fullmatch(r"\d+", text):
        raise ConfigError(f"SOURCE_DATE_EPOCH={raw!r}: expected a whole number of seconds since 1970-01-01 UTC")
    try:
        return datetime.fromtimestamp(int(text), UTC), "SOURCE_DATE_EPOCH"
    except (OverflowError, OSError, ValueError):
        raise ConfigError(f"SOURCE_DATE_EPOCH={raw!r}: out of range") from None


def git_commit(config_source: str) -> str | None:
    """``git rev-parse HEAD`` in the config's folder; ``None`` for the built-in config or on any failure."""
    from ..config import DEFAULT_CONFIG_NAME

    if config_source == DEFAULT_CONFIG_NAME:
        return None
    folder = Path(config_source).absolute().parent
    try:
        proc = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
            env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"},
        )
    except (OSError, subprocess.SubprocessError):
        return None
    out = proc.stdout.strip()
    if proc.returncode != 0 or not re.fullmatch(r"[0-9a-f]{40}|[0-9a-f]{64}", out):
        return None
    return out


def _version(name: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        module = sys.modules.get(name)
        return str(getattr(module, "__version__", "not installed"))


def environment(config_source: str) -> ReportEnvironment:
    """Date, git commit, python and library versions for the provenance section."""
    import platform

    from ..present.report import ReportEnvironment

    now, source = report_time()
    return ReportEnvironment(
        now=now,
        date_source=source,
        git_commit=git_commit(config_source),
        python=f"{platform.python_version()} ({platform.python_implementation()})",
        libraries=tuple(sorted((name, _version(name)) for name in LIBRARIES)),
    )


def check_out(out: Path) -> Path:
    """Validate the output path before anything is computed (ConfigError: exit 2)."""
    out = Path(out)
    if out.is_dir():
        raise ConfigError(f"--out {out}: is a folder, expected a file path (e.g. {out / DEFAULT_OUT})")
    check_file_target("--out", out)
    return out


def write_report_for(
    result: PipelineResult,
    judged: Verdict,
    out: Path,
    *,
    baseline: Summary | None = None,
    baseline_label: str | None = None,
    progress: Callable[[str], None] | None = None,
    option: str | None = "--out",
    workers: Any = None,
) -> Report:
    """Render the report of a computed and judged pipeline and write it atomically to ``out``.

    Used by ``balbot report`` and by ``balbot check --report``.

    Parameters
    ----------
    result : PipelineResult
        Design, analysis and runs.
    judged : Verdict
        The gate's verdict of ``result`` (:func:`balbot_cli.gate.verdict.verdict`).
    out : pathlib.Path
        The HTML file; missing parent folders are created.
    baseline : Summary or None
        Baseline summary (:func:`balbot_cli.gate.baseline.load_baseline`).
    baseline_label : str or None
        Its name in the report (the path).
    progress : callable or None
        Stage callback (``"rendering"``).
    workers : FigureWorkers or None
        Worker processes that draw the figures (:func:`figure_workers`); ``None``: here.

    Returns
    -------
    Report
        The rendered report and its checks.

    Raises
    ------
    ConfigError
        When the file cannot be written (nothing is left behind then: the text goes
        to a temporary file in the same folder that is renamed at the end).
    """
    from ..present.report import make_report

    env = environment(result.config.source)
    rep = make_report(
        result,
        judged,
        env,
        baseline=baseline,
        baseline_label=baseline_label,
        progress=progress,
        workers=workers,
    )
    write_file(out, rep.html, option=option)
    return rep


def figure_workers() -> Any:
    """Worker processes for the report's figures, started now: one per further core, at most 3.

    They import matplotlib (the first also python-control) while this process computes
    the pipeline, then draw the figures alongside it. None on a single core. A context
    manager: the workers end with the block.
    """
    from ..present.report import figure_workers as start

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return start(min(cores - 1, 3))
