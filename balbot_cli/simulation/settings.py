"""Settings of the continuous closed-loop simulation (solver, fall limit, logging)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SimulationSettings"]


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
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "DOP853"
    fall_deg: float = 60.0
    output_dt: float = 0.01
