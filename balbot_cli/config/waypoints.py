"""Reading the waypoint CSV of a ``waypoints`` scenario (t, x, y per line)."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from pathlib import Path

from ..errors import ConfigError
from ..reference import WaypointError, waypoints_reference
from .bounds import RANGES
from .reader import Table

__all__ = ["DataReader", "load_waypoints", "read_local"]

DataReader = Callable[[Path], str]
"""Reads a data file the config refers to (a path, absolute or relative to the config's
folder) as text; raises OSError or UnicodeDecodeError. ``balbot check --baseline-ref``
passes one that reads the file at the git revision."""

T_RANGE = RANGES["waypoints.t"]
XY_RANGE = RANGES["waypoints.xy"]


def read_local(path: Path) -> str:
    """The file's text from the file system (the default :data:`DataReader`)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return fh.read()


def load_waypoints(
    t: Table, base_dir: Path | None, read_file: DataReader | None = None
) -> tuple[tuple[float, float, float], ...]:
    """The waypoints ``(t, x, y)`` of a scenario's CSV ``file`` (s, m, m), checked.

    Repeated places are stops (see :mod:`balbot_cli.reference.waypoints`); a path whose
    heading jumps between stops, or that is faster than the speed range, is refused.
    """
    name = t.string("file", "CSV of t, x, y (s, m, m), relative to the config file")
    path = Path(name)
    if not path.is_absolute():
        if base_dir is None:
            raise t.error("file", name, "a relative path needs a config file to be relative to")
        path = base_dir / path
    try:
        rows = list(csv.reader(io.StringIO((read_file or read_local)(path), newline="")))
    except OSError as exc:
        raise t.error("file", name, f"cannot read: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise t.error("file", name, f"not a text CSV file: {exc}") from None
    pts: list[tuple[float, ...]] = []
    first_row = True  # the first row that is not blank or a comment may be a header
    for i, row in enumerate(rows, start=1):
        if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        header_allowed, first_row = first_row, False
        try:
            vals = [float(c) for c in row]
        except ValueError:
            if header_allowed:
                continue  # header row (after any leading comments)
            raise ConfigError(f"{path}: line {i}: expected three numbers t, x, y, found {row!r}") from None
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"{path}: line {i}: expected three numbers t, x, y, found {row!r}")
        for what, v, rng in (("t", vals[0], T_RANGE), ("x", vals[1], XY_RANGE), ("y", vals[2], XY_RANGE)):
            if v not in rng:
                raise ConfigError(f"{path}: line {i}: {what} = {v:g} must be {rng.text()}")
        if pts and vals[0] <= pts[-1][0]:
            raise ConfigError(f"{path}: line {i}: t = {vals[0]} must increase (previous {pts[-1][0]})")
        pts.append(tuple(vals))
    if len(pts) < 2:
        raise ConfigError(f"{path}: need at least 2 waypoints, found {len(pts)}")
    if pts[0][0] > 0:
        raise ConfigError(
            f"{path}: the first waypoint is at t = {pts[0][0]:g} s; it must be at t <= 0 (the run starts at 0)"
        )
    try:  # the path must be one a two-wheeled robot can follow (no heading jump between stops)
        waypoints_reference(pts, max_speed=RANGES["scenario.speed"].hi)
    except WaypointError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return tuple(pts)  # type: ignore[arg-type]
