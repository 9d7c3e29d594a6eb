"""The Nyquist encirclement count agrees with closed-loop stability for every loop.

The reported case: the cascade broken at u2 with an along-track gain a0 > 0 showed
"0 / 1" (no encirclement, one unstable open-loop pole) for a stable closed loop. The
cause: broken at u2 (or u1) the cascade has a multiple open-loop pole at s = 0 (the
along-track error integrates v, which integrates u2; the heading and the cross-track
error integrate theta'), which the finite-difference Jacobian and then the eigenvalue
solver split into clusters of poles about 1e-8 apart, some on the unstable side; the
contour indented around each separately (the indentations overlapped and crossed) and
the count of unstable poles took one of them. Now a multiple pole at the origin is found
from singular values, the contour goes around each cluster once, and the unstable-pole
count leaves out exactly what the contour goes around.

Checked against python-control's ``nyquist_response`` count (clockwise; balbot's is
counter-clockwise) and the closed-loop eigenvalues, on seeded random robots with
``a0 > 0``; then the same loops in rotated coordinates (``Q A Q^T``), where the solver
spreads the pole at the origin over a circle of radius ~1e-5 and python-control itself
is not reliable, so the expected count is the one of the unrotated loop.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
from scipy.stats import ortho_group
from test_cascade_exact import random_law

from balbot_cli import analysis as an


def _python_control_ccw(loop: an.Loop) -> int:
    sys = control.ss(loop.A, loop.B, loop.C, 0.0) if loop.dt is None else control.ss(loop.A, loop.B, loop.C, 0, loop.dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return -int(control.nyquist_response(sys).count)


def _unstable(loop: an.Loop) -> int:
    """Closed-loop poles on the unstable side, from the eigenvalues of A - B C."""
    ev = np.linalg.eigvals(loop.closed())
    return int(np.sum(np.abs(ev) >= 1.0)) if loop.discrete else int(np.sum(ev.real >= 0.0))


def _check(m: an.Margins, loop: an.Loop, expected_count: int) -> None:
    Z = _unstable(loop)
    assert m.stable == (Z == 0)
    assert m.encirclements == expected_count
    assert m.encirclements == m.open_loop_unstable_poles - Z  # the Nyquist criterion, N = P - Z


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cascade_count_with_along_track_gain_matches_python_control_and_eigenvalues(random_robot, seed):
    rng = np.random.default_rng(seed)
    law = random_law(rng, random_robot(rng))
    assert law.outer.a0 > 0
    c = an.cascade_analysis(law, rng.uniform(0.2, 2.0))
    for la in c.loops:
        _check(la.margins, la.loop, _python_control_ccw(la.loop))
        assert la.margins.stable  # random stable designs: stable closed loops
        # P: the open-loop poles with Re > 0 (the multiple pole at s = 0 is exactly zero here)
        assert la.margins.open_loop_unstable_poles == int(np.sum(np.linalg.eigvals(la.loop.A).real > 1e-9))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3))
def test_count_survives_a_split_multiple_pole_at_the_origin(random_robot, seed):
    """The same loops in rotated coordinates: the eigenvalue solver now spreads the pole at 0."""
    rng = np.random.default_rng(seed)
    law = random_law(rng, random_robot(rng))
    c = an.cascade_analysis(law, rng.uniform(0.2, 2.0))
    for lp in c.broken_loops:
        Q = ortho_group.rvs(lp.order, random_state=seed)
        rot = an.Loop(name=lp.name, description="rotated", A=Q @ lp.A @ Q.T, B=Q @ lp.B, C=lp.C @ Q.T)
        ev = np.linalg.eigvals(rot.A)
        near = ev[np.abs(ev) < 1e-3]
        assert near.size >= 2 and np.max(np.abs(near)) > 0  # split (exactly zero unrotated)
        m = an.margins(rot)
        _check(m, rot, _python_control_ccw(lp))
        assert m.open_loop_unstable_poles == an.margins(lp).open_loop_unstable_poles


@pytest.mark.parametrize("seed", range(3))
def test_sampled_loops_count_matches_python_control(random_robot, seed):
    rng = np.random.default_rng(50 + seed)
    law = random_law(rng, random_robot(rng))
    for lp in (an.tilt_loop(law.robot, law.gains), an.yaw_loop(law.yaw.k)):
        Ts = rng.uniform(0.002, 0.03)
        s = an.sampled_loop(lp, Ts, rng.uniform(0.0, 2.0 * Ts))
        _check(an.margins(s), s, _python_control_ccw(s))


@pytest.mark.slow
def test_the_reported_transporter_shows_one_encirclement_at_u2():
    """92 kg, a0 = 0.3, both feedforwards, poles -3, -4, -5, yaw k 4, outer 0.3/0.5/1.0, d0 2."""
    from balbot_cli.controller import ControlLaw, OuterLoop, YawLoop
    from balbot_cli.design import acceleration_feedforward, inner_loop_gains
    from balbot_cli.model import RobotParams

    robot = RobotParams(m0=92.0, mw=4.0, Jx=12.0, Jy=10.0, Jz=3.0, l=0.55, r=0.24, b=0.6, g=9.81)
    law = ControlLaw(
        robot=robot,
        gains=inner_loop_gains(robot, (-3.0, -4.0, -5.0)),
        yaw=YawLoop(k=4.0, feedforward=True),
        outer=OuterLoop(a1=0.3, a2=0.5, a3=1.0, d0=2.0, a0=0.3),
        acceleration_ff=acceleration_feedforward(robot),
    )
    u1, u2 = an.cascade_analysis(law, 1.0).loops
    assert (u2.margins.stable, u2.margins.encirclements, u2.margins.open_loop_unstable_poles) == (True, 1, 1)
    assert (u1.margins.stable, u1.margins.encirclements, u1.margins.open_loop_unstable_poles) == (True, 0, 0)
    for la in (u1, u2):
        assert la.margins.encirclements == _python_control_ccw(la.loop)
