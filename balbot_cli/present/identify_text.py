"""The outputs of ``balbot identify``: the estimates, the fits and the whiteness as text, and ``balbot-identify/1``.

Text: a table of each fitted key (start, estimate, sd, 95 % interval, change), the reasons
of the keys the logs do not determine, the strong correlations, the fit of each log per
channel (MATLAB's ``compare``) and the whiteness of its residuals (``resid``). JSON: the
result's own ``balbot-identify/1`` document (:meth:`~balbot_cli.identify.IdentifyResult.to_json`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ..identify import SENSOR_KEYS, IdentifyResult, KeyEstimate, LogFit
from ..numfmt import fmt_num

__all__ = ["CORRELATION_SHOWN", "fit_text", "identify_json", "identify_text", "table", "with_sd"]

CORRELATION_SHOWN = 0.5
"""Correlations of at least this size are listed."""

NO_VALUE = "-"
"""A cell without a value (no sd: the key is not identifiable)."""


def table(rows: Sequence[Sequence[str]], *, indent: str = "  ", right: Sequence[int] = ()) -> list[str]:
    """Rows of cells as aligned text lines (the first row is the header; columns in ``right`` right-aligned)."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out = []
    for row in rows:
        cells = [c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        out.append((indent + "  ".join(cells)).rstrip())
    return out


def fit_text(value: float | None) -> str:
    """A fit in % (one decimal); ``diverged`` for -inf (the prediction ran away), ``-`` for a constant channel."""
    if value is None or math.isnan(value):
        return NO_VALUE
    if math.isinf(value):
        return "diverged" if value < 0 else "inf"
    return f"{value:.1f}"


def with_sd(value: float, sd: float | None) -> str:
    """``value`` with the digits its ``sd`` resolves (two of the sd's), and at least those of
    :func:`~balbot_cli.numfmt.fmt_num`: ``Jy = 12.0104 +- 0.0035`` has the interval
    ``12.0035 .. 12.0173``, which four digits would show as ``12 .. 12.02`` (the estimate
    at its upper end, the start 12 seemingly inside it)."""
    if sd is None or not (math.isfinite(value) and math.isfinite(sd)) or sd <= 0 or value == 0:
        return fmt_num(value)
    digits = math.floor(math.log10(abs(value))) - math.floor(math.log10(sd)) + 2
    if digits <= 4:
        return fmt_num(value)
    return f"{value:#.{min(digits, 17)}g}"  # trailing zeros kept: both bounds show the same digits


def _change(e: KeyEstimate) -> str:
    if e.change is None or not e.identifiable:
        return NO_VALUE
    if e.key in SENSOR_KEYS or not e.start:
        return f"{e.change:+.4g} {e.unit}"
    assert e.start is not None
    return f"{100.0 * e.change / e.start:+.3g} %"


def _estimates(result: IdentifyResult) -> list[str]:
    rows = [["key", "unit", "start", "estimate", "sd", "95 % interval", "change"]]
    for e in result.estimates:
        interval = NO_VALUE if e.ci95 is None else f"{with_sd(e.ci95[0], e.sd)} .. {with_sd(e.ci95[1], e.sd)}"
        estimate = fmt_num(e.value, none="unlimited") if e.value is None else with_sd(e.value, e.sd)
        rows.append(
            [
                e.key,
                e.unit,
                fmt_num(e.start, none="unlimited"),
                estimate if e.identifiable else "not identifiable",
                NO_VALUE if e.sd is None else fmt_num(e.sd),
                interval,
                _change(e),
            ]
        )
    return table(rows)


def _correlations(result: IdentifyResult) -> list[str]:
    names, c = result.correlated, result.correlation
    pairs = [
        f"{a} ~ {b} {c[i, j]:+.2f}"
        for i, a in enumerate(names)
        for j, b in enumerate(names)
        if j > i and abs(c[i, j]) >= CORRELATION_SHOWN
    ]
    if not pairs:
        return []
    return [f"correlation (|r| >= {CORRELATION_SHOWN:g}): " + ", ".join(pairs)]


def _channels(logs: Sequence[LogFit]) -> tuple[str, ...]:
    names: list[str] = []
    for f in logs:
        names += [c for c in f.channels if c not in names]
    return tuple(names)


def _fits(result: IdentifyResult) -> list[str]:
    channels = _channels(result.logs)
    rows = [["log", "role", "samples", "Ts", *channels, "overall"]]
    for f in result.logs:
        cells = [fit_text(f.channel_fit(c)) if c in f.channels else NO_VALUE for c in channels]
        rows.append([f.file, f.role, str(f.samples), f"{fmt_num(1e3 * f.sample_time)} ms", *cells, fit_text(f.overall)])
    right = tuple(range(2, 5 + len(channels)))
    lines = [
        f"fit in % of the {fmt_num(result.horizon)} s prediction, per channel (100 (1 - |y - y_hat| / |y - mean y|),"
        " as MATLAB's compare):",
        *table(rows, right=right),
    ]
    est, val = result.fit_estimation, result.fit_validation
    lines.append(
        f"  estimation logs {fit_text(est)} %"
        + ("" if val is None else f", validation logs {fit_text(val)} %")
        + " overall (the mean over the channels)"
    )
    return lines


def _whiteness(result: IdentifyResult) -> list[str]:
    channels = _channels(result.logs)
    rows = [["log", *channels]]
    lags = 0
    for f in result.logs:
        cells = []
        for c in channels:
            if c not in f.channels:
                cells.append(NO_VALUE)
                continue
            w = f.whiteness[f.channels.index(c)]
            lags = max(lags, w.autocorrelation.size)
            if w.allowed < 0:
                cells.append("diverged")
            else:
                cells.append(f"{w.outside}/{w.autocorrelation.size} {'white' if w.white else 'NOT white'}")
        rows.append([f.file, *cells])
    head = (
        f"whiteness of the residuals (lags 1-{lags} outside the 95 % band +-1.96/sqrt(N); white: no more than a white "
        "sequence leaves it in 95 % of logs):"
    )
    return [head, *table(rows)]


def identify_text(
    result: IdentifyResult,
    *,
    config: str,
    delay: float,
) -> str:
    """The text of ``balbot identify`` (see the module notes).

    Parameters
    ----------
    result : IdentifyResult
    config : str
        The config the start and the keys not fitted came from.
    delay : float
        From a row's sample to its torque acting, s.
    """
    n_est = sum(1 for f in result.logs if f.role == "estimation")
    n_val = len(result.logs) - n_est
    logs = f"{n_est} log{'s' if n_est != 1 else ''}" + (f" (+ {n_val} for validation)" if n_val else "")
    lines = [
        f"balbot identify: {config}'s robot from {logs}; a row's torque acts {fmt_num(1e3 * delay)} ms after its t; "
        f"horizon {fmt_num(result.horizon)} s",
        *_estimates(result),
    ]
    weak = [e for e in result.estimates if not e.identifiable]
    if weak:
        lines.append("not identifiable (keeps the config's value, not written by --write):")
        lines += [f"  {e.key}: {e.reason}" for e in weak]
    lines += _correlations(result)
    lines += _fits(result)
    lines += _whiteness(result)
    return "\n".join(lines)


def identify_json(result: IdentifyResult) -> str:
    """The ``balbot-identify/1`` document, one trailing newline (the same bytes for the same logs and config)."""
    return result.to_json() + "\n"
