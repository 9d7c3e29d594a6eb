"""The exact first-order model of the whole cascade about steady tracking of a straight line.

In the error coordinates of :data:`CASCADE_STATES` (along-track error e_a, cross-track
error e_c, heading error e_th, alpha, alpha', e_v = v - v_r, theta') the nonlinear
closed loop (model of eq. 12, outer law of eqs. 22-25 with the along-track term a0,
inner laws of eqs. 27-29 and 32) is, to first order about zero error on a line at the
speed ``V = |v_r|``::

    e_a'  = e_v                                  (d/dt of (p - p_r) . t_r)
    e_c'  = V e_th                               (d/dt of (p - p_r) . n_r)
    e_th' = theta'
    [alpha, alpha', e_v]' = A [alpha, alpha', e_v] + B u2               (31)
    theta'' = b / (2 r J5(0)) u1                                        (12, yaw row)

closed by the controller, linearised term by term (``c = 2 / (pi d0)``, the slope of
``w1(d) / d`` at d = 0, eq. 24; ``d_v = -e_a``, ``d_n = -e_c``, ``e3 = -e_th`` and
``e1 = w1(d) sgn(d_v) d``, which is quadratic in d, to first order)::

    theta'_d  = -a2 c e_c - a3 e_th                                      (25)
    theta''_d = -a2 c V e_th - a3 theta'           (its time derivative along the motion)
    w  = [theta''_d] - k (theta' - theta'_d)                             (29)
    u1 = 2 r / b J5(0) w                                                 (27)
    u2 = -k10 alpha - k11 alpha' - k20 e_v - k20 a0 e_a                  (32)

The products of small quantities of eqs. (12), (22)-(24) and (27) (centrifugal and
Coriolis terms, ``alpha' theta'``, ``v theta' sin(alpha)``, ``J5(alpha) - J5(0)`` times w,
``w1(d) - 0`` times an error) drop out, and the acceleration feedforward is a function
of the reference alone, zero on a line. The matrices are therefore exact: entries that
are zero are zero, so the along-track mode of the paper's law (``a0 = 0``: no linear
feedback on e_a) is an exact zero eigenvalue, not the O(step) artefact of a difference
quotient. ``tests/test_cascade_exact.py`` checks them against central differences of
the nonlinear model and controller code.
"""

from __future__ import annotations

import math

import numpy as np

from ..controller import ControlLaw
from ..model import linearize

__all__ = ["CASCADE_STATES", "cascade_matrices"]

CASCADE_STATES: tuple[str, ...] = (
    "along-track error, m",
    "cross-track error, m",
    "heading error theta - theta_r, rad",
    "alpha, rad",
    "alpha', rad/s",
    "v - v_r, m/s",
    "theta', rad/s",
)


def cascade_matrices(law: ControlLaw, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(J, Bu, K)`` of the cascade linearised about tracking a line (see the module notes).

    Parameters
    ----------
    law : ControlLaw
        Robot and controller.
    speed : float
        Reference speed of the line, m/s (its sign only reverses the line's direction).

    Returns
    -------
    J : numpy.ndarray, shape (7, 7)
        ``d(error rate) / d(error)`` of the closed loop, in the coordinates of
        :data:`CASCADE_STATES`.
    Bu : numpy.ndarray, shape (7, 2)
        ``d(error rate) / d(u1, u2)`` for torques added at the plant inputs (N m).
    K : numpy.ndarray, shape (2, 7)
        The controller linearised, ``(u1, u2) = -K e``, so that ``J = F - Bu K`` with
        ``F = J + Bu K`` the plant alone.
    """
    p = law.robot
    g = law.gains
    o = law.outer
    V = abs(float(speed))
    A, B = linearize(p)
    j5 = p.Jz + 0.75 * p.mw * p.b**2 + 0.5 * p.mw * p.r**2  # J5(0), eq. (7)
    F = np.zeros((7, 7))
    F[0, 5] = 1.0
    F[1, 2] = V
    F[2, 6] = 1.0
    F[3:6, 3:6] = A
    Bu = np.zeros((7, 2))
    Bu[3:6, 1] = B[:, 0]
    Bu[6, 0] = p.b / (2.0 * p.r * j5)
    c = 2.0 / (math.pi * o.d0)
    th_d = np.zeros(7)  # d theta'_d / de
    th_d[1], th_d[2] = -o.a2 * c, -o.a3
    th_dd = np.zeros(7)  # d theta''_d / de
    th_dd[2], th_dd[6] = -o.a2 * c * V, -o.a3
    dw = law.yaw.k * th_d
    dw[6] -= law.yaw.k
    if law.yaw.feedforward:
        dw = dw + th_dd
    K = np.zeros((2, 7))
    K[0] = -(2.0 * p.r / p.b) * j5 * dw
    K[1] = [g.k20 * o.a0, 0.0, 0.0, g.k10, g.k11, g.k20, 0.0]
    return F - Bu @ K, Bu, K
