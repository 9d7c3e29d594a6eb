"""Figures of a robust sweep: metric histograms with their limits, failures over two parameters, the region map."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # matplotlib is imported where a figure is drawn
    from matplotlib.figure import Figure

__all__ = ["failure_scatter_figure", "metric_histograms_figure", "region_figure"]

PASS: dict[str, Any] = dict(color="#7f8c8d", s=10, alpha=0.6, label="meets every requirement")
FAIL: dict[str, Any] = dict(color="#c0392b", s=14, alpha=0.9, marker="x", label="fails a requirement")


def _figure(size: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=size, dpi=100, layout="constrained")


def metric_histograms_figure(panels: Sequence[tuple[str, np.ndarray, float | None, str]]) -> Figure:
    """One histogram per ``(title, values, limit or None, unit)``; the limit as a dashed red line."""
    n = len(panels)
    cols = min(3, max(n, 1))
    rows = (n + cols - 1) // cols
    fig = _figure((3.2 * cols, 2.5 * rows))
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, (title, values, limit, unit) in zip(axes, panels, strict=False):
        v = np.asarray(values, dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = float(v.min()), float(v.max())
            if limit is not None:  # the bins span the data and the limit: bars keep their width
                lo, hi = min(lo, limit), max(hi, limit)
            edges = np.linspace(lo, hi, 41) if hi > lo else 30
            ax.hist(v, bins=edges, color="#5d6d7e", alpha=0.85)
        if limit is not None:
            ax.axvline(limit, color="#c0392b", ls="--", lw=1.4, label=f"limit {limit:g} {unit}".strip())
            ax.legend(loc="best", fontsize=7)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig


def failure_scatter_figure(x: np.ndarray, y: np.ndarray, failed: np.ndarray, xlabel: str, ylabel: str) -> Figure:
    """Every sample over two parameters; failing samples marked."""
    fig = _figure((6.0, 4.2))
    ax = fig.subplots()
    failed = np.asarray(failed, dtype=bool)
    ax.scatter(x[~failed], y[~failed], **PASS)
    ax.scatter(x[failed], y[failed], **FAIL)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title("samples over the two parameters failures correlate with most")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return fig


def region_figure(
    tilt_deg: np.ndarray, rate_deg_s: np.ndarray, recovered: np.ndarray, max_tilt: float, tau: str
) -> Figure:
    """The region of attraction: recovered (green) or fell (red) per initial tilt x tilt rate."""
    from matplotlib.colors import ListedColormap

    fig = _figure((6.0, 4.4))
    ax = fig.subplots()
    dt = (tilt_deg[1] - tilt_deg[0]) / 2 if len(tilt_deg) > 1 else 0.5
    dr = (rate_deg_s[1] - rate_deg_s[0]) / 2 if len(rate_deg_s) > 1 else 0.5
    ax.imshow(
        np.asarray(recovered, dtype=float),
        origin="lower",
        aspect="auto",
        cmap=ListedColormap(["#e6b0aa", "#a9dfbf"]),
        vmin=0,
        vmax=1,
        extent=(tilt_deg[0] - dt, tilt_deg[-1] + dt, rate_deg_s[0] - dr, rate_deg_s[-1] + dr),
        interpolation="nearest",
    )
    ax.axvline(max_tilt, color="black", ls="--", lw=1.0)
    ax.axvline(-max_tilt, color="black", ls="--", lw=1.0, label=f"largest tilt recovered from rest: {max_tilt:.2f} deg")
    ax.plot([], [], "s", color="#a9dfbf", label="recovered")
    ax.plot([], [], "s", color="#e6b0aa", label="fell or not upright")
    ax.set_xlabel("initial tilt alpha0 in deg", labelpad=1)
    ax.set_ylabel("initial tilt rate in deg/s")
    ax.set_title(f"region of attraction, holding a point (torque limit {tau})")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncols=3, fontsize=7, frameon=False)
    return fig
