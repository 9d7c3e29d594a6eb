"""The nonlinear model against an independent 3-D derivation and physical invariants."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from balbot_cli.model import (
    RobotParams,
    dynamics,
    energy,
    heading,
    initial_state,
    linearize,
    slip_velocities,
)

derivation = pytest.importorskip("derivation")

BASE = RobotParams(m0=8.0, mw=0.5, Jx=0.30, Jy=0.255, Jz=0.075, l=0.3, r=0.1, b=0.4)


def to_lagrange(state, dstate, p: RobotParams):
    """Map the paper's state to q = (x, y, theta, alpha, phi1, phi2) and qd."""
    th = heading(state, p)
    q = [state[0], state[1], th, state[4], state[2], state[3]]
    qd = [dstate[0], dstate[1], state[7], dstate[4], dstate[2], dstate[3]]
    return q, qd


def tup(p: RobotParams):
    return (p.m0, p.mw, p.Jx, p.Jy, p.Jz, p.l, p.r, p.b, p.g)


@pytest.mark.slow
def test_dynamics_matches_independent_lagrange_derivation(random_robot):
    rng = np.random.default_rng(20261212)
    for _ in range(40):
        p = random_robot(rng)
        state = np.concatenate([rng.normal(size=4) * 3, rng.uniform(-1.4, 1.4, 1), rng.normal(size=3) * 3])
        tau = rng.normal(size=2) * 5
        ds = dynamics(state, tau, p)
        q, qd = to_lagrange(state, ds, p)
        # the paper's kinematics (eq. 13) satisfies the geometric no-slip constraints
        A = np.array(derivation.derive()["A"](q, tup(p)), dtype=float)
        assert np.abs(A @ np.asarray(qd)).max() < 1e-12 * (1 + np.abs(qd).max())
        qdd = derivation.constrained_acceleration(q, qd, tau, tup(p))
        th = q[2]
        vdot = qdd[0] * np.cos(th) + qdd[1] * np.sin(th)
        ours = ds[5:]
        theirs = np.array([qdd[3], vdot, qdd[2]])
        np.testing.assert_allclose(ours, theirs, rtol=1e-10, atol=1e-10 * (1 + np.abs(theirs).max()))
        # energy of eqs. (6)-(8), sign-corrected, against the 3-D one
        e3d = derivation.derive()["E"](q, qd, tup(p))
        assert energy(state, p) == pytest.approx(e3d, rel=1e-12, abs=1e-12)


def _free_run(state0, p, t_end=10.0):
    sol = solve_ivp(
        lambda t, s: dynamics(s, (0.0, 0.0), p),
        (0.0, t_end),
        state0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=False,
        t_eval=np.linspace(0, t_end, 201),
    )
    assert sol.success
    return sol


@pytest.mark.slow
@pytest.mark.parametrize(
    "kw",
    [
        dict(alpha=0.3, v=0.5, theta_dot=1.0),
        dict(alpha=-1.0, alpha_dot=2.0, v=-1.0, theta_dot=-3.0, theta=2.0),
        dict(alpha=2.5, v=0.0, theta_dot=5.0, x=1.0, y=-2.0),
        dict(alpha=0.05, alpha_dot=-4.0, v=2.0, theta_dot=0.0),
    ],
)
def test_energy_conserved_without_torque(kw):
    s0 = initial_state(BASE, **kw)
    sol = _free_run(s0, BASE)
    e = np.array([energy(s, BASE) for s in sol.y.T])
    # scale: the energy swing between upright and hanging, so drift is relative to motion
    scale = max(abs(e[0]), BASE.m0 * BASE.l * BASE.g)
    assert np.max(np.abs(e - e[0])) / scale < 1e-8
    # and the run really moved: kinetic and potential energy were exchanged
    assert np.ptp(sol.y[4]) > 1e-3


