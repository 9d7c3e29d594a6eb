"""The figures of ``balbot identify`` and the report's "Model vs robot": a log against its model.

* :func:`prediction_figure`: per channel, the log as measured and the model's prediction
  over each horizon-long segment from the initial state that best explains it (the
  figure of MATLAB's ``compare``);
* :func:`whiteness_figure`: per channel, the residual's autocorrelation at lags
  1..25 samples with the 95 % band of a white sequence (``resid``).

Both draw a :class:`~balbot_cli.identify.LogFit` as it is: nothing is computed here.
Deterministic output: fixed size and margins (:mod:`.layout`), no metadata.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..identify import LogFit

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["CHANNEL_LABELS", "figure_files", "prediction_figure", "whiteness_figure"]

CHANNEL_LABELS: dict[str, tuple[str, float]] = {
    "tilt": ("tilt in deg", 180.0 / math.pi),
    "tilt_rate": ("tilt rate in deg/s", 180.0 / math.pi),
    "phi_right": ("right wheel in rad", 1.0),
    "phi_left": ("left wheel in rad", 1.0),
    "yaw_rate": ("yaw rate in deg/s", 180.0 / math.pi),
}
"""Each channel's axis label and the factor from SI to the unit shown."""

MEASURED: dict[str, Any] = dict(color="0.6", lw=2.2, ls="-", label="measured")
PREDICTED: dict[str, Any] = dict(color="#c0392b", lw=1.0, ls="-", label="predicted from each segment's start")
WINDOW_SEGMENTS = 8
"""The prediction figure shows the log's first segments, at least this many (and at least
:data:`WINDOW_SECONDS`): a whole log's hundreds of segments would be one smear."""
WINDOW_SECONDS = 3.0
ROW_HEIGHT = 1.35
"""Height of one channel's axes, in."""


def _fig(nrows: int, hspace: float = 0.12) -> tuple[Figure, Sequence[Axes]]:
    from matplotlib.figure import Figure

    from .layout import set_margins

    fig = Figure(figsize=(6.8, 0.9 + ROW_HEIGHT * nrows), dpi=100)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    set_margins(fig, left=0.95, right=0.15, top=0.35, bottom=0.52, hspace=hspace, nrows=nrows)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, list(axes)


def _note(ax: Axes, text: str, *, with_lines: bool = False) -> None:
    """``text`` in a box where the axes' data leaves room (a legend's ``best`` place), with the
    line styles' legend when ``with_lines``."""
    kw: dict[str, Any] = dict(loc="best", fontsize=8, title=text, title_fontsize=8, framealpha=0.9)
    if with_lines:
        ax.legend(ncol=2, **kw)
    else:
        ax.legend(handles=[], **kw)


def _fit_label(value: float) -> str:
    from .identify_text import fit_text

    shown = fit_text(value)
    return "fit " + shown + ("" if shown in ("diverged", "-") else " %")


