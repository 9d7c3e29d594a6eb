"""``balbot identify`` and ``[model_validation]`` on a config: the robot from its logs, the logs on the robot.

The config gives what the core's :mod:`balbot_cli.identify` needs: the robot (the start,
and every key not fitted), the sensor nuisances' start (``[sensors]`` ``gyro_bias_dps``,
``tilt_offset_deg``), the delay of a row's torque (``[firmware] delay``; 0 without
``[firmware]``), the fall limit, how the logs' columns are read (``[identify]``).
:func:`identified_config` writes an identification back into a config (``--write``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from ..config import Config
from ..config.bounds import RANGES
from ..config.edit import checked, with_settings
from ..config.firmware import sensor_value
from ..config.reader import did_you_mean
from ..errors import ConfigError
from ..identify import (
    DEFAULT_HORIZON,
    FIT_KEYS,
    SENSOR_KEYS,
    IdentifyResult,
    KeyEstimate,
    LogFit,
    Telemetry,
    identify,
    model_fit,
    nuisances_from,
    parse_telemetry,
    telemetry_from_firmware,
)
from ..simulation import SampledControllerLike, SimResult
from .from_config import simulate_scenario

__all__ = [
    "IdentifiedConfig",
    "firmware_delay",
    "fit_keys",
    "identified_config",
    "identify_config",
    "read_logs",
    "replay_logs",
    "telemetry_comments",
    "telemetry_run",
]

SENSOR_TABLE_KEYS = ("tilt_noise_deg", "gyro_noise_dps", "encoder_cpr", "yaw_rate", "seed", "dropout_rate")
"""``[sensors]`` keys that identify does not fit (only the gyro bias and the mounting offset)."""


def firmware_delay(config: Config) -> float:
    """From a log row's sample to its torque acting, s: ``[firmware] delay``, 0 without ``[firmware]``."""
    return 0.0 if config.firmware is None else config.firmware.delay


def fit_keys(config: Config, text: str, option: str = "--fit") -> tuple[str, ...]:
    """The keys of ``--fit`` (comma-separated), checked against what a log of ``config``'s robot can fit.

    Raises
    ------
    ConfigError
        For no key, an unknown key, a ``[sensors]`` key identify does not fit, or
        ``tau_max`` (the logs hold the torques applied: no fit can see the limit).
    """
    items = [k.strip() for k in text.split(",")]
    if not any(items):
        raise ConfigError(f"{option} {text!r}: no key (expected comma-separated keys, e.g. l,Jy,gyro_bias_dps)")
    out: list[str] = []
    for key in items:
        if not key:
            raise ConfigError(f"{option} {text!r}: an empty item (expected comma-separated keys, e.g. l,Jy)")
        if key == "tau_max":
            raise ConfigError(
                f"{option} {text!r}: tau_max cannot be fitted: it is not in the equations of motion "
                "(a log holds the torques applied, after any limit); measure it"
            )
        if key in SENSOR_TABLE_KEYS:
            raise ConfigError(
                f"{option} {text!r}: [sensors] {key} cannot be fitted: identify fits the sensors' "
                f"{' and '.join(SENSOR_KEYS)} (the noise is estimated from the residuals)"
            )
        if key not in FIT_KEYS:
            hint = did_you_mean(key, list(FIT_KEYS))
            raise ConfigError(f"{option} {text!r}: unknown key {key!r}{hint} (expected any of {', '.join(FIT_KEYS)})")
        if key not in out:
            out.append(key)
    return tuple(out)


def read_logs(config: Config, files: Sequence[tuple[str, bytes | str]]) -> tuple[Telemetry, ...]:
    """The logs ``(name, content)`` read as ``balbot-telemetry/1`` with the config's ``[identify]`` columns.

    Raises
    ------
    TelemetryError
        For a log that cannot be read (file, line and column named).
    """
    return tuple(parse_telemetry(data, source=name, columns=config.identify) for name, data in files)


