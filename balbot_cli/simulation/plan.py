"""What every engine prepares alike before a continuous-loop run: grid, fall limit, budget, messages.

The scipy run (:func:`~.continuous.simulate`), the compiled single run
(:func:`~.compiled.simulate_compiled`) and the batch (:func:`~.batch.kernel_args`) take
their logged times, fall limit and budget of evaluations from :func:`run_plan`, and say
a failure in the words of :func:`chatter_message`, :func:`stalled_message` and
:func:`step_message`, so that the engines cannot differ in them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .settings import SimulationSettings, evaluation_budget

__all__ = ["RunPlan", "chatter_message", "output_grid", "run_plan", "stalled_message", "step_message"]


def output_grid(duration: float, output_dt: float) -> np.ndarray:
    """The logged sample times of a run, s: multiples of ``output_dt``, then ``duration``.

    The multiples are rounded to 12 decimals, far below any solver tolerance, so that a
    reader sees 16.99 s rather than 16.990000000000002 s; the last sample is the end.
    """
    n_out = math.floor(duration / output_dt + 1e-9) + 1
    t_grid = np.round(np.arange(n_out) * output_dt, 12)
    t_grid[-1] = min(t_grid[-1], duration)  # round-off must not push the last sample past the end
    if t_grid[-1] < duration - 1e-12:
        t_grid = np.append(t_grid, duration)
    return t_grid


@dataclass(frozen=True, kw_only=True)
class RunPlan:
    """The numbers a run of ``duration`` seconds is integrated with.

    Attributes
    ----------
    duration : float
        End time, s.
    grid : numpy.ndarray
        The logged times (:func:`output_grid`), s.
    fall : float
        |alpha| at which the robot has fallen, rad.
    budget : int
        Right-hand-side evaluations the run may use (:func:`~.settings.evaluation_budget`).
    rtol, atol : float
        The integration tolerances.
    """

    duration: float
    grid: np.ndarray
    fall: float
    budget: int
    rtol: float
    atol: float


def run_plan(settings: SimulationSettings, duration: float) -> RunPlan:
    """The :class:`RunPlan` of a continuous-loop run of ``duration`` seconds."""
    grid = output_grid(duration, settings.output_dt)
    grid.setflags(write=False)
    return RunPlan(
        duration=float(duration),
        grid=grid,
        fall=math.radians(settings.fall_deg),
        budget=evaluation_budget(settings, duration),
        rtol=float(settings.rtol),
        atol=float(settings.atol),
    )


def chatter_message(name: str, t: float, switches: int) -> str:
    """The one line of a run whose sgn(d_v) chattered (``switches`` switches by t)."""
    return (
        f"{name or 'simulation'}: sgn(d_v) switched {switches} times by t = {t:.4g} s "
        "(the robot chatters along d_v = 0); stopped"
    )


def stalled_message(name: str, t: float, budget: int) -> str:
    """The one line of a run that used up its evaluations (every engine says it alike)."""
    return (
        f"{name or 'simulation'}: the integration stalled at t = {t:.6g} s: {budget} right-hand-side "
        "evaluations used up ([simulation] max_evaluations) without reaching the end"
    )


def step_message(name: str, t: float, why: str) -> str:
    """The one line of a run whose solver failed at t (``why``: the solver's words)."""
    return f"{name or 'simulation'}: solver failed at t = {t:.4g} s: {why}"
