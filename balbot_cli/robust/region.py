"""Region of attraction: from which initial tilt and tilt rate the robot recovers.

The robot holds a point (the reference is at rest at the robot's start, heading 0),
starts with tilt alpha0 and tilt rate alpha'0 (and optionally a path velocity v0), and
is simulated on the nonlinear model under its torque limit by the compiled batch
engine. A start is *recovered* when the robot does not fall within the duration and
ends within :data:`UPRIGHT_DEG` of upright.

With a :class:`FirmwarePlant` (a config's ``[firmware]``, ``[sensors]`` and ``[motor]``)
every start runs the loop the firmware runs, compiled
(:func:`~balbot_cli.simulation.firmware_batch.simulate_firmware_batch`: the sampled
controller with its filter, the delay, the sensors' odometry and seeded noise, the
motors' torque-speed line) instead of the continuous law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..controller import ControlLaw
from ..model import ALPHA, initial_state
from ..simulation import FirmwareSettings, MotorModel, SensorModel, SimulationSettings
from ..simulation.batch import ReferenceSpec, simulate_batch
from ..simulation.firmware_batch import simulate_firmware_batch

__all__ = [
    "TILT_RESOLUTION_DEG",
    "UPRIGHT_DEG",
    "FirmwarePlant",
    "RegionMap",
    "RegionSettings",
    "max_recoverable_tilt",
    "reaches_fall_limit",
    "region_of_attraction",
]

UPRIGHT_DEG = 1.0
"""|alpha| at the end (degrees) below which a start counts as recovered."""

TILT_RESOLUTION_DEG = 0.01
"""Resolution of the bisection for the largest tilt recovered from rest, degrees."""

HOLD = ReferenceSpec(kind="line", options=(("start", (0.0, 0.0)), ("heading", 0.0), ("speed", 0.0)))
"""A reference at rest at the origin: the robot holds a point."""


@dataclass(frozen=True, kw_only=True)
class FirmwarePlant:
    """How the firmware runs the law: ``[firmware]``, ``[sensors]``, ``[motor]`` of a config.

    Attributes
    ----------
    firmware : FirmwareSettings
        Sample time, delay, velocity filter.
    sensors : SensorModel or None
        The firmware's sensors (``None``: the true state at each sample).
    motor : MotorModel or None
        The motors' torque-speed limit (``None``: none).
    """

    firmware: FirmwareSettings
    sensors: SensorModel | None = None
    motor: MotorModel | None = None


@dataclass(frozen=True, kw_only=True)
class RegionSettings:
    """The grid of initial conditions (the ``[robust.region]`` table).

    Attributes
    ----------
    tilt_deg : tuple of float
        Range of the initial tilt alpha0, degrees.
    tilt_rate_deg_s : tuple of float
        Range of the initial tilt rate alpha'0, degrees/s.
    points : tuple of int
        Grid points along tilt and tilt rate.
    speed : float
        Initial path velocity v0, m/s.
    duration : float
        Simulated time of each start, s.
    """

    tilt_deg: tuple[float, float] = (-40.0, 40.0)
    tilt_rate_deg_s: tuple[float, float] = (-200.0, 200.0)
    points: tuple[int, int] = (41, 41)
    speed: float = 0.0
    duration: float = 5.0


@dataclass(frozen=True, kw_only=True)
class RegionMap:
    """Recovered or fell over a grid of initial tilt x tilt rate.

    Attributes
    ----------
    tilt_deg : numpy.ndarray, shape (n_tilt,)
        Initial tilts, degrees.
    tilt_rate_deg_s : numpy.ndarray, shape (n_rate,)
        Initial tilt rates, degrees/s.
    recovered : numpy.ndarray of bool, shape (n_rate, n_tilt)
        ``recovered[j, i]`` for tilt ``i`` and rate ``j``.
    max_tilt_at_rest_deg : float
        Largest initial tilt (either sign, degrees) recovered from rest (alpha'0 = 0,
        v0 = 0), to 0.01 degree; 0 if not even the smallest tilt is recovered.
    at_fall_limit : bool
        Whether that tilt is the fall limit itself (every tilt below ``fall_deg`` is
        recovered): then the number says more about the fall limit than the robot.
    speed : float
        Initial path velocity of the map, m/s.
    tau_max : float or None
        The robot's torque limit, N m.
    model : str
        ``"continuous"`` (the control law) or ``"firmware"`` (the loop the firmware runs).
    """

    tilt_deg: np.ndarray
    tilt_rate_deg_s: np.ndarray
    recovered: np.ndarray
    max_tilt_at_rest_deg: float
    speed: float
    tau_max: float | None
    at_fall_limit: bool = False
    model: str = "continuous"

    @property
    def fraction(self) -> float:
        """Fraction of the grid recovered."""
        return float(np.mean(self.recovered))


def _recovered(
    law: ControlLaw, x0: np.ndarray, duration: float, settings: SimulationSettings, plant: FirmwarePlant | None
) -> np.ndarray:
    laws = [law] * len(x0)
    if plant is None:
        res = simulate_batch(laws=laws, reference=HOLD, x0=x0, duration=duration, settings=settings)
    else:
        res = simulate_firmware_batch(
            laws=laws,
            reference=HOLD,
            x0=x0,
            duration=duration,
            settings=settings,
            firmware=plant.firmware,
            sensors=plant.sensors,
            motor=plant.motor,
        )
    upright = np.abs(res.final_state[:, ALPHA]) < math.radians(UPRIGHT_DEG)
    return np.asarray(~res.fell & upright & (res.status == 0), dtype=bool)


def reaches_fall_limit(tilt_deg: float, fall_deg: float, resolution_deg: float = TILT_RESOLUTION_DEG) -> bool:
    """Whether a result of :func:`max_recoverable_tilt` is the fall limit (the bisection's upper end)."""
    return fall_deg - tilt_deg <= resolution_deg


def max_recoverable_tilt(
    law: ControlLaw,
    settings: SimulationSettings,
    duration: float,
    resolution_deg: float = TILT_RESOLUTION_DEG,
    *,
    firmware: FirmwarePlant | None = None,
) -> float:
    """Largest initial tilt (degrees) from rest that the robot recovers, on both sides.

    Bisection on |alpha0| in (0, fall limit), the positive and negative tilt together
    (the smaller of the two is returned; the robot is symmetric, the check is cheap).
    A start beyond the fall limit counts as fallen, so the result cannot exceed it:
    :func:`reaches_fall_limit` tells when it is the limit itself. With ``firmware`` the
    starts run the firmware's loop (see the module notes).
    """
    lo, hi = 0.0, settings.fall_deg
    robot = law.robot
    while hi - lo > resolution_deg:
        mid = 0.5 * (lo + hi)
        x0 = np.array([initial_state(robot, alpha=math.radians(s * mid)) for s in (1.0, -1.0)])
        if bool(np.all(_recovered(law, x0, duration, settings, firmware))):
            lo = mid
        else:
            hi = mid
    return lo


def region_of_attraction(
    law: ControlLaw, region: RegionSettings, settings: SimulationSettings, *, firmware: FirmwarePlant | None = None
) -> RegionMap:
    """The recovered/fell map over the grid of :class:`RegionSettings`, and the largest tilt from rest.

    With ``firmware`` every start runs the firmware's loop (see the module notes).
    """
    tilts = np.linspace(region.tilt_deg[0], region.tilt_deg[1], region.points[0])
    rates = np.linspace(region.tilt_rate_deg_s[0], region.tilt_rate_deg_s[1], region.points[1])
    robot = law.robot
    x0 = np.array(
        [
            initial_state(robot, alpha=math.radians(a), alpha_dot=math.radians(w), v=region.speed)
            for w in rates
            for a in tilts
        ]
    )
    rec = _recovered(law, x0, region.duration, settings, firmware).reshape(len(rates), len(tilts))
    rec.setflags(write=False)
    tilts.setflags(write=False)
    rates.setflags(write=False)
    tilt = max_recoverable_tilt(law, settings, region.duration, firmware=firmware)
    return RegionMap(
        tilt_deg=tilts,
        tilt_rate_deg_s=rates,
        recovered=rec,
        max_tilt_at_rest_deg=tilt,
        speed=region.speed,
        tau_max=robot.tau_max,
        at_fall_limit=reaches_fall_limit(tilt, settings.fall_deg),
        model="continuous" if firmware is None else "firmware",
    )
