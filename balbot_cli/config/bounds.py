"""The physical ranges a config value must lie in: what a real two-wheeled robot can have.

One table, read by the loader (every error names the range) and listed in the README
(a test checks that the two agree). The ranges are wide on purpose: from a 10 g toy
on 1 mm wheels to a one-tonne balancing vehicle, on any body from a small moon to
Jupiter. What they exclude are values no robot has and no floating-point computation
of the model survives (``g = 1e300``, ``m0 = 1e-300``): with every input inside them,
the coefficients of eq. (33) stay within about 1e-15..1e10 (SI) and the design, the analysis
and the simulation stay well inside the range of doubles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..design import MAX_POLE_RATE

__all__ = ["MAX_POLE_RATE", "RANGES", "Range"]


@dataclass(frozen=True)
class Range:
    """A closed interval ``[lo, hi]`` of a config key, in the key's unit."""

    lo: float
    hi: float
    unit: str

    def text(self) -> str:
        """``"in [lo, hi] unit"`` for messages and the README."""
        return f"in [{self.lo:g}, {self.hi:g}]" + (f" {self.unit}" if self.unit else "")

    def __contains__(self, value: float) -> bool:
        return self.lo <= value <= self.hi


_SPEED = Range(-100.0, 100.0, "m/s")
_RATE = Range(-1e3, 1e3, "rad/s")
_POS = Range(-1e6, 1e6, "m")
_TURN = Range(-2 * math.pi, 2 * math.pi, "rad")
_GAIN = Range(1e-6, MAX_POLE_RATE, "1/s")

RANGES: dict[str, Range] = {
    # [robot]: a 10 g toy to a one-tonne vehicle
    "robot.m0": Range(0.01, 1000.0, "kg"),
    "robot.mw": Range(0.001, 500.0, "kg"),
    "robot.Jx": Range(1e-9, 1e5, "kg m^2"),
    "robot.Jy": Range(1e-9, 1e5, "kg m^2"),
    "robot.Jz": Range(1e-9, 1e5, "kg m^2"),
    "robot.l": Range(0.001, 10.0, "m"),
    "robot.r": Range(0.001, 5.0, "m"),
    "robot.b": Range(0.001, 10.0, "m"),
    "robot.g": Range(0.1, 30.0, "m/s^2"),  # Ceres 0.28, Moon 1.62, Earth 9.81, Jupiter 24.8
    "robot.tau_max": Range(1e-4, 1e5, "N m"),
    # [controller]: the yaw pole -k and the outer rates must be realisable (MAX_POLE_RATE)
    "controller.yaw.k": _GAIN,
    "controller.outer.a1": _GAIN,
    "controller.outer.a2": Range(1e-6, MAX_POLE_RATE, "rad/s"),
    "controller.outer.a3": _GAIN,
    "controller.outer.d0": Range(0.001, 1e4, "m"),
    "controller.outer.a0": Range(0.0, MAX_POLE_RATE, "1/s"),
    # [simulation]
    "simulation.rtol": Range(1e-13, 0.1, ""),
    "simulation.atol": Range(1e-15, 0.1, ""),
    "simulation.max_evaluations": Range(1e3, 1e12, ""),
    # [analysis]
    "analysis.v0": _SPEED,
    "analysis.sample_time": Range(1e-6, 1.0, "s"),
    "analysis.delay": Range(0.0, 1.0, "s"),
    # [firmware], [sensors], [motor] (the sample time and delay have their own limits)
    "firmware.velocity_cutoff_hz": Range(1e-3, 1e5, "Hz"),
    "sensors.tilt_noise_deg": Range(0.0, 90.0, "deg"),
    "sensors.gyro_noise_dps": Range(0.0, 1e4, "deg/s"),
    "sensors.gyro_bias_dps": Range(-1e4, 1e4, "deg/s"),
    "sensors.dropout_rate": Range(0.0, 1.0, ""),
    "sensors.tilt_offset_deg": Range(-45.0, 45.0, "deg"),
    "motor.kt": Range(1e-4, 1e3, "N m/A"),
    "motor.resistance": Range(1e-4, 1e4, "ohm"),
    "motor.supply_voltage": Range(0.1, 1e4, "V"),
    # [scenarios.<name>]
    "scenario.speed": _SPEED,
    "scenario.radius": Range(0.01, 1e4, "m"),
    "scenario.size": Range(0.01, 1e4, "m"),
    "scenario.period": Range(0.1, 1e6, "s"),
    "scenario.heading": _TURN,
    "scenario.heading_deg": Range(-360.0, 360.0, "deg"),
    "scenario.position": _POS,
    "scenario.duration": Range(1e-3, 1e6, "s"),
    "initial.x": _POS,
    "initial.y": _POS,
    "initial.theta": _TURN,
    "initial.v": _SPEED,
    "initial.theta_dot": _RATE,
    "initial.alpha_dot": _RATE,
    "waypoints.t": Range(-1e6, 1e6, "s"),
    "waypoints.xy": _POS,
}
"""Allowed range of each numeric config key (``scenario.*``, ``initial.*`` and
``waypoints.*`` apply to every scenario; ``scenario.position`` to ``center`` and
``start``)."""
