"""What the firmware measures: odometry from quantised encoders, an IMU with noise and bias.

At each sample the firmware sees, instead of the true state:

* the wheel angles phi1, phi2 (relative to the body, counted from 0 at t = 0) from
  encoders of ``encoder_cpr`` counts per revolution, quantised as a counter does
  (``floor``); without ``encoder_cpr`` they are exact;
* the tilt alpha with Gaussian noise of sd ``tilt_noise`` (rad) and the tilt rate
  alpha' with the gyro's noise ``gyro_noise`` (rad/s) and ``gyro_bias`` (rad/s), from
  one seeded generator (reproducible);
* the heading ``theta = theta0 + r/b (phi1 - phi2)`` (eq. 4) from the encoders, and the
  path increment ``ds = r (d phi_avg + d alpha)`` (the wheel rolls by its angle relative
  to the body plus the body's tilt, eq. 13) with the measured tilt; x, y by the midpoint
  rule ``x += ds cos((theta_k + theta_k-1) / 2)``, from the known initial pose;
* v = ds / Ts and theta' = d theta / Ts from the encoder differences (or theta' from the
  gyro, ``yaw_rate = "gyro"``, with its noise and bias); at the first sample, before a
  difference exists, the known initial v and theta'.

:class:`IdealSensors` is the firmware loop with perfect sensors (the true state at each
sample), for comparison with the continuous run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import ALPHA, OMEGA3, OMEGA4, OMEGA5, PHI1, PHI2, X, Y

__all__ = ["IdealSensors", "SensorModel", "Sensors", "make_sensors"]


@dataclass(frozen=True, kw_only=True)
class SensorModel:
    """The firmware's sensors (all SI).

    Attributes
    ----------
    tilt_noise : float
        sd of the tilt estimate, rad.
    gyro_noise : float
        sd of the tilt-rate (and, with ``yaw_rate = "gyro"``, yaw-rate) measurement, rad/s.
    gyro_bias : float
        Constant bias of those rate measurements, rad/s.
    encoder_cpr : int or None
        Encoder counts per wheel revolution; ``None``: angles not quantised.
    yaw_rate : str
        ``"encoders"`` (theta' from encoder differences) or ``"gyro"``.
    seed : int
        Seed of the noise generator.
    """

    tilt_noise: float = 0.0
    gyro_noise: float = 0.0
    gyro_bias: float = 0.0
    encoder_cpr: int | None = None
    yaw_rate: str = "encoders"
    seed: int = 0


class IdealSensors:
    """Perfect sensors: the true ``(x, y, theta, alpha, alpha', v, theta')`` at each sample."""

    def __init__(self, rb: float) -> None:
        self._rb = rb

    def measure(self, state: np.ndarray) -> tuple[float, ...]:
        """The measurement of one sample from the true state."""
        s = state.tolist()
        return (s[X], s[Y], self._rb * (s[PHI1] - s[PHI2]), s[ALPHA], s[OMEGA3], s[OMEGA4], s[OMEGA5])


class Sensors:
    """The firmware's estimator (see the module notes); one object per run.

    Parameters
    ----------
    model : SensorModel
        Noise, bias, quantisation, yaw-rate source, seed.
    r, b : float
        Wheel radius and axle length, m.
    sample_time : float
        Ts, s.
    x0 : numpy.ndarray, shape (8,)
        The initial state (its pose and velocities are known to the firmware).
    """

    def __init__(self, model: SensorModel, r: float, b: float, sample_time: float, x0: np.ndarray) -> None:
        self.model = model
        self._r, self._rb, self._ts = r, r / b, sample_time
        self._quantum = None if model.encoder_cpr is None else 2.0 * math.pi / model.encoder_cpr
        self._rng = np.random.default_rng(model.seed)
        s = np.asarray(x0, dtype=float).tolist()
        self._phi0 = (s[PHI1], s[PHI2])
        self._theta0 = self._rb * (s[PHI1] - s[PHI2])
        self._x, self._y = s[X], s[Y]
        self._prev: tuple[float, float, float] | None = None  # (phi_avg, alpha, theta) measured
        self._v0, self._w0 = s[OMEGA4], s[OMEGA5]

    def _angle(self, phi: float, phi0: float) -> float:
        rel = phi - phi0
        if self._quantum is None:
            return rel
        return math.floor(rel / self._quantum) * self._quantum

    def measure(self, state: np.ndarray) -> tuple[float, ...]:
        """The measurement of one sample from the true state (advances the odometry)."""
        m = self.model
        s = state.tolist()
        n_tilt, n_rate, n_yaw = self._rng.standard_normal(3).tolist()  # always three draws: reproducible
        alpha = s[ALPHA] + m.tilt_noise * n_tilt
        alpha_dot = s[OMEGA3] + m.gyro_bias + m.gyro_noise * n_rate
        q1, q2 = self._angle(s[PHI1], self._phi0[0]), self._angle(s[PHI2], self._phi0[1])
        theta = self._theta0 + self._rb * (q1 - q2)
        phi_avg = 0.5 * (q1 + q2)
        if self._prev is None:
            v, theta_dot = self._v0, self._w0
        else:
            p_avg, p_alpha, p_theta = self._prev
            ds = self._r * ((phi_avg - p_avg) + (alpha - p_alpha))
            mid = 0.5 * (theta + p_theta)
            self._x += ds * math.cos(mid)
            self._y += ds * math.sin(mid)
            v = ds / self._ts
            theta_dot = (theta - p_theta) / self._ts
        if m.yaw_rate == "gyro":
            theta_dot = s[OMEGA5] + m.gyro_bias + m.gyro_noise * n_yaw
        self._prev = (phi_avg, alpha, theta)
        return (self._x, self._y, theta, alpha, alpha_dot, v, theta_dot)


def make_sensors(
    model: SensorModel | None, r: float, b: float, sample_time: float, x0: np.ndarray
) -> IdealSensors | Sensors:
    """The sensors of one run: :class:`Sensors` for a model, :class:`IdealSensors` for ``None``."""
    if model is None:
        return IdealSensors(r / b)
    return Sensors(model, r, b, sample_time, x0)
