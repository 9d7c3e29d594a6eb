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
gain margin where the upper one is expected, no delay margin):

* gain margins from the exact stability boundaries in kappa: the frequencies where the
  Nyquist curve crosses the real axis are the real roots of the polynomial
  ``Im(num(jw) conj(den(jw)))`` (sampled loops: the unit-circle roots of
  ``num(z) den~(z) - num~(z) den(z)``, ``~`` the reversed polynomial), merged with a
  dense grid scan refined by ``brentq``; each gives ``kappa = -1 / L``. The closed loop
  is then tested by eigenvalues of ``A - kappa B C`` between neighbouring boundaries;
  the stable kappa interval that contains 1 gives the upper (> 1) and lower (< 1) gain
  margins. A side with no boundary (stable up to kappa -> infinity, or down to
  kappa -> 0) has no gain margin: ``None``.
* phase margin at every gain crossover (``|num| = |den|``, same root + grid method):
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

Sampled loops (:func:`sampled_loop`): zero-order hold on the plant (``control.c2d``)
and the static gains applied at the sample instants. A plant-input delay ``delay = n Ts
+ f`` (0 <= f < Ts) is modelled exactly, without a Pade approximation: ``n`` (or, for
``f > 0``, ``n + 1``) extra discrete states hold the past controller outputs (``z^-n``),
and a fractional part splits the hold interval (the modified z-transform):
``x[k+1] = Phi x[k] + Gamma0 u[k-n] + Gamma1 u[k-n-1]`` with
``Gamma0 = Gamma(Ts - f)``, ``Gamma1 = Phi(Ts - f) Gamma(f)``. For a sampled loop the
delay margin is the extra continuous delay tau for which ``L(e^{j w Ts}) e^{-j w tau}``
reaches -1; it is exact when tau is a whole number of samples.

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
_STAB_TOL = 1e-9  # closed loop: max Re(s) < -tol (continuous) or max |z| < 1 - tol (sampled)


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


def _zoh(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation over an interval t via ``control.c2d``."""
    import control

    n = A.shape[0]
    if t <= 0.0:
        return np.eye(n), np.zeros_like(B)
    sysd = control.c2d(control.ss(A, B, np.zeros((1, n)), 0.0), t, method="zoh")
    return np.asarray(sysd.A, dtype=float), np.asarray(sysd.B, dtype=float)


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
        module notes); no Pade approximation is used.
    """
    if loop.discrete:
        raise ValueError("loop is already sampled")
    if not (sample_time > 0 and math.isfinite(sample_time)):
        raise ValueError(f"sample time must be positive, got {sample_time}")
    if not (delay >= 0 and math.isfinite(delay)):
        raise ValueError(f"delay must be >= 0, got {delay}")
    A, B, C = np.asarray(loop.A), np.asarray(loop.B), np.asarray(loop.C)
    n = A.shape[0]
    Ts = float(sample_time)
    whole = math.floor(delay / Ts + 1e-9)
    frac = delay - whole * Ts
    if frac < 1e-9 * Ts:
        frac = 0.0
    Phi, Gam = _zoh(A, B, Ts)
    if frac == 0.0:
        taps = {whole: Gam}  # x[k+1] = Phi x + Gam u[k - whole]
    else:
        Phi_a, Gam_a = _zoh(A, B, Ts - frac)
        _, Gam_f = _zoh(A, B, frac)
        taps = {whole: Gam_a, whole + 1: Phi_a @ Gam_f}
    m = max(taps)  # number of past inputs held as states
    N = n + m
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, 1))
    Ad[:n, :n] = Phi
    for lag, g in taps.items():
        if lag == 0:
            Bd[:n] += g
        else:
            Ad[:n, n + lag - 1 : n + lag] += g
    if m:
        Bd[n, 0] = 1.0  # u[k-1] <- u[k]
        for i in range(1, m):
            Ad[n + i, n + i - 1] = 1.0  # u[k-i-1] <- u[k-i]
    Cd = np.hstack([C, np.zeros((1, m))])
    what = f"sampled at Ts = {Ts:g} s (ZOH)" + (f", plant-input delay {delay:g} s" if delay else "")
    return Loop(
        name=loop.name,
        description=f"{loop.description}, {what}",
        A=Ad,
        B=Bd,
        C=Cd,
        dt=Ts,
        delay=float(delay),
    )


