"""Uncertain robot parameters: their distributions and the seeded draw of samples.

Semantics (the ``[uncertainty]`` table of the config):

* ``"20%"`` (:class:`Relative`): uniform on ``[0.8, 1.2] x nominal``;
* ``{ normal = "5%" }`` (:class:`Normal`): normal with mean ``nominal`` and standard
  deviation ``0.05 x nominal``, truncated to physical values;
* ``{ uniform = [a, b] }`` (:class:`Uniform`): uniform on ``[a, b]`` in the parameter's
  own unit (absolute bounds).

Truncation to physical values, how: every robot parameter must be positive and the
principal inertias Jx, Jy, Jz must obey the triangle inequality (each at most the sum
of the other two), the rules the config applies to ``[robot]``. A draw that breaks a
rule is rejected and the whole sample is drawn again from its own random stream, so
each declared distribution is conditioned on a physical robot (for the normal: a
normal truncated to (0, inf) and to the inertia triangle; for a uniform range that
lies inside the physical set nothing changes).

Firmware-model parameters (``[uncertainty.motor]``, ``[uncertainty.sensors]``,
``[uncertainty.firmware]``) vary the same way; they are :class:`PlantParameter` entries
of :attr:`Uncertainty.plant`, named ``"table.key"`` in the key's config unit (e.g.
``"sensors.gyro_bias_dps"``), each with its nominal value and the closed interval of
values the config accepts for that key. A draw outside that interval is rejected like
a non-physical robot.

Reproducibility: sample ``i`` draws from its own generator ``default_rng([seed, i])``
(a NumPy SeedSequence keyed by the seed and the sample index), so sample ``i`` is the
same whatever the number of samples, chunks or workers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..model import RobotParams

__all__ = [
    "MAX_REDRAWS",
    "ROBOT_KEYS",
    "Distribution",
    "Normal",
    "PlantParameter",
    "Relative",
    "Uncertainty",
    "Uniform",
    "draw_samples",
    "is_physical",
    "plant_of",
    "robot_of",
]

ROBOT_KEYS = ("m0", "mw", "Jx", "Jy", "Jz", "l", "r", "b", "g", "tau_max")
"""The parameters of :class:`~balbot_cli.model.RobotParams` that may vary."""

MAX_REDRAWS = 1000
"""Draws of one sample before its distributions are declared incompatible with physics."""


@dataclass(frozen=True, kw_only=True)
class Relative:
    """Uniform on ``[1 - fraction, 1 + fraction] x nominal`` (``"20%"``: fraction 0.2)."""

    fraction: float

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The support, in the parameter's unit."""
        return nominal * (1.0 - self.fraction), nominal * (1.0 + self.fraction)

    def draw(self, rng: np.random.Generator, nominal: float) -> float:
        """One value (before the physical truncation)."""
        lo, hi = self.bounds(nominal)
        return float(rng.uniform(lo, hi))

    def describe(self) -> str:
        """For text and reports."""
        return f"uniform +/- {100 * self.fraction:g} %"


@dataclass(frozen=True, kw_only=True)
class Normal:
    """Normal, mean nominal, standard deviation ``fraction x nominal`` (``{normal = "5%"}``)."""

    fraction: float

    def draw(self, rng: np.random.Generator, nominal: float) -> float:
        """One value (before the physical truncation)."""
        return float(rng.normal(nominal, self.fraction * abs(nominal)))

    def describe(self) -> str:
        """For text and reports."""
        return f"normal, sd {100 * self.fraction:g} %"


@dataclass(frozen=True, kw_only=True)
class Uniform:
    """Uniform on ``[low, high]``, absolute bounds in the parameter's unit."""

    low: float
    high: float

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The support, in the parameter's unit."""
        return self.low, self.high

    def draw(self, rng: np.random.Generator, nominal: float) -> float:
        """One value (before the physical truncation)."""
        return float(rng.uniform(self.low, self.high))

    def describe(self) -> str:
        """For text and reports."""
        return f"uniform on [{self.low:g}, {self.high:g}]"


Distribution = Relative | Normal | Uniform


@dataclass(frozen=True, kw_only=True)
class PlantParameter:
    """A varying parameter of the firmware model (motor, sensors, firmware), not of the robot.

    Attributes
    ----------
    name : str
        ``"table.key"`` as in the config (``"motor.kt"``, ``"sensors.gyro_bias_dps"``,
        ``"firmware.delay"``), in the key's config unit.
    nominal : float
        The config's value (the reference of the relative distributions).
    low, high : float
        The closed interval the config accepts for the key; draws outside it are redrawn.
    """

    name: str
    nominal: float
    low: float
    high: float


