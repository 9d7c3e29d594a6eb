"""Parameters of the cascade controller: the gains of each loop and their bundle.

These are the controller's own types (the config layer builds them, the design layer
computes :class:`InnerGains`); they import nothing but the robot's parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import RobotParams

__all__ = ["AccelerationFeedforward", "ControlLaw", "InnerGains", "OuterLoop", "YawLoop", "outer_law"]


@dataclass(frozen=True, kw_only=True)
class InnerGains:
    """Gains of the tilt/velocity law, eq. (32).

    Attributes
    ----------
    k10 : float
        Tilt gain, N m/rad.
    k11 : float
        Tilt-rate gain, N m s/rad.
    k20 : float
        Velocity-error gain, N m s/m.
    """

    k10: float
    k11: float
    k20: float

    def as_array(self) -> np.ndarray:
        """State-feedback row K with u2 = -K [alpha, alpha', v] + k20 v_d."""
        return np.array([self.k10, self.k11, self.k20])


@dataclass(frozen=True, kw_only=True)
class YawLoop:
    """Yaw-rate law of eq. (29).

    Attributes
    ----------
    k : float
        Yaw-rate error gain, 1/s (the yaw error pole is -k, eq. 30).
    feedforward : bool
        Feed theta''_d forward (the grey term of Fig. 5).
    """

    k: float
    feedforward: bool = True


@dataclass(frozen=True, kw_only=True)
class OuterLoop:
    """Kinematic tracking law, eqs. (23)-(25), with an optional along-track term.

    With ``a0 = 0`` (the default) this is exactly the paper's law. With ``a0 > 0`` the
    desired velocity gets the linear along-track feedback of Kanayama's tracking law,
    ``v_d = v_r + a1 e1 + a0 d_v``: without it the along-track error d_v has only the
    quadratic feedback ``e1 = w1(d) sgn(d_v) d`` and the linearised cascade has a zero
    eigenvalue; with it that eigenvalue moves to ``-a0 + O(a0^2)`` (the root near 0 of
    ``s p(s) + a0 q(s)``, :func:`balbot_cli.analysis.along_track_eigenvalues`).

    Attributes
    ----------
    a1 : float
        Gain from e1 to v_d, 1/s.
    a2 : float
        Gain from e2 to theta'_d, rad/s.
    a3 : float
        Gain from e3 to theta'_d, 1/s.
    d0 : float
        Distance scale of the weights w1, w2 of eq. (24), m.
    a0 : float, default 0
        Along-track gain from d_v (eq. 22) to v_d, 1/s; 0 is the paper's law.
    """

    a1: float
    a2: float
    a3: float
    d0: float
    a0: float = 0.0

    @property
    def law(self) -> str:
        """Which outer law is in use, in words (for reports): :func:`outer_law`."""
        return outer_law(self.a0)


def outer_law(a0: float) -> str:
    """Which outer law an along-track gain ``a0`` (1/s) gives, in words (for reports)."""
    if a0 == 0.0:
        return "the paper's, eqs. (23)-(25) (no linear feedback on the along-track error)"
    return f"eqs. (23)-(25) with the along-track term v_d += a0 d_v, a0 = {a0:g} 1/s (as in Kanayama's law)"


@dataclass(frozen=True, kw_only=True)
class AccelerationFeedforward:
    """The controller's model of the robot for the reference-state feedforward of the tilt law.

    Not the paper's (``[controller.inner] acceleration_feedforward = true``). The tilt
    law (:func:`balbot_cli.controller.inner.inner_core`, its module notes) regulates to
    the lean that holds the reference's tangential acceleration v_r' at its yaw rate
    theta_r' (eq. 12 with a constant lean, to first order in it), with its torque::

        alpha_r = n v_r' / D,   D = mlg + q theta_r'^2,   u_r = rm v_r' - rml theta_r'^2 alpha_r

    Built by :func:`balbot_cli.design.acceleration_feedforward` from the nominal robot
    (a robust sample keeps it, as it keeps the gains).

    Attributes
    ----------
    n : float
        m0 l + r (m0 + 3 mw), kg m.
    mlg : float
        m0 l g, N m.
    q : float
        Jx - Jz + m0 l^2 + r m0 l, kg m^2 (how a yaw rate changes the tilt stiffness).
    rm : float
        r (m0 + 3 mw), kg m (torque per unit acceleration).
    rml : float
        r m0 l, kg m^2 (centrifugal torque per unit lean and squared yaw rate).
    """

    n: float
    mlg: float
    q: float
    rm: float
    rml: float

    def reference_state(
        self, v_dot: float, v_ddot: float, theta_dot: float, theta_ddot: float
    ) -> tuple[float, float, float]:
        """``(alpha_r, alpha_r', u_r)``: the lean (rad), its rate (rad/s) and the torque u2 (N m).

        For the reference's v_r' (m/s^2), v_r'' (m/s^3), theta_r' (rad/s) and theta_r''
        (rad/s^2); ``D = mlg + q theta_r'^2`` is kept at least ``mlg / 2``.
        """
        d = self.mlg + self.q * theta_dot**2
        d_dot = 2.0 * self.q * theta_dot * theta_ddot
        if d < 0.5 * self.mlg:
            d, d_dot = 0.5 * self.mlg, 0.0
        alpha_r = self.n * v_dot / d
        alpha_r_dot = self.n * (v_ddot * d - v_dot * d_dot) / d**2
        return alpha_r, alpha_r_dot, self.rm * v_dot - self.rml * theta_dot**2 * alpha_r

    def torque(self, gains: InnerGains, v_dot: float, v_ddot: float, theta_dot: float, theta_ddot: float) -> float:
        """What the feedforward adds to u2 of eq. (32): ``u_r + k10 alpha_r + k11 alpha_r'``, N m."""
        alpha_r, alpha_r_dot, u_r = self.reference_state(v_dot, v_ddot, theta_dot, theta_ddot)
        return u_r + gains.k10 * alpha_r + gains.k11 * alpha_r_dot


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
        a1, a2, a3, d0 of eqs. (23)-(25) and the along-track gain a0.
    acceleration_ff : AccelerationFeedforward or None
        The reference-state feedforward of the tilt law (``None``, the default: the
        paper's law (32) exactly).
    """

    robot: RobotParams
    gains: InnerGains
    yaw: YawLoop
    outer: OuterLoop
    acceleration_ff: AccelerationFeedforward | None = None
