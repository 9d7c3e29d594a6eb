"""A reference through timed waypoints: moving pieces joined by stops.

Waypoints that repeat a place (two or more consecutive points within :data:`STOP_TOL`
of each other) mean *stop there*: between their times the reference is exactly at
rest. Between stops the path is a cubic spline in time (C2: continuous velocity and
acceleration, piecewise-constant jerk, as the feed-forward of theta_r'' needs) with zero
velocity where it meets a stop, so a stop never makes the path overshoot and come back.
Where it has no stop to meet (the path's first and last point) the spline end is
not-a-knot (natural when the piece has fewer than four points).

At a stop the acceleration jumps from the braking value to zero, so theta_r' and the
feed-forward theta''_d take a bounded step there (no impulse): the yaw torque steps, the
tilt loop is untouched (it sees v_d, which stays continuous).

While the reference waits, its heading turns smoothly (a quintic, zero rate and
acceleration at both ends) from the direction it arrived in to the direction it leaves
in, over the whole stop, with the matching theta_r' and theta_r''. A robot following it
stops, turns in place and leaves in the new direction; a reversal becomes a 180 degree
turn in place. A heading jump *without* a stop (the spline reverses or has a cusp
between stops) cannot be followed by a two-wheeled robot; :func:`waypoints_reference`
refuses it (:class:`WaypointError`), as it refuses a path faster than ``max_speed``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from .base import REST_SPEED, KinSample, Reference

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline

__all__ = [
    "HEADING_JUMP_DEG",
    "STOP_TOL",
    "WaypointError",
    "WaypointPath",
    "stop_heading",
    "waypoint_path",
    "waypoints_reference",
]

STOP_TOL = 1e-9
"""Consecutive waypoints closer than this (m) are the same place: a stop."""

HEADING_JUMP_DEG = 45.0
"""A heading change larger than this (degrees) between two neighbouring samples of a
moving piece (64 per waypoint interval) is a jump: a reversal or cusp."""

BC = Literal["not-a-knot", "natural"] | tuple[Literal[1], np.ndarray]
"""A boundary condition of scipy's CubicSpline at one end."""

_SAMPLES = 64
"""Samples per waypoint interval for the jump and speed checks."""


class WaypointError(ValueError):
    """Waypoints that describe a path a two-wheeled robot cannot follow."""


@dataclass(frozen=True)
class _Move:
    t0: float
    t1: float
    spline: CubicSpline


def _pieces(t: np.ndarray, xy: np.ndarray) -> list[tuple[str, int, int]]:
    """Split the waypoints into ('stop' | 'move', first index, last index) runs."""
    same = np.hypot(*np.diff(xy, axis=0).T) <= STOP_TOL
    out: list[tuple[str, int, int]] = []
    i = 0
    n = len(t)
    while i < n - 1:
        j = i
        while j < n - 1 and same[j] == same[i]:
            j += 1
        out.append(("stop" if same[i] else "move", i, j))
        i = j
    return out


def _direction(spline: CubicSpline, t: float, h: float, sign: float) -> float | None:
    """Heading of the spline's velocity just inside an end (``sign`` = +1: after t)."""
    for frac in (1e-6, 1e-4, 1e-2, 0.25):
        v = spline(t + sign * frac * h, 1)
        if math.hypot(float(v[0]), float(v[1])) > 1e3 * REST_SPEED:
            return math.atan2(float(v[1]), float(v[0]))
    return None


