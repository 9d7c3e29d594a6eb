"""The report's figures fit their fixed margins: no text clipped, no label over another.

The figures of ``present/plots_analysis.py`` and ``present/plots_sim.py`` place their
axes at fixed margins instead of a layout engine (``present/layout.py``). Here every
figure of three configs (the default, the firmware example with its sampled loops, and
an unstable design whose robot falls) is drawn and its text measured: every title,
axis label and tick label lies inside the figure; an axis label keeps clear of its own
tick labels; a title stays above its axes; and no text of one axes overlaps the box or
the text of another.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib
import pytest

from balbot_cli.config import load_config
from balbot_cli.pipeline import run_pipeline
from balbot_cli.present.layout import superscript_log
from balbot_cli.present.plots_analysis import FIGURE_NAMES, make_figure
from balbot_cli.present.plots_sim import SIM_FIGURES, firmware_comparison_figure

ROOT = Path(__file__).resolve().parents[1]
UNSTABLE_GAINS = "k10 = 17.0\nk11 = -2.9\nk20 = -2.85\n"
"""Inner gains of the example that destabilise the tilt loop: the robot falls in every scenario."""


def _figures(cfg_path: Path | None) -> list[tuple[str, object]]:
    result = run_pipeline(load_config(cfg_path), ideal=True)
    figs = [(name, make_figure(result.analysis, name)) for name in FIGURE_NAMES]
    for run in result.runs:
        figs += [(f"{run.scenario}/{stem}", make(run)) for stem, make in SIM_FIGURES]
    for fw, ideal in zip(result.runs, result.ideal_runs, strict=False):
        figs.append((f"{fw.scenario}/firmware", firmware_comparison_figure(fw, ideal)))
    return figs


def _texts(ax):
    """(kind, Text) of an axes' visible, non-empty decorations."""
    out = [("title", t) for t in (ax.title, ax._left_title, ax._right_title)]
    out += [("xlabel", ax.xaxis.label), ("ylabel", ax.yaxis.label)]
    for kind, axis in (("xtick", ax.xaxis), ("ytick", ax.yaxis)):
        for tick in axis._update_ticks():  # the ticks drawn: those within the view
            out += [(kind, tick.label1), (kind, tick.label2)]
    return [(k, t) for k, t in out if t.get_visible() and t.get_text()]


def _overlap(a, b, tol: float = 0.5) -> bool:
    return a.x0 < b.x1 - tol and b.x0 < a.x1 - tol and a.y0 < b.y1 - tol and b.y0 < a.y1 - tol


@pytest.mark.slow
@pytest.mark.parametrize("which", ["default", "firmware", "unstable"])
def test_every_text_inside_its_figure_and_clear_of_the_others(which, tmp_path):
    path = {"default": None, "firmware": ROOT / "examples" / "firmware.toml", "unstable": tmp_path / "u.toml"}[which]
    if which == "unstable":
        import tomlkit

        doc = tomlkit.parse((ROOT / "examples" / "robot.toml").read_text())
        doc["controller"]["inner"] = tomlkit.parse(UNSTABLE_GAINS)
        path.write_text(tomlkit.dumps(doc))
    with matplotlib.rc_context({"svg.fonttype": "path"}):
        for name, fig in _figures(path):
            assert fig.get_layout_engine() is None, name  # fixed margins, no layout pass
            fig.draw_without_rendering()
            r = fig._get_renderer()
            page = fig.bbox
            axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_axes_locator() is None]
            main = [ax for ax in axes if not any(ax in other.child_axes for other in axes)]
            boxes = {}
            for ax in main:
                texts = [(k, t, t.get_window_extent(r)) for k, t in _texts(ax)]
                frame = ax.get_window_extent(r)
                for kind, t, bb in texts:
                    inside = page.x0 - 0.5 <= bb.x0 and bb.x1 <= page.x1 + 0.5
                    inside &= page.y0 - 0.5 <= bb.y0 and bb.y1 <= page.y1 + 0.5
                    assert inside, f"{which} {name}: {kind} {t.get_text()!r} outside the figure ({bb}, {page})"
                    if kind == "title":
                        assert bb.y0 >= frame.y1 - 0.5, f"{which} {name}: title {t.get_text()!r} inside its axes"
                for (k1, t1, b1), (k2, t2, b2) in itertools.combinations(texts, 2):
                    if {k1, k2} in ({"xtick"}, {"ytick"}, {"xtick", "ytick"}):
                        continue  # neighbouring tick labels, or the two axes' labels at a corner: matplotlib's
                    assert not _overlap(b1, b2), f"{which} {name}: {k1} {t1.get_text()!r} over {k2} {t2.get_text()!r}"
                boxes[ax] = (frame, texts)
            for a, b in itertools.permutations(main, 2):
                frame_b, texts_b = boxes[b]
                for kind, t, bb in boxes[a][1]:
                    assert not _overlap(bb, frame_b), f"{which} {name}: {kind} {t.get_text()!r} over another axes"
                    for _, t2, b2 in texts_b:
                        assert not _overlap(bb, b2), f"{which} {name}: {kind} {t.get_text()!r} over {t2.get_text()!r}"
            if fig._suptitle is not None:
                st = fig._suptitle.get_window_extent(r)
                assert all(not _overlap(st, boxes[ax][0]) for ax in main), f"{which} {name}: suptitle over an axes"
                assert all(not _overlap(st, bb) for ax in main for _, _, bb in boxes[ax][1]), name


def test_log_tick_labels_are_plain_text():
    """The labels of matplotlib's log formatter, without mathtext."""
    assert superscript_log(1e-3) == "10\u207b\u00b3"
    assert superscript_log(1.0) == "10\u2070"
    assert superscript_log(1000.0) == "10\u00b3"
    assert superscript_log(0.02) == "2\u00d710\u207b\u00b2"
    assert superscript_log(600.0) == "6\u00d710\u00b2"
    assert superscript_log(0.0) == superscript_log(float("nan")) == ""
