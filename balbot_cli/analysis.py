"""Linear loop analysis of the cascade controller: margins, root loci, sampled loops.

A pure core: frozen dataclasses holding read-only numpy arrays; no printing, no files,
no matplotlib. ``balbot analyze`` (``balbot_cli/commands/analyze.py``) and
``balbot_cli/plots_analysis.py`` turn the results into text, JSON and figures.

Loops
-----
Every single-input loop is stored as a :class:`Loop`: a state-space triple
``(A, B, C)`` whose loop transfer function ``L = C (sI - A)^-1 B`` is closed by
*negative* unity feedback, ``u = -L u``, i.e. the closed loop is ``A - B C``. Scaling
the loop gain by kappa gives the closed loop ``A - kappa B C``, whose characteristic
polynomial is exactly ``den + kappa num`` (``den = det(sI - A)``, ``num`` the numerator
of L), so root locus, Nyquist curve and gain margins all describe one object.

* Tilt/velocity loop (:func:`tilt_loop`): the plant of eq. (31), states
  ``[alpha, alpha', v]``, input ``u2 = tau1 + tau2``, closed by the law of eq. (32),
  ``u2 = -k11 alpha' - k10 alpha + k20 (v_d - v)``. Broken at the plant input u2,
  ``L(s) = [k10, k11, k20] (sI - A)^-1 B``. Eq. (31) does not depend on the speed: the
  Taylor expansion of eq. (12) about alpha = alpha' = theta' = 0 is the same at every
  constant v, so the config's ``v0`` is only the operating point that is reported.
* Yaw loop (:func:`yaw_loop`): after the input-output linearisation of eq. (27) (with
  the corrected factor 2r/b) ``theta'' = w`` exactly; eq. (29) is ``w = -k theta'``
  plus reference terms. Broken at u1, the linearisation cancels ``b / (2 r J5)``, so the
  loop is ``L(s) = k / s`` (plant 1/s from w to theta', controller k).

Margins (:func:`margins`) are computed here, not by ``control.stability_margins``
(SISO only, no closed-loop stability check, no encirclement count, may return the lower
gain margin where the upper one is expected, no delay margin). L, S and T are always
evaluated from the state space, by solving ``(pI - A) x = B`` at each frequency (p = s,
or the delta operator ``p = (z - 1) / Ts`` of a sampled loop, see below), never from
characteristic polynomials: those of a sampled loop have all their roots near z = 1 at
a short sample time, and their coefficients do not determine the roots (nor L) to any
useful precision.

* gain margins from the exact stability boundaries in kappa: the frequencies where the
  Nyquist curve crosses the real axis (``Im L = 0``) are found by sign changes of
  ``Im L / |L|`` on a dense grid, merged with the real roots of the polynomial condition
  ``Im(num(jw) conj(den(jw)))`` (sampled loops: the same in the bilinear variable
  ``q = j tan(w Ts / 2)``, from the delta-operator matrices) as candidates only; each is
  refined by ``brentq`` on the state-space value and kept only where ``|Im L| < 1e-6
  |L|``. Each gives ``kappa = -1 / L``, kept only if the eigenvalues of
  ``A - kappa B C`` put a pole at that point of the boundary. The closed loop is then
  tested by eigenvalues between neighbouring boundaries; the stable kappa interval
  that contains 1 gives the upper (> 1) and lower (< 1) gain margins. A side with no
  boundary (stable up to kappa -> infinity, or down to kappa -> 0) has no gain margin:
  ``None``.
* phase margin at every gain crossover (``|L| = 1``, found the same way from ``ln|L|``
  and kept only where ``| |L| - 1 | < 1e-6`` on the state-space value; crossovers below
  1e-9 x the loop's frequency scale are round-off and dropped):
  ``PM_i = wrap(arg L(j w_i) + 180 deg)`` in (-180, 180]; the reported phase margin is
  the smallest ``|PM_i|`` (an open-loop unstable loop can be destabilised by phase lead
  as well as by lag).
* delay margin: the smallest pure delay ``tau`` with ``L(j w_i) exp(-j w_i tau) = -1``,
  ``tau_i = ((arg L(j w_i) + pi) mod 2 pi) / w_i``, minimised over all crossovers.
* symmetric disk margin (skew 0): ``alpha = 2 / sup |S - T|``; peak ``|S|`` and ``|T|``:
  suprema over a dense fixed frequency grid, refined by a bounded scalar search.
* Nyquist encirclements of -1, counted numerically from the curve along the Nyquist
  contour (indented to the right around imaginary-axis poles, or outside around
  unit-circle poles for sampled loops): for a stable closed loop they equal the number
  of unstable open-loop poles.
* stability: every closed-loop decay rate (``-Re s``, or ``(1 - |z|) / Ts``) must exceed
  1e-9 x the loop's frequency scale (geometric mean of its pole magnitudes), so that a
  loop as slow as ``L = 1e-9 / s`` is judged on its own scale.

Sampled loops (:func:`sampled_loop`): zero-order hold on the plant and the static gains
applied at the sample instants. A plant-input delay ``delay = n Ts + f`` (0 <= f < Ts)
is modelled exactly, without a Pade approximation: ``n`` (or, for ``f > 0``, ``n + 1``)
extra discrete states hold the past controller outputs (``z^-n``), and a fractional part
splits the hold interval (the modified z-transform):
``x[k+1] = Phi x[k] + Gamma0 u[k-n] + Gamma1 u[k-n-1]`` with
``Gamma0 = Gamma(Ts - f)``, ``Gamma1 = Phi(Ts - f) Gamma(f)``. The ZOH is computed as
``Phi - I = A Ts phi1(A Ts)``, ``Gamma = Ts phi1(A Ts) B`` (``phi1(X) = (e^X - I) / X``,
by ``expm`` of an augmented matrix), and the loop is analysed in the delta operator
``p = (z - 1) / Ts`` with ``(Ad - I) / Ts`` and ``Bd / Ts``: these keep full relative
precision however short Ts is, and tend to the continuous loop as Ts -> 0 (a sample
time of 1e-9 s gives the continuous margins to ~9 digits). A sample time over which an
unstable plant grows by more than 1e8 is refused (ConfigError), as is one below 1e-12 x
the loop's fastest time constant or a delay of more than 200 samples. For a sampled
loop the delay margin is the extra continuous delay tau for which
``L(e^{j w Ts}) e^{-j w tau}`` reaches -1; it is exact when tau is a whole number of
samples.

Cascade (:func:`cascade_analysis`): the whole nonlinear closed loop (outer law of eqs.
23-25, inner laws 27-29 and 32, model of eq. 12) linearised numerically by central
differences about steady tracking of a straight line at the reference speed, in error
coordinates ``(along-track error, cross-track error, heading error, alpha, alpha',
v - v_r, theta')``. The along-track error gets no linear feedback (``e1 = w1(d)
sgn(d_v) d`` is quadratic in d near d = 0), so one eigenvalue is zero to first order:
that mode is marginal in the linearisation and is reported as such.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .design import InnerGains
from .errors import ConfigError
from .model import RobotParams, linearize

__all__ = [
    "Analysis",
    "Boundary",
    "CascadeAnalysis",
    "Loop",
    "LoopAnalysis",
    "Margins",
    "NyquistCurve",
    "RootLocus",
    "analyze",
    "analyze_loop",
    "as_dict",
    "cascade_analysis",
    "closed_loop_poles",
    "frequency_grid",
    "frequency_response",
    "margins",
    "nyquist_curve",
    "root_locus",
    "sampled_loop",
    "stability_boundaries",
    "tilt_gain_loop",
    "tilt_loop",
    "yaw_loop",
]

_ROOT_TOL = 1e-7  # relative tolerance for a polynomial root to count as real / on the circle
_STAB_TOL = 1e-9  # stable: every decay rate > tol x the loop's frequency scale (_char_scale)
_GAIN_TOL = 1e-6  # a gain crossover is kept only where | |L| - 1 | < tol (L from the state space)
_PHASE_TOL = 1e-6  # a phase crossover is kept only where |Im L| < tol |L| (L from the state space)
_LOW_FREQ = 1e-9  # crossovers below this x the frequency scale are round-off, dropped
_MAX_DELAY_STATES = 200  # one discrete state per sample of delay; more is refused
_MAX_GROWTH = 1e8  # refuse a ZOH growing beyond ~1/sqrt(eps) over one sample (eigenvalues lose half their digits)
_MIN_TS_RATIO = 1e-12  # refuse Ts below this x the fastest time constant (sampled == continuous)


def _ro(a: Any, dtype: Any = None) -> np.ndarray:
    """A read-only copy of ``a`` as a numpy array."""
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


# --------------------------------------------------------------------------- loops


@dataclass(frozen=True, kw_only=True)
class Loop:
    """A single-input loop broken at a plant input: ``L = C (sI - A)^-1 B``, closed ``A - B C``.

    Attributes
    ----------
    name : str
        Short name (``tilt``, ``yaw``, ``k10``, ...).
    description : str
        Where the loop is broken, in words.
    A : numpy.ndarray, shape (n, n)
        Open-loop system matrix (plant; for a sampled loop the discrete one, with the
        delay states).
    B : numpy.ndarray, shape (n, 1)
        Input matrix of the broken input (N m for u1, u2; rad/s^2 for the yaw input w).
    C : numpy.ndarray, shape (1, n)
        Controller row: the feedback is ``u = -C x``.
    dt : float or None
        Sample time in s for a sampled loop, ``None`` for a continuous one.
    delay : float
        Plant-input delay built into ``A``, s (sampled loops only).
    """

    name: str
    description: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float | None = None
    delay: float = 0.0
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        B = np.asarray(self.B, dtype=float).reshape(-1, 1)
        C = np.asarray(self.C, dtype=float).reshape(1, -1)
        n = A.shape[0]
        if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
            raise ValueError(f"inconsistent loop shapes A {A.shape}, B {B.shape}, C {C.shape}")
        object.__setattr__(self, "A", _ro(A))
        object.__setattr__(self, "B", _ro(B))
        object.__setattr__(self, "C", _ro(C))

    @property
    def discrete(self) -> bool:
        """True for a sampled loop."""
        return self.dt is not None

    @property
    def order(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    def closed(self, kappa: float = 1.0) -> np.ndarray:
        """Closed-loop matrix ``A - kappa B C``."""
        return self.A - kappa * (self.B @ self.C)

    def polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of L, highest power first, both of length n + 1.

        ``den = det(sI - A)`` and ``num = det(sI - A + B C) - den``, so that
        ``den + kappa num = det(sI - A + kappa B C)`` exactly.

        For reference only: the margins never evaluate L from these. For a sampled loop
        at a short sample time all roots sit near z = 1 and these coefficients lose the
        information (the analysis works in the delta operator instead); for a continuous
        loop their axis roots serve only as candidate crossovers, checked on the state
        space.
        """
        den = np.real(np.poly(self.A)) if self.order else np.array([1.0])
        num = np.real(np.poly(self.closed(1.0))) - den
        num[0] = 0.0
        # drop round-off in the leading coefficients (relative to the loop's frequency scale)
        w0 = _char_scale(self)
        n = num.size - 1
        weight = np.abs(num) * w0 ** (n - np.arange(n + 1, dtype=float))
        if weight.max() > 0:
            num[weight < 1e-11 * weight.max()] = 0.0
        return num, den

    def zeros(self) -> np.ndarray:
        """Finite (invariant) zeros of L, from the Rosenbrock matrix ``[[A, B], [C, 0]]``."""
        from scipy.linalg import eigvals

        n = self.order
        M = np.block([[self.A, self.B], [self.C, np.zeros((1, 1))]])
        E = np.zeros((n + 1, n + 1))
        E[:n, :n] = np.eye(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = eigvals(M, E)
        z = z[np.isfinite(z)]
        return z[np.abs(z) < 1e12]

    def to_control(self) -> Any:
        """The loop as a ``control.StateSpace`` (imports python-control)."""
        import control

        if self.dt is None:
            return control.ss(self.A, self.B, self.C, 0.0)
        return control.ss(self.A, self.B, self.C, 0.0, self.dt)


def tilt_loop(params: RobotParams, gains: InnerGains) -> Loop:
    """The tilt/velocity loop of eqs. (31)-(32) broken at the plant input u2.

    Parameters
    ----------
    params : RobotParams
        Robot.
    gains : InnerGains
        k10 (N m/rad), k11 (N m s/rad), k20 (N m s/m) of eq. (32).

    Returns
    -------
    Loop
        ``L(s) = [k10, k11, k20] (sI - A)^-1 B`` with (A, B) of eq. (31); states
        ``[alpha, alpha', v]`` (rad, rad/s, m/s), input u2 in N m.
    """
    A, B = linearize(params)
    return Loop(
        name="tilt",
        description="tilt/velocity loop, eqs. (31)-(32), broken at the plant input u2 = tau1 + tau2",
        A=A,
        B=B,
        C=gains.as_array()[None, :],
    )


def tilt_gain_loop(params: RobotParams, gains: InnerGains, which: str) -> Loop:
    """The tilt loop seen by one gain alone, the other two closed.

    Scaling this loop by kappa scales only ``which`` (one of ``k10``, ``k11``,
    ``k20``): ``L_i = k_i e_i^T (sI - A + B K_others)^-1 B``.
    """
    names = ("k10", "k11", "k20")
    if which not in names:
        raise ValueError(f"which must be one of {names}, got {which!r}")
    A, B = linearize(params)
    K = gains.as_array()
    i = names.index(which)
    mask = np.zeros(3)
    mask[i] = 1.0
    return Loop(
        name=which,
        description=f"tilt loop with only {which} scaled (the other gains closed)",
        A=A - B @ (K * (1.0 - mask))[None, :],
        B=B,
        C=(K * mask)[None, :],
    )


def yaw_loop(k: float) -> Loop:
    """The yaw loop of eqs. (27)-(29) broken at u1: ``L(s) = k / s``.

    Parameters
    ----------
    k : float
        Yaw-rate gain of eq. (29), 1/s.

    Notes
    -----
    With the linearising law of eq. (27) (factor 2r/b) ``theta'' = w`` exactly, and
    eq. (29) feeds back ``w = -k theta'`` (plus reference terms, which do not enter the
    loop). The state is theta' (rad/s); u1 and w differ by the factor
    ``(2 r / b) J5`` that the plant's ``b / (2 r J5)`` cancels, so breaking at u1 or
    at w gives the same L.
    """
    return Loop(
        name="yaw",
        description="yaw-rate loop theta'' = w, eq. (29), broken at u1",
        A=np.zeros((1, 1)),
        B=np.ones((1, 1)),
        C=np.array([[float(k)]]),
    )


def _zoh_delta(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold over an interval t: ``(Phi - I, Gamma)``, ``Phi = exp(A t)``.

    Both come from ``phi1(A t) = sum_k (A t)^k / (k + 1)!`` (the top-right block of
    ``expm([[A t, I], [0, 0]])``): ``Phi - I = A t phi1(A t)`` and ``Gamma = t phi1(A t) B``.
    Unlike ``Phi - I`` formed from Phi, they keep their full relative precision for a short
    t, where Phi is the identity to many digits.
    """
    from scipy.linalg import expm

    n = A.shape[0]
    if t <= 0.0:
        return np.zeros((n, n)), np.zeros_like(B)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = A * t
    M[:n, n:] = np.eye(n)
    with np.errstate(over="ignore", invalid="ignore"):
        F = expm(M)[:n, n:]
        return (A * t) @ F, t * (F @ B)


def _check_sample_time(loop: Loop, Ts: float) -> None:
    """Refuse a sample time that is absurdly short for the loop (ConfigError)."""
    ev = np.concatenate([np.linalg.eigvals(loop.A), np.linalg.eigvals(loop.closed(1.0))]) if loop.order else []
    mags = np.abs(np.asarray(ev))
    fastest = float(np.max(mags)) if len(mags) else 0.0
    if fastest > 0.0 and Ts * fastest < _MIN_TS_RATIO:
        raise ConfigError(
            f"sample time {Ts:g} s is below {_MIN_TS_RATIO:g} x the fastest time constant of the {loop.name} loop "
            f"({1.0 / fastest:.3g} s): sampled that fast the loop is the continuous one to within round-off and "
            "its sampled analysis cannot add anything; analyse it without a sample time"
        )


def _check_growth(loop: Loop, Ts: float, transition: np.ndarray, mats: Sequence[np.ndarray]) -> None:
    """Refuse a ZOH that overflows, or whose ``Phi - I`` exceeds ``_MAX_GROWTH`` (ConfigError).

    Beyond ~1/sqrt(eps) of growth within one sample the eigenvalues of the sampled loop
    near the unit circle keep only half of their digits, so neither its stability nor
    its margins can be trusted.
    """
    finite = all(bool(np.all(np.isfinite(m))) for m in (transition, *mats))
    if finite and (not transition.size or float(np.max(np.abs(transition))) <= _MAX_GROWTH):
        return
    rate = float(np.max(np.linalg.eigvals(loop.A).real)) if loop.order else 0.0
    why = f"its open-loop plant grows by more than {_MAX_GROWTH:.0e} over one sample"
    hint = ""
    if rate > 0.0:
        why = (
            f"its unstable open-loop pole ({rate:.4g} 1/s) grows by exp({rate * Ts:.4g}) = "
            f"1e{rate * Ts / math.log(10):.0f} over one sample"
        )
        hint = f"; use a sample time below about {math.log(_MAX_GROWTH) / rate:.2g} s"
    raise ConfigError(
        f"sample time {Ts:g} s is too long for the {loop.name} loop: {why}, "
        + ("which overflows the zero-order-hold matrices" if not finite else f"more than {_MAX_GROWTH:.0e}")
        + f" (the sampled loop cannot be analysed reliably in double precision){hint}"
    )


def sampled_loop(loop: Loop, sample_time: float, delay: float = 0.0) -> Loop:
    """The loop run by a sampled controller: ZOH plant, static gain, plant-input delay.

    Parameters
    ----------
    loop : Loop
        A continuous loop (plant ``(A, B)``, controller row ``C``).
    sample_time : float
        Controller sample time Ts, s (> 0).
    delay : float, default 0
        Delay from the sampling of the state to the torque reaching the plant, s (>= 0).

    Returns
    -------
    Loop
        Discrete loop ``L(z) = [C, 0] (zI - Ad)^-1 Bd``. Its state is ``[x, u[k-1], ...,
        u[k-m]]`` with ``m = n`` for ``delay = n Ts`` and ``m = n + 1`` for a fractional
        delay ``n Ts + f``, handled exactly by splitting the hold interval (see the
        module notes); no Pade approximation is used. The loop also keeps ``Ad - I``
        and its plant part exactly (delta operator), which every computation of this
        module uses.

    Raises
    ------
    balbot_cli.errors.ConfigError
        For a sample time that is not positive, so long that the ZOH matrices overflow
        (an unstable plant grows by more than 1e8 within one sample), or shorter than
        1e-12 x the loop's fastest time constant; for a negative delay, or one of more
        than 200 samples (one state each).
    """
    if loop.discrete:
        raise ValueError("loop is already sampled")
    if not (sample_time > 0 and math.isfinite(sample_time)):
        raise ConfigError(f"sample time must be positive, got {sample_time}")
    if not (delay >= 0 and math.isfinite(delay)):
        raise ConfigError(f"delay must be >= 0, got {delay}")
    A, B, C = np.asarray(loop.A), np.asarray(loop.B), np.asarray(loop.C)
    n = A.shape[0]
    Ts = float(sample_time)
    _check_sample_time(loop, Ts)
    whole = math.floor(delay / Ts + 1e-9)
    frac = delay - whole * Ts
    if frac < 1e-9 * Ts:
        frac = 0.0
    m = whole + (1 if frac > 0.0 else 0)  # number of past inputs held as states
    if m > _MAX_DELAY_STATES:
        raise ConfigError(
            f"delay {delay:g} s at sample time {Ts:g} s is {m} samples: the exact sampled model needs one "
            f"state per sample and at most {_MAX_DELAY_STATES} are analysed; use a longer sample time"
        )
    Dx, Gam = _zoh_delta(A, B, Ts)  # Phi - I, Gamma
    if frac == 0.0:
        taps = {whole: Gam}  # x[k+1] = Phi x + Gam u[k - whole]
    else:
        Da, Gam_a = _zoh_delta(A, B, Ts - frac)
        _, Gam_f = _zoh_delta(A, B, frac)
        taps = {whole: Gam_a, whole + 1: Gam_f + Da @ Gam_f}  # Phi(Ts - f) Gamma(f)
    _check_growth(loop, Ts, Dx, list(taps.values()))
    N = n + m
    Dm = np.zeros((N, N))  # Ad - I
    Bd = np.zeros((N, 1))
    Dm[:n, :n] = Dx
    for lag, g in taps.items():
        if lag == 0:
            Bd[:n] += g
        else:
            Dm[:n, n + lag - 1 : n + lag] += g
    if m:
        Bd[n, 0] = 1.0  # u[k-1] <- u[k]
        for i in range(m):
            Dm[n + i, n + i] = -1.0
            if i:
                Dm[n + i, n + i - 1] = 1.0  # u[k-i-1] <- u[k-i]
    Cd = np.hstack([C, np.zeros((1, m))])
    what = f"sampled at Ts = {Ts:g} s (ZOH)" + (f", plant-input delay {delay:g} s" if delay else "")
    out = Loop(
        name=loop.name,
        description=f"{loop.description}, {what}",
        A=np.eye(N) + Dm,
        B=Bd,
        C=Cd,
        dt=Ts,
        delay=float(delay),
    )
    plant = (_ro(Dx / Ts), _ro(C), tuple((lag, _ro(g[:, 0] / Ts)) for lag, g in sorted(taps.items())))
    out._cache["pform"] = (_ro(Dm / Ts), _ro(Bd / Ts), out.C, plant)
    return out


# --------------------------------------------------------------------------- helpers
#
# Every computation below works in one frequency variable p: p = s for a continuous
# loop, and the delta operator p = (z - 1) / Ts for a sampled one, with the loop
# ``L = C (p I - Ap)^-1 Bp``, ``Ap = (Ad - I) / Ts``, ``Bp = Bd / Ts``. Near z = 1 (a fast
# sample time) this keeps the digits that z and Ad lose, and as Ts -> 0 it tends to the
# continuous loop. L is evaluated by solving ``(p I - Ap) x = Bp`` (never from
# characteristic polynomials, whose coefficients are ill-conditioned functions of poles
# clustered near z = 1).


def _pform(loop: Loop) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
    """``(Ap, Bp, C, plant)``: the loop in the frequency variable p (see above).

    ``plant`` is ``(Ax, Cx, taps)`` for a loop built by :func:`sampled_loop`: the plant's
    ``(Phi - I) / Ts``, the controller row and the input taps ``(lag, Gamma_lag / Ts)``,
    so that ``L = Cx (p I - Ax)^-1 sum_lag Gamma_lag / Ts z^-lag`` is solved on the plant's
    n states rather than on n + delay states. ``None`` otherwise.
    """
    c = loop._cache
    if "pform" not in c:
        if loop.discrete:
            n = loop.order
            c["pform"] = (_ro((loop.A - np.eye(n)) / loop.dt), _ro(loop.B / loop.dt), loop.C, None)
        else:
            c["pform"] = (loop.A, loop.B, loop.C, None)
    return c["pform"]


def _p_eig(loop: Loop, kappa: float = 1.0) -> np.ndarray:
    """Eigenvalues p of the closed loop ``Ap - kappa Bp C`` (kappa = 0: the open loop)."""
    if not loop.order:
        return np.zeros(0, complex)
    Ap, Bp, C, _ = _pform(loop)
    return np.linalg.eigvals(Ap - kappa * (Bp @ C)).astype(complex)


def _z_of_p(loop: Loop, p: np.ndarray) -> np.ndarray:
    """The point of the z-plane (sampled) or s-plane (continuous) of p."""
    return 1.0 + loop.dt * np.asarray(p) if loop.discrete else np.asarray(p)


def _s_equiv(loop: Loop, p: np.ndarray) -> np.ndarray:
    """``ln(1 + Ts p) / Ts`` (sampled; -inf for z = 0) or p itself (continuous), accurately."""
    p = np.asarray(p, dtype=complex)
    if not loop.discrete:
        return p
    x = loop.dt * p
    out = np.empty(x.shape, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        out.real = 0.5 * np.log1p(2.0 * x.real + np.abs(x) ** 2) / loop.dt  # ln|1 + x| / Ts
    out.imag = np.arctan2(x.imag, 1.0 + x.real) / loop.dt
    return out


def _rate(loop: Loop, p: np.ndarray) -> np.ndarray:
    """Growth rate of a pole p, 1/s: ``Re p`` or ``(|z| - 1) / Ts`` (sampled), accurately."""
    p = np.asarray(p, dtype=complex)
    if not loop.discrete:
        return p.real
    x = loop.dt * p
    return (2.0 * x.real + np.abs(x) ** 2) / (np.abs(1.0 + x) + 1.0) / loop.dt


def _char_scale(loop: Loop) -> float:
    """A frequency scale of the loop (rad/s): geometric mean of its nonzero pole magnitudes.

    Open- and closed-loop poles (s-equivalents for a sampled loop, poles at z = 0
    left out); "nonzero" is relative, above 1e-12 x the largest.
    """
    c = loop._cache
    if "scale" not in c:
        mags = np.abs(_s_equiv(loop, np.concatenate([_p_eig(loop, 0.0), _p_eig(loop, 1.0)])))
        mags = mags[np.isfinite(mags)]
        if mags.size and mags.max() > 0:
            mags = mags[mags > 1e-12 * mags.max()]
        c["scale"] = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    return c["scale"]


def _stab_tol(loop: Loop) -> float:
    """Decay rate (1/s) that separates stable from marginal: relative to the loop's scale."""
    return _STAB_TOL * _char_scale(loop)


def closed_loop_poles(loop: Loop, kappa: float = 1.0) -> np.ndarray:
    """Eigenvalues of ``A - kappa B C`` (1/s, or z for a sampled loop), sorted.

    Sorted by real part (continuous) or by modulus (sampled), then imaginary part.
    """
    return _ro(_sorted_poles(loop, kappa)[0], complex)


def _sorted_poles(loop: Loop, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """(poles in s or z, the same poles in p), sorted as by :func:`closed_loop_poles`."""
    p = _p_eig(loop, kappa)
    z = _z_of_p(loop, p)
    if loop.discrete:
        key = [(-abs(v), v.imag) for v in z]
    else:
        key = [(v.real, v.imag) for v in z]
    order = sorted(range(len(z)), key=lambda i: key[i])
    return np.asarray(z)[order], p[order]


def _stability_measure(loop: Loop, kappa: float) -> float:
    """Largest growth rate of the closed loop at kappa, 1/s (``Re s``; ``(|z| - 1) / Ts``)."""
    p = _p_eig(loop, kappa)
    return float(np.max(_rate(loop, p))) if p.size else -math.inf


def _is_stable(loop: Loop, kappa: float = 1.0) -> bool:
    return _stability_measure(loop, kappa) < -_stab_tol(loop)


def _unstable_open_loop_poles(loop: Loop) -> int:
    return int(np.sum(_rate(loop, _p_eig(loop, 0.0)) > _stab_tol(loop)))


def _point(loop: Loop, w: np.ndarray | float) -> np.ndarray:
    """The complex frequency variable at w rad/s: ``j w`` or ``exp(j w Ts)``."""
    w = np.asarray(w, dtype=float)
    return np.exp(1j * w * loop.dt) if loop.discrete else 1j * w


def _axis_p(loop: Loop, w: np.ndarray | float) -> np.ndarray:
    """p on the stability boundary at w rad/s: ``j w``, or ``(exp(j w Ts) - 1) / Ts`` exactly."""
    w = np.asarray(w, dtype=float)
    if not loop.discrete:
        return 1j * w
    th = w * loop.dt
    return (-2.0 * np.sin(0.5 * th) ** 2 + 1j * np.sin(th)) / loop.dt


def _loop_at(loop: Loop, p: np.ndarray) -> np.ndarray:
    """``L(p) = C (p I - Ap)^-1 Bp`` at complex p, by linear solves (inf at an exact pole)."""
    p = np.asarray(p, dtype=complex)
    shape = p.shape
    p = p.ravel()
    Ap, Bp, C, plant = _pform(loop)
    if plant is not None:
        A, c = plant[0], plant[1].ravel()
        z = 1.0 + loop.dt * p
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            rhs = sum(g[None, :] * z[:, None] ** (-lag) for lag, g in plant[2])
    else:
        A, c = Ap, C.ravel()
        rhs = np.broadcast_to(Bp.ravel().astype(complex), (p.size, A.shape[0]))
    n = A.shape[0]
    out = np.zeros(p.size, dtype=complex)
    if n == 0 or p.size == 0:
        return out.reshape(shape)
    eye = np.eye(n)
    step = max(1, 2**16 // (n * n))
    for i in range(0, p.size, step):
        M = p[i : i + step, None, None] * eye - A
        b = rhs[i : i + step, :, None]
        try:
            out[i : i + step] = np.linalg.solve(M, b)[..., 0] @ c
        except np.linalg.LinAlgError:  # an exact pole in this block: point by point
            for k in range(M.shape[0]):
                try:
                    out[i + k] = np.linalg.solve(M[k], b[k])[:, 0] @ c
                except np.linalg.LinAlgError:
                    out[i + k] = complex(math.inf, 0.0)
    return out.reshape(shape)


def frequency_response(loop: Loop, w: np.ndarray | float) -> np.ndarray:
    """``L(j w)`` (or ``L(exp(j w Ts))``) at frequencies w in rad/s (complex, dimensionless).

    Solved from the state space, ``C (sI - A)^-1 B`` (sampled: in the delta operator,
    ``C ((z - 1) / Ts I - (Ad - I) / Ts)^-1 Bd / Ts``), not from polynomials.
    """
    return _loop_at(loop, _axis_p(loop, w))


def _sens(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(S, T) = (1 / (1 + L), L / (1 + L))``, also where |L| is huge or infinite."""
    L = np.asarray(L, dtype=complex)
    big = ~(np.abs(L) <= 1.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = np.where(big, 1.0 / np.where(big, L, 1.0), 0.0)
        S = np.where(big, inv / (1.0 + inv), 1.0 / (1.0 + L))
        T = np.where(big, 1.0 / (1.0 + inv), L / (1.0 + L))
    return S, T


def _p_zeros(loop: Loop) -> np.ndarray:
    """Finite zeros of L in p, from the Rosenbrock pencil of ``(Ap, Bp, C)``."""
    from scipy.linalg import eigvals

    n = loop.order
    Ap, Bp, C, _ = _pform(loop)
    M = np.block([[Ap, Bp], [C, np.zeros((1, 1))]])
    E = np.zeros((n + 1, n + 1))
    E[:n, :n] = np.eye(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = eigvals(M, E)
    z = z[np.isfinite(z)]
    return z[np.abs(z) < 1e12 * max(1.0, _char_scale(loop))]


def frequency_grid(loop: Loop, n: int = 4000) -> np.ndarray:
    """A fixed, deterministic frequency grid (rad/s) that covers the loop's dynamics.

    Continuous: log-spaced from 1/300 of the smallest to 300 times the largest nonzero
    pole/zero magnitude (open and closed loop). Sampled: log-spaced up to the Nyquist
    frequency ``pi / Ts``, plus a linear grid near it.
    """
    roots = _s_equiv(loop, np.concatenate([_p_eig(loop, 0.0), _p_eig(loop, 1.0), _p_zeros(loop)]))
    mags = np.abs(roots)
    mags = mags[np.isfinite(mags)]
    if mags.size and mags.max() > 0:
        mags = mags[mags > 1e-12 * mags.max()]
    lo, hi = (float(mags.min()), float(mags.max())) if mags.size else (1.0, 1.0)
    if loop.discrete:
        wn = math.pi / loop.dt
        lo = min(lo / 300.0, wn * 1e-4)
        g = np.concatenate([np.logspace(np.log10(lo), np.log10(wn), n), np.linspace(wn / 2, wn, n // 4)])
        return _ro(np.unique(g[g <= wn]))
    return _ro(np.logspace(np.log10(lo / 300.0), np.log10(hi * 300.0), n))


def _jw_poly(coeffs: np.ndarray, w0: float) -> np.ndarray:
    """Lowest-first complex coefficients of ``p(j w0 x)`` as a polynomial in x."""
    low = np.asarray(coeffs, dtype=float)[::-1]
    k = np.arange(low.size)
    return low * (1j * w0) ** k


def _real_roots(p: np.ndarray) -> np.ndarray:
    """Real roots of a real polynomial given lowest-first."""
    p = np.real_if_close(np.asarray(p))
    p = np.asarray(np.real(p), dtype=float)
    if not np.all(np.isfinite(p)):
        return np.zeros(0)
    nz = np.nonzero(np.abs(p) > 1e-14 * max(1e-300, np.max(np.abs(p))))[0]
    if nz.size == 0 or nz[-1] == 0:
        return np.zeros(0)
    r = np.polynomial.polynomial.polyroots(p[: nz[-1] + 1])
    keep = np.abs(r.imag) <= 1e-5 * np.maximum(1.0, np.abs(r))
    return np.real(r[keep])


def _axis_roots(num: np.ndarray, den: np.ndarray, w0: float, kind: str) -> np.ndarray:
    """Real x >= 0 where ``num/den`` at ``j x`` is real (``phase``) or of modulus 1 (``gain``)."""
    Nj, Dj = _jw_poly(num, w0), _jw_poly(den, w0)
    mul = np.polynomial.polynomial.polymul
    with np.errstate(all="ignore"):
        if kind == "phase":
            poly = np.imag(mul(Nj, np.conj(Dj)))
        else:
            poly = np.polynomial.polynomial.polysub(np.real(mul(Nj, np.conj(Nj))), np.real(mul(Dj, np.conj(Dj))))
    r = _real_roots(poly) * w0
    return r[r >= 0]


def _poly_candidates(loop: Loop, kind: str) -> np.ndarray:
    """Approximate crossover frequencies (rad/s) from polynomial conditions (candidates only).

    Continuous: the real roots of ``Im(num conj(den))`` or ``|num|^2 - |den|^2`` at s = j w.
    Sampled: the same in the bilinear variable ``q = (z - 1) / (z + 1) = j tan(w Ts / 2)``,
    whose polynomials come from the delta-operator matrices, not from z. Every candidate
    is refined and checked on the state-space L by the caller; these roots only help to
    find touching or closely spaced crossovers that a grid scan can miss.
    """
    if loop.order == 0 or loop.order > 12:
        return np.zeros(0)
    with np.errstate(all="ignore"):
        if not loop.discrete:
            num, den = loop.polynomials()
            return _axis_roots(num, den, _char_scale(loop), kind)
        Ap, Bp, C, _ = _pform(loop)
        Ts, eye = loop.dt, np.eye(loop.order)
        D = Ts * Ap  # Ad - I
        Dc = D - Ts * (Bp @ C)
        try:
            Aq = np.linalg.solve(2.0 * eye + D, D)
            Aqc = np.linalg.solve(2.0 * eye + Dc, Dc)
        except np.linalg.LinAlgError:  # a pole at z = -1
            return np.zeros(0)
        (sa, la), (sb, lb) = np.linalg.slogdet(2.0 * eye + D), np.linalg.slogdet(2.0 * eye + Dc)
        r = float(np.real(sb / sa)) * math.exp(lb - la)
        ea, eb = np.linalg.eigvals(Aq), np.linalg.eigvals(Aqc)
        den = np.real(np.poly(ea))
        num = r * np.real(np.poly(eb)) - den
        mags = np.abs(np.concatenate([ea, eb]))
        mags = mags[mags > 1e-12 * max(1e-300, float(mags.max()))] if mags.size else mags
        q0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
        nu = _axis_roots(num, den, q0, kind)
        return 2.0 * np.arctan(nu) / Ts


def _crossing_function(loop: Loop, kind: str) -> Callable[[np.ndarray], np.ndarray]:
    """``ln|L|`` (``gain``: zero at |L| = 1) or ``Im L / |L|`` (``phase``: zero where L is real)."""

    def gain(w: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return np.log(np.abs(frequency_response(loop, w)))

    def phase(w: np.ndarray) -> np.ndarray:
        L = frequency_response(loop, w)
        a = np.abs(L)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(a > 0, L.imag / np.where(a > 0, a, 1.0), 0.0)

    return gain if kind == "gain" else phase


def _candidate_frequencies(loop: Loop, kind: str, grid: np.ndarray) -> np.ndarray:
    """Frequencies (rad/s, >= 0) where L is real (``kind='phase'``) or ``|L| = 1`` (``'gain'``).

    Sign changes of ``ln|L|`` or ``Im L / |L|`` (L solved from the state space) on
    ``grid``, merged with the polynomial candidates of :func:`_poly_candidates`; each is
    refined by ``brentq`` on the same state-space function and kept only if there
    ``| |L| - 1 | < 1e-6`` (gain) or ``|Im L| < 1e-6 |L|`` (phase). Crossovers below
    ``1e-9`` x the loop's frequency scale are dropped as round-off. For ``phase`` the
    ends ``w = 0`` and (sampled) ``w = pi / Ts``, where L is real, are always included.
    """
    from scipy.optimize import brentq

    f = _crossing_function(loop, kind)
    wmax = math.pi / loop.dt if loop.discrete else math.inf

    def f1(w: float) -> float:
        return float(f(np.array([w]))[0])

    def root(a: float, b: float) -> float | None:
        try:
            return float(brentq(f1, a, b, xtol=1e-300, rtol=1e-15, maxiter=200))
        except (ValueError, RuntimeError):
            return None

    grid = np.asarray(grid, dtype=float)
    grid = grid[(grid > 0) & (grid < wmax)]
    found: list[float] = []
    if grid.size > 1:
        vals = f(grid)
        ok = np.isfinite(vals)
        sign = np.sign(vals)
        for i in np.nonzero(ok[:-1] & ok[1:] & (sign[:-1] * sign[1:] < 0))[0]:
            w = root(float(grid[i]), float(grid[i + 1]))
            if w is not None:
                found.append(w)
    for w in _poly_candidates(loop, kind):
        if not (0.0 < w < wmax and math.isfinite(w)):
            continue
        best = float(w)
        for d in (1e-10, 1e-7, 1e-4, 1e-2):  # refine on the state-space function
            a, b = w * (1 - d), min(w * (1 + d), wmax * (1 - 1e-15))
            fa, fb = f1(a), f1(b)
            if math.isfinite(fa) and math.isfinite(fb) and fa * fb < 0:
                r = root(a, b)
                if r is not None:
                    best = r
                    break
        found.append(best)
    low = _LOW_FREQ * _char_scale(loop)
    out: list[float] = []
    for w in sorted(found):
        if not (low < w < wmax):
            continue
        L = complex(frequency_response(loop, w))
        if not (math.isfinite(L.real) and math.isfinite(L.imag)):
            continue
        if kind == "gain" and not abs(abs(L) - 1.0) < _GAIN_TOL:
            continue  # a false crossover: |L| != 1 in the state-space value
        if kind == "phase" and not abs(L.imag) <= _PHASE_TOL * abs(L):
            continue
        if out and w - out[-1] <= 1e-7 * w:
            continue
        out.append(w)
    if kind == "phase":
        extra = [0.0] + ([wmax] if loop.discrete else [])
        out = sorted(set(out) | set(extra))
    return np.array(out, dtype=float)


# --------------------------------------------------------------------------- margins


@dataclass(frozen=True, kw_only=True)
class Boundary:
    """A loop-gain scale at which a closed-loop pole lies on the stability boundary.

    Attributes
    ----------
    kappa : float
        Loop-gain factor (dimensionless); the closed loop is ``A - kappa B C``.
    omega : float
        Frequency of the boundary pole, rad/s (``kappa L(j omega) = -1``).
    pole : complex
        The boundary pole, ``j omega`` (continuous) or ``exp(j omega Ts)`` (sampled).
    """

    kappa: float
    omega: float
    pole: complex


def stability_boundaries(loop: Loop) -> tuple[Boundary, ...]:
    """All kappa > 0 at which ``A - kappa B C`` has a pole on the stability boundary.

    These are the real-axis crossings of the Nyquist curve, ``kappa = -1 / L(j w)`` at
    each w where L (from the state space) is real and negative, sorted by kappa; each is
    checked by the eigenvalues of the scaled closed loop, which must have a pole at that
    point of the boundary.
    """
    Ap, Bp, C, _ = _pform(loop)
    grid = frequency_grid(loop)
    scale = _char_scale(loop)
    open_p = _p_eig(loop, 0.0)
    zeros_p = _p_zeros(loop)
    out: list[Boundary] = []
    for w in _candidate_frequencies(loop, "phase", grid):
        p = complex(_axis_p(loop, w))
        L = complex(_loop_at(loop, np.array([p]))[0])
        if not (math.isfinite(L.real) and math.isfinite(L.imag)) or abs(L) < 1e-300:
            continue  # a pole (kappa -> 0) or a zero (no finite kappa) of L on the boundary
        kap = -1.0 / L
        if abs(kap.imag) > 1e-6 * abs(kap) or not (kap.real > 1e-12) or not math.isfinite(kap.real):
            continue
        tol = 1e-6 * max(abs(p), scale)
        if open_p.size and np.min(np.abs(open_p - p)) <= 1e-3 * tol:
            continue  # an open-loop pole on the boundary: the limit kappa -> 0, not a crossing
        if zeros_p.size and np.min(np.abs(zeros_p - p)) <= 1e-3 * tol:
            continue  # a zero of L on the boundary: the limit kappa -> infinity, not a crossing
        kap = float(kap.real)
        ev = np.linalg.eigvals(Ap - kap * (Bp @ C))
        if np.min(np.abs(ev - p)) > tol:
            continue
        if any(abs(b.kappa - kap) <= 1e-9 * kap and abs(b.omega - w) <= 1e-7 * max(1.0, w) for b in out):
            continue
        out.append(Boundary(kappa=kap, omega=float(w), pole=complex(_point(loop, w))))
    return tuple(sorted(out, key=lambda b: (b.kappa, b.omega)))


def _stable_interval(loop: Loop, bounds: Sequence[Boundary]) -> tuple[Boundary | None, Boundary | None]:
    """The boundaries that limit the stable kappa interval containing kappa = 1.

    Returns ``(lower, upper)``; ``None`` for a side without a limit. The closed loop
    must be stable at kappa = 1.
    """
    ks = sorted({b.kappa for b in bounds})
    lower = upper = None
    # walk up from 1: the first boundary beyond which the loop is unstable
    above = [k for k in ks if k > 1.0]
    for i, k in enumerate(above):
        nxt = above[i + 1] if i + 1 < len(above) else 10.0 * k
        if not _is_stable(loop, math.sqrt(k * nxt)):
            upper = min((b for b in bounds if b.kappa == k), key=lambda b: b.omega)
            break
    below = [k for k in ks if k < 1.0][::-1]
    for i, k in enumerate(below):
        nxt = below[i + 1] if i + 1 < len(below) else 0.1 * k
        if not _is_stable(loop, math.sqrt(k * nxt)):
            lower = min((b for b in bounds if b.kappa == k), key=lambda b: b.omega)
            break
    return lower, upper


@dataclass(frozen=True, kw_only=True)
class Margins:
    """Stability margins of a loop broken at a plant input.

    Every margin that does not exist (a side of the gain scale without a stability
    boundary, a loop without gain crossover) is ``None``, never a made-up number.

    Attributes
    ----------
    stable : bool
        The nominal closed loop (kappa = 1) is stable; if not, all margins are ``None``.
    open_loop_unstable_poles : int
        Open-loop poles in the open right half plane (outside the unit circle).
    encirclements : int
        Counter-clockwise encirclements of -1 by the Nyquist curve, counted from the
        curve; equal to ``open_loop_unstable_poles`` for a stable closed loop.
    gain_margin : float or None
        Upper gain margin, the factor (> 1) by which the loop gain can grow.
    gain_margin_db : float or None
        ``20 log10(gain_margin)``, dB (> 0).
    phase_crossover_rad_s : float or None
        Frequency of the boundary pole at ``gain_margin``, rad/s.
    gain_margin_lower : float or None
        Lower gain margin, the factor (< 1) to which the loop gain can shrink.
    gain_margin_lower_db : float or None
        ``20 log10(gain_margin_lower)``, dB (< 0: a gain-reduction margin).
    phase_crossover_lower_rad_s : float or None
        Frequency of the boundary pole at ``gain_margin_lower``, rad/s (0 for a real
        pole through the origin).
    phase_margin_deg : float or None
        Smallest ``|PM_i|`` over all gain crossovers, degrees.
    gain_crossover_rad_s : float or None
        Crossover frequency of the phase margin, rad/s.
    delay_margin_s : float or None
        Smallest pure delay that puts a closed-loop pole on the boundary, s.
    delay_crossover_rad_s : float or None
        Crossover frequency at which the delay margin is reached, rad/s.
    gain_crossovers_rad_s : numpy.ndarray
        All gain crossovers (``|L| = 1``), rad/s.
    phase_margins_deg : numpy.ndarray
        Signed ``wrap(arg L + 180 deg)`` at each gain crossover, degrees.
    disk_margin : float or None
        Symmetric (skew 0) disk margin alpha, ``2 / sup |S - T|`` (dimensionless).
    disk_gain_margin_db : float or None
        Gain variation covered by the disk, ``20 log10((2 + alpha) / (2 - alpha))``, dB
        (``None`` when alpha >= 2: unlimited).
    disk_phase_margin_deg : float or None
        Phase variation covered by the disk, ``2 atan(alpha / 2)``, degrees.
    peak_sensitivity_db : float or None
        ``sup |S|``, ``S = 1 / (1 + L)``, dB.
    peak_sensitivity_rad_s : float or None
        Where the peak is reached, rad/s (``inf`` for the limit w -> infinity).
    peak_complementary_db : float or None
        ``sup |T|``, ``T = L / (1 + L)``, dB.
    peak_complementary_rad_s : float or None
        Where the peak is reached, rad/s.
    """

    stable: bool
    open_loop_unstable_poles: int
    encirclements: int
    gain_margin: float | None = None
    gain_margin_db: float | None = None
    phase_crossover_rad_s: float | None = None
    gain_margin_lower: float | None = None
    gain_margin_lower_db: float | None = None
    phase_crossover_lower_rad_s: float | None = None
    phase_margin_deg: float | None = None
    gain_crossover_rad_s: float | None = None
    delay_margin_s: float | None = None
    delay_crossover_rad_s: float | None = None
    gain_crossovers_rad_s: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0)))
    phase_margins_deg: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0)))
    disk_margin: float | None = None
    disk_gain_margin_db: float | None = None
    disk_phase_margin_deg: float | None = None
    peak_sensitivity_db: float | None = None
    peak_sensitivity_rad_s: float | None = None
    peak_complementary_db: float | None = None
    peak_complementary_rad_s: float | None = None


def _sup(f: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, limit_inf: float | None) -> tuple[float, float]:
    """Supremum of ``f`` over ``[0, grid[-1]]`` (plus an optional limit at w -> inf).

    Dense grid (with w = 0) then a bounded scalar search around the best grid point.
    Returns ``(value, where)``; ``where = inf`` when the limit at infinity is larger.
    """
    from scipy.optimize import minimize_scalar

    g = np.concatenate([[0.0], np.asarray(grid)])
    v = f(g)
    i = int(np.argmax(v))
    best, where = float(v[i]), float(g[i])
    if 0 < i < g.size - 1:
        res = minimize_scalar(
            lambda w: -float(f(np.array([w]))[0]),
            bounds=(g[i - 1], g[i + 1]),
            method="bounded",
            options={"xatol": 1e-12},
        )
        if -res.fun > best:
            best, where = float(-res.fun), float(res.x)
    if limit_inf is not None and limit_inf >= best * (1 - 1e-9):
        return float(limit_inf), math.inf
    return best, where


def _db(x: float | None) -> float | None:
    return None if x is None else 20.0 * math.log10(x)


def margins(loop: Loop) -> Margins:
    """Gain (upper and lower), phase, delay and disk margins, and peak |S|, |T|.

    See the module notes for the method. All frequencies in rad/s, delays in s.
    """
    stable = _is_stable(loop)
    enc = nyquist_curve(loop).encirclements
    p_un = _unstable_open_loop_poles(loop)
    if not stable:
        return Margins(stable=False, open_loop_unstable_poles=p_un, encirclements=enc)
    lower, upper = _stable_interval(loop, stability_boundaries(loop))
    grid = frequency_grid(loop)
    # gain crossovers (checked |L| = 1 on the state space), phase and delay margins
    wc = _candidate_frequencies(loop, "gain", grid)
    Lc = frequency_response(loop, wc) if wc.size else np.zeros(0, complex)
    ang = np.angle(Lc)
    pm = np.degrees(np.angle(-Lc))  # wrap(arg L + 180 deg) in (-180, 180]
    pm_deg = wc_pm = dm = wc_dm = None
    if wc.size:
        i = int(np.argmin(np.abs(pm)))
        pm_deg, wc_pm = float(abs(pm[i])), float(wc[i])
        taus = np.mod(ang + math.pi, 2 * math.pi) / wc
        j = int(np.argmin(taus))
        dm, wc_dm = float(taus[j]), float(wc[j])

    def S(w: np.ndarray) -> np.ndarray:
        return np.abs(_sens(frequency_response(loop, w))[0])

    def T(w: np.ndarray) -> np.ndarray:
        return np.abs(_sens(frequency_response(loop, w))[1])

    def SmT(w: np.ndarray) -> np.ndarray:
        s_, t_ = _sens(frequency_response(loop, w))
        return np.abs(s_ - t_)

    inf_limit = None if loop.discrete else 1.0  # strictly proper: S -> 1, T -> 0, S - T -> 1
    s_pk, s_w = _sup(S, grid, inf_limit)
    t_pk, t_w = _sup(T, grid, None if loop.discrete else 0.0)
    d_pk, _ = _sup(SmT, grid, inf_limit)
    alpha = 2.0 / d_pk
    dgm = _db((2 + alpha) / (2 - alpha)) if alpha < 2 - 1e-9 else None
    return Margins(
        stable=True,
        open_loop_unstable_poles=p_un,
        encirclements=enc,
        gain_margin=upper.kappa if upper else None,
        gain_margin_db=_db(upper.kappa) if upper else None,
        phase_crossover_rad_s=upper.omega if upper else None,
        gain_margin_lower=lower.kappa if lower else None,
        gain_margin_lower_db=_db(lower.kappa) if lower else None,
        phase_crossover_lower_rad_s=lower.omega if lower else None,
        phase_margin_deg=pm_deg,
        gain_crossover_rad_s=wc_pm,
        delay_margin_s=dm,
        delay_crossover_rad_s=wc_dm,
        gain_crossovers_rad_s=_ro(wc),
        phase_margins_deg=_ro(pm),
        disk_margin=alpha,
        disk_gain_margin_db=dgm,
        disk_phase_margin_deg=math.degrees(2 * math.atan(alpha / 2)),
        peak_sensitivity_db=_db(s_pk),
        peak_sensitivity_rad_s=s_w,
        peak_complementary_db=_db(t_pk) if t_pk > 0 else None,
        peak_complementary_rad_s=t_w,
    )


# --------------------------------------------------------------------------- Nyquist


@dataclass(frozen=True, kw_only=True)
class NyquistCurve:
    """The Nyquist curve of a loop along the (indented) Nyquist contour.

    Attributes
    ----------
    contour : numpy.ndarray of complex
        Points s (or z) of the contour, in order of increasing frequency, closed.
    values : numpy.ndarray of complex
        ``L`` at the contour points.
    omega : numpy.ndarray
        Frequency (rad/s) of each contour point (``nan`` on indentations and the arc).
    encirclements : int
        Counter-clockwise encirclements of -1 (winding number of 1 + L).
    """

    contour: np.ndarray
    values: np.ndarray
    omega: np.ndarray
    encirclements: int


def nyquist_curve(loop: Loop, n: int = 4000, eps: float | None = None) -> NyquistCurve:
    """Nyquist curve and its encirclements of -1, counted from the curve.

    The contour runs along the imaginary axis (the unit circle) in the direction of
    increasing frequency, from -w_max to +w_max (-pi/Ts to pi/Ts), with small
    semicircles (radius ``eps``) around the loop's poles on the boundary: to their right
    (continuous) or outside (sampled), so those poles count as stable, and for a
    continuous loop is closed by a large arc through the right half plane. The winding
    number of ``1 + L`` along it, ccw positive, is ``P - Z`` (open-loop unstable poles
    minus closed-loop unstable poles).
    """
    poles = _p_eig(loop, 0.0)
    grid = frequency_grid(loop, n)
    scale = _char_scale(loop)
    tol = _STAB_TOL * scale
    if loop.discrete:
        wn = math.pi / loop.dt
    else:
        wn = float(grid[-1]) * 10.0
    sp = _s_equiv(loop, poles)
    on = [
        float(abs(v.imag))
        for p, v in zip(poles, sp, strict=True)
        if np.isfinite(v) and abs(_rate(loop, p)) <= tol * max(1.0, abs(v) / scale)
    ]
    on = sorted({round(x, 12) for x in on if x <= wn * (1 + 1e-12)})
    if eps is None:
        eps = 1e-4 * scale * (loop.dt if loop.discrete else 1.0)
    weps = eps / loop.dt if loop.discrete else eps  # indentation radius in p (rad/s)
    ws = np.unique(np.concatenate([grid, np.linspace(0.0, wn, n)]))
    ws = ws[(ws >= 0) & (ws <= wn)]
    arc = np.linspace(-math.pi / 2, math.pi / 2, 201)
    half = arc.size // 2

    def axis(w: np.ndarray) -> np.ndarray:
        return _axis_p(loop, w)

    def indent(w: float, phis: np.ndarray) -> np.ndarray:
        c = complex(axis(np.array(w)))
        if loop.discrete:  # z = zc (1 + eps e^{j phi}): outside the unit circle around zc
            return c + complex(_point(loop, w)) * weps * np.exp(1j * phis)
        return c + weps * np.exp(1j * phis)  # to the right of c

    pieces: list[np.ndarray] = []
    oms: list[np.ndarray] = []
    start = 0.0
    for p in on:
        if p < 1e-12:  # pole at s = 0 (z = 1): quarter circle from the real axis up
            pieces.append(indent(0.0, arc[half:]))
            oms.append(np.full(arc.size - half, np.nan))
            start = weps
            continue
        seg = ws[(ws >= start) & (ws <= p - weps)]
        pieces += [axis(seg)]
        oms += [seg]
        if loop.discrete and p >= wn * (1 - 1e-12):  # pole at z = -1: quarter circle down to the real axis
            pieces.append(indent(wn, arc[: half + 1]))
            oms.append(np.full(half + 1, np.nan))
            start = math.inf
        else:
            pieces.append(indent(p, arc))
            oms.append(np.full(arc.size, np.nan))
            start = p + weps
    seg = ws[ws >= start]
    pieces.append(axis(seg))
    oms.append(seg)
    pos = np.concatenate(pieces)
    pos_om = np.concatenate(oms)
    neg = np.conj(pos[::-1])
    neg_om = -pos_om[::-1]
    if loop.discrete:
        path = np.concatenate([neg, pos])
        omega = np.concatenate([neg_om, pos_om])
    else:
        big = abs(pos[-1]) * np.exp(1j * np.linspace(math.pi / 2, -math.pi / 2, 401))
        path = np.concatenate([neg, pos, big[1:]])
        omega = np.concatenate([neg_om, pos_om, np.full(big.size - 1, np.nan)])
    vals = _loop_at(loop, path)
    contour = _z_of_p(loop, path)
    closed = np.concatenate([1.0 + vals, [1.0 + vals[0]]])
    turns = np.sum(np.diff(np.unwrap(np.angle(closed)))) / (2 * math.pi)
    return NyquistCurve(
        contour=_ro(contour, complex),
        values=_ro(vals, complex),
        omega=_ro(omega),
        encirclements=round(float(turns)),
    )


# --------------------------------------------------------------------------- root locus


@dataclass(frozen=True, kw_only=True)
class RootLocus:
    """Closed-loop poles of ``A - kappa B C`` over a pinned set of gains.

    Attributes
    ----------
    name : str
        What is scaled: ``kappa`` (all tilt gains), ``k10``, ``k11``, ``k20`` or ``k``.
    nominal_gain : float
        The design value of the scaled gain at kappa = 1 (1 for the overall scale; N m/rad,
        N m s/rad, N m s/m or 1/s for a single gain).
    gains : numpy.ndarray
        kappa values, log-spaced, with 1 and values around every boundary crossing.
    loci : numpy.ndarray, shape (len(gains), n), complex
        Closed-loop poles at each kappa (``control.root_locus_map``), 1/s or z.
    open_loop_poles, open_loop_zeros : numpy.ndarray of complex
        Poles and finite zeros of the scaled loop L.
    design_poles : numpy.ndarray of complex
        Closed-loop poles at kappa = 1.
    crossings : tuple of Boundary
        Where the locus crosses the stability boundary.
    lower, upper : Boundary or None
        The crossings that limit the stable interval around kappa = 1 (these are the
        lower and upper gain margins of the loop).
    discrete : bool
        Loci in the z-plane.
    """

    name: str
    nominal_gain: float
    gains: np.ndarray
    loci: np.ndarray
    open_loop_poles: np.ndarray
    open_loop_zeros: np.ndarray
    design_poles: np.ndarray
    crossings: tuple[Boundary, ...]
    lower: Boundary | None
    upper: Boundary | None
    discrete: bool = False


def _pinned_gains(bounds: Sequence[Boundary], n: int = 500) -> np.ndarray:
    ks = [b.kappa for b in bounds]
    lo = min([1e-2, *[k / 20 for k in ks]])
    hi = max([1e2, *[k * 20 for k in ks]])
    g = [np.logspace(np.log10(lo), np.log10(hi), n), [1.0]]
    for k in ks:
        g.append(k * (1.0 + np.array([-1e-2, -1e-3, 0.0, 1e-3, 1e-2])))
    g.append(np.geomspace(0.5, 2.0, 101))  # resolve the neighbourhood of the design
    return np.unique(np.concatenate(g))


def root_locus(loop: Loop, nominal_gain: float = 1.0, gains: np.ndarray | None = None) -> RootLocus:
    """Root locus of a loop against its gain scale kappa, with pinned gains.

    Parameters
    ----------
    loop : Loop
        The loop; kappa scales its controller row C.
    nominal_gain : float, default 1
        Design value of the scaled gain (for labelling).
    gains : array_like or None
        kappa values; by default a deterministic log-spaced set (1e-2 .. 1e2, widened to
        include every crossing) plus kappa = 1 and points at +-0.1 %, +-1 % around each
        crossing. python-control's heuristic gain choice is never used.
    """
    import control

    bounds = stability_boundaries(loop)
    g = _pinned_gains(bounds) if gains is None else np.asarray(gains, dtype=float)
    data = control.root_locus_map(loop.to_control(), gains=g)
    zeros = loop.zeros()
    lower, upper = _stable_interval(loop, bounds) if _is_stable(loop) else (None, None)
    return RootLocus(
        name=loop.name,
        nominal_gain=float(nominal_gain),
        gains=_ro(g),
        loci=_ro(np.asarray(data.loci), complex),
        open_loop_poles=_ro(np.linalg.eigvals(loop.A), complex),
        open_loop_zeros=_ro(zeros, complex),
        design_poles=closed_loop_poles(loop),
        crossings=bounds,
        lower=lower,
        upper=upper,
        discrete=loop.discrete,
    )


# --------------------------------------------------------------------------- loop analysis


@dataclass(frozen=True, kw_only=True)
class LoopAnalysis:
    """Everything computed for one loop.

    Attributes
    ----------
    loop : Loop
        The loop.
    margins : Margins
        Its margins.
    poles : numpy.ndarray of complex
        Closed-loop poles (1/s; z for a sampled loop).
    poles_s : numpy.ndarray of complex
        For a sampled loop the s-plane equivalents ``ln(z) / Ts`` of the poles with
        ``z != 0`` (1/s); the continuous poles themselves otherwise.
    """

    loop: Loop
    margins: Margins
    poles: np.ndarray
    poles_s: np.ndarray


def analyze_loop(loop: Loop) -> LoopAnalysis:
    """Margins and closed-loop poles of one loop."""
    poles, p = _sorted_poles(loop, 1.0)
    ps = _s_equiv(loop, p[np.abs(poles) > 1e-12]) if loop.discrete else poles
    return LoopAnalysis(loop=loop, margins=margins(loop), poles=_ro(poles, complex), poles_s=_ro(ps, complex))


# --------------------------------------------------------------------------- cascade


@dataclass(frozen=True, kw_only=True)
class CascadeAnalysis:
    """Linearisation of the whole cascade about steady tracking of a straight line.

    Attributes
    ----------
    available : bool
        False when the modules it needs (``trajectories``, ``control``) are missing.
    reason : str
        Why it is not available, or a one-line summary.
    speed : float
        Reference speed of the line, m/s.
    states : tuple of str
        Names of the error coordinates.
    jacobian : numpy.ndarray, shape (7, 7)
        d(error rate)/d(error), central differences.
    eigenvalues : numpy.ndarray of complex
        Its eigenvalues, 1/s, sorted by real part (descending).
    marginal : numpy.ndarray of complex
        The along-track mode (the eigenvalue in which the along-track error participates
        most) when ``|Re| <= 100 max(step, max |J[:, 0]|)``: zero to first order.
    inner_poles, outer_poles : numpy.ndarray of complex
        Eigenvalues dominated by the inner-loop states (alpha, alpha', v - v_r, theta')
        and by the outer-loop states (the three tracking errors).
    separation : float or None
        Time-scale separation: slowest inner decay rate over fastest outer decay rate
        (``min |Re| inner / max |Re| outer``, marginal modes excluded); ``None`` when
        any other mode is unstable.
    loops : tuple of LoopAnalysis
        Loop-at-a-time analysis of the cascade broken at u1 and at u2 (every other loop,
        the outer one included, closed), on the six states other than the along-track
        error, which feeds nothing back to first order.
    along_track_coupling : float or None
        Largest entry of the along-track column of the Jacobian (O(step): zero to first
        order), 1/s and similar units.
    """

    available: bool
    reason: str
    speed: float = 0.0
    states: tuple[str, ...] = ()
    jacobian: np.ndarray = field(default_factory=lambda: _ro(np.zeros((0, 0))))
    eigenvalues: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    marginal: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    inner_poles: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    outer_poles: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    separation: float | None = None
    loops: tuple[LoopAnalysis, ...] = ()
    along_track_coupling: float | None = None


CASCADE_STATES: tuple[str, ...] = (
    "along-track error, m",
    "cross-track error, m",
    "heading error theta - theta_r, rad",
    "alpha, rad",
    "alpha', rad/s",
    "v - v_r, m/s",
    "theta', rad/s",
)


def cascade_analysis(
    config: Any,
    speed: float | None = None,
    heading: float | None = None,
    step: float = 1e-6,
) -> CascadeAnalysis:
    """Linearise the whole closed loop about steady tracking of a straight line.

    The nonlinear closed loop (``control.control_torques`` driving ``model.dynamics``)
    is written in error coordinates relative to the reference point of
    ``trajectories.line_reference``: along-track error ``(p - p_r) . t_r``, cross-track
    error ``(p - p_r) . n_r`` (m; t_r the line direction, n_r its left normal), heading
    error ``theta - theta_r`` (rad), alpha (rad), alpha' (rad/s), ``v - v_r`` (m/s) and
    theta' (rad/s). These error dynamics do not depend on time for a line, so their
    Jacobian at zero error (central differences, ``step`` in every coordinate) has
    constant eigenvalues.

    Parameters
    ----------
    config : balbot_cli.config.Config
        Loaded config.
    speed : float or None
        Reference speed, m/s; default ``analysis.v0`` when non-zero, else the speed of the
        first ``line`` scenario, else 1 m/s.
    heading : float or None
        Direction of the line, rad (the result does not depend on it); default the
        first line scenario's, else 0.
    step : float, default 1e-6
        Central-difference step (m, rad, m/s, rad/s).

    Returns
    -------
    CascadeAnalysis
        ``available=False`` with the reason when ``balbot_cli.trajectories`` or
        ``balbot_cli.control`` cannot be imported. The along-track error has no linear
        feedback (``e1 = w1(d) sgn(d_v) d`` is quadratic in d), so one eigenvalue is zero
        to first order (central differences of the quadratic term give O(step)): it is
        listed in ``marginal``, not hidden.
    """
    try:
        from . import control as ctl
        from .model import dynamics
        from .trajectories import line_reference
    except ImportError as exc:  # pragma: no cover - the modules are part of the package
        return CascadeAnalysis(available=False, reason=f"needs balbot_cli.control and .trajectories ({exc})")
    from .design import tracking_speed

    v_r, th_r, source = tracking_speed(config)
    if speed is not None:
        v_r, source = float(speed), "given"
    if heading is not None:
        th_r = float(heading)
    if v_r == 0.0:
        return CascadeAnalysis(available=False, reason="a line at rest has no heading: choose a non-zero speed")
    law = ctl.law_from_config(config)
    p = config.robot
    ref = line_reference((0.0, 0.0), th_r, v_r)
    t0 = 0.0
    r0 = ref(t0)
    th_ref = float(r0.theta)  # atan2 of the velocity: th_r, or th_r + pi for v_r < 0
    tr = np.array([math.cos(th_ref), math.sin(th_ref)])
    nr = np.array([-tr[1], tr[0]])
    speed_along = float(np.dot(r0.vel, tr))  # signed speed along the direction of theta_r

    def signals(e: np.ndarray, du: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, float, float]:
        """(error rate, u1, u2 of the controller) with extra (du1, du2) added at the plant input."""
        _, ec_, eth, al, ald, ev_, thd = e
        pos = r0.pos + e[0] * tr + ec_ * nr
        theta = th_ref + eth
        half = p.b * theta / (2.0 * p.r)
        state = np.array([pos[0], pos[1], half, -half, al, ald, speed_along + ev_, thd])
        out = ctl.control_torques(state, r0, law)
        du1, du2 = du
        tau = np.asarray(out.tau, dtype=float) + np.array([0.5 * (du2 + du1), 0.5 * (du2 - du1)])
        ds = dynamics(state, tau, p)
        dp = ds[:2] - r0.vel
        rate = np.array([dp @ tr, dp @ nr, thd - r0.theta_dot, ds[4], ds[5], ds[6] - float(r0.acc @ tr), ds[7]])
        return rate, float(out.u1), float(out.u2)

    n = len(CASCADE_STATES)
    J = np.zeros((n, n))
    K = np.zeros((2, n))  # u = -K e for (u1, u2)
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        fp, u1p, u2p = signals(e)
        fm, u1m, u2m = signals(-e)
        J[:, i] = (fp - fm) / (2.0 * step)
        K[:, i] = -np.array([u1p - u1m, u2p - u2m]) / (2.0 * step)
    Bu = np.zeros((n, 2))
    for j in range(2):
        du = [0.0, 0.0]
        du[j] = step
        fp = signals(np.zeros(n), (du[0], du[1]))[0]
        fm = signals(np.zeros(n), (-du[0], -du[1]))[0]
        Bu[:, j] = (fp - fm) / (2.0 * step)
    residual = float(np.max(np.abs(signals(np.zeros(n))[0])))
    ev, vec = np.linalg.eig(J)
    order = np.argsort(-ev.real, kind="stable")
    ev, vec = ev[order], vec[:, order]
    left = np.linalg.pinv(vec)
    part = np.abs(vec * left.T)  # participation factors: part[k, i] of state k in mode i
    outer_share = part[:3].sum(axis=0) / part.sum(axis=0)
    # the along-track mode: the one the along-track error participates in most. Its
    # Jacobian column is O(step) (no linear feedback), so its eigenvalue is too; only that
    # mode can be marginal, by an absolute tolerance of that order (not one that scales
    # with the fastest eigenvalue, which would take in real, well-damped modes).
    tol = 100.0 * max(step, float(np.max(np.abs(J[:, 0]))))
    marginal = np.zeros(ev.size, dtype=bool)
    i_along = int(np.argmax(part[0]))
    marginal[i_along] = abs(ev[i_along].real) <= tol
    outer_mask = outer_share > 0.5
    inner = ev[~outer_mask]
    outer = ev[outer_mask]
    rates_in = -inner.real[~marginal[~outer_mask]]
    rates_out = -outer.real[~marginal[outer_mask]]
    sep = None
    if rates_in.size and rates_out.size and np.min(rates_in) > 0 and np.min(rates_out) > 0:
        sep = float(np.min(rates_in) / np.max(rates_out))
    # loop-at-a-time margins of the cascade; the along-track error feeds nothing back to
    # first order (its Jacobian column is O(step)), so it is dropped from these loops
    keep = np.arange(1, n)
    loops = []
    for j, (name, what) in enumerate((("u1", "yaw input u1"), ("u2", "tilt/velocity input u2"))):
        A_open = J + np.outer(Bu[:, j], K[j])
        loops.append(
            Loop(
                name=f"cascade-{name}",
                description=f"whole cascade (outer + inner loops, model) broken at the {what}, others closed",
                A=A_open[np.ix_(keep, keep)],
                B=Bu[keep, j],
                C=K[j, keep],
            )
        )
    loop_results = tuple(analyze_loop(lp) for lp in loops)
    reason = (
        f"straight line at v_r = {v_r:g} m/s ({source}), heading {math.degrees(th_r):g} deg; "
        f"{int(np.sum(marginal))} marginal (zero to first order) mode(s); "
        f"equilibrium residual {residual:.1e}"
    )
    return CascadeAnalysis(
        available=True,
        reason=reason,
        speed=v_r,
        states=CASCADE_STATES,
        jacobian=_ro(J),
        eigenvalues=_ro(ev, complex),
        marginal=_ro(ev[marginal], complex),
        inner_poles=_ro(inner, complex),
        outer_poles=_ro(outer, complex),
        separation=sep,
        loops=loop_results,
        along_track_coupling=float(np.max(np.abs(J[1:, 0]))),
    )


# --------------------------------------------------------------------------- all


@dataclass(frozen=True, kw_only=True)
class Analysis:
    """The linear analysis of a config.

    Attributes
    ----------
    v0 : float
        Operating speed, m/s (eq. 31 does not depend on it).
    gains : InnerGains
        Inner-loop gains used.
    yaw_k : float
        Yaw gain, 1/s.
    tilt, yaw : LoopAnalysis
        The continuous loops.
    tilt_sampled, yaw_sampled : LoopAnalysis or None
        The sampled loops (with ``sample_time`` and ``delay``).
    loci : tuple of RootLocus
        Tilt loop against kappa, k10, k11, k20; yaw loop against k.
    cascade : CascadeAnalysis
        The linearised cascade.
    sample_time : float or None
        s.
    delay : float
        s.
    notes : tuple of str
        Statements about the method that a reader should see.
    """

    v0: float
    gains: InnerGains
    yaw_k: float
    tilt: LoopAnalysis
    yaw: LoopAnalysis
    tilt_sampled: LoopAnalysis | None
    yaw_sampled: LoopAnalysis | None
    loci: tuple[RootLocus, ...]
    cascade: CascadeAnalysis
    sample_time: float | None
    delay: float
    notes: tuple[str, ...]


def analyze(
    config: Any,
    *,
    sample_time: float | None = None,
    delay: float | None = None,
    gains: InnerGains | None = None,
    cascade: bool = True,
) -> Analysis:
    """Run the whole linear analysis of a config.

    Parameters
    ----------
    config : balbot_cli.config.Config
        Loaded config.
    sample_time : float or None
        Controller sample time, s; default ``config.analysis.sample_time``. ``None``:
        no sampled analysis.
    delay : float or None
        Plant-input delay of the sampled loop, s; default ``config.analysis.delay``.
    gains : InnerGains or None
        Inner-loop gains; default those of the config (``pipeline.resolve_gains``).
    cascade : bool, default True
        Also linearise the whole cascade.
    """
    from .pipeline import resolve_gains

    if gains is None:
        gains = resolve_gains(config)
    if sample_time is None:
        sample_time = config.analysis.sample_time
    if delay is None:
        delay = config.analysis.delay or 0.0
    if delay and sample_time is None:
        raise ValueError("a delay needs a sample time: it is modelled in the sampled loop")
    params = config.robot
    k = float(config.controller.yaw.k)
    tl, yl = tilt_loop(params, gains), yaw_loop(k)
    tilt, yaw = analyze_loop(tl), analyze_loop(yl)
    ts = ys = None
    if sample_time is not None:
        ts = analyze_loop(sampled_loop(tl, sample_time, delay))
        ys = analyze_loop(sampled_loop(yl, sample_time, delay))
    loci = (
        root_locus(tl, 1.0),
        root_locus(tilt_gain_loop(params, gains, "k10"), gains.k10),
        root_locus(tilt_gain_loop(params, gains, "k11"), gains.k11),
        root_locus(tilt_gain_loop(params, gains, "k20"), gains.k20),
        root_locus(yl, k),
    )
    v0 = float(config.analysis.v0)
    notes = [
        f"operating point v0 = {v0:g} m/s; the matrices of eq. (31) do not depend on v0 for this model",
        "tilt loop broken at u2 = tau1 + tau2, yaw loop at u1 = tau1 - tau2 (L = k/s after eq. 27)",
        "gain margins: stability boundaries of the scaled closed loop A - kappa B C (checked by eigenvalues)",
    ]
    if sample_time is not None:
        notes.append(
            f"sampled: ZOH at Ts = {sample_time:g} s, delay {delay:g} s as exact extra discrete states "
            "(modified z-transform for a fraction of Ts; no Pade)"
        )
    casc = cascade_analysis(config) if cascade else CascadeAnalysis(available=False, reason="not requested")
    return Analysis(
        v0=v0,
        gains=gains,
        yaw_k=k,
        tilt=tilt,
        yaw=yaw,
        tilt_sampled=ts,
        yaw_sampled=ys,
        loci=loci,
        cascade=casc,
        sample_time=sample_time,
        delay=float(delay),
        notes=tuple(notes),
    )


# --------------------------------------------------------------------------- JSON


def _num(x: float | None) -> float | None:
    """A finite float, or ``None`` (JSON null) for a missing or infinite value."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _pairs(z: np.ndarray) -> list[list[float]]:
    return [[float(np.real(c)), float(np.imag(c))] for c in np.asarray(z, dtype=complex)]


def margins_dict(m: Margins) -> dict[str, Any]:
    """The margins as plain JSON values (``None`` where a margin does not exist)."""
    return {
        "stable": m.stable,
        "gain_margin_db": _num(m.gain_margin_db),
        "gain_margin_lower_db": _num(m.gain_margin_lower_db),
        "phase_margin_deg": _num(m.phase_margin_deg),
        "delay_margin_s": _num(m.delay_margin_s),
        "disk_margin": _num(m.disk_margin),
        "disk_gain_margin_db": _num(m.disk_gain_margin_db),
        "disk_phase_margin_deg": _num(m.disk_phase_margin_deg),
        "peak_sensitivity_db": _num(m.peak_sensitivity_db),
        "peak_complementary_db": _num(m.peak_complementary_db),
        "gain_margin": _num(m.gain_margin),
        "gain_margin_lower": _num(m.gain_margin_lower),
        "phase_crossover_rad_s": _num(m.phase_crossover_rad_s),
        "phase_crossover_lower_rad_s": _num(m.phase_crossover_lower_rad_s),
        "gain_crossover_rad_s": _num(m.gain_crossover_rad_s),
        "delay_crossover_rad_s": _num(m.delay_crossover_rad_s),
        "gain_crossovers_rad_s": [float(w) for w in m.gain_crossovers_rad_s],
        "phase_margins_deg": [float(p) for p in m.phase_margins_deg],
        "peak_sensitivity_rad_s": _num(m.peak_sensitivity_rad_s),
        "peak_complementary_rad_s": _num(m.peak_complementary_rad_s),
        "open_loop_unstable_poles": m.open_loop_unstable_poles,
        "encirclements": m.encirclements,
    }


def loop_dict(la: LoopAnalysis) -> dict[str, Any]:
    """One loop: its margins (flat), ``poles`` as [re, im] and a description."""
    d = {"loop": la.loop.description, **margins_dict(la.margins), "poles": _pairs(la.poles)}
    if la.loop.discrete:
        d["poles_domain"] = "z"
        d["poles_s"] = _pairs(la.poles_s)
        d["sample_time_s"] = la.loop.dt
        d["delay_s"] = la.loop.delay
    else:
        d["poles_domain"] = "s"
    return d


def _locus_dict(rl: RootLocus) -> dict[str, Any]:
    return {
        "nominal_gain": rl.nominal_gain,
        "kappa_range": [float(rl.gains[0]), float(rl.gains[-1])],
        "stable_kappa_lower": None if rl.lower is None else rl.lower.kappa,
        "stable_kappa_upper": None if rl.upper is None else rl.upper.kappa,
        "crossings": [
            {"kappa": b.kappa, "omega_rad_s": b.omega, "pole": _pairs(np.array([b.pole]))[0]} for b in rl.crossings
        ],
        "open_loop_poles": _pairs(rl.open_loop_poles),
        "open_loop_zeros": _pairs(rl.open_loop_zeros),
    }


_WORST = {
    "gain_margin_db": min,
    "gain_margin_lower_db": max,
    "phase_margin_deg": min,
    "delay_margin_s": min,
    "disk_margin": min,
    "peak_sensitivity_db": max,
    "peak_complementary_db": max,
}


def cascade_dict(c: CascadeAnalysis) -> dict[str, Any]:
    """The cascade as JSON values; its flat margin keys are the worst over the u1 and u2 breaks."""
    if not c.available:
        return {"available": False, "reason": c.reason, "poles": []}
    loops = {la.loop.name.removeprefix("cascade-"): loop_dict(la) for la in c.loops}
    flat: dict[str, Any] = {}
    for key, pick in _WORST.items():
        vals = [v[key] for v in loops.values() if v[key] is not None]
        flat[key] = pick(vals) if vals else None
    return {
        "available": True,
        "reason": c.reason,
        "speed_m_s": c.speed,
        "states": list(c.states),
        "poles": _pairs(c.eigenvalues),
        "marginal_poles": _pairs(c.marginal),
        "inner_poles": _pairs(c.inner_poles),
        "outer_poles": _pairs(c.outer_poles),
        "time_scale_separation": _num(c.separation),
        "along_track_coupling": _num(c.along_track_coupling),
        "margins_note": "flat margin keys: the worst of the loop-at-a-time margins at u1 and u2 (see loops)",
        **flat,
        "loops": loops,
    }


def as_dict(a: Analysis) -> dict[str, Any]:
    """The whole analysis as one JSON-ready object (keys ``tilt_loop``, ``yaw_loop``, ``cascade``)."""
    loci = {rl.name: _locus_dict(rl) for rl in a.loci}
    tilt = loop_dict(a.tilt)
    tilt["sampled"] = loop_dict(a.tilt_sampled) if a.tilt_sampled else None
    tilt["root_loci"] = {"kappa": loci["tilt"], "k10": loci["k10"], "k11": loci["k11"], "k20": loci["k20"]}
    yaw = loop_dict(a.yaw)
    yaw["sampled"] = loop_dict(a.yaw_sampled) if a.yaw_sampled else None
    yaw["root_loci"] = {"k": loci["yaw"]}
    return {
        "v0_m_s": a.v0,
        "gains": {"k10": a.gains.k10, "k11": a.gains.k11, "k20": a.gains.k20, "k": a.yaw_k},
        "sample_time_s": a.sample_time,
        "delay_s": a.delay,
        "notes": list(a.notes),
        "tilt_loop": tilt,
        "yaw_loop": yaw,
        "cascade": cascade_dict(a.cascade),
    }
