"""``balbot analyze``: loop margins, root loci, sampled loops and the linearised cascade."""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Annotated, Any

import typer

from ..common import ConfigOption, JsonOption, fail, guarded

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


def analyze(
    config: ConfigOption = None,
    out: OutOption = None,
    as_json: JsonOption = False,
    sample_time: SampleTimeOption = None,
    delay: DelayOption = None,
) -> None:
    """Margins (gain up/down, phase, delay, disk), |S|, |T|, poles and root loci of the loops."""

    def run() -> None:
        import json

        from ...analysis import as_dict
        from ...config import load_config
        from ...pipeline import analyze_config
        from ...present.analysis_text import format_text

        if sample_time is not None and not (math.isfinite(sample_time) and sample_time > 0):
            fail(f"--sample-time must be a positive number of seconds, got {sample_time:g}")
        if delay is not None and not (math.isfinite(delay) and delay >= 0):
            fail(f"--delay must be >= 0 s, got {delay:g}")
        out_dir = _check_out(out) if out is not None else None
        cfg = load_config(config)
        ts = sample_time if sample_time is not None else cfg.analysis.sample_time
        dl = delay if delay is not None else cfg.analysis.delay
        if dl and ts is None:
            fail("a delay is analysed in the sampled loop: give --sample-time (or analysis.sample_time)")
        result = analyze_config(cfg, sample_time=ts, delay=dl)
        data = {"source": cfg.source, **as_dict(result)}
        text = json.dumps(data, indent=2, allow_nan=False)
        if out_dir is not None:
            _write_out(out_dir, result, text)
        if as_json:
            typer.echo(text)
        else:
            typer.echo(format_text(cfg.source, result, out_dir))

    guarded(run)


def _check_out(out: str) -> Path:
    """Validate --out before anything is computed (exit 2 on a user error)."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        fail(f"--out {out}: exists and is not a folder")
    parent = p.absolute().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        fail(f"--out {out}: cannot write to {probe}")
    if p.is_dir() and not os.access(p, os.W_OK | os.X_OK):
        fail(f"--out {out}: folder is not writable")
    return p


def _missing_folders(path: Path) -> list[Path]:
    """The folders from ``path`` up that do not exist yet, deepest first."""
    out = []
    p = path.absolute()
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def _write_out(out_dir: Path, result: Any, text: str) -> None:
    """Write all figures and analysis.json into ``out_dir``, every file atomically.

    Every file is first written into a temporary folder inside ``out_dir`` (created if
    needed); only when all of them exist are they moved into ``out_dir``, one
    ``os.replace`` (an atomic rename within the folder) each, so no file is ever seen
    half-written. Other files already in ``out_dir`` are kept. The temporary folder is
    removed in every case. A failure while writing (a figure that cannot be drawn, a
    full disk) replaces nothing and leaves ``out_dir`` as it was; folders that were
    created for it and are still empty are removed again. Only a rename itself failing
    part-way (the folder's permissions changed under it, say) leaves the files renamed
    so far in place; each file is still either the old or the new one. The same
    convention as ``balbot simulate --out``.
    """
    from ...present.plots_analysis import make_figures, save_figure

    created = _missing_folders(out_dir)
    done = False
    tmp: Path | None = None
    try:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=".balbot-", dir=out_dir))
            names = []
            for name, fig in make_figures(result).items():
                save_figure(fig, tmp / name)
                names.append(name)
            (tmp / "analysis.json").write_text(text + "\n", encoding="utf-8")
            names.append("analysis.json")
            for name in names:
                os.chmod(tmp / name, 0o644)
            for name in names:
                os.replace(tmp / name, out_dir / name)
            done = True
        except OSError as exc:
            fail(f"--out {out_dir}: cannot write: {exc.strerror or exc}")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            for folder in created:  # deepest first; only while empty
                try:
                    folder.rmdir()
                except OSError:
                    break
