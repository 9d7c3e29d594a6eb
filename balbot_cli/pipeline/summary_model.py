"""The model part of the result summary: how well the config's robot explains its own logs.

``[model_validation]`` logs replayed on ``[robot]`` (:func:`~balbot_cli.pipeline.identify.replay_logs`);
the model-scope requirements (``min_model_fit``) judge it. Written in the summary as
``"model": {"horizon": ..., "logs": {NAME: {"fit", "channels", "samples", "sample_time"}}}``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from .json_reader import JsonReader
from .summary_part import _Part

__all__ = ["ModelLogSummary", "ModelSummary"]


@dataclass(frozen=True, kw_only=True)
class ModelLogSummary(_Part):
    """One ``[model_validation]`` log replayed on the config's robot (:func:`~balbot_cli.identify.model_fit`).

    Attributes
    ----------
    fit : float or None
        The overall fit, % (the mean over the channels of the horizon's prediction);
        ``None``: the robot's prediction diverged (it explains nothing of the log).
    channels : mapping of str to float or None
        The fit of each channel, % (``None``: diverged, or a channel that does not vary).
    samples : int
        Rows of the log.
    sample_time : float
        Its sample time, s.
    """

    fit: float | None
    channels: Mapping[str, float | None]
    samples: int
    sample_time: float

    @classmethod
    def read(cls, r: JsonReader) -> ModelLogSummary:
        ch = r.optional_table("channels")
        return cls(
            fit=r.optional_number("fit"),
            channels={} if ch is None else {k: ch.optional_number(k) for k in ch.data},
            samples=r.integer("samples"),
            sample_time=r.number("sample_time"),
        )


@dataclass(frozen=True, kw_only=True)
class ModelSummary(_Part):
    """How well the config's robot explains its ``[model_validation]`` logs (``min_model_fit`` judges it).

    Attributes
    ----------
    horizon : float
        The prediction horizon of the fits, s.
    logs : mapping of str to ModelLogSummary
        Each log by its name in the config, in config order.
    """

    horizon: float
    logs: Mapping[str, ModelLogSummary] = field(default_factory=dict)

    @property
    def lowest(self) -> tuple[str, float | None] | None:
        """The log with the lowest overall fit and its fit (a diverged one, ``None``, is the lowest);
        ``None`` without logs."""
        if not self.logs:
            return None

        def fit(name: str) -> float:
            value = self.logs[name].fit
            return -math.inf if value is None else value

        name = min(self.logs, key=fit)
        return name, self.logs[name].fit

    @classmethod
    def read(cls, r: JsonReader) -> ModelSummary:
        logs = r.table("logs")
        return cls(
            horizon=r.number("horizon"),
            logs={name: ModelLogSummary.read(logs.sub(name, v)) for name, v in logs.data.items()},
        )
