"""Mechanical energy of the robot on the constraint manifold, eqs. (6)-(8).

Used by the tests as an independent check of eq. (12): with zero wheel torque the
total energy T + U is conserved along every trajectory.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import J5
from .params import RobotParams
from .state import ALPHA, OMEGA3, OMEGA4, OMEGA5

__all__ = ["energy", "kinetic_energy", "potential_energy"]


def kinetic_energy(state: np.ndarray, params: RobotParams) -> float:
    """Kinetic energy on the constraint manifold, eq. (6) with omega1 = omega2 = 0, J."""
    p = params
    alpha, w3, w4, w5 = state[ALPHA], state[OMEGA3], state[OMEGA4], state[OMEGA5]
    T: float = (
        0.5 * (p.Jy + p.m0 * p.l**2) * w3 * w3
        + 0.5 * (p.m0 + 3.0 * p.mw) * w4 * w4
        + 0.5 * J5(alpha, p) * w5 * w5
        + p.m0 * p.l * w3 * w4 * math.cos(alpha)
    )
    return T


def potential_energy(state: np.ndarray, params: RobotParams) -> float:
    """Potential energy ``U = +m0 l g cos(alpha)`` (eq. 8, sign corrected), J.

    The CG sits above the axle, so upright (alpha = 0) is the unstable maximum.
    """
    return params.m0 * params.l * params.g * math.cos(state[ALPHA])


def energy(state: np.ndarray, params: RobotParams) -> float:
    """Total mechanical energy T + U, J (conserved for zero wheel torque)."""
    return kinetic_energy(state, params) + potential_energy(state, params)
