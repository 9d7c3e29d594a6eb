"""The report's "Model vs robot" section: the config's robot against its own ``[model_validation]`` logs.

A small context function for the partial ``_model.html.j2``: per log, the fit of each
channel (as the gate's ``min_model_fit`` row judges it), the whiteness of the residuals,
the sensor nuisances the replay found, and the figures of :mod:`.plots_identify`
(measured vs predicted, residual autocorrelation). Everything shown was computed by the
pipeline (:attr:`~balbot_cli.pipeline.PipelineResult.model_fits`) and judged by the
verdict; the report's formatting and embedding helpers are passed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from ..gate.verdict import Verdict
from ..pipeline import PipelineResult

__all__ = ["model_context"]


def model_context(
    result: PipelineResult,
    judged: Verdict,
    embed: Callable[[Any, str, str, bool], Any],
    fmt: Callable[[Any], str],
) -> dict[str, Any] | None:
    """Context of the section, or ``None`` for a config without ``[model_validation]``.

    Parameters
    ----------
    result : PipelineResult
        With the replayed logs (``model_fits``).
    judged : Verdict
        Its verdict: the ``model:<log>`` rows.
    embed : callable
        ``embed(figure, key, caption, wide) -> EmbeddedFigure`` of the report.
    fmt : callable
        The report's number formatter.
    """
    from .identify_text import fit_text
    from .plots_identify import prediction_figure, whiteness_figure

    mv = result.config.model_validation
    if mv is None:
        return None
    rows = {c.scope.removeprefix("model:"): c for c in judged.checks if c.scope.startswith("model:")}
    logs = []
    for i, fit in enumerate(result.model_fits):
        check = rows.get(fit.file)
        channels = []
        for name, value, w in zip(fit.channels, fit.fit, fit.whiteness, strict=True):
            white = "diverged" if w.allowed < 0 else f"{w.outside} of {w.autocorrelation.size} lags outside"
            channels.append(
                {"name": name, "fit": fit_text(value), "white": white, "is_white": w.allowed >= 0 and w.white}
            )
        nuis = fit.nuisances
        logs.append(
            {
                "file": fit.file,
                "samples": str(fit.samples),
                "sample_time": fmt(1e3 * fit.sample_time),
                "overall": fit_text(fit.overall),
                "channels": channels,
                "status": None if check is None else ("pass" if check.passed else "fail"),
                "limit": None if check is None else fmt(check.limit),
                "offset": fmt(math.degrees(nuis.tilt_offset)),
                "bias": fmt(math.degrees(nuis.gyro_bias)),
                "figures": [
                    embed(
                        prediction_figure(fit), f"model{i}-fit",
                        f"{fit.file}: measured (grey) and predicted over {fmt(fit.horizon)} s segments (red)", False,
                    ),
                    embed(
                        whiteness_figure(fit), f"model{i}-white",
                        f"{fit.file}: residual autocorrelation and the 95 % band of white noise", False,
                    ),
                ],
            }
        )  # fmt: skip
    return {"horizon": fmt(mv.horizon), "logs": logs, "gated": bool(rows)}
