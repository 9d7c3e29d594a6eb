"""What the firmware measures: odometry from quantised encoders, an IMU with noise and bias.

At each sample the firmware sees, instead of the true state:

* the wheel angles phi1, phi2 (relative to the body, counted from 0 at t = 0) from
  encoders of ``encoder_cpr`` counts per revolution, quantised as a counter does
  (``floor``); without ``encoder_cpr`` they are exact;
* the tilt alpha plus the IMU's mounting offset ``tilt_offset`` (rad), with Gaussian
  noise of sd ``tilt_noise`` (rad), and the tilt rate alpha' with the gyro's noise
  ``gyro_noise`` (rad/s) and ``gyro_bias`` (rad/s), from one seeded generator
  (reproducible);
* the heading ``theta = theta0 + r/b (phi1 - phi2)`` (eq. 4) from the encoders, and the
  path increment ``ds = r (d phi_avg + d alpha)`` (the wheel rolls by its angle relative
  to the body plus the body's tilt, eq. 13) with the measured tilt; x, y by the midpoint
  rule ``x += ds cos((theta_k + theta_k-1) / 2)``, from the known initial pose;
* v = ds / Ts and theta' = d theta / Ts from the encoder differences (or theta' from the
  gyro, ``yaw_rate = "gyro"``, with its noise and bias); at the first sample, before a
  difference exists, the known initial v and theta';
* sensor dropouts: with ``dropout_rate`` p > 0 each field of each sample is lost (NaN,
  what a failed read delivers) with probability p, independently, from a second seeded
  generator (the noise draws stay those of the same seed without dropouts); the
  odometry itself runs on (a lost sample is lost on the way to the controller).

:class:`IdealSensors` is the firmware loop with perfect sensors (the true state at each
sample), for comparison with the continuous run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..model import ALPHA, OMEGA3, OMEGA4, OMEGA5, PHI1, PHI2, X, Y

__all__ = [
    "IdealSensors",
    "SensorModel",
    "Sensors",
    "drop_core",
    "dropout_draws",
    "initial_odometry",
    "make_sensors",
    "measure_core",
    "noise_draws",
    "sensor_constants",
]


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
        Seed of the noise generator (and of the dropouts').
    dropout_rate : float
        Probability that a field of a sample is lost (NaN), in [0, 1].
    tilt_offset : float
        The IMU's mounting offset: the measured tilt is alpha + tilt_offset, rad.
    """

    tilt_noise: float = 0.0
    gyro_noise: float = 0.0
    gyro_bias: float = 0.0
    encoder_cpr: int | None = None
    yaw_rate: str = "encoders"
    seed: int = 0
    dropout_rate: float = 0.0
    tilt_offset: float = 0.0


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
        self._rng = np.random.default_rng(model.seed)
        self._drop_rng = _dropout_generator(model) if model.dropout_rate > 0.0 else None
        self.constants = sensor_constants(model, r, b, sample_time, x0)
        self._odometry = initial_odometry(x0)

    def measure(self, state: np.ndarray) -> tuple[float, ...]:
        """The measurement of one sample from the true state (advances the odometry)."""
        noise = self._rng.standard_normal(3).tolist()  # always three draws: reproducible
        meas, self._odometry = measure_core(state.tolist(), noise, self._odometry, self.constants)
        if self._drop_rng is not None:
            lost = self._drop_rng.random(len(meas)) < self.model.dropout_rate
            meas = drop_core(meas, tuple(float(v) for v in lost))
        return meas


def _dropout_generator(model: SensorModel) -> np.random.Generator:
    """The dropouts' own generator (a stream of the seed apart from the noise's)."""
    return np.random.default_rng([model.seed, 0xD0])


def noise_draws(model: SensorModel, n: int) -> np.ndarray:
    """The standard normal draws of ``n`` samples, shape (n, 3): those :class:`Sensors` takes
    one sample at a time (tilt, tilt rate, yaw rate) from its generator."""
    return np.random.default_rng(model.seed).standard_normal((n, 3))


def dropout_draws(model: SensorModel, n: int) -> np.ndarray:
    """Which fields of ``n`` samples are lost, shape (n, 7), 1.0 for lost: those :class:`Sensors`
    draws one sample at a time (all 0 without dropouts)."""
    if model.dropout_rate <= 0.0:
        return np.zeros((n, 7))
    return (_dropout_generator(model).random((n, 7)) < model.dropout_rate).astype(float)


