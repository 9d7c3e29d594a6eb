"""The sgn(d_v) switching rule of eq. (23), with its hysteresis: one definition for every loop.

sgn(d_v) is +1 at d_v = 0 (``docs/errata.md``). A controller in state +1 switches to -1
only when d_v falls below ``-SWITCH_HYSTERESIS``, one in state -1 switches to +1 only
when d_v rises above ``+SWITCH_HYSTERESIS``: a robot sitting exactly on d_v = 0 (a
reference at rest) does not chatter. The continuous simulator locates these crossings as
``solve_ivp`` events; the sampled controller (and its C export) applies the same rule at
each sample.
"""

from __future__ import annotations

__all__ = ["SWITCH_HYSTERESIS", "initial_sign", "switch_sign"]

SWITCH_HYSTERESIS = 1e-9
"""d_v (m) beyond zero at which sgn(d_v) switches (keeps d_v = 0 from chattering)."""


def initial_sign(d_v: float) -> float:
    """sgn(d_v) with sgn(0) = +1: the sign a controller starts with."""
    return 1.0 if d_v >= 0.0 else -1.0


def switch_sign(sgn: float, d_v: float) -> float:
    """The sign after seeing ``d_v`` (m) in state ``sgn`` (+1 or -1), with the hysteresis.

    ``+1 -> -1`` when ``d_v < -SWITCH_HYSTERESIS``; ``-1 -> +1`` when ``d_v > SWITCH_HYSTERESIS``.
    """
    if sgn > 0.0:
        return -1.0 if d_v < -SWITCH_HYSTERESIS else 1.0
    return 1.0 if d_v > SWITCH_HYSTERESIS else -1.0
