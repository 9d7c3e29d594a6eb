"""Nonlinear equations of motion of the single-axle balancing robot (paper, section 2).

State vector (the paper's coordinates, eqs. 1, 2 and 13)::

    state = [x, y, phi1, phi2, alpha, omega3, omega4, omega5]

========  =====================================================================  =====
symbol    meaning                                                                unit
========  =====================================================================  =====
x, y      position of the axle's centre point in the inertial frame              m
phi1      angle of wheel 1 (right, at -b/2 along the axle) relative to the body  rad
phi2      angle of wheel 2 (left, at +b/2) relative to the body                  rad
alpha     body tilt about the axle; > 0 leans the CG forward (driving direction) rad
omega3    alpha' , tilt rate                                                     rad/s
omega4    v, path velocity of the axle centre along the heading                  m/s
omega5    theta', yaw rate, counter-clockwise seen from above                    rad/s
========  =====================================================================  =====

The heading is not a state of its own: the holonomic constraint omega0 = 0 integrates
to theta = r/b (phi1 - phi2) (eq. 4, theta0 = 0).

Inputs ``tau = (tau1, tau2)`` are the torques of the body on wheel 1 and wheel 2 (N m);
their reactions act on the body.

Notes
-----
The equations used are eq. (12) with the input matrix corrected (the printed one is
garbled, see ``ERRATA.md``)::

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
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "J5",
    "STATE_NAMES",
    "RobotParams",
    "dynamics",
    "dynamics_core",
    "energy",
    "heading",
    "initial_state",
    "kinetic_energy",
    "linearize",
    "mass_matrix",
    "model_constants",
    "potential_energy",
    "slip_velocities",
]

STATE_NAMES: tuple[str, ...] = (
    "x",
    "y",
    "phi1",
    "phi2",
    "alpha",
    "omega3",
    "omega4",
    "omega5",
)
"""Names of the state components, in order."""


@dataclass(frozen=True, kw_only=True)
class RobotParams:
    """Physical parameters of the robot (all SI).

    Parameters
    ----------
    m0 : float
        Mass of the main body, kg.
    mw : float
        Mass of one wheel, kg (wheels are ideal disks).
    Jx, Jy, Jz : float
        Principal moments of inertia of the body about its CG, kg m^2; x points in the
        driving direction, y along the axle, z up (at alpha = theta = 0).
    l : float
        Distance of the body's CG from the wheel axle, m.
    r : float
        Wheel radius, m.
    b : float
        Axle length (distance between the wheel centres), m.
    g : float, default 9.81
        Gravitational acceleration, m/s^2.
    tau_max : float or None, default None
        Actuator limit per wheel, N m; ``None`` means unlimited. Not used by
        :func:`dynamics`; the controller saturates its torques at this value.
    """

    m0: float
    mw: float
    Jx: float
    Jy: float
    Jz: float
    l: float
    r: float
    b: float
    g: float = 9.81
    tau_max: float | None = None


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
    return params.r / params.b * (s[..., 2] - s[..., 3])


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


@lru_cache(maxsize=64)
def model_constants(params: RobotParams) -> tuple[float, ...]:
    """Parameter combinations used by :func:`dynamics_core`, computed once per robot.

    Returns ``(r/b, 1/r, b/(2r), m0 l, Jx - Jz + m0 l^2, Jy + m0 l^2, m0 + 3 mw,
    m0 l g, Jx + m0 l^2, Jz, 3/4 mw b^2 + 1/2 mw r^2)``.
    """
    p = params
    ml = p.m0 * p.l
    return (
        p.r / p.b,
        1.0 / p.r,
        p.b / (2.0 * p.r),
        ml,
        p.Jx - p.Jz + ml * p.l,
        p.Jy + ml * p.l,
        p.m0 + 3.0 * p.mw,
        ml * p.g,
        p.Jx + ml * p.l,
        p.Jz,
        0.75 * p.mw * p.b**2 + 0.5 * p.mw * p.r**2,
    )


def dynamics_core(state, tau1: float, tau2: float, c: tuple[float, ...]) -> np.ndarray:
    """:func:`dynamics` on plain floats with :func:`model_constants` ``c`` (fast path)."""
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


def kinetic_energy(state: np.ndarray, params: RobotParams) -> float:
    """Kinetic energy on the constraint manifold, eq. (6) with omega1 = omega2 = 0, J."""
    p = params
    alpha, w3, w4, w5 = state[4], state[5], state[6], state[7]
    return (
        0.5 * (p.Jy + p.m0 * p.l**2) * w3 * w3
        + 0.5 * (p.m0 + 3.0 * p.mw) * w4 * w4
        + 0.5 * J5(alpha, p) * w5 * w5
        + p.m0 * p.l * w3 * w4 * math.cos(alpha)
    )


def potential_energy(state: np.ndarray, params: RobotParams) -> float:
    """Potential energy ``U = +m0 l g cos(alpha)`` (eq. 8, sign corrected), J.

    The CG sits above the axle, so upright (alpha = 0) is the unstable maximum.
    """
    return params.m0 * params.l * params.g * math.cos(state[4])


def energy(state: np.ndarray, params: RobotParams) -> float:
    """Total mechanical energy T + U, J (conserved for zero wheel torque)."""
    return kinetic_energy(state, params) + potential_energy(state, params)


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
    xd, yd, ph1d, ph2d, ad = dstate[0], dstate[1], dstate[2], dstate[3], dstate[4]
    w0 = p.b * state[7] - p.r * (ph1d - ph2d)
    w1 = xd * math.sin(theta) - yd * math.cos(theta)
    w2 = p.r * ad + 0.5 * p.r * (ph1d + ph2d) - (xd * math.cos(theta) + yd * math.sin(theta))
    return np.array([w0, w1, w2])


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
