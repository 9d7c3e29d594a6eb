"""The ``[firmware]``, ``[sensors]`` and ``[motor]`` tables: how the firmware runs the controller.

``[firmware]`` (sample time, delay, velocity filter) switches ``simulate``, ``check`` and
``report`` to the firmware-faithful loop and is the default sample time and delay of the
sampled-loop analysis (``[analysis] sample_time``/``delay`` may repeat them, but not
contradict them). ``[sensors]`` and ``[motor]`` are optional and need ``[firmware]``.
All SI; keys ending in ``_deg``/``_dps`` are degrees and degrees per second.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..errors import ConfigError
from ..simulation import FirmwareSettings, MotorModel, SensorModel
from .reader import Table
from .schema import AnalysisSettings, Scenario

__all__ = ["MAX_DELAY_SAMPLES", "MAX_FIRMWARE_SAMPLES", "MAX_SAMPLE_TIME", "read_firmware"]

MAX_SAMPLE_TIME = 1.0
"""Longest controller period, s."""
MAX_DELAY_SAMPLES = 200
"""Longest delay, in samples (the sampled analysis holds one state per sample)."""
MAX_FIRMWARE_SAMPLES = 1e7
"""Most controller samples a scenario may ask for."""


def _integer(t: Table, name: str, what: str, *, minimum: int, default: int | None) -> int | None:
    t.asked.add(name)
    if not t.has(name):
        return default
    v = t.raw(name)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise t.error(name, v, f"expected a whole number >= {minimum} ({what})")
    return v


def _firmware(t: Table) -> FirmwareSettings:
    t.declare("sample_time", "delay", "velocity_cutoff_hz")
    ts = t.number(
        "sample_time",
        "controller period, s",
        check=lambda v: 0 < v <= MAX_SAMPLE_TIME,
        expected=f"in (0, {MAX_SAMPLE_TIME:g}]",
    )
    delay = t.number(
        "delay",
        "from sampling the sensors to applying the torque, s",
        default=0.0,
        check=lambda v: 0 <= v <= MAX_DELAY_SAMPLES * ts,
        expected=f"in [0, {MAX_DELAY_SAMPLES} x sample_time = {MAX_DELAY_SAMPLES * ts:g}]",
    )
    cutoff = t.positive("velocity_cutoff_hz", "cut-off of the filter on v and theta', Hz", default=None)
    if cutoff is not None and cutoff * ts >= 0.5:
        nyquist = f"{0.5 / ts:g} Hz"
        raise t.error("velocity_cutoff_hz", cutoff, f"must be below the Nyquist frequency {nyquist}")
    t.finish()
    return FirmwareSettings(sample_time=ts, delay=delay, velocity_cutoff_hz=cutoff)


def _sensors(t: Table) -> SensorModel:
    t.declare("tilt_noise_deg", "gyro_noise_dps", "gyro_bias_dps", "encoder_cpr", "yaw_rate", "seed")

    def sd(name: str, what: str) -> float:
        return math.radians(t.number(name, what, default=0.0, check=lambda v: v >= 0, expected=">= 0"))

    s = SensorModel(
        tilt_noise=sd("tilt_noise_deg", "sd of the tilt estimate, degrees"),
        gyro_noise=sd("gyro_noise_dps", "sd of the gyro rate measurements, deg/s"),
        gyro_bias=math.radians(t.number("gyro_bias_dps", "bias of the gyro rate measurements, deg/s", default=0.0)),
        encoder_cpr=_integer(t, "encoder_cpr", "encoder counts per wheel revolution", minimum=1, default=None),
        yaw_rate=t.string("yaw_rate", "source of theta'", choices=("encoders", "gyro"), default="encoders"),
        seed=_integer(t, "seed", "seed of the sensor noise", minimum=0, default=0) or 0,
    )
    t.finish()
    return s


def _motor(t: Table) -> MotorModel:
    t.declare("kt", "resistance", "supply_voltage")
    m = MotorModel(
        kt=t.positive("kt", "torque constant at the wheel, gear included, N m/A"),
        resistance=t.positive("resistance", "winding resistance, ohm"),
        supply_voltage=t.positive("supply_voltage", "supply voltage, V"),
    )
    t.finish()
    return m


def read_firmware(
    top: Table, analysis: AnalysisSettings, scenarios: tuple[Scenario, ...]
) -> tuple[FirmwareSettings | None, SensorModel | None, MotorModel | None, AnalysisSettings]:
    """Read ``[firmware]``, ``[sensors]``, ``[motor]``; returns them and the analysis settings.

    The analysis takes the firmware's sample time and delay when ``[analysis]`` does not
    give them; a different value in ``[analysis]`` is a ConfigError naming both keys.
    """
    top.declare("firmware", "sensors", "motor")
    ft = top.sub("firmware", required=False)
    st = top.sub("sensors", required=False)
    mt = top.sub("motor", required=False)
    if ft is None:
        for other in (st, mt):
            if other is not None:
                raise ConfigError(
                    f"{top.source}: {other.path}: needs a [firmware] table (sample_time) to run the firmware loop"
                )
        return None, None, None, analysis
    fw = _firmware(ft)
    sensors = None if st is None else _sensors(st)
    motor = None if mt is None else _motor(mt)
    for s in scenarios:
        if s.duration / fw.sample_time > MAX_FIRMWARE_SAMPLES:
            raise ft.error(
                "sample_time",
                fw.sample_time,
                f"gives more than {MAX_FIRMWARE_SAMPLES:g} controller samples in scenario {s.name!r} "
                f"({s.duration:g} s)",
            )
    at = top.data.get("analysis", {})
    at = at if isinstance(at, dict) else {}
    for key, mine in (("sample_time", fw.sample_time), ("delay", fw.delay)):
        if key in at and float(at[key]) != mine:
            raise ConfigError(
                f"{top.source}: analysis.{key} = {at[key]!r} conflicts with firmware.{key} = {mine:g}: "
                "the sampled analysis checks the firmware's loop; give the value once, in [firmware]"
            )
    return fw, sensors, motor, replace(analysis, sample_time=fw.sample_time, delay=fw.delay)
