"""Statistics of a Monte Carlo sweep: confidence interval of a fraction, failure correlations."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Correlation", "failure_correlations", "wilson_interval"]

Z95 = 1.959963984540054
"""Two-sided 95 % quantile of the standard normal distribution."""


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (default 95 %).

    Chosen over the normal (Wald) interval because it stays inside [0, 1] and keeps a
    sensible width when the fraction is 0 or 1 (the interesting cases of a robustness
    sweep: "all 1000 samples passed" still gives an upper bound on the failure rate),
    and over Clopper-Pearson because it is not systematically conservative.

    ``p = s/n``; ``centre = (p + z^2/(2n)) / (1 + z^2/n)``; ``half = z / (1 + z^2/n)
    sqrt(p (1 - p) / n + z^2 / (4 n^2))``. ``n = 0`` gives ``(0, 1)``.
    """
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes}")
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


@dataclass(frozen=True, kw_only=True)
class Correlation:
    """How strongly failing goes with one parameter.

    Attributes
    ----------
    parameter : str
        Parameter name.
    r : float
        Point-biserial correlation (Pearson between the failure indicator and the
        parameter value), in [-1, 1]; positive: larger values fail more often.
    mean_failing, mean_passing : float
        Mean of the parameter over failing and passing samples (parameter unit).
    """

    parameter: str
    r: float
    mean_failing: float
    mean_passing: float


def failure_correlations(names: Sequence[str], values: np.ndarray, failed: np.ndarray) -> tuple[Correlation, ...]:
    """Correlation of failure with each parameter, strongest (by |r|) first.

    Empty when every sample passed or every sample failed (nothing to correlate); a
    parameter that does not vary gets ``r = 0``.
    """
    failed = np.asarray(failed, dtype=bool)
    if failed.size == 0 or failed.all() or not failed.any():
        return ()
    f = failed.astype(float)
    out = []
    for j, name in enumerate(names):
        x = np.asarray(values[:, j], dtype=float)
        sx = float(np.std(x))
        r = 0.0 if sx == 0.0 else float(np.mean((x - x.mean()) * (f - f.mean())) / (sx * float(np.std(f))))
        out.append(
            Correlation(
                parameter=name,
                r=max(-1.0, min(1.0, r)),
                mean_failing=float(np.mean(x[failed])),
                mean_passing=float(np.mean(x[~failed])),
            )
        )
    return tuple(sorted(out, key=lambda c: (-abs(c.r), c.parameter)))
