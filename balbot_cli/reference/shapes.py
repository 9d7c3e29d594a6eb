"""Closed-form references: circle, straight line and figure eight (lemniscate of Gerono)."""

from __future__ import annotations

import math

from .base import KinSample, Reference

__all__ = ["circle_reference", "figure8_reference", "line_reference"]


def circle_reference(center: tuple[float, float], radius: float, speed: float) -> Reference:
    """Circle of ``radius`` (m) about ``center`` (m) at path speed ``speed`` (m/s).

    Starts at ``center - (0, radius)`` heading +x for ``speed > 0`` (counter-clockwise);
    a negative speed runs clockwise, heading -x at the start.
    """
    cx, cy = center
    om = speed / radius  # rad/s

    def kin(t: float) -> KinSample:
        s, c = math.sin(om * t), math.cos(om * t)
        return (
            cx + radius * s,
            cy - radius * c,
            radius * om * c,
            radius * om * s,
            -radius * om**2 * s,
            radius * om**2 * c,
            -radius * om**3 * c,
            -radius * om**3 * s,
        )

    return Reference(kin)


def line_reference(start: tuple[float, float], heading: float, speed: float) -> Reference:
    """Straight line from ``start`` (m, at t = 0) in direction ``heading`` (rad) at ``speed`` (m/s)."""
    ux, uy = math.cos(heading), math.sin(heading)
    vx, vy = speed * ux, speed * uy
    x0, y0 = start

    def kin(t: float) -> KinSample:
        return x0 + vx * t, y0 + vy * t, vx, vy, 0.0, 0.0, 0.0, 0.0

    return Reference(kin)


def figure8_reference(center: tuple[float, float], size: float, period: float) -> Reference:
    """Lemniscate of Gerono ``x = a sin(w t)``, ``y = a/2 sin(2 w t)``, ``w = 2 pi / period``.

    ``size`` is the half-width a (m); the curve starts at ``center`` heading 45 degrees
    and never comes to rest (x' and y' do not vanish together).
    """
    cx, cy = center
    a = size
    w = 2.0 * math.pi / period

    def kin(t: float) -> KinSample:
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        return (
            cx + a * s1,
            cy + 0.5 * a * s2,
            a * w * c1,
            a * w * c2,
            -a * w * w * s1,
            -2.0 * a * w * w * s2,
            -a * w**3 * c1,
            -4.0 * a * w**3 * c2,
        )

    return Reference(kin)
