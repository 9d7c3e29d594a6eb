"""Closed-loop simulation: the cascade controller on the nonlinear model (section 4).

A pure core layer: typed inputs (a :class:`~balbot_cli.controller.ControlLaw`, a
:class:`~balbot_cli.reference.Reference`, an initial state), results as frozen
dataclasses with read-only arrays.
"""

from .continuous import MAX_SWITCHES, SWITCH_HYSTERESIS, closed_loop_rhs, log_signals, simulate
from .firmware import FirmwareSettings, SampledControllerLike, simulate_firmware, wheel_speeds
from .metrics import SETTLE_RADIUS, Metrics, compute_metrics
from .motor import MotorModel
from .result import SimResult, run_status
from .sensors import IdealSensors, SensorModel, Sensors, make_sensors
from .settings import COMPILED_METHODS, ENGINES, SimulationSettings
from .signals import FIRMWARE_SIGNAL_NAMES, MEASURED_NAMES, SIGNAL_NAMES

__all__ = [
    "COMPILED_METHODS",
    "ENGINES",
    "FIRMWARE_SIGNAL_NAMES",
    "MAX_SWITCHES",
    "MEASURED_NAMES",
    "SETTLE_RADIUS",
    "SIGNAL_NAMES",
    "SWITCH_HYSTERESIS",
    "FirmwareSettings",
    "IdealSensors",
    "Metrics",
    "MotorModel",
    "SampledControllerLike",
    "SensorModel",
    "Sensors",
    "SimResult",
    "SimulationSettings",
    "closed_loop_rhs",
    "compute_metrics",
    "log_signals",
    "make_sensors",
    "run_status",
    "simulate",
    "simulate_firmware",
    "wheel_speeds",
]
