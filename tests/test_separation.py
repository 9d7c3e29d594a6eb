"""The one time-scale separation: its definition, derived independently,
and the same number in ``design``, ``analyze``, the summary and the report.

The definition (``balbot_cli/design/separation.py``): the slowest inner pole (eq. 33 and
the yaw pole -k) over the fastest decay rate of the outer loop's errors with an ideal
inner loop (v = v_d, theta' = theta'_d), at small and at large errors. Here that outer
rate is derived from the outer law's own code (``outer_core``) driving a unicycle, by
central differences at zero error on a line (small errors) and by the law's response far
from the reference (large errors), and the inner poles from python-control's ``place``
on eq. (31) as printed: nothing of balbot's separation module is used.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
from independent import eq31_state_space, outer_rate_closed_form
from test_cascade_exact import random_law
from typer.testing import CliRunner

from balbot_cli import analysis as an
from balbot_cli.cli.app import app
from balbot_cli.config import default_config_text, loads_config
from balbot_cli.controller import OuterLoop, outer_core
from balbot_cli.design import outer_rate, time_scale_separation
from balbot_cli.pipeline import analyze_config, design_of
from balbot_cli.reference import line_reference

runner = CliRunner()


def _ideal_rate(o: OuterLoop, V: float, e: np.ndarray) -> np.ndarray:
    """Error rate (e_a, e_c, e_th)' of a unicycle driven by v = v_d, theta' = theta'_d, on a line along +x."""
    ref = line_reference((0.0, 0.0), 0.0, V).raw(0.0)
    x, y, th = e[0], e[1], e[2]
    out = outer_core(x, y, th, V, 0.0, ref, o.a1, o.a2, o.a3, o.d0, o.a0, None)
    v_d, thd_d = out[6], out[7]
    return np.array([v_d * math.cos(th) - V, v_d * math.sin(th), thd_d])


def small_error_rates(o: OuterLoop, V: float, step: float = 1e-7) -> np.ndarray:
    """Eigenvalues of the ideal-inner outer loop linearised about the line (central differences)."""
    J = np.zeros((3, 3))
    for i in range(3):
        e = np.zeros(3)
        e[i] = step
        J[:, i] = (_ideal_rate(o, V, e) - _ideal_rate(o, V, -e)) / (2 * step)
    return np.linalg.eigvals(J)


def large_error_rates(o: OuterLoop, V: float, far: float = 1e7) -> tuple[float, float]:
    """(along-track rate, heading rate) far from the reference point (distance ``far`` d0)."""
    D = far * o.d0
    # along-track: the robot D behind the reference point (e_a = -D); e_a' = -rate e_a
    along = _ideal_rate(o, V, np.array([-D, 0.0, 0.0]))[0] / D
    # heading: D behind, heading off by a small angle from the bearing; delta' = -rate delta
    h = 1e-6
    turn = (_ideal_rate(o, V, np.array([-D, 0.0, -h]))[2] - _ideal_rate(o, V, np.array([-D, 0.0, h]))[2]) / (2 * h)
    return along, turn


@pytest.mark.parametrize("seed", range(6))
def test_outer_rate_is_the_fastest_ideal_inner_rate_at_small_and_large_errors(seed):
    rng = np.random.default_rng(seed)
    o = OuterLoop(
        a1=rng.uniform(0.1, 3.0),
        a2=rng.uniform(0.1, 5.0),
        a3=rng.uniform(0.2, 8.0),
        d0=rng.uniform(0.2, 3.0),
        a0=rng.uniform(0.0, 2.0) if seed % 2 else 0.0,
    )
    V = rng.uniform(0.1, 3.0)
    small = small_error_rates(o, V)
    along, turn = large_error_rates(o, V)
    assert along == pytest.approx(o.a1 + o.a0, rel=1e-6)
    assert turn == pytest.approx(o.a2, rel=1e-6)
    # the along-track mode at small errors: -a0 (0 under the paper's law)
    assert np.min(np.abs(small + o.a0)) < 1e-6
    expected = max(along, turn, float(np.max(-small.real)))
    assert outer_rate(o.a1, o.a2, o.a3, o.d0, V, o.a0) == pytest.approx(expected, rel=1e-6)
    assert outer_rate_closed_form(o.a1, o.a2, o.a3, o.d0, V, o.a0) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_separation_of_a_design_from_python_control_poles(random_robot, seed):
    rng = np.random.default_rng(20 + seed)
    law = random_law(rng, random_robot(rng))
    A, B = eq31_state_space(law.robot)
    K = np.array([[law.gains.k10, law.gains.k11, law.gains.k20]])
    inner = min(float(np.min(-np.linalg.eigvals(A - B @ K).real)), law.yaw.k)
    pc = control.place(A, B, np.linalg.eigvals(A - B @ K))  # python-control's gains: the same design
    np.testing.assert_allclose(pc, K, rtol=1e-6)
    V = rng.uniform(0.2, 2.0)
    o = law.outer
    rate = max(max(large_error_rates(o, V)), float(np.max(-small_error_rates(o, V).real)))
    s = time_scale_separation(law.robot, law.gains, law.yaw.k, o, V)
    assert s.inner_rate == pytest.approx(inner, rel=1e-9)
    assert s.outer_rate == pytest.approx(rate, rel=1e-6)
    assert s.ratio == pytest.approx(inner / rate, rel=1e-6)
    # the cascade carries the same number (not a ratio of its coupled eigenvalues)
    c = an.cascade_analysis(law, V)
    assert c.separation == s.ratio and c.time_scale == s


def _config_text(a0: float) -> str:
    text = default_config_text()
    assert "\nd0 = 1.0" in text
    return text.replace("\nd0 = 1.0", f"\na0 = {a0!r}\nd0 = 1.0", 1)


@pytest.mark.slow
@pytest.mark.parametrize("a0", [0.0, 0.5, 2.5])
def test_one_number_in_design_analyze_and_the_summary(tmp_path, a0):
    """With a0 = 0.5 design said 6.67x (a0 left out) and analyze/the report 4.74x (coupled eigenvalues)."""
    path = tmp_path / "balbot.toml"
    path.write_text(_config_text(a0))
    cfg = loads_config(_config_text(a0), str(path))
    d = runner.invoke(app, ["design", "--config", str(path), "--json"])
    a = runner.invoke(app, ["analyze", "--config", str(path), "--json"])
    assert d.exit_code == 0 and a.exit_code == 0, (d.output, a.output)
    ratio = json.loads(d.stdout)["separation"]["ratio"]
    assert json.loads(a.stdout)["cascade"]["time_scale_separation"] == ratio
    # the summary's two places (design section, cascade section of the report) hold it too
    assert design_of(cfg).separation.ratio == ratio
    assert analyze_config(cfg, loci=False).cascade.separation == ratio
    # and it is the independent one: slowest inner pole -4 over the derived outer rate at 1 m/s
    o = cfg.controller.outer
    rate = max(max(large_error_rates(o, 1.0)), float(np.max(-small_error_rates(o, 1.0).real)))
    assert ratio == pytest.approx(4.0 / rate, rel=1e-6)
    text = runner.invoke(app, ["analyze", "--config", str(path)]).stdout
    assert f"= {json.loads(d.stdout)['separation']['ratio']:.3g}x" in text
