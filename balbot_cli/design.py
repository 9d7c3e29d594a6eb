"""Closed-form inner-loop design: pole placement of eqs. (31)-(39) and the yaw pole (30).

Notes
-----
Closing eq. (31) with the law of eq. (32),
``u2 = -k11 alpha' - k10 alpha + k20 (v_d - v)``, gives the characteristic polynomial
of eq. (33)::

    c3 s^3 + (c1 k11 + c2 k20) s^2 + (d1 + c1 k10) s + c0 k20 = 0

Worked out: with ``a = Jy + m0 l^2``, ``c = m0 l``, ``m = m0 + 3 mw`` and
``D = a m - c^2``, eq. (31) gives ``alpha'' = (m c g alpha + p u2) / D`` and
``v' = (-c^2 g alpha + q u2) / D`` with ``p = -(m + c/r)``,
``q = c + a/r``. For the states (alpha, alpha', v) the closed-loop matrix is::

    [[0,                   1,          0        ],
     [(m c g - p k10)/D,   -p k11/D,   -p k20/D ],
     [(-c^2 g - q k10)/D,  -q k11/D,   -q k20/D ]]

Its determinant ``det(sI - A_cl)``, multiplied by ``r D`` (= c3), has the
``s^2`` coefficient ``-(m r + c) k11 + (c r + a) k20 = c1 k11 + c2 k20``; the ``s``
coefficient is the sum of the principal 2x2 minors, of which only the (alpha,
alpha') one is non-zero, ``-m c g r - (m r + c) k10 = d1 + c1 k10``; the constant
term is ``-det(A_cl) r D = -m0 l g k20 = c0 k20`` (using ``m q + p c = D/r``).
The printed matrix form (38) is garbled; eqs. (33), (34)-(36) and the solution (39)
are correct, and the test-suite re-derives them with sympy and checks them against python-control's ``place``/``acker``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import DesignError
from .model import RobotParams

__all__ = [
    "Coefficients",
    "InnerGains",
    "characteristic_coefficients",
    "check_poles",
    "closed_loop_matrix",
    "closed_loop_poles",
    "inner_loop_gains",
    "pole_info",
    "yaw_gain",
    "yaw_pole",
]


@dataclass(frozen=True, kw_only=True)
class Coefficients:
    """Coefficients of eq. (33), eqs. (34)-(36).

    Attributes
    ----------
    c0 : float
        ``-m0 l g``, N m (kg m^2/s^2).
    c1 : float
        ``-(m0 l + (m0 + 3 mw) r)``, kg m.
    c2 : float
        ``Jy + m0 l^2 + m0 l r``, kg m^2.
    c3 : float
        ``((Jy + m0 l^2)(m0 + 3 mw) - (m0 l)^2) r``, kg^2 m^3.
    d1 : float
        ``-m0 l g r (m0 + 3 mw)``, kg^2 m^2/s^2.
    """

    c0: float
    c1: float
    c2: float
    c3: float
    d1: float


@dataclass(frozen=True, kw_only=True)
class InnerGains:
    """Gains of the tilt/velocity law, eq. (32).

    Attributes
    ----------
    k10 : float
        Tilt gain, N m/rad.
    k11 : float
        Tilt-rate gain, N m s/rad.
    k20 : float
        Velocity-error gain, N m s/m.
    """

    k10: float
    k11: float
    k20: float

    def as_array(self) -> np.ndarray:
        """State-feedback row K with u2 = -K [alpha, alpha', v] + k20 v_d."""
        return np.array([self.k10, self.k11, self.k20])


def characteristic_coefficients(params: RobotParams) -> Coefficients:
    """The coefficients c0..c3 and d1 of eq. (33) for a robot, eqs. (34)-(36)."""
    p = params
    m = p.m0 + 3.0 * p.mw
    a = p.Jy + p.m0 * p.l**2
    return Coefficients(
        c0=-p.m0 * p.l * p.g,
        c1=-(p.m0 * p.l + m * p.r),
        c2=a + p.m0 * p.l * p.r,
        c3=(a * m - (p.m0 * p.l) ** 2) * p.r,
        d1=-p.m0 * p.l * p.g * p.r * m,
    )


def check_poles(poles: tuple[complex, ...], *, allow_unstable: bool = False) -> tuple[complex, ...]:
    """Validate a wanted pole set for the third-order inner loop.

    Returns the poles (complex) when they are three, closed under conjugation, and
    (unless ``allow_unstable``) strictly in the left half plane.

    Raises
    ------
    DesignError
        With a message that says what is wrong.
    """
    poles = tuple(complex(z) for z in poles)
    if len(poles) != 3:
        raise DesignError(f"expected 3 poles for the tilt/velocity loop, got {len(poles)}")
    for z in poles:
        if not (math.isfinite(z.real) and math.isfinite(z.imag)):
            raise DesignError(f"pole {z} is not finite")
    remaining = list(poles)
    while remaining:
        z = remaining.pop(0)
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            continue
        match = [i for i, w in enumerate(remaining) if abs(w - z.conjugate()) <= 1e-9 * max(1.0, abs(z))]
        if not match:
            raise DesignError(f"complex pole {_fmt_pole(z)} has no conjugate {_fmt_pole(z.conjugate())} in the set")
        remaining.pop(match[0])
    if not allow_unstable:
        for z in poles:
            if z.real >= 0:
                raise DesignError(
                    f"pole {_fmt_pole(z)} has real part >= 0: the loop would be unstable "
                    "(use --allow-unstable to place it anyway)"
                )
    return poles


def _fmt_pole(z: complex) -> str:
    if abs(z.imag) < 1e-12:
        return f"{z.real:g}"
    return f"{z.real:g}{z.imag:+g}j"


def inner_loop_gains(params: RobotParams, poles, *, allow_unstable: bool = True) -> InnerGains:
    """Gains k10, k11, k20 that place the poles of eq. (33), by eq. (39).

    Parameters
    ----------
    params : RobotParams
        Robot.
    poles : sequence of complex
        Three wanted closed-loop poles (real, or one conjugate pair and a real), 1/s.
    allow_unstable : bool, default True
        Accept poles with non-negative real part (the CLI refuses them by default).

    Returns
    -------
    InnerGains

    Raises
    ------
    DesignError
        For a malformed pole set, or a robot for which eq. (39) is singular
        (c0 = 0 or c1 = 0, e.g. l = 0: no pendulum).

    Notes
    -----
    With the wanted polynomial ``s^3 + l2 s^2 + l1 s + l0`` (eq. 37)::

        k10 = (c3 l1 - d1) / c1
        k11 = c3 (c0 l2 - c2 l0) / (c0 c1)
        k20 = c3 l0 / c0
    """
    poles = check_poles(tuple(poles), allow_unstable=allow_unstable)
    c = characteristic_coefficients(params)
    if c.c0 == 0 or c.c1 == 0 or c.c3 == 0:
        raise DesignError(
            f"eq. (39) is singular for this robot (c0 = {c.c0:g}, c1 = {c.c1:g}, c3 = {c.c3:g}): "
            "l = 0 means there is no pendulum to balance"
        )
    coeffs = np.real(np.poly(poles))  # [1, l2, l1, l0]
    _, l2, l1, l0 = coeffs
    return InnerGains(
        k10=(c.c3 * l1 - c.d1) / c.c1,
        k11=c.c3 * (c.c0 * l2 - c.c2 * l0) / (c.c0 * c.c1),
        k20=c.c3 * l0 / c.c0,
    )


def characteristic_polynomial(params: RobotParams, gains: InnerGains) -> np.ndarray:
    """Monic coefficients ``[1, l2, l1, l0]`` of eq. (33) for given gains."""
    c = characteristic_coefficients(params)
    return np.array(
        [
            1.0,
            (c.c1 * gains.k11 + c.c2 * gains.k20) / c.c3,
            (c.d1 + c.c1 * gains.k10) / c.c3,
            c.c0 * gains.k20 / c.c3,
        ]
    )


def closed_loop_poles(params: RobotParams, gains: InnerGains) -> np.ndarray:
    """Poles (1/s) a gain set yields: the roots of eq. (33), sorted by real part."""
    roots = np.roots(characteristic_polynomial(params, gains))
    return np.array(sorted(roots, key=lambda z: (z.real, z.imag)))


def closed_loop_matrix(A: np.ndarray, B: np.ndarray, gains: InnerGains) -> np.ndarray:
    """``A - B K`` of eq. (31) closed by eq. (32), K = [k10, k11, k20]."""
    return A - B @ gains.as_array()[None, :]


def yaw_pole(k: float) -> float:
    """Pole of the yaw-rate error dynamics of eq. (30) for gain k (1/s): ``-k``."""
    return -float(k)


def yaw_gain(pole: float) -> float:
    """Gain k of eq. (29) for a wanted (real, negative) yaw pole, 1/s."""
    if not pole < 0:
        raise DesignError(f"yaw pole {pole:g} must be negative (the yaw loop has the single pole -k)")
    return -float(pole)


@dataclass(frozen=True, kw_only=True)
class PoleInfo:
    """A pole with its natural frequency (rad/s) and damping ratio."""

    pole: complex
    wn: float
    zeta: float


def pole_info(poles) -> tuple[PoleInfo, ...]:
    """Natural frequency |s| (rad/s) and damping -Re(s)/|s| of each pole."""
    out = []
    for z in poles:
        z = complex(z)
        wn = abs(z)
        out.append(PoleInfo(pole=z, wn=wn, zeta=(-z.real / wn) if wn > 0 else 1.0))
    return tuple(out)
