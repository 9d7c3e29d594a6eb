"""Settings of the continuous closed-loop simulation (solver, fall limit, logging)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BUDGET_BASE",
    "BUDGET_PER_RESTART",
    "BUDGET_PER_SECOND",
    "COMPILED_METHODS",
    "ENGINES",
    "SimulationSettings",
    "evaluation_budget",
]

ENGINES = ("auto", "scipy", "compiled")
"""What may integrate a continuous-loop run (:attr:`SimulationSettings.engine`)."""

COMPILED_METHODS = ("RK45", "DOP853")
"""``method`` values the compiled engine stands in for: explicit Runge-Kutta (it
integrates with Dormand-Prince 5(4)); a stiff solver (Radau, LSODA) stays on scipy."""


@dataclass(frozen=True, kw_only=True)
class SimulationSettings:
    """Solver settings shared by all scenarios.

    Attributes
    ----------
    rtol, atol : float
        Relative and absolute tolerances of ``solve_ivp``.
    method : str
        ``solve_ivp`` method.
    fall_deg : float
        |alpha| beyond which the robot counts as fallen, degrees.
    output_dt : float
        Spacing of the logged samples, s.
    engine : str
        What integrates a run of the continuous loop: ``"scipy"`` (``solve_ivp`` with
        ``method``), ``"compiled"`` (the numba kernel of
        :mod:`~balbot_cli.simulation.compiled`, Dormand-Prince 5(4) at ``rtol``/``atol``;
        compiled on first use, then cached on disk) or ``"auto"``: compiled when
        numba's cache already holds the kernel and ``method`` is one it stands in for
        (:data:`COMPILED_METHODS`), else scipy, so that auto never compiles. The
        firmware-faithful loop has its own stepper and ignores it.
    max_evaluations : int or None
        Budget of right-hand-side evaluations of one run; a run that needs more stops
        with a :class:`~balbot_cli.errors.SimulationError` naming the simulated time it
        reached (a stalled integration, never a hang). ``None``: :func:`evaluation_budget`'s
        default for the run's length.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "DOP853"
    fall_deg: float = 60.0
    output_dt: float = 0.01
    engine: str = "auto"
    max_evaluations: int | None = None


BUDGET_BASE = 200_000
"""Right-hand-side evaluations every run may use, whatever its length."""
BUDGET_PER_SECOND = 100_000
"""Evaluations per simulated second on top (the default robot needs 150-1300 per second
at the default tolerances, 2600 in the firmware loop at 100 Hz; the stiffest allowed
loop, poles at -1e4 1/s, about 20 000 on an explicit solver's stability limit)."""
BUDGET_PER_RESTART = 64
"""Evaluations per restart of the integrator on top (each firmware sample and command)."""


def evaluation_budget(settings: SimulationSettings, duration: float, restarts: int = 0) -> int:
    """The budget of right-hand-side evaluations of one run of ``duration`` seconds.

    ``settings.max_evaluations`` when given, else :data:`BUDGET_BASE` +
    :data:`BUDGET_PER_SECOND` per simulated second + :data:`BUDGET_PER_RESTART` per
    restart of the integrator (``restarts``: the firmware loop's samples and commands).
    """
    if settings.max_evaluations is not None:
        return int(settings.max_evaluations)
    return int(BUDGET_BASE + BUDGET_PER_SECOND * max(duration, 0.0) + BUDGET_PER_RESTART * max(restarts, 0))
