"""The sampled controller the firmware runs: one step per sample, from measurements only.

At each sample the firmware has a measurement ``(x, y, theta, alpha, alpha_dot, v,
theta_dot)`` (odometry, encoder differences, IMU; the order of ``balbot_measurement`` in
the C export) and the reference of :meth:`balbot_cli.reference.Reference.raw`. One step:

0. the fault policy on the measurement (below);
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

The fault policy (the same in the C export, documented in its header): a measurement
field that is not finite (NaN, +-Inf) never enters the controller's state. The field's
last finite value is used instead, for up to ``max_hold`` consecutive samples; a field
without a finite value for longer (or without one since the start) makes the step
command zero torque and restart the controller (as after ``balbot_init``: the filter
starts again at the next measurement). A torque the law computes that is not finite (a
non-finite reference, an overflow) is replaced by zero torque, with the same restart.
So the applied torque is always finite and within ``tau_max``, and one bad sample cannot
latch a fault: the step after the fields are finite again controls again. ``fault`` of
:class:`SampledOutput` says why, as a bit mask (:data:`FAULT_BITS`).

Optional (``[firmware.excitation]``, for identifying the robot): a pseudo-random binary
torque of amplitude A added to the tilt law's u2 and the yaw law's u1 (each wheel then
gets -A, 0 or +A more), switching every ``period`` samples from sample ``start`` until
``stop``. Its bits come from one 32-bit Galois LFSR (:data:`PRBS_TAPS`, the maximal
x^32 + x^22 + x^2 + x + 1), two shifts per period (the first bit the tilt sign, the
second the yaw sign), in integer arithmetic: the C export produces the same sequence
bit for bit. It depends on the sample count only (not on faults).

The controller's state is a flat tuple of floats, in the order of :data:`STATE_FIELDS`:
sgn(d_v) (0 before the first step: ``balbot_init``), the filtered v and theta', the
sample counter, each measurement field's last finite value, the number of samples since
it was last finite, and the excitation's LFSR and current signs. :func:`sampled_step` is a
pure function of state, measurement and reference; the C export computes the same
operations in the same order (a test compares the two on random inputs, faults included).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

from .gains import ControlLaw
from .inner import InnerConstants, inner_constants, inner_core
from .outer import outer_core
from .switching import initial_sign, switch_sign

__all__ = [
    "DEFAULT_MAX_HOLD",
    "FAULT_BITS",
    "FAULT_NONFINITE",
    "FAULT_STALE",
    "MAX_COUNT",
    "MEASUREMENT_FIELDS",
    "NO_EXCITATION",
    "NO_FILTER",
    "PRBS_TAPS",
    "STATE_FIELDS",
    "Excitation",
    "SampledConstants",
    "SampledController",
    "SampledOutput",
    "filter_coefficient",
    "initial_state",
    "lfsr_shift",
    "sampled_core",
    "sampled_law",
    "sampled_step",
]

MEASUREMENT_FIELDS: tuple[str, ...] = ("x", "y", "theta", "alpha", "alpha_dot", "v", "theta_dot")
"""Order of a measurement (m, m, rad, rad, rad/s, m/s, rad/s), as ``balbot_measurement`` in C."""

STATE_FIELDS: tuple[str, ...] = (
    "sgn",
    "v_f",
    "theta_dot_f",
    "k",
    *(f"{name}_held" for name in MEASUREMENT_FIELDS),
    *(f"{name}_age" for name in MEASUREMENT_FIELDS),
    "lfsr",
    "prbs",
)
"""Order of the controller's state: sgn(d_v) (0: restart), filtered v (m/s) and theta' (rad/s),
the number of steps taken (saturating at :data:`MAX_COUNT`), each measurement field's last
finite value, the samples since each was last finite (``max_hold + 1``: none usable), the
excitation's LFSR state and its two current sign bits (bit 0 tilt, bit 1 yaw)."""

SampledState = tuple[float, ...]
"""A state in the order of :data:`STATE_FIELDS` (every entry a float; the counts are whole)."""

DEFAULT_MAX_HOLD = 3
"""Samples a non-finite measurement field may be bridged by its last finite value (``[firmware] max_hold``)."""

MAX_COUNT = 4294967295.0
"""The step counter saturates here (``uint32_t`` in the C export)."""

