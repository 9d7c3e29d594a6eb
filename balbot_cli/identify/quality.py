"""Fit and whiteness: how well a model explains a log (MATLAB's ``compare`` and ``resid``).

* fit, per channel: ``100 (1 - |y - y_hat| / |y - mean(y)|)`` % (the normalised root mean
  square error of ``compare``), over every sample predicted from the horizon-long
  segments; 100 % is a perfect prediction, 0 % no better than the channel's mean;
* whiteness, per channel: the normalised autocorrelation of the residual at lags
  1..25 samples (fewer in short segments), pairs taken within a segment only; a white
  residual stays within ``+-1.96 / sqrt(N)`` at 95 % of the lags, so more lags outside than
  a white sequence would show in 95 % of logs (a binomial quantile) flags a model that
  leaves structure unexplained (or noise that is not white: a filtered tilt estimate).
"""

from __future__ import annotations

import math

import numpy as np

from .result import Whiteness

__all__ = ["MAX_LAGS", "channel_fits", "whiteness"]

MAX_LAGS = 25
"""Lags of the whiteness test (``resid``'s default)."""


def channel_fits(measured: np.ndarray, predicted: np.ndarray) -> tuple[float, ...]:
    """The fit of each channel, %, from arrays of shape (..., C) (``nan``: a constant channel)."""
    c = measured.shape[-1]
    y = measured.reshape(-1, c)
    e = (predicted - measured).reshape(-1, c)
    out = []
    for j in range(c):
        den = float(np.linalg.norm(y[:, j] - y[:, j].mean()))
        num = float(np.linalg.norm(e[:, j]))
        out.append(100.0 * (1.0 - num / den) if den > 0.0 else math.nan)
    return tuple(out)


def _binomial_quantile(n: int, p: float, q: float) -> int:
    """The smallest k with P(X <= k) >= q for X ~ Binomial(n, p)."""
    total = 0.0
    for k in range(n + 1):
        total += math.comb(n, k) * p**k * (1.0 - p) ** (n - k)
        if total >= q:
            return k
    return n


def whiteness(residual: np.ndarray) -> tuple[Whiteness, ...]:
    """The whiteness test of each channel of ``residual`` (shape (S, L, C), see the module notes)."""
    s, length, c = residual.shape
    lags = max(0, min(MAX_LAGS, length - 1))
    out = []
    for j in range(c):
        e = residual[:, :, j] - residual[:, :, j].mean()
        var = float(np.sum(e * e))
        rho = np.zeros(lags)
        if var > 0.0:
            for k in range(1, lags + 1):
                rho[k - 1] = float(np.sum(e[:, k:] * e[:, :-k])) / var
        n = s * length
        band = 1.96 / math.sqrt(n)
        outside = int(np.sum(np.abs(rho) > band))
        out.append(
            Whiteness(autocorrelation=rho, band=band, outside=outside, allowed=_binomial_quantile(lags, 0.05, 0.95))
        )
    return tuple(out)
