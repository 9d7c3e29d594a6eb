"""``balbot identify``'s core: the robot's model from its own telemetry (grey-box, eq. 12).

A pure core layer (no files: the parsers take text): the ``balbot-telemetry/1`` log
(:mod:`.telemetry`), the keys that can be fitted (:mod:`.keys`), the shooting segments
and their compiled prediction (:mod:`.segments`), the estimator (:mod:`.estimator`), the
fits and whiteness (:mod:`.quality`) and the ``balbot-identify/1`` result
(:mod:`.result`); :func:`identify` and :func:`model_fit` put them together
(:mod:`.identification`). ``docs/identify.md`` explains how to log a robot and read the result.
"""

from .telemetry import (
    COLUMNS,
    OPTIONAL_COLUMNS,
    TELEMETRY_FORMAT,
    ColumnSpec,
    Telemetry,
    TelemetryColumns,
    TelemetryError,
    format_telemetry,
    parse_telemetry,
    telemetry_from_firmware,
)

__all__ = [
    "COLUMNS",
    "OPTIONAL_COLUMNS",
    "TELEMETRY_FORMAT",
    "ColumnSpec",
    "Telemetry",
    "TelemetryColumns",
    "TelemetryError",
    "format_telemetry",
    "parse_telemetry",
    "telemetry_from_firmware",
]
