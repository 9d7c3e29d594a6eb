"""The outer (kinematic tracking) loop of section 3.1, eqs. (14)-(25).

From the robot's pose (x, y, theta) and the reference::

    d_v = (x_r - x) cos(theta) + (y_r - y) sin(theta)        (22)
    d_n = (x - x_r) sin(theta) + (y_r - y) cos(theta)        (22)
    w1 = 2/pi atan(d / d0),  w2 = 1 - w1                     (24)
    e1 = w1 sgn(d_v) d,  e2 = w1 sin(delta) = w1 d_n / d,  e3 = w2 wrap(theta_r - theta)   (23)
    v_d = v_r + a1 e1 [+ a0 d_v],  theta'_d = theta_r' + a2 e2 + a3 e3  (25)

The bracketed along-track term (gain ``a0``, 1/s, as in Kanayama's tracking law) is not
the paper's: with ``a0 = 0`` (the default) it is skipped and the law is exactly eq. (25).

``sin(delta) = d_n / d`` (eq. 18), and ``delta - delta_r`` is computed as the wrapped
``theta_r - theta`` (equal, as the paper notes after eq. 24), so nothing is singular at
d = 0: e2 is evaluated as ``(w1(d)/d) d_n`` with the smooth limit ``2/(pi d0)``.
sgn(0) = +1 (``docs/errata.md``).

The feed-forward theta''_d is the exact time derivative of theta'_d along the motion
(theta_r'' plus a2 e2' + a3 e3', with e2', e3' from the robot's velocities). The
along-track term changes v_d only: theta'_d does not depend on it, so neither does
theta''_d, and the inner law (32) uses v_d itself, not its derivative.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..reference import RefSample
from .gains import OuterLoop

__all__ = ["OuterOutput", "outer_core", "outer_loop", "wrap_angle"]

_TWO_OVER_PI = 2.0 / math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle difference to [-pi, pi), rad."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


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


def outer_core(
    x: float,
    y: float,
    theta: float,
    v: float,
    theta_dot: float,
    ref_raw: Sequence[float],
    a1: float,
    a2: float,
    a3: float,
    d0: float,
    a0: float,
    sgn_dv: float | None,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Outer tracking law on plain floats (the fast path of :func:`outer_loop`).

    ``ref_raw`` is :meth:`balbot_cli.reference.Reference.raw` output, in the order of
    :data:`balbot_cli.reference.REF_FIELDS`; ``a0`` is the along-track gain (1/s, 0 for
    the paper's law). Returns
    ``(d, d_v, d_n, e1, e2, e3, v_d, theta_dot_d, theta_ddot_d)``.
    """
    px, py, vxr, vyr, speed, th_r, thd_r, thdd_r = ref_raw[:8]  # the speed's rates are the inner law's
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
    if a0 != 0.0:  # skipped for the paper's law: v_d stays bit for bit eq. (25)
        v_d += a0 * d_v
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
        ref.speed_dot,
        ref.speed_ddot,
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
        Gains a1, a2, a3, d0 and the along-track gain a0.
    sgn_dv : float or None
        sgn(d_v) to use (+1 or -1). ``None`` evaluates eq. (24) with sgn(0) = +1; the
        simulator passes the sign of the current integration segment, so that the
        switch happens exactly at the located event.
    """
    o = outer
    return OuterOutput(*outer_core(x, y, theta, v, theta_dot, _ref_raw(ref), o.a1, o.a2, o.a3, o.d0, o.a0, sgn_dv))
