"""The cascade control law: exact yaw linearisation, outer-loop formulas, feed-forward."""

from __future__ import annotations

import math

import numpy as np
import pytest

from balbot_cli.config import OuterLoop, YawLoop, load_config
from balbot_cli.controller import ControlLaw, control_torques, outer_loop, wrap_angle
from balbot_cli.design import InnerGains
from balbot_cli.model import J5, RobotParams, dynamics, heading
from balbot_cli.pipeline import law_from_config
from balbot_cli.reference import (
    RefSample,
    circle_reference,
    figure8_reference,
    line_reference,
    waypoints_reference,
)

CFG = load_config(None)
LAW = law_from_config(CFG)


def random_state(rng, p: RobotParams) -> np.ndarray:
    s = rng.normal(size=8)
    s[4] = rng.uniform(-1.2, 1.2)
    return s


def random_ref(rng) -> RefSample:
    return circle_reference(tuple(rng.normal(size=2)), rng.uniform(0.3, 3), rng.uniform(-2, 2))(rng.uniform(0, 10))


def test_yaw_law_linearises_exactly():
    """theta'' = w in the nonlinear model (eqs. 27-28 with the corrected factor 2r/b)."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        s = random_state(rng, LAW.robot)
        out = control_torques(s, random_ref(rng), LAW)
        ds = dynamics(s, out.tau, LAW.robot)
        assert ds[7] == pytest.approx(out.w, rel=1e-9, abs=1e-9)


def test_printed_factor_r_over_2b_would_not_linearise():
    """With the printed factor r/(2b) of eq. (27), theta'' != w: the erratum is real."""
    rng = np.random.default_rng(6)
    p = LAW.robot
    s = random_state(rng, p)
    out = control_torques(s, random_ref(rng), LAW)
    u1_printed = out.u1 * (p.r / (2 * p.b)) / (2 * p.r / p.b)
    tau = (0.5 * (out.u2 + u1_printed), 0.5 * (out.u2 - u1_printed))
    assert abs(dynamics(s, tau, p)[7] - out.w) > 1e-3 * abs(out.w)


def test_torque_split_and_tilt_law():
    rng = np.random.default_rng(7)
    g = LAW.gains
    for _ in range(20):
        s = random_state(rng, LAW.robot)
        out = control_torques(s, random_ref(rng), LAW)
        assert out.tau[0] + out.tau[1] == pytest.approx(out.u2)
        assert out.tau[0] - out.tau[1] == pytest.approx(out.u1)
        expected = -g.k11 * s[5] - g.k10 * s[4] + g.k20 * (out.outer.v_d - s[6])
        assert out.u2 == pytest.approx(expected)


def test_saturation():
    p = RobotParams(**{**LAW.robot.__dict__, "tau_max": 0.1})
    law = ControlLaw(robot=p, gains=LAW.gains, yaw=LAW.yaw, outer=LAW.outer)
    s = np.array([0, 0, 0, 0, 0.3, 0, 0, 0.0])
    out = control_torques(s, line_reference((1.0, 0.0), 0.0, 1.0)(0.0), law)
    assert out.saturated and np.all(np.abs(out.tau) <= 0.1 + 1e-15)
    assert np.max(np.abs(out.tau_raw)) > 0.1


def test_outer_loop_against_the_papers_angles():
    """e2 = w1 sin(delta), e3 = w2 (delta - delta_r) with delta, delta_r from eq. (18)."""
    rng = np.random.default_rng(8)
    o = OuterLoop(a1=0.7, a2=1.3, a3=2.1, d0=0.8)
    for _ in range(200):
        ref = random_ref(rng)
        x, y, theta = rng.normal(size=3) * 2
        out = outer_loop(x, y, theta, 0.0, 0.0, ref, o)
        dvec = ref.pos - np.array([x, y])
        d = np.linalg.norm(dvec)
        ev = np.array([math.cos(theta), math.sin(theta)])
        en = np.array([-ev[1], ev[0]])  # e_z x e_v
        delta = math.atan2(dvec @ en, dvec @ ev)
        nr = np.array([-ref.vel[1], ref.vel[0]])
        delta_r = math.atan2(dvec @ nr, dvec @ ref.vel)
        w1 = 2 / math.pi * math.atan(d / o.d0)
        assert out.d == pytest.approx(d)
        assert out.d_v == pytest.approx(dvec @ ev) and out.d_n == pytest.approx(dvec @ en)
        assert out.e1 == pytest.approx(w1 * (1 if dvec @ ev >= 0 else -1) * d)
        assert out.e2 == pytest.approx(w1 * math.sin(delta))
        assert out.e3 == pytest.approx((1 - w1) * wrap_angle(delta - delta_r), abs=1e-9)
        assert out.v_d == pytest.approx(ref.speed + o.a1 * out.e1)
        assert out.theta_dot_d == pytest.approx(ref.theta_dot + o.a2 * out.e2 + o.a3 * out.e3)


def test_outer_loop_is_harmless_at_zero_error():
    ref = line_reference((1.0, 2.0), 0.3, 1.0)(0.0)
    out = outer_loop(1.0, 2.0, 0.3 + 2 * math.pi, 1.0, 0.0, ref, LAW.outer)
    assert (out.d, out.e1, out.e2, out.v_d) == (0.0, 0.0, 0.0, 1.0)
    assert out.e3 == pytest.approx(0.0, abs=1e-12)
    assert math.isfinite(out.theta_ddot_d)
    # sgn(0) = +1 and wrapping: a full turn of heading is no error
    assert wrap_angle(math.pi) == -math.pi and wrap_angle(-math.pi) == -math.pi


def _on_arc(t, t0, x0, y0, th0, v, thd, ref_fn, o):
    """Outer loop for a robot on a circular arc with constant v and theta_dot."""
    th = th0 + thd * (t - t0)
    if abs(thd) > 1e-9:
        x = x0 + v / thd * (math.sin(th) - math.sin(th0))
        y = y0 - v / thd * (math.cos(th) - math.cos(th0))
    else:
        x, y = x0 + v * math.cos(th0) * (t - t0), y0 + v * math.sin(th0) * (t - t0)
    return outer_loop(x, y, th, v, thd, ref_fn(t), o, sgn_dv=1.0)


def test_feedforward_is_the_time_derivative_of_theta_dot_d():
    """theta''_d from the analytic feed-forward equals d/dt theta'_d along a motion."""
    rng = np.random.default_rng(9)
    ref_fn = circle_reference((0.0, 1.0), 1.0, 0.8)
    for _ in range(50):
        x0, y0, th0 = rng.normal(size=3)
        v, thd = rng.normal(size=2)
        t0 = rng.uniform(0, 5)
        args = (t0, x0, y0, th0, v, thd, ref_fn, LAW.outer)
        h = 1e-5
        numeric = (_on_arc(t0 + h, *args).theta_dot_d - _on_arc(t0 - h, *args).theta_dot_d) / (2 * h)
        assert _on_arc(t0, *args).theta_ddot_d == pytest.approx(numeric, rel=1e-5, abs=1e-6)


