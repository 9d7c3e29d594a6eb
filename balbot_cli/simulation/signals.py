"""Names of the controller signals a run logs beside the state."""

from __future__ import annotations

__all__ = ["FIRMWARE_SIGNAL_NAMES", "MEASURED_NAMES", "SIGNAL_NAMES"]

SIGNAL_NAMES: tuple[str, ...] = (
    "x_ref",
    "y_ref",
    "theta_ref",
    "v_ref",
    "theta_dot_ref",
    "v_d",
    "theta_dot_d",
    "tau1",
    "tau2",
    "d",
    "d_v",
    "d_n",
    "e1",
    "e2",
    "e3",
    "saturated",
    "tau1_requested",
    "tau2_requested",
)
"""Logged controller signals, in the columns of :attr:`SimResult.signals`. ``tau1``,
``tau2`` are the torques applied to the wheels (after the saturation, and in a firmware
run after the delay and the motor's torque-speed limit); ``tau1_requested``,
``tau2_requested`` what the control law asked for (before any limit), N m."""

MEASURED_NAMES: tuple[str, ...] = (
    "x_measured",
    "y_measured",
    "theta_measured",
    "alpha_measured",
    "alpha_dot_measured",
    "v_measured",
    "theta_dot_measured",
)
"""What the firmware's controller saw at its last sample (the measurement, with v and
theta' after its velocity filter); logged by a firmware run after :data:`SIGNAL_NAMES`."""

FIRMWARE_SIGNAL_NAMES: tuple[str, ...] = SIGNAL_NAMES + MEASURED_NAMES
"""Columns of a firmware run's :attr:`SimResult.signals`."""
