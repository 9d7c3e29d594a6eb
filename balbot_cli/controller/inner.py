"""The inner loop of section 3.2: the yaw law (26)-(30) and the tilt/velocity law (32).

The yaw law with the corrected factor 2r/b (``docs/errata.md``, item 3)::

    w  = [theta''_d] - k (theta' - theta'_d)                                    (29)
    u1 = 2r/b (J5 w + (Jx - Jz + m0 l^2) alpha' theta' sin(2 alpha) + m0 l v theta' sin(alpha))

makes theta'' = w exactly, and the tilt/velocity law (32), in its expanded form
(the underbraced form has the wrong sign on k20, ``docs/errata.md``, item 6)::

    u2 = -k11 alpha' - k10 alpha + k20 (v_d - v)

is mapped to wheel torques by tau1 = (u2 + u1)/2, tau2 = (u2 - u1)/2 (eq. 26), each
saturated at ``tau_max`` when the robot has one.

Optional, not the paper's (``[controller.inner] acceleration_feedforward = true``): the
tilt law regulates to the reference state instead of upright,

    u2 = u_r - k11 (alpha' - alpha_r') - k10 (alpha - alpha_r) + k20 (v_d - v)

where alpha_r and u_r are the lean and torque that hold the reference's tangential
acceleration v_r' at its yaw rate theta_r' (eq. 12 with a constant lean, to first order
in alpha; :class:`~balbot_cli.controller.gains.AccelerationFeedforward`)::

    alpha_r = n v_r' / D,   D = m0 l g + q theta_r'^2,   u_r = r (m0 + 3 mw) v_r' - r m0 l theta_r'^2 alpha_r

with alpha_r' its time derivative (from v_r'' and theta_r''). It is a function of time
only (of the reference, not of the state): the closed loop's linearisation about any
motion, hence its eigenvalues and margins, is that of eq. (32). On a straight reference
and the linear model (31), (alpha_r, alpha_r', v_r) with u_r is an exact solution
whenever the speed is quadratic in time, which the paper's law lags by a multiple of
v_r' (the tilt/velocity loop is of type 1 in v_d), and the along-track lag of eq. (25)
goes with it (``docs/tracking_lag.md``). D is kept at least m0 l g / 2 (a yaw rate that
cancelled the pendulum's stiffness would leave no quasi-static lean to feed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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
    ff_n: float
    """Acceleration feedforward: m0 l + r (m0 + 3 mw), kg m (0: no feedforward)."""
    ff_mlg: float
    """Acceleration feedforward: m0 l g, N m."""
    ff_q: float
    """Acceleration feedforward: Jx - Jz + m0 l^2 + r m0 l, kg m^2."""
    ff_rm: float
    """Acceleration feedforward: r (m0 + 3 mw), kg m."""
    ff_rml: float
    """Acceleration feedforward: r m0 l, kg m^2."""


@lru_cache(maxsize=64)
def inner_constants(law: ControlLaw) -> InnerConstants:
    """The :class:`InnerConstants` of a law, computed once per law."""
    p = law.robot
    g = law.gains
    ml = p.m0 * p.l
    ff = law.acceleration_ff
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
        ff_n=0.0 if ff is None else ff.n,
        ff_mlg=0.0 if ff is None else ff.mlg,
        ff_q=0.0 if ff is None else ff.q,
        ff_rm=0.0 if ff is None else ff.rm,
        ff_rml=0.0 if ff is None else ff.rml,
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
    ref_raw: Sequence[float],
) -> tuple[float, float, float, float, float, float, float, bool]:
    """Inner loop on plain floats with :func:`inner_constants` ``c``.

    ``ref_raw`` is the reference at this instant (:meth:`balbot_cli.reference.Reference.raw`);
    only the acceleration feedforward reads it (theta_r', theta_r'', v_r', v_r''), as
    :meth:`~balbot_cli.controller.gains.AccelerationFeedforward.torque` does. Returns
    ``(tau1, tau2, tau1_raw, tau2_raw, u1, u2, w, saturated)``.
    """
    k, feedforward, two_r_b, ml, jxz, jx_ml2, jz, j5w, k10, k11, k20, lim, ff_n, ff_mlg, ff_q, ff_rm, ff_rml = c
    w = -k * (theta_dot - theta_dot_d)
    if feedforward:
        w += theta_ddot_d
    sa, ca = math.sin(alpha), math.cos(alpha)
    j5 = jx_ml2 * sa * sa + jz * ca * ca + j5w
    # yaw, eqs. (27)-(29), corrected factor 2r/b
    u1 = two_r_b * (j5 * w + jxz * alpha_dot * theta_dot * 2.0 * sa * ca + ml * v * theta_dot * sa)
    # tilt/velocity, eq. (32)
    u2 = -k11 * alpha_dot - k10 * alpha + k20 * (v_d - v)
    if ff_n != 0.0:  # the reference-state feedforward; skipped for the paper's law (32)
        thd_r, thdd_r, a_r, j_r = ref_raw[6], ref_raw[7], ref_raw[8], ref_raw[9]
        d = ff_mlg + ff_q * thd_r * thd_r
        d_dot = 2.0 * ff_q * thd_r * thdd_r
        if d < 0.5 * ff_mlg:
            d, d_dot = 0.5 * ff_mlg, 0.0
        alpha_r = ff_n * a_r / d
        alpha_r_dot = ff_n * (j_r * d - a_r * d_dot) / (d * d)
        u2 += ff_rm * a_r - ff_rml * thd_r * thd_r * alpha_r + k10 * alpha_r + k11 * alpha_r_dot
    raw1 = 0.5 * (u2 + u1)
    raw2 = 0.5 * (u2 - u1)
    if lim is not None and (abs(raw1) > lim or abs(raw2) > lim):
        return min(max(raw1, -lim), lim), min(max(raw2, -lim), lim), raw1, raw2, u1, u2, w, True
    return raw1, raw2, raw1, raw2, u1, u2, w, False
