"""Choosing the controller's parameters: closed-form pole placement of the inner loop
(eqs. 33-39) or LQR on eq. (31), the yaw pole (eq. 30), and the inner/outer time-scale
separation.

A pure core layer: typed inputs (``RobotParams``, gains, poles), no config.
"""

from .feedforward import acceleration_feedforward
from .inner import (
    MAX_POLE_RATE,
    PLACEMENT_TOL,
    Coefficients,
    InnerGains,
    PoleInfo,
    characteristic_coefficients,
    characteristic_polynomial,
    check_gains,
    check_poles,
    closed_loop_matrix,
    closed_loop_poles,
    inner_loop_gains,
    pole_info,
    verify_placement,
)
from .lqr import LqrDesign, LqrWeights, check_lqr_weights, lqr_design
from .result import DesignResult, judge_design
from .separation import OUTER_RATE_TEXT, SEPARATION_FACTOR, Separation, outer_rate, separation, time_scale_separation
from .yaw import yaw_gain, yaw_pole

__all__ = [
    "MAX_POLE_RATE",
    "OUTER_RATE_TEXT",
    "PLACEMENT_TOL",
    "SEPARATION_FACTOR",
    "Coefficients",
    "DesignResult",
    "InnerGains",
    "LqrDesign",
    "LqrWeights",
    "PoleInfo",
    "Separation",
    "acceleration_feedforward",
    "characteristic_coefficients",
    "characteristic_polynomial",
    "check_gains",
    "check_lqr_weights",
    "check_poles",
    "closed_loop_matrix",
    "closed_loop_poles",
    "inner_loop_gains",
    "judge_design",
    "lqr_design",
    "outer_rate",
    "pole_info",
    "separation",
    "time_scale_separation",
    "verify_placement",
    "yaw_gain",
    "yaw_pole",
]
