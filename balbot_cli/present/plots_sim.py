"""The paper's three figures for a simulation run (Figs. 7-12 style).

Actual trajectory red solid, reference black dashed, as in the paper. Deterministic
output: Agg backend, fixed size and DPI, no timestamps in the files.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model import ALPHA, OMEGA4, X, Y
from ..numfmt import fmt_quantity
from ..simulation import SimResult

if TYPE_CHECKING:  # matplotlib is imported where a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "SIM_FIGURES",
    "figure_bytes",
    "firmware_comparison_figure",
    "path_figure",
    "tilt_figure",
    "torque_figure",
    "velocity_heading_figure",
]

ACTUAL: dict[str, Any] = dict(color="#c0392b", lw=1.6, ls="-", label="actual")
REFERENCE: dict[str, Any] = dict(color="black", lw=1.2, ls="--", label="reference")
MEASURED: dict[str, Any] = dict(color="#2471a3", lw=0.8, ls="-", alpha=0.8, label="measured by the firmware")
REQUESTED: dict[str, Any] = dict(color="black", lw=1.0, ls="--", label="requested by the law")
APPLIED: dict[str, Any] = dict(color="#c0392b", lw=1.4, ls="-", label="applied to the wheel")


def _fig(nrows: int = 1, size: tuple[float, float] = (6.4, 4.2)) -> tuple[Figure, Sequence[Axes]]:
    """A figure of ``nrows`` axes over a shared time (or x) axis, at fixed margins (:mod:`.layout`).

    The margins, in inches, hold one line of title, y tick labels of up to six
    characters with a y label beside them, and the x tick labels with an x label below.
    """
    from matplotlib.figure import Figure

    from .layout import set_margins

    fig = Figure(figsize=size, dpi=100)
    axes = fig.subplots(nrows, 1, sharex=nrows > 1, squeeze=False)[:, 0]
    set_margins(fig, left=0.85, right=0.15, top=0.32, bottom=0.52, hspace=0.12, nrows=nrows)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, list(axes)


def path_figure(res: SimResult) -> Figure:
    """x-y path of the robot against the reference (Figs. 7 and 10)."""
    fig, (ax,) = _fig(size=(5.6, 5.0))
    ax.plot(res.signal("x_ref"), res.signal("y_ref"), **REFERENCE)
    ax.plot(res.states[:, X], res.states[:, Y], **ACTUAL)
    ax.plot(res.states[0, X], res.states[0, Y], "o", color=ACTUAL["color"], ms=5, label="start")
    if res.metrics.fell:
        ax.plot(res.states[-1, X], res.states[-1, Y], "x", color="black", ms=9, mew=2, label="fell")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x in m")
    ax.set_ylabel("y in m")
    ax.set_title(f"{res.scenario}: path")
    ax.legend(loc="best", fontsize=8)
    return fig


def velocity_heading_figure(res: SimResult) -> Figure:
    """Path velocity v and heading theta (degrees) over time (Figs. 8 and 11)."""
    fig, (ax1, ax2) = _fig(2, size=(6.4, 5.0))
    ax1.plot(res.t, res.signal("v_ref"), **REFERENCE)
    ax1.plot(res.t, res.states[:, OMEGA4], **ACTUAL)
    ax1.set_ylabel("v in m/s")
    ax1.set_title(f"{res.scenario}: path velocity and heading")
    ax1.legend(loc="best", fontsize=8)
    ax2.plot(res.t, np.degrees(res.signal("theta_ref")), **REFERENCE)
    ax2.plot(res.t, np.degrees(res.theta), **ACTUAL)
    ax2.set_ylabel("theta in deg")
    ax2.set_xlabel("t in s")
    return fig


def tilt_figure(res: SimResult) -> Figure:
    """Tilt alpha (degrees) over time, reference 0 (Figs. 9 and 12)."""
    fig, (ax,) = _fig(size=(6.4, 3.6))
    ax.plot(res.t, np.zeros_like(res.t), **REFERENCE)
    if "alpha_measured" in res.signal_names:  # under the true tilt
        ax.plot(res.t, np.degrees(res.signal("alpha_measured")), **MEASURED)
    ax.plot(res.t, np.degrees(res.states[:, ALPHA]), **ACTUAL)
    ax.set_xlabel("t in s")
    ax.set_ylabel("alpha in deg")
    ax.set_title(f"{res.scenario}: tilt (max {fmt_quantity(res.metrics.max_tilt_deg, 'deg', digits=3)})")
    ax.legend(loc="best", fontsize=8)
    return fig


def torque_figure(res: SimResult) -> Figure:
    """Wheel torques over time: what the law requested against what reached each wheel.

    The two differ where the torque saturates at ``tau_max`` and, in a firmware run, by
    the motors' torque-speed limit (the logged request is the command in force).
    """
    fig, axes = _fig(2, size=(6.4, 5.0))
    m = res.metrics
    for ax, wheel, side in zip(axes, ("1", "2"), ("right", "left"), strict=True):
        ax.plot(res.t, res.signal(f"tau{wheel}_requested"), **REQUESTED)
        ax.plot(res.t, res.signal(f"tau{wheel}"), **APPLIED)
        ax.set_ylabel(f"tau{wheel} ({side}) in N m")
    axes[0].set_title(
        f"{res.scenario}: wheel torques (peak requested {fmt_quantity(m.peak_torque_requested, 'N m', digits=3)}, "
        f"applied {fmt_quantity(m.peak_torque, 'N m', digits=3)}, {fmt_quantity(m.saturated_time, 's', digits=3)} "
        "limited)",
        fontsize=9,
    )
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_xlabel("t in s")
    return fig


SIM_FIGURES = (
    ("path", path_figure),
    ("velocity_heading", velocity_heading_figure),
    ("tilt", tilt_figure),
    ("torque", torque_figure),
)
"""(file stem, figure function) of the figures: the paper's three, then the torques."""


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """Render a figure to bytes; SVG/PNG metadata is stripped for reproducible files."""
    from .render import savefig_bytes

    meta = {"Software": None} if fmt == "png" else {"Date": None, "Creator": None}
    return savefig_bytes(fig, fmt, metadata=meta)


def firmware_comparison_figure(firmware: SimResult, ideal: SimResult) -> Figure:
    """One scenario as the firmware runs it beside the ideal continuous loop: tilt and tracking error."""
    from .layout import plain_log_ticks

    fig, (ax1, ax2) = _fig(2, size=(6.4, 5.0))
    ideal_style: dict[str, Any] = dict(color="black", lw=1.1, ls="--", label="ideal continuous loop")
    fw_style: dict[str, Any] = dict(color="#c0392b", lw=1.4, ls="-", label="as the firmware runs it")
    ax1.plot(ideal.t, np.degrees(ideal.states[:, ALPHA]), **ideal_style)
    ax1.plot(firmware.t, np.degrees(firmware.states[:, ALPHA]), **fw_style)
    ax1.set_ylabel("alpha in deg")
    ax1.set_title(f"{firmware.scenario}: firmware loop against the ideal loop")
    ax1.legend(loc="best", fontsize=8)
    ax2.semilogy(ideal.t, np.maximum(ideal.signal("d"), 1e-6), **ideal_style)
    ax2.semilogy(firmware.t, np.maximum(firmware.signal("d"), 1e-6), **fw_style)
    plain_log_ticks(ax2.yaxis)
    ax2.set_ylabel("tracking error d in m")
    ax2.set_xlabel("t in s")
    return fig
