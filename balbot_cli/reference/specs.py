"""One typed spec per reference kind: its parameters, its single-run reference, its kernel tables.

A scenario's reference is written in ``balbot.toml`` as a kind and its options; the
pipeline (:func:`~balbot_cli.pipeline.make_reference`) and the batch engine
(:class:`~balbot_cli.simulation.batch.ReferenceSpec`) both turn them into the spec of
that kind by :func:`reference_spec`, and from there into what they evaluate: the
:class:`~.base.Reference` of the single run (:meth:`CircleSpec.reference`), or the
numbers the compiled kernels take (:meth:`CircleSpec.kernel_arrays`), which evaluate
the same closed form (:mod:`.shapes`) or the same waypoint tables (:mod:`.waypoints`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from .base import Reference
from .shapes import circle_reference, figure8_reference, line_reference
from .waypoints import PACK_ORDERS, waypoint_path, waypoints_reference

__all__ = [
    "KIND_CODES",
    "SPECS",
    "CircleSpec",
    "Figure8Spec",
    "KernelArrays",
    "LineSpec",
    "RefSpec",
    "WaypointsSpec",
    "reference_spec",
]

KernelArrays = tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(kind code, params, breaks, table, heading grid, held heading)`` as the kernels take them."""


def _no_path() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The waypoint tables of a closed-form reference (unused placeholders of the kernels' types)."""
    one = np.zeros(1)
    return one, np.zeros((PACK_ORDERS + 1, 1, 2)), one.copy(), one.copy()


@dataclass(frozen=True, kw_only=True)
class CircleSpec:
    """A circle of ``radius`` (m) about ``center`` (m) at path ``speed`` (m/s; negative: clockwise)."""

    center: tuple[float, float]
    radius: float
    speed: float
    kind: ClassVar[str] = "circle"
    code: ClassVar[int] = 0

    def params(self) -> tuple[float, ...]:
        """The parameters of :func:`~.shapes.circle_kin`."""
        return (float(self.center[0]), float(self.center[1]), float(self.radius), float(self.speed))

    def reference(self) -> Reference:
        """The single run's reference."""
        return circle_reference(self.center, self.radius, self.speed)

    def kernel_arrays(self) -> KernelArrays:
        """What the compiled kernels take (see :data:`KernelArrays`)."""
        return (self.code, np.array(self.params()), *_no_path())


@dataclass(frozen=True, kw_only=True)
class LineSpec:
    """A straight line from ``start`` (m, at t = 0) in direction ``heading`` (rad) at ``speed`` (m/s)."""

    start: tuple[float, float]
    heading: float
    speed: float
    kind: ClassVar[str] = "line"
    code: ClassVar[int] = 1

    def params(self) -> tuple[float, ...]:
        """The parameters of :func:`~.shapes.line_kin`."""
        return (float(self.start[0]), float(self.start[1]), float(self.heading), float(self.speed))

    def reference(self) -> Reference:
        """The single run's reference."""
        return line_reference(self.start, self.heading, self.speed)

    def kernel_arrays(self) -> KernelArrays:
        """What the compiled kernels take (see :data:`KernelArrays`)."""
        return (self.code, np.array(self.params()), *_no_path())


@dataclass(frozen=True, kw_only=True)
class Figure8Spec:
    """A lemniscate of Gerono of half-width ``size`` (m) about ``center`` (m), one loop per ``period`` (s)."""

    center: tuple[float, float]
    size: float
    period: float
    kind: ClassVar[str] = "figure8"
    code: ClassVar[int] = 2

    def params(self) -> tuple[float, ...]:
        """The parameters of :func:`~.shapes.figure8_kin`."""
        return (float(self.center[0]), float(self.center[1]), float(self.size), float(self.period))

    def reference(self) -> Reference:
        """The single run's reference."""
        return figure8_reference(self.center, self.size, self.period)

    def kernel_arrays(self) -> KernelArrays:
        """What the compiled kernels take (see :data:`KernelArrays`)."""
        return (self.code, np.array(self.params()), *_no_path())


@dataclass(frozen=True, kw_only=True)
class WaypointsSpec:
    """A path through timed waypoints ``(t, x, y)`` (s, m, m), with stops (:mod:`.waypoints`)."""

    points: tuple[tuple[float, ...], ...]
    kind: ClassVar[str] = "waypoints"
    code: ClassVar[int] = 3

    def reference(self) -> Reference:
        """The single run's reference."""
        return waypoints_reference(self.points)

    def kernel_arrays(self) -> KernelArrays:
        """The tables of :func:`~.waypoints.waypoint_path` (those the single run evaluates) as
        :meth:`~.waypoints.WaypointPath.packed` gives them: its stops in ``params`` (count, then
        t0, t1, theta_in, turn per stop), its breaks, the polynomial tables stacked, and its
        rest-heading table."""
        path = waypoint_path(self.points)
        stops, table, breaks = path.packed()
        grid = np.ascontiguousarray(path.grid, dtype=float)
        return self.code, stops, breaks, table, grid, np.ascontiguousarray(path.held, dtype=float)


RefSpec = CircleSpec | LineSpec | Figure8Spec | WaypointsSpec
"""A reference of any kind."""

SPECS: dict[str, type[RefSpec]] = {cls.kind: cls for cls in (CircleSpec, LineSpec, Figure8Spec, WaypointsSpec)}
"""The spec of each kind, by the name ``balbot.toml`` gives it (``reference = "circle"``)."""

KIND_CODES: dict[str, int] = {kind: cls.code for kind, cls in SPECS.items()}
"""The kernels' code of each kind."""


def reference_spec(kind: str, options: Sequence[tuple[str, Any]]) -> RefSpec:
    """The spec of a reference given by kind and options (the names of the spec's fields).

    Raises
    ------
    ValueError
        An unknown kind, or options that are not the kind's fields.
    """
    cls = SPECS.get(kind)
    if cls is None:
        raise ValueError(f"unknown reference kind {kind!r}")
    given = dict(options)
    names = {f.name for f in fields(cls)}
    if set(given) != names:
        raise ValueError(f"reference {kind!r} takes {', '.join(sorted(names))}; got {', '.join(sorted(given))}")
    return cls(**given)
