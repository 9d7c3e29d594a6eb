"""The analysis figures as the report shows them: readable text, nothing over a curve.

The report shows a figure in one of its two columns (``REPORT_COLUMN_IN`` wide) or, a wide
one, across the page (``REPORT_WIDE_IN``), scaled down when it is wider: every text of the
Bode and Nyquist plots and the root loci must show at 8 pt or more there. The Nyquist
zoom on the origin and the legend lie where no curve runs (below the axes), the margins
of the Bode plot under it, side by side; the torque titles keep three significant
digits (a 0.04 N m robot reads 0.0412 N m, not 0.04); the yaw loop's lower gain margin,
which the loop does not limit, reads as ``balbot analyze`` writes it (``-∞ dB``).

Drawn for the small robot (0.6 kg, sampled at 200 Hz: the sampled loops and their zoom),
the example robot and the firmware example.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.text import Text

from balbot_cli.config import load_config
from balbot_cli.numfmt import NEG_INFINITE
from balbot_cli.pipeline import run_pipeline
from balbot_cli.present.layout import MIN_TEXT_PT, shown_pt
from balbot_cli.present.plots_analysis import make_figure
from balbot_cli.present.plots_sim import torque_figure
from balbot_cli.present.report_figures import ANALYSIS_FIGURES

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {"small": ROOT / "examples" / "small.toml", "robot": None, "firmware": ROOT / "examples" / "firmware.toml"}

pytestmark = pytest.mark.slow  # a pipeline per config


@pytest.fixture(scope="module", params=list(CONFIGS))
def result(request):
    return request.param, run_pipeline(load_config(CONFIGS[request.param]))


def _texts(fig):
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def test_every_text_of_the_analysis_figures_shows_at_8_pt_in_the_report(result):
    name, res = result
    for stem, _, wide in ANALYSIS_FIGURES:
        fig = make_figure(res.analysis, f"{stem}.png")
        width = fig.get_size_inches()[0]
        for t in _texts(fig):
            pt = shown_pt(t.get_fontsize(), width, wide=wide)
            assert pt >= MIN_TEXT_PT - 1e-9, f"{name} {stem}: {t.get_text()!r} shows at {pt:.1f} pt"


def _curve_points(ax):
    """Display coordinates of every point drawn in ``ax`` (lines, markers), segments densified."""
    pts = []
    for line in ax.get_lines():
        xy = np.asarray(line.get_xydata(), dtype=float)
        if xy.size == 0:
            continue
        d = line.get_transform().transform(xy)
        d = d[np.all(np.isfinite(d), axis=1)]
        if len(d) > 1:  # a point every pixel along each segment: a segment across a box is seen
            steps = np.maximum(1, np.ceil(np.hypot(*np.diff(d, axis=0).T)).astype(int))
            d = np.vstack(
                [np.linspace(a, b, n, endpoint=False) for a, b, n in zip(d[:-1], d[1:], steps, strict=True)] + [d[-1:]]
            )
        pts.append(d)
    return np.vstack(pts) if pts else np.zeros((0, 2))


def _inside(pts, bb, pad=1.0):
    return (pts[:, 0] > bb.x0 - pad) & (pts[:, 0] < bb.x1 + pad) & (pts[:, 1] > bb.y0 - pad) & (pts[:, 1] < bb.y1 + pad)


def _overlap(a, b, tol=0.5):
    return a.x0 < b.x1 - tol and b.x0 < a.x1 - tol and a.y0 < b.y1 - tol and b.y0 < a.y1 - tol


def test_the_nyquist_zoom_and_legend_cover_no_curve(result):
    name, res = result
    zoomed = 0
    for which in ("tilt", "yaw"):
        fig = make_figure(res.analysis, f"nyquist_{which}.png")
        fig.draw_without_rendering()
        r = fig._get_renderer()
        main = fig.axes[0]
        zooms = [ax for ax in fig.axes if ax is not main]  # beside the plot, or an inset of it
        zooms += [ax for ax in main.child_axes if ax not in zooms]
        pts = _curve_points(main)
        assert len(pts) > 1000
        page = fig.bbox
        boxes = [z.get_tightbbox(r) for z in zooms] + [lg.get_window_extent(r) for lg in fig.legends]
        for bb in boxes[: len(zooms)]:
            assert not _inside(pts, bb).any(), f"{name} {which}: the zoom covers points of the curves"
        assert main.get_legend() is None and len(fig.legends) == 1
        for bb in boxes:
            hit = _inside(pts, bb)
            assert not hit.any(), f"{name} {which}: {bb} covers {hit.sum()} points of the curves"
            assert page.x0 - 0.5 <= bb.x0 and bb.x1 <= page.x1 + 0.5 and page.y0 - 0.5 <= bb.y0, (name, which, bb)
            assert not _overlap(bb, main.get_tightbbox(r)), f"{name} {which}: {bb} over the plot"
        if zooms:
            (zoom,) = zooms
            assert not _overlap(zoom.get_tightbbox(r), fig.legends[0].get_window_extent(r)), (name, which)
            zoomed += 1
    sampled = res.analysis.tilt_sampled is not None
    assert zoomed == (2 if sampled else 0)  # a sampled loop has its zoom on -1/GM


def test_the_bode_margins_lie_apart_under_the_plots(result):
    name, res = result
    for which in ("tilt", "yaw"):
        fig = make_figure(res.analysis, f"bode_{which}.png")
        fig.draw_without_rendering()
        r = fig._get_renderer()
        boxes = [t.get_bbox_patch().get_window_extent(r) for t in fig.texts]
        assert len(boxes) == (2 if res.analysis.tilt_sampled is not None else 1)
        axes = [ax.get_tightbbox(r) for ax in fig.axes]
        for i, bb in enumerate(boxes):
            assert fig.bbox.x0 <= bb.x0 and bb.x1 <= fig.bbox.x1 and fig.bbox.y0 <= bb.y0, (name, which, bb)
            assert not any(_overlap(bb, a) for a in axes), f"{name} {which}: margins over a plot"
            assert not any(_overlap(bb, other) for other in boxes[i + 1 :]), f"{name} {which}: margins overlap"
        if which == "yaw":  # the yaw loop L = k/s has no lower gain margin: -inf dB, as analyze says
            assert res.analysis.yaw.margins.gain_margin_lower_db is None
            assert f"lower {NEG_INFINITE} dB" in fig.texts[0].get_text()


def test_a_torque_title_keeps_three_significant_digits(result):
    name, res = result
    for run in res.runs:
        title = torque_figure(run).axes[0].get_title()
        shown = [float(x) for x in re.findall(r"(?:requested|applied) ([-0-9.e+]+) N m", title)]
        m = run.metrics
        assert len(shown) == 2, title
        for got, value in zip(shown, (m.peak_torque_requested, m.peak_torque), strict=True):
            assert abs(got - value) <= 5e-3 * abs(value), f"{name}: {title!r} for {value}"


def test_a_margin_label_near_the_nyquist_frequency_stays_inside_the_bode_figure():
    """A 500 Hz loop has its phase crossover close to the Nyquist frequency, at the right
    edge of the plot: its gain margin's label goes left of the arrow, not past the
    figure's edge."""
    import tomlkit

    doc = tomlkit.parse((ROOT / "examples" / "firmware.toml").read_text(encoding="utf-8"))
    doc["firmware"]["sample_time"], doc["firmware"]["delay"] = 0.002, 0.001
    del doc["firmware"]["velocity_cutoff_hz"]  # the tilt loop's upper GM then lies at 1 kHz of 1.57
    for name in list(doc["scenarios"]):
        del doc["scenarios"][name]
    from balbot_cli.config import loads_config

    res = run_pipeline(loads_config(tomlkit.dumps(doc), "fast.toml", ROOT / "examples"), cascade=False, loci=False)
    for which in ("tilt", "yaw"):
        fig = make_figure(res.analysis, f"bode_{which}.png")
        fig.draw_without_rendering()
        labels = [t for ax in fig.axes for t in ax.texts if t.get_text().startswith(("GM", "PM"))]
        assert labels
        for t in labels:
            bb = t.get_window_extent()
            assert fig.bbox.x0 <= bb.x0 and bb.x1 <= fig.bbox.x1, (which, t.get_text(), bb, fig.bbox)
