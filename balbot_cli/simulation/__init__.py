"""Closed-loop simulation: the cascade controller on the nonlinear model (section 4).

A pure core layer: typed inputs (a :class:`~balbot_cli.controller.ControlLaw`, a
:class:`~balbot_cli.reference.Reference`, an initial state), results as frozen
dataclasses with read-only arrays.
"""

from .continuous import MAX_SWITCHES, SWITCH_HYSTERESIS, closed_loop_rhs, log_signals, simulate
from .metrics import SETTLE_RADIUS, Metrics, compute_metrics
from .result import SimResult
from .settings import SimulationSettings
from .signals import SIGNAL_NAMES

__all__ = [
    "MAX_SWITCHES",
    "SETTLE_RADIUS",
    "SIGNAL_NAMES",
    "SWITCH_HYSTERESIS",
    "Metrics",
    "SimResult",
    "SimulationSettings",
    "closed_loop_rhs",
    "compute_metrics",
    "log_signals",
    "simulate",
]
