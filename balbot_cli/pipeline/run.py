"""The one pipeline behind ``report`` and ``check``: config -> design -> analysis -> runs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..analysis import Analysis
from ..config import Config
from ..design import DesignResult
from ..identify import LogFit
from ..simulation import SimResult
from .from_config import analyze_config, design_of, simulate_scenario, simulation_engine
from .identify import replay_logs

__all__ = ["PipelineResult", "run_pipeline"]


@dataclass(frozen=True, kw_only=True)
class PipelineResult:
    """Everything computed for one config.

    Attributes
    ----------
    config : Config
    design : DesignResult
        Gains, poles, separation.
    analysis : balbot_cli.analysis.Analysis
        Linear loop analysis.
    runs : tuple of balbot_cli.simulation.SimResult
        One run per scenario, in config order: as the firmware runs it when the config
        has ``[firmware]``, else the ideal continuous loop.
    ideal_runs : tuple of balbot_cli.simulation.SimResult
        With ``[firmware]`` and ``run_pipeline(ideal=True)``: the same scenarios in the
        ideal continuous loop, for comparison; else empty.
    model_fits : tuple of balbot_cli.identify.LogFit
        Each ``[model_validation]`` log replayed on the config's robot (only the initial
        states and the sensor nuisances free), in config order; empty without the table.
    """

    config: Config
    design: DesignResult
    analysis: Analysis
    runs: tuple[SimResult, ...]
    ideal_runs: tuple[SimResult, ...] = ()
    model_fits: tuple[LogFit, ...] = ()


def run_pipeline(
    config: Config,
    *,
    progress: Callable[[str], None] | None = None,
    tick: Callable[[float], None] | None = None,
    cascade: bool = True,
    loci: bool = True,
    ideal: bool = False,
    analysed: Callable[[Analysis], None] | None = None,
) -> PipelineResult:
    """Design, analyse and simulate every scenario of a config.

    Parameters
    ----------
    config : Config
        A loaded config.
    progress : callable or None
        Called with a stage name (``"design"``, ``"analysis"``, ``"scenario <name>"``)
        before each stage; the CLI shows it on a terminal.
    tick : callable or None
        Called during a scenario with the fraction of it simulated (0..1).
    cascade : bool
        Include the linearised cascade in the analysis.
    loci : bool
        Compute the root loci (the report shows them; the gate does not need them).
    ideal : bool
        With ``[firmware]``, also run every scenario in the ideal continuous loop (the
        report shows both; the gate judges the firmware's runs only).
    analysed : callable or None
        Called with the analysis as soon as it is computed, before the scenarios run
        (``balbot report`` hands its figures to worker processes then).

    The ``[model_validation]`` logs are replayed on the robot last (stage ``"model validation"``).
    """

    def say(stage: str) -> None:
        if progress is not None:
            progress(stage)

    say("design")
    design = design_of(config)
    say("analysis")
    analysis = analyze_config(config, gains=design.gains, cascade=cascade, loci=loci)
    if analysed is not None:
        analysed(analysis)
    # one engine for all the continuous-loop runs: auto weighs loading the compiled kernel
    # against their simulated time together
    both = ideal and config.firmware is not None
    seconds = sum(s.duration for s in config.scenarios) if (config.firmware is None or both) else 0.0
    engine = simulation_engine(config, ideal=True, seconds=seconds)
    runs = []
    for scen in config.scenarios:
        say(f"scenario {scen.name}")
        # (a firmware run takes the firmware loop's stepper whatever the engine)
        runs.append(
            simulate_scenario(config, scen.name, progress=tick, engine=engine if config.firmware is None else None)
        )
    ideal_runs = []
    if both:
        for scen in config.scenarios:
            say(f"scenario {scen.name} (ideal loop)")
            ideal_runs.append(simulate_scenario(config, scen.name, ideal=True, progress=tick, engine=engine))
    fits: tuple[LogFit, ...] = ()
    if config.model_validation is not None:
        say("model validation")
        fits = replay_logs(config)
    return PipelineResult(
        config=config,
        design=design,
        analysis=analysis,
        runs=tuple(runs),
        ideal_runs=tuple(ideal_runs),
        model_fits=fits,
    )
