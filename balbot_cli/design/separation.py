"""Time-scale separation of the inner loop from the outer loop (section 3, end of 3.2).

The paper requires the inner loop to be "significantly faster" than the outer one; this
module measures how much faster, in decay rates (1/s).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["SEPARATION_FACTOR", "Separation", "outer_rate", "separation"]


SEPARATION_FACTOR = 3.0
"""How much faster than the outer loop the slowest inner pole must be (|Re|, 1/s)."""


def outer_rate(a1: float, a2: float, a3: float, d0: float, v_r: float, a0: float = 0.0) -> float:
    """Fastest decay rate of the outer loop at small errors, eqs. (23)-(25), 1/s.

    Linearised about steady tracking at speed ``v_r``, the cross-track error d_n and
    the heading error obey ``s^2 + a3 s + (2/pi) a2 |v_r| / d0 = 0`` (e2 = w1(d) d_n/d
    has the slope ``2/(pi d0)`` at d = 0, w2 -> 1); the along-track error gets only
    feedback quadratic in d (e1 = w1 sgn(d_v) d) and decays at ``a1`` only for large
    errors (w1 -> 1). The rate is the largest of ``a1`` and ``-Re`` of the two roots;
    the cascade linearisation of ``balbot analyze`` gives the same outer poles. An
    along-track gain ``a0`` gives the along-track error the rate ``a0`` (to first order),
    which joins the maximum.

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
    return max(float(a1), float(a0), float(max(-roots.real)))


@dataclass(frozen=True, kw_only=True)
class Separation:
    """Time-scale separation of the inner loop from the outer loop.

    Attributes
    ----------
    inner_rate : float
        Slowest decay rate ``min(-Re)`` of the inner poles (tilt/velocity and yaw),
        1/s; equal to the smallest |Re| when all are stable, negative when one is
        unstable.
    outer_rate : float
        Characteristic rate of the outer loop, :func:`outer_rate`, 1/s.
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
