"""The reference-state (acceleration) feedforward of the tilt law: its model constants.

Not the paper's; ``[controller.inner] acceleration_feedforward = true``. The constants are
those of eq. (12) for a robot on its reference with a constant lean alpha, to first order
in alpha (rows alpha and v; ``v' = v_r'``, ``theta' = theta_r'``)::

    m0 l v_r' = -u2 + (m0 l g + (Jx - Jz + m0 l^2) theta_r'^2) alpha
    (m0 + 3 mw) v_r' = u2 / r + m0 l theta_r'^2 alpha

solved for the lean and the torque::

    alpha_r = (m0 l + r (m0 + 3 mw)) v_r' / (m0 l g + (Jx - Jz + m0 l^2 + r m0 l) theta_r'^2)
    u_r = r (m0 + 3 mw) v_r' - r m0 l theta_r'^2 alpha_r

On a straight reference (theta_r' = 0) these are the steady state of eq. (31) at constant
acceleration. They are computed once, on the nominal robot, like the gains.
"""

from __future__ import annotations

from ..controller import AccelerationFeedforward
from ..model import RobotParams

__all__ = ["acceleration_feedforward"]


def acceleration_feedforward(robot: RobotParams) -> AccelerationFeedforward:
    """The :class:`~balbot_cli.controller.AccelerationFeedforward` of ``robot`` (see the module notes)."""
    p = robot
    ml = p.m0 * p.l
    m = p.m0 + 3.0 * p.mw
    return AccelerationFeedforward(
        n=ml + p.r * m,
        mlg=ml * p.g,
        q=p.Jx - p.Jz + ml * p.l + p.r * ml,
        rm=p.r * m,
        rml=p.r * ml,
    )