def _segments(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The segments (rows) as one line broken by NaN between them."""
    s = t.shape[0]
    gap = np.full((s, 1), np.nan)
    return np.hstack([t, gap]).ravel(), np.hstack([y, gap]).ravel()


def _window(fit: LogFit) -> int:
    """How many of the log's segments the prediction figure shows (see :data:`WINDOW_SEGMENTS`)."""
    s, length = fit.t.shape
    per = max(length * fit.sample_time, fit.sample_time)
    return min(s, max(WINDOW_SEGMENTS, math.ceil(WINDOW_SECONDS / per)))


def prediction_figure(fit: LogFit) -> Figure:
    """The first seconds of one log, measured (grey) and predicted over each segment (red), per channel, with
    the fit of the whole log."""
    fig, axes = _fig(len(fit.channels))
    diverged = not np.any(np.isfinite(fit.predicted))
    n = _window(fit)
    t = fit.t[:n]
    for j, (ax, name) in enumerate(zip(axes, fit.channels, strict=True)):
        label, scale = CHANNEL_LABELS[name]
        ax.plot(*_segments(t, scale * fit.measured[:n, :, j]), **MEASURED)
        if not diverged:
            ax.plot(*_segments(t, scale * fit.predicted[:n, :, j]), **PREDICTED)
        ax.set_ylabel(label, fontsize=9)
        _note(ax, _fit_label(fit.fit[j]), with_lines=j == 0)
    shown = "" if n == fit.t.shape[0] else f", the first {n} of {fit.t.shape[0]}"
    overall = _fit_label(fit.overall)
    title = f"{_title_name(fit.file)}: {fit.horizon:g} s segments{shown} ({overall} overall, whole log)"
    axes[0].set_title(title, fontsize=10)
    axes[-1].set_xlabel("t in s")
    return fig


def whiteness_figure(fit: LogFit) -> Figure:
    """The residual's autocorrelation per channel (stems) and the 95 % band of a white sequence (dashed)."""
    fig, axes = _fig(len(fit.channels), hspace=0.22)
    for ax, name, w in zip(axes, fit.channels, fit.whiteness, strict=True):
        rho = np.asarray(w.autocorrelation)
        lags = np.arange(1, rho.size + 1)
        ok = np.abs(rho) <= w.band if math.isfinite(w.band) else np.zeros(rho.size, dtype=bool)
        ax.vlines(lags[ok], 0.0, rho[ok], color="#2471a3", lw=2.0)
        ax.vlines(lags[~ok], 0.0, np.nan_to_num(rho[~ok]), color="#c0392b", lw=2.0)
        ax.axhline(0.0, color="black", lw=0.8)
        if math.isfinite(w.band):
            for sign in (1.0, -1.0):
                ax.axhline(sign * w.band, color="black", lw=0.9, ls="--")
        peak = max(float(np.nanmax(np.abs(rho))) if rho.size and np.any(np.isfinite(rho)) else 0.0, 2.0 * w.band, 0.05)
        ax.set_ylim(-1.15 * peak, 1.15 * peak)
        ax.set_xlim(0.0, rho.size + 1.0)
        ax.set_ylabel(name, fontsize=9)
        white = "white" if w.white else "NOT white"
        _note(ax, "diverged" if w.allowed < 0 else f"{w.outside}/{rho.size} outside, {white}")
    band = fit.whiteness[0].band if fit.whiteness else math.nan
    shown = f"\u00b1{band:.3g}" if math.isfinite(band) else "none"
    axes[0].set_title(f"{_title_name(fit.file)}: residual autocorrelation (95 % band {shown}, dashed)", fontsize=10)
    axes[-1].set_xlabel("lag in samples")
    return fig


def _title_name(file: str, room: int = 32) -> str:
    """The log's file name as a title shows it: no folders, and at most ``room`` characters
    (the middle elided), so the title stays inside the figure whatever the path."""
    name = re.split(r"[\\/]", file)[-1]
    if len(name) <= room:
        return name
    keep = room - 1
    return name[: keep - keep // 2] + "\u2026" + name[len(name) - keep // 2 :]


def _stem(file: str) -> str:
    name = re.split(r"[\\/]", file)[-1]
    stem = name.rsplit(".", 1)[0] if "." in name[1:] else name
    return re.sub(r"[^A-Za-z0-9_-]+", "_", stem).strip("_") or "log"


def figure_files(fits: Sequence[LogFit]) -> list[tuple[str, Callable[[], Figure]]]:
    """``(file name, draw)`` of every figure of ``fits``: ``fit-<log>.png`` and ``whiteness-<log>.png`` per log
    (a log's name made a plain file name, numbered when two logs share one)."""
    out: list[tuple[str, Callable[[], Figure]]] = []
    seen: dict[str, int] = {}
    for fit in fits:
        stem = _stem(fit.file)
        seen[stem] = seen.get(stem, 0) + 1
        if seen[stem] > 1:
            stem = f"{stem}-{seen[stem]}"
        out.append((f"fit-{stem}.png", functools.partial(prediction_figure, fit)))
        out.append((f"whiteness-{stem}.png", functools.partial(whiteness_figure, fit)))
    return out