@pytest.mark.parametrize(
    "ref",
    [
        circle_reference((0.5, -1.0), 2.0, -0.7),
        line_reference((1.0, 2.0), 2.0, 1.5),
        figure8_reference((0.0, 0.0), 2.0, 20.0),
        waypoints_reference([(0, 0, 0), (2, 1, 0), (4, 2, 1), (6, 2, 3), (8, 0, 4)]),
    ],
    ids=["circle", "line", "figure8", "waypoints"],
)
def test_reference_derivatives(ref):
    h = 1e-4
    for t in np.linspace(0.35, 7.65, 12):  # avoids the spline knots (jerk jumps there)
        a, b, c = ref(t - h), ref(t), ref(t + h)
        np.testing.assert_allclose((c.pos - a.pos) / (2 * h), b.vel, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose((c.vel - a.vel) / (2 * h), b.acc, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose((c.acc - a.acc) / (2 * h), b.jerk, rtol=1e-4, atol=1e-4)
        assert b.speed == pytest.approx(np.linalg.norm(b.vel))
        assert b.theta == pytest.approx(math.atan2(b.vel[1], b.vel[0]))
        assert wrap_angle(c.theta - a.theta) / (2 * h) == pytest.approx(b.theta_dot, rel=1e-5, abs=1e-6)
        assert (c.theta_dot - a.theta_dot) / (2 * h) == pytest.approx(b.theta_ddot, rel=1e-4, abs=1e-4)


def test_circle_reference_start_and_direction():
    r = circle_reference((0.0, 1.0), 1.0, 0.5)(0.0)
    np.testing.assert_allclose(r.pos, [0.0, 0.0], atol=1e-15)
    assert r.theta == 0.0 and r.theta_dot == pytest.approx(0.5)
    cw = circle_reference((0.0, 1.0), 1.0, -0.5)(0.0)
    assert abs(cw.theta) == pytest.approx(math.pi) and cw.theta_dot == pytest.approx(-0.5)


def test_reference_at_rest_keeps_its_heading():
    ref = waypoints_reference([(0, 0, 0), (1, 1, 1), (2, 2, 2), (3, 2, 2), (4, 2, 2), (5, 2, 2)])
    # the spline ends at rest at (2, 2) going roughly north-east
    r = ref(5.0)
    assert r.speed < 0.5
    out = control_torques(np.zeros(8), r, LAW)
    assert np.all(np.isfinite(out.tau))
    still = waypoints_reference([(0, 1, 1), (1, 1, 1), (2, 1, 1), (3, 1, 1)])(1.5)
    assert still.speed == 0.0 and still.theta == 0.0 and still.theta_dot == 0.0


def test_heading_used_is_the_models():
    s = np.array([0, 0, 3.0, 1.0, 0, 0, 0, 0])
    p = LAW.robot
    assert heading(s, p) == pytest.approx(p.r / p.b * 2.0)
    assert J5(0.0, p) == pytest.approx(p.Jz + 0.75 * p.mw * p.b**2 + 0.5 * p.mw * p.r**2)


def test_yaw_gain_and_feedforward_switch():
    law = ControlLaw(
        robot=LAW.robot, gains=InnerGains(k10=0, k11=0, k20=0), yaw=YawLoop(k=3.0, feedforward=False), outer=LAW.outer
    )
    s = np.array([0, 0, 0, 0, 0, 0, 0, 0.5])
    ref = line_reference((0.0, 0.0), 0.0, 1.0)(0.0)  # on the reference, theta'_d = 0
    out = control_torques(s, ref, law)
    assert out.w == pytest.approx(-3.0 * 0.5)


def test_fast_closed_loop_rhs_equals_the_readable_law():
    """simulate.closed_loop_rhs (float fast path) == dynamics(control_torques(...))."""
    from dataclasses import replace

    from balbot_cli.simulation import closed_loop_rhs

    rng = np.random.default_rng(10)
    ref = circle_reference((0.3, 1.0), 1.5, 0.9)
    for tau_max in (None, 0.5):
        law = replace(LAW, robot=replace(LAW.robot, tau_max=tau_max))
        for sgn in (None, 1.0, -1.0):
            rhs = closed_loop_rhs(law, ref, sgn)
            for _ in range(30):
                s = random_state(rng, law.robot)
                t = rng.uniform(0, 10)
                slow = dynamics(s, control_torques(s, ref(t), law, sgn).tau, law.robot)
                np.testing.assert_allclose(rhs(t, s), slow, rtol=1e-13, atol=1e-13)
