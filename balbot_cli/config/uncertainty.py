"""The ``[uncertainty]`` and ``[robust.region]`` tables (``balbot robust``).

``[uncertainty]``::

    samples = 1000                      # robots drawn
    seed = 1
    m0 = "20%"                          # uniform on [0.8, 1.2] x nominal
    Jy = { normal = "5%" }              # normal, sd 5 % of nominal, truncated to physical values
    r  = { uniform = [0.098, 0.102] }   # uniform on absolute bounds (the key's unit)

Any ``[robot]`` key may vary (``tau_max`` only when the robot has one). So may the keys
of the firmware model, in sub-tables named after their table and in the key's own unit::

    [uncertainty.motor]                 # needs [motor]
    kt = "10%"
    [uncertainty.sensors]               # needs [firmware]; nominal [sensors] (or 0)
    gyro_bias_dps = { uniform = [-0.5, 0.5] }
    [uncertainty.firmware]              # needs [firmware]
    delay = { uniform = [0.002, 0.006] }

A key whose nominal value is 0 (no ``[sensors]`` table, ``delay = 0``) can only take
absolute bounds. Absolute bounds of a firmware-model key must lie inside the range the
config accepts for it; draws outside that range are redrawn. The semantics, and how the
truncation to physical values works, are in :mod:`balbot_cli.robust.sampling`.

``[robust.region]`` (the region of attraction, see :mod:`balbot_cli.robust.region`)::

    tilt_deg = [-40.0, 40.0]            # initial tilt range, degrees
    tilt_rate_deg_s = [-200.0, 200.0]   # initial tilt-rate range, degrees/s
    points = [41, 41]                   # grid points (tilt, tilt rate)
    speed = 0.0                         # initial path velocity, m/s
    duration = 5.0                      # s per start
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import ConfigError
from ..model import RobotParams
from ..robust import ROBOT_KEYS, Distribution, Normal, PlantParameter, RegionSettings, Relative, Uncertainty, Uniform
from ..simulation import FirmwareSettings, MotorModel, SensorModel
from .bounds import RANGES
from .firmware import MAX_DELAY_SAMPLES, SENSOR_KEYS, sensor_value
from .reader import Table, fmt_toml_value

__all__ = [
    "MAX_GRID",
    "MAX_SAMPLES",
    "PLANT_KEYS",
    "parse_region",
    "parse_robust_tables",
    "parse_uncertainty",
]

MAX_SAMPLES = 10_000_000
"""Most samples a config may ask for."""
MAX_GRID = 1_000_000
"""Most grid points of a region of attraction."""

_UNITS = {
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
}


PLANT_KEYS: dict[str, tuple[str, ...]] = {
    "motor": ("kt", "resistance", "supply_voltage"),
    "sensors": tuple(SENSOR_KEYS),
    "firmware": ("delay",),
}
"""The firmware-model keys that may vary, by table (``[uncertainty.<table>]``)."""


def _percent(t: Table, key: str, value: Any, what: str) -> float:
    """``"20%"`` -> 0.2, in (0, 1)."""
    expected = f'expected a percentage such as "20%" in (0%, 100%) ({what})'
    if not isinstance(value, str) or not value.strip().endswith("%"):
        raise t.error(key, value, expected)
    try:
        f = float(value.strip()[:-1]) / 100.0
    except ValueError:
        raise t.error(key, value, expected) from None
    if not (0.0 < f < 1.0):
        raise t.error(key, value, expected)
    return f


def _distribution(t: Table, key: str, plant: PlantParameter | None = None) -> Distribution:
    value = t.raw(key)
    unit = _UNITS[key] if plant is None else RANGES.get(plant.name, _DELAY).unit
    if plant is not None and plant.nominal == 0 and not (isinstance(value, dict) and set(value) == {"uniform"}):
        raise t.error(
            key, value, f"the nominal {plant.name} is 0, so a relative spread is 0: give {{ uniform = [low, high] }}"
        )
    if isinstance(value, str):
        return Relative(fraction=_percent(t, key, value, f"uniform +/- that fraction of the nominal {key}"))
    if isinstance(value, dict):
        if set(value) == {"normal"}:
            return Normal(fraction=_percent(t, key, value["normal"], f"standard deviation of {key}"))
        if set(value) == {"uniform"}:
            b = value["uniform"]
            ok = (
                isinstance(b, list)
                and len(b) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in b)
            )
            lo, hi, name = (plant.low, plant.high, plant.name) if plant else (*_robot_range(key), key)
            if not ok or not (lo <= b[0] < b[1] <= hi):
                raise ConfigError(
                    f"{t.source}: {t.key(key)}.uniform = {fmt_toml_value(b)}: expected [low, high] with "
                    f"{lo:g} <= low < high <= {hi:g} ({name} in {unit})"
                )
            return Uniform(low=float(b[0]), high=float(b[1]))
    raise t.error(
        key, value, f'expected "P%" (uniform), {{ normal = "P%" }} or {{ uniform = [low, high] }} ({key} in {unit})'
    )


def _robot_range(key: str) -> tuple[float, float]:
    """The interval ``[robot] key`` must lie in (:mod:`.bounds`)."""
    rng = RANGES[f"robot.{key}"]
    return rng.lo, rng.hi


_DELAY = RANGES["analysis.delay"]  # the unit of firmware.delay (its range is the firmware's own)


def _plant_nominal(
    t: Table,
    table: str,
    key: str,
    firmware: FirmwareSettings | None,
    sensors: SensorModel | None,
    motor: MotorModel | None,
) -> PlantParameter:
    """Nominal value and accepted interval of ``[uncertainty.<table>] <key>``."""
    name = f"{table}.{key}"
    if firmware is None:
        raise t.error(key, t.data[key], f"needs a [firmware] table: {name} varies the firmware-faithful loop")
    if table == "firmware":
        return PlantParameter(name=name, nominal=firmware.delay, low=0.0, high=MAX_DELAY_SAMPLES * firmware.sample_time)
    rng = RANGES[name]
    if table == "motor":
        if motor is None:
            raise t.error(key, t.data[key], "[motor] is not set: there is no nominal motor to vary")
        return PlantParameter(name=name, nominal=float(getattr(motor, key)), low=rng.lo, high=rng.hi)
    model = sensors if sensors is not None else SensorModel()
    return PlantParameter(name=name, nominal=sensor_value(model, key), low=rng.lo, high=rng.hi)


def parse_uncertainty(
    t: Table | None,
    robot: RobotParams,
    firmware: FirmwareSettings | None = None,
    sensors: SensorModel | None = None,
    motor: MotorModel | None = None,
) -> Uncertainty | None:
    """The ``[uncertainty]`` table (``None`` when absent), its firmware-model sub-tables included."""
    if t is None:
        return None
    t.declare("samples", "seed", *ROBOT_KEYS, *PLANT_KEYS)
    samples = t.number(
        "samples",
        "number of sampled robots",
        default=1000,
        check=lambda v: v == int(v) and 1 <= v <= MAX_SAMPLES,
        expected=f"a whole number in [1, {MAX_SAMPLES:g}]",
    )
    seed = t.number(
        "seed", "seed of the draw", default=1, check=lambda v: v == int(v) and v >= 0, expected="a whole number >= 0"
    )
    params: list[tuple[str, Distribution]] = []
    for key in ROBOT_KEYS:
        if not t.has(key):
            continue
        if getattr(robot, key) is None:
            raise t.error(key, t.data[key], f"robot.{key} is not set: there is no nominal value to vary")
        params.append((key, _distribution(t, key)))
    plant: list[PlantParameter] = []
    for table, keys in PLANT_KEYS.items():
        sub = t.sub(table, required=False)
        if sub is None:
            continue
        sub.declare(*keys)
        for key in keys:
            if sub.has(key):
                p = _plant_nominal(sub, table, key, firmware, sensors, motor)
                plant.append(p)
                params.append((p.name, _distribution(sub, key, p)))
        sub.finish()
    t.finish()
    assert samples is not None and seed is not None
    ranges = tuple((name, *_robot_range(name)) for name, _ in params if name in ROBOT_KEYS)
    return Uncertainty(
        samples=int(samples), seed=int(seed), parameters=tuple(params), plant=tuple(plant), robot_ranges=ranges
    )


def _range(t: Table, key: str, what: str, default: tuple[float, float]) -> tuple[float, float]:
    if not t.has(key):
        return default
    v = t.raw(key)
    if (
        not isinstance(v, list)
        or len(v) != 2
        or any(isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) for c in v)
        or not v[0] < v[1]
    ):
        raise t.error(key, v, f"expected [low, high], two numbers with low < high ({what})")
    return float(v[0]), float(v[1])


def parse_region(t: Table | None, fall_deg: float) -> RegionSettings | None:
    """``[robust.region]`` inside the ``[robust]`` table (``None`` when absent)."""
    if t is None:
        return None
    t.declare("region")
    r = t.sub("region", required=False)
    if r is None:
        t.finish()
        return None
    r.declare("tilt_deg", "tilt_rate_deg_s", "points", "speed", "duration")
    d = RegionSettings()
    tilt = _range(r, "tilt_deg", "initial tilt, degrees", d.tilt_deg)
    if max(abs(tilt[0]), abs(tilt[1])) >= 90.0:
        raise r.error("tilt_deg", list(tilt), "must lie inside (-90, 90) degrees")
    rate = _range(r, "tilt_rate_deg_s", "initial tilt rate, degrees/s", d.tilt_rate_deg_s)
    points = d.points
    if r.has("points"):
        p = r.raw("points")
        if (
            not isinstance(p, list)
            or len(p) != 2
            or any(isinstance(c, bool) or not isinstance(c, int) or c < 2 for c in p)
            or p[0] * p[1] > MAX_GRID
        ):
            raise r.error(
                "points", p, f"expected [n_tilt, n_rate], two whole numbers >= 2 with at most {MAX_GRID:g} in all"
            )
        points = (int(p[0]), int(p[1]))
    speed = r.number("speed", "initial path velocity, m/s", default=d.speed)
    duration = r.positive("duration", "simulated time per start, s", default=d.duration)
    r.finish()
    t.finish()
    assert speed is not None and duration is not None
    del fall_deg  # the fall limit of [simulation] applies as it is
    return RegionSettings(tilt_deg=tilt, tilt_rate_deg_s=rate, points=points, speed=speed, duration=duration)


def parse_robust_tables(
    top: Table,
    robot: RobotParams,
    fall_deg: float,
    firmware: FirmwareSettings | None = None,
    sensors: SensorModel | None = None,
    motor: MotorModel | None = None,
) -> dict[str, Any]:
    """``uncertainty`` and ``region`` (the :class:`~balbot_cli.config.Config` fields) from the top-level table."""
    top.declare("uncertainty", "robust")
    return {
        "uncertainty": parse_uncertainty(top.sub("uncertainty", required=False), robot, firmware, sensors, motor),
        "region": parse_region(top.sub("robust", required=False), fall_deg),
    }
