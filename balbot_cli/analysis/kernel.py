"""A single-input loop broken at a plant input, and the kernel every analysis uses.

Every single-input loop is stored as a :class:`Loop`: a state-space triple
``(A, B, C)`` whose loop transfer function ``L = C (sI - A)^-1 B`` is closed by
*negative* unity feedback, ``u = -L u``, i.e. the closed loop is ``A - B C``. Scaling
the loop gain by kappa gives the closed loop ``A - kappa B C``, whose characteristic
polynomial is exactly ``den + kappa num`` (``den = det(sI - A)``, ``num`` the numerator
of L), so root locus, Nyquist curve and gain margins all describe one object.


The helpers here work in one frequency variable p: p = s for a continuous loop, and
the delta operator p = (z - 1) / Ts for a sampled one (see :mod:`.sampled`), with the
loop ``L = C (p I - Ap)^-1 Bp``, ``Ap = (Ad - I) / Ts``, ``Bp = Bd / Ts``. Near z = 1
(a fast sample time) this keeps the digits that z and Ad lose, and as Ts -> 0 it tends
to the continuous loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Loop",
    "closed_loop_poles",
    "stability_tolerance",
]

STAB_TOL = 1e-9
"""Stable: every decay rate exceeds this x the loop's frequency scale (:func:`char_scale`)."""


def _ro(a: Any, dtype: Any = None) -> np.ndarray:
    """A read-only copy of ``a`` as a numpy array."""
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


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
    rebuild : callable or None
        ``rebuild(delay) -> Loop``: the same sampled loop with another plant-input delay
        (s), for the exact delay margin; ``None`` for a continuous loop.
    state_names : tuple of (str, str)
        ``(name, unit)`` of each state, when the builder knows them (the firmware loops);
        empty otherwise.
    """

    name: str
    description: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float | None = None
    delay: float = 0.0
    rebuild: Callable[[float], Loop] | None = field(default=None, compare=False, repr=False)
    state_names: tuple[tuple[str, str], ...] = field(default=(), compare=False, repr=False)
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
        Acl: np.ndarray = self.A - kappa * (self.B @ self.C)
        return Acl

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


def _pform(loop: Loop) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
    """``(Ap, Bp, C, plant)``: the loop in the frequency variable p (see above).

    ``plant`` is ``(Ax, Cx, taps)`` for a loop built by :func:`sampled_loop`: the plant's
    ``(Phi - I) / Ts``, the controller row and the input taps ``(lag, Gamma_lag / Ts)``,
    so that ``L = Cx (p I - Ax)^-1 sum_lag Gamma_lag / Ts z^-lag`` is solved on the plant's
    n states rather than on n + delay states. ``None`` otherwise.
    """
    c = loop._cache
    if "pform" not in c:
        if loop.dt is not None:  # sampled
            n = loop.order
            c["pform"] = (_ro((loop.A - np.eye(n)) / loop.dt), _ro(loop.B / loop.dt), loop.C, None)
        else:
            c["pform"] = (loop.A, loop.B, loop.C, None)
    pform: tuple[np.ndarray, np.ndarray, np.ndarray, Any] = c["pform"]
    return pform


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
        near_one = 0.5 * np.log1p(2.0 * x.real + np.abs(x) ** 2)  # ln|1 + x|, accurate for z near 1
        near_zero = np.log(np.abs(1.0 + x))  # no cancellation to fear for |z| < 1/2 (log1p would round to -inf)
        out.real = np.where(np.abs(1.0 + x) < 0.5, near_zero, near_one) / loop.dt
    out.imag = np.arctan2(x.imag, 1.0 + x.real) / loop.dt
    return out


def _rate(loop: Loop, p: np.ndarray) -> np.ndarray:
    """Growth rate of a pole p, 1/s: ``Re p`` or ``(|z| - 1) / Ts`` (sampled), accurately."""
    p = np.asarray(p, dtype=complex)
    if not loop.discrete:
        return p.real
    x = loop.dt * p
    rate: np.ndarray = (2.0 * x.real + np.abs(x) ** 2) / (np.abs(1.0 + x) + 1.0) / loop.dt
    return rate


def _char_scale(loop: Loop) -> float:
    """A frequency scale of the loop (rad/s): geometric mean of its nonzero pole magnitudes.

    Open- and closed-loop poles (s-equivalents for a sampled loop, poles at z = 0
    left out); "nonzero" is relative, above 1e-12 x the largest, and a multiple pole at
    s = 0 (z = 1) counts as zero however an eigenvalue solver spreads it
    (:func:`_zero_multiplicity`).
    """
    c = loop._cache
    if "scale" not in c:
        parts = []
        for kappa in (0.0, 1.0):  # the poles at the origin (a multiple one, however split) left out
            p = _p_eig(loop, kappa)
            parts.append(p[np.argsort(np.abs(p), kind="stable")[_zeros_at_origin(loop, kappa) :]])
        mags = np.abs(_s_equiv(loop, np.concatenate(parts)))
        mags = mags[np.isfinite(mags)]
        if mags.size and mags.max() > 0:
            mags = mags[mags > 1e-12 * mags.max()]
        c["scale"] = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    scale: float = c["scale"]
    return scale


def stability_tolerance(loop: Loop) -> float:
    """Decay rate (1/s) that separates stable from marginal: relative to the loop's scale."""
    return STAB_TOL * _char_scale(loop)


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
    return _stability_measure(loop, kappa) < -stability_tolerance(loop)