def test_energy_changes_by_the_work_of_the_torques(random_robot):
    """dE/dt = tau1 phi1' + tau2 phi2' (the torques act between body and wheel)."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        p = random_robot(rng)
        s = rng.normal(size=8)
        tau = rng.normal(size=2)
        ds = dynamics(s, tau, p)
        h = 1e-6
        de = (energy(s + h * ds, p) - energy(s - h * ds, p)) / (2 * h)
        power = tau[0] * ds[2] + tau[1] * ds[3]
        assert de == pytest.approx(power, rel=1e-6, abs=1e-6)


def test_no_slip_constraints_hold_along_trajectory():
    s0 = initial_state(BASE, alpha=0.4, v=0.7, theta_dot=1.3, theta=0.5)

    def rhs(t, s):
        tau = (0.3 * np.sin(3 * t), -0.2 * np.cos(2 * t))
        return dynamics(s, tau, BASE)

    sol = solve_ivp(rhs, (0, 5), s0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    assert sol.success
    ts = np.linspace(0, 5, 101)
    states = sol.sol(ts).T
    for k in range(1, len(ts) - 1):
        # derivatives of the *integrated* positions by differencing the trajectory
        # derivatives taken from the integrated positions by a 4th-order central difference
        h = 1e-3
        ds = (-sol.sol(ts[k] + 2 * h) + 8 * sol.sol(ts[k] + h) - 8 * sol.sol(ts[k] - h) + sol.sol(ts[k] - 2 * h)) / (
            12 * h
        )
        res = slip_velocities(states[k], ds, BASE)
        assert np.abs(res).max() < 1e-6  # differencing error of the interpolant ~3e-7
    # the heading from the wheels equals the integral of the yaw rate (omega0 = 0):
    # integrate theta' = omega5 as a ninth state alongside
    sol9 = solve_ivp(
        lambda t, s: np.append(rhs(t, s[:8]), s[7]),
        (0, 5),
        np.append(s0, heading(s0, BASE)),
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        t_eval=ts,
    )
    theta = heading(sol9.y[:8].T, BASE)
    assert np.ptp(theta) > 1.0
    assert np.abs(theta - sol9.y[8]).max() < 1e-8


def test_mirror_symmetry(random_robot):
    """Swap wheels and negate yaw: the mirrored motion solves the same equations."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = random_robot(rng)
        s = rng.normal(size=8)
        tau = rng.normal(size=2)
        ds = dynamics(s, tau, p)
        # mirror about the x-z plane: y -> -y, theta -> -theta, wheels swap
        sm = np.array([s[0], -s[1], s[3], s[2], s[4], s[5], s[6], -s[7]])
        dm = dynamics(sm, tau[::-1], p)
        expected = np.array([ds[0], -ds[1], ds[3], ds[2], ds[4], ds[5], ds[6], -ds[7]])
        np.testing.assert_allclose(dm, expected, rtol=1e-12, atol=1e-12)


def test_upright_at_rest_is_an_equilibrium():
    ds = dynamics(initial_state(BASE, x=1.0, y=2.0, theta=0.3), (0.0, 0.0), BASE)
    np.testing.assert_array_equal(ds, np.zeros(8))


def test_linearize_matches_jacobian_of_dynamics(random_robot):
    """eq. (31) equals the Jacobian of eq. (12) about upright, at any constant speed."""
    rng = np.random.default_rng(11)
    for _ in range(10):
        p = random_robot(rng)
        A, B = linearize(p)
        v0 = rng.uniform(-2, 2)
        s0 = initial_state(p, v=v0)
        idx = [4, 5, 6]  # alpha, alpha', v
        h = 1e-6
        J = np.zeros((3, 3))
        for j, i in enumerate(idx):
            e = np.zeros(8)
            e[i] = h
            J[:, j] = (dynamics(s0 + e, (0, 0), p)[idx] - dynamics(s0 - e, (0, 0), p)[idx]) / (2 * h)
        Jb = (dynamics(s0, (h / 2, h / 2), p)[idx] - dynamics(s0, (-h / 2, -h / 2), p)[idx]) / (2 * h)
        np.testing.assert_allclose(A, J, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        np.testing.assert_allclose(B.ravel(), Jb, rtol=1e-6)


def test_linearize_printed_eq31_form():
    """M0 [alpha'', v'] - [m0 l g alpha, 0] = [-1, 1/r] u2, evaluated directly."""
    p = BASE
    A, B = linearize(p)
    M0 = np.array([[p.Jy + p.m0 * p.l**2, p.m0 * p.l], [p.m0 * p.l, p.m0 + 3 * p.mw]])
    x = np.array([0.1, -0.2, 0.3])
    u = 0.7
    acc = (A @ x + B.ravel() * u)[1:]
    lhs = M0 @ acc - np.array([p.m0 * p.l * p.g * x[0], 0.0])
    np.testing.assert_allclose(lhs, np.array([-1.0, 1.0 / p.r]) * u, rtol=1e-12)