FAULT_STALE = 1 << len(MEASUREMENT_FIELDS)
"""Fault bit: a field has had no finite value for more than ``max_hold`` samples: zero torque, restart."""

FAULT_NONFINITE = FAULT_STALE << 1
"""Fault bit: the law's torque (or its filter state) was not finite: zero torque, restart."""

FAULT_BITS: tuple[tuple[str, int, str], ...] = (
    *(
        (f"BALBOT_FAULT_{name.upper()}", 1 << i, f"measurement {name} not finite: its last finite value was used")
        for i, name in enumerate(MEASUREMENT_FIELDS)
    ),
    ("BALBOT_FAULT_STALE", FAULT_STALE, "a field not finite for more than BALBOT_MAX_HOLD samples: zero torque"),
    ("BALBOT_FAULT_NONFINITE", FAULT_NONFINITE, "the law's torque was not finite: zero torque"),
)
"""The bits of ``fault`` (C name, value, meaning); bit i < 7 is measurement field i."""


PRBS_TAPS = 0x80200003
"""The 32-bit Galois LFSR's feedback mask (taps 32, 22, 2, 1: a maximal-length sequence)."""


class Excitation(NamedTuple):
    """``[firmware.excitation]``: the PRBS torque for an identification run (in samples).

    Attributes
    ----------
    amplitude : float
        A, N m, added with a pseudo-random sign to u2 and to u1.
    period : int
        Samples between sign changes (>= 1).
    start : int
        First sample with the excitation.
    stop : int
        First sample without it again (-1: never).
    lfsr0 : int
        The LFSR's state at ``balbot_init`` (non-zero, < 2^32): :meth:`seed_state`.
    """

    amplitude: float
    period: int
    start: int = 0
    stop: int = -1
    lfsr0: int = 1

    @staticmethod
    def seed_state(seed: int) -> int:
        """The LFSR's initial state for a seed: ``seed XOR 0x9E3779B9`` (never 0)."""
        s = (int(seed) ^ 0x9E3779B9) & 0xFFFFFFFF
        return s if s != 0 else 0x9E3779B9

    def constants(self) -> tuple[float, float, float, float, float]:
        """The plain floats :func:`sampled_core` takes."""
        return (float(self.amplitude), float(self.period), float(self.start), float(self.stop), float(self.lfsr0))


NO_EXCITATION = (0.0, 1.0, 0.0, -1.0, 0.0)
"""The excitation constants of :func:`sampled_core` for a controller without excitation."""


def lfsr_shift(s: int) -> tuple[int, int]:
    """One step of the Galois LFSR: ``(new state, the bit shifted out)``."""
    bit = s & 1
    s >>= 1
    if bit:
        s ^= PRBS_TAPS
    return s, bit


class SampledOutput(NamedTuple):
    """One step's torques, as ``balbot_output`` of the C export."""

    tau1: float
    """Right-wheel torque after saturation, N m."""
    tau2: float
    """Left-wheel torque after saturation, N m."""
    tau1_requested: float
    """Right-wheel torque the law asked for (before saturation; 0 under a zero-torque fault), N m."""
    tau2_requested: float
    """Left-wheel torque the law asked for, N m."""
    saturated: bool
    """Whether a torque was clipped at ``tau_max``."""
    fault: int = 0
    """Bit mask of :data:`FAULT_BITS` (0: every field finite, torque as the law asks)."""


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
    max_hold: int = DEFAULT_MAX_HOLD
    """Samples a non-finite measurement field is bridged by its last finite value."""
    excitation: Excitation | None = None
    """The identification PRBS (``None``: none)."""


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


NO_FILTER = -1.0
"""The ``beta`` of :func:`sampled_core` for a controller without velocity filter."""


def initial_state(max_hold: float, lfsr0: float = 0.0) -> SampledState:
    """The state before the first step (``balbot_init``): no sign yet, no finite field yet."""
    none = max_hold + 1.0
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, none, none, none, none, none, none, none,
            lfsr0, 0.0)  # fmt: skip


