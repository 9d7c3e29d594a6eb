"""The exact linearisation of the whole cascade (balbot_cli.analysis.cascade_jacobian).

Checked against central differences of the nonlinear code itself (the model of eq. 12,
``dynamics``, under the whole controller, ``control_torques``), written out here again in
the error coordinates: on random robots, gains, speeds, headings, with and without the
yaw feedforward, the acceleration feedforward and the along-track gain. Central
differences carry an O(step) error from the along-track term ``e1 = w1 sgn(d_v) d``
(quadratic, with a kink in sgn) and O(step^2) elsewhere, so they agree to about 1e-6
relative; the exact matrices have exact zeros where the linearisation has none.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from balbot_cli import analysis as an
from balbot_cli.analysis.cascade_jacobian import cascade_matrices
from balbot_cli.controller import ControlLaw, OuterLoop, YawLoop, control_torques
from balbot_cli.design import acceleration_feedforward, inner_loop_gains
from balbot_cli.model import dynamics
from balbot_cli.reference import line_reference


def random_law(rng: np.random.Generator, robot, *, a0: float | None = None) -> ControlLaw:
    """A random stable design on ``robot`` (poles -1 .. -10 1/s, random outer gains)."""
    gains = inner_loop_gains(robot, sorted(-rng.uniform(1.0, 10.0, 3)))
    return ControlLaw(
        robot=robot,
        gains=gains,
        yaw=YawLoop(k=rng.uniform(1.0, 10.0), feedforward=bool(rng.uniform() < 0.5)),
        outer=OuterLoop(
            a1=rng.uniform(0.1, 1.0),
            a2=rng.uniform(0.1, 2.0),
            a3=rng.uniform(0.2, 3.0),
            d0=rng.uniform(0.5, 3.0),
            a0=rng.uniform(0.05, 1.0) if a0 is None else a0,
        ),
        acceleration_ff=acceleration_feedforward(robot) if rng.uniform() < 0.5 else None,
    )


def central_differences(law: ControlLaw, speed: float, heading: float, step: float = 1e-6):
    """``(J, Bu, K)`` by central differences of the nonlinear closed loop in error coordinates."""
    p = law.robot
    r0 = line_reference((0.0, 0.0), heading, speed)(0.0)
    th = math.atan2(r0.vel[1], r0.vel[0])
    t, nrm = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    V = float(np.hypot(*r0.vel))

    def rate(e, du=(0.0, 0.0)):
        pos = r0.pos + e[0] * t + e[1] * nrm
        half = p.b * (th + e[2]) / (2.0 * p.r)
        x = np.array([pos[0], pos[1], half, -half, e[3], e[4], V + e[5], e[6]])
        out = control_torques(x, r0, law)
        tau = out.tau + np.array([0.5 * (du[1] + du[0]), 0.5 * (du[1] - du[0])])
        dx = dynamics(x, tau, p)
        dp = dx[:2] - r0.vel
        return np.array([dp @ t, dp @ nrm, x[7], dx[4], dx[5], dx[6], dx[7]]), np.array([out.u1, out.u2])

    J, K, Bu = np.zeros((7, 7)), np.zeros((2, 7)), np.zeros((7, 2))
    for i in range(7):
        e = np.zeros(7)
        e[i] = step
        (fp, up), (fm, um) = rate(e), rate(-e)
        J[:, i] = (fp - fm) / (2 * step)
        K[:, i] = -(up - um) / (2 * step)
    for j in range(2):
        du = np.zeros(2)
        du[j] = step
        Bu[:, j] = (rate(np.zeros(7), du)[0] - rate(np.zeros(7), -du)[0]) / (2 * step)
    return J, Bu, K


@pytest.mark.parametrize("seed", range(6))
def test_exact_matrices_equal_central_differences_of_the_nonlinear_loop(random_robot, seed):
    rng = np.random.default_rng(100 + seed)
    law = random_law(rng, random_robot(rng), a0=0.0 if seed % 2 else None)
    speed, heading = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 2.0), rng.uniform(-3.0, 3.0)
    J, Bu, K = cascade_matrices(law, speed)
    Jf, Buf, Kf = central_differences(law, speed, heading)
    for exact, fd in ((J, Jf), (Bu, Buf), (K, Kf)):
        np.testing.assert_allclose(exact, fd, rtol=0.0, atol=1e-6 * np.max(np.abs(exact)))
    assert np.array_equal(J, np.asarray(an.cascade_analysis(law, speed, heading).jacobian))


def test_papers_law_has_an_exact_zero_along_track_mode(random_robot):
    """a0 = 0: the along-track column is exactly zero, so is the mode (central differences: -3e-7)."""
    rng = np.random.default_rng(7)
    law = random_law(rng, random_robot(rng), a0=0.0)
    c = an.cascade_analysis(law, 1.0)
    J = np.asarray(c.jacobian)
    assert np.all(J[:, 0] == 0.0)
    assert c.along_track_coupling == 0.0
    assert c.marginal.size == 1 and c.marginal[0] == 0.0
    # central differences leave an O(step) artefact there: the reason for the exact Jacobian
    Jf = central_differences(law, 1.0, 0.0)[0]
    assert 0.0 < np.max(np.abs(Jf[:, 0])) < 1e-4


def test_along_track_gain_moves_the_zero_mode_and_none_is_marginal(random_robot):
    rng = np.random.default_rng(8)
    law = random_law(rng, random_robot(rng), a0=0.4)
    c = an.cascade_analysis(law, 1.3)
    assert c.marginal.size == 0
    # the along-track subsystem (eq. 31 with v_d = v_r - a0 e_a) is a block of the exact Jacobian
    ev = np.sort_complex(np.linalg.eigvals(an.along_track_matrix(law.robot, law.gains, 0.4)))
    full = np.linalg.eigvals(np.asarray(c.jacobian))
    for z in ev:
        assert np.min(np.abs(full - z)) < 1e-9 * max(1.0, abs(z))
