"""Named access to the state vector of the robot (the paper's coordinates, eqs. 1, 2, 13).

::

    state = [x, y, phi1, phi2, alpha, omega3, omega4, omega5]

========  =====================================================================  =====
symbol    meaning                                                                unit
========  =====================================================================  =====
x, y      position of the axle's centre point in the inertial frame              m
phi1      angle of wheel 1 (right, at -b/2 along the axle) relative to the body  rad
phi2      angle of wheel 2 (left, at +b/2) relative to the body                  rad
alpha     body tilt about the axle; > 0 leans the CG forward (driving direction) rad
omega3    alpha', tilt rate                                                      rad/s
omega4    v, path velocity of the axle centre along the heading                  m/s
omega5    theta', yaw rate, counter-clockwise seen from above                    rad/s
========  =====================================================================  =====

Code indexes a state by these names (``state[ALPHA]``), never by a bare position; the
fast paths that unpack a whole state (``x, y, phi1, phi2, alpha, w3, v, w5 = s``) are
checked against :data:`STATE_NAMES` by a test that reads their source.
"""

from __future__ import annotations

__all__ = [
    "ALPHA",
    "N_STATES",
    "OMEGA3",
    "OMEGA4",
    "OMEGA5",
    "PHI1",
    "PHI2",
    "STATE_ALIASES",
    "STATE_NAMES",
    "STATE_UNITS",
    "X",
    "Y",
]

STATE_NAMES: tuple[str, ...] = ("x", "y", "phi1", "phi2", "alpha", "omega3", "omega4", "omega5")
"""Names of the state components, in order."""

STATE_UNITS: tuple[str, ...] = ("m", "m", "rad", "rad", "rad", "rad/s", "m/s", "rad/s")
"""Unit of each state component, in the order of :data:`STATE_NAMES`."""

X, Y, PHI1, PHI2, ALPHA, OMEGA3, OMEGA4, OMEGA5 = range(len(STATE_NAMES))
"""Index of each component: position x, y (m); wheel angles phi1, phi2 (rad); tilt
alpha (rad); tilt rate omega3 = alpha' (rad/s); path velocity omega4 = v (m/s); yaw
rate omega5 = theta' (rad/s)."""

N_STATES = len(STATE_NAMES)
"""Length of the state vector (8)."""

STATE_ALIASES: dict[str, tuple[str, ...]] = {
    "x": ("_",),
    "y": ("_",),
    "phi1": ("_",),
    "phi2": ("_",),
    "alpha": ("_",),
    "omega3": ("w3", "alpha_dot", "_"),
    "omega4": ("w4", "v", "_"),
    "omega5": ("w5", "theta_dot", "_"),
}
"""Other names a fast path may give a component when it unpacks a whole state (``_``:
not used there): ``w3``/``alpha_dot`` for omega3, ``w4``/``v`` for omega4,
``w5``/``theta_dot`` for omega5."""
