"""The ``balbot-telemetry/1`` log: one row per controller sample, as the firmware saw it.

A CSV text; lines starting with ``#`` (and blank lines) are comments; one header row;
one row per sample, the sample time uniform within 1 %:

=============  =====  ======================================================================
column         unit   meaning
=============  =====  ======================================================================
``t``          s      sample time
``tilt``       rad    IMU tilt estimate (alpha as the firmware sees it: alpha + mounting offset)
``tilt_rate``  rad/s  gyro rate about the axle (omega3 + gyro bias)
``phi_right``  rad    wheel 1 (right) angle relative to the body, from its encoder (any offset)
``phi_left``   rad    wheel 2 (left) angle relative to the body
``tau_right``  N m    torque the firmware commanded for wheel 1 at this sample
``tau_left``   N m    the same for wheel 2
``yaw_rate``   rad/s  optional: gyro z (omega5 + its bias)
=============  =====  ======================================================================

The torque of a row acts from ``t + delay`` to the next row's ``t + delay`` (zero-order
hold), ``delay`` being the firmware's from reading the sensors to the torque reaching the
motors (``[firmware] delay``; 0 reads the format literally: from this row's ``t`` to the
next row's).

A log in a user's own names and units is read through :class:`TelemetryColumns` (the
``[identify.columns]`` table: ``tilt = { column = "pitch", unit = "deg" }``). Units:
``s``; ``rad``, ``deg``, ``counts`` (encoders, with ``encoder_cpr``); ``rad/s``,
``deg/s``; ``N m``, ``mN m``. Everything is converted to SI on reading.

Parsing takes text or bytes, never a path (files are read by ``cli/``); every bad input
raises :class:`TelemetryError` naming the file, the line and the column.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import EXIT_USAGE, BalbotError
from ..model import OMEGA5, PHI1, PHI2
from ..simulation import FirmwareSettings, SensorModel, SimResult

__all__ = [
    "CHANNEL_UNITS",
    "COLUMNS",
    "OPTIONAL_COLUMNS",
    "TELEMETRY_FORMAT",
    "UNITS",
    "ColumnSpec",
    "Telemetry",
    "TelemetryColumns",
    "TelemetryError",
    "channel_units",
    "format_telemetry",
    "parse_telemetry",
    "telemetry_from_firmware",
]

TELEMETRY_FORMAT = "balbot-telemetry/1"
"""The format's name and version (first comment line of a log balbot writes)."""

COLUMNS: tuple[str, ...] = ("t", "tilt", "tilt_rate", "phi_right", "phi_left", "tau_right", "tau_left")
"""The required columns, in the order balbot writes them."""

OPTIONAL_COLUMNS: tuple[str, ...] = ("yaw_rate",)
"""Columns a log may have besides :data:`COLUMNS`."""

_KIND = {
    "t": "time",
    "tilt": "angle",
    "tilt_rate": "rate",
    "phi_right": "encoder",
    "phi_left": "encoder",
    "tau_right": "torque",
    "tau_left": "torque",
    "yaw_rate": "rate",
}
CHANNEL_UNITS: dict[str, tuple[str, ...]] = {
    "time": ("s",),
    "angle": ("rad", "deg"),
    "encoder": ("rad", "deg", "counts"),
    "rate": ("rad/s", "deg/s"),
    "torque": ("N m", "mN m"),
}
"""The units each kind of column may be given in (the first is the format's own)."""

UNITS: dict[str, float] = {
    "s": 1.0,
    "rad": 1.0,
    "deg": math.pi / 180.0,
    "rad/s": 1.0,
    "deg/s": math.pi / 180.0,
    "N m": 1.0,
    "mN m": 1e-3,
}
"""SI factor of each unit (``counts``: ``2 pi / encoder_cpr``, not listed)."""


def channel_units(channel: str) -> tuple[str, ...]:
    """The units a channel (:data:`COLUMNS`, :data:`OPTIONAL_COLUMNS`) may be given in, the format's own first.

    Raises
    ------
    KeyError
        For a name that is not a channel.
    """
    return CHANNEL_UNITS[_KIND[channel]]


