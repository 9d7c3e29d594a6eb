"""What ``balbot identify`` finds: estimates with their uncertainty, the fits, ``balbot-identify/1``.

The result objects are frozen dataclasses with read-only arrays; :meth:`IdentifyResult.to_dict`
gives the ``balbot-identify/1`` document (JSON-ready, full precision), which the CLI prints
with ``--json`` and writes as ``identify.json``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from ..model import RobotParams
from .keys import SensorNuisances

__all__ = ["IDENTIFY_FORMAT", "IdentifyResult", "KeyEstimate", "LogFit", "Whiteness"]

IDENTIFY_FORMAT = "balbot-identify/1"
"""The JSON document's format name and version."""


def _num(x: float | None) -> float | None:
    """A float for JSON: ``None`` for a missing or non-finite value."""
    if x is None or not math.isfinite(x):
        return None
    return float(x)


@dataclass(frozen=True, kw_only=True)
class KeyEstimate:
    """One fitted key.

    Attributes
    ----------
    key : str
        ``[robot]`` key, ``gyro_bias_dps`` or ``tilt_offset_deg``.
    unit : str
        The unit of ``start``, ``value``, ``sd`` and ``ci95`` (the key's config unit).
    start : float or None
        The config's value (``None``: an unlimited ``tau_max``).
    value : float or None
        The estimate; the start for a key the logs cannot determine.
    sd : float or None
        Standard deviation of the estimate (the initial states and the other fitted keys
        profiled out); ``None`` when not identifiable.
    ci95 : (float, float) or None
        ``value -+ 1.96 sd``.
    identifiable : bool
        Whether the logs determine the key (see ``reason`` when not).
    reason : str or None
        Why not (the weak direction of the Fisher information).
    """

    key: str
    unit: str
    start: float | None
    value: float | None
    sd: float | None
    ci95: tuple[float, float] | None
    identifiable: bool
    reason: str | None = None

    @property
    def relative_sd(self) -> float | None:
        """``sd / |value|`` (``None`` without an sd or at value 0): the ``{ normal = "x%" }`` of
        ``[uncertainty]`` is ``100 * relative_sd``."""
        if self.sd is None or self.value is None or self.value == 0.0:
            return None
        return self.sd / abs(self.value)

    @property
    def change(self) -> float | None:
        """``value - start`` (``None`` without both)."""
        if self.value is None or self.start is None:
            return None
        return self.value - self.start

    def to_dict(self) -> dict[str, object]:
        return {
            "value": _num(self.value),
            "sd": _num(self.sd),
            "ci95": None if self.ci95 is None else [float(self.ci95[0]), float(self.ci95[1])],
            "start": _num(self.start),
            "identifiable": self.identifiable,
            "unit": self.unit,
            "reason": self.reason,
        }


@dataclass(frozen=True, kw_only=True)
class Whiteness:
    """The residual autocorrelation test of one channel (as MATLAB's ``resid``).

    Attributes
    ----------
    autocorrelation : numpy.ndarray, shape (lags,)
        Normalised autocorrelation of the residuals at lags 1..lags (samples), within
        segments.
    band : float
        The 95 % band of a white sequence, ``1.96 / sqrt(N)``.
    outside : int
        Lags outside the band.
    allowed : int
        The most lags a white sequence leaves the band at in 95 % of logs (binomial).
    """

    autocorrelation: np.ndarray
    band: float
    outside: int
    allowed: int

    def __post_init__(self) -> None:
        self.autocorrelation.setflags(write=False)

    @property
    def white(self) -> bool:
        """Whether the residuals pass as white."""
        return self.outside <= self.allowed

    def to_dict(self) -> dict[str, object]:
        peak = float(np.max(np.abs(self.autocorrelation))) if self.autocorrelation.size else 0.0
        return {
            "white": self.white,
            "lags": int(self.autocorrelation.size),
            "band": _num(self.band),
            "outside": self.outside,
            "allowed": self.allowed,
            "max_abs": _num(peak),
        }


