"""The typed form of a ``balbot.toml``: one frozen dataclass per table.

The controller's and the simulation's own parameter types
(:class:`~balbot_cli.controller.YawLoop`, :class:`~balbot_cli.controller.OuterLoop`,
:class:`~balbot_cli.simulation.SimulationSettings`, :class:`~balbot_cli.model.RobotParams`)
belong to the core layers and are used here as they are.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from ..catalogue import keys, requirement, requirements
from ..controller import OuterLoop, YawLoop
from ..design import LqrWeights
from ..errors import ConfigError
from ..identify import TelemetryColumns
from ..model import RobotParams
from ..robust import RegionSettings, Uncertainty
from ..simulation import FirmwareSettings, MotorModel, SensorModel, SimulationSettings
from .identify import ModelValidation
from .reader import did_you_mean
from .tune import TuneSettings

__all__ = [
    "DEFAULT_CONFIG_NAME",
    "DEFAULT_REQUIREMENTS",
    "AnalysisSettings",
    "Config",
    "Controller",
    "Initial",
    "InnerLoop",
    "Limits",
    "OuterLoop",
    "Requirements",
    "Scenario",
    "SimulationSettings",
    "YawLoop",
]

DEFAULT_CONFIG_NAME = "<built-in default>"
"""Name used in messages for the built-in default robot (same as examples/robot.toml)."""


@dataclass(frozen=True, kw_only=True)
class InnerLoop:
    """Tilt/velocity law of eq. (32), given by its poles, its gains or LQR weights.

    Exactly one of ``poles``, ``(k10, k11, k20)`` and ``lqr`` is set.

    Attributes
    ----------
    poles : tuple of complex or None
        Wanted closed-loop poles of eq. (33), 1/s.
    k10 : float or None
        Tilt gain, N m/rad.
    k11 : float or None
        Tilt-rate gain, N m s/rad.
    k20 : float or None
        Velocity-error gain, N m s/m.
    lqr : LqrWeights or None
        Weights of an LQR design on eq. (31) (``lqr = { q = [...], r = ... }``).
    acceleration_feedforward : bool
        Regulate to the reference state (the lean and torque of the reference's
        acceleration, :func:`balbot_cli.design.acceleration_feedforward`) instead of
        upright; ``False`` (the default) is the paper's law (32).
    """

    poles: tuple[complex, ...] | None = None
    k10: float | None = None
    k11: float | None = None
    k20: float | None = None
    lqr: LqrWeights | None = None
    acceleration_feedforward: bool = False


@dataclass(frozen=True, kw_only=True)
class Controller:
    """The cascade controller of section 3."""

    inner: InnerLoop
    yaw: YawLoop
    outer: OuterLoop


@dataclass(frozen=True, kw_only=True)
class Initial:
    """Initial state of a scenario (m, m, rad, rad, m/s, rad/s, rad/s)."""

    x: float
    y: float
    theta: float = 0.0
    alpha: float = 0.0
    v: float = 0.0
    theta_dot: float = 0.0
    alpha_dot: float = 0.0


@dataclass(frozen=True)
class Limits:
    """Limits by requirement key (:mod:`balbot_cli.catalogue`), in catalogue order.

    A key that is not set is not checked. Make one with :meth:`of`; read one with
    :meth:`get` (an unknown key is a KeyError: a typo never reads as "not set").

    Attributes
    ----------
    values : tuple of (str, float)
        The limits set, ``(key, limit)`` in catalogue order.
    """

    values: tuple[tuple[str, float], ...] = ()

    @classmethod
    def of(cls, **limits: float | None) -> Limits:
        """The limits given by keyword (``None``: not set), in catalogue order."""
        for key in limits:
            requirement(key)
        every = requirements(regression=None)
        return cls(tuple((r.key, float(v)) for r in every if (v := limits.get(r.key)) is not None))

    def get(self, key: str) -> float | None:
        """The limit of ``key`` (``None``: not set)."""
        requirement(key)
        for k, v in self.values:
            if k == key:
                return v
        return None

    def keys(self) -> tuple[str, ...]:
        """The keys that are set."""
        return tuple(k for k, _ in self.values)

    def only(self, keys: Iterable[str]) -> Limits:
        """These limits restricted to ``keys``."""
        wanted = set(keys)
        return Limits(tuple((k, v) for k, v in self.values if k in wanted))

    def updated(self, **limits: float | None) -> Limits:
        """These limits with ``limits`` set (``None`` removes one)."""
        return Limits.of(**{**dict(self.values), **limits})


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A reference trajectory, an initial state and a duration.

    Attributes
    ----------
    name : str
        Table name under ``[scenarios]``.
    reference : str
        One of ``circle``, ``line``, ``figure8``, ``waypoints``.
    options : tuple of (str, value)
        The reference's own parameters (SI), validated for its kind; use :meth:`opt`.
    initial : Initial
        Initial state.
    duration : float
        Simulated time, s.
    limits : Limits
        The scenario-scope requirements in force (``[requirements]``'s, overridden by
        the scenario's own ``requirements`` table).
    """

    name: str
    reference: str
    options: tuple[tuple[str, Any], ...]
    initial: Initial
    duration: float
    limits: Limits = field(default_factory=Limits)

    def opt(self, key: str) -> Any:
        """Value of one reference option."""
        return dict(self.options)[key]