@dataclass(frozen=True)
class WaypointPath:
    """The waypoint reference as tables (what the single run and the batch kernel evaluate).

    Attributes
    ----------
    breaks : numpy.ndarray, shape (n,)
        The waypoint times, s.
    coeffs : numpy.ndarray, shape (4, n - 1, 2)
        Piecewise-cubic coefficients: on ``breaks[i] <= t < breaks[i + 1]`` (the last
        interval closed, and extended beyond both ends) ``(x, y) = sum_k coeffs[k, i]
        (t - breaks[i])^(3 - k)`` (m); a stop's intervals are constant.
    stops : numpy.ndarray, shape (m, 4)
        One row ``(t0, t1, theta_in, turn)`` per stop (s, s, rad, rad): the reference
        waits from t0 to t1 and turns its heading from theta_in by turn.
    grid, held : numpy.ndarray
        Heading (rad) of the last moving instant on a fine time grid, for an instant at
        rest outside a stop (a spline end with zero velocity).
    """

    breaks: np.ndarray
    coeffs: np.ndarray
    stops: np.ndarray
    grid: np.ndarray
    held: np.ndarray

    def kinematics(self, t: float) -> KinSample:
        """Position and its first three derivatives at t (the kernel's formula)."""
        n = len(self.breaks) - 1
        i = min(max(int(np.searchsorted(self.breaks, t, side="right")) - 1, 0), n - 1)
        dt = t - float(self.breaks[i])
        q0, q1, q2, q3 = (float(c) for c in self.coeffs[:, i, 0])
        r0, r1, r2, r3 = (float(c) for c in self.coeffs[:, i, 1])
        return (
            ((q0 * dt + q1) * dt + q2) * dt + q3,
            ((r0 * dt + r1) * dt + r2) * dt + r3,
            (3.0 * q0 * dt + 2.0 * q1) * dt + q2,
            (3.0 * r0 * dt + 2.0 * r1) * dt + r2,
            6.0 * q0 * dt + 2.0 * q1,
            6.0 * r0 * dt + 2.0 * r1,
            6.0 * q0,
            6.0 * r0,
        )

    def rest_heading(self, t: float) -> tuple[float, float, float]:
        """(theta_r, theta_r', theta_r'') where the reference is at rest at time t."""
        for t0, t1, theta_in, turn in self.stops.tolist():
            if t0 <= t <= t1:
                return stop_heading(t, t0, t1, theta_in, turn)
        i = min(max(int(np.searchsorted(self.grid, t, side="right")) - 1, 0), len(self.grid) - 1)
        return float(self.held[i]), 0.0, 0.0


def stop_heading(t: float, t0: float, t1: float, theta_in: float, turn: float) -> tuple[float, float, float]:
    """(theta, theta', theta'') of the turn in place during a stop: a quintic blend
    ``theta_in + turn s(u)``, ``s = 10u^3 - 15u^4 + 6u^5``, ``u = (t - t0)/(t1 - t0)``,
    with zero rate and acceleration at both ends (rad, rad/s, rad/s^2)."""
    if turn == 0.0 or t1 <= t0:
        return theta_in, 0.0, 0.0
    T = t1 - t0
    u = min(max((t - t0) / T, 0.0), 1.0)
    s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) * (1.0 - u)
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    a = theta_in + turn * s
    return math.atan2(math.sin(a), math.cos(a)), turn * ds / T, turn * dds / (T * T)


