"""Margins of the tilt/velocity loop for many robots at once (the ``balbot robust`` sweep).

The same definitions as :func:`balbot_cli.analysis.margins.margins`, specialised to the
continuous 3-state loop of :func:`~balbot_cli.analysis.loops.tilt_loop`
(``L = K (sI - A)^-1 B``) so that a thousand robots cost a fraction of a second instead
of the exact analysis' second each:

* ``D(s) = det(sI - A)`` and ``Dcl(s) = det(sI - A + B K)`` in closed form (trace,
  principal minors, determinant); by the matrix determinant lemma ``1 + L = Dcl / D``,
  so ``L = N / D`` with ``N = Dcl - D`` (degree <= 2);
* gain crossovers ``|L(jw)| = 1``: the positive real roots in ``x = w^2`` of the cubic
  ``|D(jw)|^2 - |N(jw)|^2``, each polished by Newton steps on ``ln |L|``; phase margin
  ``min |wrap(arg L + 180 deg)|``, delay margin ``min ((arg L + pi) mod 2 pi) / w``;
* stability boundaries in the loop-gain scale kappa: ``Im(N conj D) = 0`` is ``w = 0`` or
  a quadratic in ``x``; ``kappa = -1 / L`` where real and positive; the stable kappa
  interval containing 1 is found by the Hurwitz test of ``D + kappa N`` between
  neighbouring boundaries (upper and lower gain margin);
* peak |S|, |T| and the disk margin ``2 / sup |S - T|``: on the exact analysis' grid
  (4000 log-spaced points from 1/300 of the smallest to 300 x the largest pole/zero
  magnitude, plus w = 0), refined by golden-section search between the neighbours of
  the best grid point, with the limits at w -> infinity (|S|, |S - T| -> 1), all
  samples in one array operation.

A test checks every figure against the exact analysis on random robots.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..controller import InnerGains
from ..model import RobotParams, linearize
from .kernel import STAB_TOL

__all__ = ["BatchMargins", "tilt_margins_batch"]

RowFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``f(rows, w)``: a frequency function of the loops ``rows`` at frequencies ``w`` (rad/s)."""

GRID_POINTS = 4000
"""Points of the frequency grid (as :func:`~balbot_cli.analysis.frequency.frequency_grid`)."""

FIELDS = (
    "gain_margin_db",
    "phase_crossover_rad_s",
    "gain_margin_lower_db",
    "phase_crossover_lower_rad_s",
    "phase_margin_deg",
    "gain_crossover_rad_s",
    "delay_margin_s",
    "disk_margin",
    "peak_sensitivity_db",
    "peak_complementary_db",
)
"""Figures of :class:`BatchMargins` (names of :class:`~balbot_cli.analysis.Margins`)."""


@dataclass(frozen=True, kw_only=True)
class BatchMargins:
    """Tilt-loop margins of many robots (``nan`` where a margin does not exist).

    Attributes
    ----------
    stable : numpy.ndarray of bool, shape (n,)
        Closed loop (kappa = 1) stable.
    poles : numpy.ndarray of complex, shape (n, 3)
        Closed-loop poles, 1/s, sorted by real part then imaginary part.
    values : numpy.ndarray, shape (n, len(FIELDS))
        The figures of :data:`FIELDS` (dB, rad/s, degrees, s), ``nan`` for ``None``
        (and all ``nan`` for an unstable loop, as the exact analysis gives ``None``).
    """

    stable: np.ndarray
    poles: np.ndarray
    values: np.ndarray

    def row(self, i: int) -> dict[str, float | bool | None]:
        """Sample ``i`` as a dict keyed like :class:`~balbot_cli.analysis.Margins` (``None`` for nan)."""
        out: dict[str, float | bool | None] = {"stable": bool(self.stable[i])}
        for name, v in zip(FIELDS, self.values[i].tolist(), strict=True):
            out[name] = None if math.isnan(v) else float(v)
        return out


