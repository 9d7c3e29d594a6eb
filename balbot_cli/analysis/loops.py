"""The robot's two loops: tilt/velocity broken at u2, yaw broken at u1.

* Tilt/velocity loop (:func:`tilt_loop`): the plant of eq. (31), states
  ``[alpha, alpha', v]``, input ``u2 = tau1 + tau2``, closed by the law of eq. (32),
  ``u2 = -k11 alpha' - k10 alpha + k20 (v_d - v)``. Broken at the plant input u2,
  ``L(s) = [k10, k11, k20] (sI - A)^-1 B``. Eq. (31) does not depend on the speed: the
  Taylor expansion of eq. (12) about alpha = alpha' = theta' = 0 is the same at every
  constant v, so the config's ``v0`` is only the operating point that is reported.
* Yaw loop (:func:`yaw_loop`): after the input-output linearisation of eq. (27) (with
  the corrected factor 2r/b) ``theta'' = w`` exactly; eq. (29) is ``w = -k theta'``
  plus reference terms. Broken at u1, the linearisation cancels ``b / (2 r J5)``, so the
  loop is ``L(s) = k / s`` (plant 1/s from w to theta', controller k).
"""

from __future__ import annotations

import numpy as np

from ..controller import InnerGains
from ..model import RobotParams, linearize
from .kernel import Loop

__all__ = ["tilt_gain_loop", "tilt_loop", "yaw_loop"]


def tilt_loop(params: RobotParams, gains: InnerGains) -> Loop:
    """The tilt/velocity loop of eqs. (31)-(32) broken at the plant input u2.

    Parameters
    ----------
    params : RobotParams
        Robot.
    gains : InnerGains
        k10 (N m/rad), k11 (N m s/rad), k20 (N m s/m) of eq. (32).

    Returns
    -------
    Loop
        ``L(s) = [k10, k11, k20] (sI - A)^-1 B`` with (A, B) of eq. (31); states
        ``[alpha, alpha', v]`` (rad, rad/s, m/s), input u2 in N m.
    """
    A, B = linearize(params)
    return Loop(
        name="tilt",
        description="tilt/velocity loop, eqs. (31)-(32), broken at the plant input u2 = tau1 + tau2",
        A=A,
        B=B,
        C=gains.as_array()[None, :],
    )


def tilt_gain_loop(params: RobotParams, gains: InnerGains, which: str) -> Loop:
    """The tilt loop seen by one gain alone, the other two closed.

    Scaling this loop by kappa scales only ``which`` (one of ``k10``, ``k11``,
    ``k20``): ``L_i = k_i e_i^T (sI - A + B K_others)^-1 B``.
    """
    names = ("k10", "k11", "k20")
    if which not in names:
        raise ValueError(f"which must be one of {names}, got {which!r}")
    A, B = linearize(params)
    K = gains.as_array()
    i = names.index(which)
    mask = np.zeros(3)
    mask[i] = 1.0
    return Loop(
        name=which,
        description=f"tilt loop with only {which} scaled (the other gains closed)",
        A=A - B @ (K * (1.0 - mask))[None, :],
        B=B,
        C=(K * mask)[None, :],
    )


def yaw_loop(k: float) -> Loop:
    """The yaw loop of eqs. (27)-(29) broken at u1: ``L(s) = k / s``.

    Parameters
    ----------
    k : float
        Yaw-rate gain of eq. (29), 1/s.

    Notes
    -----
    With the linearising law of eq. (27) (factor 2r/b) ``theta'' = w`` exactly, and
    eq. (29) feeds back ``w = -k theta'`` (plus reference terms, which do not enter the
    loop). The state is theta' (rad/s); u1 and w differ by the factor
    ``(2 r / b) J5`` that the plant's ``b / (2 r J5)`` cancels, so breaking at u1 or
    at w gives the same L.
    """
    return Loop(
        name="yaw",
        description="yaw-rate loop theta'' = w, eq. (29), broken at u1",
        A=np.zeros((1, 1)),
        B=np.ones((1, 1)),
        C=np.array([[float(k)]]),
    )
