"""One rule for showing a margin (the yaw loop's lower gain margin once read "-inf" in
``balbot analyze`` and "∞" in the report): ``numfmt.fmt_margin``, used by both."""

from __future__ import annotations

import pytest

from balbot_cli.config import load_config
from balbot_cli.figures import LOOP_FIGURES
from balbot_cli.numfmt import INFINITE, NEG_INFINITE, fmt_margin, fmt_num
from balbot_cli.pipeline import analyze_config
from balbot_cli.present.analysis_text import _cell
from balbot_cli.present.report_loops import _margin_text


def test_the_rule():
    assert fmt_margin(None) == INFINITE == "\u221e"
    assert fmt_margin(None, "dB", toward_zero=True) == NEG_INFINITE + " dB" == "-\u221e dB"
    assert fmt_margin(-7.0527, "dB", toward_zero=True) == "-7.053 dB" == fmt_num(-7.0527) + " dB"
    assert fmt_margin(59.03, "deg") == "59.03 deg"


@pytest.mark.slow
@pytest.mark.parametrize("sample_time", [None, 0.01])
def test_analyze_and_the_report_show_every_margin_alike(sample_time):
    a = analyze_config(load_config(None), sample_time=sample_time, loci=False)
    loops = [a.tilt, a.yaw, *a.cascade.loops, *([a.tilt_sampled, a.yaw_sampled] if sample_time else [])]
    seen = set()
    for la in loops:
        m = la.margins
        for f in LOOP_FIGURES:
            if f.worse == "none":  # crossover frequencies: not margins
                continue
            report = _margin_text(m, f)
            text = _cell(m, f)
            assert text == (f"{report} {f.shown_unit}" if f.shown_unit else report), (la.loop.name, f.key)
            seen.add(report)
    # the yaw loop's lower gain margin (the gain may fall to zero) and its upper one
    yaw_lower = next(f for f in LOOP_FIGURES if f.key == "gain_margin_lower_db")
    assert _margin_text(a.yaw.margins, yaw_lower) == "-\u221e" and _cell(a.yaw.margins, yaw_lower) == "-\u221e dB"
    assert INFINITE in seen and NEG_INFINITE in seen
