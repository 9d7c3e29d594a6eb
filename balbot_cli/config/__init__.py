"""The config layer: ``balbot.toml`` read, validated and turned into typed dataclasses.

This is the only layer below the pipeline that knows the file format; the core layers
take ``RobotParams``, gains and arrays, never a :class:`Config`.
"""

from .load import config_mapping, default_config_text, load_config, loads_config, read_user_file
from .reader import parse_complex
from .schema import (
    DEFAULT_CONFIG_NAME,
    DEFAULT_REQUIREMENTS,
    AnalysisSettings,
    Config,
    Controller,
    Initial,
    InnerLoop,
    Limits,
    OuterLoop,
    Requirements,
    Scenario,
    SimulationSettings,
    YawLoop,
)
from .tune import TUNE_GROUPS, TuneBounds, TuneObjective, TuneSettings

__all__ = [
    "DEFAULT_CONFIG_NAME",
    "DEFAULT_REQUIREMENTS",
    "TUNE_GROUPS",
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
    "TuneBounds",
    "TuneObjective",
    "TuneSettings",
    "YawLoop",
    "config_mapping",
    "default_config_text",
    "load_config",
    "loads_config",
    "parse_complex",
    "read_user_file",
]
