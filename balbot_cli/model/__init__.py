"""The robot: parameters, named state, nonlinear equations of motion (eqs. 1-13), eq. (31).

A pure core layer: frozen dataclasses and numpy arrays, no I/O. See
``docs/architecture.md`` for where it sits, ``docs/errata.md`` for where the printed
paper differs from what is implemented here.
"""

from .dynamics import (
    J5,
    ModelConstants,
    dynamics,
    dynamics_core,
    heading,
    initial_state,
    mass_matrix,
    model_constants,
    slip_velocities,
)
from .energy import energy, kinetic_energy, potential_energy
from .linear import linearize
from .params import RobotParams
from .state import (
    ALPHA,
    N_STATES,
    OMEGA3,
    OMEGA4,
    OMEGA5,
    PHI1,
    PHI2,
    STATE_ALIASES,
    STATE_NAMES,
    STATE_UNITS,
    X,
    Y,
)

__all__ = [
    "ALPHA",
    "J5",
    "N_STATES",
    "OMEGA3",
    "OMEGA4",
    "OMEGA5",
    "PHI1",
    "PHI2",
    "STATE_ALIASES",
    "STATE_NAMES",
    "STATE_UNITS",
    "ModelConstants",
    "RobotParams",
    "X",
    "Y",
    "dynamics",
    "dynamics_core",
    "energy",
    "heading",
    "initial_state",
    "kinetic_energy",
    "linearize",
    "mass_matrix",
    "model_constants",
    "potential_energy",
    "slip_velocities",
]