SAMPLE_TIME_TOLERANCE = 0.01
"""How far one sample interval may differ from the log's (the median), relative."""


class TelemetryError(BalbotError, ValueError):
    """A telemetry log that cannot be read as ``balbot-telemetry/1`` (exit code 2).

    Attributes
    ----------
    file : str
        The log's name as given to the parser.
    line : int or None
        1-based line of the file (``None``: the whole log).
    column : str or None
        The column's name in the file (``None``: the whole row).
    """

    exit_code = EXIT_USAGE

    def __init__(self, file: str, line: int | None, column: str | None, problem: str) -> None:
        where = [file]
        if line is not None:
            where.append(f"line {line}")
        if column is not None:
            where.append(f"column {column!r}")
        super().__init__(f"{', '.join(where)}: {problem}")
        self.file, self.line, self.column = file, line, column


@dataclass(frozen=True)
class ColumnSpec:
    """Where a log keeps one channel: the column's name in the header and its unit."""

    column: str
    unit: str


@dataclass(frozen=True, kw_only=True)
class TelemetryColumns:
    """How to read a log's columns (``[identify.columns]``).

    Attributes
    ----------
    columns : mapping of str to ColumnSpec
        Channel (a name of :data:`COLUMNS` or :data:`OPTIONAL_COLUMNS`) to its column and
        unit in the file; channels not named are read under their own name in the
        format's unit.
    encoder_cpr : int or None
        Encoder counts per wheel revolution, for the unit ``counts``.
    ignore : tuple of str
        Columns of the file that are not telemetry (battery voltage, ...): skipped.
        Any other column the header has and no channel reads is an error.
    """

    columns: Mapping[str, ColumnSpec] = field(default_factory=dict)
    encoder_cpr: int | None = None
    ignore: tuple[str, ...] = ()

    def spec(self, channel: str) -> ColumnSpec:
        """The column and unit of ``channel``."""
        own = self.columns.get(channel)
        return own if own is not None else ColumnSpec(channel, CHANNEL_UNITS[_KIND[channel]][0])

    def factor(self, channel: str, source: str, line: int) -> float:
        """The SI factor of ``channel``'s unit; raises :class:`TelemetryError` for a bad one."""
        spec = self.spec(channel)
        allowed = CHANNEL_UNITS[_KIND[channel]]
        if spec.unit not in allowed:
            known = spec.unit in UNITS or spec.unit == "counts"
            problem = "is not a unit of" if known else "unknown unit for"
            raise TelemetryError(
                source, line, spec.column, f"{problem} {channel}: {spec.unit!r} (expected {' or '.join(allowed)})"
            )
        if spec.unit == "counts":
            cpr = self.encoder_cpr
            if cpr is None or cpr < 1:
                raise TelemetryError(source, line, spec.column, f"unit 'counts' needs encoder_cpr >= 1 (got {cpr!r})")
            return 2.0 * math.pi / cpr
        return UNITS[spec.unit]


