"""Fixed figure margins and plain-text log ticks: the report's figures without a layout engine.

Matplotlib's constrained layout measures every tick label, title and axis label of a
figure before it is drawn; for the report's figures that was about 30 % of their CPU
time (with :func:`~.render.savefig_bytes`' single layout pass). Their content is known
(one-line tick labels of at most about six characters, fixed titles and axis labels),
so each figure function places its axes at fixed margins in inches instead,
:func:`set_margins`; ``tests/test_figures.py`` checks that no text is clipped or
overlaps another. (The robustness figures, with a variable grid of panels, keep
constrained layout.)

Log axes get :func:`plain_log_ticks`: the labels of matplotlib's default (``10⁻²``,
``2×10⁻²``) written with Unicode superscripts as plain text, where the default writes
them in mathtext (whose parser is built on first use, ~0.2 s per process). A log
axis's minor grid is :func:`log_minor_grid`: one line collection, where matplotlib
makes a tick (two tick marks, a grid line, two labels) for each of the ~50 minor
ticks of a Bode plot; the minor tick marks are left out.
"""

from __future__ import annotations

import math
from typing import Any

from matplotlib.ticker import LogFormatter

__all__ = [
    "MIN_TEXT_PT",
    "REPORT_COLUMN_IN",
    "REPORT_WIDE_IN",
    "PlainLogFormatter",
    "log_minor_grid",
    "plain_log_ticks",
    "set_margins",
    "shown_pt",
    "superscript_log",
]

MIN_TEXT_PT = 8.0
"""The smallest text of a figure as the report shows it, pt."""
REPORT_COLUMN_IN = 6.0
"""Width of a figure in the report's two columns (``reports/templates/report.css``: a 76rem page,
two columns of about 36rem at 16 px/rem and 96 px/in), in; a figure no wider is not scaled down."""
REPORT_WIDE_IN = 10.0
"""Width of a wide figure in the report (``max-width: 60rem``), in."""


def shown_pt(fontsize: float, figure_width_in: float, *, wide: bool = False) -> float:
    """The size text of ``fontsize`` pt shows at in the report, where a figure wider than its
    slot (:data:`REPORT_COLUMN_IN`, :data:`REPORT_WIDE_IN`) is scaled down to it, pt."""
    slot = REPORT_WIDE_IN if wide else REPORT_COLUMN_IN
    return fontsize * min(1.0, slot / figure_width_in)


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def set_margins(
    fig: Any,
    *,
    left: float,
    right: float,
    top: float,
    bottom: float,
    hspace: float = 0.0,
    wspace: float = 0.0,
    nrows: int = 1,
    ncols: int = 1,
) -> None:
    """Place a figure's grid of subplots at fixed margins, all in inches.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure without a layout engine, before or after ``subplots``.
    left, right, top, bottom : float
        Space between the figure's edge and the outer axes, in.
    hspace, wspace : float
        Space between rows and between columns of axes, in.
    nrows, ncols : int
        Shape of the grid (for ``hspace`` and ``wspace``).
    """
    w, h = fig.get_size_inches()
    inner_w = w - left - right - (ncols - 1) * wspace
    inner_h = h - top - bottom - (nrows - 1) * hspace
    if inner_w <= 0 or inner_h <= 0:
        raise ValueError(f"margins leave no room for the axes of a {w:g} x {h:g} in figure")
    fig.subplots_adjust(
        left=left / w,
        right=1.0 - right / w,
        bottom=bottom / h,
        top=1.0 - top / h,
        hspace=hspace / (inner_h / nrows),  # matplotlib: a fraction of the mean axes height
        wspace=wspace / (inner_w / ncols),  # ... and width
    )


def superscript_log(x: float) -> str:
    """A log-axis tick label in plain text: ``10⁻²`` at a power of ten, else ``2×10⁻²``.

    What matplotlib's default log formatter writes in mathtext, with Unicode superscripts.
    """
    if not x > 0 or not math.isfinite(x):
        return ""
    fx = math.log10(x)
    k = round(fx)
    if abs(fx - k) < 1e-10:
        return "10" + str(k).translate(_SUPERSCRIPT)
    e = math.floor(fx)
    coeff = x / 10.0**e
    return f"{coeff:.3g}\u00d710" + str(e).translate(_SUPERSCRIPT)


class PlainLogFormatter(LogFormatter):
    """matplotlib's log formatter (which ticks get a label) with :func:`superscript_log` labels."""

    def _num_to_string(self, x: float, vmin: float, vmax: float) -> str:
        return superscript_log(x)


def plain_log_ticks(axis: Any) -> None:
    """Plain-text labels on a log axis, on the ticks matplotlib's default labels (:class:`PlainLogFormatter`)."""
    axis.set_major_formatter(PlainLogFormatter(10.0))
    axis.set_minor_formatter(PlainLogFormatter(10.0, labelOnlyBase=False))


def log_minor_grid(ax: Any, lo: float, hi: float, **style: Any) -> None:
    """Vertical grid lines at 2..9 x 10^k over ``[lo, hi]`` (and a decade beyond) on a log x axis.

    Drawn as one :class:`~matplotlib.collections.LineCollection` in the style of the
    axes' grid (``style`` overrides it, e.g. ``lw``), below the data, clipped to the
    axes and without a say in the autoscaled limits; the x axis gets no minor ticks.
    """
    from matplotlib import rcParams
    from matplotlib.collections import LineCollection
    from matplotlib.ticker import NullLocator

    k0, k1 = math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 1
    xs = [m * 10.0**k for k in range(k0, k1 + 1) for m in range(2, 10)]
    segments = [[(x, 0.0), (x, 1.0)] for x in xs]
    kw = {
        "colors": rcParams["grid.color"],
        "linestyles": rcParams["grid.linestyle"],
        "linewidths": rcParams["grid.linewidth"],
        "alpha": rcParams["grid.alpha"],
    }
    if "lw" in style:
        kw["linewidths"] = style.pop("lw")
    kw.update(style)
    lines = LineCollection(segments, transform=ax.get_xaxis_transform(), zorder=1.5, **kw)
    ax.add_collection(lines, autolim=False)
    ax.xaxis.set_minor_locator(NullLocator())
