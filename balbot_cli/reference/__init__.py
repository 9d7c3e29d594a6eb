"""Reference trajectories and the derivatives the controller needs, eqs. (14)-(16).

A pure core layer. Each reference is a :class:`Reference`: ``ref(t)`` gives a
:class:`RefSample`, ``ref.raw(t)`` the same as a plain tuple (the fast path).
"""

from .base import REF_FIELDS, REST_SPEED, Kinematics, Reference, RefSample
from .shapes import circle_kin, circle_reference, figure8_kin, figure8_reference, line_kin, line_reference
from .specs import SPECS, CircleSpec, Figure8Spec, LineSpec, RefSpec, WaypointsSpec, reference_spec
from .waypoints import (
    STOP_TOL,
    WaypointError,
    WaypointPath,
    stop_heading,
    waypoint_interval,
    waypoint_path,
    waypoint_raw,
    waypoints_reference,
)

__all__ = [
    "REF_FIELDS",
    "REST_SPEED",
    "SPECS",
    "STOP_TOL",
    "CircleSpec",
    "Figure8Spec",
    "Kinematics",
    "LineSpec",
    "RefSample",
    "RefSpec",
    "Reference",
    "WaypointError",
    "WaypointPath",
    "WaypointsSpec",
    "circle_kin",
    "circle_reference",
    "figure8_kin",
    "figure8_reference",
    "line_kin",
    "line_reference",
    "reference_spec",
    "stop_heading",
    "waypoint_interval",
    "waypoint_path",
    "waypoint_raw",
    "waypoints_reference",
]
