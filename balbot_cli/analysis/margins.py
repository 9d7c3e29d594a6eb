"""Stability margins of a loop: gain (upper and lower), phase, delay, disk; peak |S|, |T|.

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
  ``tau_i = ((arg L(j w_i) + pi) mod 2 pi) / w_i``, minimised over all crossovers; for
  a sampled loop the exact critical extra delay of the rebuilt loop
  (:func:`critical_delay`: a fraction of a sample changes the sampled loop, not only
  its phase).
* symmetric disk margin (skew 0): ``alpha = 2 / sup |S - T|``; peak ``|S|`` and ``|T|``:
  suprema over a dense fixed frequency grid, refined by a bounded scalar search.
* Nyquist encirclements of -1, counted numerically from the curve along the Nyquist
  contour (indented to the right around imaginary-axis poles, or outside around
  unit-circle poles for sampled loops): for a stable closed loop they equal the number
  of unstable open-loop poles.
* stability: every closed-loop decay rate (``-Re s``, or ``(1 - |z|) / Ts``) must exceed
  1e-9 x the loop's frequency scale (geometric mean of its pole magnitudes), so that a
  loop as slow as ``L = 1e-9 / s`` is judged on its own scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .frequency import (
    _axis_p,
    _candidate_frequencies,
    _loop_at,
    _p_zeros,
    _point,
    _sens,
    frequency_grid,
    frequency_response,
)
from .kernel import (
    Loop,
    _char_scale,
    _is_stable,
    _p_eig,
    _pform,
    _ro,
    _s_equiv,
    _sorted_poles,
    _unstable_open_loop_poles,
)
from .nyquist import nyquist_curve

__all__ = ["Boundary", "LoopAnalysis", "Margins", "analyze_loop", "critical_delay", "margins", "stability_boundaries"]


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
    point of the boundary. Computed once per loop (the margins and the root locus share
    them).
    """
    c = loop._cache
    if "boundaries" not in c:
        c["boundaries"] = _stability_boundaries(loop)
    bounds: tuple[Boundary, ...] = c["boundaries"]
    return bounds


def _stability_boundaries(loop: Loop) -> tuple[Boundary, ...]:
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


def _sup(
    f: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, limit_inf: float | None, values: np.ndarray
) -> tuple[float, float]:
    """Supremum of ``f`` over ``[0, grid[-1]]`` (plus an optional limit at w -> inf).

    Dense grid (with w = 0; ``values`` is ``f`` there) then a bounded scalar search
    around the best grid point. Returns ``(value, where)``; ``where = inf`` when the
    limit at infinity is larger.
    """
    from scipy.optimize import minimize_scalar

    g = np.concatenate([[0.0], np.asarray(grid)])
    v = values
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
        if loop.discrete and loop.rebuild is not None:
            dm, wc_dm = critical_delay(loop, wc)

    def S(w: np.ndarray) -> np.ndarray:
        mag: np.ndarray = np.abs(_sens(frequency_response(loop, w))[0])
        return mag

    def T(w: np.ndarray) -> np.ndarray:
        mag: np.ndarray = np.abs(_sens(frequency_response(loop, w))[1])
        return mag

    def SmT(w: np.ndarray) -> np.ndarray:
        s_, t_ = _sens(frequency_response(loop, w))
        mag: np.ndarray = np.abs(s_ - t_)
        return mag

    inf_limit = None if loop.discrete else 1.0  # strictly proper: S -> 1, T -> 0, S - T -> 1
    s_g, t_g = _sens(frequency_response(loop, np.concatenate([[0.0], np.asarray(grid)])))  # L once for all three
    s_pk, s_w = _sup(S, grid, inf_limit, np.abs(s_g))
    t_pk, t_w = _sup(T, grid, None if loop.discrete else 0.0, np.abs(t_g))
    d_pk, _ = _sup(SmT, grid, inf_limit, np.abs(s_g - t_g))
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


_DELAY_STEPS = 8  # fractions of a sample scanned for the critical delay


