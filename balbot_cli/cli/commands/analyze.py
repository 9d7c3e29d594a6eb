"""``balbot analyze``: loop margins, root loci, sampled loops and the linearised cascade."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ..common import ConfigOption, JsonOption, fail, guarded, import_numerics, load
from ..output import check_file_target, check_folder_target, write_file, write_folder

if TYPE_CHECKING:
    from ...analysis import Analysis

OutOption = Annotated[
    str | None,
    typer.Option("--out", "-o", help="Folder for the root-locus, Bode and Nyquist PNGs (and analysis.json)."),
]
SampleTimeOption = Annotated[
    float | None,
    typer.Option(
        "--sample-time", help="Also analyse the loops sampled at this period, s (ZOH); default from the config."
    ),
]
DelayOption = Annotated[
    float | None,
    typer.Option(
        "--delay", help="Plant-input delay of the sampled loops, s (needs a sample time); default from the config."
    ),
]

ExportOption = Annotated[
    str | None,
    typer.Option(
        "--export",
        help="Write the loops, closed loops, plant and controller as linear systems (A, B, C, D, sample time "
        "(0: continuous), state/input/output names and units, feedback sign, delay in the states, marginal "
        "modes) to this file: .json, .npz or .mat (MATLAB/Octave). The tilt loop at u2, the inner yaw loop at w, "
        "the cascade broken at u1 and at u2, their sampled versions as the firmware runs them when a sample "
        "time is set, the cascade, the closed loops, the plant and the controller.",
    ),
]
_EXPORT_SUFFIXES = (".json", ".npz", ".mat")


def analyze(
    config: ConfigOption = None,
    out: OutOption = None,
    as_json: JsonOption = False,
    sample_time: SampleTimeOption = None,
    delay: DelayOption = None,
    export: ExportOption = None,
) -> None:
    """Margins (gain up/down, phase, delay, disk), |S|, |T|, poles and root loci of the loops."""

    def run() -> None:
        import json

        from ...analysis import as_dict
        from ...pipeline import analyze_config
        from ...present.analysis_text import format_text

        if sample_time is not None and not (math.isfinite(sample_time) and sample_time > 0):
            fail(f"--sample-time must be a positive number of seconds, got {sample_time:g}")
        if delay is not None and not (math.isfinite(delay) and delay >= 0):
            fail(f"--delay must be >= 0 s, got {delay:g}")
        out_dir = _check_out(out) if out is not None else None
        export_path = _check_export(export) if export is not None else None
        cfg = load(config)
        import_numerics(integrate=False)
        ts = sample_time if sample_time is not None else cfg.analysis.sample_time
        dl = delay if delay is not None else cfg.analysis.delay
        if dl and ts is None:
            fail("a delay is analysed in the sampled loop: give --sample-time (or analysis.sample_time)")
        result = analyze_config(cfg, sample_time=ts, delay=dl)
        data = {"source": cfg.source, **as_dict(result)}
        text = json.dumps(data, indent=2, allow_nan=False)
        if out_dir is not None:
            _write_out(out_dir, result, text)
        if export_path is not None:
            n = _write_export(export_path, result, cfg.source)
            typer.echo(f"balbot: exported {n} systems to {export_path}", err=True)
        if as_json:
            typer.echo(text)
        else:
            typer.echo(format_text(cfg.source, result, out_dir))

    guarded(run)


def _check_out(out: str) -> Path:
    """Validate --out before anything is computed (exit 2 on a user error)."""
    p = Path(out)
    check_folder_target("--out", p)
    return p


def _check_export(export: str) -> Path:
    """Validate --export (suffix and target) before anything is computed (exit 2)."""
    p = Path(export)
    if p.suffix.lower() not in _EXPORT_SUFFIXES:
        fail(f"--export {export}: unknown format {p.suffix or '(none)'!r}: expected a .json, .npz or .mat file")
    check_file_target("--export", p)
    return p


def _write_export(path: Path, result: Analysis, source: str) -> int:
    """Write the systems of ``result`` to ``path`` (format from the suffix); their number."""
    from ...analysis import loop_systems
    from ...present.export import export_bytes

    systems = loop_systems(result)
    write_file(path, lambda: export_bytes(systems, path.suffix.lower(), source), option="--export")
    return len(systems)


def _write_out(out_dir: Path, result: Analysis, text: str) -> None:
    """Write all figures and analysis.json into ``out_dir``, all or nothing.

    Other files in ``out_dir`` are kept (:func:`balbot_cli.cli.output.write_folder`).
    """
    from ...present.plots_analysis import FIGURE_NAMES, figure_png, make_figures

    figures: dict[str, Any] = {}

    def draw(name: str) -> bytes:
        if not figures:
            figures.update(make_figures(result))
        return figure_png(figures[name])

    files: dict[str, Any] = {name: (lambda name=name: draw(name)) for name in FIGURE_NAMES}
    files["analysis.json"] = text + "\n"
    write_folder(out_dir, files, option="--out")
