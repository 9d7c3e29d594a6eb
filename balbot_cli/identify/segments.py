"""A log cut into shooting segments, and their prediction from initial states (compiled).

Each segment is ``length`` consecutive samples simulated from its own initial state
``z = (phi1, phi2, alpha, omega3, omega4, omega5)`` through eqs. (12)-(13) with the
logged torques held over each sample (ZOH). The robot is unstable in open loop, so a
whole log simulated from its first sample would diverge; a segment is short enough to
follow it. Segments do not overlap, so each sample's residual appears once.

The delay ``d = n Ts + f`` of the torque (see :mod:`.telemetry`) cuts interval k,
``[t_k, t_k+1)``, into ``[t_k, t_k + f)`` under row ``k - n - 1``'s torque and the rest
under row ``k - n``'s; segments start where both are known.

The wheel angles enter eq. (13) only through their own derivatives (the heading moves
x, y, which no sensor sees), so a segment's phi1, phi2 add to their predicted channels
and are simulated from 0.
"""

from __future__ import annotations

import hashlib
import inspect
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ..model import ALPHA, OMEGA3, OMEGA4, OMEGA5, RobotParams, linearize
from ..model import dynamics as _dynamics_mod
from ..model import state as _state_mod
from .telemetry import Telemetry

__all__ = ["N_Z", "Segments", "initial_guess", "make_segments", "predict_states", "rk4_substeps"]

N_Z = 6
"""A segment's initial state: phi1, phi2 (rad), alpha (rad), omega3 (rad/s), omega4 (m/s), omega5 (rad/s)."""
Z_DYNAMIC = (ALPHA, OMEGA3, OMEGA4, OMEGA5)
"""The components of the full state that the last four entries of ``z`` set."""

RK4_STEP = 0.1
"""The Runge-Kutta step times the fastest open-loop rate of eq. (31): ``h lambda <= 0.1``
keeps the integration error near 1e-6 of the signal over a segment."""


@dataclass(frozen=True, kw_only=True)
class Segments:
    """A log's shooting segments.

    Attributes
    ----------
    starts : numpy.ndarray of int, shape (S,)
        First sample of each segment.
    length : int
        Samples per segment.
    tau : numpy.ndarray, shape (N, 4)
        Per interval: the torques (tau1, tau2) of its first piece, then of its second, N m.
    frac : float
        The first piece's share of the interval (the delay's remainder over Ts).
    nsub_a, nsub_b : int
        Runge-Kutta steps on each piece.
    sample_time : float
        Ts, s.
    measured : numpy.ndarray, shape (S, length, C)
        The measured channels (:attr:`Telemetry.channels`) of every segment's samples.
    """

    starts: np.ndarray
    length: int
    tau: np.ndarray
    frac: float
    nsub_a: int
    nsub_b: int
    sample_time: float
    measured: np.ndarray

    @property
    def n_segments(self) -> int:
        return int(self.starts.shape[0])

    @property
    def samples(self) -> np.ndarray:
        """The sample indices of every segment, shape (S, length)."""
        return np.asarray(self.starts[:, None] + np.arange(self.length)[None, :])


def rk4_substeps(robot: RobotParams, sample_time: float) -> int:
    """Runge-Kutta steps per sample interval for ``robot`` (see :data:`RK4_STEP`)."""
    a, _ = linearize(robot)
    rate = float(np.max(np.abs(np.linalg.eigvals(a))))
    return max(1, math.ceil(sample_time * rate / RK4_STEP))


def first_sample(sample_time: float, delay: float) -> int:
    """The first sample from which the torques of every later interval are known."""
    n = math.floor(delay / sample_time + 1e-9)
    f = delay - n * sample_time
    return n + (1 if f > 1e-9 * sample_time else 0)