@dataclass(frozen=True, kw_only=True)
class Telemetry:
    """One log in SI units (arrays read-only), the channels named after the paper.

    Attributes
    ----------
    source : str
        The log's name (the file, for messages).
    t : numpy.ndarray, shape (N,)
        Sample times, s.
    tilt, tilt_rate : numpy.ndarray, shape (N,)
        Measured alpha (rad) and alpha' (rad/s), offset and bias included.
    phi1, phi2 : numpy.ndarray, shape (N,)
        Right and left encoder angles relative to the body, rad (any offset).
    tau1, tau2 : numpy.ndarray, shape (N,)
        Right and left torque commands, N m (see the module notes for when they act).
    yaw_rate : numpy.ndarray or None
        Measured theta' (rad/s), bias included; ``None``: the log has none.
    lines : numpy.ndarray of int, shape (N,)
        The file line of each sample (1-based), for messages.
    sample_time : float
        Ts, s (the median interval).
    column_names : mapping of str to str
        The file's name of each channel's column (the format's own by default), for messages.
    """

    source: str
    t: np.ndarray
    tilt: np.ndarray
    tilt_rate: np.ndarray
    phi1: np.ndarray
    phi2: np.ndarray
    tau1: np.ndarray
    tau2: np.ndarray
    yaw_rate: np.ndarray | None
    lines: np.ndarray
    sample_time: float
    column_names: Mapping[str, str] = field(default_factory=dict)

    def column(self, channel: str) -> str:
        """The file's name of a channel's column."""
        return self.column_names.get(channel, channel)

    def __post_init__(self) -> None:
        # own read-only copies: the caller's arrays stay as they were
        for name in ("t", "tilt", "tilt_rate", "phi1", "phi2", "tau1", "tau2", "yaw_rate", "lines"):
            arr = getattr(self, name)
            if arr is not None:
                own = np.array(arr, dtype=np.int64 if name == "lines" else float)
                own.setflags(write=False)
                object.__setattr__(self, name, own)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def channels(self) -> tuple[str, ...]:
        """The measured channels (column names of the format): tilt, tilt_rate, phi_right,
        phi_left, and yaw_rate when the log has it."""
        base = ("tilt", "tilt_rate", "phi_right", "phi_left")
        return (*base, "yaw_rate") if self.yaw_rate is not None else base

    def outputs(self) -> np.ndarray:
        """The measured channels as one array, shape (N, len(channels))."""
        cols = [self.tilt, self.tilt_rate, self.phi1, self.phi2]
        if self.yaw_rate is not None:
            cols.append(self.yaw_rate)
        return np.column_stack(cols)


def _decode(data: str | bytes, source: str) -> str:
    if isinstance(data, str):
        return data[1:] if data.startswith("\ufeff") else data
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise TelemetryError(source, line, None, "not UTF-8 text (a CSV log was expected)") from None


def _cells(line: str) -> list[str]:
    return [c.strip().strip('"').strip() for c in line.split(",")]


def parse_telemetry(data: str | bytes, *, source: str, columns: TelemetryColumns | None = None) -> Telemetry:
    """Read a ``balbot-telemetry/1`` log (see the module notes).

    Parameters
    ----------
    data : str or bytes
        The file's content (bytes are decoded as UTF-8).
    source : str
        The file's name, for the messages.
    columns : TelemetryColumns or None
        The user's column names and units (``None``: the format's own).

    Returns
    -------
    Telemetry

    Raises
    ------
    TelemetryError
        For an empty log, a missing, duplicated or unknown column, an unknown unit, a row
        with the wrong number of cells, a cell that is not a finite number, ``t`` not
        increasing, or a sample interval more than 1 % off the log's.
    """
    cols = columns if columns is not None else TelemetryColumns()
    for channel in cols.columns:
        if channel not in _KIND:
            known = ", ".join((*COLUMNS, *OPTIONAL_COLUMNS))
            raise TelemetryError(source, None, None, f"unknown channel {channel!r} in the column map (known: {known})")
    text = _decode(data, source)
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    lines: list[int] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if header is None:
            header, header_line = _cells(stripped), number
            continue
        cells = _cells(stripped)
        if len(cells) != len(header):
            raise TelemetryError(
                source, number, None, f"{len(cells)} cells, the header has {len(header)} (expected one per column)"
            )
        rows.append(cells)
        lines.append(number)
    if header is None:
        raise TelemetryError(
            source, None, None, "empty log: no header row (expected the columns " + ", ".join(COLUMNS) + ")"
        )
    index = _header_index(header, header_line, source, cols)
    if not rows:
        raise TelemetryError(source, header_line, None, "no data rows after the header (expected one row per sample)")
    line_arr = np.asarray(lines, dtype=np.int64)
    values: dict[str, np.ndarray] = {}
    for channel, i in index.items():
        name = header[i]
        arr = _column(rows, i, name, line_arr, source)
        values[channel] = arr * cols.factor(channel, source, header_line)
    t = values["t"]
    ts = _check_time(t, line_arr, cols.spec("t").column, source)
    return Telemetry(
        source=source,
        t=t,
        tilt=values["tilt"],
        tilt_rate=values["tilt_rate"],
        phi1=values["phi_right"],
        phi2=values["phi_left"],
        tau1=values["tau_right"],
        tau2=values["tau_left"],
        yaw_rate=values.get("yaw_rate"),
        lines=line_arr,
        sample_time=ts,
        column_names={channel: header[i] for channel, i in index.items()},
    )


