"""The cascade controller of section 3: outer tracking loop (eqs. 14-25), the
input-output linearised yaw law (eqs. 26-30) and the tilt/velocity law (eq. 32).

A pure core layer. Each law has a readable form and a fast form on plain floats; the
simulators call the fast forms, the tests check they agree.
"""

from .cascade import ControlOutput, control_torques
from .gains import AccelerationFeedforward, ControlLaw, InnerGains, OuterLoop, YawLoop, outer_law
from .inner import InnerConstants, inner_constants, inner_core
from .outer import OuterOutput, outer_core, outer_loop, wrap_angle
from .sampled import (
    MEASUREMENT_FIELDS,
    SampledConstants,
    SampledController,
    SampledOutput,
    filter_coefficient,
    sampled_step,
)
from .switching import SWITCH_HYSTERESIS, initial_sign, switch_sign

__all__ = [
    "MEASUREMENT_FIELDS",
    "SWITCH_HYSTERESIS",
    "AccelerationFeedforward",
    "ControlLaw",
    "ControlOutput",
    "InnerConstants",
    "InnerGains",
    "OuterLoop",
    "OuterOutput",
    "SampledConstants",
    "SampledController",
    "SampledOutput",
    "YawLoop",
    "control_torques",
    "filter_coefficient",
    "initial_sign",
    "inner_constants",
    "inner_core",
    "outer_core",
    "outer_law",
    "outer_loop",
    "sampled_step",
    "switch_sign",
    "wrap_angle",
]