def identify_config(
    config: Config,
    logs: Sequence[Telemetry],
    *,
    fit: Sequence[str],
    validate: Sequence[Telemetry] = (),
    horizon: float = DEFAULT_HORIZON,
) -> IdentifyResult:
    """:func:`balbot_cli.identify.identify` of ``fit`` on the config's robot (see the module notes).

    Raises
    ------
    TelemetryError
        A log too short for the horizon, or one in which the robot fell.
    NumericalError
        The estimator does not converge, or the start's prediction diverges.
    """
    return identify(
        logs,
        robot=config.robot,
        fit=fit,
        nuisances=nuisances_from(config.sensors),
        horizon=horizon,
        validate=validate,
        delay=firmware_delay(config),
        fall_deg=config.simulation.fall_deg,
    )


def replay_logs(config: Config) -> tuple[LogFit, ...]:
    """``[model_validation]``: each log replayed on the config's robot (:func:`~balbot_cli.identify.model_fit`:
    only the initial states and the sensor nuisances free); empty without the table."""
    mv = config.model_validation
    if mv is None:
        return ()
    start = nuisances_from(config.sensors)
    return tuple(
        model_fit(
            log,
            robot=config.robot,
            nuisances=start,
            horizon=mv.horizon,
            delay=firmware_delay(config),
            fall_deg=config.simulation.fall_deg,
            role="replay",
        )
        for log in mv.logs
    )


def telemetry_run(
    config: Config,
    name: str,
    *,
    controller: SampledControllerLike | None = None,
    progress: Callable[[float], None] | None = None,
    option: str = "--telemetry",
) -> tuple[SimResult, Telemetry]:
    """Scenario ``name`` run as the firmware runs it, and the ``balbot-telemetry/1`` log it would print.

    The run is logged at every controller sample (``[simulation] output_dt`` made the
    largest divisor of the sample time not above it, when it is not one already); the log
    holds what the controller saw and the torques it commanded
    (:func:`~balbot_cli.identify.telemetry_from_firmware`), its ``# `` lines say where it
    came from.

    Raises
    ------
    ConfigError
        Without ``[firmware]`` (the log is the firmware's samples), or with
        ``[sensors] dropout_rate`` (a lost measurement is a NaN, which a log cannot hold).
    """
    fw = config.firmware
    if fw is None:
        raise ConfigError(
            f"{option}: needs a [firmware] table in {config.source}: the log is the firmware's samples "
            "(sample time, delay, sensors)"
        )
    if config.sensors is not None and config.sensors.dropout_rate > 0.0:
        raise ConfigError(
            f"{option}: [sensors] dropout_rate = {config.sensors.dropout_rate:g} in {config.source} loses "
            "measurements (NaN), which a balbot-telemetry/1 log cannot hold; set it to 0 for a log"
        )
    ts = fw.sample_time
    per = math.ceil(ts / config.simulation.output_dt - 1e-9)
    logged = replace(config, simulation=replace(config.simulation, output_dt=ts / per))
    res = simulate_scenario(logged, name, controller=controller, progress=progress)
    log = telemetry_from_firmware(res, firmware=fw, sensors=config.sensors, source=name)
    return res, log


def telemetry_comments(config: Config, name: str) -> tuple[str, ...]:
    """The provenance lines of a log of :func:`telemetry_run` (written as ``# `` lines)."""
    fw = config.firmware
    assert fw is not None
    lines = [
        f"balbot simulate {name} --telemetry: scenario {name} of {config.source}, as the firmware runs it",
        f"sample_time {fw.sample_time!r} s; a row's torque acts from t + delay = t + {fw.delay!r} s ([firmware] delay)",
    ]
    if fw.excitation is not None:
        e = fw.excitation
        lines.append(f"[firmware.excitation] PRBS amplitude {e.amplitude!r} N m, a new level every {e.period} samples")
    return tuple(lines)


# --------------------------------------------------------------------------- --write


@dataclass(frozen=True, kw_only=True)
class IdentifiedConfig:
    """A config's text with an identification written into it.

    Attributes
    ----------
    text : str
        The new text (loaded by balbot as it is before it is returned).
    written : tuple of str
        The keys written (value, and its ``[uncertainty]`` entry).
    skipped : tuple of (str, str)
        The fitted keys not written, and why.
    """

    text: str
    written: tuple[str, ...]
    skipped: tuple[tuple[str, str], ...]


