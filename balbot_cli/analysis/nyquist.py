"""The Nyquist curve of a loop, and its encirclements of -1 counted from the curve.

The contour and the count of unstable open-loop poles share one classification of the
open-loop poles (:func:`~.kernel._on_boundary`): the contour goes around exactly the
poles on the stability boundary (to their right, or outside the unit circle), so the
winding number of ``1 + L`` along it is ``P - Z`` with P the count that
:class:`~.margins.Margins` reports and Z the closed-loop poles on the unstable side. Three
things make that hold numerically, not only in principle:

* boundary poles closer together than two indentation radii share one indentation (an
  integrator chain ``1/s^m`` is one pole of order m, however an eigenvalue solver
  splits it), and a cluster within a radius of the real axis is indented around the
  axis point itself (s = 0 or z = +-1);
* the indentation radius is kept below a quarter of the distance from each boundary
  pole to every other open- and closed-loop pole, so none of those lies inside it;
* the frequency grid is refined next to every pole and zero of ``1 + L`` near the
  boundary, and every step of the curve is bisected until ``arg(1 + L)`` changes by
  less than 30 degrees, so that no winding is lost between two samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from .frequency import _axis_p, _loop_at, _point, frequency_grid
from .kernel import Loop, _char_scale, _on_boundary, _p_eig, _ro, _s_equiv, _z_of_p

__all__ = ["NyquistCurve", "nyquist_curve"]

_MAX_STEP = math.pi / 6  # largest change of arg(1 + L) between two samples of the curve
_MAX_BISECT = 40  # bisections of one step at most (a step of the grid / 2^40)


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


Piece = tuple[Callable[[np.ndarray], np.ndarray], np.ndarray, tuple[float, float] | None]
"""One piece of the contour: ``p(t)`` for t in [0, 1], its first samples t, and the
frequencies (rad/s) of its ends for a piece of the boundary (``None``: an arc)."""


def _clusters(freqs: list[float], weps: float, wn: float, discrete: bool) -> list[tuple[float, float]]:
    """Indentations ``(centre, radius)`` in rad/s around the boundary poles' frequencies (>= 0).

    Frequencies closer than ``2 weps`` are merged; an indentation that would reach the
    real axis (w = 0, or w = pi/Ts for a sampled loop) is centred on it.
    """
    out: list[tuple[float, float]] = []
    for f in sorted(freqs):
        if out and f - (out[-1][0] + out[-1][1]) <= weps:
            lo = out[-1][0] - out[-1][1] + weps
            out[-1] = (0.5 * (lo + f), 0.5 * (f - lo) + weps)
        else:
            out.append((f, weps))
    fixed: list[tuple[float, float]] = []
    for c, r in out:
        if c - r <= 0.5 * weps:  # around s = 0 / z = 1
            c, r = 0.0, c + r
        if discrete and c + r >= wn - 0.5 * weps:  # around z = -1
            c, r = wn, wn - c + r
        fixed.append((c, r))
    return fixed


def nyquist_curve(loop: Loop, n: int = 4000, eps: float | None = None) -> NyquistCurve:
    """Nyquist curve and its encirclements of -1, counted from the curve.

    The contour runs along the imaginary axis (the unit circle) in the direction of
    increasing frequency, from -w_max to +w_max (-pi/Ts to pi/Ts), with small
    semicircles (radius ``eps``, less where other poles are close, more around a cluster
    of boundary poles) around the loop's poles on the boundary: to their right
    (continuous) or outside (sampled), so those poles count as stable, and for a
    continuous loop is closed by a large arc through the right half plane. The winding
    number of ``1 + L`` along it, ccw positive, is ``P - Z`` (open-loop unstable poles
    minus closed-loop unstable poles). See the module notes for what keeps the count
    exact.
    """
    poles = _p_eig(loop, 0.0)
    grid = frequency_grid(loop, n)
    scale = _char_scale(loop)
    wn = math.pi / loop.dt if loop.dt is not None else float(grid[-1]) * 10.0
    on = _on_boundary(loop)
    sp = _s_equiv(loop, poles)
    closed = _p_eig(loop, 1.0)
    if eps is None:
        eps = 1e-4 * scale * (loop.dt if loop.dt is not None else 1.0)
    weps = eps / loop.dt if loop.dt is not None else eps  # indentation radius in p (rad/s)
    others = np.concatenate([poles[~on], closed])
    bound = poles[on]
    if bound.size and others.size:
        gap = np.abs(others[:, None] - bound[None, :])
        gap = gap[gap > 1e-9 * scale]  # a closed-loop pole on an open-loop one: not resolvable
        if gap.size:
            weps = min(weps, 0.25 * float(gap.min()))
    freqs = [float(abs(v.imag)) for v in sp[on] if abs(v.imag) <= wn * (1 + 1e-12)]
    cuts = _clusters(freqs, weps, wn, loop.discrete)
    # the grid, refined next to every pole and closed-loop pole near the boundary
    extra = [np.linspace(0.0, wn, n)]
    for v in _s_equiv(loop, np.concatenate([poles, closed])):
        if np.isfinite(v) and abs(v.real) < 0.1 * max(abs(v.imag), scale):
            extra.append(abs(v.imag) + abs(v.real) * np.linspace(-8.0, 8.0, 33))
    ws = np.unique(np.concatenate([grid, *extra]))
    ws = ws[(ws >= 0) & (ws <= wn)]

    def axis_piece(a: float, b: float) -> Piece:
        inner = ws[(ws > a) & (ws < b)]
        t = np.concatenate([[0.0], (inner - a) / (b - a), [1.0]])
        return (lambda t: _axis_p(loop, a + t * (b - a))), t, (a, b)

    def arc_piece(c: float, r: float, phi0: float, phi1: float, m: int) -> Piece:
        centre = complex(_axis_p(loop, np.array(c)))
        rot = complex(_point(loop, c)) if loop.discrete else 1.0  # outward normal of the unit circle

        def f(t: np.ndarray) -> np.ndarray:
            return cast(np.ndarray, centre + rot * r * np.exp(1j * (phi0 + t * (phi1 - phi0))))

        return f, np.linspace(0.0, 1.0, m), None

    half = math.pi / 2
    pieces: list[Piece] = []
    start = 0.0
    for c, r in cuts:
        if c == 0.0:
            pieces.append(arc_piece(0.0, r, 0.0, half, 101))  # from the real axis up
            start = r
            continue
        if loop.discrete and c >= wn:
            if c - r > start:
                pieces.append(axis_piece(start, c - r))
            pieces.append(arc_piece(wn, r, -half, 0.0, 101))  # down to the real axis at z = -1
            start = math.inf
            break
        if c - r > start:
            pieces.append(axis_piece(start, c - r))
        pieces.append(arc_piece(c, r, -half, half, 201))
        start = c + r
    if start < wn:
        pieces.append(axis_piece(start, wn))
    if not loop.discrete:
        pieces.append(arc_piece(0.0, wn, half, -half, 401))  # the large arc, through +wn
    pos: list[np.ndarray] = []
    pos_om: list[np.ndarray] = []
    pos_val: list[np.ndarray] = []
    arc_p = arc_val = np.zeros(0, complex)
    for k, (f, t, ends) in enumerate(pieces):
        t, vals = _refine(loop, f, t)
        p = f(t)
        if not loop.discrete and k == len(pieces) - 1:
            arc_p, arc_val = p, vals
            continue
        pos.append(p)
        pos_val.append(vals)
        if ends is not None:
            pos_om.append(ends[0] + t * (ends[1] - ends[0]))
        else:
            pos_om.append(np.full(t.size, np.nan))
    P = np.concatenate(pos)
    V = np.concatenate(pos_val)
    W = np.concatenate(pos_om)
    path = np.concatenate([np.conj(P[::-1]), P, arc_p[1:]])
    vals = np.concatenate([np.conj(V[::-1]), V, arc_val[1:]])
    omega = np.concatenate([-W[::-1], W, np.full(max(arc_p.size - 1, 0), np.nan)])
    one = np.concatenate([1.0 + vals, [1.0 + vals[0]]])
    turns = _winding(one)
    return NyquistCurve(
        contour=_ro(_z_of_p(loop, path), complex),
        values=_ro(vals, complex),
        omega=_ro(omega),
        encirclements=round(turns),
    )


def _winding(one: np.ndarray) -> float:
    """Turns of a closed curve (its last point equal to its first) around 0, ccw positive."""
    with np.errstate(invalid="ignore"):
        d = np.angle(one[1:] / one[:-1])
    return float(np.sum(d[np.isfinite(d)])) / (2.0 * math.pi)


def _refine(loop: Loop, f: Callable[[np.ndarray], np.ndarray], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bisect the steps of a piece until ``arg(1 + L)`` changes by less than ``_MAX_STEP``."""
    vals = _loop_at(loop, f(t))
    for _ in range(_MAX_BISECT):
        one = 1.0 + vals
        with np.errstate(invalid="ignore"):
            d = np.abs(np.angle(one[1:] / one[:-1]))
        big = np.nonzero(~(d < _MAX_STEP))[0]
        big = big[t[big + 1] - t[big] > 1e-15 * max(1.0, float(t[-1]))]
        if big.size == 0:
            break
        mid = 0.5 * (t[big] + t[big + 1])
        t = np.concatenate([t, mid])
        order = np.argsort(t, kind="stable")
        vals = np.concatenate([vals, _loop_at(loop, f(mid))])[order]
        t = t[order]
    return t, vals
