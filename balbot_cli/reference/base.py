"""The reference trajectory P: t -> (x_r, y_r) with the derivatives the controller needs.

Each reference is a callable ``ref(t) -> RefSample``. Besides position, velocity,
acceleration and jerk it carries the reference heading and its first two derivatives,
eqs. (14)-(16) of the paper (and the time derivative of eq. 16, for the optional
feed-forward of theta''_d)::

    v_r      = |p_r'|                                       (14)
    theta_r  = atan2(y_r', x_r')                            (15), atan2 not arctan
    theta_r' = (x_r' y_r'' - x_r'' y_r') / v_r^2            (16)

and the first two derivatives of the speed (for the optional acceleration feedforward of
the tilt/velocity law, :func:`balbot_cli.controller.inner.inner_core`; not the
paper's)::

    v_r'  = (p_r' . p_r'') / v_r
    v_r'' = (|p_r''|^2 + p_r' . p_r''') / v_r - (p_r' . p_r'')^2 / v_r^3

A reference at rest (v_r = 0) has no heading of its own: it keeps the last heading it
had while moving, with theta_r' = 0, or (the waypoint reference at a stop) turns in
place towards the direction it leaves in, with its own theta_r' and theta_r''. The
waypoint reference evaluates itself (:func:`~.waypoints.waypoint_raw`): its speed goes
to zero at a stop, where these formulas would cancel catastrophically.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["REF_FIELDS", "REST_SPEED", "Kinematics", "RefSample", "Reference"]

REF_FIELDS: tuple[str, ...] = ("x", "y", "vx", "vy", "v", "theta", "theta_dot", "theta_ddot", "v_dot", "v_ddot")
"""Order of :meth:`Reference.raw`: position x_r, y_r (m), velocity (m/s), speed v_r
(m/s, eq. 14), heading theta_r (rad, eq. 15) and its first two derivatives (rad/s,
eq. 16; rad/s^2), and the speed's first two derivatives v_r' (m/s^2) and v_r'' (m/s^3).
The first eight are the fields, in the same order, of ``balbot_reference`` of the C
export (which has no acceleration feedforward)."""

KinSample = tuple[float, float, float, float, float, float, float, float]
"""``(x, y, vx, vy, ax, ay, jx, jy)`` at one time (m, m/s, m/s^2, m/s^3)."""

Kinematics = Callable[[float], KinSample]
"""``t -> (x, y, vx, vy, ax, ay, jx, jy)``: position (m) and its first three time
derivatives (m/s, m/s^2, m/s^3)."""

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
    speed_dot, speed_ddot : float
        v_r' (m/s^2) and v_r'' (m/s^3); 0 where the reference is at rest.
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray
    theta: float
    theta_dot: float
    theta_ddot: float
    speed: float
    speed_dot: float = 0.0
    speed_ddot: float = 0.0


def _heading_terms(
    vx: float, vy: float, ax: float, ay: float, jx: float, jy: float, rest_heading: float
) -> tuple[float, float, float, float]:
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


def _speed_rates(vx: float, vy: float, ax: float, ay: float, jx: float, jy: float) -> tuple[float, float]:
    """(v_r', v_r''): the first two time derivatives of the speed |p_r'| (0, 0 at rest)."""
    v2 = vx * vx + vy * vy
    speed = math.sqrt(v2)
    if speed < REST_SPEED:
        return 0.0, 0.0
    va = vx * ax + vy * ay
    v_dot = va / speed
    return v_dot, (ax * ax + ay * ay + vx * jx + vy * jy) / speed - va * va / (v2 * speed)


class Reference:
    """A reference trajectory: ``ref(t) -> RefSample``; ``ref.raw(t)`` is the fast path.

    Parameters
    ----------
    kinematics : callable
        ``t -> (x, y, vx, vy, ax, ay, jx, jy)``: position (m) and its first three time
        derivatives (m/s, m/s^2, m/s^3).
    rest_heading : callable or None
        ``t -> heading`` (rad) used where the reference is at rest; default 0.
    raw : callable or None
        ``(t, seg) -> fields of REF_FIELDS``: a reference that evaluates itself (the
        waypoint reference, whose heading terms need its factored velocity); ``seg`` is
        the piece to evaluate, -1 the one containing t. ``None``: eqs. (14)-(16) from
        ``kinematics``.
    breaks : numpy.ndarray or None
        The times between pieces, s, where the reference's higher derivatives step (an
        integrator restarts there, :meth:`spans`); ``None``: smooth everywhere.
    """

    __slots__ = ("_kin", "_raw", "_rest", "breaks")

    def __init__(
        self,
        kinematics: Kinematics,
        rest_heading: Callable[[float], float] | None = None,
        *,
        raw: Callable[[float, int], tuple[float, ...]] | None = None,
        breaks: np.ndarray | None = None,
    ) -> None:
        self._kin = kinematics
        self._rest = rest_heading
        self._raw = raw
        self.breaks = np.zeros(0) if breaks is None else np.asarray(breaks, dtype=float)

    def raw(self, t: float, seg: int = -1) -> tuple[float, ...]:
        """``(x_r, y_r, vx_r, vy_r, v_r, theta_r, theta_r', theta_r'', v_r', v_r'')`` at t (SI, rad).

        The order is :data:`REF_FIELDS`; ``seg`` selects the piece (:meth:`spans`) whose
        formula is evaluated, -1 the piece containing t.
        """
        if self._raw is not None:
            return self._raw(t, seg)
        px, py, vx, vy, ax, ay, jx, jy = self._kin(t)
        rest = self._rest(t) if self._rest is not None else 0.0
        speed, th, thd, thdd = _heading_terms(vx, vy, ax, ay, jx, jy, rest)
        v_dot, v_ddot = _speed_rates(vx, vy, ax, ay, jx, jy)
        return px, py, vx, vy, speed, th, thd, thdd, v_dot, v_ddot

    def spans(self, t0: float, t1: float) -> list[tuple[float, float, int]]:
        """``[(ta, tb, seg), ...]``: [t0, t1] cut at the breaks inside it, each span with the
        piece to evaluate over it (-1 for a smooth reference: one span)."""
        inner = [float(b) for b in self.breaks if t0 < b < t1]
        if not len(self.breaks):
            return [(t0, t1, -1)]
        edges = [t0, *inner, t1]
        n = len(self.breaks) - 1
        out = []
        for ta, tb in itertools.pairwise(edges):
            seg = int(np.searchsorted(self.breaks, 0.5 * (ta + tb), side="right")) - 1
            out.append((ta, tb, min(max(seg, 0), n - 1)))
        return out

    def __call__(self, t: float) -> RefSample:
        _, _, _, _, ax, ay, jx, jy = (float(c) for c in self._kin(t))
        px, py, vx, vy, speed, th, thd, thdd, v_dot, v_ddot = self.raw(t)
        return RefSample(
            pos=np.array([px, py]),
            vel=np.array([vx, vy]),
            acc=np.array([ax, ay]),
            jerk=np.array([jx, jy]),
            theta=th,
            theta_dot=thd,
            theta_ddot=thdd,
            speed=speed,
            speed_dot=v_dot,
            speed_ddot=v_ddot,
        )