@dataclass(frozen=True, kw_only=True)
class AnalysisSettings:
    """Linear-analysis settings.

    Attributes
    ----------
    v0 : float
        Speed of the operating point of the linearisation, m/s.
    sample_time : float or None
        Controller sample time for the discrete analysis, s.
    delay : float
        Extra computation/transport delay of the sampled loop, s.
    """

    v0: float = 0.0
    sample_time: float | None = None
    delay: float = 0.0


@dataclass(frozen=True, kw_only=True)
class Requirements:
    """Limits checked by ``balbot check``: ``[requirements]`` and ``[requirements.regression]``.

    Attributes
    ----------
    limits : Limits
        Every limit set, by its key in the catalogue (:mod:`balbot_cli.catalogue`); the
        scenario-scope ones are the defaults of every scenario.
    defaulted : bool
        True when the config has no ``[requirements]`` table and :data:`DEFAULT_REQUIREMENTS` apply.
    """

    limits: Limits = field(default_factory=Limits)
    defaulted: bool = False

    @classmethod
    def of(cls, *, defaulted: bool = False, **limits: float | None) -> Requirements:
        """Requirements with the limits given by keyword (``None``: not set)."""
        return cls(limits=Limits.of(**limits), defaulted=defaulted)

    def get(self, key: str) -> float | None:
        """The limit of ``key`` (``None``: not checked)."""
        return self.limits.get(key)

    @property
    def scenario(self) -> Limits:
        """The scenario-scope limits: the defaults of every scenario."""
        return self.limits.only(keys(scope="scenario"))


DEFAULT_REQUIREMENTS = Requirements.of(
    defaulted=True, **{r.key: r.default for r in requirements(regression=None) if r.default is not None}
)
"""The limits ``balbot check`` applies to a config without a ``[requirements]`` table: the
catalogue's defaults (flight-control style: |GM| >= 6 dB up and down, PM >= 35 deg, 20 ms
delay margin, peak |S| and |T| <= 6 dB, the inner loop 3x faster than the outer); every
loop must be stable and no robot may fall in any scenario in every case."""


@dataclass(frozen=True, kw_only=True)
class Config:
    """A whole ``balbot.toml``.

    Attributes
    ----------
    source : str
        Path of the file, or :data:`DEFAULT_CONFIG_NAME`.
    text : str
        The file's text (for provenance hashes).
    tune : TuneSettings
        ``[tune]``: defaults of ``balbot tune``.
    uncertainty : Uncertainty or None
        The ``[uncertainty]`` table (``balbot robust``).
    region : RegionSettings or None
        The ``[robust.region]`` table (region of attraction).
    firmware : FirmwareSettings or None
        ``[firmware]``: the scenarios run as the firmware runs them (``None``: the ideal
        continuous loop).
    sensors : SensorModel or None
        ``[sensors]`` (``None``: the firmware sees the true state).
    motor : MotorModel or None
        ``[motor]``: the motors' torque-speed limit (``None``: none).
    identify : TelemetryColumns
        ``[identify]``: how the robot's telemetry logs are read (column names, units).
    model_validation : ModelValidation or None
        ``[model_validation]``: the robot's logs ``balbot check`` replays on ``robot``.
    """

    source: str
    text: str
    robot: RobotParams
    controller: Controller
    scenarios: tuple[Scenario, ...]
    simulation: SimulationSettings
    analysis: AnalysisSettings
    requirements: Requirements
    uncertainty: Uncertainty | None = None
    region: RegionSettings | None = None
    firmware: FirmwareSettings | None = None
    sensors: SensorModel | None = None
    motor: MotorModel | None = None
    tune: TuneSettings = field(default_factory=TuneSettings)
    identify: TelemetryColumns = field(default_factory=TelemetryColumns, hash=False)  # (its column map is a dict)
    model_validation: ModelValidation | None = None

    def plausibility(self) -> list[str]:
        """What is physically implausible about the robot (a unit slip inside every key's
        range), one sentence each; empty when nothing is
        (:func:`~balbot_cli.model.plausibility.plausibility_warnings`)."""
        from ..model.plausibility import plausibility_warnings

        limits = []
        if self.robot.tau_max is not None:
            limits.append((self.robot.tau_max, "robot.tau_max"))
        if self.motor is not None:
            limits.append((self.motor.stall_torque, "the motors' stall torque kt V / R"))
        limit, name = min(limits) if limits else (None, "")
        return plausibility_warnings(self.robot, torque_limit=limit, limit_name=name)

    def scenario(self, name: str) -> Scenario:
        """The scenario called ``name``; ConfigError with the known names otherwise."""
        for s in self.scenarios:
            if s.name == name:
                return s
        known = ", ".join(s.name for s in self.scenarios) or "none"
        hint = did_you_mean(name, [s.name for s in self.scenarios])
        raise ConfigError(f"{self.source}: no scenario {name!r}{hint} (known: {known})")
