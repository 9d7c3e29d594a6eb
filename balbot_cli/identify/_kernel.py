"""The compiled predictor of :mod:`balbot_cli.identify.segments` (imports numba; loaded lazily).

:func:`~balbot_cli.model.dynamics.dynamics_core` (eqs. 12-13) is compiled as it is and
integrated by the classical 4th-order Runge-Kutta method with a fixed step over each
sample interval, the torques held (ZOH) on the one or two pieces of the interval the
delay cuts it into. A fixed step makes every predicted sample a smooth function of the
initial state and the parameters, so that the finite differences of the Jacobian are
clean. One call runs many variants (rows of ``mc`` and ``z0``: the nominal point and its
perturbations) of every segment, in parallel.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from ..model import ALPHA, OMEGA3, OMEGA5, PHI1, PHI2
from ..model.dynamics import dynamics_core

Arr = npt.NDArray[np.float64]
Ints = npt.NDArray[np.int64]
State = tuple[float, float, float, float, float, float, float, float]

jit = numba.njit(nogil=True)
"""Helpers: compiled into the kernel (see :mod:`balbot_cli.simulation._batch_kernel`)."""
dyn_nb = numba.njit(dynamics_core, nogil=True)

OUT_STATES = (ALPHA, OMEGA3, PHI1, PHI2, OMEGA5)
"""The state components the kernel returns at each sample, in this order."""
N_OUT = len(OUT_STATES)
O_ALPHA, O_OMEGA3, O_PHI1, O_PHI2, O_OMEGA5 = range(N_OUT)


@jit
def axpy(x: State, a: float, k: Arr) -> State:
    """``x + a k`` as a tuple (no allocation)."""
    return (
        x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3],
        x[4] + a * k[4], x[5] + a * k[5], x[6] + a * k[6], x[7] + a * k[7],
    )  # fmt: skip


@jit
def rk_sum(x: State, a: float, k1: Arr, k2: Arr, k3: Arr, k4: Arr) -> State:
    """``x + a (k1 + 2 k2 + 2 k3 + k4)`` as a tuple."""
    return (
        x[0] + a * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]), x[1] + a * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
        x[2] + a * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]), x[3] + a * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
        x[4] + a * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]), x[5] + a * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
        x[6] + a * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]), x[7] + a * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
    )  # fmt: skip


@jit
def rk4(x: State, tau1: float, tau2: float, mct: Any, h: float, n: int) -> State:
    """``n`` classical Runge-Kutta steps of size ``h`` (s) with the torques held."""
    for _ in range(n):
        k1 = dyn_nb(x, tau1, tau2, mct)
        k2 = dyn_nb(axpy(x, 0.5 * h, k1), tau1, tau2, mct)
        k3 = dyn_nb(axpy(x, 0.5 * h, k2), tau1, tau2, mct)
        k4 = dyn_nb(axpy(x, h, k3), tau1, tau2, mct)
        x = rk_sum(x, h / 6.0, k1, k2, k3, k4)
    return x


@jit
def run_segment(
    mc: Arr, z0: Arr, starts: Ints, length: int, tau: Arr, frac: float, ts: float, nsub_a: int, nsub_b: int,
    p: int, s: int, out: Arr,
) -> None:  # fmt: skip
    """Variant ``p`` of segment ``s``: its states at the segment's samples into ``out[p, s]``."""
    ha = frac * ts / max(nsub_a, 1)
    hb = (1.0 - frac) * ts / nsub_b
    m = mc[p]
    mct = (m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10])
    z = z0[p, s]
    x = (z[0], z[1], z[2], z[3], z[4], z[5], z[6], z[7])
    k0 = starts[s]
    for j in range(length):
        for o in range(N_OUT):
            out[p, s, j, o] = x[OUT_STATES[o]]
        if j == length - 1:
            break
        k = k0 + j
        if nsub_a > 0:
            x = rk4(x, tau[k, 0], tau[k, 1], mct, ha, nsub_a)
        x = rk4(x, tau[k, 2], tau[k, 3], mct, hb, nsub_b)


def make_kernel(digest: str) -> tuple[Any, Any]:
    """The predictor, serial and parallel, closures over ``digest`` (the sources' digest is in
    numba's cache key).

    Each returns the states at the ``length`` samples of each segment, shape
    (P, S, length, N_OUT): ``mc[p]`` are the model constants of variant p, ``z0[p, s]`` its
    initial state of segment s (shape 8), ``starts[s]`` the segment's first sample,
    ``tau[k]`` the torques (tau1, tau2) on the first piece of interval k (``frac`` of it,
    ``nsub_a`` steps) and on the rest (``nsub_b`` steps). The parallel one spreads the
    (variant, segment) pairs over the cores; the serial one saves the threads' start-up
    on a small call.
    """

    @numba.njit(cache=True, nogil=True)
    def predict_serial(
        mc: Arr, z0: Arr, starts: Ints, length: int, tau: Arr, frac: float, ts: float, nsub_a: int, nsub_b: int
    ) -> Arr:
        _ = len(digest)
        n_var, n_seg = z0.shape[0], z0.shape[1]
        out = np.empty((n_var, n_seg, length, N_OUT))
        for task in range(n_var * n_seg):
            p = task // n_seg
            run_segment(mc, z0, starts, length, tau, frac, ts, nsub_a, nsub_b, p, task - p * n_seg, out)
        return out

    @numba.njit(cache=True, nogil=True, parallel=True)
    def predict_parallel(
        mc: Arr, z0: Arr, starts: Ints, length: int, tau: Arr, frac: float, ts: float, nsub_a: int, nsub_b: int
    ) -> Arr:
        _ = len(digest)
        n_var, n_seg = z0.shape[0], z0.shape[1]
        out = np.empty((n_var, n_seg, length, N_OUT))
        for task in numba.prange(n_var * n_seg):
            p = task // n_seg
            run_segment(mc, z0, starts, length, tau, frac, ts, nsub_a, nsub_b, p, task - p * n_seg, out)
        return out

    return predict_serial, predict_parallel
