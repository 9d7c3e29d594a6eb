"""Frequency responses of a loop and the frequencies where it crosses |L| = 1 or the real axis.

L is always evaluated from the state space, by solving ``(pI - A) x = B`` at each
frequency (p = s, or the delta operator of a sampled loop), never from characteristic
polynomials: those of a sampled loop have all their roots near z = 1 at a short sample
time, and their coefficients do not determine the roots (nor L) to any useful
precision. Polynomial conditions give candidate crossovers only; each is refined and
checked on the state-space value.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .kernel import Loop, _char_scale, _p_eig, _pform, _ro, _s_equiv

__all__ = ["frequency_grid", "frequency_response"]

_GAIN_TOL = 1e-6  # a gain crossover is kept only where | |L| - 1 | < tol (L from the state space)
_PHASE_TOL = 1e-6  # a phase crossover is kept only where |Im L| < tol |L| (L from the state space)
_LOW_FREQ = 1e-9  # crossovers below this x the frequency scale are round-off, dropped


def _point(loop: Loop, w: np.ndarray | float) -> np.ndarray:
    """The complex frequency variable at w rad/s: ``j w`` or ``exp(j w Ts)``."""
    w = np.asarray(w, dtype=float)
    return np.asarray(np.exp(1j * w * loop.dt) if loop.dt is not None else 1j * w)  # sampled / continuous


def _axis_p(loop: Loop, w: np.ndarray | float) -> np.ndarray:
    """p on the stability boundary at w rad/s: ``j w``, or ``(exp(j w Ts) - 1) / Ts`` exactly."""
    w = np.asarray(w, dtype=float)
    if not loop.discrete:
        return np.asarray(1j * w)
    th = w * loop.dt
    return np.asarray((-2.0 * np.sin(0.5 * th) ** 2 + 1j * np.sin(th)) / loop.dt)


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
            rhs = np.asarray(sum(g[None, :] * z[:, None] ** (-lag) for lag, g in plant[2]))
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
        except np.linalg.LinAlgError:  # an exact pole in this block
            x, ok = _solve_masked(M, b, p[i : i + step], A)
            # the digits of ``np.linalg.solve(M[k], b[k])[:, 0] @ c`` point by point
            # (``vecdot(conj(x), c)`` is that dot product row by row)
            out[i : i + step] = np.where(ok, np.vecdot(np.conj(x), c), complex(math.inf, 0.0))
    return out.reshape(shape)


def _solve_masked(M: np.ndarray, b: np.ndarray, p: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve a stack ``M x = b``, ``M = p I - A``, that contains exactly singular matrices.

    Returns ``(x, ok)``: ``x[k]`` (shape (n,)) solves ``M[k] x = b[k]`` wherever
    ``ok[k]``; ``ok[k]`` is False (and ``x[k] = 0``) where LAPACK finds ``M[k]``
    singular. The points p near an eigenvalue of A are solved apart from the others;
    a stack that still fails is bisected until its singular matrices are isolated, so
    a block with a pole costs a few batched solves instead of one per point. Each
    matrix is factorised on its own either way: ``x`` has the digits of single solves.
    """
    x = np.zeros(b.shape[:-1], dtype=complex)
    ok = np.zeros(M.shape[0], dtype=bool)
    near = np.zeros(M.shape[0], dtype=bool)
    for lam in np.linalg.eigvals(A):
        near |= np.abs(p - lam) <= 1e-6 * (1.0 + abs(lam))
    todo = [np.nonzero(near)[0], np.nonzero(~near)[0]]
    while todo:
        idx = todo.pop()
        if idx.size == 0:
            continue
        try:
            x[idx] = np.linalg.solve(M[idx], b[idx])[..., 0]
            ok[idx] = True
        except np.linalg.LinAlgError:
            if idx.size > 1:
                todo += [idx[idx.size // 2 :], idx[: idx.size // 2]]
    return x, ok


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
    frequency ``pi / Ts``, plus a linear grid near it. Read-only; computed once per loop
    and ``n`` (the margins, the Nyquist curve and the boundaries share it).
    """
    c = loop._cache
    key = f"grid{n}"
    if key not in c:
        c[key] = _frequency_grid(loop, n)
    grid: np.ndarray = c[key]
    return grid


def _frequency_grid(loop: Loop, n: int) -> np.ndarray:
    roots = _s_equiv(loop, np.concatenate([_p_eig(loop, 0.0), _p_eig(loop, 1.0), _p_zeros(loop)]))
    mags = np.abs(roots)
    mags = mags[np.isfinite(mags)]
    if mags.size and mags.max() > 0:
        mags = mags[mags > 1e-12 * mags.max()]
    lo, hi = (float(mags.min()), float(mags.max())) if mags.size else (1.0, 1.0)
    if loop.dt is not None:  # sampled
        wn = math.pi / loop.dt
        lo = min(lo / 300.0, wn * 1e-4)
        g = np.concatenate([np.logspace(np.log10(lo), np.log10(wn), n), np.linspace(wn / 2, wn, n // 4)])
        return _ro(np.unique(g[g <= wn]))
    return _ro(np.logspace(np.log10(lo / 300.0), np.log10(hi * 300.0), n))


def _jw_poly(coeffs: np.ndarray, w0: float) -> np.ndarray:
    """Lowest-first complex coefficients of ``p(j w0 x)`` as a polynomial in x."""
    low = np.asarray(coeffs, dtype=float)[::-1]
    k = np.arange(low.size)
    coef: np.ndarray = low * (1j * w0) ** k
    return coef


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
    return np.asarray(np.real(r[keep]))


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
    return np.asarray(r[r >= 0])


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
        w: np.ndarray = 2.0 * np.arctan(nu) / Ts
        return w


def _crossing_function(loop: Loop, kind: str) -> Callable[[np.ndarray], np.ndarray]:
    """``ln|L|`` (``gain``: zero at |L| = 1) or ``Im L / |L|`` (``phase``: zero where L is real)."""

    def gain(w: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            lnL: np.ndarray = np.log(np.abs(frequency_response(loop, w)))
            return lnL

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
    wmax = math.pi / loop.dt if loop.dt is not None else math.inf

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
