"""Loops run by a sampled controller: zero-order hold, static gains, exact input delay.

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
loop the delay margin is the exact critical extra delay: the loop is rebuilt with
the delay increased (:attr:`~.kernel.Loop.rebuild`) until it loses stability
(:func:`~.margins.critical_delay`); ``L(e^{j w Ts}) e^{-j w tau} = -1`` alone is exact only
for a whole number of samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import partial

import numpy as np

from ..errors import ConfigError
from .kernel import Loop, _ro

__all__ = ["MAX_DELAY_STATES", "sampled_loop"]

MAX_DELAY_STATES = 200
"""One discrete state per sample of delay; more is refused."""
_MAX_GROWTH = 1e8  # refuse a ZOH growing beyond ~1/sqrt(eps) over one sample (eigenvalues lose half their digits)
_MIN_TS_RATIO = 1e-12  # refuse Ts below this x the fastest time constant (sampled == continuous)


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
    ev: np.ndarray | list[complex] = (
        np.concatenate([np.linalg.eigvals(loop.A), np.linalg.eigvals(loop.closed(1.0))]) if loop.order else []
    )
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
    if m > MAX_DELAY_STATES:
        raise ConfigError(
            f"delay {delay:g} s at sample time {Ts:g} s is {m} samples: the exact sampled model needs one "
            f"state per sample and at most {MAX_DELAY_STATES} are analysed; use a longer sample time"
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
        rebuild=partial(sampled_loop, loop, Ts),  # picklable (the report draws in worker processes)
    )
    plant = (_ro(Dx / Ts), _ro(C), tuple((lag, _ro(g[:, 0] / Ts)) for lag, g in sorted(taps.items())))
    out._cache["pform"] = (_ro(Dm / Ts), _ro(Bd / Ts), out.C, plant)
    return out