def drop_core(
    meas: tuple[float, float, float, float, float, float, float], lost: Sequence[float]
) -> tuple[float, float, float, float, float, float, float]:
    """The measurement with each field whose ``lost`` entry is non-zero replaced by NaN."""
    nan = math.nan
    return (
        nan if lost[0] else meas[0], nan if lost[1] else meas[1], nan if lost[2] else meas[2],
        nan if lost[3] else meas[3], nan if lost[4] else meas[4], nan if lost[5] else meas[5],
        nan if lost[6] else meas[6],
    )  # fmt: skip


SensorConstants = tuple[float, float, float, float, bool, float, float, float, float, float, float, float, float, float]
"""``(tilt_noise, gyro_noise, gyro_bias, quantum (0: none), yaw_gyro, r, rb, Ts, phi1_0, phi2_0,
theta_0, v_0, theta_dot_0, tilt_offset)`` of :func:`measure_core`."""

Odometry = tuple[float, float, float, float, float, bool]
"""``(x, y, phi_avg, alpha, theta, has_previous)``: the estimate and the previous sample's readings."""


def sensor_constants(model: SensorModel, r: float, b: float, sample_time: float, x0: np.ndarray) -> SensorConstants:
    """The constants of :func:`measure_core` for a model, a robot's wheels and its start."""
    s = np.asarray(x0, dtype=float).tolist()
    quantum = 0.0 if model.encoder_cpr is None else 2.0 * math.pi / model.encoder_cpr
    rb = r / b
    return (
        model.tilt_noise, model.gyro_noise, model.gyro_bias, quantum, model.yaw_rate == "gyro", r, rb, sample_time,
        s[PHI1], s[PHI2], rb * (s[PHI1] - s[PHI2]), s[OMEGA4], s[OMEGA5], model.tilt_offset,
    )  # fmt: skip


def initial_odometry(x0: np.ndarray) -> Odometry:
    """The odometry before the first sample: the known initial position, no previous reading."""
    s = np.asarray(x0, dtype=float).tolist()
    return (s[X], s[Y], 0.0, 0.0, 0.0, False)


def _angle(phi: float, phi0: float, quantum: float) -> float:
    """An encoder's angle relative to its start, counted in whole counts (``quantum`` 0: exact)."""
    rel = phi - phi0
    if quantum == 0.0:
        return rel
    return math.floor(rel / quantum) * quantum


def measure_core(
    s: Sequence[float], noise: Sequence[float], odo: Odometry, c: SensorConstants
) -> tuple[tuple[float, float, float, float, float, float, float], Odometry]:
    """One sample's measurement from the true state ``s`` and the draws ``noise`` (tilt, tilt
    rate, yaw rate); returns it and the advanced odometry (plain floats: compiled as it is by
    the firmware batch kernel)."""
    tilt_noise, gyro_noise, gyro_bias, quantum, yaw_gyro, r, rb, ts, phi1_0, phi2_0, theta0, v0, w0, tilt_offset = c
    x, y, p_avg, p_alpha, p_theta, has_prev = odo
    alpha = s[ALPHA] + tilt_offset + tilt_noise * noise[0]
    alpha_dot = s[OMEGA3] + gyro_bias + gyro_noise * noise[1]
    q1, q2 = _angle(s[PHI1], phi1_0, quantum), _angle(s[PHI2], phi2_0, quantum)
    theta = theta0 + rb * (q1 - q2)
    phi_avg = 0.5 * (q1 + q2)
    if not has_prev:
        v, theta_dot = v0, w0
    else:
        ds = r * ((phi_avg - p_avg) + (alpha - p_alpha))
        mid = 0.5 * (theta + p_theta)
        x += ds * math.cos(mid)
        y += ds * math.sin(mid)
        v = ds / ts
        theta_dot = (theta - p_theta) / ts
    if yaw_gyro:
        theta_dot = s[OMEGA5] + gyro_bias + gyro_noise * noise[2]
    return (x, y, theta, alpha, alpha_dot, v, theta_dot), (x, y, phi_avg, alpha, theta, True)


def make_sensors(
    model: SensorModel | None, r: float, b: float, sample_time: float, x0: np.ndarray
) -> IdealSensors | Sensors:
    """The sensors of one run: :class:`Sensors` for a model, :class:`IdealSensors` for ``None``."""
    if model is None:
        return IdealSensors(r / b)
    return Sensors(model, r, b, sample_time, x0)
