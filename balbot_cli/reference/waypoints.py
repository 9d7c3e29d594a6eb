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

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .base import REST_SPEED, KinSample, Reference

__all__ = ["HEADING_JUMP_DEG", "STOP_TOL", "WaypointError", "waypoints_reference"]

STOP_TOL = 1e-9
"""Consecutive waypoints closer than this (m) are the same place: a stop."""

HEADING_JUMP_DEG = 45.0
"""A heading change larger than this (degrees) between two neighbouring samples of a
moving piece (64 per waypoint interval) is a jump: a reversal or cusp."""

_SAMPLES = 64
"""Samples per waypoint interval for the jump and speed checks."""


class WaypointError(ValueError):
    """Waypoints that describe a path a two-wheeled robot cannot follow."""


@dataclass(frozen=True)
class _Stop:
    t0: float
    t1: float
    pos: tuple[float, float]
    theta_in: float
    turn: float  # rad, wrapped to [-pi, pi)

    def heading(self, t: float) -> tuple[float, float, float]:
        """(theta, theta', theta'') of the turn in place (quintic blend)."""
        if self.turn == 0.0 or self.t1 <= self.t0:
            return self.theta_in, 0.0, 0.0
        T = self.t1 - self.t0
        u = min(max((t - self.t0) / T, 0.0), 1.0)
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        ds = 30.0 * u * u * (1.0 - u) ** 2
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
        return _wrap(self.theta_in + self.turn * s), self.turn * ds / T, self.turn * dds / (T * T)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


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


def _direction(spline, t: float, h: float, sign: float) -> float | None:
    """Heading of the spline's velocity just inside an end (``sign`` = +1: after t)."""
    for frac in (1e-6, 1e-4, 1e-2, 0.25):
        v = spline(t + sign * frac * h, 1)
        if math.hypot(v[0], v[1]) > 1e3 * REST_SPEED:
            return math.atan2(v[1], v[0])
    return None


def waypoints_reference(points: Sequence[Sequence[float]], *, max_speed: float = math.inf) -> Reference:
    """Reference through timed waypoints ``(t, x, y)`` (s, m, m), with stops.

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
    from scipy.interpolate import CubicSpline

    arr = np.asarray(points, dtype=float)
    t_pts, xy = arr[:, 0], arr[:, 1:3]
    n = len(t_pts)
    pieces = _pieces(t_pts, xy)
    splines: list[tuple[float, float, object]] = []  # (t0, t1, spline) of the moving pieces
    kinds: list[tuple[str, int, int]] = []
    for kind, i, j in pieces:
        kinds.append((kind, i, j))
        if kind != "move":
            continue
        free = "not-a-knot" if j - i + 1 >= 4 else "natural"
        clamped = (1, np.zeros(2))
        start = clamped if i > 0 else free
        end = clamped if j < n - 1 else free
        if j - i + 1 == 2 and start == "natural" and end == "natural":
            start = end = "not-a-knot"  # two points, no stop: a straight line at constant speed
        spl = CubicSpline(t_pts[i : j + 1], xy[i : j + 1], axis=0, bc_type=(start, end))
        _check_piece(spl, t_pts[i : j + 1], max_speed)
        splines.append((float(t_pts[i]), float(t_pts[j]), spl))

    # headings in and out of each stop; a stop turns in place from one to the other
    stops: list[_Stop] = []
    for kind, i, j in kinds:
        if kind != "stop":
            continue
        before = next((s for s in splines if s[1] == t_pts[i]), None)
        after = next((s for s in splines if s[0] == t_pts[j]), None)
        th_in = _direction(before[2], before[1], before[1] - before[0], -1.0) if before else None
        th_out = _direction(after[2], after[0], after[1] - after[0], +1.0) if after else None
        if th_in is None and stops:
            th_in = stops[-1].theta_in + stops[-1].turn
        if th_in is None:
            th_in = th_out if th_out is not None else 0.0
        if th_out is None:
            th_out = th_in
        turn = (th_out - th_in + math.pi) % (2.0 * math.pi) - math.pi
        stops.append(_Stop(float(t_pts[i]), float(t_pts[j]), (float(xy[i, 0]), float(xy[i, 1])), th_in, turn))

    # a piece list sorted by start time for lookup
    starts: list[float] = []
    items: list[object] = []
    for s in splines:
        starts.append(s[0])
        items.append(s)
    for s in stops:
        starts.append(s.t0)
        items.append(s)
    order = sorted(range(len(starts)), key=lambda q: (starts[q], isinstance(items[q], _Stop)))
    starts = [starts[q] for q in order]
    items = [items[q] for q in order]

    def piece(t: float) -> object:
        k = bisect.bisect_right(starts, t) - 1
        k = min(max(k, 0), len(items) - 1)
        # at a boundary between a moving piece and a stop, the stop wins (they agree there)
        if k > 0 and isinstance(items[k - 1], _Stop) and t <= items[k - 1].t1:
            return items[k - 1]
        return items[k]

    def kin(t: float) -> KinSample:
        p = piece(t)
        if isinstance(p, _Stop):
            return (p.pos[0], p.pos[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        spl = p[2]
        pos, v, a, j = spl(t), spl(t, 1), spl(t, 2), spl(t, 3)
        return (
            float(pos[0]),
            float(pos[1]),
            float(v[0]),
            float(v[1]),
            float(a[0]),
            float(a[1]),
            float(j[0]),
            float(j[1]),
        )

    def rest(t: float) -> tuple[float, float, float]:
        p = piece(t)
        if isinstance(p, _Stop):
            return p.heading(t)
        t0, t1, spl = p
        h = t1 - t0
        near_start = t - t0 < t1 - t
        th = _direction(spl, t0 if near_start else t1, h, 1.0 if near_start else -1.0)
        return (th if th is not None else 0.0), 0.0, 0.0

    return Reference(kin, rest)


def _check_piece(spl, t_pts: np.ndarray, max_speed: float) -> None:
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
