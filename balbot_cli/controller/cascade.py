"""The whole cascade at one instant: outer loop, then the inner loop, then torques.

:func:`control_torques` is the readable form of the law (named signals in a
:class:`ControlOutput`); the simulators use the same functions on plain floats
(:func:`~balbot_cli.controller.outer.outer_core`,
:func:`~balbot_cli.controller.inner.inner_core`), and a test checks the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..reference import RefSample
from .gains import ControlLaw
from .inner import inner_constants, inner_core
from .outer import OuterOutput, _ref_raw, outer_loop

__all__ = ["ControlOutput", "control_torques"]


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
        alpha, w3, v, w5, out.v_d, out.theta_dot_d, out.theta_ddot_d, inner_constants(law), _ref_raw(ref)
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
