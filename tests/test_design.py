"""The inner-loop design of eqs. (31)-(39), checked independently of eq. (39).

* python-control: the closed loop of eq. (31) with eq. (32), built as a state space and
  closed with ``control.feedback``, has the requested poles; ``control.place`` and
  ``control.acker`` find the same gains (sign convention of eq. 32);
* sympy: eq. (33) re-derived from eq. (31), and eq. (39) solves it;
* the nonlinear model: the gains balance the robot, and the yaw law of eq. (27) (as
  corrected in docs/errata.md) makes theta'' = w, so that the yaw-rate error has the pole -k
  of eq. (30).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from independent import eq31_state_space
from scipy.integrate import solve_ivp

from balbot_cli.design import (
    SEPARATION_FACTOR,
    InnerGains,
    characteristic_coefficients,
    check_poles,
    closed_loop_matrix,
    closed_loop_poles,
    inner_loop_gains,
    outer_rate,
    pole_info,
    separation,
    yaw_gain,
    yaw_pole,
)
from balbot_cli.errors import DesignError
from balbot_cli.model import J5, RobotParams, dynamics, initial_state, linearize

EXAMPLE = RobotParams(m0=8.0, mw=0.5, Jx=0.300, Jy=0.255, Jz=0.075, l=0.30, r=0.10, b=0.40, g=9.81)
"""The robot of examples/robot.toml."""

N_RANDOM = 400
RTOL = 1e-9


# --------------------------------------------------------------------------- helpers


def python_control_poles(p: RobotParams, gains: InnerGains) -> np.ndarray:
    """Closed-loop poles with python-control: plant of eq. (31), static feedback u2 = -K x."""
    A, B = eq31_state_space(p)
    plant = control.ss(A, B, np.eye(3), np.zeros((3, 1)))
    loop = control.feedback(plant, np.array([[gains.k10, gains.k11, gains.k20]]))  # u = r - K y
    return np.asarray(loop.poles())


def max_rel_mismatch(wanted, got) -> float:
    """Largest |got - wanted| / |wanted| after pairing each wanted pole with its nearest."""
    left = [complex(z) for z in got]
    assert len(left) == len(wanted)
    worst = 0.0
    for z in wanted:
        i = int(np.argmin([abs(z - w) for w in left]))
        worst = max(worst, abs(left.pop(i) - z) / abs(z))
    return worst


def random_poles(rng: np.random.Generator) -> tuple[complex, ...]:
    """Well-conditioned wanted poles: three distinct reals at least 30 % apart, or a
    conjugate pair (damping 0.3-0.95) with a real pole; 1 to about 50 1/s."""
    if rng.random() < 0.5:
        base = rng.uniform(1.0, 15.0)
        ratios = np.cumprod([1.0, *rng.uniform(1.3, 1.8, 2)])
        return tuple(complex(-base * q) for q in ratios)
    wn = rng.uniform(1.0, 15.0)
    zeta = rng.uniform(0.3, 0.95)
    re, im = -zeta * wn, wn * math.sqrt(1 - zeta**2)
    return (complex(re, im), complex(re, -im), complex(-wn * rng.uniform(0.4, 3.0)))


def cases(random_robot, seed: int, n: int = N_RANDOM):
    """``n`` pairs (robot, wanted poles): robots from the suite's ``random_robot`` fixture."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield random_robot(rng), random_poles(rng)


# --------------------------------------------------------------------------- state space


def test_linearize_is_eq31(random_robot):
    for p, _ in cases(random_robot, 11, 50):
        A, B = linearize(p)
        A31, B31 = eq31_state_space(p)
        np.testing.assert_allclose(A, A31, rtol=1e-13, atol=0)
        np.testing.assert_allclose(B, B31, rtol=1e-13, atol=0)


def test_python_control_closed_loop_has_the_requested_poles(random_robot):
    worst = 0.0
    for p, P in cases(random_robot, 1):
        gains = inner_loop_gains(p, P)
        worst = max(worst, max_rel_mismatch(P, python_control_poles(p, gains)))
        # the same through the package's own model and closed-loop matrix
        A, B = linearize(p)
        worst = max(worst, max_rel_mismatch(P, np.linalg.eigvals(closed_loop_matrix(A, B, gains))))
    assert worst < RTOL, worst


def test_place_and_acker_give_the_same_gains(random_robot):
    """K of python-control (u = -K x) is [k10, k11, k20]: the sign convention of eq. (32)."""
    for p, P in cases(random_robot, 2, 200):
        K = inner_loop_gains(p, P).as_array()
        A, B = eq31_state_space(p)
        np.testing.assert_allclose(np.ravel(control.place(A, B, list(P))), K, rtol=1e-9, atol=0)
        np.testing.assert_allclose(np.ravel(control.acker(A, B, list(P))), K, rtol=1e-9, atol=0)


