"""Closed-form inner-loop design: pole placement of eqs. (31)-(39).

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
``docs/errata.md`` (item 7) calls the matrix form (38) garbled; as it reads in the text copy of
the paper it agrees with eq. (33). Eqs. (33), (34)-(36) and the solution (39) are
correct: the test-suite re-derives them with sympy, and checks the gains against
python-control (closed-loop poles, ``place`` and ``acker``) on random robots.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..controller import InnerGains
from ..errors import DesignError
from ..model import RobotParams

__all__ = [
    "Coefficients",
    "InnerGains",
    "PoleInfo",
    "characteristic_coefficients",
    "characteristic_polynomial",
    "check_poles",
    "closed_loop_matrix",
    "closed_loop_poles",
    "inner_loop_gains",
    "pole_info",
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
        ``-m0 l g r (m0 + 3 mw)``, kg^2 m^3/s^2.
    """

    c0: float
    c1: float
    c2: float
    c3: float
    d1: float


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


def check_poles(poles: Iterable[complex], *, allow_unstable: bool = False) -> tuple[complex, ...]:
    """Validate a wanted pole set for the third-order inner loop.

    Returns the poles (complex) when they are three, closed under conjugation, and
    (unless ``allow_unstable``) strictly in the left half plane.

    Parameters
    ----------
    poles : sequence of complex
        Wanted closed-loop poles of eq. (33), 1/s. A pole whose imaginary part is below
        1e-12 of its size counts as real; a conjugate may differ by 1e-9 of its size.
    allow_unstable : bool, default False
        Accept poles with real part >= 0.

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
                raise DesignError(f"pole {_fmt_pole(z)} has real part >= 0: the loop would be unstable")
    return poles


def _fmt_pole(z: complex) -> str:
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return f"{z.real:g}"
    return f"{z.real:g}{z.imag:+g}j"


def inner_loop_gains(params: RobotParams, poles: Iterable[complex], *, allow_unstable: bool = True) -> InnerGains:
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
        (c0 = 0 or c1 = 0, e.g. l = 0: no pendulum; also numerically: |c0| or |c1|
        below 1e-12 of the size of their terms), or non-finite gains.

    Notes
    -----
    With the wanted polynomial ``s^3 + l2 s^2 + l1 s + l0`` (eq. 37)::

        k10 = (c3 l1 - d1) / c1
        k11 = c3 (c0 l2 - c2 l0) / (c0 c1)
        k20 = c3 l0 / c0
    """
    poles = check_poles(tuple(poles), allow_unstable=allow_unstable)
    c = characteristic_coefficients(params)
    _check_regular(params, c)
    coeffs = np.real(np.poly(poles))  # [1, l2, l1, l0]
    _, l2, l1, l0 = coeffs
    gains = InnerGains(
        k10=(c.c3 * l1 - c.d1) / c.c1,
        k11=c.c3 * (c.c0 * l2 - c.c2 * l0) / (c.c0 * c.c1),
        k20=c.c3 * l0 / c.c0,
    )
    if not all(math.isfinite(k) for k in (gains.k10, gains.k11, gains.k20)):
        raise DesignError(f"eq. (39) gives non-finite gains for the poles {', '.join(map(_fmt_pole, poles))}")
    return gains


_SINGULAR_RTOL = 1e-12
"""Relative size below which c0, c1 or c3 count as zero in eq. (39)."""


def _check_regular(params: RobotParams, c: Coefficients) -> None:
    """Raise DesignError when eq. (39) is singular (or numerically so) for a robot.

    The map (k10, k11, k20) -> (l2, l1, l0) of eq. (38) has the determinant
    ``-c1^2 c0 / c3^3``: it is invertible iff c0 != 0 and c1 != 0, and eq. (33) is
    only a third-order polynomial if c3 != 0. Each coefficient is compared with the
    sum of the magnitudes of its own terms, so that e.g. l = 1e-300 m counts as l = 0.
    """
    p = params
    m = p.m0 + 3.0 * p.mw
    ml_scale = abs(p.m0 * p.l) + abs(m * p.r)  # kg m, scale of c1 (and of c0 / g)
    c3_scale = (abs((p.Jy + p.m0 * p.l**2) * m) + (p.m0 * p.l) ** 2) * abs(p.r)
    values = (c.c0, c.c1, c.c2, c.c3, c.d1)
    if not all(math.isfinite(v) for v in values):
        raise DesignError("eq. (39) cannot be evaluated: the robot has non-finite parameters")
    if abs(c.c0) <= _SINGULAR_RTOL * abs(p.g) * ml_scale:
        raise DesignError(
            f"eq. (39) is singular for this robot (c0 = -m0 l g = {c.c0:g} N m): "
            f"l = {p.l:g} m means there is no pendulum to balance, and alpha is not controllable"
        )
    if abs(c.c1) <= _SINGULAR_RTOL * ml_scale:
        raise DesignError(
            f"eq. (39) is singular for this robot (c1 = -(m0 l + (m0 + 3 mw) r) = {c.c1:g} kg m): "
            "the wheel torque has no effect on the tilt acceleration"
        )
    if abs(c.c3) <= _SINGULAR_RTOL * c3_scale or c3_scale == 0:
        raise DesignError(
            f"eq. (39) is singular for this robot (c3 = {c.c3:g} kg^2 m^3): the mass matrix of eq. (31) is singular"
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
    Acl: np.ndarray = A - B @ gains.as_array()[None, :]
    return Acl


@dataclass(frozen=True, kw_only=True)
class PoleInfo:
    """A pole with its natural frequency (rad/s) and damping ratio."""

    pole: complex
    wn: float
    zeta: float


def pole_info(poles: Iterable[complex]) -> tuple[PoleInfo, ...]:
    """Natural frequency |s| (rad/s) and damping -Re(s)/|s| of each pole.

    A pole at the origin gets ``zeta = 1`` (the limit along the negative real axis).
    """
    out = []
    for z in poles:
        z = complex(z)
        wn = abs(z)
        out.append(PoleInfo(pole=z, wn=wn, zeta=(-z.real / wn) if wn > 0 else 1.0))
    return tuple(out)
