"""What every part of the HTML report uses: its error and the cells of its tables.

Every number goes through :func:`~balbot_cli.numfmt.fmt_num` (4 significant digits),
complex numbers through :func:`~balbot_cli.numfmt.fmt_complex`. A table cell that
shows a figure is ``{"key": ..., "text": ...}``: the template writes the key as the
cell's ``data-k`` attribute (e.g. ``tilt_loop.phase_margin_deg``).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ..errors import BalbotError
from ..numfmt import fmt_complex, fmt_num

__all__ = ["ReportError", "cell", "fmt_list"]


class ReportError(BalbotError):
    """The report cannot be rendered (e.g. its templates are missing)."""


def fmt_list(values: Iterable[Any]) -> str:
    """Complex numbers (poles) as one comma-separated string; ``none`` for none."""
    out = ", ".join(fmt_complex(z) for z in values)
    return out or "none"


def cell(key: str, value: Any, **kw: Any) -> dict[str, str]:
    """A table cell: its ``data-k`` key and the number as text (``fmt_num`` options in ``kw``)."""
    return {"key": key, "text": fmt_num(value, **kw)}
