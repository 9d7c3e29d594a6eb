"""The Nyquist curve of a loop, and its encirclements of -1 counted from the curve."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frequency import _axis_p, _loop_at, _point, frequency_grid
from .kernel import STAB_TOL, Loop, _char_scale, _p_eig, _rate, _ro, _s_equiv, _z_of_p

__all__ = ["NyquistCurve", "nyquist_curve"]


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
    tol = STAB_TOL * scale
    if loop.dt is not None:  # sampled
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
        eps = 1e-4 * scale * (loop.dt if loop.dt is not None else 1.0)
    weps = eps / loop.dt if loop.dt is not None else eps  # indentation radius in p (rad/s)
    ws = np.unique(np.concatenate([grid, np.linspace(0.0, wn, n)]))
    ws = ws[(ws >= 0) & (ws <= wn)]
    arc = np.linspace(-math.pi / 2, math.pi / 2, 201)
    half = arc.size // 2

    def axis(w: np.ndarray) -> np.ndarray:
        return _axis_p(loop, w)

    def indent(w: float, phis: np.ndarray) -> np.ndarray:
        c = complex(axis(np.array(w)))
        if loop.discrete:  # z = zc (1 + eps e^{j phi}): outside the unit circle around zc
            return np.asarray(c + complex(_point(loop, w)) * weps * np.exp(1j * phis))
        return np.asarray(c + weps * np.exp(1j * phis))  # to the right of c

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