def _header_index(header: list[str], line: int, source: str, cols: TelemetryColumns) -> dict[str, int]:
    """Channel -> column position; checks duplicates, missing and unknown columns and units."""
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        if name == "":
            raise TelemetryError(source, line, None, f"header cell {i + 1} is empty (expected a column name)")
        if name in seen:
            raise TelemetryError(source, line, name, "appears twice in the header")
        seen[name] = i
    index: dict[str, int] = {}
    for channel in (*COLUMNS, *OPTIONAL_COLUMNS):
        spec = cols.spec(channel)
        if spec.column in seen:
            index[channel] = seen[spec.column]
            cols.factor(channel, source, line)  # the unit is checked with the header
        elif channel in COLUMNS:
            mapped = "" if channel not in cols.columns else f" (the column map's name for {channel})"
            raise TelemetryError(
                source, line, spec.column, f"missing from the header{mapped}; the header has: {', '.join(header)}"
            )
    used = {header[i] for i in index.values()} | set(cols.ignore)
    for name in header:
        if name not in used:
            raise TelemetryError(
                source,
                line,
                name,
                "unknown column (expected "
                + ", ".join((*COLUMNS, *OPTIONAL_COLUMNS))
                + "; map other names in [identify.columns] or list the column under ignore)",
            )
    return index


def _column(rows: list[list[str]], i: int, name: str, lines: np.ndarray, source: str) -> np.ndarray:
    """Column ``i`` as floats; the first cell that is not a finite number raises."""
    cells = [row[i] for row in rows]
    try:
        arr = np.array(cells, dtype=float)
    except ValueError:
        for k, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                raise TelemetryError(source, int(lines[k]), name, f"{cell!r} is not a number") from None
        raise  # pragma: no cover - numpy and float() disagree on a cell
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        k = int(bad[0])
        raise TelemetryError(source, int(lines[k]), name, f"{cells[k]!r} is not a finite number")
    return arr


def _check_time(t: np.ndarray, lines: np.ndarray, name: str, source: str) -> float:
    """The sample time of ``t`` (the median interval); raises unless increasing and uniform."""
    if t.size < 2:
        raise TelemetryError(
            source, int(lines[0]), name, "one data row: a log needs at least two to have a sample time"
        )
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0.0)
    if back.size:
        k = int(back[0]) + 1
        raise TelemetryError(
            source,
            int(lines[k]),
            name,
            f"t = {t[k]:.9g} s is not after the previous row's {t[k - 1]:.9g} s (t must increase)",
        )
    ts = float(np.median(dt))
    off = np.flatnonzero(np.abs(dt - ts) > SAMPLE_TIME_TOLERANCE * ts)
    if off.size:
        k = int(off[0]) + 1
        pct = 100.0 * abs(dt[k - 1] - ts) / ts
        raise TelemetryError(
            source,
            int(lines[k]),
            name,
            f"sample interval {dt[k - 1]:.6g} s differs from the log's {ts:.6g} s by {pct:.3g} % "
            f"(expected uniform sampling, within {100 * SAMPLE_TIME_TOLERANCE:g} %)",
        )
    return ts


def format_telemetry(log: Telemetry, *, comments: tuple[str, ...] = ()) -> str:
    """The log as ``balbot-telemetry/1`` text, in the format's own names and SI units.

    Parameters
    ----------
    log : Telemetry
    comments : tuple of str
        Lines written as ``# ...`` after the format line (provenance: robot, scenario, delay).
    """
    names = (*COLUMNS, *(("yaw_rate",) if log.yaw_rate is not None else ()))
    data = [log.t, log.tilt, log.tilt_rate, log.phi1, log.phi2, log.tau1, log.tau2]
    if log.yaw_rate is not None:
        data.append(log.yaw_rate)
    head = [f"# {TELEMETRY_FORMAT}", *(f"# {c}" for c in comments)]
    head.append(
        "# units: t s, tilt rad, tilt_rate rad/s, phi_right rad, phi_left rad, tau_right N m, tau_left N m"
        + (", yaw_rate rad/s" if log.yaw_rate is not None else "")
    )
    out = [*head, ",".join(names)]
    table = np.column_stack(data).tolist()
    out.extend(",".join(format(v, ".12g") for v in row) for row in table)
    return "\n".join(out) + "\n"


