"""Settings of the continuous closed-loop simulation (solver, fall limit, logging)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["COMPILED_METHODS", "ENGINES", "SimulationSettings"]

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
        compiled on first use, ~20 s, then cached on disk) or ``"auto"``: compiled when
        numba's cache already holds the kernel and ``method`` is one it stands in for
        (:data:`COMPILED_METHODS`), else scipy, so that auto never compiles. The
        firmware-faithful loop has its own stepper and ignores it.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "DOP853"
    fall_deg: float = 60.0
    output_dt: float = 0.01
    engine: str = "auto"
