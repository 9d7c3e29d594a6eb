"""A reference through timed waypoints: moving pieces joined by stops.

Waypoints that repeat a place (two or more consecutive points within :data:`STOP_TOL`
of each other) mean *stop there*: between their times the reference is exactly at
rest. Between stops the path is a cubic spline in time (C2: continuous velocity and
acceleration) with zero velocity where it meets a stop; its first and last point, where
it meets no stop, have not-a-knot ends (natural when the piece has fewer than four
points).

A stop is approached and left with continuous acceleration: the spline's interval next
to a stop is replaced by the quintic that matches the spline's position, velocity and
acceleration at the interval's other end and lands on the stop with zero velocity *and*
zero acceleration (an interval between two stops is the minimum-jerk profile). So the
reference's speed, its rate v_r' and the path's curvature are continuous everywhere,
and the acceleration feedforward of the tilt law sees no step at a stop. The jerk (and
with it theta_r'') steps at the knots; the simulations restart their integrators there
(:attr:`WaypointPath.breaks`).

Near a stop the speed goes to zero as the square of the time to the stop, and the
heading terms of eqs. (14)-(16), written with |p_r'|^2 in the denominator, would
cancel catastrophically. Each interval therefore also carries its velocity in factored
form ``p_r'(t) = g(t) w(t)`` with ``g = s_a^ka s_b^kb`` (``s_a``, ``s_b``: the time from
the interval's start and to its end; ``ka``, ``kb``: 2 next to a stop, else 0) and
``w`` a polynomial without those zeros; heading, heading rate and acceleration follow
from ``w`` alone (:func:`waypoint_raw`), well defined up to the stop itself.

While the reference waits, its heading turns smoothly (a quintic, zero rate and
acceleration at both ends) from the direction it arrived in to the direction it leaves
in, over the whole stop, with the matching theta_r' and theta_r''. A robot following it
stops, turns in place and leaves in the new direction; a reversal becomes a 180 degree
turn in place. A heading jump *without* a stop (the spline reverses or has a cusp
between stops) cannot be followed by a two-wheeled robot; :func:`waypoint_path`
refuses it (:class:`WaypointError`), as it refuses a path faster than ``max_speed``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .base import REST_SPEED, KinSample, Reference

__all__ = [
    "DEGREE",
    "HEADING_JUMP_DEG",
    "PACK_ORDERS",
    "PACK_WRED",
    "STOP_TOL",
    "WaypointError",
    "WaypointPath",
    "stop_heading",
    "waypoint_interval",
    "waypoint_packed_raw",
    "waypoint_path",
    "waypoint_raw",
    "waypoints_reference",
]

STOP_TOL = 1e-9
"""Consecutive waypoints closer than this (m) are the same place: a stop."""

HEADING_JUMP_DEG = 45.0
"""A heading change larger than this (degrees) between two neighbouring samples of a
moving piece (64 per waypoint interval) is a jump: a reversal or cusp."""

DEGREE = 5
"""Degree of the position polynomial of every interval (cubic ones have zero leading terms)."""

STOP_ORDER = 2
"""Order of the zero of the velocity where an interval meets a stop (zero velocity and acceleration)."""

PACK_WRED = DEGREE + 1
"""First row of ``wred`` in :meth:`WaypointPath.packed`'s table (rows 0..DEGREE: ``coeffs``)."""
PACK_ORDERS = 2 * DEGREE + 1
"""Row of ``orders`` in :meth:`WaypointPath.packed`'s table."""

BC = Literal["not-a-knot", "natural"] | tuple[Literal[1], np.ndarray]
"""A boundary condition of scipy's CubicSpline at one end."""

_SAMPLES = 64
"""Samples per waypoint interval for the jump and speed checks."""


class WaypointError(ValueError):
    """Waypoints that describe a path a two-wheeled robot cannot follow."""


def _horner(c: np.ndarray, i: int, axis: int, dt: float) -> tuple[float, float, float, float]:
    """Value and first three derivatives at ``dt`` of the polynomial ``c[:, i, axis]`` (highest power first)."""
    deg = c.shape[0] - 1
    p0 = p1 = p2 = p3 = 0.0
    for k in range(deg + 1):
        p3 = p3 * dt + p2
        p2 = p2 * dt + p1
        p1 = p1 * dt + p0
        p0 = p0 * dt + c[k, i, axis]
    return p0, p1, 2.0 * p2, 6.0 * p3