# --------------------------------------------------------------------------- helpers


def closed_loop_poles(loop: Loop, kappa: float = 1.0) -> np.ndarray:
    """Eigenvalues of ``A - kappa B C`` (1/s, or z for a sampled loop), sorted.

    Sorted by real part (continuous) or by modulus (sampled), then imaginary part.
    """
    ev = np.linalg.eigvals(loop.closed(kappa)) if loop.order else np.zeros(0, complex)
    if loop.discrete:
        key = [(-abs(z), z.imag) for z in ev]
    else:
        key = [(z.real, z.imag) for z in ev]
    order = sorted(range(len(ev)), key=lambda i: key[i])
    return _ro(ev[order], complex)


def _stability_measure(loop: Loop, kappa: float) -> float:
    """Max Re(s) (continuous) or max |z| - 1 (sampled) of the closed loop at kappa."""
    ev = np.linalg.eigvals(loop.closed(kappa))
    if loop.discrete:
        return float(np.max(np.abs(ev)) - 1.0)
    return float(np.max(ev.real))


def _is_stable(loop: Loop, kappa: float = 1.0) -> bool:
    return _stability_measure(loop, kappa) < -_STAB_TOL


def _unstable_open_loop_poles(loop: Loop) -> int:
    ev = np.linalg.eigvals(loop.A)
    if loop.discrete:
        return int(np.sum(np.abs(ev) > 1.0 + 1e-9))
    return int(np.sum(ev.real > 1e-9 * max(1.0, float(np.max(np.abs(ev))))))


def _point(loop: Loop, w: np.ndarray | float) -> np.ndarray:
    """The complex frequency variable at w rad/s: ``j w`` or ``exp(j w Ts)``."""
    w = np.asarray(w, dtype=float)
    return np.exp(1j * w * loop.dt) if loop.discrete else 1j * w


def frequency_response(loop: Loop, w: np.ndarray | float) -> np.ndarray:
    """``L(j w)`` (or ``L(exp(j w Ts))``) at frequencies w in rad/s (complex, dimensionless)."""
    num, den = loop.polynomials()
    s = _point(loop, w)
    return np.polyval(num, s) / np.polyval(den, s)


def _char_scale(loop: Loop) -> float:
    """A frequency scale of the loop (rad/s): geometric mean of its nonzero pole magnitudes."""
    vals = np.concatenate([np.linalg.eigvals(loop.A), np.linalg.eigvals(loop.closed(1.0))])
    if loop.discrete:
        vals = np.array([np.log(complex(z)) / loop.dt for z in vals if abs(z) > 1e-12])
    mags = np.abs(vals)
    mags = mags[mags > 1e-9]
    return float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0


def frequency_grid(loop: Loop, n: int = 4000) -> np.ndarray:
    """A fixed, deterministic frequency grid (rad/s) that covers the loop's dynamics.

    Continuous: log-spaced from 1/300 of the smallest to 300 times the largest nonzero
    pole/zero magnitude (open and closed loop). Sampled: log-spaced up to the Nyquist
    frequency ``pi / Ts``, plus a linear grid near it.
    """
    num, den = loop.polynomials()
    roots = np.concatenate([np.roots(den), np.roots(np.trim_zeros(num, "f")), np.roots(den + num)])
    if loop.discrete:
        roots = np.array([np.log(complex(z)) / loop.dt for z in roots if abs(z) > 1e-12])
    mags = np.abs(roots)
    mags = mags[(mags > 1e-9) & np.isfinite(mags)]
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
    nz = np.nonzero(np.abs(p) > 1e-14 * max(1e-300, np.max(np.abs(p))))[0]
    if nz.size == 0 or nz[-1] == 0:
        return np.zeros(0)
    r = np.polynomial.polynomial.polyroots(p[: nz[-1] + 1])
    keep = np.abs(r.imag) <= 1e-5 * np.maximum(1.0, np.abs(r))
    return np.real(r[keep])


def _unit_circle_angles(p_high: np.ndarray) -> np.ndarray:
    """Angles in [0, pi] of the roots of ``p`` (highest first) that lie on the unit circle."""
    p = np.trim_zeros(np.asarray(p_high, dtype=float), "f")
    if p.size <= 1:
        return np.zeros(0)
    r = np.roots(p)
    r = r[np.abs(np.abs(r) - 1.0) <= 1e-5]
    return np.unique(np.abs(np.angle(r)))


