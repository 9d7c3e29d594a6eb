"""The linearised tilt/velocity subsystem about upright, eq. (31)."""

from __future__ import annotations

import numpy as np

from .params import RobotParams

__all__ = ["linearize"]


def linearize(params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """State-space matrices of eq. (31), the tilt/velocity subsystem about upright.

    Returns
    -------
    A : numpy.ndarray, shape (3, 3)
        System matrix for the states ``[alpha, alpha', v]`` (rad, rad/s, m/s).
    B : numpy.ndarray, shape (3, 1)
        Input matrix for ``u2 = tau1 + tau2`` (N m).

    Notes
    -----
    Eq. (31) reads ``M0 [alpha'', v']^T - [m0 l g alpha, 0]^T = [-1, 1/r]^T u2`` with
    ``M0 = [[Jy + m0 l^2, m0 l], [m0 l, m0 + 3 mw]]``; it is the first-order Taylor
    expansion of eq. (12) about alpha = alpha' = omega5 = 0 (valid at any constant v).
    """
    p = params
    m0 = np.array([[p.Jy + p.m0 * p.l**2, p.m0 * p.l], [p.m0 * p.l, p.m0 + 3.0 * p.mw]])
    minv = np.linalg.inv(m0)
    a_acc = minv @ np.array([p.m0 * p.l * p.g, 0.0])  # d(alpha'', v')/d alpha
    b_acc = minv @ np.array([-1.0, 1.0 / p.r])  # d(alpha'', v')/d u2
    A = np.array(
        [
            [0.0, 1.0, 0.0],
            [a_acc[0], 0.0, 0.0],
            [a_acc[1], 0.0, 0.0],
        ]
    )
    B = np.array([[0.0], [b_acc[0]], [b_acc[1]]])
    return A, B