def waypoint_path(points: Sequence[Sequence[float]], *, max_speed: float = math.inf) -> WaypointPath:
    """The tables of the reference through timed waypoints ``(t, x, y)`` (s, m, m).

    Parameters
    ----------
    points : sequence of (t, x, y)
        At least two waypoints, t strictly increasing.
    max_speed : float
        Largest reference speed allowed, m/s.

    Raises
    ------
    WaypointError
        When the path between stops reverses or has a cusp (its heading jumps), or is
        faster than ``max_speed``; the message names the time.
    """
    from scipy.interpolate import CubicSpline  # here: only a config with waypoints pays its import

    arr = np.asarray(points, dtype=float)
    t_pts, xy = arr[:, 0], arr[:, 1:3]
    n = len(t_pts)
    pieces = _pieces(t_pts, xy)
    coeffs = np.zeros((4, n - 1, 2))
    moves: list[_Move] = []
    for kind, i, j in pieces:
        if kind != "move":
            coeffs[3, i:j, :] = xy[i]
            continue
        free: BC = "not-a-knot" if j - i + 1 >= 4 else "natural"
        clamped: BC = (1, np.zeros(2))
        start = clamped if i > 0 else free
        end = clamped if j < n - 1 else free
        if j - i + 1 == 2 and start == "natural" and end == "natural":
            start = end = "not-a-knot"  # two points, no stop: a straight line at constant speed
        spl = CubicSpline(t_pts[i : j + 1], xy[i : j + 1], axis=0, bc_type=(start, end))
        _check_piece(spl, t_pts[i : j + 1], max_speed)
        coeffs[:, i:j, :] = spl.c
        moves.append(_Move(float(t_pts[i]), float(t_pts[j]), spl))

    # headings in and out of each stop; a stop turns in place from one to the other
    stops: list[tuple[float, float, float, float]] = []
    for kind, i, j in pieces:
        if kind != "stop":
            continue
        before = next((m for m in moves if m.t1 == t_pts[i]), None)
        after = next((m for m in moves if m.t0 == t_pts[j]), None)
        th_in = _direction(before.spline, before.t1, before.t1 - before.t0, -1.0) if before else None
        th_out = _direction(after.spline, after.t0, after.t1 - after.t0, +1.0) if after else None
        if th_in is None and stops:
            th_in = stops[-1][2] + stops[-1][3]
        if th_in is None:
            th_in = th_out if th_out is not None else 0.0
        if th_out is None:
            th_out = th_in
        turn = (th_out - th_in + math.pi) % (2.0 * math.pi) - math.pi
        stops.append((float(t_pts[i]), float(t_pts[j]), th_in, turn))

    # held heading (last moving heading) on a fine grid, for instants at rest outside stops
    path = WaypointPath(breaks=t_pts.copy(), coeffs=coeffs, stops=np.zeros((0, 4)), grid=t_pts[:1], held=np.zeros(1))
    grid = np.linspace(t_pts[0], t_pts[-1], 20 * n + 1)
    vel = np.array([path.kinematics(float(t))[2:4] for t in grid])
    sp = np.hypot(vel[:, 0], vel[:, 1])
    hd = np.arctan2(vel[:, 1], vel[:, 0])
    held = np.zeros_like(hd)
    last = float(hd[np.argmax(sp > REST_SPEED)]) if np.any(sp > REST_SPEED) else 0.0
    for k in range(len(grid)):
        if sp[k] > REST_SPEED:
            last = float(hd[k])
        held[k] = last
    out = WaypointPath(
        breaks=t_pts.copy(), coeffs=coeffs, stops=np.array(stops, dtype=float).reshape(-1, 4), grid=grid, held=held
    )
    for a in (out.breaks, out.coeffs, out.stops, out.grid, out.held):
        a.setflags(write=False)
    return out


def waypoints_reference(points: Sequence[Sequence[float]], *, max_speed: float = math.inf) -> Reference:
    """Reference through timed waypoints ``(t, x, y)`` (s, m, m), with stops.

    See the module docstring; :func:`waypoint_path` builds the tables it evaluates.

    Raises
    ------
    WaypointError
        When the path between stops reverses or has a cusp, or is faster than
        ``max_speed`` (m/s).
    """
    path = waypoint_path(points, max_speed=max_speed)
    return Reference(path.kinematics, path.rest_heading)


def _check_piece(spl: CubicSpline, t_pts: np.ndarray, max_speed: float) -> None:
    """Refuse a moving piece whose heading jumps or whose speed exceeds ``max_speed``."""
    grid = np.concatenate(
        [np.linspace(a, b, _SAMPLES, endpoint=False) for a, b in itertools.pairwise(t_pts)] + [t_pts[-1:]]
    )
    v = spl(grid, 1)
    speed = np.hypot(v[:, 0], v[:, 1])
    k = int(np.argmax(speed))
    if speed[k] > max_speed:
        raise WaypointError(
            f"the path through the waypoints reaches {speed[k]:.4g} m/s at t = {grid[k]:.4g} s, "
            f"faster than {max_speed:g} m/s"
        )
    moving = speed > 1e3 * REST_SPEED * max(1.0, float(speed.max()))
    idx = np.flatnonzero(moving)
    if len(idx) < 2:
        return
    theta = np.arctan2(v[idx, 1], v[idx, 0])
    step = np.abs((np.diff(theta) + math.pi) % (2.0 * math.pi) - math.pi)
    bad = np.flatnonzero(step > math.radians(HEADING_JUMP_DEG))
    if len(bad):
        a, b = idx[bad[0]], idx[bad[0] + 1]
        slow = a + int(np.argmin(speed[a : b + 1]))
        raise WaypointError(
            f"the path reverses or has a cusp near t = {grid[slow]:.4g} s: its heading jumps by "
            f"{math.degrees(step[bad[0]]):.0f} deg between t = {grid[a]:.4g} s and {grid[b]:.4g} s (the speed drops "
            f"to {speed[slow]:.2g} m/s), which a two-wheeled robot cannot follow; to stop and turn there, repeat "
            "the waypoint at a later time (the robot then turns in place while the reference waits)"
        )