def telemetry_from_firmware(
    result: SimResult,
    *,
    firmware: FirmwareSettings,
    sensors: SensorModel | None,
    source: str = "",
) -> Telemetry:
    """The log a firmware-faithful run would have printed, one row per controller sample.

    Parameters
    ----------
    result : SimResult
        A run of :func:`~balbot_cli.simulation.simulate_firmware` whose output grid
        holds every sample time (``output_dt`` = the sample time, or a divisor of it).
    firmware : FirmwareSettings
        The run's sample time and delay.
    sensors : SensorModel or None
        The run's sensors (``None``: the true state was measured).
    source : str
        The log's name.

    Returns
    -------
    Telemetry
        ``tilt``, ``tilt_rate``: what the controller saw (``alpha_measured``,
        ``alpha_dot_measured``); the encoder angles relative to their start, quantised as
        the sensors count them; ``yaw_rate`` with a gyro yaw rate (``yaw_rate = "gyro"``;
        the same draw the sensors took); the torques the controller commanded at each
        sample (the delay is in ``firmware.delay``). Samples whose command had not yet
        reached the motors when the run ended are left out.

    Raises
    ------
    ValueError
        When the output grid misses a sample time or the result is not a firmware run.
    """
    ts, delay = float(firmware.sample_time), float(firmware.delay)
    t = result.t
    n_samples = math.floor(t[-1] / ts + 1e-9) + 1
    k = np.arange(n_samples)
    rows = np.searchsorted(t, k * ts - 1e-9 * ts)
    rows = np.minimum(rows, t.size - 1)
    if not np.allclose(t[rows], k * ts, rtol=0.0, atol=1e-9 * ts):
        raise ValueError("the run's output grid must hold every sample time (output_dt = sample_time or a divisor)")
    # the command of sample k is in force from t_k + delay: the first logged time at or after it
    lag = 0 if delay <= 1e-9 * ts else math.ceil(delay / ts - 1e-9)
    keep = n_samples - lag
    if keep < 2:
        raise ValueError("the run is too short to hold two samples with their commands")
    rows, k = rows[:keep], k[:keep]
    cmd_rows = np.searchsorted(t, k * ts + delay - 1e-9 * ts)
    model = sensors if sensors is not None else SensorModel()
    quantum = 0.0 if model.encoder_cpr is None else 2.0 * math.pi / model.encoder_cpr
    states = result.states

    def encoder(col: int) -> np.ndarray:
        rel = states[rows, col] - states[0, col]
        return np.asarray(np.floor(rel / quantum) * quantum if quantum else rel, dtype=float)

    yaw = None
    if sensors is not None and sensors.yaw_rate == "gyro":
        from ..simulation.sensors import noise_draws

        draws = noise_draws(sensors, int(k[-1]) + 1)
        yaw = states[rows, OMEGA5] + sensors.gyro_bias + sensors.gyro_noise * draws[k, 2]
    return Telemetry(
        source=source or result.scenario,
        t=np.asarray(k * ts, dtype=float),
        tilt=np.array(result.signal("alpha_measured")[rows]),
        tilt_rate=np.array(result.signal("alpha_dot_measured")[rows]),
        phi1=encoder(PHI1),
        phi2=encoder(PHI2),
        tau1=np.array(result.signal("tau1")[cmd_rows]),
        tau2=np.array(result.signal("tau2")[cmd_rows]),
        yaw_rate=yaw,
        lines=np.arange(keep, dtype=np.int64) + 1,
        sample_time=ts,
    )
