"""The judgement of an inner-loop design: gains, achieved poles, yaw pole, separation.

Typed inputs only (robot, gains or poles, outer gains, tracking speed); the pipeline
layer reads them from a config.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from ..controller import InnerGains, OuterLoop
from ..model import RobotParams
from .inner import Coefficients, characteristic_coefficients, check_gains, closed_loop_poles, inner_loop_gains
from .lqr import LqrWeights, lqr_design
from .separation import SEPARATION_FACTOR, Separation, time_scale_separation
from .yaw import yaw_pole

__all__ = ["DesignResult", "judge_design"]


@dataclass(frozen=True, kw_only=True)
class DesignResult:
    """An inner-loop design (SI units, 1/s for poles); ``balbot design`` shows it.

    Attributes
    ----------
    source : str
        Where the design comes from (the config's name), for messages.
    robot : RobotParams
        The robot it was designed for.
    requested : tuple of complex or None
        The poles that were placed (1/s); ``None`` when the gains were given or came
        from LQR.
    coefficients : Coefficients
        c0..c3, d1 of eq. (33).
    gains : InnerGains
        k10, k11, k20 of eq. (32).
    poles : tuple of complex
        The achieved closed-loop poles of eq. (33), 1/s.
    yaw_k : float
        Yaw gain of eq. (29), 1/s.
    yaw_pole : float
        -k, 1/s (eq. 30).
    separation : Separation
        Inner over outer decay rate.
    lqr : LqrWeights or None
        The LQR weights the gains were computed from (``None``: not LQR).
    lqr_residual : float or None
        Relative residual of the Riccati equation of that design.
    """

    source: str
    robot: RobotParams
    requested: tuple[complex, ...] | None
    coefficients: Coefficients
    gains: InnerGains
    poles: tuple[complex, ...]
    yaw_k: float
    yaw_pole: float
    separation: Separation
    lqr: LqrWeights | None = None
    lqr_residual: float | None = None

    @property
    def unstable(self) -> bool:
        """True when an achieved tilt/velocity pole has real part >= 0."""
        return any(z.real >= 0 for z in self.poles)


def judge_design(
    robot: RobotParams,
    *,
    gains: InnerGains | None = None,
    poles: Iterable[complex] | None = None,
    lqr: LqrWeights | None = None,
    yaw_k: float,
    outer: OuterLoop,
    v_r: float,
    source: str = "",
    required: float = SEPARATION_FACTOR,
) -> DesignResult:
    """Gains, achieved poles, yaw pole and time-scale separation of a design.

    Parameters
    ----------
    robot : RobotParams
        Robot.
    gains : InnerGains or None
        The gains to judge; give these or ``poles``.
    poles : iterable of complex or None
        Poles to place by eq. (39) (already checked by the caller; unstable ones are
        placed as given).
    lqr : LqrWeights or None
        LQR weights to compute the gains from (:func:`~balbot_cli.design.lqr_design`).
    yaw_k : float
        Yaw gain, 1/s.
    outer : OuterLoop
        Outer gains (for the outer rate).
    v_r : float
        Tracking speed the outer rate is judged at, m/s.
    source : str
        Name of the design's origin, for messages.
    required : float
        The time-scale separation wanted (:data:`~balbot_cli.design.SEPARATION_FACTOR`,
        or the config's ``min_time_scale_separation``).

    Raises
    ------
    DesignError
        When eq. (39) is singular for the robot, the pole set is malformed, the
        placement is not achieved (:func:`~balbot_cli.design.verify_placement`), the
        LQR weights give no stabilising Riccati solution, or the gains (given or from
        LQR) are not finite or give a pole faster than :data:`~balbot_cli.design.MAX_POLE_RATE`.
    """
    if sum(x is not None for x in (gains, poles, lqr)) != 1:
        raise ValueError("give exactly one of gains, poles and lqr")
    requested = None
    residual = None
    if lqr is not None:
        ld = lqr_design(robot, lqr)
        gains, residual = ld.gains, ld.residual
    if poles is not None:
        requested = tuple(complex(z) for z in poles)
        gains = inner_loop_gains(robot, requested, allow_unstable=True)
    else:
        assert gains is not None
        check_gains(robot, gains)
    achieved = tuple(complex(z) for z in closed_loop_poles(robot, gains))
    yp = yaw_pole(yaw_k)
    sep = time_scale_separation(robot, gains, yaw_k, outer, v_r, required=required)
    return DesignResult(
        source=source,
        robot=robot,
        requested=requested,
        coefficients=characteristic_coefficients(robot),
        gains=gains,
        poles=achieved,
        yaw_k=yaw_k,
        yaw_pole=yp,
        separation=sep,
        lqr=lqr,
        lqr_residual=residual,
    )