def _charpoly(M: np.ndarray) -> np.ndarray:
    """Coefficients ``(c2, c1, c0)`` of ``det(sI - M) = s^3 + c2 s^2 + c1 s + c0`` for each 3x3 matrix."""
    tr = np.trace(M, axis1=1, axis2=2)
    m2 = (
        M[:, 0, 0] * M[:, 1, 1]
        - M[:, 0, 1] * M[:, 1, 0]
        + M[:, 0, 0] * M[:, 2, 2]
        - M[:, 0, 2] * M[:, 2, 0]
        + M[:, 1, 1] * M[:, 2, 2]
        - M[:, 1, 2] * M[:, 2, 1]
    )
    return np.stack([-tr, m2, -np.linalg.det(M)], axis=1)


def _parts(c: np.ndarray, w: np.ndarray, monic: bool) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts of ``p(jw)`` for rows ``(c2, c1, c0)``: the monic cubic
    ``s^3 + c2 s^2 + c1 s + c0`` or the quadratic ``c2 s^2 + c1 s + c0`` (real arithmetic)."""
    shape = (-1,) + (1,) * (w.ndim - 1)
    c2, c1, c0 = (c[:, k].reshape(shape) for k in range(3))
    x = w * w
    re = c0 - c2 * x
    im = w * (c1 - x) if monic else c1 * w
    return re, im


def _hurwitz(d: np.ndarray, n: np.ndarray, kappa: float) -> bool:
    c2, c1, c0 = d + kappa * n
    return bool(c2 > 0 and c1 > 0 and c0 > 0 and c2 * c1 > c0)


def _golden_max(
    f: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray, iters: int = 80
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised golden-section search for the maximum of ``f`` on ``[lo, hi]`` (per row)."""
    r = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    x1 = b - r * (b - a)
    x2 = a + r * (b - a)
    f1, f2 = f(x1), f(x2)
    for _ in range(iters):
        left = f1 >= f2  # the maximum lies in [a, x2]
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        x2n = np.where(left, x1, a + r * (b - a))
        x1n = np.where(left, b - r * (b - a), x2)
        f2n = np.where(left, f1, np.nan)
        f1n = np.where(left, np.nan, f2)
        x1, x2 = x1n, x2n
        need1, need2 = np.isnan(f1n), np.isnan(f2n)
        f1 = np.where(need1, f(x1), f1n)
        f2 = np.where(need2, f(x2), f2n)
    x = np.where(f1 >= f2, x1, x2)
    return x, np.maximum(f1, f2)


def _sup(f: RowFunction, g: np.ndarray, v: np.ndarray, limit_inf: float | None) -> np.ndarray:
    """Per-row supremum of ``f(rows, w)`` over ``[0, grid]`` (as the exact analysis' ``_sup``).

    ``g`` is the grid with w = 0 first, ``v = f(rows, g)`` its values (computed once by the caller).
    """
    n = g.shape[0]
    i = np.argmax(v, axis=1)
    rows = np.arange(n)
    best = v[rows, i]
    inner = (i > 0) & (i < g.shape[1] - 1)
    if inner.any():
        r_in = rows[inner]
        lo = g[r_in, i[inner] - 1]
        hi = g[r_in, i[inner] + 1]
        _, fx = _golden_max(lambda w: f(r_in, w), lo, hi)
        best[inner] = np.maximum(best[inner], fx)
    if limit_inf is not None:
        best = np.where(limit_inf >= best * (1 - 1e-9), limit_inf, best)
    return np.asarray(best)