def sampled_step(
    state: SampledState, meas: Sequence[float], ref_raw: Sequence[float], c: SampledConstants
) -> tuple[SampledState, SampledOutput]:
    """One controller step (see the module notes); returns ``(new state, output)``."""
    m = (float(meas[0]), float(meas[1]), float(meas[2]), float(meas[3]), float(meas[4]), float(meas[5]),
         float(meas[6]))  # fmt: skip
    s = tuple(float(v) for v in state)
    exc = NO_EXCITATION if c.excitation is None else c.excitation.constants()
    new, tau1, tau2, raw1, raw2, sat, fault = sampled_core(
        s, m, ref_raw, c.a1, c.a2, c.a3, c.d0, c.a0, c.inner, NO_FILTER if c.beta is None else c.beta,
        float(c.max_hold), exc,
    )  # fmt: skip
    return new, SampledOutput(tau1, tau2, raw1, raw2, sat, fault)


def _hold(value: float, held: float, age: float, none: float) -> tuple[float, float, int]:
    """One field under the fault policy: ``(value to use, its age, fault bit 0/1)``.

    A finite value is used and has age 0; otherwise the last finite one, one sample older
    (at most ``none = max_hold + 1``, which means no usable value).
    """
    if math.isfinite(value):
        return value, 0.0, 0
    return held, min(age + 1.0, none), 1


def sampled_core(
    state: SampledState,
    meas: tuple[float, float, float, float, float, float, float],
    ref_raw: Sequence[float],
    a1: float,
    a2: float,
    a3: float,
    d0: float,
    a0: float,
    ci: InnerConstants,
    beta: float,
    max_hold: float,
    exc: tuple[float, float, float, float, float],
) -> tuple[SampledState, float, float, float, float, bool, int]:
    """:func:`sampled_step` on plain floats (the compiled firmware batch runs this very function).

    ``beta`` is the filter coefficient, or :data:`NO_FILTER` (negative) for none; ``exc``
    :meth:`Excitation.constants` or :data:`NO_EXCITATION`. Returns ``(new state, tau1, tau2,
    tau1_requested, tau2_requested, saturated, fault)``.
    """
    none = max_hold + 1.0
    x, ax, fx = _hold(meas[0], state[4], state[11], none)
    y, ay, fy = _hold(meas[1], state[5], state[12], none)
    th, ath, fth = _hold(meas[2], state[6], state[13], none)
    al, aal, fal = _hold(meas[3], state[7], state[14], none)
    ald, aald, fald = _hold(meas[4], state[8], state[15], none)
    v, av, fv = _hold(meas[5], state[9], state[16], none)
    thd, athd, fthd = _hold(meas[6], state[10], state[17], none)
    fault = fx | fy << 1 | fth << 2 | fal << 3 | fald << 4 | fv << 5 | fthd << 6
    amp, period, start, stop, _ = exc
    lfsr, prbs, e_tilt, e_yaw = state[18], state[19], 0.0, 0.0
    kk = state[3]  # this sample's index
    if amp != 0.0 and kk >= start and (stop < 0.0 or kk < stop):
        if (kk - start) % period == 0.0:  # a new period: two bits of the LFSR
            lf, b0 = lfsr_shift(int(lfsr))
            lf, b1 = lfsr_shift(lf)
            lfsr, prbs = float(lf), float(b0 | b1 << 1)
        bits = int(prbs)
        e_tilt = amp if bits & 1 else -amp
        e_yaw = amp if bits & 2 else -amp
    k = min(state[3] + 1.0, MAX_COUNT)
    sgn, v_f, thd_f = state[0], state[1], state[2]
    tau1, tau2, raw1, raw2, sat = 0.0, 0.0, 0.0, 0.0, False
    if max(ax, ay, ath, aal, aald, av, athd) > max_hold:
        fault |= FAULT_STALE
        sgn = 0.0
    else:
        sgn, v_f, thd_f, t1, t2, r1, r2, sat = sampled_law(
            sgn, v_f, thd_f, x, y, th, al, ald, v, thd, ref_raw, a1, a2, a3, d0, a0, ci, beta, e_tilt, e_yaw
        )
        if math.isfinite(r1) and math.isfinite(r2) and math.isfinite(v_f) and math.isfinite(thd_f):
            tau1, tau2, raw1, raw2 = t1, t2, r1, r2
        else:
            fault |= FAULT_NONFINITE
            sgn, v_f, thd_f, sat = 0.0, 0.0, 0.0, False
    new = (sgn, v_f, thd_f, k, x, y, th, al, ald, v, thd, ax, ay, ath, aal, aald, av, athd, lfsr, prbs)
    return new, tau1, tau2, raw1, raw2, sat, fault


