"""The ``[firmware]``, ``[sensors]`` and ``[motor]`` tables: how the firmware runs the controller.

``[firmware]`` (sample time, delay, velocity filter, ``max_hold`` of the fault policy)
switches ``simulate``, ``check`` and ``report`` to the firmware-faithful loop and is the
default sample time and delay of the sampled-loop analysis (``[analysis]
sample_time``/``delay`` may repeat them, but not contradict them). ``[sensors]`` and
``[motor]`` are optional and need ``[firmware]``. All SI; keys ending in ``_deg``/``_dps``
are degrees and degrees per second.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from ..controller.sampled import DEFAULT_MAX_HOLD, Excitation
from ..errors import ConfigError
from ..simulation import FirmwareSettings, MotorModel, SensorModel
from .bounds import RANGES
from .reader import Table
from .schema import AnalysisSettings, Scenario
from .targets import MCU_TARGETS

__all__ = [
    "MAX_DELAY_SAMPLES",
    "MAX_FIRMWARE_SAMPLES",
    "MAX_HOLD",
    "MAX_SAMPLE_TIME",
    "SENSOR_KEYS",
    "firmware_with",
    "read_firmware",
    "sensor_value",
    "sensors_with",
]

MAX_SAMPLE_TIME = 1.0
"""Longest controller period, s."""
MAX_DELAY_SAMPLES = 200
"""Longest delay, in samples (the sampled analysis holds one state per sample)."""
MAX_MOTOR_DAMPING = 1e4
"""Largest back-EMF damping kt^2 / R of a wheel motor, N m s/rad (hub motors: about 1-100)."""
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


MAX_HOLD = 1000
"""Most samples ``[firmware] max_hold`` may bridge (the C export counts them in a ``uint16_t``)."""


def _firmware(t: Table) -> FirmwareSettings:
    t.declare("sample_time", "delay", "velocity_cutoff_hz", "max_hold", "target", "excitation")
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
    cutoff = t.ranged(
        "velocity_cutoff_hz",
        "cut-off of the filter on v and theta', Hz",
        RANGES["firmware.velocity_cutoff_hz"],
        default=None,
    )
    if cutoff is not None and cutoff * ts >= 0.5:
        nyquist = f"{0.5 / ts:g} Hz"
        raise t.error("velocity_cutoff_hz", cutoff, f"must be below the Nyquist frequency {nyquist}")
    max_hold = _integer(
        t,
        "max_hold",
        "samples a non-finite measurement is bridged by its last finite value",
        minimum=0,
        default=DEFAULT_MAX_HOLD,
    )
    assert max_hold is not None
    if max_hold > MAX_HOLD:
        raise t.error("max_hold", max_hold, f"expected a whole number in [0, {MAX_HOLD}] (samples)")
    target = t.string("target", "the microcontroller the firmware runs on", choices=tuple(MCU_TARGETS), default=None)
    et = t.sub("excitation", required=False)
    excitation = None if et is None else _excitation(et, ts)
    t.finish()
    return FirmwareSettings(
        sample_time=ts,
        delay=delay,
        velocity_cutoff_hz=cutoff,
        max_hold=max_hold,
        target=target,
        excitation=excitation,
    )


MAX_EXCITATION = 1e4
"""Largest ``[firmware.excitation] amplitude``, N m."""


def _excitation(t: Table, ts: float) -> Excitation:
    """``[firmware.excitation]``: amplitude (N m), period, start, stop (s), seed; in samples of ``ts``."""
    t.declare("amplitude", "period", "seed", "start", "stop")
    amplitude = t.number(
        "amplitude",
        "the PRBS torque added to u1 and u2, N m",
        check=lambda v: 0 < v <= MAX_EXCITATION,
        expected=f"in (0, {MAX_EXCITATION:g}] N m",
    )

    def samples(name: str, what: str, value: float) -> int:
        n = round(value / ts)
        if abs(value / ts - n) > 1e-6 * max(1.0, abs(n)):
            raise t.error(name, value, f"expected a whole number of samples of sample_time = {ts:g} s ({what})")
        return int(n)

    period = t.number(
        "period",
        "time between the PRBS's sign changes, s",
        check=lambda v: ts * (1 - 1e-9) <= v <= MAX_FIRMWARE_SAMPLES * ts,
        expected=f"at least sample_time = {ts:g} s",
    )
    start = t.number("start", "when the excitation starts, s", default=0.0, check=lambda v: v >= 0, expected=">= 0")
    stop = t.number(
        "stop", "when it stops, s", default=None, check=lambda v: v > start, expected=f"> start = {start:g} s"
    )
    seed = _integer(t, "seed", "seed of the PRBS", minimum=0, default=1)
    assert seed is not None
    if seed >= 2**32:
        raise t.error("seed", seed, "expected a whole number in [0, 2^32) (the seed of a 32-bit LFSR)")
    t.finish()
    return Excitation(
        amplitude=float(amplitude),
        period=samples("period", "the PRBS changes sign at samples", period),
        start=samples("start", "it starts at a sample", start),
        stop=-1 if stop is None else samples("stop", "it stops at a sample", stop),
        lfsr0=Excitation.seed_state(seed),
    )


def _sensors(t: Table) -> SensorModel:
    t.declare(
        "tilt_noise_deg",
        "gyro_noise_dps",
        "gyro_bias_dps",
        "encoder_cpr",
        "yaw_rate",
        "seed",
        "dropout_rate",
        "tilt_offset_deg",
    )

    def sd(name: str, what: str) -> float:
        return math.radians(t.ranged(name, what, RANGES[f"sensors.{name}"], default=0.0))

    s = SensorModel(
        tilt_noise=sd("tilt_noise_deg", "sd of the tilt estimate, degrees"),
        gyro_noise=sd("gyro_noise_dps", "sd of the gyro rate measurements, deg/s"),
        gyro_bias=math.radians(
            t.ranged(
                "gyro_bias_dps",
                "bias of the gyro rate measurements, deg/s",
                RANGES["sensors.gyro_bias_dps"],
                default=0.0,
            )
        ),
        encoder_cpr=_integer(t, "encoder_cpr", "encoder counts per wheel revolution", minimum=1, default=None),
        yaw_rate=t.string("yaw_rate", "source of theta'", choices=("encoders", "gyro"), default="encoders"),
        seed=_integer(t, "seed", "seed of the sensor noise", minimum=0, default=0) or 0,
        dropout_rate=t.ranged(
            "dropout_rate",
            "probability that a measurement field of a sample is lost (NaN)",
            RANGES["sensors.dropout_rate"],
            default=0.0,
        ),
        tilt_offset=math.radians(
            t.ranged(
                "tilt_offset_deg",
                "the IMU's mounting offset (measured tilt = alpha + offset), degrees",
                RANGES["sensors.tilt_offset_deg"],
                default=0.0,
            )
        ),
    )
    t.finish()
    return s


SENSOR_KEYS: dict[str, str] = {
    "tilt_noise_deg": "tilt_noise",
    "gyro_noise_dps": "gyro_noise",
    "gyro_bias_dps": "gyro_bias",
    "dropout_rate": "dropout_rate",
    "tilt_offset_deg": "tilt_offset",
}
"""The ``[sensors]`` keys ``[uncertainty.sensors]`` may vary, and the :class:`SensorModel` field of each."""


def sensor_value(model: SensorModel, key: str) -> float:
    """A :data:`SENSOR_KEYS` key's value in the config's unit (degrees for ``_deg``/``_dps``)."""
    value = float(getattr(model, SENSOR_KEYS[key]))
    return math.degrees(value) if key.endswith(("_deg", "_dps")) else value


def sensors_with(model: SensorModel | None, values: Mapping[str, float]) -> SensorModel:
    """``model`` (or the default sensors) with :data:`SENSOR_KEYS` keys set from config-unit ``values``.

    Converted as the loader converts them, so a robust sample exported as a config runs the
    same sensors.
    """
    fields: dict[str, Any] = {
        SENSOR_KEYS[key]: math.radians(v) if key.endswith(("_deg", "_dps")) else float(v) for key, v in values.items()
    }
    return replace(model if model is not None else SensorModel(), **fields)


def firmware_with(firmware: FirmwareSettings, values: Mapping[str, float]) -> FirmwareSettings:
    """``firmware`` with the ``[uncertainty.firmware]`` keys (``delay``, s) set from ``values``."""
    return replace(firmware, delay=float(values.get("delay", firmware.delay)))


def _motor(t: Table) -> MotorModel:
    t.declare("kt", "resistance", "supply_voltage")
    m = MotorModel(
        kt=t.ranged("kt", "torque constant at the wheel, gear included, N m/A", RANGES["motor.kt"]),
        resistance=t.ranged("resistance", "winding resistance, ohm", RANGES["motor.resistance"]),
        supply_voltage=t.ranged("supply_voltage", "supply voltage, V", RANGES["motor.supply_voltage"]),
    )
    damping = m.kt**2 / m.resistance
    if damping > MAX_MOTOR_DAMPING:
        raise t.error(
            "kt",
            m.kt,
            f"with resistance = {m.resistance:g} ohm the motor's back-EMF damping kt^2/R = {damping:.3g} N m s/rad "
            f"exceeds {MAX_MOTOR_DAMPING:g} (no real wheel motor; the simulation would be stiff beyond reach)",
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
