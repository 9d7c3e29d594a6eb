"""A reference through timed waypoints (a spline in time)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .base import REST_SPEED, KinSample, Reference

__all__ = ["waypoints_reference"]


def waypoints_reference(points: Sequence[Sequence[float]]) -> Reference:
    """Cubic-spline reference through timed waypoints ``(t, x, y)`` (s, m, m).

    A not-a-knot cubic spline interpolates x(t) and y(t); velocity, acceleration and
    (piecewise constant) jerk are its derivatives. Where the spline is at rest, the
    heading of the last moving instant is kept.
    """
    from scipy.interpolate import CubicSpline

    arr = np.asarray(points, dtype=float)
    t_pts, xy = arr[:, 0], arr[:, 1:3]
    spline = CubicSpline(t_pts, xy, axis=0)
    d1, d2, d3 = spline.derivative(1), spline.derivative(2), spline.derivative(3)
    # heading held while at rest: precompute on a fine grid the last moving heading
    grid = np.linspace(t_pts[0], t_pts[-1], 20 * len(t_pts) + 1)
    vg = d1(grid)
    sp = np.hypot(vg[:, 0], vg[:, 1])
    hd = np.arctan2(vg[:, 1], vg[:, 0])
    held = np.zeros_like(hd)
    last = float(hd[np.argmax(sp > REST_SPEED)]) if np.any(sp > REST_SPEED) else 0.0
    for i in range(len(grid)):
        if sp[i] > REST_SPEED:
            last = float(hd[i])
        held[i] = last

    def kin(t: float) -> KinSample:
        p, v, a, j = spline(t), d1(t), d2(t), d3(t)
        return (float(p[0]), float(p[1]), float(v[0]), float(v[1]), float(a[0]), float(a[1]), float(j[0]), float(j[1]))

    def rest(t: float) -> float:
        i = int(np.clip(np.searchsorted(grid, t, side="right") - 1, 0, len(grid) - 1))
        return float(held[i])

    return Reference(kin, rest)
