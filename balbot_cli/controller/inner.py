"""The inner loop of section 3.2: the yaw law (26)-(30) and the tilt/velocity law (32).

The yaw law with the corrected factor 2r/b (``docs/errata.md``, item 3)::

    w  = [theta''_d] - k (theta' - theta'_d)                                    (29)
    u1 = 2r/b (J5 w + (Jx - Jz + m0 l^2) alpha' theta' sin(2 alpha) + m0 l v theta' sin(alpha))

makes theta'' = w exactly, and the tilt/velocity law (32), in its expanded form
(the underbraced form has the wrong sign on k20, ``docs/errata.md``, item 6)::

    u2 = -k11 alpha' - k10 alpha + k20 (v_d - v)

is mapped to wheel torques by tau1 = (u2 + u1)/2, tau2 = (u2 - u1)/2 (eq. 26), each
saturated at ``tau_max`` when the robot has one.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

from .gains import ControlLaw

__all__ = ["InnerConstants", "inner_constants", "inner_core"]


class InnerConstants(NamedTuple):
    """Constants of :func:`inner_core` (a tuple: the fast path unpacks it in one step)."""

    k: float
    """Yaw-rate gain of eq. (29), 1/s."""
    feedforward: bool
    """Feed theta''_d forward."""
    two_r_b: float
    """2r/b, the corrected factor of eq. (27)."""
    ml: float
    """m0 l, kg m."""
    jxz: float
    """Jx - Jz + m0 l^2, kg m^2."""
    jx_ml2: float
    """Jx + m0 l^2, kg m^2."""
    jz: float
    """Jz, kg m^2."""
    j5w: float
    """3/4 mw b^2 + 1/2 mw r^2, kg m^2."""
    k10: float
    """Tilt gain, N m/rad."""
    k11: float
    """Tilt-rate gain, N m s/rad."""
    k20: float
    """Velocity-error gain, N m s/m."""
    lim: float | None
    """Torque limit per wheel, N m (``None``: unlimited)."""


@lru_cache(maxsize=64)
def inner_constants(law: ControlLaw) -> InnerConstants:
    """The :class:`InnerConstants` of a law, computed once per law."""
    p = law.robot
    g = law.gains
    ml = p.m0 * p.l
    return InnerConstants(
        k=law.yaw.k,
        feedforward=law.yaw.feedforward,
        two_r_b=2.0 * p.r / p.b,
        ml=ml,
        jxz=p.Jx - p.Jz + ml * p.l,
        jx_ml2=p.Jx + ml * p.l,
        jz=p.Jz,
        j5w=0.75 * p.mw * p.b * p.b + 0.5 * p.mw * p.r * p.r,
        k10=g.k10,
        k11=g.k11,
        k20=g.k20,
        lim=p.tau_max,
    )


def inner_core(
    alpha: float,
    alpha_dot: float,
    v: float,
    theta_dot: float,
    v_d: float,
    theta_dot_d: float,
    theta_ddot_d: float,
    c: InnerConstants,
) -> tuple[float, float, float, float, float, float, float, bool]:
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
