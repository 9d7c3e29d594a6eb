"""Closed-form references: circle, straight line and figure eight (lemniscate of Gerono).

Each closed form is one plain-float function ``kin(t, p) -> (x, y, vx, vy, ax, ay, jx,
jy)`` of the time and the kind's parameters ``p`` (a tuple or an array, in the order of
its spec's :meth:`~.specs.CircleSpec.params`): the single run calls it through a
:class:`~.base.Reference`, the compiled kernels compile it as it is, and the C
export's reference generators are tested against it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from .base import KinSample, Reference

Params = Sequence[float] | np.ndarray
"""A closed form's parameters: a tuple (the single run) or an array (the compiled kernels)."""

__all__ = ["circle_kin", "circle_reference", "figure8_kin", "figure8_reference", "line_kin", "line_reference"]


def circle_kin(t: float, p: Params) -> KinSample:
    """Circle ``p = (cx, cy, radius, speed)`` (m, m, m, m/s) at t: position and its first three
    derivatives. Starts at ``(cx, cy - radius)`` heading +x for ``speed > 0`` (counter-clockwise)."""
    cx, cy, radius, speed = p
    om = speed / radius  # rad/s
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


def line_kin(t: float, p: Params) -> KinSample:
    """Straight line ``p = (x0, y0, heading, speed)`` (m, m, rad, m/s) at t, through (x0, y0) at t = 0."""
    x0, y0, heading, speed = p
    ux, uy = math.cos(heading), math.sin(heading)
    vx, vy = speed * ux, speed * uy
    return x0 + vx * t, y0 + vy * t, vx, vy, 0.0, 0.0, 0.0, 0.0


def figure8_kin(t: float, p: Params) -> KinSample:
    """Lemniscate of Gerono ``p = (cx, cy, a, period)`` (m, m, m, s) at t:
    ``x = cx + a sin(w t)``, ``y = cy + a/2 sin(2 w t)``, ``w = 2 pi / period``."""
    cx, cy, a, period = p
    w = 2.0 * math.pi / period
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


def _of(kin: Callable[[float, Params], KinSample], p: tuple[float, ...]) -> Reference:
    return Reference(lambda t: kin(t, p))


def circle_reference(center: tuple[float, float], radius: float, speed: float) -> Reference:
    """Circle of ``radius`` (m) about ``center`` (m) at path speed ``speed`` (m/s) (:func:`circle_kin`).

    Starts at ``center - (0, radius)`` heading +x for ``speed > 0`` (counter-clockwise);
    a negative speed runs clockwise, heading -x at the start.
    """
    return _of(circle_kin, (float(center[0]), float(center[1]), float(radius), float(speed)))


def line_reference(start: tuple[float, float], heading: float, speed: float) -> Reference:
    """Straight line from ``start`` (m, at t = 0) in direction ``heading`` (rad) at ``speed``
    (m/s) (:func:`line_kin`)."""
    return _of(line_kin, (float(start[0]), float(start[1]), float(heading), float(speed)))


def figure8_reference(center: tuple[float, float], size: float, period: float) -> Reference:
    """Lemniscate of Gerono of half-width ``size`` (m) about ``center``, one loop per
    ``period`` s (:func:`figure8_kin`).

    The curve starts at ``center`` heading 45 degrees and never comes to rest (x' and y'
    do not vanish together).
    """
    return _of(figure8_kin, (float(center[0]), float(center[1]), float(size), float(period)))
