"""Physical parameters of the robot."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RobotParams"]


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
