"""Physical plausibility of a robot: the unit slips that stay inside every key's range.

Each key of ``[robot]`` has a range wide enough for a 10 g toy and a one-tonne vehicle,
so grams typed as kilograms (``m0 = 620`` for a 0.62 kg robot) or centimetres as metres
(``l = 7.2``) pass them. Such a robot is still implausible as a *whole*; the rules below
look at the keys together and say why, without refusing the config (a user may mean it).

The rules, each from physics rather than from a list of known robots:

* **Principal inertias.** Any rigid body's principal moments about its CG obey the
  triangle inequalities ``Jx <= Jy + Jz`` (and cyclic): ``Jy + Jz - Jx = 2 sum m x^2``
  is a sum of squares.
* **The uniform box with the same inertias.** ``Jx = m/12 (w^2 + h^2)``,
  ``Jy = m/12 (d^2 + h^2)``, ``Jz = m/12 (d^2 + w^2)`` solve to the box's depth d,
  width w and height h: ``h^2 = 6 (Jx + Jy - Jz) / m0`` and so on. Its mean density
  ``m0 / (d w h)`` lies between air and five times tungsten for any real body, and the body cannot
  reach below the ground: ``h / 2 <= l + r``, with slack for the box approximation.
* **Mass at a height.** A body whose CG is l above the axle but whose own inertia about
  the axle is a tiny fraction of ``m0 l^2`` is a point mass on a massless mast, which
  real robots are not (a centimetre typed as a metre makes l 100x too large).
* **Wheels against body.** One wheel's mass ``mw`` is a fraction of the body's; a
  1/1000 fraction is a body typed in grams or a wheel in kilograms.
* **Torque.** Holding the body at 1 degree of tilt takes ``m0 g l sin(1 deg)`` of wheel
  torque in all (eq. 31 at rest); a limit per wheel below half of that cannot balance
  the robot against any disturbance.
"""

from __future__ import annotations

import math

from .params import RobotParams

__all__ = [
    "BOX_HEIGHT_SLACK",
    "DENSITY_RANGE",
    "MIN_AXLE_INERTIA_FRACTION",
    "WHEEL_FRACTION_RANGE",
    "plausibility_warnings",
]

DENSITY_RANGE = (1.0, 100_000.0)
"""Mean density of the equivalent box, kg/m^3, outside which no body is: below air (1.2)
and above five times tungsten (19 300). A hollow frame's equivalent box is larger than
its envelope (its mass sits at the edges), a compact mass's smaller, by factors of a few;
a unit slip moves it by 10^3 (g and kg) or 10^6 (cm^2 and m^2)."""

BOX_HEIGHT_SLACK = 2.0
"""How far the equivalent box's half-height may exceed ``l + r`` (a real body's mass is
not a uniform box; a factor of 2 leaves room for a tall, top-heavy shape)."""

MIN_AXLE_INERTIA_FRACTION = 1e-3
"""Smallest plausible ``Jy / (m0 l^2)``: the body's own tilt inertia against that of its
mass at the CG height (a solid box from axle to top gives 1/3, a compact battery on a
long light mast about 0.01)."""

WHEEL_FRACTION_RANGE = (2e-3, 5.0)
"""Plausible ``mw / m0`` (one wheel's mass against the body's)."""

HOLD_TILT_DEG = 1.0
"""The tilt the wheels must at least hold the body at, degrees."""


def plausibility_warnings(robot: RobotParams, *, torque_limit: float | None = None, limit_name: str = "") -> list[str]:
    """What is physically implausible about ``robot``, one sentence each (empty: nothing).

    Parameters
    ----------
    robot : RobotParams
        The robot.
    torque_limit : float or None
        The largest torque one wheel can apply, N m (``tau_max``, or a motor's stall
        torque); ``None``: unlimited.
    limit_name : str
        What that limit is, for the message (e.g. ``"robot.tau_max"``).
    """
    out: list[str] = []
    p = robot
    J = {"Jx": p.Jx, "Jy": p.Jy, "Jz": p.Jz}
    for a, b, c in (("Jx", "Jy", "Jz"), ("Jy", "Jz", "Jx"), ("Jz", "Jx", "Jy")):
        if J[a] > (J[b] + J[c]) * (1.0 + 1e-9):
            out.append(
                f"robot.{a} = {J[a]:.4g} kg m^2 exceeds {b} + {c} = {J[b] + J[c]:.4g} kg m^2: no rigid body has "
                "such principal inertias (each is at most the sum of the other two)"
            )
    if not out:
        h2 = 6.0 * (p.Jx + p.Jy - p.Jz) / p.m0
        w2 = 6.0 * (p.Jx + p.Jz - p.Jy) / p.m0
        d2 = 6.0 * (p.Jy + p.Jz - p.Jx) / p.m0
        if min(h2, w2, d2) > 0.0:
            h, w, d = math.sqrt(h2), math.sqrt(w2), math.sqrt(d2)
            rho = p.m0 / (h * w * d)
            lo, hi = DENSITY_RANGE
            if not lo <= rho <= hi:
                what = "lighter than air" if rho < lo else "denser than any material"
                out.append(
                    f"robot.m0 = {p.m0:.4g} kg with Jx, Jy, Jz = {p.Jx:.3g}, {p.Jy:.3g}, {p.Jz:.3g} kg m^2 is a body "
                    f"of {d:.3g} x {w:.3g} x {h:.3g} m (the uniform box with those inertias) at {rho:.3g} kg/m^3, "
                    f"{what}: are m0 or the inertias in other units (g, g cm^2)?"
                )
            if h / 2.0 > BOX_HEIGHT_SLACK * (p.l + p.r):
                out.append(
                    f"Jx + Jy - Jz says the body is about {h:.3g} m tall (the uniform box with its inertias), but its "
                    f"CG is only robot.l = {p.l:.4g} m above an axle robot.r = {p.r:.4g} m off the ground: it would "
                    "reach far below the ground; is l (or r) in other units?"
                )
    fraction = p.Jy / (p.m0 * p.l * p.l)
    if fraction < MIN_AXLE_INERTIA_FRACTION:
        out.append(
            f"robot.Jy = {p.Jy:.4g} kg m^2 is {fraction:.2g} of m0 l^2 = {p.m0 * p.l * p.l:.4g} kg m^2: a point mass "
            f"on a {p.l:.4g} m massless mast; is robot.l in cm or mm (or Jy in g m^2)?"
        )
    ratio = p.mw / p.m0
    lo, hi = WHEEL_FRACTION_RANGE
    if not lo <= ratio <= hi:
        out.append(
            f"one wheel (robot.mw = {p.mw:.4g} kg) is {ratio:.2g} of the body's mass (robot.m0 = {p.m0:.4g} kg): "
            "is one of them in grams?"
        )
    if torque_limit is not None:
        need = p.m0 * p.g * p.l * math.sin(math.radians(HOLD_TILT_DEG)) / 2.0
        if torque_limit < need:
            out.append(
                f"{limit_name or 'the torque limit'} = {torque_limit:.4g} N m per wheel cannot hold the body at "
                f"{HOLD_TILT_DEG:g} deg of tilt (that takes {need:.4g} N m per wheel: m0 g l sin(1 deg) / 2)"
            )
    return out
