"""Time-scale separation of the inner loop from the outer loop (section 3, end of 3.2).

The paper requires the inner loop to be "significantly faster" than the outer one; this
module measures how much faster, in decay rates (1/s). It is the one definition of the
separation: ``balbot design``, ``balbot analyze``, the summary, the report and the gate's
``min_time_scale_separation`` all read :func:`time_scale_separation`.

Definition (the two time scales of a singular-perturbation argument, each loop on its
own)::

    ratio = inner rate / outer rate

* inner rate: the slowest decay rate ``min(-Re s)`` of the inner loops as designed, the
  three tilt/velocity poles of eq. (33) and the yaw pole -k of eq. (30);
* outer rate: the fastest decay rate of the outer loop's tracking errors with an ideal
  inner loop (``v = v_d``, ``theta' = theta'_d``) about steady tracking of a straight
  line at the speed v_r, in both limits of the weights of eq. (24):

  - small errors (w1 -> 0, w2 -> 1; the outer law linearised about the line): the
    cross-track and heading errors obey ``s^2 + a3 s + (2/pi) a2 |v_r| / d0 = 0``
    (e2 = w1(d) d_n / d has the slope ``2/(pi d0)``), the along-track error decays at
    ``a0`` (``e1 = w1 sgn(d_v) d`` is quadratic in d, so under the paper's law,
    ``a0 = 0``, it has no linear rate);
  - large errors (w1 -> 1, w2 -> 0): the along-track error decays at
    ``a1 w1(d) + a0 -> a1 + a0`` (``v_d - v_r = (a1 w1 + a0) d_v`` on the line), and
    the heading turns towards the reference point at ``a2`` (``theta'_d - theta_r' =
    a2 sin(delta)``).

  So ``outer rate = max(a1 + a0, a2, -Re`` of the two roots``)``.

The coupled eigenvalues of the whole linearised cascade (``balbot analyze``) are what
these two time scales become together; they approach the inner and outer poles above as
the ratio grows, and are reported beside it, not as a second ratio.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..controller import InnerGains, OuterLoop
from ..model import RobotParams
from .inner import closed_loop_poles
from .yaw import yaw_pole

__all__ = [
    "OUTER_RATE_TEXT",
    "SEPARATION_FACTOR",
    "Separation",
    "outer_rate",
    "separation",
    "time_scale_separation",
]


SEPARATION_FACTOR = 3.0
"""How much faster than the outer loop the slowest inner pole must be (|Re|, 1/s)."""

OUTER_RATE_TEXT = (
    "max of a1 + a0 and a2 (along-track and heading errors at large distance) and the decay rates of "
    "s^2 + a3 s + 2/pi a2 v_r/d0 (cross-track and heading errors at small distance)"
)
"""The outer rate of :func:`outer_rate` in words, for messages and help texts."""


def outer_rate(a1: float, a2: float, a3: float, d0: float, v_r: float, a0: float = 0.0) -> float:
    """Fastest decay rate of the outer loop's tracking errors with an ideal inner loop, 1/s.

    ``max(a1 + a0, a2, -Re(s1), -Re(s2))`` with s1, s2 the roots of
    ``s^2 + a3 s + (2/pi) a2 |v_r| / d0`` (see the module notes: the along-track error at
    large distance, the heading towards the reference point at large distance, the
    cross-track and heading errors at small distance; a0 alone, the along-track rate at
    small distance, is never the largest).

    Parameters
    ----------
    a1 : float
        Velocity gain, 1/s.
    a2 : float
        Lateral gain, rad/s.
    a3 : float
        Heading gain, 1/s.
    d0 : float
        Distance scale of the weights, m.
    v_r : float
        Reference speed, m/s.
    a0 : float, default 0
        Along-track gain, 1/s (0: the paper's law).
    """
    roots = np.roots([1.0, float(a3), 2.0 / math.pi * float(a2) * abs(float(v_r)) / float(d0)])
    return max(float(a1) + float(a0), float(a2), float(max(-roots.real)))


@dataclass(frozen=True, kw_only=True)
class Separation:
    """Time-scale separation of the inner loop from the outer loop (see the module notes).

    Attributes
    ----------
    inner_rate : float
        Slowest decay rate ``min(-Re)`` of the inner poles (tilt/velocity and yaw),
        1/s; equal to the smallest |Re| when all are stable, negative when one is
        unstable.
    outer_rate : float
        Fastest decay rate of the outer loop, :func:`outer_rate`, 1/s.
    ratio : float
        ``inner_rate / outer_rate`` (``inf`` for a zero outer rate).
    required : float
        The wanted minimum ratio, :data:`SEPARATION_FACTOR`.
    """

    inner_rate: float
    outer_rate: float
    ratio: float
    required: float = SEPARATION_FACTOR

    @property
    def ok(self) -> bool:
        """True when the inner loop is at least ``required`` times faster."""
        return self.ratio >= self.required


def separation(inner_poles: Iterable[complex], rate: float, *, required: float = SEPARATION_FACTOR) -> Separation:
    """How much faster the slowest inner pole is than the outer loop's rate.

    The inner rate is ``min(-Re(s))`` over the inner poles (= the slowest |Re| of a
    stable set; an unstable pole makes it, and the ratio, negative).

    Parameters
    ----------
    inner_poles : sequence of complex
        All inner-loop poles (the three of eq. 33 and the yaw pole of eq. 30), 1/s.
    rate : float
        Outer-loop rate, 1/s (see :func:`outer_rate`).
    required : float
        Wanted minimum ratio.
    """
    inner = min(-complex(z).real for z in inner_poles)
    ratio = math.inf if rate == 0 else inner / rate
    return Separation(inner_rate=inner, outer_rate=float(rate), ratio=ratio, required=required)


def time_scale_separation(
    robot: RobotParams,
    gains: InnerGains,
    yaw_k: float,
    outer: OuterLoop,
    v_r: float,
    *,
    required: float = SEPARATION_FACTOR,
) -> Separation:
    """The time-scale separation of a design (the module's definition; the one number).

    Parameters
    ----------
    robot : RobotParams
        Robot (eq. 31).
    gains : InnerGains
        k10, k11, k20 of eq. (32); their poles are the roots of eq. (33).
    yaw_k : float
        Yaw gain, 1/s (yaw pole -k, eq. 30).
    outer : OuterLoop
        a1, a2, a3, d0 and the along-track gain a0.
    v_r : float
        Speed of the steady tracking the outer loop is judged at, m/s.
    required : float
        Wanted minimum ratio.
    """
    poles = (*(complex(z) for z in closed_loop_poles(robot, gains)), complex(yaw_pole(yaw_k)))
    rate = outer_rate(outer.a1, outer.a2, outer.a3, outer.d0, v_r, outer.a0)
    return separation(poles, rate, required=required)