def critical_delay(loop: Loop, crossovers: np.ndarray) -> tuple[float, float]:
    """The exact delay margin of a sampled loop: the smallest extra plant-input delay that
    destabilises it, s, and the frequency of the boundary pole there, rad/s.

    ``L(e^{j w Ts}) e^{-j w tau} = -1`` alone (the phase at the gain crossovers) is exact
    only for a whole number of samples: a fraction f of a sample changes the sampled loop
    itself (the modified z-transform), not just its phase. Write the extra delay as
    ``tau = m Ts + f`` (0 <= f < Ts). The loop with the delay ``delay + f``
    (:attr:`~.kernel.Loop.rebuild`), ``L_f``, gets m more samples as the exact factor
    ``z^-m``, so a closed-loop pole reaches the unit circle exactly where, at a gain
    crossover ``w_i(f)`` of ``L_f``, the phase still to lose, ``g_i(f) = (arg L_f(w_i) +
    pi) / w_i`` (continuous in f: the argument is unwrapped along f from its value in
    ``[-pi, pi)`` at f = 0), equals ``m Ts``. The critical delay is the smallest
    ``f + m Ts`` with ``g_i(f) = m Ts``: each crossover of the nominal loop is followed
    over eight fractions of a sample, and each root the scan brackets is refined by
    ``brentq`` (to 1e-12 Ts). Only fractions of a sample are rebuilt, so a delay margin of
    many samples costs no more than one of a few.
    """
    from scipy.optimize import brentq

    rebuild = loop.rebuild
    assert rebuild is not None and loop.dt is not None
    Ts, d0 = loop.dt, loop.delay
    wn = math.pi / Ts
    cache: dict[float, Loop] = {0.0: loop}

    def at(f: float) -> Loop:
        if f not in cache:
            cache[f] = rebuild(d0 + f)
        return cache[f]

    def follow(lp: Loop, w0: float) -> float:
        """The gain crossover of ``lp`` next to w0 (rad/s), ``nan`` if it has gone."""

        def lnL(w: float) -> float:
            return float(np.log(np.abs(frequency_response(lp, w))))

        if abs(lnL(w0)) < 1e-13:
            return w0
        for d in (1e-4, 1e-3, 1e-2, 0.1, 0.3):
            a, b = w0 * (1.0 - d), min(w0 * (1.0 + d), wn * (1.0 - 1e-12))
            if a < b and lnL(a) * lnL(b) < 0:
                return float(brentq(lnL, a, b, xtol=1e-15 * w0, rtol=1e-15))
        return math.nan

    def branch(f: float, w0: float, phi0: float) -> tuple[float, float, float]:
        """``(g, w, phi)`` at f of the crossover last seen at (w0, phi0) (phi unwrapped)."""
        lp = at(f)
        w = follow(lp, w0)
        if not math.isfinite(w):
            return math.nan, math.nan, math.nan
        a = float(np.angle(frequency_response(lp, w)))
        phi = phi0 + (a - phi0 + math.pi) % (2 * math.pi) - math.pi
        return (phi + math.pi) / w, w, phi

    fs = [k * Ts / _DELAY_STEPS for k in range(_DELAY_STEPS + 1)]
    best = (math.inf, math.nan)
    for wc in np.asarray(crossovers, dtype=float):
        a0 = float(np.angle(frequency_response(loop, wc)))
        phi = a0 if a0 + math.pi >= 0.0 else a0 + 2 * math.pi  # (phi + pi) in [0, 2 pi)
        pts = [((phi + math.pi) / wc, wc, phi)]
        for f in fs[1:]:
            nxt = branch(f, pts[-1][1], pts[-1][2])
            if not math.isfinite(nxt[0]):
                break
            pts.append(nxt)
        for k in range(len(pts) - 1):
            (ga, wa, pa), (gb, _, _) = pts[k], pts[k + 1]
            fa, fb = fs[k], fs[k + 1]
            for m in range(max(0, math.ceil(min(ga, gb) / Ts - 1e-9)), math.floor(max(ga, gb) / Ts + 1e-9) + 1):
                ha, hb = ga - m * Ts, gb - m * Ts
                if ha * hb > 0 or fa + m * Ts >= best[0]:
                    continue

                def h(f: float, m: int = m, wa: float = wa, pa: float = pa) -> float:
                    return branch(f, wa, pa)[0] - m * Ts

                f0 = fa if ha == 0.0 else float(brentq(h, fa, fb, xtol=1e-12 * Ts, rtol=1e-15))
                if f0 + m * Ts < best[0]:
                    best = (f0 + m * Ts, branch(f0, wa, pa)[1])
    if math.isfinite(best[0]):
        return best
    # no crossing within a sample of any crossover (one that vanished): the phase estimate
    taus = [float(np.mod(np.angle(frequency_response(loop, w)) + math.pi, 2 * math.pi)) / w for w in crossovers]
    j = int(np.argmin(taus))
    return taus[j], float(crossovers[j])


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
