"""The ``[identify]`` and ``[model_validation]`` tables: how telemetry logs are read, and the logs the gate replays.

``[identify]`` says how a robot's own logs (``balbot-telemetry/1``, :mod:`balbot_cli.identify.telemetry`)
are read, by ``balbot identify`` and by ``[model_validation]``::

    [identify]
    encoder_cpr = 2048                 # counts per wheel revolution, for the unit "counts"
                                       # (default: [sensors] encoder_cpr)
    ignore = ["vbat", "loop_us"]       # columns of the logs that are not telemetry
    [identify.columns]                 # channel = { column = "its name in the file", unit = "..." }
    tilt = { column = "pitch", unit = "deg" }
    tilt_rate = { column = "gyro_y", unit = "deg/s" }
    phi_right = { column = "enc_r", unit = "counts" }
    tau_left = "torque_l"              # a name alone: the format's unit (N m)

``[model_validation]`` names logs of the robot that ``balbot check`` replays on the
config's ``[robot]`` (only the initial states and the sensor nuisances free; the fit of
each is what ``min_model_fit`` limits)::

    [model_validation]
    logs = ["logs/run1.csv", "logs/run2.csv"]   # relative to this file
    horizon = 0.5                                # s, the prediction horizon of the fits

The logs are read and checked when the config is loaded (through the config's
:data:`~.waypoints.DataReader`: at the git revision for ``--baseline-ref``), so a bad log
is a one-line error naming the file, the line and the column.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..identify import (
    COLUMNS,
    DEFAULT_HORIZON,
    OPTIONAL_COLUMNS,
    ColumnSpec,
    Telemetry,
    TelemetryColumns,
    channel_units,
    check_log,
    parse_telemetry,
)
from ..simulation import FirmwareSettings, SensorModel
from .reader import Table, did_you_mean
from .waypoints import DataReader, read_local

__all__ = ["MAX_HORIZON", "ModelValidation", "read_identify", "read_model_validation"]

MAX_HORIZON = 60.0
"""Longest prediction horizon, s."""


@dataclass(frozen=True, kw_only=True)
class ModelValidation:
    """``[model_validation]``: the robot's own logs the gate replays on the config's robot.

    Attributes
    ----------
    files : tuple of str
        The logs as the config names them (relative to its folder): the name of each
        log in every output.
    logs : tuple of Telemetry
        The logs read (in SI), in the order of ``files``.
    horizon : float
        The prediction horizon of the fits, s.
    """

    files: tuple[str, ...]
    logs: tuple[Telemetry, ...] = field(compare=False, repr=False)
    horizon: float = DEFAULT_HORIZON


def _column(t: Table, channel: str) -> ColumnSpec:
    """One entry of ``[identify.columns]``: a name, or ``{ column = ..., unit = ... }``."""
    units = channel_units(channel)
    raw = t.raw(channel)
    if isinstance(raw, str):
        spec = ColumnSpec(raw, units[0])
    elif isinstance(raw, dict):
        sub = t.sub(channel).declare("column", "unit")
        spec = ColumnSpec(
            sub.string("column", "the column's name in the log", default=channel),
            sub.string("unit", f"the unit of {channel} in the log", default=units[0]),
        )
        if spec.unit not in units:
            raise sub.error("unit", spec.unit, f"expected {' or '.join(units)} (the units of {channel})")
        sub.finish()
    else:
        raise t.error(channel, raw, 'expected a column name or { column = "name", unit = "unit" }')
    if not spec.column.strip():
        raise t.error(channel, raw, "the column name is empty")
    return spec


def read_identify(t: Table | None, sensors: SensorModel | None) -> TelemetryColumns:
    """``[identify]``: how the logs' columns are read (``None``: the format's own names and units).

    Raises
    ------
    ConfigError
        For an unknown channel, a unit the channel cannot have, ``counts`` without an
        encoder resolution, or a malformed ``ignore``.
    """
    default_cpr = None if sensors is None else sensors.encoder_cpr
    if t is None:
        return TelemetryColumns(encoder_cpr=default_cpr)
    t.declare("encoder_cpr", "ignore", "columns")
    cpr = default_cpr
    if t.has("encoder_cpr"):
        raw = t.raw("encoder_cpr")
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < 1:
            raise t.error("encoder_cpr", raw, "expected a whole number >= 1 (encoder counts per wheel revolution)")
        cpr = raw
    ignore: tuple[str, ...] = ()
    if t.has("ignore"):
        raw = t.raw("ignore")
        if not isinstance(raw, list) or not all(isinstance(c, str) and c.strip() for c in raw):
            raise t.error("ignore", raw, "expected a list of column names (the logs' columns that are not telemetry)")
        ignore = tuple(raw)
    columns: dict[str, ColumnSpec] = {}
    ct = t.sub("columns", required=False)
    if ct is not None:
        channels = (*COLUMNS, *OPTIONAL_COLUMNS)
        for name in ct.data:
            if name not in channels:
                hint = did_you_mean(name, list(channels))
                raise ct.error(name, ct.data[name], f"unknown channel{hint} (known: {', '.join(channels)})")
            columns[name] = _column(ct, name)
        for name, spec in columns.items():
            if spec.unit == "counts" and cpr is None:
                problem = "unit 'counts' needs [identify] encoder_cpr (or [sensors] encoder_cpr)"
                raise ct.error(name, ct.data[name], problem)
        ct.finish()
    t.finish()
    return TelemetryColumns(columns=columns, encoder_cpr=cpr, ignore=ignore)


def read_model_validation(
    t: Table | None,
    *,
    base_dir: Path | None,
    read_file: DataReader | None,
    columns: TelemetryColumns,
    firmware: FirmwareSettings | None,
    fall_deg: float,
) -> ModelValidation | None:
    """``[model_validation]`` (``None`` when absent): its logs read through ``read_file`` and checked.

    Each log must be a ``balbot-telemetry/1`` log (read with ``columns``), at least one
    horizon long (after the delay of ``[firmware]``), and the robot must not fall in it.

    Raises
    ------
    ConfigError
        For a missing or malformed ``logs`` or ``horizon``, a log that cannot be read.
    TelemetryError
        For a log that is not a telemetry log or cannot be used (file, line, column named).
    """
    if t is None:
        return None
    t.declare("logs", "horizon")
    horizon = t.number(
        "horizon",
        "prediction horizon of the fits, s",
        default=DEFAULT_HORIZON,
        check=lambda v: 0 < v <= MAX_HORIZON,
        expected=f"in (0, {MAX_HORIZON:g}]",
    )
    if not t.has("logs"):
        raise t.missing("logs", 'the robot\'s telemetry logs, e.g. logs = ["logs/run1.csv"]')
    raw = t.raw("logs")
    if not isinstance(raw, list) or not raw or not all(isinstance(f, str) and f.strip() for f in raw):
        raise t.error("logs", raw, 'expected a list of one or more log files, e.g. ["logs/run1.csv"]')
    if len(set(raw)) != len(raw):
        raise t.error("logs", raw, "names a log twice")
    delay = 0.0 if firmware is None else firmware.delay
    logs = []
    for name in raw:
        path = Path(name)
        if not path.is_absolute():
            if base_dir is None:
                raise t.error("logs", name, "a relative path needs a config file to be relative to")
            path = base_dir / path
        try:
            text = (read_file or read_local)(path)
        except OSError as exc:
            raise t.error("logs", name, f"cannot read: {exc.strerror or exc}") from None
        except UnicodeDecodeError:
            raise t.error("logs", name, "not UTF-8 text (a balbot-telemetry/1 CSV log was expected)") from None
        log = parse_telemetry(text, source=name, columns=columns)
        check_log(log, horizon=horizon, delay=delay, fall_deg=fall_deg)
        logs.append(log)
    t.finish()
    return ModelValidation(files=tuple(raw), logs=tuple(logs), horizon=float(horizon))
