"""Figures of the linear analysis: root loci, Bode and Nyquist plots (matplotlib, Agg).

Imported only by commands. Every figure is a :class:`matplotlib.figure.Figure` built
without pyplot (no global state) and drawn from the results of
:mod:`balbot_cli.analysis`; nothing here computes a margin of its own.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..analysis import Analysis, LoopAnalysis, Margins, RootLocus, frequency_grid, frequency_response, nyquist_curve
from ..numfmt import NOT_APPLICABLE, fmt_margin, fmt_num
from .layout import MIN_TEXT_PT, log_minor_grid, plain_log_ticks, set_margins

__all__ = ["FIGURE_NAMES", "figure_png", "make_figure", "make_figures", "save_figure"]

FIGURE_NAMES: tuple[str, ...] = (
    "root_locus_tilt.png",
    "root_locus_yaw.png",
    "bode_tilt.png",
    "bode_yaw.png",
    "nyquist_tilt.png",
    "nyquist_yaw.png",
)
"""File names :func:`make_figures` produces (in this order)."""

_GAIN_UNITS = {"kappa": "", "k10": "N m/rad", "k11": "N m s/rad", "k20": "N m s/m", "yaw": "1/s"}
_LOCUS_PT = 9.0
"""Text of the root loci: the tilt loci (11 in) show at 10 in in the report, 9 pt as 8.2 pt."""
_CONT = "tab:blue"
_SAMP = "tab:orange"


def _fmt(x: float | None, unit: str = "", digits: int = 3) -> str:
    return fmt_margin(x, unit, digits=digits)


def _new(figsize: tuple[float, float]) -> Figure:
    """A figure without a layout engine: each maker sets its margins (:func:`.layout.set_margins`)."""
    fig = Figure(figsize=figsize, dpi=100)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path) -> None:
    """Write a figure as PNG, without a timestamp or software tag (deterministic)."""
    path.write_bytes(figure_png(fig))


def figure_png(fig: Figure) -> bytes:
    """A figure as PNG bytes (110 dpi), without a timestamp or software tag (deterministic)."""
    from .render import savefig_bytes

    return savefig_bytes(fig, "png", dpi=110, metadata={"Software": None})


# --------------------------------------------------------------------------- root locus


def _locus_axes(ax: Axes, rl: RootLocus, title: str) -> None:
    loci = np.asarray(rl.loci)
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, "-", lw=1.3, color=f"C{j % 10}")
    op, oz, dp = rl.open_loop_poles, rl.open_loop_zeros, rl.design_poles
    ax.plot(op.real, op.imag, "kx", ms=9, mew=2, label="open-loop poles")
    if oz.size:
        ax.plot(oz.real, oz.imag, "o", mfc="none", mec="k", ms=8, mew=1.5, label="open-loop zeros")
    ax.plot(dp.real, dp.imag, "s", color="tab:red", ms=7, label="design, \u03ba = 1")
    pts = [op, oz, dp]
    for b in rl.crossings:
        z = b.pole
        limiting = b in (rl.lower, rl.upper)
        ax.plot(
            [z.real, z.real],
            [z.imag, -z.imag],
            "D",
            color="tab:green" if limiting else "0.5",
            ms=7,
            label=None,
        )
        txt = f"\u03ba = {b.kappa:.3g}"
        if rl.name not in ("kappa", "tilt"):
            txt += f"\n({rl.name if rl.name != 'yaw' else 'k'} = {b.kappa * rl.nominal_gain:.3g})"
        ax.annotate(
            txt, (z.real, z.imag), textcoords="offset points", xytext=(8, 6), fontsize=_LOCUS_PT, color="darkgreen"
        )
        pts.append(np.array([z]))
    allp = np.concatenate([np.atleast_1d(p) for p in pts])
    if rl.discrete:
        th = np.linspace(0, 2 * math.pi, 400)
        ax.plot(np.cos(th), np.sin(th), "k--", lw=0.8, label="|z| = 1")
        ax.set_xlim(-1.3, 1.3)
        ax.set_ylim(-1.3, 1.3)
        ax.set_aspect("equal")
    else:
        allp = allp[np.isfinite(allp)]
        x0, x1 = min(0.0, float(allp.real.min())), max(0.0, float(allp.real.max()))
        y1 = max(1.0, float(np.abs(allp.imag).max()), 0.3 * (x1 - x0))
        pad = 0.2 * max(x1 - x0, 2 * y1)
        ax.axvline(0.0, color="k", lw=0.8, ls="--")
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(-y1 - pad, y1 + pad)
    ax.set_xlabel("Re s, 1/s")
    ax.set_ylabel("Im s, 1/s")
    ax.set_title(title, fontsize=10)
    ax.grid(True, lw=0.3)
    stable = []
    dp_unstable = np.any(np.abs(dp) >= 1.0) if rl.discrete else np.any(dp.real >= 0.0)
    if dp_unstable:
        stable.append("UNSTABLE at \u03ba = 1")
    elif rl.lower is not None or rl.upper is not None:
        lo = _fmt(rl.lower.kappa if rl.lower else 0.0)
        hi = _fmt(rl.upper.kappa if rl.upper else None)
        stable.append(f"stable for {lo} < \u03ba < {hi}")
    else:
        stable.append("stable for all \u03ba > 0 (no crossing)")
    ax.text(
        0.02,
        0.02,
        stable[0],
        transform=ax.transAxes,
        fontsize=_LOCUS_PT,
        va="bottom",
        bbox={"fc": "white", "alpha": 0.8},
    )


def _root_locus_tilt(a: Analysis) -> Figure:
    fig = _new((11, 9))
    axes = fig.subplots(2, 2)
    # the suptitle, two-line titles over every axes, x and y labels on every axes
    set_margins(fig, left=0.8, right=0.2, top=0.8, bottom=0.55, hspace=0.95, wspace=0.85, nrows=2, ncols=2)
    names = {
        "tilt": "all gains scaled by \u03ba",
        "k10": f"k10 = \u03ba \u00b7 {a.gains.k10:.4g} N m/rad",
        "k11": f"k11 = \u03ba \u00b7 {a.gains.k11:.4g} N m s/rad",
        "k20": f"k20 = \u03ba \u00b7 {a.gains.k20:.4g} N m s/m",
    }
    loci = {rl.name: rl for rl in a.loci}
    for ax, key in zip(axes.flat, ("tilt", "k10", "k11", "k20"), strict=True):
        rl = loci[key]
        _locus_axes(ax, rl, f"tilt loop: {names[key]}\n\u03ba = {rl.gains[0]:.2g} .. {rl.gains[-1]:.2g}")
    axes[0, 0].legend(fontsize=_LOCUS_PT, loc="upper left")
    fig.suptitle("Root loci of the tilt/velocity loop (eqs. 31-32), crossings = gain margins", fontsize=11)
    return fig


def _root_locus_yaw(a: Analysis) -> Figure:
    fig = _new((6.5, 5.5))
    ax = fig.subplots()
    set_margins(fig, left=0.8, right=0.2, top=0.5, bottom=0.55)  # a two-line title
    rl = next(r for r in a.loci if r.name == "yaw")
    _locus_axes(
        ax, rl, f"yaw loop L = k/s: k = \u03ba \u00b7 {a.yaw_k:g} 1/s\n\u03ba = {rl.gains[0]:.2g} .. {rl.gains[-1]:.2g}"
    )
    ax.legend(fontsize=_LOCUS_PT, loc="upper left")
    return fig


# --------------------------------------------------------------------------- Bode


def _phase_deg(L: np.ndarray, w: np.ndarray, w_ref: float | None) -> np.ndarray:
    ph: np.ndarray = np.degrees(np.unwrap(np.angle(L)))
    if w_ref is not None and w.size:
        i = int(np.argmin(np.abs(np.log(w / w_ref))))
        ph = ph - 360.0 * np.floor((ph[i] + 360.0) / 360.0)  # phase at crossover in [-360, 0)
    return ph


def _summary(m: Margins, label: str) -> str:
    """A loop's margins under the Bode plot, as ``balbot analyze`` writes them (:func:`~.numfmt.fmt_margin`)."""
    if not m.stable:
        return f"{label}:\nclosed loop UNSTABLE"
    delay = None if m.delay_margin_s is None else 1e3 * m.delay_margin_s
    lower = fmt_margin(m.gain_margin_lower_db, "dB", toward_zero=True)
    return (
        f"{label}:\n"
        f"GM {fmt_margin(m.gain_margin_db, 'dB')} / lower {lower}\n"
        f"PM {fmt_margin(m.phase_margin_deg, 'deg')} at {fmt_num(m.gain_crossover_rad_s, none=NOT_APPLICABLE)} rad/s\n"
        f"delay margin {fmt_margin(delay, 'ms')}\n"
        f"disk margin {fmt_margin(m.disk_margin)}"
    )