def test_closed_loop_poles_round_trip(random_robot):
    for p, P in cases(random_robot, 3):
        got = closed_loop_poles(p, inner_loop_gains(p, P))
        assert max_rel_mismatch(P, got) < RTOL
        assert list(got) == sorted(got, key=lambda z: (z.real, z.imag))


@settings(max_examples=60, deadline=None)
@given(
    poles=st.lists(st.floats(min_value=0.5, max_value=40.0), min_size=3, max_size=3).filter(
        lambda xs: min(abs(a - b) / max(a, b) for i, a in enumerate(xs) for b in xs[i + 1 :]) > 0.2
    )
)
def test_closed_loop_poles_round_trip_hypothesis(poles):
    P = [complex(-x) for x in poles]
    assert max_rel_mismatch(P, closed_loop_poles(EXAMPLE, inner_loop_gains(EXAMPLE, P))) < RTOL
    assert max_rel_mismatch(P, python_control_poles(EXAMPLE, inner_loop_gains(EXAMPLE, P))) < RTOL


def test_example_gains_are_negative():
    """docs/errata.md: with the model's conventions all three stabilising gains are negative."""
    g = inner_loop_gains(EXAMPLE, [-5, -6, -7])
    assert g.k10 < 0 and g.k11 < 0 and g.k20 < 0


def test_coefficients_of_the_example():
    c = characteristic_coefficients(EXAMPLE)
    m, ml = 8.0 + 3 * 0.5, 8.0 * 0.3
    assert c.c0 == pytest.approx(-ml * 9.81, rel=1e-15)
    assert c.c1 == pytest.approx(-(ml + m * 0.1), rel=1e-15)
    assert c.c2 == pytest.approx(0.255 + ml * 0.3 + ml * 0.1, rel=1e-15)
    assert c.c3 == pytest.approx(((0.255 + ml * 0.3) * m - ml**2) * 0.1, rel=1e-15)
    assert c.d1 == pytest.approx(-ml * 9.81 * 0.1 * m, rel=1e-15)


# --------------------------------------------------------------------------- sympy


