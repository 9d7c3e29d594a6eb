"""The typed form of a ``balbot.toml``: one frozen dataclass per table.

The controller's and the simulation's own parameter types
(:class:`~balbot_cli.controller.YawLoop`, :class:`~balbot_cli.controller.OuterLoop`,
:class:`~balbot_cli.simulation.SimulationSettings`, :class:`~balbot_cli.model.RobotParams`)
belong to the core layers and are used here as they are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..controller import OuterLoop, YawLoop
from ..design import LqrWeights
from ..errors import ConfigError
from ..model import RobotParams
from ..robust import RegionSettings, Uncertainty
from ..simulation import FirmwareSettings, MotorModel, SensorModel, SimulationSettings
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
    "OuterLoop",
    "RegressionLimits",
    "Requirements",
    "Scenario",
    "ScenarioLimits",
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


@dataclass(frozen=True, kw_only=True)
class ScenarioLimits:
    """Per-scenario requirements (all optional; ``None`` = not checked).

    ``max_torque`` (N m) limits the torque the control law requests (before saturation),
    ``max_saturated_time`` (s) the time with a torque at its limit.
    """

    max_tilt_deg: float | None = None
    max_final_error: float | None = None
    max_settling_time: float | None = None
    max_torque: float | None = None
    max_saturated_time: float | None = None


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
    limits : ScenarioLimits
        Overrides of the scenario-level requirements.
    """

    name: str
    reference: str
    options: tuple[tuple[str, Any], ...]
    initial: Initial
    duration: float
    limits: ScenarioLimits = field(default_factory=ScenarioLimits)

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
class RegressionLimits:
    """Limits on the change against a baseline (``balbot check --baseline``)."""

    max_phase_margin_loss_deg: float | None = None
    max_gain_margin_loss_db: float | None = None
    max_tilt_increase_deg: float | None = None
    max_final_error_increase: float | None = None


@dataclass(frozen=True, kw_only=True)
class Requirements:
    """Limits checked by ``balbot check`` (all optional; ``None`` = not checked)."""

    min_phase_margin_deg: float | None = None
    min_gain_margin_db: float | None = None
    min_disk_margin: float | None = None
    min_delay_margin_s: float | None = None
    max_pole_real: float | None = None
    max_sensitivity_db: float | None = None
    min_time_scale_separation: float | None = None
    min_robust_fraction: float | None = None
    min_recoverable_tilt_deg: float | None = None
    scenario: ScenarioLimits = field(default_factory=ScenarioLimits)
    regression: RegressionLimits = field(default_factory=RegressionLimits)
    defaulted: bool = False
    """True when the config has no ``[requirements]`` table and :data:`DEFAULT_REQUIREMENTS` apply."""


DEFAULT_REQUIREMENTS = Requirements(
    min_phase_margin_deg=35.0,
    min_gain_margin_db=6.0,
    min_delay_margin_s=0.02,
    max_sensitivity_db=6.0,
    min_time_scale_separation=3.0,
    defaulted=True,
)
"""The limits ``balbot check`` applies to a config without a ``[requirements]`` table
(flight-control style: |GM| >= 6 dB up and down, PM >= 35 deg, 20 ms delay margin,
peak |S| and |T| <= 6 dB, the inner loop 3x faster than the outer); every loop must be
stable and no robot may fall in any scenario in every case."""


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
