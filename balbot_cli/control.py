"""The cascade controller of section 3: outer tracking loop and inner loop.

Outer loop (eqs. 17-25), from the robot's pose (x, y, theta) and the reference::

    d_v = (x_r - x) cos(theta) + (y_r - y) sin(theta)        (22)
    d_n = (x - x_r) sin(theta) + (y_r - y) cos(theta)        (22)
    w1 = 2/pi atan(d / d0),  w2 = 1 - w1                     (24)
    e1 = w1 sgn(d_v) d,  e2 = w1 sin(delta) = w1 d_n / d,  e3 = w2 wrap(theta_r - theta)   (23)
    v_d = v_r + a1 e1,  theta'_d = theta_r' + a2 e2 + a3 e3  (25)

``sin(delta) = d_n / d`` (eq. 18), and ``delta - delta_r`` is computed as the wrapped
``theta_r - theta`` (equal, as the paper notes after eq. 24), so nothing is singular at
d = 0: e2 is evaluated as ``(w1(d)/d) d_n`` with the smooth limit ``2/(pi d0)``.
sgn(0) = +1.

Inner loop: the yaw law of eqs. (27)-(29) with the corrected factor 2r/b (ERRATA 3)::

    w  = [theta''_d] - k (theta' - theta'_d)                                    (29)
    u1 = 2r/b (J5 w + (Jx - Jz + m0 l^2) alpha' theta' sin(2 alpha) + m0 l v theta' sin(alpha))

which makes theta'' = w exactly, and the tilt/velocity law (32)::

    u2 = -k11 alpha' - k10 alpha + k20 (v_d - v)

mapped to wheel torques by tau1 = (u2 + u1)/2, tau2 = (u2 - u1)/2 (eq. 26), each
saturated at ``tau_max`` when the robot has one.

The feed-forward theta''_d is the exact time derivative of theta'_d along the motion
(theta_r'' plus a2 e2' + a3 e3', with e2', e3' from the robot's velocities).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .config import Config, OuterLoop, YawLoop
from .design import InnerGains
from .model import RobotParams
from .trajectories import RefSample

__all__ = [
    "ControlLaw",
    "ControlOutput",
    "control_torques",
    "law_from_config",
    "outer_loop",
    "wrap_angle",
]

_TWO_OVER_PI = 2.0 / math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle difference to [-pi, pi), rad."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, kw_only=True)
class ControlLaw:
    """Everything the cascade controller needs.

    Attributes
    ----------
    robot : RobotParams
        The robot (for the linearising yaw law and the torque limit).
    gains : InnerGains
        k10, k11, k20 of eq. (32).
    yaw : YawLoop
        k of eq. (29) and the feed-forward switch.
    outer : OuterLoop
        a1, a2, a3, d0 of eqs. (23)-(25).
    """

    robot: RobotParams
    gains: InnerGains
    yaw: YawLoop
    outer: OuterLoop


def law_from_config(config: Config) -> ControlLaw:
    """The control law of a config (gains resolved from poles where given)."""
    from .pipeline import resolve_gains

    return ControlLaw(
        robot=config.robot,
        gains=resolve_gains(config),
        yaw=config.controller.yaw,
        outer=config.controller.outer,
    )


@dataclass(frozen=True, slots=True)
class OuterOutput:
    """Outer-loop signals (SI units, rad)."""

    d: float
    d_v: float
    d_n: float
    e1: float
    e2: float
    e3: float
    v_d: float
    theta_dot_d: float
    theta_ddot_d: float


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """All controller signals at one instant.

    Attributes
    ----------
    tau : numpy.ndarray, shape (2,)
        Wheel torques after saturation, N m.
    tau_raw : numpy.ndarray, shape (2,)
        Wheel torques before saturation, N m.
    saturated : bool
        Whether any torque was clipped.
    u1, u2 : float
        Torque difference and sum of eq. (26) before saturation, N m.
    w : float
        Commanded yaw acceleration of eq. (29), rad/s^2.
    outer : OuterOutput
        Outer-loop signals.
    """

    tau: np.ndarray
    tau_raw: np.ndarray
    saturated: bool
    u1: float
    u2: float
    w: float
    outer: OuterOutput


def outer_core(x, y, theta, v, theta_dot, ref_raw, a1, a2, a3, d0, sgn_dv):
    """Outer tracking law on plain floats (the fast path of :func:`outer_loop`).

    ``ref_raw`` is :meth:`balbot_cli.trajectories.Reference.raw` output. Returns
    ``(d, d_v, d_n, e1, e2, e3, v_d, theta_dot_d, theta_ddot_d)``.
    """
    px, py, vxr, vyr, speed, th_r, thd_r, thdd_r = ref_raw
    st, ct = math.sin(theta), math.cos(theta)
    dx = px - x
    dy = py - y
    d_v = dx * ct + dy * st
    d_n = -dx * st + dy * ct
    d = math.hypot(dx, dy)
    q = d / d0
    atq = math.atan(q)
    w1 = _TWO_OVER_PI * atq
    w2 = 1.0 - w1
    if sgn_dv is None:
        sgn_dv = 1.0 if d_v >= 0.0 else -1.0
    # f(d) = w1(d)/d, smooth and even, f(0) = 2/(pi d0)
    f = _TWO_OVER_PI / d0 * (atq / q if q > 1e-6 else 1.0 - q * q / 3.0)
    dtheta = (th_r - theta + math.pi) % (2.0 * math.pi) - math.pi
    e1 = w1 * sgn_dv * d
    e2 = f * d_n
    e3 = w2 * dtheta
    v_d = speed + a1 * e1
    theta_dot_d = thd_r + a2 * e2 + a3 * e3

    # feed-forward: exact d/dt of theta_dot_d along the motion
    ddx = vxr - v * ct
    ddy = vyr - v * st
    # d/dt of the body-frame components (e_v' = theta' e_n, e_n' = -theta' e_v)
    dd_v = ddx * ct + ddy * st + theta_dot * d_n
    dd_n = -ddx * st + ddy * ct - theta_dot * d_v
    # g(d) = f'(d)/d, smooth: f'(d) = (2/pi/d0) (1/(1+q^2) - atan(q)/q) / d
    if q > 1e-4:
        g = _TWO_OVER_PI / d0 * (1.0 / (1.0 + q * q) - atq / q) / (d * d)
    else:
        g = _TWO_OVER_PI / d0**3 * (-2.0 / 3.0 + 0.8 * q * q)
    d_dd = d_v * dd_v + d_n * dd_n  # = d d'
    e2_dot = g * d_dd * d_n + f * dd_n
    w1_dot = _TWO_OVER_PI / d0 / (1.0 + q * q) * (d_dd / d if d > 0.0 else 0.0)
    e3_dot = -w1_dot * dtheta + w2 * (thd_r - theta_dot)
    theta_ddot_d = thdd_r + a2 * e2_dot + a3 * e3_dot
    return d, d_v, d_n, e1, e2, e3, v_d, theta_dot_d, theta_ddot_d


def _ref_raw(ref: RefSample) -> tuple[float, ...]:
    return (
        float(ref.pos[0]),
        float(ref.pos[1]),
        float(ref.vel[0]),
        float(ref.vel[1]),
        ref.speed,
        ref.theta,
        ref.theta_dot,
        ref.theta_ddot,
    )


def outer_loop(
    x: float,
    y: float,
    theta: float,
    v: float,
    theta_dot: float,
    ref: RefSample,
    outer: OuterLoop,
    sgn_dv: float | None = None,
) -> OuterOutput:
    """Outer tracking law, eqs. (17)-(25).

    Parameters
    ----------
    x, y, theta : float
        Robot pose (m, m, rad; theta unwrapped is fine).
    v, theta_dot : float
        Path velocity (m/s) and yaw rate (rad/s), used for the feed-forward term.
    ref : RefSample
        Reference at this instant.
    outer : OuterLoop
        Gains a1, a2, a3 and d0.
    sgn_dv : float or None
        sgn(d_v) to use (+1 or -1). ``None`` evaluates eq. (24) with sgn(0) = +1; the
        simulator passes the sign of the current integration segment, so that the
        switch happens exactly at the located event.
    """
    o = outer
    return OuterOutput(*outer_core(x, y, theta, v, theta_dot, _ref_raw(ref), o.a1, o.a2, o.a3, o.d0, sgn_dv))


@lru_cache(maxsize=64)
def inner_constants(law: ControlLaw) -> tuple:
    """Constants of :func:`inner_core`, computed once per law."""
    p = law.robot
    g = law.gains
    ml = p.m0 * p.l
    return (
        law.yaw.k,
        law.yaw.feedforward,
        2.0 * p.r / p.b,
        ml,
        p.Jx - p.Jz + ml * p.l,
        p.Jx + ml * p.l,
        p.Jz,
        0.75 * p.mw * p.b * p.b + 0.5 * p.mw * p.r * p.r,
        g.k10,
        g.k11,
        g.k20,
        p.tau_max,
    )


def inner_core(alpha, alpha_dot, v, theta_dot, v_d, theta_dot_d, theta_ddot_d, c):
    """Inner loop on plain floats with :func:`inner_constants` ``c``.

    Returns ``(tau1, tau2, tau1_raw, tau2_raw, u1, u2, w, saturated)``.
    """
    k, feedforward, two_r_b, ml, jxz, jx_ml2, jz, j5w, k10, k11, k20, lim = c
    w = -k * (theta_dot - theta_dot_d)
    if feedforward:
        w += theta_ddot_d
    sa, ca = math.sin(alpha), math.cos(alpha)
    j5 = jx_ml2 * sa * sa + jz * ca * ca + j5w
    # yaw, eqs. (27)-(29), corrected factor 2r/b
    u1 = two_r_b * (j5 * w + jxz * alpha_dot * theta_dot * 2.0 * sa * ca + ml * v * theta_dot * sa)
    # tilt/velocity, eq. (32)
    u2 = -k11 * alpha_dot - k10 * alpha + k20 * (v_d - v)
    raw1 = 0.5 * (u2 + u1)
    raw2 = 0.5 * (u2 - u1)
    if lim is not None and (abs(raw1) > lim or abs(raw2) > lim):
        return min(max(raw1, -lim), lim), min(max(raw2, -lim), lim), raw1, raw2, u1, u2, w, True
    return raw1, raw2, raw1, raw2, u1, u2, w, False


def control_torques(
    state: np.ndarray,
    ref: RefSample,
    law: ControlLaw,
    sgn_dv: float | None = None,
) -> ControlOutput:
    """Wheel torques of the complete cascade controller at one instant.

    Parameters
    ----------
    state : array_like, shape (8,)
        Robot state ``[x, y, phi1, phi2, alpha, omega3, omega4, omega5]``.
    ref : RefSample
        Reference at this instant.
    law : ControlLaw
        Gains and robot.
    sgn_dv : float or None
        Sign of d_v to use in eq. (23) (see :func:`outer_loop`).
    """
    p = law.robot
    x, y, phi1, phi2, alpha, w3, v, w5 = (float(c) for c in state)
    theta = p.r / p.b * (phi1 - phi2)
    out = outer_loop(x, y, theta, v, w5, ref, law.outer, sgn_dv)
    tau1, tau2, raw1, raw2, u1, u2, w, sat = inner_core(
        alpha, w3, v, w5, out.v_d, out.theta_dot_d, out.theta_ddot_d, inner_constants(law)
    )
    return ControlOutput(
        tau=np.array([tau1, tau2]),
        tau_raw=np.array([raw1, raw2]),
        saturated=sat,
        u1=u1,
        u2=u2,
        w=w,
        outer=out,
    )
