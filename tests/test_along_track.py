"""The along-track gain a0 of the outer law (v_d = v_r + a1 e1 + a0 d_v, as in Kanayama's law).

Checked against: the paper's law bit for bit at a0 = 0; a sympy derivation of the
along-track subsystem straight from eq. (31) and eq. (32) (characteristic polynomial
s p(s) + a0 q(s) with q(0) = p(0), so the zero eigenvalue moves to -a0 + O(a0^2)); the
numerical linearisation of the whole nonlinear cascade (central differences of the
model of eq. 12 under the full control law); and simulations of the figure-8 reference.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import sympy as sp
from typer.testing import CliRunner

from balbot_cli import analysis as an
from balbot_cli.cli.app import app
from balbot_cli.config import default_config_text, load_config, loads_config
from balbot_cli.controller import control_torques, outer_law, outer_loop
from balbot_cli.model import dynamics
from balbot_cli.pipeline import law_from_config, run_pipeline
from balbot_cli.pipeline.summary import summarize
from balbot_cli.reference import circle_reference, figure8_reference, line_reference
from balbot_cli.simulation import SIGNAL_NAMES, closed_loop_rhs, simulate

CFG = load_config(None)
LAW = law_from_config(CFG)
runner = CliRunner()


def with_a0(law, a0: float):
    return dataclasses.replace(law, outer=dataclasses.replace(law.outer, a0=a0))


def config_text_with_a0(a0: float) -> str:
    text = default_config_text()
    assert "\nd0 = 1.0" in text
    return text.replace("\nd0 = 1.0", f"\na0 = {a0!r}\nd0 = 1.0", 1)


# --------------------------------------------------------------------------- the law


def test_a0_zero_is_the_papers_law_bit_for_bit():
    rng = np.random.default_rng(3)
    ref_fn = circle_reference((0.2, 0.9), 1.3, 0.7)
    for _ in range(200):
        x, y, th, v, thd = rng.normal(size=5)
        ref = ref_fn(rng.uniform(0, 9))
        out = outer_loop(x, y, th, v, thd, ref, LAW.outer)
        # eq. (25) written out again, in the same operation order
        assert out.v_d == ref.speed + LAW.outer.a1 * out.e1


def test_a0_adds_linear_feedback_on_d_v_only():
    rng = np.random.default_rng(4)
    ref_fn = figure8_reference((0.0, 0.0), 2.0, 20.0)
    a0 = 0.7
    o1 = dataclasses.replace(LAW.outer, a0=a0)
    for _ in range(100):
        x, y, th, v, thd = rng.normal(size=5)
        ref = ref_fn(rng.uniform(0, 20))
        p, q = outer_loop(x, y, th, v, thd, ref, LAW.outer), outer_loop(x, y, th, v, thd, ref, o1)
        # d_v of eq. (22) computed here from the pose
        d_v = (ref.pos[0] - x) * math.cos(th) + (ref.pos[1] - y) * math.sin(th)
        assert q.v_d == pytest.approx(p.v_d + a0 * d_v, rel=1e-12, abs=1e-12)
        # theta'_d and its feed-forward derivative do not depend on v_d
        assert (q.theta_dot_d, q.theta_ddot_d, q.e1, q.e2, q.e3) == (
            p.theta_dot_d,
            p.theta_ddot_d,
            p.e1,
            p.e2,
            p.e3,
        )


def test_fast_rhs_equals_the_readable_law_with_a0():
    rng = np.random.default_rng(5)
    law = with_a0(LAW, 1.3)
    ref = circle_reference((0.3, 1.0), 1.5, 0.9)
    for sgn in (None, 1.0, -1.0):
        rhs = closed_loop_rhs(law, ref, sgn)
        for _ in range(20):
            s = rng.normal(size=8)
            t = rng.uniform(0, 10)
            slow = dynamics(s, control_torques(s, ref(t), law, sgn).tau, law.robot)
            np.testing.assert_allclose(rhs(t, s), slow, rtol=1e-13, atol=1e-13)


def test_law_is_named():
    assert "paper" in LAW.outer.law and "a0" not in LAW.outer.law
    assert "a0 = 0.5 1/s" in outer_law(0.5)


# --------------------------------------------------------------------------- where the zero eigenvalue goes


def _sympy_along_track():
    """Characteristic polynomial of (e_a, alpha, alpha', v - v_r), from eqs. (31)-(32) in sympy."""
    m0, mw, Jy, l, r, g, k10, k11, k20, a0, s = sp.symbols("m0 mw Jy l r g k10 k11 k20 a0 s")
    ea, al, ald, ev = sp.symbols("e_a alpha alphadot e_v")
    u2 = -k10 * al - k11 * ald + k20 * (-a0 * ea - ev)  # eq. (32), v_d - v = -a0 e_a - (v - v_r)
    M0 = sp.Matrix([[Jy + m0 * l**2, m0 * l], [m0 * l, m0 + 3 * mw]])
    acc = M0.LUsolve(sp.Matrix([m0 * l * g * al, 0]) + sp.Matrix([-1, 1 / r]) * u2)  # eq. (31)
    rates = sp.Matrix([ev, ald, acc[0], acc[1]])
    z = [ea, al, ald, ev]
    M = rates.jacobian(z)
    char4 = sp.expand((s * sp.eye(4) - M).det(method="berkowitz"))
    char3 = sp.expand((s * sp.eye(3) - M[1:, 1:].subs(a0, 0)).det(method="berkowitz"))  # the inner loop, eq. (33)
    syms = dict(m0=m0, mw=mw, Jy=Jy, l=l, r=r, g=g, k10=k10, k11=k11, k20=k20, a0=a0, s=s)
    return char4, char3, syms


@pytest.fixture(scope="module")
def sym():
    return _sympy_along_track()


@pytest.mark.slow
def test_sympy_char_poly_is_s_p_plus_a0_q_with_unit_dc_gain(sym):
    char4, char3, x = sym
    s, a0 = x["s"], x["a0"]
    # a0 = 0: the inner loop's polynomial times s (the zero eigenvalue of the paper's law)
    assert sp.simplify(char4.subs(a0, 0) - s * char3) == 0
    # linear in a0: s p(s) + a0 q(s)
    q = sp.simplify(sp.diff(char4, a0))
    assert sp.simplify(sp.diff(char4, a0, 2)) == 0
    # q(0) = p(0): the closed inner loop from v_d to v has T(0) = 1, so d(lambda)/d(a0) = -1 at 0
    assert sp.simplify(q.subs(s, 0) - char3.subs(s, 0)) == 0


def _sym_roots(sym, robot, gains, a0):
    char4, _, x = sym
    vals = {
        x["m0"]: robot.m0,
        x["mw"]: robot.mw,
        x["Jy"]: robot.Jy,
        x["l"]: robot.l,
        x["r"]: robot.r,
        x["g"]: robot.g,
        x["k10"]: gains.k10,
        x["k11"]: gains.k11,
        x["k20"]: gains.k20,
        x["a0"]: a0,
    }
    num, _ = sp.fraction(sp.together(char4.subs(vals)))
    coeffs = [float(c) for c in sp.Poly(sp.expand(num), x["s"]).all_coeffs()]
    return np.roots(coeffs)


@pytest.mark.slow
@pytest.mark.parametrize("a0", [0.05, 0.5, 1.0, 3.0])
def test_prediction_matches_sympy_and_the_numerical_cascade(sym, a0):
    law = with_a0(LAW, a0)
    along, ev4 = an.along_track_eigenvalues(law.robot, law.gains, a0)
    np.testing.assert_allclose(
        np.sort_complex(ev4), np.sort_complex(_sym_roots(sym, law.robot, law.gains, a0)), rtol=1e-8
    )
    c = an.cascade_analysis(law, 1.0, 0.4)
    assert c.marginal.size == 0 and "0 marginal" in c.reason
    assert c.along_track_gain == a0
    # the measured along-track mode is the predicted one ...
    assert abs(c.along_track_mode - along) < 1e-5 * max(1.0, abs(along))
    assert c.along_track_predicted == along
    # ... and the whole spectrum is: the four of the along-track subsystem, the two
    # cross-track/heading roots and the yaw pole (which do not depend on a0)
    o = law.outer
    lateral = np.roots([1.0, o.a3, o.a2 * 2 / (math.pi * o.d0) * 1.0])
    expect = np.concatenate([ev4, lateral, [-law.yaw.k]])
    np.testing.assert_allclose(np.sort_complex(c.eigenvalues), np.sort_complex(expect), atol=2e-5)
    # the loops at u1/u2 now carry the along-track error as a state
    assert all(la.loop.A.shape == (7, 7) for la in c.loops)


def test_small_a0_moves_the_zero_eigenvalue_to_minus_a0():
    for a0 in (1e-3, 1e-2):
        z, _ = an.along_track_eigenvalues(LAW.robot, LAW.gains, a0)
        assert abs(z.imag) == 0.0
        # -a0 + O(a0^2): the correction over a0^2 stays bounded
        assert abs(z.real + a0) < 1.0 * a0**2
    assert an.along_track_eigenvalues(LAW.robot, LAW.gains, 0.0)[0] == 0.0


@pytest.mark.slow
def test_analyze_shows_the_shift_and_the_law(tmp_path):
    f = tmp_path / "a0.toml"
    f.write_text(config_text_with_a0(0.5), encoding="utf-8")
    res = runner.invoke(app, ["analyze", "--config", str(f)])
    assert res.exit_code == 0, res.output
    assert "outer law: eqs. (23)-(25) with the along-track term v_d += a0 d_v, a0 = 0.5 1/s" in res.output
    line = next(ln for ln in res.output.splitlines() if "along-track mode" in ln)
    assert "marginal to first order" not in res.output
    z, _ = an.along_track_eigenvalues(LAW.robot, LAW.gains, 0.5)
    assert f"{z.real:.4g}" in line and line.count(f"{z.real:.4g}") == 2  # measured and predicted
    res0 = runner.invoke(app, ["analyze"])
    assert "outer law: the paper's" in res0.output and "marginal to first order" in res0.output
    js = json.loads(runner.invoke(app, ["analyze", "--json", "--config", str(f)]).output)
    at = js["cascade"]["along_track"]
    assert at["a0_per_s"] == 0.5 and at["mode"][0] == pytest.approx(z.real, rel=1e-5)
    assert "along_track" not in an.cascade_dict(an.cascade_analysis(LAW, 1.0))


# --------------------------------------------------------------------------- config and summary


def test_config_a0_default_and_errors():
    assert CFG.controller.outer.a0 == 0.0
    assert loads_config(config_text_with_a0(0.25)).controller.outer.a0 == 0.25
    for bad, what in (("-0.1", "must be in [0, 10000] 1/s"), ('"x"', "expected a number")):
        with pytest.raises(Exception) as exc:
            loads_config(default_config_text().replace("\nd0 = 1.0", f"\na0 = {bad}\nd0 = 1.0", 1))
        assert "controller.outer.a0" in str(exc.value) and what in str(exc.value)


def _no_scenarios(text: str) -> str:
    return text[: text.index("\n# The paper's section 4, case 1")] + text[text.index("\n[requirements]") :]


@pytest.mark.slow
def test_summary_has_a0_only_when_on():
    cfg = loads_config(_no_scenarios(config_text_with_a0(0.5)))
    d = summarize(run_pipeline(cfg, loci=False)).to_json()["design"]
    assert d["outer"]["a0"] == 0.5
    # the along-track rate joins the outer rate of the separation
    assert d["separation"]["outer_rate"] >= 0.5
    d0 = summarize(run_pipeline(loads_config(_no_scenarios(default_config_text())), loci=False)).to_json()["design"]
    assert "a0" not in d0["outer"]


# --------------------------------------------------------------------------- the figure-8 lag


def _figure8_lag(a0: float, duration: float = 20.0):
    """Along-track error d_v (m) on a figure eight (2 m half-width, 20 s period), starting on it."""
    law = with_a0(LAW, a0)
    ref = figure8_reference((0.0, 0.0), 2.0, 20.0)
    r0 = ref(0.0)
    half = law.robot.b * r0.theta / (2 * law.robot.r)
    x0 = np.array([r0.pos[0], r0.pos[1], half, -half, 0.0, 0.0, r0.speed, r0.theta_dot])
    res = simulate(law=law, reference=ref, x0=x0, duration=duration, settings=CFG.simulation)
    assert res.metrics.fell_at is None
    return res.t, res.signals[:, SIGNAL_NAMES.index("d_v")]


@pytest.mark.slow
def test_along_track_gain_reduces_the_figure8_lag():
    t, dv0 = _figure8_lag(0.0)
    _, dv2 = _figure8_lag(2.0)
    last = t >= 10.0  # the last full period
    # the paper's law: the robot falls behind (d_v > 0 is the reference ahead), 0.2 m at 20 s
    assert 0.15 < dv0[-1] < 0.3 and np.mean(dv0[last]) > 0.04
    # with a0 = 2 1/s the lag at 20 s is a tenth, the mean over a period a fifth, the peak under half
    assert abs(dv2[-1]) < 0.1 * dv0[-1]
    assert abs(np.mean(dv2[last])) < 0.2 * np.mean(dv0[last])
    assert np.max(np.abs(dv2[last])) < 0.5 * np.max(np.abs(dv0[last]))


def test_line_reference_along_track_error_decays_at_the_predicted_rate():
    """A robot 0.3 m behind a line reference: d_v decays like exp(Re(lambda) t) of the along-track mode."""
    a0 = 0.3
    law = with_a0(LAW, a0)
    ref = line_reference((0.0, 0.0), 0.0, 1.0)
    x0 = np.array([-0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    res = simulate(law=law, reference=ref, x0=x0, duration=30.0, settings=CFG.simulation)
    dv = res.signals[:, SIGNAL_NAMES.index("d_v")]
    z, _ = an.along_track_eigenvalues(law.robot, law.gains, a0)
    i1, i2 = np.searchsorted(res.t, [15.0, 25.0])
    rate = math.log(dv[i2] / dv[i1]) / (res.t[i2] - res.t[i1])
    # e1 = w1 sgn(d_v) d adds feedback quadratic in d only: at d ~ 1e-3 m it is negligible
    assert rate == pytest.approx(z.real, rel=2e-2)
