"""The sampled controller the firmware runs: one step per sample, from measurements only.

At each sample the firmware has a measurement ``(x, y, theta, alpha, alpha_dot, v,
theta_dot)`` (odometry, encoder differences, IMU; the order of ``balbot_measurement`` in
the C export) and the reference of :meth:`balbot_cli.reference.Reference.raw`. One step:

1. velocity filter: ``v_f <- v_f + beta (v - v_f)`` and the same for theta', a first-order
   low-pass of cut-off ``f_c`` discretised exactly for a constant input over a sample,
   ``beta = 1 - exp(-2 pi f_c Ts)``; the first step starts the filter at the measurement.
   Without a cut-off the measurement is used as it is.
2. sgn(d_v) by the rule of :mod:`balbot_cli.controller.switching` (at the first step
   sgn(d_v) with sgn(0) = +1, then with the hysteresis);
3. the outer law (eqs. 22-25, :func:`~balbot_cli.controller.outer.outer_core`) on the
   measured pose and the filtered velocities;
4. the inner law (eqs. 26-32 with the corrected 2r/b,
   :func:`~balbot_cli.controller.inner.inner_core`) and the saturation at ``tau_max``.

The controller's state is the tuple ``(sgn, v_f, theta_dot_f)`` with ``sgn = 0`` before
the first step (``balbot_init`` of the C export). :func:`sampled_step` is a pure function
of state, measurement and reference; the C export computes the same operations in the
same order (a test compares the two on random inputs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from .gains import ControlLaw
from .inner import InnerConstants, inner_constants, inner_core
from .outer import outer_core
from .switching import initial_sign, switch_sign

__all__ = [
    "MEASUREMENT_FIELDS",
    "NO_FILTER",
    "SampledConstants",
    "SampledController",
    "SampledOutput",
    "filter_coefficient",
    "sampled_core",
    "sampled_step",
]

MEASUREMENT_FIELDS: tuple[str, ...] = ("x", "y", "theta", "alpha", "alpha_dot", "v", "theta_dot")
"""Order of a measurement (m, m, rad, rad, rad/s, m/s, rad/s), as ``balbot_measurement`` in C."""

SampledState = tuple[float, float, float]
"""``(sgn, v_f, theta_dot_f)``: sgn(d_v) (0 before the first step), filtered v (m/s) and theta' (rad/s)."""


class SampledOutput(NamedTuple):
    """One step's torques, as ``balbot_output`` of the C export."""

    tau1: float
    """Right-wheel torque after saturation, N m."""
    tau2: float
    """Left-wheel torque after saturation, N m."""
    tau1_requested: float
    """Right-wheel torque the law asked for (before saturation), N m."""
    tau2_requested: float
    """Left-wheel torque the law asked for, N m."""
    saturated: bool
    """Whether a torque was clipped at ``tau_max``."""


class SampledConstants(NamedTuple):
    """Constants of :func:`sampled_step`."""

    a1: float
    a2: float
    a3: float
    d0: float
    a0: float
    """Along-track gain of the outer law, 1/s (0: the paper's eq. 25)."""
    inner: InnerConstants
    beta: float | None
    """Velocity-filter coefficient ``1 - exp(-2 pi f_c Ts)``; ``None``: no filter."""


def filter_coefficient(sample_time: float, cutoff_hz: float | None) -> float | None:
    """``beta = 1 - exp(-2 pi f_c Ts)`` of the first-order velocity filter (``None``: no filter).

    Parameters
    ----------
    sample_time : float
        Ts, s.
    cutoff_hz : float or None
        Cut-off frequency f_c, Hz.
    """
    if cutoff_hz is None:
        return None
    return -math.expm1(-2.0 * math.pi * cutoff_hz * sample_time)


def sampled_step(
    state: SampledState, meas: Sequence[float], ref_raw: Sequence[float], c: SampledConstants
) -> tuple[SampledState, SampledOutput]:
    """One controller step (see the module notes); returns ``(new state, output)``."""
    x, y, theta, alpha, alpha_dot, v, theta_dot = meas
    sgn, v_f, thd_f, tau1, tau2, raw1, raw2, sat = sampled_core(
        state[0], state[1], state[2], x, y, theta, alpha, alpha_dot, v, theta_dot, ref_raw, c.a1, c.a2, c.a3, c.d0,
        c.a0, c.inner, NO_FILTER if c.beta is None else c.beta,
    )  # fmt: skip
    return (sgn, v_f, thd_f), SampledOutput(tau1, tau2, raw1, raw2, sat)


NO_FILTER = -1.0
"""The ``beta`` of :func:`sampled_core` for a controller without velocity filter."""


def sampled_core(
    sgn: float,
    v_f: float,
    thd_f: float,
    x: float,
    y: float,
    theta: float,
    alpha: float,
    alpha_dot: float,
    v: float,
    theta_dot: float,
    ref_raw: Sequence[float],
    a1: float,
    a2: float,
    a3: float,
    d0: float,
    a0: float,
    ci: InnerConstants,
    beta: float,
) -> tuple[float, float, float, float, float, float, float, bool]:
    """:func:`sampled_step` on plain floats (the compiled firmware batch runs this very function).

    ``beta`` is the filter coefficient, or :data:`NO_FILTER` (negative) for none. Returns
    ``(sgn, v_f, theta_dot_f, tau1, tau2, tau1_requested, tau2_requested, saturated)``.
    """
    if sgn == 0.0 or beta < 0.0:
        v_f, thd_f = v, theta_dot
    else:
        v_f = v_f + beta * (v - v_f)
        thd_f = thd_f + beta * (theta_dot - thd_f)
    d_v = (ref_raw[0] - x) * math.cos(theta) + (ref_raw[1] - y) * math.sin(theta)
    sgn = initial_sign(d_v) if sgn == 0.0 else switch_sign(sgn, d_v)
    out = outer_core(x, y, theta, v_f, thd_f, ref_raw, a1, a2, a3, d0, a0, sgn)
    tau1, tau2, raw1, raw2, _, _, _, sat = inner_core(alpha, alpha_dot, v_f, thd_f, out[6], out[7], out[8], ci, ref_raw)
    return sgn, v_f, thd_f, tau1, tau2, raw1, raw2, sat


class SampledController:
    """The Python sampled controller: :func:`sampled_step` with a law's constants.

    Parameters
    ----------
    law : ControlLaw
        Gains and robot (its ``tau_max`` saturates the torques).
    sample_time : float
        Ts, s.
    velocity_cutoff_hz : float or None
        Cut-off of the velocity filter, Hz (``None``: no filter).

    The object holds only constants; the run threads the state through :meth:`step`.
    """

    name = "python"

    def __init__(self, law: ControlLaw, sample_time: float, velocity_cutoff_hz: float | None = None) -> None:
        o = law.outer
        self.constants = SampledConstants(
            o.a1, o.a2, o.a3, o.d0, o.a0, inner_constants(law), filter_coefficient(sample_time, velocity_cutoff_hz)
        )

    def initial(self) -> SampledState:
        """The state before the first step (``balbot_init``)."""
        return (0.0, 0.0, 0.0)

    def step(
        self, state: SampledState, meas: Sequence[float], ref_raw: Sequence[float]
    ) -> tuple[SampledState, SampledOutput]:
        """One step (``balbot_step``)."""
        return sampled_step(state, meas, ref_raw, self.constants)
