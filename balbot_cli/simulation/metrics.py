"""Figures of merit of a closed-loop run, from its logged samples."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model import ALPHA, OMEGA4
from .signals import SIGNAL_NAMES

__all__ = ["SETTLE_RADIUS", "Metrics", "compute_metrics"]

SETTLE_RADIUS = 0.05
"""Tracking error (m) within which the robot counts as settled."""


@dataclass(frozen=True, kw_only=True)
class Metrics:
    """Figures of merit of one run.

    Attributes
    ----------
    max_tilt_deg : float
        max |alpha|, degrees.
    rms_error : float
        RMS of the tracking error d over the run, m.
    final_error : float
        d at the end of the run, m.
    settling_time : float or None
        First time after which d stays below 5 cm, s; ``None`` if it never does.
    peak_torque : float
        max |tau_i| applied, over both wheels, N m.
    peak_torque_requested : float
        max |tau_i| the control law asked for (before saturation and motor limits), N m.
    min_v : float
        Minimum path velocity, m/s (negative: the robot backed up).
    saturated_time : float
        Time spent with a torque at its limit (applied differs from requested), s.
    fell : bool
        Whether |alpha| reached the fall limit.
    fell_at : float or None
        Time of the fall, s.
    switches : int
        Number of sgn(d_v) switches located.
    """

    max_tilt_deg: float
    rms_error: float
    final_error: float
    settling_time: float | None
    peak_torque: float
    peak_torque_requested: float
    min_v: float
    saturated_time: float
    fell: bool
    fell_at: float | None
    switches: int

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def compute_metrics(
    t: np.ndarray,
    states: np.ndarray,
    signals: np.ndarray,
    *,
    fell_at: float | None,
    switches: int,
    dt: float,
) -> Metrics:
    """Figures of merit from the logged run (see :class:`Metrics`)."""
    d = signals[:, SIGNAL_NAMES.index("d")]
    tau = signals[:, [SIGNAL_NAMES.index("tau1"), SIGNAL_NAMES.index("tau2")]]
    req = signals[:, [SIGNAL_NAMES.index("tau1_requested"), SIGNAL_NAMES.index("tau2_requested")]]
    sat = signals[:, SIGNAL_NAMES.index("saturated")]
    outside = np.nonzero(d >= SETTLE_RADIUS)[0]
    if fell_at is not None:
        settling = None
    elif len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(d) - 1:
        settling = None
    else:
        settling = float(t[outside[-1] + 1])
    rms = float(np.sqrt(np.trapezoid(d**2, t) / (t[-1] - t[0]))) if len(t) > 1 and t[-1] > t[0] else float(d[0])
    return Metrics(
        max_tilt_deg=float(np.degrees(np.max(np.abs(states[:, ALPHA])))),
        rms_error=rms,
        final_error=float(d[-1]),
        settling_time=settling,
        peak_torque=float(np.max(np.abs(tau))),
        peak_torque_requested=float(np.max(np.abs(req))),
        min_v=float(np.min(states[:, OMEGA4])),
        saturated_time=float(np.sum(sat[:-1] * np.diff(t))) if len(t) > 1 else 0.0,
        fell=fell_at is not None,
        fell_at=fell_at,
        switches=switches,
    )