_LIM = InnerConstants._fields.index("lim")


def sampled_law(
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
    e_tilt: float = 0.0,
    e_yaw: float = 0.0,
) -> tuple[float, float, float, float, float, float, float, bool]:
    """Steps 1-4 of the module notes on finite measurements (plain floats), with the
    excitation ``e_tilt`` added to u2 and ``e_yaw`` to u1 (N m) before the saturation.

    Angles beyond +-pi (an odometry heading after many turns) are wrapped to [-pi, pi)
    first, so the trigonometry's cost and accuracy are those of a small angle (the law
    depends on theta only through sin, cos and the wrapped heading error; a tilt beyond
    +-pi is the same physical angle). Returns ``(sgn, v_f, theta_dot_f, tau1, tau2,
    tau1_requested, tau2_requested, saturated)``.
    """
    if theta > math.pi or theta < -math.pi:
        theta = (theta + math.pi) % (2.0 * math.pi) - math.pi
    if alpha > math.pi or alpha < -math.pi:
        alpha = (alpha + math.pi) % (2.0 * math.pi) - math.pi
    if sgn == 0.0 or beta < 0.0:
        v_f, thd_f = v, theta_dot
    else:
        v_f = v_f + beta * (v - v_f)
        thd_f = thd_f + beta * (theta_dot - thd_f)
    d_v = (ref_raw[0] - x) * math.cos(theta) + (ref_raw[1] - y) * math.sin(theta)
    sgn = initial_sign(d_v) if sgn == 0.0 else switch_sign(sgn, d_v)
    out = outer_core(x, y, theta, v_f, thd_f, ref_raw, a1, a2, a3, d0, a0, sgn)
    tau1, tau2, raw1, raw2, u1, u2, _, sat = inner_core(
        alpha, alpha_dot, v_f, thd_f, out[6], out[7], out[8], ci, ref_raw
    )
    if e_tilt != 0.0 or e_yaw != 0.0:  # the identification PRBS, then the saturation again
        u1 += e_yaw
        u2 += e_tilt
        raw1 = 0.5 * (u2 + u1)
        raw2 = 0.5 * (u2 - u1)
        lim = ci[_LIM]  # by position: the compiled kernel passes a plain tuple
        if lim is not None and (abs(raw1) > lim or abs(raw2) > lim):
            tau1, tau2, sat = min(max(raw1, -lim), lim), min(max(raw2, -lim), lim), True
        else:
            tau1, tau2, sat = raw1, raw2, False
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
    max_hold : int
        Samples a non-finite measurement field is bridged by its last finite value
        (``[firmware] max_hold``).
    excitation : Excitation or None
        The identification PRBS (``[firmware.excitation]``).

    The object holds only constants; the run threads the state through :meth:`step`.
    """

    name = "python"

    def __init__(
        self,
        law: ControlLaw,
        sample_time: float,
        velocity_cutoff_hz: float | None = None,
        max_hold: int = DEFAULT_MAX_HOLD,
        excitation: Excitation | None = None,
    ) -> None:
        o = law.outer
        ci = inner_constants(law)
        # plain Python floats throughout: a non-finite reference then gives NaN, not numpy's warnings
        plain: dict[str, Any] = {n: float(v) for n, v in ci._asdict().items() if not isinstance(v, (bool, type(None)))}
        ci = ci._replace(**plain)
        self.constants = SampledConstants(
            float(o.a1),
            float(o.a2),
            float(o.a3),
            float(o.d0),
            float(o.a0),
            ci,
            filter_coefficient(sample_time, velocity_cutoff_hz),
            max_hold,
            excitation,
        )

    def initial(self) -> SampledState:
        """The state before the first step (``balbot_init``)."""
        exc = self.constants.excitation
        return initial_state(float(self.constants.max_hold), 0.0 if exc is None else float(exc.lfsr0))

    def step(
        self, state: SampledState, meas: Sequence[float], ref_raw: Sequence[float]
    ) -> tuple[SampledState, SampledOutput]:
        """One step (``balbot_step``)."""
        return sampled_step(state, meas, ref_raw, self.constants)
