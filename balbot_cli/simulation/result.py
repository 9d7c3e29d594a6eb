"""The result of one closed-loop run."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .metrics import Metrics
from .signals import SIGNAL_NAMES

__all__ = ["SimResult", "run_status"]


@dataclass(frozen=True, kw_only=True)
class SimResult:
    """Result of one closed-loop run.

    Attributes
    ----------
    scenario : str
        Scenario name.
    t : numpy.ndarray, shape (N,)
        Sample times, s.
    states : numpy.ndarray, shape (N, 8)
        States in the model's order (:data:`balbot_cli.model.STATE_NAMES`).
    theta : numpy.ndarray, shape (N,)
        Heading, rad (continuous).
    signals : numpy.ndarray, shape (N, len(SIGNAL_NAMES))
        Logged controller signals; ``theta_ref`` is unwrapped.
    switch_times : tuple of float
        Times at which sgn(d_v) switched, s.
    metrics : Metrics
    nfev : int
        Right-hand-side evaluations of the solver.
    engine : str
        What integrated the run: ``"scipy"`` (``solve_ivp``, or the firmware loop's
        stepper) or ``"compiled"`` (the numba kernel,
        :func:`~balbot_cli.simulation.compiled.simulate_compiled`).
    """

    scenario: str
    t: np.ndarray
    states: np.ndarray
    theta: np.ndarray
    signals: np.ndarray
    switch_times: tuple[float, ...]
    metrics: Metrics
    nfev: int
    signal_names: tuple[str, ...] = field(default=SIGNAL_NAMES)
    engine: str = "scipy"

    def signal(self, name: str) -> np.ndarray:
        """One logged signal by name."""
        return self.signals[:, self.signal_names.index(name)]

    @property
    def status(self) -> str:
        """``"ok"`` or ``"fell at t = ... s"`` (:func:`run_status`)."""
        return run_status(self.metrics)


def run_status(metrics: Metrics) -> str:
    """``"ok"`` or ``"fell at t = ... s"`` for a run's metrics."""
    if metrics.fell:
        return f"fell at t = {metrics.fell_at:.3f} s"
    return "ok"
