"""Names of the controller signals a run logs beside the state."""

from __future__ import annotations

__all__ = ["SIGNAL_NAMES"]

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
)
"""Logged controller signals, in the columns of :attr:`SimResult.signals`."""
