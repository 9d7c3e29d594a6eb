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
        out.real = 0.5 * np.log1p(2.0 * x.real + np.abs(x) ** 2) / loop.dt  # ln|1 + x| / Ts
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
    left out); "nonzero" is relative, above 1e-12 x the largest.
    """
    c = loop._cache
    if "scale" not in c:
        mags = np.abs(_s_equiv(loop, np.concatenate([_p_eig(loop, 0.0), _p_eig(loop, 1.0)])))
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


def _unstable_open_loop_poles(loop: Loop) -> int:
    return int(np.sum(_rate(loop, _p_eig(loop, 0.0)) > stability_tolerance(loop)))