_NULL_TOL = 100.0  # a singular value below this x n eps x the largest counts as zero


def _zero_multiplicity(M: np.ndarray) -> int:
    """Algebraic multiplicity of the eigenvalue 0 of M, from singular values (staircase).

    Kublanovskaya's staircase: the k singular values of M below ``100 n eps sigma_max``
    give a basis V of its null space, in which ``V^T M V = [[0, M12], [0, M22]]``; the
    multiplicity is k plus that of M22, and so on. Unlike the eigenvalues, which an
    m-fold zero (a chain of integrators) spreads over a circle of radius about
    ``eps^(1/m)``, singular values move by no more than the round-off of M.
    """
    M = np.asarray(M, dtype=float)
    if M.size == 0:
        return 0
    tol = _NULL_TOL * M.shape[0] * np.finfo(float).eps * max(float(np.linalg.norm(M, 2)), 1e-300)
    m = 0
    while M.shape[0]:
        _, sv, vt = np.linalg.svd(M)
        k = int(np.sum(sv <= tol))
        if k == 0:
            break
        m += k
        V = vt.T[:, ::-1]  # null directions first
        M = (V.T @ M @ V)[k:, k:]
    return m


def _on_boundary(loop: Loop) -> np.ndarray:
    """Which open-loop poles (in the order of ``_p_eig(loop, 0.0)``) lie on the stability boundary.

    A pole lies on the boundary when its growth rate is within the stability tolerance
    (:func:`stability_tolerance`, relative to its own magnitude for a fast pole). A
    multiple pole at s = 0 (z = 1 for a sampled loop: an integrator chain ``1/s^m``) is
    computed by an eigenvalue solver as m poles spread by about ``eps^(1/m)`` around it,
    some on the unstable side: its multiplicity m comes from singular values instead
    (:func:`_zero_multiplicity` of ``Ap``), and the m poles nearest to it are on the
    boundary, every one. The Nyquist contour goes around exactly these poles and the
    count of unstable open-loop poles leaves exactly these out, so the two cannot
    disagree.
    """
    c = loop._cache
    if "on_boundary" not in c:
        p = _p_eig(loop, 0.0)
        scale = _char_scale(loop)
        tol = STAB_TOL * scale
        sp = _s_equiv(loop, p)
        with np.errstate(invalid="ignore"):
            on = np.isfinite(sp) & (np.abs(_rate(loop, p)) <= tol * np.maximum(1.0, np.abs(sp) / scale))
        on[np.argsort(np.abs(p), kind="stable")[: _zeros_at_origin(loop, 0.0)]] = True
        c["on_boundary"] = on
    mask: np.ndarray = c["on_boundary"]
    return mask


def _zeros_at_origin(loop: Loop, kappa: float) -> int:
    """Multiplicity of the pole p = 0 (s = 0, z = 1) of ``Ap - kappa Bp C``, cached."""
    c = loop._cache
    key = f"zero_mult{kappa!r}"
    if key not in c:
        Ap, Bp, C, _ = _pform(loop)
        c[key] = _zero_multiplicity(Ap - kappa * (Bp @ C)) if loop.order else 0
    m: int = c[key]
    return m


def _unstable_open_loop_poles(loop: Loop) -> int:
    """Open-loop poles strictly on the unstable side, boundary poles (:func:`_on_boundary`) left out."""
    p = _p_eig(loop, 0.0)
    return int(np.sum((_rate(loop, p) > stability_tolerance(loop)) & ~_on_boundary(loop)))
