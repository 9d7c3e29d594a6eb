"""Robustness of a design: uncertain robots (Monte Carlo) and the region of attraction.

A pure core layer: distributions and the seeded draw of samples
(:mod:`~balbot_cli.robust.sampling`), the statistics of a sweep
(:mod:`~balbot_cli.robust.stats`) and the region of attraction
(:mod:`~balbot_cli.robust.region`, on the compiled batch engine, or the compiled
firmware loop with ``[firmware]``).
"""

from .region import (
    UPRIGHT_DEG,
    FirmwarePlant,
    RegionMap,
    RegionSettings,
    max_recoverable_tilt,
    reaches_fall_limit,
    region_of_attraction,
)
from .sampling import (
    ROBOT_KEYS,
    Distribution,
    Normal,
    PlantParameter,
    Relative,
    Uncertainty,
    Uniform,
    draw_samples,
    is_physical,
    plant_of,
    robot_of,
)
from .stats import Correlation, failure_correlations, wilson_interval

__all__ = [
    "ROBOT_KEYS",
    "UPRIGHT_DEG",
    "Correlation",
    "Distribution",
    "FirmwarePlant",
    "Normal",
    "PlantParameter",
    "RegionMap",
    "RegionSettings",
    "Relative",
    "Uncertainty",
    "Uniform",
    "draw_samples",
    "failure_correlations",
    "is_physical",
    "max_recoverable_tilt",
    "plant_of",
    "reaches_fall_limit",
    "region_of_attraction",
    "robot_of",
    "wilson_interval",
]