@pytest.mark.slow
def test_eq33_and_eq39_symbolically():
    Jy, m0, mw, l, r, g = sp.symbols("J_y m_0 m_w l r g", positive=True)
    k10, k11, k20, s = sp.symbols("k_10 k_11 k_20 s")
    alpha, dalpha, v = sp.symbols("alpha alpha_dot v")
    # eq. (31), closed by eq. (32) with v_d = 0
    M0 = sp.Matrix([[Jy + m0 * l**2, m0 * l], [m0 * l, m0 + 3 * mw]])
    u2 = -k11 * dalpha - k10 * alpha + k20 * (0 - v)
    acc = M0.LUsolve(sp.Matrix([m0 * l * g * alpha, 0]) + sp.Matrix([-1, 1 / r]) * u2)
    x = sp.Matrix([alpha, dalpha, v])
    A_cl = sp.Matrix([dalpha, acc[0], acc[1]]).jacobian(x)
    # eqs. (34)-(36)
    c0 = -m0 * l * g
    c1 = -(m0 * l + (m0 + 3 * mw) * r)
    c2 = Jy + m0 * l**2 + m0 * l * r
    c3 = ((Jy + m0 * l**2) * (m0 + 3 * mw) - (m0 * l) ** 2) * r
    d1 = -m0 * l * g * r * (m0 + 3 * mw)
    eq33 = c3 * s**3 + (c1 * k11 + c2 * k20) * s**2 + (d1 + c1 * k10) * s + c0 * k20
    charpoly = (s * sp.eye(3) - A_cl).det()
    assert sp.simplify(sp.expand(charpoly * c3) - sp.expand(eq33)) == 0

    # eq. (38) as it reads in our copy of the paper is consistent with eq. (33) ...
    l0, l1, l2 = sp.symbols("l_0 l_1 l_2")
    k = sp.Matrix([k10, k11, k20])
    eq38 = sp.Matrix([[0, c1 / c3, c2 / c3], [c1 / c3, 0, 0], [0, 0, c0 / c3]]) * k + sp.Matrix([0, d1 / c3, 0])
    monic = sp.Poly(sp.expand(eq33 / c3), s).all_coeffs()
    assert all(sp.simplify(a - b) == 0 for a, b in zip(monic[1:], eq38, strict=True))
    # ... and eq. (39) is its unique solution
    sol = sp.solve(list(eq38 - sp.Matrix([l2, l1, l0])), [k10, k11, k20], dict=True)
    assert len(sol) == 1
    eq39 = {k10: (c3 * l1 - d1) / c1, k11: c3 * (c0 * l2 - c2 * l0) / (c0 * c1), k20: c3 * l0 / c0}
    assert all(sp.simplify(sol[0][key] - val) == 0 for key, val in eq39.items())

    # the package's coefficients are these, and A_cl is the package's model at one robot
    num = {Jy: 0.255, m0: 8.0, mw: 0.5, l: 0.3, r: 0.1, g: 9.81}
    c = characteristic_coefficients(EXAMPLE)
    for mine, ref in ((c.c0, c0), (c.c1, c1), (c.c2, c2), (c.c3, c3), (c.d1, d1)):
        assert mine == pytest.approx(float(ref.subs(num)), rel=1e-14)
    gains = inner_loop_gains(EXAMPLE, [-5, -6, -7])
    A, B = linearize(EXAMPLE)
    sym = np.array(A_cl.subs(num).subs({k10: gains.k10, k11: gains.k11, k20: gains.k20}), dtype=float)
    np.testing.assert_allclose(closed_loop_matrix(A, B, gains), sym, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- errors


def test_l_zero_is_singular():
    robot = RobotParams(m0=8.0, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=0.0, r=0.1, b=0.4)
    with pytest.raises(DesignError, match=r"singular.*no pendulum"):
        inner_loop_gains(robot, [-5, -6, -7])


def test_numerically_zero_l_is_singular():
    robot = RobotParams(m0=8.0, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=1e-300, r=0.1, b=0.4)
    with pytest.raises(DesignError, match=r"singular.*no pendulum"):
        inner_loop_gains(robot, [-5, -6, -7])


def test_c1_zero_is_singular():
    # a CG below the axle at l = -(m0 + 3 mw) r / m0: the torque does not reach the tilt
    robot = RobotParams(m0=8.0, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=-9.5 * 0.1 / 8.0, r=0.1, b=0.4)
    assert abs(characteristic_coefficients(robot).c1) < 1e-15
    with pytest.raises(DesignError, match=r"singular.*c1"):
        inner_loop_gains(robot, [-5, -6, -7])


@pytest.mark.parametrize(
    "poles,pattern",
    [
        ([-5, -6], r"expected 3 poles.*got 2"),
        ([-5, -6, -7, -8], r"expected 3 poles.*got 4"),
        ([-4 + 2j, -6, -7], r"complex pole -4\+2j has no conjugate -4-2j"),
        ([-4 + 2j, -4 + 2j, -7], r"no conjugate"),
        ([-4 + 2j, -4 - 2j, -7 + 1j], r"complex pole -7\+1j has no conjugate"),
        ([float("nan"), -6, -7], r"not finite"),
        ([0.0, -6, -7], r"real part >= 0"),
        ([1 + 1j, 1 - 1j, -7], r"real part >= 0"),
    ],
)
def test_check_poles_rejects(poles, pattern):
    with pytest.raises(DesignError, match=pattern):
        check_poles(poles)


def test_check_poles_accepts():
    assert check_poles([-4 + 2j, -6, -4 - 2j]) == (-4 + 2j, -6 + 0j, -4 - 2j)
    assert check_poles([1.0, -6, -7], allow_unstable=True) == (1, -6, -7)
    # the core allows unstable poles by default (the CLI refuses them)
    g = inner_loop_gains(EXAMPLE, [1.0, -6, -7])
    assert max_rel_mismatch([1, -6, -7], closed_loop_poles(EXAMPLE, g)) < RTOL
    with pytest.raises(DesignError, match="real part >= 0"):
        inner_loop_gains(EXAMPLE, [1.0, -6, -7], allow_unstable=False)


# --------------------------------------------------------------------------- yaw loop, eq. (30)


def test_yaw_pole_and_gain():
    for k in (0.5, 8.0, 40.0):
        assert yaw_pole(k) == -k
        assert yaw_gain(yaw_pole(k)) == k
        # theta'' = w with w = theta''_d - k (theta' - theta'_d): e = theta' - theta'_d, e' = -k e
        err = control.ss([[-k]], [[1.0]], [[1.0]], [[0.0]])
        np.testing.assert_allclose(err.poles(), [yaw_pole(k)], rtol=1e-15)
    for bad in (0.0, 3.0):
        with pytest.raises(DesignError, match="must be negative"):
            yaw_gain(bad)


def test_yaw_law_gives_the_pole_minus_k_on_the_nonlinear_model():
    """Eq. (27) as corrected (docs/errata.md, item 3) makes theta'' = w exactly (eq. 28), so with eq. (29)
    the yaw-rate error decays as exp(-k t) (eq. 30), while the tilt loop balances."""
    p = EXAMPLE
    k = 8.0
    gains = inner_loop_gains(p, [-5, -6, -7])
    v_d = 0.4
    rate_d = lambda t: 0.5 * math.sin(2.0 * t)  # noqa: E731
    accel_d = lambda t: 1.0 * math.cos(2.0 * t)  # noqa: E731
    jxz = p.Jx - p.Jz + p.m0 * p.l**2

    def rhs(t, x):
        alpha, da, v, dth = x[4], x[5], x[6], x[7]
        w = accel_d(t) - k * (dth - rate_d(t))
        u1 = (
            2
            * p.r
            / p.b
            * (J5(alpha, p) * w + jxz * da * dth * math.sin(2 * alpha) + p.m0 * p.l * v * dth * math.sin(alpha))
        )
        u2 = -gains.k11 * da - gains.k10 * alpha + gains.k20 * (v_d - v)
        return dynamics(x, np.array([(u2 + u1) / 2, (u2 - u1) / 2]), p)

    x0 = initial_state(p, alpha=0.05, theta_dot=0.3)
    t = np.linspace(0.0, 3.0, 61)
    sol = solve_ivp(rhs, (0.0, 3.0), x0, t_eval=t, method="DOP853", rtol=1e-11, atol=1e-12)
    assert sol.success
    e = sol.y[7] - np.array([rate_d(ti) for ti in t])
    np.testing.assert_allclose(e, e[0] * np.exp(yaw_pole(k) * t), rtol=0, atol=1e-8)
    # the tilt/velocity loop holds the body up and reaches v_d
    assert np.max(np.abs(sol.y[4])) < 0.2
    assert abs(sol.y[4, -1]) < 1e-2 and abs(sol.y[6, -1] - v_d) < 2e-2


def test_inner_gains_balance_the_nonlinear_model_like_the_linear_loop():
    """For a small tilt the nonlinear model with tau1 = tau2 = u2/2 follows the linear
    closed loop of eq. (31), whose modes are the placed poles."""
    p = EXAMPLE
    gains = inner_loop_gains(p, [-5, -6, -7])
    K = gains.as_array()

    def rhs(t, x):
        u2 = -K @ x[[4, 5, 6]]
        return dynamics(x, np.array([u2 / 2, u2 / 2]), p)

    a0 = 1e-4
    t = np.linspace(0.0, 3.0, 31)
    sol = solve_ivp(rhs, (0.0, 3.0), initial_state(p, alpha=a0), t_eval=t, method="DOP853", rtol=1e-11, atol=1e-14)
    A, B = linearize(p)
    lin = control.initial_response(control.ss(A - B @ K[None, :], np.zeros((3, 1)), np.eye(3), 0), t, [a0, 0, 0])
    np.testing.assert_allclose(sol.y[4], lin.outputs[0], rtol=0, atol=1e-3 * a0)
    np.testing.assert_allclose(sol.y[6], lin.outputs[2], rtol=0, atol=1e-3 * a0)


# --------------------------------------------------------------------------- separation, pole info


def test_outer_rate_and_separation():
    # s^2 + 2 s + 2/pi = 0 at v_r = 1: roots -0.397, -1.603 (the cascade's outer poles)
    assert outer_rate(0.5, 1.0, 2.0, 1.0, 1.0) == pytest.approx(1 + math.sqrt(1 - 2 / math.pi))
    # a complex pair decays at a3/2 (here a2 = 0.9 and a1 are slower)
    assert outer_rate(0.1, 0.9, 2.0, 0.1, 1.0) == pytest.approx(1.0)
    # far from the reference the heading turns towards it at a2, the along-track error decays at a1 + a0
    assert outer_rate(0.1, 10.0, 2.0, 1.0, 1.0) == 10.0
    assert outer_rate(3.0, 1.0, 2.0, 1.0, 1.0) == 3.0
    assert outer_rate(3.0, 1.0, 2.0, 1.0, 1.0, a0=0.5) == 3.5
    assert outer_rate(0.5, 1.0, 2.0, 1.0, -1.0) == outer_rate(0.5, 1.0, 2.0, 1.0, 1.0)
    s = separation([-4, -6, -8, -8], 2.0)
    assert (s.inner_rate, s.outer_rate, s.ratio, s.required) == (4.0, 2.0, 2.0, SEPARATION_FACTOR)
    assert not s.ok
    s = separation([-4 + 3j, -4 - 3j, -10, -12], 1.0)
    assert s.inner_rate == 4.0 and s.ok
    assert separation([1.0, -6, -8], 1.0).ratio == -1.0  # unstable: negative, never ok


def test_pole_info():
    a, b, c = pole_info([-3 + 4j, -2, 0])
    assert (a.wn, a.zeta) == (5.0, pytest.approx(0.6))
    assert (b.wn, b.zeta) == (2.0, 1.0)
    assert (c.wn, c.zeta) == (0.0, 1.0)
