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
    "Relative",
    "Uncertainty",
    "Uniform",
    "draw_samples",
    "is_physical",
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
class Uncertainty:
    """What varies and how (the ``[uncertainty]`` table).

    Attributes
    ----------
    samples : int
        Number of sampled robots.
    seed : int
        Seed of the draw (sample ``i`` uses ``default_rng([seed, i])``).
    parameters : tuple of (str, Distribution)
        Varying parameters (names of :data:`ROBOT_KEYS`) in the order they are drawn.
    """

    samples: int
    seed: int
    parameters: tuple[tuple[str, Distribution], ...]

    @property
    def names(self) -> tuple[str, ...]:
        """The varying parameters' names."""
        return tuple(name for name, _ in self.parameters)


def is_physical(values: Mapping[str, float | None]) -> bool:
    """Whether a robot's parameters are physical: all positive, inertias obey the triangle inequality."""
    for key in ROBOT_KEYS:
        v = values.get(key)
        if v is not None and not (v > 0.0 and math.isfinite(v)):
            return False
    jx, jy, jz = values["Jx"], values["Jy"], values["Jz"]
    assert jx is not None and jy is not None and jz is not None
    tol = 1 + 1e-12
    return jx <= (jy + jz) * tol and jy <= (jx + jz) * tol and jz <= (jx + jy) * tol


def _nominal_values(robot: RobotParams) -> dict[str, float | None]:
    return {key: getattr(robot, key) for key in ROBOT_KEYS}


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
    nominal = _nominal_values(robot)
    out = np.empty((max(stop - start, 0), len(uncertainty.parameters)))
    for row, i in enumerate(range(start, stop)):
        rng = np.random.default_rng([uncertainty.seed, i])
        for _ in range(MAX_REDRAWS):
            values = dict(nominal)
            for name, dist in uncertainty.parameters:
                nom = nominal[name]
                assert nom is not None  # the config refuses to vary an unset parameter
                values[name] = dist.draw(rng, nom)
            if is_physical(values):
                break
        else:
            raise ValueError(
                f"sample {i}: no physical robot in {MAX_REDRAWS} draws (the distributions lie mostly outside "
                "positive values and the inertia triangle inequality)"
            )
        out[row] = [values[name] for name, _ in uncertainty.parameters]
    return out


def robot_of(robot: RobotParams, names: Sequence[str], values: Sequence[float]) -> RobotParams:
    """The nominal robot with the named parameters replaced by ``values``."""
    return replace(robot, **{name: float(v) for name, v in zip(names, values, strict=True)})