def _zero_factor(s: float, k: float, sign: float) -> tuple[float, float, float]:
    """``(f, f', f'')`` of ``f = s^k`` where ``ds/dt = sign`` (k = 0 or 2)."""
    if k == 0.0:
        return 1.0, 0.0, 0.0
    return s * s, 2.0 * sign * s, 2.0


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


def waypoint_interval(t: float, breaks: np.ndarray) -> int:
    """Index i of the interval ``breaks[i] <= t < breaks[i + 1]`` (the last one closed,
    and the end intervals extended beyond both ends)."""
    n = breaks.shape[0] - 1
    i = int(np.searchsorted(breaks, t, side="right")) - 1
    if i < 0:
        i = 0
    if i > n - 1:
        i = n - 1
    return i


def waypoint_raw(
    t: float,
    seg: int,
    breaks: np.ndarray,
    coeffs: np.ndarray,
    wred: np.ndarray,
    orders: np.ndarray,
    stops: np.ndarray,
    grid: np.ndarray,
    held: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """The waypoint reference at t on plain floats: the fields of :data:`~.base.REF_FIELDS`.

    The one formula the single run, the compiled kernels and the tests evaluate (numba
    compiles it as it is). ``seg`` is the interval to evaluate (its polynomial extended
    to t: an integrator that stops at every knot evaluates the interval it integrates,
    so its right-hand side stays smooth up to the knot); ``-1`` takes the interval
    containing t. The tables are those of :class:`WaypointPath`.

    With ``p_r' = g w`` (module notes) and ``|w| > 0``::

        v_r       = g |w|
        theta_r   = atan2(w_y, w_x)
        theta_r'  = (w x w') / |w|^2
        theta_r'' = (w x w'') / |w|^2 - 2 (w x w') (w . w') / |w|^4
        v_r'      = g' |w| + g (w . w') / |w|
        v_r''     = g'' |w| + 2 g' (w . w') / |w| + g ((|w'|^2 + w . w'') / |w| - (w . w')^2 / |w|^3)

    (eqs. 14-16 and their derivatives with the common factor g cancelled). Where the
    reference is at rest (a stop, ``w = 0``) the speed and its rates are 0 and the
    heading is the stop's turn in place (:func:`stop_heading`).
    """
    i = waypoint_interval(t, breaks) if seg < 0 else seg
    dt = t - breaks[i]
    h = breaks[i + 1] - breaks[i]
    px = _horner(coeffs, i, 0, dt)[0]
    py = _horner(coeffs, i, 1, dt)[0]
    wx, wx1, wx2, _ = _horner(wred, i, 0, dt)
    wy, wy1, wy2, _ = _horner(wred, i, 1, dt)
    fa, fa1, fa2 = _zero_factor(dt, orders[i, 0], 1.0)
    fb, fb1, fb2 = _zero_factor(h - dt, orders[i, 1], -1.0)
    g = fa * fb
    g1 = fa1 * fb + fa * fb1
    g2 = fa2 * fb + 2.0 * fa1 * fb1 + fa * fb2
    vx, vy = g * wx, g * wy
    ww = wx * wx + wy * wy
    if ww <= REST_SPEED * REST_SPEED:  # at rest: a stop's turn in place, else the held heading
        for k in range(stops.shape[0]):
            if stops[k, 0] <= t <= stops[k, 1]:
                th, thd, thdd = stop_heading(t, stops[k, 0], stops[k, 1], stops[k, 2], stops[k, 3])
                return px, py, 0.0, 0.0, 0.0, th, thd, thdd, 0.0, 0.0
        j = waypoint_interval(t, grid)
        return px, py, 0.0, 0.0, 0.0, held[j], 0.0, 0.0, 0.0, 0.0
    nw = math.sqrt(ww)
    cr1 = wx * wy1 - wy * wx1
    cr2 = wx * wy2 - wy * wx2
    dw = wx * wx1 + wy * wy1
    thd = cr1 / ww
    thdd = cr2 / ww - 2.0 * cr1 * dw / (ww * ww)
    v_dot = g1 * nw + g * dw / nw
    dd = wx1 * wx1 + wy1 * wy1 + wx * wx2 + wy * wy2
    v_ddot = g2 * nw + 2.0 * g1 * dw / nw + g * (dd / nw - dw * dw / (ww * nw))
    return px, py, vx, vy, g * nw, math.atan2(wy, wx), thd, thdd, v_dot, v_ddot


def waypoint_packed_raw(
    t: float, seg: int, stops: np.ndarray, breaks: np.ndarray, table: np.ndarray, grid: np.ndarray, held: np.ndarray
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """:func:`waypoint_raw` on the tables of :meth:`WaypointPath.packed` (the compiled kernels' form)."""
    m = int(stops[0])
    return waypoint_raw(
        t,
        seg,
        breaks,
        table[:PACK_WRED],
        table[PACK_WRED:PACK_ORDERS],
        table[PACK_ORDERS],
        stops[1 : 1 + 4 * m].reshape((m, 4)),
        grid,
        held,
    )


@dataclass(frozen=True)
class WaypointPath:
    """The waypoint reference as tables (what the single run and the compiled kernels evaluate).

    Attributes
    ----------
    breaks : numpy.ndarray, shape (n,)
        The waypoint times, s; the reference's derivatives of order 3 step only here.
    coeffs : numpy.ndarray, shape (DEGREE + 1, n - 1, 2)
        Piecewise-polynomial position: on ``breaks[i] <= t < breaks[i + 1]`` (the last
        interval closed, and extended beyond both ends) ``(x, y) = sum_k coeffs[k, i]
        (t - breaks[i])^(DEGREE - k)`` (m); a stop's intervals are constant.
    wred : numpy.ndarray, shape (DEGREE, n - 1, 2)
        The velocity's factor w without its zeros at stops (module notes), the same
        layout in ``t - breaks[i]`` (m/s^(1 + ka + kb)); 0 on a stop's intervals.
    orders : numpy.ndarray, shape (n - 1, 2)
        ``(ka, kb)``: order of the velocity's zero at each interval's start and end.
    stops : numpy.ndarray, shape (m, 4)
        One row ``(t0, t1, theta_in, turn)`` per stop (s, s, rad, rad): the reference
        waits from t0 to t1 and turns its heading from theta_in by turn.
    grid, held : numpy.ndarray
        Heading (rad) of the last moving instant on a fine time grid, for an instant at
        rest outside a stop (a free spline end that happens to have zero velocity).
    """

    breaks: np.ndarray
    coeffs: np.ndarray
    wred: np.ndarray
    orders: np.ndarray
    stops: np.ndarray
    grid: np.ndarray
    held: np.ndarray

    def tables(self) -> tuple[np.ndarray, ...]:
        """``(breaks, coeffs, wred, orders, stops, grid, held)``: :func:`waypoint_raw`'s tables."""
        return self.breaks, self.coeffs, self.wred, self.orders, self.stops, self.grid, self.held

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(stops, table, breaks)``: the stops as ``[m, t0, t1, theta_in, turn, ...]`` and
        ``coeffs``, ``wred`` and ``orders`` stacked on the first axis (rows 0..DEGREE,
        :data:`PACK_WRED`.., :data:`PACK_ORDERS`), as the compiled kernels take them
        (:func:`waypoint_packed_raw` unpacks them)."""
        stops = np.concatenate([[float(len(self.stops))], self.stops.ravel()])
        table = np.concatenate([self.coeffs, self.wred, self.orders[None, :, :]], axis=0)
        return stops, np.ascontiguousarray(table), np.ascontiguousarray(self.breaks)

    def raw(self, t: float, seg: int = -1) -> tuple[float, ...]:
        """:func:`waypoint_raw` at t (the fields of :data:`~.base.REF_FIELDS`)."""
        return waypoint_raw(t, seg, *self.tables())

    def kinematics(self, t: float) -> KinSample:
        """Position and its first three derivatives at t (m, m/s, m/s^2, m/s^3)."""
        i = waypoint_interval(t, self.breaks)
        dt = t - float(self.breaks[i])
        x = _horner(self.coeffs, i, 0, dt)
        y = _horner(self.coeffs, i, 1, dt)
        return x[0], y[0], x[1], y[1], x[2], y[2], x[3], y[3]


def _stop_piece(
    h: float, ka: int, kb: int, p0: np.ndarray, p1: np.ndarray, v_free: np.ndarray, a_free: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The quintic of an interval next to a stop, built in factored form.

    Its velocity is ``s^ka (h - s)^kb q(s)`` on ``s`` in [0, h] (so zero velocity and
    acceleration where ka or kb is 2), with ``q`` of degree ``4 - ka - kb`` fixed by the
    displacement ``p1 - p0`` and, at an end that meets no stop, the spline's velocity
    ``v_free`` and acceleration ``a_free`` there. Returns ``(coeffs, wred)``: the position's
    coefficients (shape (DEGREE + 1, 2)) and ``q``'s (shape (DEGREE, 2)), highest first.
    """
    base = np.convolve(np.eye(ka + 1)[ka], np.polynomial.polynomial.polypow([h, -1.0], kb))  # ascending
    m = DEGREE - 1 - ka - kb
    rows, rhs = [], [p1 - p0]
    for k in range(m + 1):
        rows.append(np.concatenate([np.zeros(k), base]))
    power = np.arange(len(rows[-1]))

    def value(c: np.ndarray, at: float, d: int) -> float:
        c = np.pad(c, (0, len(power) - len(c)))
        return float(np.polynomial.polynomial.polyval(at, np.polynomial.polynomial.polyder(c, d)))

    system = [[float(np.sum(np.pad(c, (0, len(power) - len(c))) * h ** (power + 1) / (power + 1))) for c in rows]]
    free_at = 0.0 if ka == 0 else h if kb == 0 else None
    if free_at is not None:
        system += [[value(c, free_at, 0) for c in rows], [value(c, free_at, 1) for c in rows]]
        rhs += [v_free, a_free]
    q = np.linalg.solve(np.array(system), np.vstack(rhs))  # ascending, shape (m + 1, 2)
    vel = np.stack([np.convolve(base, q[:, ax]) for ax in range(2)], axis=1)  # ascending, degree 4
    pos = np.vstack([p0, vel / np.arange(1, len(vel) + 1)[:, None]])
    coeffs = np.zeros((DEGREE + 1, 2))
    coeffs[DEGREE + 1 - len(pos) :] = pos[::-1]
    wred = np.zeros((DEGREE, 2))
    wred[DEGREE - len(q) :] = q[::-1]
    return coeffs, wred


def _speed_heading(path: WaypointPath, i: int, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Speed ``g |w|`` (m/s) and heading ``atan2(w)`` (rad) of interval i's formula at ``times``
    (vectorised; what the path checks and the held heading need of :func:`waypoint_raw`)."""
    dt = times - path.breaks[i]
    h = path.breaks[i + 1] - path.breaks[i]
    wx = np.polyval(path.wred[:, i, 0], dt)
    wy = np.polyval(path.wred[:, i, 1], dt)
    ka, kb = path.orders[i]
    g = dt**ka * (h - dt) ** kb
    return g * np.hypot(wx, wy), np.arctan2(wy, wx)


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
    coeffs = np.zeros((DEGREE + 1, n - 1, 2))
    wred = np.zeros((DEGREE, n - 1, 2))
    orders = np.zeros((n - 1, 2))
    pieces = _pieces(t_pts, xy)
    for kind, i, j in pieces:
        if kind != "move":
            coeffs[DEGREE, i:j, :] = xy[i]
            continue
        free: BC = "not-a-knot" if j - i + 1 >= 4 else "natural"
        clamped: BC = (1, np.zeros(2))
        start = clamped if i > 0 else free
        end = clamped if j < n - 1 else free
        if j - i + 1 == 2 and start == "natural" and end == "natural":
            start = end = "not-a-knot"  # two points, no stop: a straight line at constant speed
        spl = CubicSpline(t_pts[i : j + 1], xy[i : j + 1], axis=0, bc_type=(start, end))
        for k in range(i, j):
            h = float(t_pts[k + 1] - t_pts[k])
            ka = STOP_ORDER if (k == i and i > 0) else 0
            kb = STOP_ORDER if (k == j - 1 and j < n - 1) else 0
            if ka or kb:  # lands on / leaves a stop: zero velocity and acceleration there
                free = t_pts[k] if not ka else t_pts[k + 1]
                coeffs[:, k, :], wred[:, k, :] = _stop_piece(
                    h, ka, kb, xy[k], xy[k + 1], np.asarray(spl(free, 1)), np.asarray(spl(free, 2))
                )
            else:
                coeffs[:, k, :] = np.vstack([np.zeros((2, 2)), spl.c[:, k - i, :]])
                wred[DEGREE - 3 :, k, :] = spl.c[:3, k - i, :] * np.array([3.0, 2.0, 1.0])[:, None]
            orders[k] = (ka, kb)

    # headings in and out of each stop, from the reduced velocity at the stop's ends
    moving = [k for k in range(n - 1) if np.any(wred[:, k, :] != 0.0)]

    def heading_at(k: int, end: bool) -> float | None:
        if k not in moving:
            return None
        dt = float(t_pts[k + 1] - t_pts[k]) if end else 0.0
        wx = _horner(wred, k, 0, dt)[0]
        wy = _horner(wred, k, 1, dt)[0]
        return math.atan2(wy, wx) if math.hypot(wx, wy) > 0.0 else None

    stops: list[tuple[float, float, float, float]] = []
    for kind, i, j in pieces:
        if kind != "stop":
            continue
        th_in = heading_at(i - 1, True) if i > 0 else None
        th_out = heading_at(j, False) if j < n - 1 else None
        if th_in is None and stops:
            th_in = stops[-1][2] + stops[-1][3]
        if th_in is None:
            th_in = th_out if th_out is not None else 0.0
        if th_out is None:
            th_out = th_in
        turn = (th_out - th_in + math.pi) % (2.0 * math.pi) - math.pi
        stops.append((float(t_pts[i]), float(t_pts[j]), th_in, turn))
    stop_arr = np.array(stops, dtype=float).reshape(-1, 4)

    # held heading (last moving heading) on a fine grid, for instants at rest outside stops
    grid = np.linspace(t_pts[0], t_pts[-1], 20 * n + 1)
    probe = WaypointPath(t_pts, coeffs, wred, orders, stop_arr, grid[:1], np.zeros(1))
    seg = np.clip(np.searchsorted(t_pts, grid, side="right") - 1, 0, n - 2)
    sp = np.zeros(len(grid))
    hd = np.zeros(len(grid))
    for i in np.unique(seg):
        sel = seg == i
        sp[sel], hd[sel] = _speed_heading(probe, int(i), grid[sel])
    held = np.zeros_like(hd)
    last = float(hd[np.argmax(sp > REST_SPEED)]) if np.any(sp > REST_SPEED) else 0.0
    for k in range(len(grid)):
        if sp[k] > REST_SPEED:
            last = float(hd[k])
        held[k] = last
    out = WaypointPath(
        breaks=t_pts.copy(), coeffs=coeffs, wred=wred, orders=orders, stops=stop_arr, grid=grid, held=held
    )
    for a in out.tables():
        a.setflags(write=False)
    for kind, i, j in pieces:
        if kind == "move":
            _check_piece(out, t_pts[i : j + 1], max_speed)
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
    return Reference(path.kinematics, raw=path.raw, breaks=path.breaks)


def _check_piece(path: WaypointPath, t_pts: np.ndarray, max_speed: float) -> None:
    """Refuse a moving piece whose heading jumps or whose speed exceeds ``max_speed``."""
    first = waypoint_interval(float(t_pts[0]), path.breaks)
    parts = [_speed_heading(path, first + k, np.linspace(a, b, _SAMPLES, endpoint=False))
             for k, (a, b) in enumerate(itertools.pairwise(t_pts))]  # fmt: skip
    parts.append(_speed_heading(path, first + len(t_pts) - 2, t_pts[-1:]))
    grid = np.concatenate(
        [np.linspace(a, b, _SAMPLES, endpoint=False) for a, b in itertools.pairwise(t_pts)] + [t_pts[-1:]]
    )
    speed = np.concatenate([p[0] for p in parts])
    heading = np.concatenate([p[1] for p in parts])
    k = int(np.argmax(speed))
    if speed[k] > max_speed:
        raise WaypointError(
            f"the path through the waypoints reaches {speed[k]:.4g} m/s at t = {grid[k]:.4g} s, "
            f"faster than {max_speed:g} m/s"
        )
    moving = speed > 1e3 * REST_SPEED * max(1.0, float(speed.max()))
    moving[[0, -1]] |= speed[[0, -1]] == 0.0  # a stop's end: its heading is the landing's (w's) own
    idx = np.flatnonzero(moving)
    if len(idx) < 2:
        return
    theta = heading[idx]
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