def tilt_margins_batch(robots: Sequence[RobotParams], gains: InnerGains) -> BatchMargins:
    """Tilt/velocity-loop margins of each robot with the same gains (see the module notes).

    Parameters
    ----------
    robots : sequence of RobotParams
        The robots.
    gains : InnerGains
        k10, k11, k20 of eq. (32) (N m/rad, N m s/rad, N m s/m).
    """
    nr = len(robots)
    K = gains.as_array()
    A = np.empty((nr, 3, 3))
    B = np.empty((nr, 3))
    for i, robot in enumerate(robots):
        a, b = linearize(robot)
        A[i], B[i] = a, b[:, 0]
    Acl = A - B[:, :, None] * K[None, None, :]
    d = _charpoly(A)
    dcl = _charpoly(Acl)
    nn = dcl - d  # N(s) = n2 s^2 + n1 s + n0
    poles_open = np.linalg.eigvals(A)
    poles = np.linalg.eigvals(Acl)
    order = np.lexsort((poles.imag, poles.real), axis=1)
    poles = np.take_along_axis(poles, order, axis=1)
    # zeros of L (roots of N): quadratic (or linear) per robot
    zeros = [np.roots(row[np.argmax(np.abs(row) > 0) :]) if np.any(row != 0) else np.zeros(0) for row in nn]
    values = np.full((nr, len(FIELDS)), np.nan)
    stable = np.zeros(nr, dtype=bool)
    grids = np.empty((nr, GRID_POINTS))
    for i in range(nr):
        mags = np.abs(np.concatenate([poles_open[i], poles[i]]))
        mags = mags[mags > 1e-12 * mags.max()] if mags.max() > 0 else mags
        scale = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
        stable[i] = float(np.max(poles[i].real)) < -STAB_TOL * scale
        allm = np.abs(np.concatenate([poles_open[i], poles[i], zeros[i]]))
        allm = allm[np.isfinite(allm)]
        allm = allm[allm > 1e-12 * allm.max()] if allm.size and allm.max() > 0 else allm
        lo, hi = (float(allm.min()), float(allm.max())) if allm.size else (1.0, 1.0)
        grids[i] = np.logspace(np.log10(lo / 300.0), np.log10(hi * 300.0), GRID_POINTS)
        if stable[i]:
            values[i, :7] = _crossings(d[i], nn[i], scale)

    def S(rows: np.ndarray, w: np.ndarray) -> np.ndarray:
        dr, di = _parts(d[rows], w, True)
        cr, ci = _parts(dcl[rows], w, True)
        return np.asarray(np.sqrt((dr * dr + di * di) / (cr * cr + ci * ci)))

    def T(rows: np.ndarray, w: np.ndarray) -> np.ndarray:
        nr_, ni = _parts(nn[rows], w, False)
        cr, ci = _parts(dcl[rows], w, True)
        return np.asarray(np.sqrt((nr_ * nr_ + ni * ni) / (cr * cr + ci * ci)))

    def SmT(rows: np.ndarray, w: np.ndarray) -> np.ndarray:
        dr, di = _parts(d[rows], w, True)
        nr_, ni = _parts(nn[rows], w, False)
        cr, ci = _parts(dcl[rows], w, True)
        er, ei = dr - nr_, di - ni
        return np.asarray(np.sqrt((er * er + ei * ei) / (cr * cr + ci * ci)))

    st = np.nonzero(stable)[0]
    if st.size:
        g = grids[st]

        def sub(fun: RowFunction) -> RowFunction:
            return lambda rows, w: fun(st[rows], w)

        g0 = np.concatenate([np.zeros((st.size, 1)), g], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            # |D|, |N|, |Dcl|, |D - N| on the grid once; S, T, S - T from them
            dr, di = _parts(d[st], g0, True)
            nr_, ni = _parts(nn[st], g0, False)
            cr, ci = _parts(dcl[st], g0, True)
            cl = cr * cr + ci * ci
            v_s = np.sqrt((dr * dr + di * di) / cl)
            v_t = np.sqrt((nr_ * nr_ + ni * ni) / cl)
            v_d = np.sqrt(((dr - nr_) ** 2 + (di - ni) ** 2) / cl)
            del dr, di, nr_, ni, cr, ci, cl
            s_pk = _sup(sub(S), g0, v_s, 1.0)
            t_pk = _sup(sub(T), g0, v_t, 0.0)
            d_pk = _sup(sub(SmT), g0, v_d, 1.0)
        values[st, 7] = 2.0 / d_pk
        values[st, 8] = 20.0 * np.log10(s_pk)
        values[st, 9] = np.where(t_pk > 0, 20.0 * np.log10(np.where(t_pk > 0, t_pk, 1.0)), np.nan)
    for a in (stable, poles, values):
        a.setflags(write=False)
    return BatchMargins(stable=stable, poles=poles, values=values)


def _crossings(d: np.ndarray, n: np.ndarray, scale: float) -> list[float]:
    """(gm_db, w_gm, gm_lower_db, w_gm_lower, pm_deg, w_pm, delay margin s) of one stable loop (nan: none)."""
    d2, d1, d0 = d
    n2, n1, n0 = n

    def Ljw(w: float) -> complex:
        s = 1j * w
        return complex((n2 * s * s + n1 * s + n0) / (s**3 + d2 * s * s + d1 * s + d0))

    nan = math.nan
    # --- stability boundaries in kappa
    cands = [0.0]
    q = np.array([-n2, n0 + n2 * d1 - n1 * d2, n1 * d0 - n0 * d1])
    if np.any(q != 0):
        lead = int(np.argmax(np.abs(q) > 0))
        for x in np.roots(q[lead:]):
            if abs(x.imag) <= 1e-9 * max(1.0, abs(x)) and x.real > 0:
                cands.append(math.sqrt(x.real))
    bounds: list[tuple[float, float]] = []
    for w in cands:
        Dw = complex((1j * w) ** 3 + d2 * (1j * w) ** 2 + d1 * (1j * w) + d0)
        Nw = complex(n2 * (1j * w) ** 2 + n1 * (1j * w) + n0)
        tol = 1e-12 * max(1.0, abs(w), scale) ** 3
        if abs(Dw) <= tol or abs(Nw) <= tol:
            continue  # a pole (kappa -> 0) or a zero (kappa -> inf) of L on the axis
        kap = -Dw / Nw
        if abs(kap.imag) > 1e-6 * abs(kap) or not (kap.real > 1e-12) or not math.isfinite(kap.real):
            continue
        bounds.append((float(kap.real), float(w)))
    ks = sorted({k for k, _ in bounds})
    upper = lower = None
    above = [k for k in ks if k > 1.0]
    for i, k in enumerate(above):
        nxt = above[i + 1] if i + 1 < len(above) else 10.0 * k
        if not _hurwitz(d, n, math.sqrt(k * nxt)):
            upper = min((b for b in bounds if b[0] == k), key=lambda b: b[1])
            break
    below = [k for k in ks if k < 1.0][::-1]
    for i, k in enumerate(below):
        nxt = below[i + 1] if i + 1 < len(below) else 0.1 * k
        if not _hurwitz(d, n, math.sqrt(k * nxt)):
            lower = min((b for b in bounds if b[0] == k), key=lambda b: b[1])
            break
    # --- gain crossovers |L| = 1: |D|^2 - |N|^2 = 0 in x = w^2
    pd = np.array([1.0, d2 * d2 - 2 * d1, d1 * d1 - 2 * d0 * d2, d0 * d0])
    pn = np.array([0.0, n2 * n2, n1 * n1 - 2 * n0 * n2, n0 * n0])
    wc = []
    for x in np.roots(pd - pn):
        if abs(x.imag) <= 1e-6 * max(1.0, abs(x)) and x.real > 0:
            w = math.sqrt(x.real)
            for _ in range(4):  # Newton on ln|L| (d ln|L| / d ln w by a central difference)
                h = 1e-6 * w
                f0 = math.log(abs(Ljw(w)))
                df = (math.log(abs(Ljw(w + h))) - math.log(abs(Ljw(w - h)))) / (2 * h)
                if df == 0:
                    break
                w = w - f0 / df
            if w > 1e-9 * scale and abs(abs(Ljw(w)) - 1.0) < 1e-6:
                wc.append(w)
    pm = w_pm = dm = nan
    if wc:
        Lc = np.array([Ljw(w) for w in wc])
        pms = np.degrees(np.angle(-Lc))
        j = int(np.argmin(np.abs(pms)))
        pm, w_pm = float(abs(pms[j])), float(wc[j])
        taus = np.mod(np.angle(Lc) + math.pi, 2 * math.pi) / np.array(wc)
        dm = float(np.min(taus))
    out = [
        20 * math.log10(upper[0]) if upper else nan,
        upper[1] if upper else nan,
        20 * math.log10(lower[0]) if lower else nan,
        lower[1] if lower else nan,
        pm,
        w_pm,
    ]
    out.append(dm)
    return out