@dataclass(frozen=True, kw_only=True)
class Uncertainty:
    """What varies and how (the ``[uncertainty]`` table).

    Attributes
    ----------
    samples : int
        Number of sampled robots.
    seed : int
        Seed of the draw (sample ``i`` uses ``default_rng([seed, i])``).
    parameters : tuple of (str, Distribution)
        Varying parameters (names of :data:`ROBOT_KEYS`, or of :attr:`plant`) in the
        order they are drawn.
    plant : tuple of PlantParameter
        Nominal values and accepted intervals of the varying firmware-model parameters.
    robot_ranges : tuple of (str, float, float)
        The closed interval the config accepts for each varying robot parameter (name,
        low, high); a draw outside it is redrawn, so every sample is a robot the config
        would accept (its exported config loads).
    """

    samples: int
    seed: int
    parameters: tuple[tuple[str, Distribution], ...]
    plant: tuple[PlantParameter, ...] = ()
    robot_ranges: tuple[tuple[str, float, float], ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """The varying parameters' names."""
        return tuple(name for name, _ in self.parameters)

    def nominal(self, robot: RobotParams, name: str) -> float | None:
        """The nominal value of a varying parameter (the robot's, or the firmware model's)."""
        if name in ROBOT_KEYS:
            value: float | None = getattr(robot, name)
            return value
        return next(p.nominal for p in self.plant if p.name == name)


def is_physical(
    values: Mapping[str, float | None],
    plant: Sequence[PlantParameter] = (),
    ranges: Sequence[tuple[str, float, float]] = (),
) -> bool:
    """Whether a sample is physical.

    Every robot parameter positive, the inertias obeying the triangle inequality, each
    firmware-model parameter of ``plant`` inside its accepted interval and each named
    parameter of ``ranges`` (name, low, high) inside its interval.
    """
    for key in ROBOT_KEYS:
        v = values.get(key)
        if v is not None and not (v > 0.0 and math.isfinite(v)):
            return False
    limits = [(p.name, p.low, p.high) for p in plant] + list(ranges)
    for name, low, high in limits:
        v = values[name]
        if v is None or not (low <= v <= high):
            return False
    jx, jy, jz = values["Jx"], values["Jy"], values["Jz"]
    assert jx is not None and jy is not None and jz is not None
    tol = 1 + 1e-12
    return jx <= (jy + jz) * tol and jy <= (jx + jz) * tol and jz <= (jx + jy) * tol


def _nominal_values(robot: RobotParams, plant: Sequence[PlantParameter]) -> dict[str, float | None]:
    values: dict[str, float | None] = {key: getattr(robot, key) for key in ROBOT_KEYS}
    values.update((p.name, p.nominal) for p in plant)
    return values


def draw_samples(uncertainty: Uncertainty, robot: RobotParams, start: int = 0, stop: int | None = None) -> np.ndarray:
    """Parameter values of samples ``start .. stop - 1`` (a chunk), one row each.

    Parameters
    ----------
    uncertainty : Uncertainty
        The distributions.
    robot : RobotParams
        The nominal robot (the reference of the relative distributions).
    start, stop : int
        Sample indices; ``stop`` defaults to ``uncertainty.samples``.

    Returns
    -------
    numpy.ndarray, shape (stop - start, len(uncertainty.parameters))
        Columns in the order of ``uncertainty.parameters``, SI units.

    Raises
    ------
    ValueError
        When a sample cannot be made physical in :data:`MAX_REDRAWS` draws (the
        distributions lie mostly outside the physical set).
    """
    stop = uncertainty.samples if stop is None else stop
    nominal = _nominal_values(robot, uncertainty.plant)
    out = np.empty((max(stop - start, 0), len(uncertainty.parameters)))
    for row, i in enumerate(range(start, stop)):
        rng = np.random.default_rng([uncertainty.seed, i])
        for _ in range(MAX_REDRAWS):
            values = dict(nominal)
            for name, dist in uncertainty.parameters:
                nom = nominal[name]
                assert nom is not None  # the config refuses to vary an unset parameter
                values[name] = dist.draw(rng, nom)
            if is_physical(values, uncertainty.plant, uncertainty.robot_ranges):
                break
        else:
            raise ValueError(
                f"sample {i}: no physical robot in {MAX_REDRAWS} draws (the distributions lie mostly outside "
                "positive values, the inertia triangle inequality and the accepted ranges of the firmware keys)"
            )
        out[row] = [values[name] for name, _ in uncertainty.parameters]
    return out


def robot_of(robot: RobotParams, names: Sequence[str], values: Sequence[float]) -> RobotParams:
    """The nominal robot with the named robot parameters replaced by ``values`` (others ignored)."""
    pairs = zip(names, values, strict=True)
    return replace(robot, **{name: float(v) for name, v in pairs if name in ROBOT_KEYS})


def plant_of(names: Sequence[str], values: Sequence[float]) -> dict[str, dict[str, float]]:
    """The firmware-model values of a sample, by table: ``{"motor": {"kt": 0.41}, ...}``.

    Config units (as written in the config); robot parameters are left out.
    """
    out: dict[str, dict[str, float]] = {}
    for name, v in zip(names, values, strict=True):
        if name not in ROBOT_KEYS:
            table, key = name.split(".", 1)
            out.setdefault(table, {})[key] = float(v)
    return out