@dataclass(frozen=True, kw_only=True)
class LogFit:
    """How well a robot explains one log: MATLAB's ``compare`` over the horizon.

    Attributes
    ----------
    file : str
        The log's name.
    role : str
        ``"estimation"``, ``"validation"`` or ``"replay"`` (:func:`~.identification.model_fit`).
    samples, sample_time, horizon : int, float, float
        Rows of the log, Ts (s), the prediction horizon (s).
    channels : tuple of str
        The measured channels (``tilt``, ``tilt_rate``, ``phi_right``, ``phi_left``[, ``yaw_rate``]).
    fit : tuple of float
        Per channel ``100 (1 - |y - y_hat| / |y - mean(y)|)``, %, over every predicted
        sample (``nan`` for a channel that does not vary).
    overall : float
        The mean of ``fit`` over the channels, %.
    whiteness : tuple of Whiteness
        Per channel.
    t : numpy.ndarray, shape (S, L)
        Times of the predicted samples (segment by segment), s.
    measured, predicted : numpy.ndarray, shape (S, L, C)
        The channels as logged and as predicted, SI.
    nuisances : SensorNuisances
        The tilt offset and gyro bias the replay found for this log.
    """

    file: str
    role: str
    samples: int
    sample_time: float
    horizon: float
    channels: tuple[str, ...]
    fit: tuple[float, ...]
    overall: float
    whiteness: tuple[Whiteness, ...]
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    nuisances: SensorNuisances

    def __post_init__(self) -> None:
        for arr in (self.t, self.measured, self.predicted):
            arr.setflags(write=False)

    def channel_fit(self, channel: str) -> float:
        """The fit of one channel, %."""
        return self.fit[self.channels.index(channel)]

    def to_dict(self) -> dict[str, object]:
        fit: dict[str, float | None] = {c: _num(f) for c, f in zip(self.channels, self.fit, strict=True)}
        fit["overall"] = _num(self.overall)
        return {
            "file": self.file,
            "role": self.role,
            "samples": self.samples,
            "sample_time": float(self.sample_time),
            "fit": fit,
            "whiteness": {c: w.to_dict() for c, w in zip(self.channels, self.whiteness, strict=True)},
            "tilt_offset_deg": math.degrees(self.nuisances.tilt_offset),
            "gyro_bias_dps": math.degrees(self.nuisances.gyro_bias),
        }


@dataclass(frozen=True, kw_only=True)
class IdentifyResult:
    """The result of :func:`~.identify.identify`.

    Attributes
    ----------
    estimates : tuple of KeyEstimate
        One per fitted key, in the order asked.
    correlation : numpy.ndarray, shape (n, n)
        Correlation of the identifiable estimates, in the order of :attr:`correlated`.
    correlated : tuple of str
        The identifiable keys.
    robot : RobotParams
        The robot with every identifiable key at its estimate (the rest as started).
    nuisances : SensorNuisances
        Tilt offset and gyro bias at their estimates (when identifiable and fitted).
    logs : tuple of LogFit
        The estimation logs, then the validation logs, each replayed on :attr:`robot`.
    horizon : float
        The prediction horizon of the fits, s.
    iterations : int
        Levenberg-Marquardt iterations of the final fit.
    residual_sd : tuple of (str, float)
        The sd of each channel's residual over the estimation logs (SI).
    """

    estimates: tuple[KeyEstimate, ...]
    correlation: np.ndarray
    correlated: tuple[str, ...]
    robot: RobotParams
    nuisances: SensorNuisances
    logs: tuple[LogFit, ...]
    horizon: float
    iterations: int
    residual_sd: tuple[tuple[str, float], ...]

    def __post_init__(self) -> None:
        self.correlation.setflags(write=False)

    def estimate(self, key: str) -> KeyEstimate:
        """The estimate of one key."""
        for e in self.estimates:
            if e.key == key:
                return e
        raise KeyError(key)

    def _mean_fit(self, role: str) -> float | None:
        vals = [f.overall for f in self.logs if f.role == role and math.isfinite(f.overall)]
        return float(np.mean(vals)) if vals else None

    @property
    def fit_estimation(self) -> float | None:
        """The mean overall fit of the estimation logs, %."""
        return self._mean_fit("estimation")

    @property
    def fit_validation(self) -> float | None:
        """The mean overall fit of the validation logs, % (``None``: none given)."""
        return self._mean_fit("validation")

    def to_dict(self) -> dict[str, object]:
        """The ``balbot-identify/1`` document."""
        corr: dict[str, dict[str, float]] = {
            a: {b: float(self.correlation[i, j]) for j, b in enumerate(self.correlated)}
            for i, a in enumerate(self.correlated)
        }
        return {
            "format": IDENTIFY_FORMAT,
            "horizon": float(self.horizon),
            "estimates": {e.key: e.to_dict() for e in self.estimates},
            "correlation": corr,
            "logs": [f.to_dict() for f in self.logs],
            "fit": {"estimation": _num(self.fit_estimation), "validation": _num(self.fit_validation)},
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text (two-space indent, keys in order)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)
