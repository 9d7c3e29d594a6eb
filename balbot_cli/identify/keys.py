"""The keys ``balbot identify`` can fit: every ``[robot]`` key and two sensor nuisances.

A robot key is estimated in log coordinates, ``theta = ln(p / p_start)`` (it stays
positive, and a step of 0.01 is 1 % whatever its unit); a sensor nuisance in its own
unit scaled to one degree (or degree per second), ``theta = value / scale``. Results are
reported in the key's config unit (``_deg``: degrees, ``_dps``: degrees per second).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from ..model import RobotParams
from ..simulation import SensorModel

__all__ = [
    "FIT_KEYS",
    "KEY_UNITS",
    "NON_DYNAMIC_KEYS",
    "ROBOT_FIELDS",
    "SENSOR_KEYS",
    "SensorNuisances",
    "apply_keys",
    "check_fit_keys",
    "nuisances_from",
]

ROBOT_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(RobotParams))
"""The ``[robot]`` keys, from :class:`~balbot_cli.model.RobotParams` itself."""

SENSOR_KEYS: tuple[str, ...] = ("gyro_bias_dps", "tilt_offset_deg")
"""The ``[sensors]`` keys identify can fit: the gyro's bias and the IMU's mounting offset."""

FIT_KEYS: tuple[str, ...] = ROBOT_FIELDS + SENSOR_KEYS
"""Every key ``--fit`` accepts."""

NON_DYNAMIC_KEYS: tuple[str, ...] = ("tau_max",)
"""Robot keys the equations of motion do not contain (the logs hold the applied torques)."""

KEY_UNITS: dict[str, str] = {
    "m0": "kg",
    "mw": "kg",
    "Jx": "kg m^2",
    "Jy": "kg m^2",
    "Jz": "kg m^2",
    "l": "m",
    "r": "m",
    "b": "m",
    "g": "m/s^2",
    "tau_max": "N m",
    "gyro_bias_dps": "deg/s",
    "tilt_offset_deg": "deg",
}
"""The unit each key is reported in (its config unit)."""


@dataclass(frozen=True, kw_only=True)
class SensorNuisances:
    """The sensor model's constant errors (SI), as identify sees them.

    The firmware sees ``tilt = alpha + tilt_offset`` and ``tilt_rate = alpha' + gyro_bias``
    (and a gyro yaw rate ``theta' + its own bias``, always estimated per log).

    Attributes
    ----------
    gyro_bias : float
        Bias of the gyro about the axle, rad/s.
    tilt_offset : float
        The IMU's mounting offset (the tilt it reads when the body is upright), rad.
    """

    gyro_bias: float = 0.0
    tilt_offset: float = 0.0


def nuisances_from(sensors: SensorModel | None) -> SensorNuisances:
    """The nuisances of a sensor model (``None``: no bias, no offset).

    A model without a ``tilt_offset`` field (the sensor model before it has one) counts as
    offset 0.
    """
    if sensors is None:
        return SensorNuisances()
    return SensorNuisances(gyro_bias=sensors.gyro_bias, tilt_offset=float(getattr(sensors, "tilt_offset", 0.0)))


def check_fit_keys(keys: tuple[str, ...]) -> tuple[str, ...]:
    """``keys`` without repeats, in the given order; raises ValueError for an unknown one."""
    out: list[str] = []
    for key in keys:
        if key not in FIT_KEYS:
            raise ValueError(f"cannot fit {key!r}: expected any of {', '.join(FIT_KEYS)}")
        if key not in out:
            out.append(key)
    return tuple(out)


def key_value(key: str, robot: RobotParams, nuisances: SensorNuisances) -> float | None:
    """The value of ``key`` in its config unit (``None``: an unlimited ``tau_max``)."""
    if key == "gyro_bias_dps":
        return math.degrees(nuisances.gyro_bias)
    if key == "tilt_offset_deg":
        return math.degrees(nuisances.tilt_offset)
    value = getattr(robot, key)
    return None if value is None else float(value)


SENSOR_SCALE = math.radians(1.0)
"""The scale of a sensor nuisance's coordinate: 1 degree (or degree per second) in SI."""


def apply_keys(
    keys: tuple[str, ...], theta: tuple[float, ...], robot: RobotParams, nuisances: SensorNuisances
) -> tuple[RobotParams, SensorNuisances]:
    """The robot and nuisances at coordinates ``theta`` of ``keys`` (see the module notes).

    ``robot`` and ``nuisances`` are the starting point (``theta = 0``); keys not listed
    keep their values.
    """
    changes: dict[str, float] = {}
    bias, offset = nuisances.gyro_bias, nuisances.tilt_offset
    for key, th in zip(keys, theta, strict=True):
        if key == "gyro_bias_dps":
            bias = nuisances.gyro_bias + th * SENSOR_SCALE
        elif key == "tilt_offset_deg":
            offset = nuisances.tilt_offset + th * SENSOR_SCALE
        else:
            start = getattr(robot, key)
            changes[key] = start * math.exp(th)
    new_robot = replace(robot, **changes) if changes else robot
    return new_robot, SensorNuisances(gyro_bias=bias, tilt_offset=offset)


def to_config_units(key: str, theta: float, sd_theta: float, start: float) -> tuple[float, float]:
    """Value and sd (delta method) of ``key`` in its config unit, from its coordinate.

    ``start`` is the key's value at ``theta = 0`` in its config unit.
    """
    if key in SENSOR_KEYS:
        return start + math.degrees(theta * SENSOR_SCALE), math.degrees(sd_theta * SENSOR_SCALE)
    value = start * math.exp(theta)
    return value, abs(value) * sd_theta
