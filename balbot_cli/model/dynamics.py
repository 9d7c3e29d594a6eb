"""Nonlinear equations of motion of the single-axle balancing robot (paper, section 2).

The state vector and its units are in :mod:`balbot_cli.model.state`.

The heading is not a state of its own: the holonomic constraint omega0 = 0 integrates
to theta = r/b (phi1 - phi2) (eq. 4, theta0 = 0).

Inputs ``tau = (tau1, tau2)`` are the torques of the body on wheel 1 and wheel 2 (N m);
their reactions act on the body.

Notes
-----
The equations used are eq. (12) with the input matrix corrected (the printed one is
garbled, see ``docs/errata.md``, item 1)::

    M(alpha) [omega3', omega4', omega5']^T + h = B [tau1, tau2]^T

    M = [[Jy + m0 l^2,   m0 l cos(alpha), 0 ],
         [m0 l cos(alpha), m0 + 3 mw,     0 ],
         [0,               0,             J5]]

    h = [ 1/2 (Jz - Jx - m0 l^2) omega5^2 sin(2 alpha) - m0 l g sin(alpha),
          -m0 l sin(alpha) (omega5^2 + omega3^2),
          (Jx - Jz + m0 l^2) omega3 omega5 sin(2 alpha) + m0 l omega4 omega5 sin(alpha) ]

    B = [[-1, -1], [1/r, 1/r], [b/(2 r), -b/(2 r)]]

with J5 of eq. (7), and the kinematics of eq. (13). The test-suite re-derives all of
this independently from 3-D geometry (Lagrange with the no-slip constraints in sympy)
and checks energy conservation and the no-slip constraints along trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from .params import RobotParams
from .state import ALPHA, OMEGA5, PHI1, PHI2, X, Y

__all__ = [
    "J5",
    "ModelConstants",
    "dynamics",
    "dynamics_core",
    "heading",
    "initial_state",
    "mass_matrix",
    "model_constants",
    "slip_velocities",
]


def heading(state: np.ndarray, params: RobotParams) -> np.ndarray | float:
    """Heading theta = r/b (phi1 - phi2) (eq. 4), rad, unwrapped.

    Parameters
    ----------
    state : array_like, shape (8,) or (N, 8)
        State vector(s) in the order of :data:`STATE_NAMES`.
    params : RobotParams
        Robot parameters.
    """
    s = np.asarray(state, dtype=float)
    theta: np.ndarray | float = params.r / params.b * (s[..., PHI1] - s[..., PHI2])
    return theta


def J5(alpha: float, params: RobotParams) -> float:
    """Moment of inertia about the vertical axis, eq. (7), kg m^2.

    ``J5 = (Jx + m0 l^2) sin^2(alpha) + Jz cos^2(alpha) + 3/4 mw b^2 + 1/2 mw r^2``
    """
    p = params
    s, c = math.sin(alpha), math.cos(alpha)
    return (p.Jx + p.m0 * p.l**2) * s * s + p.Jz * c * c + 0.75 * p.mw * p.b**2 + 0.5 * p.mw * p.r**2


def mass_matrix(alpha: float, params: RobotParams) -> np.ndarray:
    """Mass matrix M(alpha) of eq. (12) for (omega3', omega4', omega5'), SI units."""
    p = params
    ml = p.m0 * p.l
    c = ml * math.cos(alpha)
    return np.array(
        [
            [p.Jy + ml * p.l, c, 0.0],
            [c, p.m0 + 3.0 * p.mw, 0.0],
            [0.0, 0.0, J5(alpha, p)],
        ]
    )


def dynamics(state: np.ndarray, tau: np.ndarray, params: RobotParams) -> np.ndarray:
    """Time derivative of the state, eqs. (12)-(13).

    Parameters
    ----------
    state : array_like, shape (8,)
        ``[x, y, phi1, phi2, alpha, omega3, omega4, omega5]`` (m, m, rad, rad, rad,
        rad/s, m/s, rad/s).
    tau : array_like, shape (2,)
        Wheel torques ``(tau1, tau2)``, N m (torque of the body on the right and left
        wheel).
    params : RobotParams
        Robot parameters.

    Returns
    -------
    numpy.ndarray, shape (8,)
        ``d state / dt``.
    """
    return dynamics_core(state, tau[0], tau[1], model_constants(params))


class ModelConstants(NamedTuple):
    """Parameter combinations of eqs. (7), (12) and (13) used by :func:`dynamics_core`.

    A tuple, so that the fast path unpacks it in one step; its field order is the
    unpacking order (a test checks every unpacking against :attr:`_fields`).
    """

    rb: float
    """r/b, heading per wheel-angle difference (eq. 4)."""
    inv_r: float
    """1/r, 1/m."""
    b2r: float
    """b/(2r), yaw input factor of eq. (12)."""
    ml: float
    """m0 l, kg m."""
    jxz: float
    """Jx - Jz + m0 l^2, kg m^2."""
    m11: float
    """Jy + m0 l^2, kg m^2."""
    m22: float
    """m0 + 3 mw, kg."""
    mlg: float
    """m0 l g, N m."""
    jx_ml2: float
    """Jx + m0 l^2, kg m^2."""
    jz: float
    """Jz, kg m^2."""
    j5w: float
    """3/4 mw b^2 + 1/2 mw r^2, the wheels' share of J5 (eq. 7), kg m^2."""


@lru_cache(maxsize=64)
def model_constants(params: RobotParams) -> ModelConstants:
    """The :class:`ModelConstants` of a robot, computed once per robot."""
    p = params
    ml = p.m0 * p.l
    return ModelConstants(
        rb=p.r / p.b,
        inv_r=1.0 / p.r,
        b2r=p.b / (2.0 * p.r),
        ml=ml,
        jxz=p.Jx - p.Jz + ml * p.l,
        m11=p.Jy + ml * p.l,
        m22=p.m0 + 3.0 * p.mw,
        mlg=ml * p.g,
        jx_ml2=p.Jx + ml * p.l,
        jz=p.Jz,
        j5w=0.75 * p.mw * p.b**2 + 0.5 * p.mw * p.r**2,
    )


def dynamics_core(state: Sequence[float] | np.ndarray, tau1: float, tau2: float, c: ModelConstants) -> np.ndarray:
    """:func:`dynamics` on plain floats with :func:`model_constants` ``c`` (fast path).

    ``state`` is any sequence in the order of :data:`~balbot_cli.model.state.STATE_NAMES`.
    """
    rb, inv_r, b2r, ml, jxz, m11, m22, mlg, jx_ml2, jz, j5w = c
    _, _, phi1, phi2, alpha, w3, w4, w5 = state
    theta = rb * (phi1 - phi2)
    sa, ca = math.sin(alpha), math.cos(alpha)
    s2a = 2.0 * sa * ca

    # eq. (12), solved in closed form: the (alpha, v) block is 2x2, yaw is decoupled.
    m12 = ml * ca
    u2 = tau1 + tau2
    f3 = -u2 + 0.5 * jxz * w5 * w5 * s2a + mlg * sa
    f4 = u2 * inv_r + ml * sa * (w5 * w5 + w3 * w3)
    det = m11 * m22 - m12 * m12
    dw3 = (m22 * f3 - m12 * f4) / det
    dw4 = (m11 * f4 - m12 * f3) / det
    j5 = jx_ml2 * sa * sa + jz * ca * ca + j5w
    dw5 = (b2r * (tau1 - tau2) - jxz * w3 * w5 * s2a - ml * w4 * w5 * sa) / j5

    # eq. (13)
    half = b2r * w5
    fwd = w4 * inv_r - w3
    return np.array([math.cos(theta) * w4, math.sin(theta) * w4, fwd + half, fwd - half, w3, dw3, dw4, dw5])


def slip_velocities(state: np.ndarray, dstate: np.ndarray, params: RobotParams) -> np.ndarray:
    """Residuals (omega0, omega1, omega2) of the no-slip constraints, eqs. (2)-(3).

    Parameters
    ----------
    state, dstate : array_like, shape (8,)
        A state and its time derivative (e.g. from :func:`dynamics`).

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``omega0 = b theta' - r (phi1' - phi2')`` (m/s), lateral slip ``omega1`` (m/s)
        and longitudinal slip ``omega2`` (m/s); all zero on a rolling trajectory.
        theta' is taken as the state's omega5.
    """
    p = params
    theta = heading(state, p)
    xd, yd, ph1d, ph2d, ad = dstate[X], dstate[Y], dstate[PHI1], dstate[PHI2], dstate[ALPHA]
    w0 = p.b * state[OMEGA5] - p.r * (ph1d - ph2d)
    w1 = xd * math.sin(theta) - yd * math.cos(theta)
    w2 = p.r * ad + 0.5 * p.r * (ph1d + ph2d) - (xd * math.cos(theta) + yd * math.sin(theta))
    return np.array([w0, w1, w2])


def initial_state(
    params: RobotParams,
    *,
    x: float = 0.0,
    y: float = 0.0,
    theta: float = 0.0,
    alpha: float = 0.0,
    v: float = 0.0,
    theta_dot: float = 0.0,
    alpha_dot: float = 0.0,
) -> np.ndarray:
    """Build a state vector from physical quantities.

    The heading is encoded in the wheel angles as ``phi1 = b theta / (2 r)``,
    ``phi2 = -phi1`` (so that eq. 4 gives ``theta``).

    Parameters
    ----------
    x, y : float
        Axle-centre position, m.
    theta : float
        Heading, rad (counter-clockwise from +x).
    alpha : float
        Tilt, rad.
    v : float
        Path velocity, m/s.
    theta_dot : float
        Yaw rate, rad/s.
    alpha_dot : float
        Tilt rate, rad/s.
    """
    half = params.b * theta / (2.0 * params.r)
    return np.array([x, y, half, -half, alpha, alpha_dot, v, theta_dot], dtype=float)
