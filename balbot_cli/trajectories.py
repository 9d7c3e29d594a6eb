"""Reference trajectories P: t -> (x_r, y_r) with the derivatives the controller needs.

Each reference is a callable ``ref(t) -> RefSample``. Besides position, velocity,
acceleration and jerk it carries the reference heading and its first two derivatives,
eqs. (14)-(16) of the paper (and the time derivative of eq. 16, for the optional
feed-forward of theta''_d)::

    v_r      = |p_r'|                                       (14)
    theta_r  = atan2(y_r', x_r')                            (15), atan2 not arctan
    theta_r' = (x_r' y_r'' - x_r'' y_r') / v_r^2            (16)

A reference at rest (v_r = 0) has no heading of its own: it keeps the last heading it
had while moving (the waypoint reference precomputes that), and theta_r' = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import Scenario

__all__ = [
    "RefSample",
    "Reference",
    "circle_reference",
    "figure8_reference",
    "line_reference",
    "make_reference",
    "waypoints_reference",
]

REST_SPEED = 1e-9
"""Speeds below this (m/s) count as a reference at rest."""


@dataclass(frozen=True, slots=True)
class RefSample:
    """The reference and its derivatives at one time.

    Attributes
    ----------
    pos, vel, acc, jerk : numpy.ndarray, shape (2,)
        (x_r, y_r) in m and its first three time derivatives (m/s, m/s^2, m/s^3).
    theta : float
        Reference heading theta_r, rad in (-pi, pi] (eq. 15).
    theta_dot : float
        theta_r', rad/s (eq. 16).
    theta_ddot : float
        theta_r'', rad/s^2 (time derivative of eq. 16).
    speed : float
        v_r, m/s (eq. 14).
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray
    theta: float
    theta_dot: float
    theta_ddot: float
    speed: float


def _heading_terms(vx, vy, ax, ay, jx, jy, rest_heading):
    """(speed, theta_r, theta_r', theta_r'') from eqs. (14)-(16) and d/dt of (16)."""
    v2 = vx * vx + vy * vy
    speed = math.sqrt(v2)
    if speed < REST_SPEED:
        return speed, rest_heading, 0.0, 0.0
    num = vx * ay - ax * vy
    theta_dot = num / v2
    dnum = vx * jy - jx * vy
    dv2 = 2.0 * (vx * ax + vy * ay)
    return speed, math.atan2(vy, vx), theta_dot, (dnum * v2 - num * dv2) / (v2 * v2)


class Reference:
    """A reference trajectory: ``ref(t) -> RefSample``; ``ref.raw(t)`` is the fast path.

    Parameters
    ----------
    kinematics : callable
        ``t -> (x, y, vx, vy, ax, ay, jx, jy)``: position (m) and its first three time
        derivatives (m/s, m/s^2, m/s^3).
    rest_heading : callable or None
        ``t -> heading`` (rad) to use where the reference is at rest; default 0.
    """

    __slots__ = ("_kin", "_rest")

    def __init__(self, kinematics, rest_heading=None):
        self._kin = kinematics
        self._rest = rest_heading

    def raw(self, t: float) -> tuple[float, ...]:
        """``(x_r, y_r, vx_r, vy_r, v_r, theta_r, theta_r_dot, theta_r_ddot)`` at t (SI, rad)."""
        px, py, vx, vy, ax, ay, jx, jy = self._kin(t)
        rest = self._rest(t) if self._rest is not None else 0.0
        speed, th, thd, thdd = _heading_terms(vx, vy, ax, ay, jx, jy, rest)
        return px, py, vx, vy, speed, th, thd, thdd

    def __call__(self, t: float) -> RefSample:
        px, py, vx, vy, ax, ay, jx, jy = (float(c) for c in self._kin(t))
        rest = self._rest(t) if self._rest is not None else 0.0
        speed, th, thd, thdd = _heading_terms(vx, vy, ax, ay, jx, jy, rest)
        return RefSample(
            pos=np.array([px, py]),
            vel=np.array([vx, vy]),
            acc=np.array([ax, ay]),
            jerk=np.array([jx, jy]),
            theta=th,
            theta_dot=thd,
            theta_ddot=thdd,
            speed=speed,
        )


def circle_reference(center: tuple[float, float], radius: float, speed: float) -> Reference:
    """Circle of ``radius`` (m) about ``center`` (m) at path speed ``speed`` (m/s).

    Starts at ``center - (0, radius)`` heading +x for ``speed > 0`` (counter-clockwise);
    a negative speed runs clockwise, heading -x at the start.
    """
    cx, cy = center
    om = speed / radius  # rad/s

    def kin(t: float):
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

    def kin(t: float):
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

    def kin(t: float):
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


def waypoints_reference(points) -> Reference:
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

    def kin(t: float):
        p, v, a, j = spline(t), d1(t), d2(t), d3(t)
        return (float(p[0]), float(p[1]), float(v[0]), float(v[1]), float(a[0]), float(a[1]), float(j[0]), float(j[1]))

    def rest(t: float) -> float:
        i = int(np.clip(np.searchsorted(grid, t, side="right") - 1, 0, len(grid) - 1))
        return float(held[i])

    return Reference(kin, rest)


def make_reference(scenario: Scenario) -> Reference:
    """The reference trajectory of a configured scenario."""
    kind = scenario.reference
    o = dict(scenario.options)
    if kind == "circle":
        return circle_reference(o["center"], o["radius"], o["speed"])
    if kind == "line":
        return line_reference(o["start"], o["heading"], o["speed"])
    if kind == "figure8":
        return figure8_reference(o["center"], o["size"], o["period"])
    if kind == "waypoints":
        return waypoints_reference(o["points"])
    raise ValueError(f"unknown reference kind {kind!r}")  # config validation prevents this