_LABEL_BOX = {"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1.0}
"""Behind a margin's label: readable where it crosses a curve or a grid line."""


def _bode_loop(axm: Axes, axp: Axes, la: LoopAnalysis, w: np.ndarray, color: str, label: str, side: int) -> float:
    """One loop's curves; margin arrows with short labels, left (side -1) or right (+1).

    Returns the phase the phase margin is measured from (the -180 deg line nearest the
    crossover, NaN without one): the phase axis must show it.
    """
    m = la.margins
    L = frequency_response(la.loop, w)
    mag = 20 * np.log10(np.abs(L))
    ph = _phase_deg(L, w, m.gain_crossover_rad_s)
    axm.semilogx(w, mag, color=color, lw=1.5, label=label)
    axp.semilogx(w, ph, color=color, lw=1.5, label=label)
    base = math.nan
    if not m.stable:
        return base
    ha = "left" if side > 0 else "right"
    off = (6 * side, 0)

    def ph_at(x: float) -> float:
        return float(np.interp(np.log(x), np.log(w), ph))

    def mag_at(x: float) -> float:
        return float(20 * np.log10(abs(frequency_response(la.loop, x))))

    if m.gain_crossover_rad_s is not None:
        wc = m.gain_crossover_rad_s
        p = ph_at(wc)
        base = -180.0 + 360.0 * round((p + 180.0) / 360.0)  # the nearest -180 deg line
        axp.annotate("", xy=(wc, p), xytext=(wc, base), arrowprops={"arrowstyle": "<->", "color": color, "lw": 1.2})
        axp.plot([wc], [p], "o", color=color, ms=5)
        axp.annotate(
            f"PM {fmt_num(m.phase_margin_deg, digits=3)}\u00b0",
            (wc, 0.5 * (p + base)),
            textcoords="offset points",
            xytext=off,
            ha=ha,
            va="center",
            fontsize=MIN_TEXT_PT,
            color=color,
            bbox=_LABEL_BOX,
        )
        axm.axvline(wc, color=color, lw=0.6, ls=":")
    for kappa, wp, name in (
        (m.gain_margin, m.phase_crossover_rad_s, "GM"),
        (m.gain_margin_lower, m.phase_crossover_lower_rad_s, "GM lower"),
    ):
        if kappa is None or wp is None or wp <= 0:
            continue  # no margin, or a real pole through s = 0 (stated in the summary)
        mg = mag_at(wp)
        axm.annotate("", xy=(wp, 0.0), xytext=(wp, mg), arrowprops={"arrowstyle": "<->", "color": color, "lw": 1.2})
        axm.plot([wp], [mg], "o", color=color, ms=5)
        axm.annotate(
            f"{name} {fmt_num(20 * math.log10(kappa), digits=3)} dB",
            (wp, 0.5 * mg),
            textcoords="offset points",
            xytext=off,
            ha=ha,
            va="center",
            fontsize=MIN_TEXT_PT,
            color=color,
            bbox=_LABEL_BOX,
        )
        axp.axvline(wp, color=color, lw=0.6, ls=":")
    return base


BODE_SIZE = (6.0, 7.2)
"""Bode figure size, in: as wide as the report's column, so that its 8 pt text shows at 8 pt."""
_SUMMARY_IN = 1.0
"""Height under the phase plot for the margins of the loops (five lines of 8 pt), in."""


def _bode(a: Analysis, which: str) -> Figure:
    cont = a.tilt if which == "tilt" else a.yaw
    samp = a.tilt_sampled if which == "tilt" else a.yaw_sampled
    fig = _new(BODE_SIZE)
    axm, axp = fig.subplots(2, 1, sharex=True)
    set_margins(fig, left=0.8, right=0.15, top=0.3, bottom=0.55 + _SUMMARY_IN, hspace=0.12, nrows=2)
    w = np.asarray(frequency_grid(cont.loop, 1500))
    w = w[(w > w[0]) & (w < w[-1])]
    bases = [_bode_loop(axm, axp, cont, w, _CONT, "continuous", -1)]
    texts = [(_summary(cont.margins, "continuous"), _CONT)]
    if samp is not None:
        assert samp.loop.dt is not None  # a sampled loop
        ws = w[w < math.pi / samp.loop.dt]
        lab = f"sampled, Ts = {a.sample_time:g} s, delay {a.delay:g} s"
        bases.append(_bode_loop(axm, axp, samp, ws, _SAMP, lab, +1))
        texts.append((_summary(samp.margins, lab), _SAMP))
        axm.axvline(math.pi / samp.loop.dt, color=_SAMP, lw=0.8, ls="--")
        axp.axvline(math.pi / samp.loop.dt, color=_SAMP, lw=0.8, ls="--", label="Nyquist frequency")
    axm.axhline(0.0, color="k", lw=0.8)
    lo, hi = axp.get_ylim()
    shown = [b for b in bases if math.isfinite(b)]
    if shown:  # the phase margins' arrows end on a -180 deg line: on the axes (a flat -90 deg yaw phase)
        pad = 0.05 * (max(hi, *shown) - min(lo, *shown))
        lo, hi = min(lo, min(shown) - pad), max(hi, max(shown) + pad)
    for k in range(math.floor((lo + 180) / 360), math.ceil((hi + 180) / 360) + 1):
        axp.axhline(-180.0 + 360.0 * k, color="k", lw=0.8, ls="--")
    axp.set_ylim(lo, hi)
    plain_log_ticks(axm.xaxis)  # after semilogx (which sets the default formatter)
    plain_log_ticks(axp.xaxis)
    axm.set_ylabel("|L| dB")
    axp.set_ylabel("arg L, deg")
    axp.set_xlabel("\u03c9, rad/s")
    for ax in (axm, axp):
        ax.grid(True, which="major", lw=0.3)
        log_minor_grid(ax, float(w[0]), float(w[-1]), lw=0.3)  # the minor grid without minor ticks
    axm.legend(fontsize=MIN_TEXT_PT, loc="lower left")
    # the margins under the plots, side by side (where no curve runs)
    width, height = fig.get_size_inches()
    for (txt, col), x, ha in zip(texts, (0.1 / width, 1.0 - 0.1 / width), ("left", "right"), strict=False):
        fig.text(
            x, 0.1 / height, txt, ha=ha, va="bottom", multialignment="left", fontsize=MIN_TEXT_PT, color=col,
            bbox={"fc": "white", "ec": col, "alpha": 0.9},
        )  # fmt: skip
    where = "u2 (tilt/velocity loop)" if which == "tilt" else "u1 (yaw loop, L = k/s)"
    axm.set_title(f"Bode plot of the loop broken at {where}", fontsize=10)
    _labels_inside(fig, (axm, axp))
    return fig


def _labels_inside(fig: Figure, axes: tuple[Axes, ...]) -> None:
    """A margin label right of its arrow that would run past the figure's right edge (a
    phase crossover near the Nyquist frequency of a fast sampled loop) goes left of it."""
    from matplotlib.text import Annotation

    fig.draw_without_rendering()
    right = fig.bbox.x1
    for ax in axes:
        for t in ax.texts:
            if isinstance(t, Annotation) and t.get_text() and t.get_window_extent().x1 > right:
                t.set_horizontalalignment("right")
                t.xyann = (-abs(t.xyann[0]), t.xyann[1])


# --------------------------------------------------------------------------- Nyquist


def _compress(L: np.ndarray, R: float) -> np.ndarray:
    """Radial compression: identity inside |L| <= R, ``2R - R^2/|L|`` outside (C1, < 2R)."""
    r = np.abs(L)
    out = np.where(r <= R, r, 2 * R - R * R / np.maximum(r, 1e-300))
    return np.where(r > 0, L / np.maximum(r, 1e-300) * out, 0)


def _nyquist_loop(ax: Axes, la: LoopAnalysis, R: float, color: str, label: str) -> int:
    nc = nyquist_curve(la.loop)
    vals = _compress(np.asarray(nc.values), R)
    om = np.asarray(nc.omega)
    pos = np.where(om > 0, 1.0, np.nan)
    neg = np.where(om < 0, 1.0, np.nan)
    ind = np.where(np.isnan(om), 1.0, np.nan)  # indentations around boundary poles, closing arc
    ax.plot(vals.real * pos, vals.imag * pos, "-", color=color, lw=1.5, label=f"{label} (\u03c9 > 0)")
    ax.plot(vals.real * neg, vals.imag * neg, "--", color=color, lw=1.0, label=f"{label} (\u03c9 < 0)")
    if np.any(np.isfinite(ind)):
        ax.plot(vals.real * ind, vals.imag * ind, ":", color=color, lw=1.0, label=f"{label} (indentation)")
    # direction arrows on the positive-frequency branch
    idx = np.nonzero(om > 0)[0]
    for frac in (0.3, 0.6, 0.85):
        if idx.size > 10:
            i = idx[int(frac * (idx.size - 2))]
            ax.annotate(
                "",
                xy=(vals[i + 1].real, vals[i + 1].imag),
                xytext=(vals[i].real, vals[i].imag),
                arrowprops={"arrowstyle": "->", "color": color, "lw": 1.5},
            )
    m = la.margins
    for kappa in (m.gain_margin, m.gain_margin_lower):
        if kappa is not None:
            pt = _compress(np.array([-1.0 / kappa + 0j]), R)[0]
            ax.plot([pt.real], [0.0], "D", color=color, ms=6, mec="k", mew=0.6)
    return nc.encirclements


def _nyquist_zoom(ins: Axes, la: LoopAnalysis, color: str) -> None:
    """Zoom on the origin, where a sampled loop crosses the real axis at -1/GM (its own axes)."""
    m = la.margins
    assert m.gain_margin is not None
    x = 1.0 / m.gain_margin
    r = max(3.0 * x, 0.05)
    nc = nyquist_curve(la.loop)
    vals, om = np.asarray(nc.values), np.asarray(nc.omega)
    sel = np.where(om > 0, 1.0, np.nan)
    ins.plot(vals.real * sel, vals.imag * sel, "-", color=color, lw=1.2)
    ins.plot([-x], [0.0], "D", color=color, ms=5, mec="k", mew=0.6)
    ins.axhline(0, color="k", lw=0.5)
    ins.axvline(0, color="k", lw=0.5)
    ins.set_xlim(-r, r)
    ins.set_ylim(-r, r)
    ins.set_aspect("equal")
    ins.locator_params(nbins=3)
    ins.tick_params(labelsize=MIN_TEXT_PT)
    ins.grid(True, lw=0.3)
    ins.set_title(f"zoom: -1/GM = {fmt_num(-x, digits=3)}", fontsize=MIN_TEXT_PT)


NYQUIST_WIDTH = 6.0
"""Nyquist figure width, in: the report's column, so that its 8 pt text shows at 8 pt."""
_NY_LEFT, _NY_RIGHT, _NY_AXES = 0.75, 0.25, 5.0
"""Left and right margins and the side of the square axes, in."""
_NY_ZOOM = 1.6
"""Side of the zoom on the origin, in: below the axes, beside the legend, so that it covers no curve."""


def _nyquist(a: Analysis, which: str) -> Figure:
    cont = a.tilt if which == "tilt" else a.yaw
    samp = a.tilt_sampled if which == "tilt" else a.yaw_sampled
    zoomed = samp is not None and samp.margins.gain_margin is not None
    R = 3.0
    lines = [f"continuous: {{}} ccw encirclement(s) of -1, {cont.margins.open_loop_unstable_poles} unstable OL pole(s)"]
    if samp is not None:
        lines.append(f"sampled: {{}} ccw encirclement(s), {samp.margins.open_loop_unstable_poles} unstable OL pole(s)")
    top = 0.2 + 0.16 * (1 + len(lines))  # 9 pt title lines
    below = 0.55 + (0.35 + _NY_ZOOM + 0.4 if zoomed else 0.95)  # x label, then the zoom and the legend
    fig = _new((NYQUIST_WIDTH, top + _NY_AXES + below))
    width, height = fig.get_size_inches()
    ax = fig.add_axes((_NY_LEFT / width, below / height, _NY_AXES / width, _NY_AXES / height))
    enc = [_nyquist_loop(ax, cont, R, _CONT, "continuous")]
    if samp is not None:
        enc.append(_nyquist_loop(ax, samp, R, _SAMP, f"sampled Ts = {a.sample_time:g} s"))
    th = np.linspace(0, 2 * math.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8, ls=":", label="|L| = 1")
    ax.plot(R * np.cos(th), R * np.sin(th), color="0.8", lw=0.8, ls="-.", label=f"|L| = {R:g}; compressed beyond")
    ax.plot([-1], [0], "r+", ms=14, mew=2.5, label="-1")
    ax.plot([], [], "D", color="0.5", mec="k", mew=0.6, label="-1/\u03ba at the gain margins")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlim(-2 * R, 2 * R)
    ax.set_ylim(-2 * R, 2 * R)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    where = "u2 (tilt/velocity loop)" if which == "tilt" else "u1 (yaw loop)"
    title = "\n".join(line.format(e) for line, e in zip(lines, enc, strict=True))
    ax.set_title(f"Nyquist plot, loop broken at {where}\n" + title, fontsize=9)
    legend_top = (below - 0.55) / height
    if zoomed:
        assert samp is not None
        zoom = fig.add_axes(((_NY_LEFT + 0.05) / width, 0.35 / height, _NY_ZOOM / width, _NY_ZOOM / height))
        _nyquist_zoom(zoom, samp, _SAMP)
        fig.legend(
            *ax.get_legend_handles_labels(), loc="upper left", fontsize=MIN_TEXT_PT, frameon=False,
            bbox_to_anchor=((_NY_LEFT + _NY_ZOOM + 0.35) / width, legend_top),
        )  # fmt: skip
    else:
        fig.legend(
            *ax.get_legend_handles_labels(), loc="upper left", fontsize=MIN_TEXT_PT, frameon=False, ncols=2,
            bbox_to_anchor=(0.05 / width, legend_top),
        )  # fmt: skip
    return fig


def make_figure(a: Analysis, name: str) -> Figure:
    """One analysis figure by file name (one of :data:`FIGURE_NAMES`).

    Only the root-locus figures read the loci branches (python-control).
    """
    makers = {
        "root_locus_tilt.png": lambda: _root_locus_tilt(a),
        "root_locus_yaw.png": lambda: _root_locus_yaw(a),
        "bode_tilt.png": lambda: _bode(a, "tilt"),
        "bode_yaw.png": lambda: _bode(a, "yaw"),
        "nyquist_tilt.png": lambda: _nyquist(a, "tilt"),
        "nyquist_yaw.png": lambda: _nyquist(a, "yaw"),
    }
    if name not in makers:
        raise ValueError(f"no analysis figure {name!r}; expected one of {', '.join(FIGURE_NAMES)}")
    return makers[name]()


def make_figures(a: Analysis) -> dict[str, Figure]:
    """All analysis figures, keyed by file name (see :data:`FIGURE_NAMES`)."""
    return {name: make_figure(a, name) for name in FIGURE_NAMES}
