"""The pipeline layer: a config run through design, analysis and every scenario.

The only layer that takes a :class:`~balbot_cli.config.Config` and calls the pure
core with typed values (``from_config``); ``run`` computes everything once and
``summary`` makes the JSON-ready result that the gate and the report read.
"""

from .from_config import (
    analyze_config,
    design_of,
    firmware_model_of,
    law_from_config,
    make_reference,
    resolve_gains,
    scenario_initial_state,
    simulate_scenario,
    simulation_engine,
    tracking_speed,
)
from .run import PipelineResult, run_pipeline
from .summary import SUMMARY_FORMAT, summarize
from .summary_types import Summary

__all__ = [
    "SUMMARY_FORMAT",
    "PipelineResult",
    "Summary",
    "analyze_config",
    "design_of",
    "firmware_model_of",
    "law_from_config",
    "make_reference",
    "resolve_gains",
    "run_pipeline",
    "scenario_initial_state",
    "simulate_scenario",
    "simulation_engine",
    "summarize",
    "tracking_speed",
]