def _pad(p: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate([np.zeros(n - p.size), p]) if p.size < n else p


def _candidate_frequencies(loop: Loop, kind: str, grid: np.ndarray) -> np.ndarray:
    """Frequencies (rad/s, >= 0) where L is real (``kind='phase'``) or ``|L| = 1`` (``'gain'``).

    Roots of the exact polynomial condition, merged with sign changes of the same
    polynomial on ``grid`` refined by ``brentq``.
    """
    from scipy.optimize import brentq

    num, den = loop.polynomials()
    if loop.discrete:
        n = den.size
        N, D = _pad(num, n), _pad(den, n)
        Nr, Dr = N[::-1], D[::-1]
        if kind == "phase":
            poly = np.polysub(np.polymul(N, Dr), np.polymul(Nr, D))
        else:
            poly = np.polysub(np.polymul(N, Nr), np.polymul(D, Dr))
        roots = _unit_circle_angles(poly) / loop.dt

        def fv(w: np.ndarray) -> np.ndarray:
            z = np.exp(1j * np.asarray(w, dtype=float) * loop.dt)
            Nz, Dz = np.polyval(N, z), np.polyval(D, z)
            return np.imag(Nz * np.conj(Dz)) if kind == "phase" else np.abs(Nz) ** 2 - np.abs(Dz) ** 2

    else:
        w0 = _char_scale(loop)
        Nj, Dj = _jw_poly(num, w0), _jw_poly(den, w0)
        mul = np.polynomial.polynomial.polymul
        if kind == "phase":
            poly = np.imag(mul(Nj, np.conj(Dj)))
        else:
            poly = np.polynomial.polynomial.polysub(np.real(mul(Nj, np.conj(Nj))), np.real(mul(Dj, np.conj(Dj))))
        roots = _real_roots(poly) * w0
        roots = roots[roots >= 0]

        def fv(w: np.ndarray) -> np.ndarray:
            s = 1j * np.asarray(w, dtype=float)
            Ns, Ds = np.polyval(num, s), np.polyval(den, s)
            return np.imag(Ns * np.conj(Ds)) if kind == "phase" else np.abs(Ns) ** 2 - np.abs(Ds) ** 2

    def f(w: float) -> float:
        return float(fv(np.array([w]))[0])

    vals = fv(grid)
    found = list(roots)
    sign = np.sign(vals)
    for i in np.nonzero(sign[:-1] * sign[1:] < 0)[0]:
        found.append(brentq(f, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-13))
    # polish polynomial roots by brentq where a tight bracket exists
    out: list[float] = []
    for w in sorted(found):
        if w > 0:
            a, b = w * (1 - 1e-6), w * (1 + 1e-6)
            try:
                fa, fb = f(a), f(b)
                if fa * fb < 0:
                    w = brentq(f, a, b, xtol=1e-15, rtol=1e-15)
            except ValueError:
                pass
        if not out or abs(w - out[-1]) > 1e-7 * max(1.0, abs(w)):
            out.append(float(w))
    if kind == "phase":
        extra = [0.0] + ([math.pi / loop.dt] if loop.discrete else [])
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
    each w where L is real and negative, sorted by kappa; each is checked by the
    eigenvalues of the scaled closed loop.
    """
    num, den = loop.polynomials()
    grid = frequency_grid(loop)
    out: list[Boundary] = []
    for w in _candidate_frequencies(loop, "phase", grid):
        s = complex(_point(loop, w))
        Ns, Ds = np.polyval(num, s), np.polyval(den, s)
        scale = max(abs(Ns), abs(Ds), 1e-300)
        if abs(Ns) <= 1e-12 * scale:
            continue  # a zero of L on the boundary: no finite kappa
        kap = -Ds / Ns
        if abs(kap.imag) > 1e-6 * max(abs(kap), 1e-12) or not (kap.real > 1e-12) or not math.isfinite(kap.real):
            continue
        kap = float(kap.real)
        ev = np.linalg.eigvals(loop.closed(kap))
        d = np.min(np.abs(ev - s))
        if d > 1e-5 * max(1.0, abs(s)):
            continue
        if any(abs(b.kappa - kap) <= 1e-9 * kap and abs(b.omega - w) <= 1e-7 * max(1.0, w) for b in out):
            continue
        out.append(Boundary(kappa=kap, omega=float(w), pole=s))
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
    num, den = loop.polynomials()
    stable = _is_stable(loop)
    enc = nyquist_curve(loop).encirclements
    p_un = _unstable_open_loop_poles(loop)
    if not stable:
        return Margins(stable=False, open_loop_unstable_poles=p_un, encirclements=enc)
    lower, upper = _stable_interval(loop, stability_boundaries(loop))
    grid = frequency_grid(loop)
    # gain crossovers, phase and delay margins
    wc = np.array([w for w in _candidate_frequencies(loop, "gain", grid) if w > 0])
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
        s = _point(loop, w)
        return np.abs(np.polyval(den, s) / np.polyval(den + num, s))

    def T(w: np.ndarray) -> np.ndarray:
        s = _point(loop, w)
        return np.abs(np.polyval(num, s) / np.polyval(den + num, s))

    def SmT(w: np.ndarray) -> np.ndarray:
        s = _point(loop, w)
        return np.abs(np.polyval(den - num, s) / np.polyval(den + num, s))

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
    poles = np.linalg.eigvals(loop.A)
    grid = frequency_grid(loop, n)
    if loop.discrete:
        wn = math.pi / loop.dt
        on = [float(abs(np.angle(p))) for p in poles if abs(abs(p) - 1.0) < 1e-9]
    else:
        wn = float(grid[-1]) * 10.0
        on = [float(abs(p.imag)) for p in poles if abs(p.real) < 1e-9 * max(1.0, abs(p))]
    on = sorted({round(x, 12) for x in on})
    if eps is None:
        eps = 1e-4 * _char_scale(loop) * (loop.dt if loop.discrete else 1.0)
    weps = eps / loop.dt if loop.discrete else eps  # indentation half-width, rad/s
    ws = np.unique(np.concatenate([grid, np.linspace(0.0, wn, n)]))
    ws = ws[(ws >= 0) & (ws <= wn)]
    arc = np.linspace(-math.pi / 2, math.pi / 2, 201)
    half = arc.size // 2

    def axis(w: np.ndarray) -> np.ndarray:
        return np.exp(1j * w * loop.dt) if loop.discrete else 1j * w

    def indent(w: float, phis: np.ndarray) -> np.ndarray:
        c = complex(axis(np.array(w)))
        if loop.discrete:
            return c + eps * c * np.exp(1j * phis)  # outside the unit circle around c
        return c + eps * np.exp(1j * phis)  # to the right of c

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
        if loop.discrete and p >= wn - 1e-12:  # pole at z = -1: quarter circle down to the real axis
            pieces.append(indent(p, arc[: half + 1]))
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
        contour = np.concatenate([neg, pos])
        omega = np.concatenate([neg_om, pos_om])
    else:
        big = abs(pos[-1]) * np.exp(1j * np.linspace(math.pi / 2, -math.pi / 2, 401))
        contour = np.concatenate([neg, pos, big[1:]])
        omega = np.concatenate([neg_om, pos_om, np.full(big.size - 1, np.nan)])
    num, den = loop.polynomials()
    vals = np.polyval(num, contour) / np.polyval(den, contour)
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
    poles = closed_loop_poles(loop)
    if loop.discrete:
        ps = np.array([np.log(complex(z)) / loop.dt for z in poles if abs(z) > 1e-12], dtype=complex)
    else:
        ps = np.asarray(poles)
    return LoopAnalysis(loop=loop, margins=margins(loop), poles=poles, poles_s=_ro(ps, complex))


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
        The eigenvalues with ``|Re| <= tol`` (zero to first order).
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


def _cascade_speed(config: Any) -> tuple[float, float, str]:
    """(speed m/s, heading rad, where they come from) of the line to linearise about."""
    v0 = float(config.analysis.v0)
    lines = [s for s in config.scenarios if s.reference == "line"]
    heading = float(lines[0].opt("heading")) if lines else 0.0
    if v0 != 0.0:
        return v0, heading, "analysis.v0"
    if lines:
        return float(lines[0].opt("speed")), heading, f"scenario {lines[0].name!r}"
    return 1.0, heading, "default: analysis.v0 = 0 and no line scenario"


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
    v_r, th_r, source = _cascade_speed(config)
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
    scale = max(1.0, float(np.max(np.abs(ev))))
    tol = max(1e-4, 100 * step) * scale
    marginal = np.abs(ev.real) <= tol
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