NOTE = "balbot identify"
"""Who wrote a value (the comment beside it; the next write replaces it)."""


def _spread(e: KeyEstimate) -> dict[str, object] | None:
    """The ``[uncertainty]`` entry of an estimate: ``{ normal = "x%" }`` from its sd.

    A sensor key whose sd is not below its value (a bias near 0) gets
    ``{ uniform = [lo, hi] }`` of the same sd (half-width sqrt(3) sd) inside the key's
    range instead; ``None`` for an sd of 0.
    """
    assert e.value is not None and e.sd is not None
    rel = e.relative_sd
    if e.sd == 0.0:
        return None
    if rel is not None and rel < 1.0:
        return {"normal": f"{100.0 * rel:.4g}%"}
    rng = RANGES[f"sensors.{e.key}"]
    half = math.sqrt(3.0) * e.sd
    return {"uniform": [max(rng.lo, e.value - half), min(rng.hi, e.value + half)]}


def identified_config(
    target: Config, start: Config, result: IdentifyResult, *, folder: Path | None, option: str = "--write"
) -> IdentifiedConfig:
    """``target``'s text with ``result``'s estimates in ``[robot]`` / ``[sensors]`` and their sds in ``[uncertainty]``.

    Each identifiable key's value is set (its comment kept, noted), and its
    ``[uncertainty]`` (``[uncertainty.sensors]``) entry becomes ``{ normal = "x%" }`` of
    its sd (:func:`_spread`), so that ``balbot robust`` sweeps the robot as measured. A key
    the logs do not determine is not written; nor a sensor key into a config without
    ``[firmware]`` (``[sensors]`` needs it). The text is loaded as balbot loads the file
    (``folder``: where its data files are) and must give the values written.

    Raises
    ------
    ConfigError
        When ``target``'s robot or sensor nuisances are not those of ``start``, the config
        the estimates started from (the keys not fitted are held at its values), or the
        written text does not load.
    """
    if target.robot != start.robot or nuisances_from(target.sensors) != nuisances_from(start.sensors):
        raise ConfigError(
            f"{option} {target.source}: its [robot] or [sensors] differ from the config the estimates started "
            f"from; identify with --config {target.source}"
        )
    settings: list[tuple[str, str, object, str | None]] = []
    written: list[str] = []
    skipped: list[tuple[str, str]] = []
    for e in result.estimates:
        if not e.identifiable or e.value is None or e.sd is None:
            skipped.append((e.key, f"not identifiable: {e.reason or 'the logs do not determine it'}"))
            continue
        sensor = e.key in SENSOR_KEYS
        if sensor and target.firmware is None:
            skipped.append((e.key, f"[sensors] needs a [firmware] table, which {target.source} has not"))
            continue
        table = "sensors" if sensor else "robot"
        sd = f"{e.sd:.3g} {e.unit}"
        settings.append((table, e.key, float(e.value), f"{NOTE}: sd {sd}"))
        spread = _spread(e)
        if spread is not None:
            utable = "uncertainty.sensors" if sensor else "uncertainty"
            settings.append((utable, e.key, spread, f"{NOTE}: the sd of the estimate, {sd}"))
        written.append(e.key)
    text = with_settings(target.text, settings)
    values = {key: value for table, key, value, _ in settings if not table.startswith("uncertainty")}

    def survived(cfg: Config) -> bool:
        for key, value in values.items():
            assert isinstance(value, float)
            if key in SENSOR_KEYS:
                assert cfg.sensors is not None
                if not math.isclose(sensor_value(cfg.sensors, key), value, rel_tol=1e-12, abs_tol=1e-15):
                    return False
            elif getattr(cfg.robot, key) != value:
                return False
        spread = {name for name, _ in cfg.uncertainty.parameters} if cfg.uncertainty is not None else set()
        wanted = {k if t == "uncertainty" else f"sensors.{k}" for t, k, _, _ in settings if t.startswith("uncertainty")}
        return wanted <= spread

    where = f"{option} {target.source}: the estimates"
    return IdentifiedConfig(
        text=checked(text, target.source, folder, survived, where), written=tuple(written), skipped=tuple(skipped)
    )
