"""The one place where a :class:`~balbot_cli.config.Config` becomes typed core inputs.

Every function here reads a config and calls the pure core with ``RobotParams``,
gains, references and arrays; nothing below this layer sees a ``Config``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

import numpy as np

from ..analysis import Analysis, FirmwareModel, analyze, firmware_model
from ..config import Config, Scenario
from ..controller import ControlLaw, InnerGains
from ..design import (
    SEPARATION_FACTOR,
    DesignResult,
    LqrWeights,
    acceleration_feedforward,
    check_gains,
    inner_loop_gains,
    judge_design,
    lqr_design,
)
from ..errors import ConfigError, DesignError
from ..model import initial_state
from ..reference import Reference, reference_spec
from ..simulation import (
    COMPILED_METHODS,
    ENGINES,
    FirmwareSettings,
    SampledControllerLike,
    SensorModel,
    SimResult,
    simulate,
    simulate_firmware,
)
from ..simulation.engine import choose_engine

__all__ = [
    "analyze_config",
    "design_of",
    "firmware_model_of",
    "law_from_config",
    "make_reference",
    "resolve_gains",
    "scenario_initial_state",
    "simulate_scenario",
    "simulation_engine",
    "tracking_speed",
]


def resolve_gains(config: Config) -> InnerGains:
    """The inner-loop gains of a config: given directly, placed from its poles (eq. 39), or by LQR."""
    inner = config.controller.inner
    with _inner_errors(config):
        if inner.poles is not None:
            return inner_loop_gains(config.robot, inner.poles)
        if inner.lqr is not None:
            gains = lqr_design(config.robot, inner.lqr).gains
        else:
            assert inner.k10 is not None and inner.k11 is not None and inner.k20 is not None
            gains = InnerGains(k10=inner.k10, k11=inner.k11, k20=inner.k20)
        check_gains(config.robot, gains)
        return gains


@contextmanager
def _inner_errors(config: Config, where: str | None = None) -> Iterator[None]:
    """Prefix a DesignError with the file and the table (or option) it comes from."""
    try:
        yield
    except DesignError as exc:
        if where is None:
            inner = config.controller.inner
            if inner.poles is not None:
                where = "controller.inner.poles = [" + ", ".join(_fmt_pole(z) for z in inner.poles) + "]"
            elif inner.lqr is not None:
                where = "controller.inner.lqr"
            else:
                where = "controller.inner"
            where = f"{config.source}: {where}"
        raise DesignError(f"{where}: {exc}") from None


def _fmt_pole(z: complex) -> str:
    return f"{z.real:g}" if z.imag == 0 else f"'{z.real:g}{z.imag:+g}j'"


def law_from_config(config: Config) -> ControlLaw:
    """The control law of a config (gains resolved from poles where given; the acceleration
    feedforward's constants, when it is on, from the config's robot)."""
    return ControlLaw(
        robot=config.robot,
        gains=resolve_gains(config),
        yaw=config.controller.yaw,
        outer=config.controller.outer,
        acceleration_ff=acceleration_feedforward(config.robot)
        if config.controller.inner.acceleration_feedforward
        else None,
    )


def tracking_speed(config: Config) -> tuple[float, float, str]:
    """Speed (m/s) and heading (rad) of the steady tracking the outer loop is judged at.

    ``analysis.v0`` when it is non-zero, else the first ``line`` scenario's speed, else
    1 m/s. Returns ``(speed, heading, where it comes from)``.
    """
    v0 = float(config.analysis.v0)
    lines = [s for s in config.scenarios if s.reference == "line"]
    heading = float(lines[0].opt("heading")) if lines else 0.0
    if v0 != 0.0:
        return v0, heading, "analysis.v0"
    if lines:
        return float(lines[0].opt("speed")), heading, f"scenario {lines[0].name!r}"
    return 1.0, heading, "default 1 m/s (analysis.v0 = 0 and no line scenario)"


def design_of(config: Config, poles: Iterable[complex] | None = None, *, lqr: LqrWeights | None = None) -> DesignResult:
    """The design of a config: gains, achieved poles, yaw pole and time-scale separation.

    Parameters
    ----------
    config : Config
        A loaded config.
    poles : iterable of complex or None
        Poles to place instead of the config's inner-loop table (already checked by
        the caller; unstable ones are placed as given).
    lqr : LqrWeights or None
        LQR weights to use instead of the config's inner-loop table.
    """
    c = config.controller
    required = config.requirements.get("min_time_scale_separation")
    common = dict(
        yaw_k=c.yaw.k,
        outer=c.outer,
        v_r=tracking_speed(config)[0],
        source=config.source,
        required=SEPARATION_FACTOR if required is None else required,  # the rule, or the config's own limit
    )
    if poles is not None and lqr is not None:
        raise ValueError("give poles or lqr, not both")
    if poles is not None:
        with _inner_errors(config, "--poles " + ",".join(_fmt_pole(complex(z)).strip("'") for z in poles)):
            return judge_design(config.robot, poles=tuple(poles), **common)  # type: ignore[arg-type]
    if lqr is not None:
        with _inner_errors(config, "--lqr"):
            return judge_design(config.robot, lqr=lqr, **common)  # type: ignore[arg-type]
    with _inner_errors(config):
        if c.inner.lqr is not None:
            return judge_design(config.robot, lqr=c.inner.lqr, **common)  # type: ignore[arg-type]
        if c.inner.poles is not None:
            return judge_design(config.robot, poles=c.inner.poles, **common)  # type: ignore[arg-type]
    return judge_design(config.robot, gains=resolve_gains(config), **common)  # type: ignore[arg-type]


def analyze_config(
    config: Config,
    *,
    sample_time: float | None = None,
    delay: float | None = None,
    gains: InnerGains | None = None,
    cascade: bool = True,
    loci: bool = True,
) -> Analysis:
    """The linear analysis of a config (see :func:`balbot_cli.analysis.analyze`).

    ``sample_time`` and ``delay`` default to ``[analysis]``; ``gains`` to the config's.
    """
    law = law_from_config(config)
    if gains is not None:
        law = ControlLaw(robot=law.robot, gains=gains, yaw=law.yaw, outer=law.outer)
    ts = config.analysis.sample_time if sample_time is None else sample_time
    dl = (config.analysis.delay or 0.0) if delay is None else delay
    speed, heading, source = tracking_speed(config)
    return analyze(
        law,
        v0=config.analysis.v0,
        cascade_speed=speed if cascade else None,
        cascade_heading=heading,
        cascade_source=source,
        loci=loci,
        sample_time=ts,
        delay=dl,
        firmware=None if ts is None else firmware_model_of(config, ts, dl),
    )


def firmware_model_of(
    config: Config,
    sample_time: float,
    delay: float,
    *,
    firmware: FirmwareSettings | None = None,
    sensors: SensorModel | None = None,
) -> FirmwareModel:
    """The sampled controller a config's loops are analysed with: its ``[firmware]`` filter and
    ``[sensors]`` measurement path (none of them: no filter, the true state at each sample);
    ``firmware`` and ``sensors`` replace the config's (a robust sample's own)."""
    fw = config.firmware if firmware is None else firmware
    sensors = config.sensors if sensors is None else sensors
    return firmware_model(
        sample_time,
        delay,
        cutoff_hz=None if fw is None else fw.velocity_cutoff_hz,
        sensors=fw is not None and sensors is not None,
        yaw_rate="encoders" if sensors is None else sensors.yaw_rate,
    )


def make_reference(scenario: Scenario) -> Reference:
    """The reference trajectory of a configured scenario: its kind's spec
    (:func:`~balbot_cli.reference.reference_spec`), the one place per kind."""
    return reference_spec(scenario.reference, scenario.options).reference()


def scenario_initial_state(config: Config, scenario: Scenario) -> np.ndarray:
    """The initial state vector of a scenario."""
    i = scenario.initial
    return initial_state(
        config.robot,
        x=i.x,
        y=i.y,
        theta=i.theta,
        alpha=i.alpha,
        v=i.v,
        theta_dot=i.theta_dot,
        alpha_dot=i.alpha_dot,
    )


def simulation_engine(
    config: Config, *, ideal: bool = False, engine: str | None = None, seconds: float | None = None
) -> str:
    """The engine a run of the config takes: ``"scipy"`` or ``"compiled"``.

    ``engine`` (``auto``, ``scipy`` or ``compiled``; default ``[simulation] engine``)
    chooses for the continuous loop (:func:`~balbot_cli.simulation.engine.choose_engine`:
    ``auto`` takes the compiled kernel where it is loaded already, or cached on disk and
    ``seconds`` of simulated time repay loading it); the firmware-faithful loop
    (``[firmware]`` and not ``ideal``) always runs its own stepper (``"scipy"``).

    Parameters
    ----------
    seconds : float or None
        Simulated time of the runs ahead on this engine, s; default the longest scenario.

    Raises
    ------
    ConfigError
        ``engine = "compiled"`` given here for a run it cannot do: the firmware loop, or
        a stiff ``simulation.method`` (the config's own ``engine`` is checked on load).
    """
    sim = config.simulation
    choice = sim.engine if engine is None else engine
    if choice not in ENGINES:
        raise ConfigError(f"--engine {choice}: expected one of {', '.join(ENGINES)}")
    firmware_loop = config.firmware is not None and not ideal
    if engine == "compiled":
        if firmware_loop:
            raise ConfigError(
                f"--engine compiled: {config.source} has a [firmware] table: a single run of its loop (sampled "
                "controller, delay, sensors, motor) has its own stepper (its compiled kernel runs the sweeps of "
                "balbot robust and tune); --engine chooses for the continuous loop: add --ideal"
            )
        if sim.method not in COMPILED_METHODS:
            raise ConfigError(
                f"--engine compiled: the compiled engine is explicit Runge-Kutta; {config.source}: "
                f"simulation.method = {sim.method} (a stiff solver) needs the scipy engine"
            )
    if firmware_loop:
        return "scipy"
    if seconds is None:
        seconds = max((s.duration for s in config.scenarios), default=0.0)
    return choose_engine(choice, method=sim.method, seconds=seconds)


def simulate_scenario(
    config: Config,
    name: str,
    *,
    ideal: bool = False,
    controller: SampledControllerLike | None = None,
    progress: Callable[[float], None] | None = None,
    engine: str | None = None,
) -> SimResult:
    """Simulate the named scenario of a config.

    With a ``[firmware]`` table the loop runs as the firmware runs it
    (:func:`balbot_cli.simulation.simulate_firmware`: sampled controller, delay, the
    ``[sensors]`` and ``[motor]`` models); without one, or with ``ideal``, the
    continuous controller with exact state, on the engine of :func:`simulation_engine`
    (:func:`balbot_cli.simulation.simulate`, scipy, or
    :func:`balbot_cli.simulation.compiled.simulate_compiled`); the result's ``engine``
    says which ran.

    Parameters
    ----------
    config : Config
        A loaded config.
    name : str
        Scenario name.
    ideal : bool
        Run the ideal continuous loop even when the config has ``[firmware]``.
    controller : SampledControllerLike or None
        The sampled controller to run in the firmware loop (e.g. the compiled C export);
        default the Python one.
    progress : callable or None
        Called with the fraction of the run done (0..1), about every 1 %.
    engine : str or None
        ``auto``, ``scipy`` or ``compiled`` instead of ``[simulation] engine``.
    """
    scenario = config.scenario(name)
    which = simulation_engine(config, ideal=ideal, engine=engine, seconds=scenario.duration)
    common = dict(
        law=law_from_config(config),
        x0=scenario_initial_state(config, scenario),
        duration=scenario.duration,
        settings=config.simulation,
        name=name,
        progress=progress,
    )
    if config.firmware is None or ideal:
        if controller is not None:
            raise ValueError("a sampled controller runs only in the firmware loop")
        if which == "compiled":
            from ..simulation.batch import ReferenceSpec
            from ..simulation.compiled import simulate_compiled

            spec = ReferenceSpec(kind=scenario.reference, options=scenario.options)
            return simulate_compiled(reference=spec, **common)  # type: ignore[arg-type]
        return simulate(reference=make_reference(scenario), **common)  # type: ignore[arg-type]
    return simulate_firmware(
        firmware=config.firmware,
        sensors=config.sensors,
        motor=config.motor,
        controller=controller,
        reference=make_reference(scenario),
        **common,  # type: ignore[arg-type]
    )