def make_segments(log: Telemetry, *, length: int, delay: float, nsub: int) -> Segments:
    """Cut ``log`` into segments of ``length`` samples (see the module notes).

    The log must hold one: :func:`first_sample` + ``length`` samples at least.
    """
    ts = log.sample_time
    n = math.floor(delay / ts + 1e-9)
    f = delay - n * ts
    frac = f / ts if f > 1e-9 * ts else 0.0
    k0 = first_sample(ts, delay)
    size = len(log)
    tau = np.zeros((size, 4))
    torques = np.column_stack([log.tau1, log.tau2])
    k = np.arange(size)
    b = k - n
    tau[b >= 0, 2:] = torques[b[b >= 0]]
    a = k - n - 1 if frac > 0.0 else b
    tau[a >= 0, :2] = torques[a[a >= 0]]
    count = (size - k0) // length
    starts = k0 + length * np.arange(count, dtype=np.int64)
    idx = starts[:, None] + np.arange(length)[None, :]
    nsub_a = max(1, math.ceil(nsub * frac)) if frac > 0.0 else 0
    nsub_b = max(1, math.ceil(nsub * (1.0 - frac)))
    measured = log.outputs()[idx]
    for arr in (starts, tau, measured):
        arr.setflags(write=False)
    return Segments(
        starts=starts, length=length, tau=tau, frac=frac, nsub_a=nsub_a, nsub_b=nsub_b, sample_time=ts,
        measured=measured,
    )  # fmt: skip


def initial_guess(seg: Segments, robot: RobotParams, tilt_offset: float, gyro_bias: float) -> np.ndarray:
    """Each segment's initial state from its first samples, shape (S, N_Z).

    alpha and omega3 from the tilt and rate (offset and bias removed), phi1, phi2 as read,
    omega4 and omega5 from the slopes of the encoders over the first few samples (eq. 13:
    ``phi1' + phi2' = 2 (v / r - omega3)``, ``phi1' - phi2' = (b / r) omega5``).
    """
    y = seg.measured
    m = min(seg.length, 6)
    tt = np.arange(m) * seg.sample_time
    tc = tt - tt.mean()
    slope = np.einsum("j,sjc->sc", tc, y[:, :m, :4]) / float(np.sum(tc * tc))
    w3 = y[:, 0, 1] - gyro_bias
    d1, d2 = slope[:, 2], slope[:, 3]
    v = robot.r * (0.5 * (d1 + d2) + w3)
    w5 = robot.r / robot.b * (d1 - d2)
    return np.column_stack([y[:, 0, 2], y[:, 0, 3], y[:, 0, 0] - tilt_offset, w3, v, w5])


PARALLEL_TASKS = 128
"""Runs (variants x segments) from which a call spreads over the cores (below, the threads'
start-up costs more than it saves)."""

_DIGEST_MODULES = (_dynamics_mod, _state_mod)


def _source_digest() -> str:
    h = hashlib.sha256()
    for mod in _DIGEST_MODULES:
        h.update(inspect.getsource(mod).encode("utf-8"))
    return h.hexdigest()


@lru_cache(maxsize=1)
def _kernel() -> Any:
    """The compiled predictor (built, or loaded from numba's disk cache, once per process)."""
    from ._kernel import make_kernel

    return make_kernel(_source_digest())


def predict_states(seg: Segments, mc: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Predicted (alpha, omega3, phi1, phi2, omega5) of every variant and segment.

    Parameters
    ----------
    seg : Segments
    mc : numpy.ndarray, shape (P, 11)
        :func:`~balbot_cli.model.model_constants` of each variant.
    z : numpy.ndarray, shape (P, S, N_Z)
        Each variant's initial states.

    Returns
    -------
    numpy.ndarray, shape (P, S, length, 5)
        The wheel angles include the initial ``phi1``, ``phi2``.
    """
    p, s = z.shape[0], z.shape[1]
    z0 = np.zeros((p, s, 8))
    z0[:, :, list(Z_DYNAMIC)] = z[:, :, 2:]
    serial, parallel = _kernel()
    kernel = parallel if p * s >= PARALLEL_TASKS else serial
    out: np.ndarray = kernel(
        np.ascontiguousarray(mc, dtype=float), z0, np.ascontiguousarray(seg.starts), int(seg.length),
        np.ascontiguousarray(seg.tau), float(seg.frac), float(seg.sample_time), int(seg.nsub_a), int(seg.nsub_b),
    )  # fmt: skip
    out[..., 2] += z[:, :, 0, None]
    out[..., 3] += z[:, :, 1, None]
    return out
