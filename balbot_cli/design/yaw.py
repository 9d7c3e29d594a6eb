"""The yaw loop's single pole, eq. (30): theta'' - theta''_d + k (theta' - theta'_d) = 0."""

from __future__ import annotations

from ..errors import DesignError

__all__ = ["yaw_gain", "yaw_pole"]


def yaw_pole(k: float) -> float:
    """Pole of the yaw-rate error dynamics of eq. (30) for gain k (1/s): ``-k``."""
    return -float(k)


def yaw_gain(pole: float) -> float:
    """Gain k of eq. (29) for a wanted (real, negative) yaw pole, 1/s."""
    if not pole < 0:
        raise DesignError(f"yaw pole {pole:g} must be negative (the yaw loop has the single pole -k)")
    return -float(pole)
