"""``balbot identify``'s core: the robot's model from its own telemetry (grey-box, eq. 12).

A pure core layer (no files: the parsers take text): the ``balbot-telemetry/1`` log
(:mod:`.telemetry`), the keys that can be fitted (:mod:`.keys`), the shooting segments
and their compiled prediction (:mod:`.segments`), the estimator (:mod:`.estimator`), the
fits and whiteness (:mod:`.quality`) and the ``balbot-identify/1`` result
(:mod:`.result`); :func:`identify` and :func:`model_fit` put them together
(:mod:`.identification`). ``docs/identify.md`` explains how to log a robot and read the result.
"""

from .identification import DEFAULT_HORIZON, check_log, horizon_samples, identify, model_fit
from .keys import FIT_KEYS, KEY_UNITS, SENSOR_KEYS, SensorNuisances, nuisances_from
from .result import IDENTIFY_FORMAT, IdentifyResult, KeyEstimate, LogFit, Whiteness
from .telemetry import (
    COLUMNS,
    OPTIONAL_COLUMNS,
    TELEMETRY_FORMAT,
    ColumnSpec,
    Telemetry,
    TelemetryColumns,
    TelemetryError,
    channel_units,
    format_telemetry,
    parse_telemetry,
    telemetry_from_firmware,
)

__all__ = [
    "COLUMNS",
    "DEFAULT_HORIZON",
    "FIT_KEYS",
    "IDENTIFY_FORMAT",
    "KEY_UNITS",
    "OPTIONAL_COLUMNS",
    "SENSOR_KEYS",
    "TELEMETRY_FORMAT",
    "ColumnSpec",
    "IdentifyResult",
    "KeyEstimate",
    "LogFit",
    "SensorNuisances",
    "Telemetry",
    "TelemetryColumns",
    "TelemetryError",
    "Whiteness",
    "channel_units",
    "check_log",
    "format_telemetry",
    "horizon_samples",
    "identify",
    "model_fit",
    "nuisances_from",
    "parse_telemetry",
    "telemetry_from_firmware",
]
